// peer_three.mjs - three.js, the peer bvhd is measured against (npm `three`, pinned in
// package-lock.json): BVHLoader + updateMatrixWorld for FK, CCDIKSolver for IK.
//
//   node bench/peer_three.mjs whole CLIP.bvh OUT   parse + FK of every frame, positions
//                                                  written to OUT as float32 (x, y, z per
//                                                  bone, frame after frame): what a user
//                                                  script does; time it from outside
//   node bench/peer_three.mjs fk CLIP.bvh          FK per joint-frame, parse excluded
//   node bench/peer_three.mjs ccd TARGETS.json     CCDIKSolver on the arm and targets of
//                                                  TARGETS.json (bench/ccd_targets.mjs)
//
// FK of one frame, here as in a three.js player: each bone takes its local position and
// quaternion from the clip's tracks (BVHLoader has already turned the Euler channels into
// quaternion tracks at parse time, as bvhd derives local quaternions at load), then
// root.updateMatrixWorld(true) composes every bone's world matrix, and the world positions
// are read out of matrixWorld. End Sites are bones too (BVHLoader makes them), as they are
// joints in bvhd.
//
// fk and ccd print one line `RESULT <what> key=value ...` for bench/bench_summary.mjs.
// The timing method is bench_core's: an operation repeats until one run lasts at least
// 50 ms, five runs are timed and the best is kept.
import { readFileSync, writeFileSync } from 'node:fs';
import { Bone, Skeleton } from 'three';
import { BVHLoader } from 'three/examples/jsm/loaders/BVHLoader.js';
import { CCDIKSolver } from 'three/examples/jsm/animation/CCDIKSolver.js';

const TARGET_MS = 50;
const RUNS = 5;

// ---- FK --------------------------------------------------------------------------

// The loaded clip as a player holds it: bones, the root, and per bone its tracks.
function loadClip(text) {
  const result = new BVHLoader().parse(text);
  const bones = result.skeleton.bones;
  const byName = new Map();
  for (const bone of bones) if (!byName.has(bone.name)) byName.set(bone.name, bone);
  const positionTracks = [];
  const quaternionTracks = [];
  for (const track of result.clip.tracks) {
    const dot = track.name.lastIndexOf('.');
    const bone = byName.get(track.name.slice(0, dot));
    if (!bone) throw new Error(`no bone for track ${track.name}`);
    if (track.name.endsWith('.position')) positionTracks.push([bone, track.values]);
    else if (track.name.endsWith('.quaternion')) quaternionTracks.push([bone, track.values]);
  }
  const frames = result.clip.tracks.length ? result.clip.tracks[0].times.length : 0;
  return { bones, root: bones[0], positionTracks, quaternionTracks, frames };
}

// FK of frame f: world positions of every bone into out[offset ...].
function fkFrame(clip, f, out, offset) {
  for (const [bone, values] of clip.positionTracks) bone.position.fromArray(values, f * 3);
  for (const [bone, values] of clip.quaternionTracks) bone.quaternion.fromArray(values, f * 4);
  clip.root.updateMatrixWorld(true);
  let o = offset;
  for (const bone of clip.bones) {
    const e = bone.matrixWorld.elements;
    out[o] = e[12];
    out[o + 1] = e[13];
    out[o + 2] = e[14];
    o += 3;
  }
}

function fkClip(clip, out) {
  const stride = clip.bones.length * 3;
  for (let f = 0; f < clip.frames; f++) fkFrame(clip, f, out, f * stride);
}

// best ns per call of fn, bench_core's method
function bestNsPerCall(fn) {
  let calls = 1;
  for (;;) {
    const t0 = process.hrtime.bigint();
    for (let i = 0; i < calls; i++) fn();
    const ms = Number(process.hrtime.bigint() - t0) / 1e6;
    if (ms >= TARGET_MS) break;
    calls *= 2;
  }
  let best = Infinity;
  for (let run = 0; run < RUNS; run++) {
    const t0 = process.hrtime.bigint();
    for (let i = 0; i < calls; i++) fn();
    best = Math.min(best, Number(process.hrtime.bigint() - t0) / calls);
  }
  return best;
}

