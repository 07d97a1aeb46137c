// ik_three.mjs - three.js's CCDIKSolver on bench_ik's 4-link arm, the peer
// of bench_ik's arm row (bench_ik.c, bench_arm).
//
// The arm is built the way CCDIKSolver needs it: Bones (a root and three
// more, links of length 1 along +Y, an effector bone at the end, and a
// separate target bone) bound to a SkinnedMesh. Every solve starts from the
// start pose in the targets file and runs the solver one iteration at a time
// (ik.iteration = 1), at most `iterations` times, stopping as soon as the
// effector is within `tolerance` of the target: the same rule as ik_solve
// (which also checks the start pose first). Success: the effector's world
// position after the solve within the tolerance, the test bench_ik applies
// to FK of ik_solve's output. Time: each solve's own clock
// (process.hrtime.bigint), the median of each round's solves (5 passes over
// the targets), warm-up passes before the first round; the figure is the
// median of the rounds' medians.
//
// usage:
//   node bench/ik_three.mjs TARGETS.json [--rounds N]
//       three's figures on the targets `bench_ik --arm --arm-targets FILE` wrote
//   node bench/ik_three.mjs --bvhd build/bench/bench_ik [--rounds N]
//       both sides, alternating a bench_ik process and a three pass per round
//       (the targets come from that bench_ik), then one line
//       SUMMARY ik bvhd_us=X three_us=Y bvhd_success=P three_success=Q
//       (medians of the rounds' medians; success in %).
import { execFileSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import {
  Bone, BufferGeometry, Float32BufferAttribute, MeshBasicMaterial, Skeleton, SkinnedMesh,
  Uint16BufferAttribute, Vector3,
} from 'three';
import { CCDIKSolver } from 'three/examples/jsm/animation/CCDIKSolver.js';

const WARMUP_PASSES = 50; // before the first round
const PASSES_PER_ROUND = 5; // as bench_ik --arm --rounds 5

function parseArgs(argv) {
  const args = { rounds: 5, bvhd: null, targets: null };
  for (let i = 0; i < argv.length; i++) {
    if (argv[i] === '--rounds') args.rounds = Number(argv[++i]);
    else if (argv[i] === '--bvhd') args.bvhd = argv[++i];
    else args.targets = argv[i];
  }
  if (!(args.rounds >= 1) || (!args.bvhd && !args.targets)) {
    console.error('usage: node bench/ik_three.mjs (TARGETS.json | --bvhd BENCH_IK) [--rounds N]');
    process.exit(2);
  }
  return args;
}

// The arm of `setup` as a SkinnedMesh with a CCDIKSolver on it.
function buildArm(setup) {
  const bones = [];
  for (let k = 0; k <= setup.links; k++) {
    const bone = new Bone();
    if (k > 0) {
      bone.position.set(0, setup.link_length, 0);
      bones[k - 1].add(bone);
    }
    bones.push(bone);
  }
  const target = new Bone();
  bones.push(target);
  // a one-triangle skinned geometry: CCDIKSolver only needs the skeleton
  const geometry = new BufferGeometry();
  geometry.setAttribute('position', new Float32BufferAttribute([0, 0, 0, 0, 1, 0, 1, 0, 0], 3));
  geometry.setAttribute('skinIndex', new Uint16BufferAttribute(new Array(12).fill(0), 4));
  geometry.setAttribute('skinWeight', new Float32BufferAttribute([1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0], 4));
  const mesh = new SkinnedMesh(geometry, new MeshBasicMaterial());
  mesh.add(bones[0]);
  mesh.add(target);
  mesh.bind(new Skeleton(bones));
  const links = [];
  for (let k = setup.links - 1; k >= 0; k--) links.push({ index: k }); // effector's parent first
  const ik = { target: setup.links + 1, effector: setup.links, links, iteration: 1 };
  const solver = new CCDIKSolver(mesh, [ik]);
  mesh.updateMatrixWorld(true);
  return { mesh, bones, target, ik, solver };
}

// One pass over the targets: per-solve µs and successes.
function pass(arm, setup, times) {
  const { bones, target, ik, solver } = arm;
  const effector = bones[setup.links];
  const position = new Vector3();
  const goal = new Vector3();
  const tolerance = setup.tolerance;
  let successes = 0;
  let iterations = 0;
  for (const t of setup.targets) {
    // the start pose and the target (not timed; bench_ik's ik_solve gets its
    // start pose as an argument)
    for (let k = 0; k < setup.links; k++) bones[k].quaternion.fromArray(setup.start[k]);
    target.position.set(t[0], t[1], t[2]);
    arm.mesh.updateMatrixWorld(true);
    const t0 = process.hrtime.bigint();
    position.setFromMatrixPosition(effector.matrixWorld);
    let error = Math.hypot(position.x - t[0], position.y - t[1], position.z - t[2]);
    let i = 0;
    while (i < setup.iterations && error > tolerance) {
      solver.updateOne(ik);
      i++;
      position.setFromMatrixPosition(effector.matrixWorld);
      const next = Math.hypot(position.x - t[0], position.y - t[1], position.z - t[2]);
      if (next === error) break; // nothing turned: three's own stop
      error = next;
    }
    const t1 = process.hrtime.bigint();
    if (times) times.push(Number(t1 - t0) / 1000);
    iterations += i;
    // success: the effector of the solved pose, from its world matrix
    position.setFromMatrixPosition(effector.matrixWorld);
    if (position.distanceTo(goal.set(t[0], t[1], t[2])) <= tolerance) successes++;
  }
  return { successes, iterations };
}

function median(values) {
  const v = [...values].sort((a, b) => a - b);
  const m = v.length >> 1;
  return v.length % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

// One three round: PASSES_PER_ROUND timed passes (warm-up passes first when
// `warm_up`).
function threeRound(arm, setup, warmUp) {
  if (warmUp) for (let w = 0; w < WARMUP_PASSES; w++) pass(arm, setup, null);
  const times = [];
  let successes = 0;
  let iterations = 0;
  for (let p = 0; p < PASSES_PER_ROUND; p++) {
    const r = pass(arm, setup, times);
    successes += r.successes / PASSES_PER_ROUND;
    iterations += r.iterations / PASSES_PER_ROUND;
  }
  return {
    us: median(times),
    success: (100 * successes) / setup.targets.length,
    iterations: iterations / setup.targets.length,
  };
}

function bvhdRound(benchIk, targetsPath) {
  const out = execFileSync(benchIk, ['--arm', '--arm-targets', targetsPath, '--rounds', String(PASSES_PER_ROUND)], {
    encoding: 'utf8', timeout: 60000,
  });
  const m = /ARM bvhd_us=([0-9.eE+-]+) bvhd_success=([0-9.]+)/.exec(out);
  if (!m) throw new Error(`bench_ik printed no ARM line:\n${out}`);
  return { us: Number(m[1]), success: Number(m[2]) };
}

const args = parseArgs(process.argv.slice(2));
if (args.bvhd) {
  const dir = mkdtempSync(join(tmpdir(), 'bvhd-ik-three-'));
  const targetsPath = join(dir, 'arm.json');
  try {
    const first = bvhdRound(args.bvhd, targetsPath); // also writes the targets
    const setup = JSON.parse(readFileSync(targetsPath, 'utf8'));
    const arm = buildArm(setup);
    const bvhd = [first];
    const three = [];
    for (let r = 0; r < args.rounds; r++) {
      three.push(threeRound(arm, setup, r === 0));
      if (r > 0) bvhd.push(bvhdRound(args.bvhd, targetsPath));
    }
    const row = (name, rounds) => `${name}: median ${median(rounds.map((x) => x.us)).toFixed(3)} us ` +
      `per solve (rounds ${rounds.map((x) => x.us.toFixed(3)).join(' ')}), ${rounds[0].success.toFixed(1)}% success`;
    console.log(`4-link arm, CCD <= ${setup.iterations} iterations, tolerance ${setup.tolerance}, ` +
      `${setup.targets.length} targets, ${args.rounds} alternating rounds`);
    console.log(row('bvhd ', bvhd));
    console.log(row('three', three));
    const bvhdUs = median(bvhd.map((x) => x.us));
    const threeUs = median(three.map((x) => x.us));
    console.log(`three / bvhd: ${(threeUs / bvhdUs).toFixed(1)}x; ` +
      `per round: ${three.map((x, i) => (x.us / bvhd[i].us).toFixed(1)).join(' ')}`);
    console.log(`SUMMARY ik bvhd_us=${bvhdUs.toFixed(4)} three_us=${threeUs.toFixed(4)} ` +
      `bvhd_success=${bvhd[0].success.toFixed(1)} three_success=${three[0].success.toFixed(1)}`);
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
} else {
  const setup = JSON.parse(readFileSync(args.targets, 'utf8'));
  const arm = buildArm(setup);
  const rounds = [];
  for (let r = 0; r < args.rounds; r++) rounds.push(threeRound(arm, setup, r === 0));
  console.log(`three_us=${median(rounds.map((x) => x.us)).toFixed(4)} ` +
    `three_success=${rounds[0].success.toFixed(1)} iterations=${rounds[0].iterations.toFixed(1)}`);
}
