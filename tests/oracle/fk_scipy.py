#!/usr/bin/python3
"""FK oracle: bvhd's whole-clip FK against scipy on every frame.

usage: fk_scipy.py [--f32] BVHD_BINARY FILE.bvh...

For each file this runs `BVHD_BINARY fk FILE` (every frame: the whole-clip
fk_frames path, SIMD where the CPU has it, split over threads), then
computes the same FK independently with numpy and scipy's Rotation:
each joint's local rotation is Rotation.from_euler of its rotation channels
(intrinsic, in listed order, degrees), its local translation the position
channels where present else OFFSET, and Q_i = Q_parent * R_i,
P_i = P_parent + Q_parent.apply(L_i). It prints the worst position error
relative to the skeleton height (the Y extent of the rest pose, else its
largest extent) and the worst orientation angle, and exits 1 when a
position is off by more than 1e-5 x height on any frame.

With --f32 it runs `BVHD_BINARY fk FILE --format f32` instead (the float32
whole-clip path, positions only) and checks the positions to the same bar.
"""
import json
import subprocess
import sys

import numpy as np
from scipy.spatial.transform import Rotation

BAR = 1e-5


def parse_bvh(text):
    tokens = text.split()
    joints = []  # dicts: name, parent, offset, channels
    stack = []
    i = 0
    while i < len(tokens):
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            joints.append({"name": tokens[i + 1], "parent": stack[-1] if stack else -1,
                           "offset": None, "channels": []})
            i += 2
        elif t == "End":
            parent = stack[-1]
            joints.append({"name": joints[parent]["name"] + "_end", "parent": parent,
                           "offset": None, "channels": []})
            i += 2
        elif t == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            joints[stack[-1]]["offset"] = [float(v) for v in tokens[i + 1:i + 4]]
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            joints[stack[-1]]["channels"] = tokens[i + 2:i + 2 + n]
            i += 2 + n
        elif t == "MOTION":
            i += 1
            break
        else:
            i += 1
    frames = int(tokens[i + 1])  # Frames: N
    i += 2
    while tokens[i] != "Time:":
        i += 1
    i += 2
    # every complete row present, as bvhd loads them (a header may undercount)
    channel_count = sum(len(j["channels"]) for j in joints)
    values = np.array([float(v) for v in tokens[i:]])
    frames = len(values) // channel_count if channel_count else frames
    motion = values[:frames * channel_count].reshape(frames, channel_count)
    return joints, motion


def scipy_fk(joints, motion):
    frames = motion.shape[0]
    positions = np.zeros((frames, len(joints), 3))
    orientations = [None] * len(joints)
    base = 0
    for j, joint in enumerate(joints):
        local_t = np.tile(np.array(joint["offset"]), (frames, 1))
        axes, columns = "", []
        for c, name in enumerate(joint["channels"]):
            axis = name[0].upper()
            if name.lower().endswith("position"):
                local_t[:, "XYZ".index(axis)] = motion[:, base + c]
            else:
                axes += axis
                columns.append(base + c)
        base += len(joint["channels"])
        if axes:
            local_r = Rotation.from_euler(axes, motion[:, columns], degrees=True)
        else:
            local_r = Rotation.identity(frames)
        parent = joint["parent"]
        if parent < 0:
            positions[:, j] = local_t
            orientations[j] = local_r
        else:
            positions[:, j] = positions[:, parent] + orientations[parent].apply(local_t)
            orientations[j] = orientations[parent] * local_r
    return positions, orientations


def skeleton_height(joints):
    rest = np.zeros((len(joints), 3))
    for j, joint in enumerate(joints):
        p = joint["parent"]
        rest[j] = np.array(joint["offset"]) + (rest[p] if p >= 0 else 0.0)
    extent = rest.max(axis=0) - rest.min(axis=0)
    return extent[1] if extent[1] > 1e-9 else extent.max()


def check_f32(binary, path):
    with open(path, encoding="latin-1") as f:
        joints, motion = parse_bvh(f.read())
    out = subprocess.run([binary, "fk", path, "--format", "f32"], check=True,
                         capture_output=True).stdout
    name = path.rsplit("/", 1)[-1]
    if len(out) != motion.shape[0] * len(joints) * 12:
        print(f"{path}: bvhd wrote {len(out)} bytes, the oracle expects "
              f"{motion.shape[0]} x {len(joints)} x 3 float32")
        return False
    if motion.shape[0] == 0:
        return True
    got_p = np.frombuffer(out, dtype="<f4").reshape(motion.shape[0], len(joints), 3)
    want_p, _ = scipy_fk(joints, motion)
    height = skeleton_height(joints)
    error = np.linalg.norm(got_p.astype(np.float64) - want_p, axis=2)
    worst = error.max()
    frame, joint = np.unravel_index(error.argmax(), error.shape)
    ok = worst <= BAR * height
    print(f"  {name:44s} {motion.shape[0]:5d} frames {len(joints):3d} joints: f32 worst position "
          f"{worst / height:.3g} x height (frame {frame} joint {joint}) "
          f"{'ok' if ok else 'FAILS (bar 1e-5 x height)'}")
    return ok


def check(binary, path):
    with open(path, encoding="latin-1") as f:
        joints, motion = parse_bvh(f.read())
    out = subprocess.run([binary, "fk", path], check=True, capture_output=True).stdout
    doc = json.loads(out)
    if len(doc["joints"]) != len(joints) or len(doc["frames"]) != motion.shape[0]:
        print(f"{path}: bvhd has {len(doc['joints'])} joints / {len(doc['frames'])} frames, "
              f"the oracle {len(joints)} / {motion.shape[0]}")
        return False
    if motion.shape[0] == 0:
        return True
    got_p = np.array([f["positions"] for f in doc["frames"]])
    got_q = np.array([f["orientations"] for f in doc["frames"]])
    want_p, want_r = scipy_fk(joints, motion)
    height = skeleton_height(joints)
    error = np.linalg.norm(got_p - want_p, axis=2)
    worst = error.max()
    angle = 0.0
    for j in range(len(joints)):
        diff = Rotation.from_quat(got_q[:, j]) * want_r[j].inv()
        angle = max(angle, float(np.degrees(diff.magnitude()).max()))
    frame, joint = np.unravel_index(error.argmax(), error.shape)
    ok = worst <= BAR * height
    name = path.rsplit("/", 1)[-1]
    print(f"  {name:44s} {motion.shape[0]:5d} frames {len(joints):3d} joints: worst position "
          f"{worst / height:.3g} x height (frame {frame} joint {joint}), orientation "
          f"{angle:.3g} deg {'ok' if ok else 'FAILS (bar 1e-5 x height)'}")
    return ok


def main():
    args = sys.argv[1:]
    checker = check
    if args and args[0] == "--f32":
        checker = check_f32
        args = args[1:]
    if len(args) < 2:
        print(__doc__)
        return 2
    results = [checker(args[0], p) for p in args[1:]]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