function whole(clipPath, outPath) {
  const clip = loadClip(readFileSync(clipPath, 'utf8'));
  const out = new Float32Array(clip.frames * clip.bones.length * 3);
  fkClip(clip, out);
  writeFileSync(outPath, new Uint8Array(out.buffer));
}

function fk(clipPath) {
  const clip = loadClip(readFileSync(clipPath, 'utf8'));
  const out = new Float32Array(clip.frames * clip.bones.length * 3);
  const ns = bestNsPerCall(() => fkClip(clip, out));
  const perJoint = ns / (clip.frames * clip.bones.length);
  console.log(`RESULT three_fk joints=${clip.bones.length} frames=${clip.frames} ` +
    `ns_per_joint=${perJoint.toFixed(3)} mjt_per_s=${(1e3 / perJoint).toFixed(3)} checksum=${out.reduce((a, b) => a + b, 0)}`);
}

// ---- CCD -------------------------------------------------------------------------

// The arm of TARGETS.json: bones b0 (the base, at the origin) .. b{links} (the end, the
// effector), each link_length up +Y from its parent in the rest pose, plus a free target
// bone. CCDIKSolver needs only `mesh.skeleton.bones` of its mesh.
function ccd(targetsPath) {
  const spec = JSON.parse(readFileSync(targetsPath, 'utf8'));
  const { links, link_length: linkLength } = spec.arm;
  const bones = [];
  for (let i = 0; i <= links; i++) {
    const bone = new Bone();
    bone.name = `J${i}`;
    if (i > 0) {
      bone.position.set(0, linkLength, 0);
      bones[i - 1].add(bone);
    }
    bones.push(bone);
  }
  const target = new Bone();
  target.name = 'target';
  bones.push(target);
  const mesh = { skeleton: new Skeleton(bones) };
  const chainLinks = [];
  for (let i = links - 1; i >= 0; i--) chainLinks.push({ index: i });
  const solver = new CCDIKSolver(mesh, [
    { target: links + 1, effector: links, links: chainLinks, iteration: spec.iterations },
  ]);
  const root = bones[0];
  const effector = bones[links];
  // one solve from the straight rest pose; returns the end's final distance to the target
  const solve = (t) => {
    for (let i = 0; i < links; i++) bones[i].quaternion.set(0, 0, 0, 1);
    root.updateMatrixWorld(true);
    target.position.set(t[0], t[1], t[2]);
    target.updateMatrixWorld(true);
    solver.update();
    const e = effector.matrixWorld.elements;
    return Math.hypot(e[12] - t[0], e[13] - t[1], e[14] - t[2]);
  };
  let reached = 0;
  for (const t of spec.targets) if (solve(t) <= spec.tolerance) reached++; // also the warm-up
  const perSolve = [];
  for (const t of spec.targets) {
    const t0 = process.hrtime.bigint();
    for (let k = 0; k < spec.repeats; k++) solve(t);
    perSolve.push(Number(process.hrtime.bigint() - t0) / 1e3 / spec.repeats);
  }
  perSolve.sort((a, b) => a - b);
  const mid = perSolve.length >> 1;
  const median = perSolve.length % 2 ? perSolve[mid] : (perSolve[mid - 1] + perSolve[mid]) / 2;
  console.log(`RESULT three_ccd targets=${spec.targets.length} us_median=${median.toFixed(4)} ` +
    `success=${(100 * reached / spec.targets.length).toFixed(2)}`);
}

const [mode, ...args] = process.argv.slice(2);
if (mode === 'whole' && args.length === 2) whole(args[0], args[1]);
else if (mode === 'fk' && args.length === 1) fk(args[0]);
else if (mode === 'ccd' && args.length === 1) ccd(args[0]);
else {
  console.error('usage: peer_three.mjs whole CLIP OUT | fk CLIP | ccd TARGETS.json');
  process.exit(2);
}
