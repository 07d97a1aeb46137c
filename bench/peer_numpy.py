#!/usr/bin/python3
"""peer_numpy.py - numpy/scipy, the course notebooks' way of doing FK: a peer and the oracle.

    /usr/bin/python3 bench/peer_numpy.py fk CLIP.bvh
        vectorised FK over all frames, timed (parse excluded); prints
        RESULT numpy_fk joints=J frames=F ns_per_joint=N mjt_per_s=M
    /usr/bin/python3 bench/peer_numpy.py check CLIP.bvh DUMP [CLIP.bvh DUMP ...]
        the accuracy oracle: DUMP is `build/bench/bench_peers dump CLIP.bvh DUMP`
        (bvhd's fk_frames positions, float64); prints one line per clip
        CHECK name frames=F joints=J height=H max_dp=D rel=D/H ok|FAIL
        and exits 1 when any clip is off by more than 1e-5 x H on any frame.

FK, independent of bvhd's code and written the notebook way: per joint, a
scipy.spatial.transform.Rotation.from_euler over all frames at once with the
joint's rotation channels in their CHANNELS order (upper-case axes: intrinsic,
so R = R_first . R_second . R_third), then root to leaf (file order puts parents
first), with the rotations as 3x3 matrices (Rotation.as_matrix) and numpy's
batched matmul across frames, G_j = G_parent @ R_j and P_j = P_parent + G_parent @ L_j, where L_j
is the OFFSET with each position channel replacing its axis (fk.h's contract).
End Sites are joints without channels, named like bvhd's ("<parent>_end").

H, the skeleton's height: the largest extent along x, y or z of the rest pose
(every rotation the identity, every translation the OFFSET).

Timing (fk): bench_core's method: the FK repeats until one run lasts at least
50 ms, five runs are timed and the best is kept.
"""
import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation

TARGET_S = 0.050
RUNS = 5
RELATIVE_BAR = 1e-5


def parse_bvh(path, frame_limit=None):
    """(joints, motion): joints are dicts name, parent, offset, channels (upper-case
    'XPOSITION'...), base (column of the first channel); motion is frames x channels."""
    with open(path, "r", encoding="latin-1") as f:
        text = f.read()
    head, _, motion_text = text.partition("MOTION")
    tokens = head.split()
    joints, stack, columns = [], [], 0
    i = 0
    while i < len(tokens):
        word = tokens[i]
        if word in ("ROOT", "JOINT"):
            joints.append({"name": tokens[i + 1], "parent": stack[-1] if stack else -1,
                           "offset": np.zeros(3), "channels": [], "base": columns})
            i += 2
        elif word == "End":  # End Site
            parent = stack[-1]
            joints.append({"name": joints[parent]["name"] + "_end", "parent": parent,
                           "offset": np.zeros(3), "channels": [], "base": columns})
            i += 2
        elif word == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif word == "}":
            stack.pop()
            i += 1
        elif word == "OFFSET":
            joints[stack[-1]]["offset"] = np.array([float(t) for t in tokens[i + 1:i + 4]])
            i += 4
        elif word == "CHANNELS":
            count = int(tokens[i + 1])
            joints[stack[-1]]["channels"] = [t.upper() for t in tokens[i + 2:i + 2 + count]]
            joints[stack[-1]]["base"] = columns
            columns += count
            i += 2 + count
        else:
            i += 1
    rows = []
    lines = motion_text.splitlines()
    for line in lines:
        stripped = line.strip()
        if not stripped or stripped.startswith("Frames") or stripped.startswith("Frame Time"):
            continue
        values = stripped.split()
        if len(values) != columns:
            continue
        rows.append([float(v) for v in values])
        if frame_limit is not None and len(rows) >= frame_limit:
            break
    motion = np.array(rows, dtype=np.float64).reshape(len(rows), columns)
    return joints, motion


