// ccd_targets.mjs - the one place the CCD comparison's arm and targets come from.
//
//   node bench/ccd_targets.mjs OUT.json [COUNT]       (COUNT default 200)
//
// The arm: `links` links of `link_length`, straight up +Y in the rest pose, a rotating
// joint at the base and at every joint but the end. Targets: FK of the arm with every
// joint turned by a random rotation (a uniform random axis, an angle uniform in
// [0, 60°]), so every target is reachable; the generator is xorshift32 from a fixed
// seed, so every run and every solver gets the same targets. bvhd's side
// (build/bench/bench_peers ccd) and three.js's (bench/peer_three.mjs ccd) both read
// OUT.json: arm, iterations, tolerance (1e-3 × the chain's length, absolute), repeats
// (solves per target per timing) and targets ([x, y, z] in arm units).
import { writeFileSync } from 'node:fs';

export const CCD_SPEC = { links: 4, linkLength: 1, iterations: 10, maxAngleDeg: 60, seed: 12, repeats: 20 };

function xorshift32(seed) {
  let state = seed >>> 0 || 1;
  return () => {
    state ^= state << 13; state >>>= 0;
    state ^= state >>> 17;
    state ^= state << 5; state >>>= 0;
    return state / 4294967296;
  };
}

// q = a · b, quaternions [x, y, z, w]
function quatMul(a, b) {
  return [
    a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1],
    a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
    a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3],
    a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2],
  ];
}

// v rotated by unit quaternion q
function quatRotate(q, v) {
  const p = quatMul(quatMul(q, [v[0], v[1], v[2], 0]), [-q[0], -q[1], -q[2], q[3]]);
  return [p[0], p[1], p[2]];
}

export function makeTargets(count = 200, spec = CCD_SPEC) {
  const random = xorshift32(spec.seed);
  const targets = [];
  for (let i = 0; i < count; i++) {
    let orientation = [0, 0, 0, 1];
    let position = [0, 0, 0];
    for (let j = 0; j < spec.links; j++) {
      let axis;
      do axis = [random() - 0.5, random() - 0.5, random() - 0.5];
      while (Math.hypot(...axis) < 1e-3);
      const length = Math.hypot(...axis);
      const half = (random() * spec.maxAngleDeg * Math.PI) / 360;
      const s = Math.sin(half) / length;
      orientation = quatMul(orientation, [axis[0] * s, axis[1] * s, axis[2] * s, Math.cos(half)]);
      const link = quatRotate(orientation, [0, spec.linkLength, 0]);
      position = [position[0] + link[0], position[1] + link[1], position[2] + link[2]];
    }
    targets.push(position.map((c) => Number(c.toPrecision(17))));
  }
  return {
    arm: { links: spec.links, link_length: spec.linkLength },
    iterations: spec.iterations,
    tolerance: 1e-3 * spec.links * spec.linkLength,
    repeats: spec.repeats,
    seed: spec.seed,
    count,
    targets,
  };
}

if (import.meta.url === `file://${process.argv[1]}`) {
  const [out, count] = process.argv.slice(2);
  if (!out) {
    console.error('usage: ccd_targets.mjs OUT.json [COUNT]');
    process.exit(2);
  }
  writeFileSync(out, `${JSON.stringify(makeTargets(count ? Number(count) : 200))}\n`);
}