def fk(joints, motion):
    """frames x joints x 3 world positions."""
    frames = motion.shape[0]
    positions = np.empty((frames, len(joints), 3))
    globals_ = [None] * len(joints)
    identity = np.broadcast_to(np.eye(3), (frames, 3, 3))
    for j, joint in enumerate(joints):
        axes, angle_columns = "", []
        translation = np.tile(joint["offset"], (frames, 1))
        for c, channel in enumerate(joint["channels"]):
            column = joint["base"] + c
            if channel.endswith("POSITION"):
                translation[:, "XYZ".index(channel[0])] = motion[:, column]
            else:
                axes += channel[0]
                angle_columns.append(column)
        if axes:
            local = Rotation.from_euler(axes, motion[:, angle_columns], degrees=True).as_matrix()
        else:
            local = identity
        parent = joint["parent"]
        if parent < 0:
            globals_[j] = local
            positions[:, j] = translation
        else:
            globals_[j] = globals_[parent] @ local
            positions[:, j] = positions[:, parent] + (globals_[parent] @ translation[:, :, None])[:, :, 0]
    return positions


def rest_height(joints):
    points = np.zeros((len(joints), 3))
    for j, joint in enumerate(joints):
        parent = joint["parent"]
        points[j] = joint["offset"] + (points[parent] if parent >= 0 else 0)
    return float((points.max(axis=0) - points.min(axis=0)).max())


def best_seconds(fn):
    calls = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        if time.perf_counter() - t0 >= TARGET_S:
            break
        calls *= 2
    best = float("inf")
    for _ in range(RUNS):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main_fk(path):
    joints, motion = parse_bvh(path)
    seconds = best_seconds(lambda: fk(joints, motion))
    per_joint_ns = seconds * 1e9 / (motion.shape[0] * len(joints))
    print(f"RESULT numpy_fk joints={len(joints)} frames={motion.shape[0]} "
          f"ns_per_joint={per_joint_ns:.3f} mjt_per_s={1e3 / per_joint_ns:.3f}")
    return 0


def read_dump(path):
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"BVHDPOS1":
        raise ValueError(f"{path}: not a bench_peers dump")
    joint_count = int.from_bytes(data[8:12], "little")
    frame_count = int.from_bytes(data[12:16], "little")
    values = np.frombuffer(data, dtype="<f8", offset=16)
    return values.reshape(frame_count, joint_count, 3)


def main_check(pairs):
    failed = 0
    for clip_path, dump_path in pairs:
        name = clip_path.rsplit("/", 1)[-1]
        bvhd = read_dump(dump_path)
        joints, motion = parse_bvh(clip_path, frame_limit=bvhd.shape[0])
        height = rest_height(joints)
        if motion.shape[0] < bvhd.shape[0] or len(joints) != bvhd.shape[1]:
            print(f"CHECK {name} frames={bvhd.shape[0]} joints={bvhd.shape[1]} FAIL: the oracle "
                  f"reads {motion.shape[0]} frames of {len(joints)} joints")
            failed += 1
            continue
        oracle = fk(joints, motion[:bvhd.shape[0]])
        max_dp = float(np.abs(oracle - bvhd).max()) if bvhd.size else 0.0
        rel = max_dp / height if height > 0 else max_dp
        ok = rel <= RELATIVE_BAR
        failed += not ok
        print(f"CHECK {name} frames={bvhd.shape[0]} joints={bvhd.shape[1]} height={height:.6g} "
              f"max_dp={max_dp:.3e} rel={rel:.3e} {'ok' if ok else 'FAIL'}")
    return 1 if failed else 0


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) == 2 and args[0] == "fk":
        sys.exit(main_fk(args[1]))
    if len(args) >= 3 and args[0] == "check" and len(args) % 2 == 1:
        sys.exit(main_check(list(zip(args[1::2], args[2::2]))))
    print(__doc__, file=sys.stderr)
    sys.exit(2)
