// keyframes.test.mjs - `bvhd keyframes` and the walk it authors (clips/walk.*).
//
// The walk is checked as a walk, from `bvhd fk` positions: the root moves
// on along +Z, the feet take turns in front, the lower foot is on the
// ground every frame and does not slide while planted, knees bend in swing,
// arms swing against the legs, and the clip loops.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const bin = process.env.BVHD_BIN || path.join(root, 'build', 'bvhd');
const walkSpec = path.join(root, 'clips', 'walk.keys.json');
const walkBvh = path.join(root, 'clips', 'walk.bvh');

function run(args) {
  const result = spawnSync(bin, args, { maxBuffer: 1 << 28 });
  if (result.error) throw result.error;
  return { status: result.status, stdout: result.stdout.toString(), stderr: result.stderr.toString() };
}

function runJson(args) {
  const result = run(args);
  assert.equal(result.status, 0, `bvhd ${args.join(' ')}: ${result.stderr}`);
  return JSON.parse(result.stdout);
}

// A fresh temporary folder, removed when the test ends.
function scratch(t) {
  const dir = mkdtempSync(path.join(tmpdir(), 'bvhd-keyframes-'));
  t.after(() => rmSync(dir, { recursive: true, force: true }));
  return dir;
}

const spec = JSON.parse(readFileSync(walkSpec, 'utf8'));

// ---- the committed clip -------------------------------------------------------

test('clips/walk.bvh is exactly what clips/walk.keys.json produces', (t) => {
  const out = path.join(scratch(t), 'walk.bvh');
  const summary = runJson(['keyframes', walkSpec, out]);
  const produced = readFileSync(out);
  const committed = readFileSync(walkBvh);
  assert.equal(summary.written, out);
  assert.equal(summary.bytes, produced.length);
  assert.equal(summary.frames, spec.fps * spec.duration);
  assert.ok(produced.equals(committed),
    'clips/walk.bvh differs from what the spec produces: regenerate it with ' +
    '`bvhd keyframes clips/walk.keys.json clips/walk.bvh`');
});

test('bvhd info shows a humanoid of sensible size and timing', () => {
  const info = runJson(['info', walkBvh]);
  assert.ok(info.height >= 150 && info.height <= 200, `height ${info.height}`);
  assert.ok(Math.abs(info.fps - 30) < 1e-6, `fps ${info.fps}`);
  assert.equal(info.frames, Math.round(spec.fps * spec.duration));
  assert.ok(Math.abs(info.duration - spec.duration) < 1e-6);
  assert.deepEqual(info.warnings, []);
  const names = info.joints.map((j) => j.name);
  for (const side of ['Left', 'Right']) {
    for (const part of ['UpLeg', 'Leg', 'Foot', 'ToeBase', 'Shoulder', 'Arm', 'ForeArm', 'Hand']) {
      assert.ok(names.includes(side + part), `missing ${side + part}`);
    }
  }
  for (const name of ['Hips', 'Spine', 'Neck', 'Head', 'Head_end']) assert.ok(names.includes(name));
  const ends = info.joints.filter((j) => j.end_site).length;
  assert.equal(ends, 5); // head, two hands, two toes
});

// ---- the walk, from forward kinematics ------------------------------------------

const fk = runJson(['fk', walkBvh]);
const joint = Object.fromEntries(fk.joints.map((name, i) => [name, i]));
const frames = fk.frames.map((f) => f.positions);
const count = frames.length;
const at = (k, name) => frames[k][joint[name]];
const footJoints = (side) => [`${side}Foot`, `${side}ToeBase`, `${side}ToeBase_end`];
const horizontal = (a, b) => Math.hypot(a[0] - b[0], a[2] - b[2]);

test('the root moves steadily along +Z, bobbing a little', () => {
  const steps = [];
  for (let k = 1; k < count; k++) steps.push(at(k, 'Hips')[2] - at(k - 1, 'Hips')[2]);
  const mean = steps.reduce((a, b) => a + b, 0) / steps.length;
  assert.ok(mean > 2 && mean < 8, `mean advance ${mean} cm per frame`); // 0.6 .. 2.4 m/s
  for (const step of steps) assert.ok(step > 0.5 * mean && step < 1.5 * mean, `step ${step}`);
  const xs = frames.map((_, k) => at(k, 'Hips')[0]);
  const ys = frames.map((_, k) => at(k, 'Hips')[1]);
  assert.ok(Math.max(...xs.map(Math.abs)) < 5, 'the root stays near x = 0');
  const bob = Math.max(...ys) - Math.min(...ys);
  assert.ok(bob > 0.5 && bob < 6, `pelvis bob ${bob} cm`);
});

test('the feet take turns in front, each at least twice', () => {
  const ahead = [];
  for (let k = 0; k < count; k++) {
    const d = at(k, 'LeftToeBase')[2] - at(k, 'RightToeBase')[2];
    if (Math.abs(d) < 20) continue;
    const side = d > 0 ? 'L' : 'R';
    if (ahead[ahead.length - 1] !== side) ahead.push(side);
  }
  assert.ok(ahead.filter((s) => s === 'L').length >= 2, ahead.join(''));
  assert.ok(ahead.filter((s) => s === 'R').length >= 2, ahead.join(''));
});

test('the lower foot is on the ground in every frame, never far below it', () => {
  for (let k = 0; k < count; k++) {
    const heights = ['Left', 'Right'].flatMap((s) => footJoints(s).map((n) => at(k, n)[1]));
    const lowest = Math.min(...heights);
    assert.ok(lowest < 2 && lowest > -1, `frame ${k}: lowest foot point at ${lowest} cm`);
  }
});

test('a planted foot does not slide', () => {
  for (const side of ['Left', 'Right']) {
    let planted = 0;
    for (let k = 1; k < count; k++) {
      const a = at(k - 1, `${side}ToeBase`), b = at(k, `${side}ToeBase`);
      if (a[1] > 1 || b[1] > 1) continue;
      planted++;
      const slide = horizontal(a, b);
      assert.ok(slide < 1.5, `${side} foot slides ${slide} cm between frames ${k - 1} and ${k}`);
    }
    // about half of a walk cycle is stance: the check must not be empty
    assert.ok(planted > 0.35 * count, `${side} foot planted in only ${planted} frame pairs`);
  }
});

function angleDeg(a, b, c) { // the angle at b between b->a and b->c
  const u = [a[0] - b[0], a[1] - b[1], a[2] - b[2]], v = [c[0] - b[0], c[1] - b[1], c[2] - b[2]];
  const dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
  return Math.acos(Math.max(-1, Math.min(1, dot / (Math.hypot(...u) * Math.hypot(...v))))) * 180 / Math.PI;
}

test('knees bend in swing and straighten in stance; arms swing against the legs', () => {
  for (const side of ['Left', 'Right']) {
    const flexion = frames.map((_, k) =>
      180 - angleDeg(at(k, `${side}UpLeg`), at(k, `${side}Leg`), at(k, `${side}Foot`)));
    assert.ok(Math.max(...flexion) > 40, `${side} knee bends at most ${Math.max(...flexion)}`);
    assert.ok(Math.min(...flexion) < 20, `${side} knee never straighter than ${Math.min(...flexion)}`);
  }
  // left hand ahead of the right while the right foot is ahead of the left
  let agree = 0, counted = 0;
  for (let k = 0; k < count; k++) {
    const feet = at(k, 'RightToeBase')[2] - at(k, 'LeftToeBase')[2];
    const hands = at(k, 'LeftHand')[2] - at(k, 'RightHand')[2];
    if (Math.abs(feet) < 20) continue;
    counted++;
    if (Math.sign(feet) === Math.sign(hands)) agree++;
  }
  assert.ok(counted > 0 && agree / counted > 0.9, `arms agree in ${agree} of ${counted} frames`);
});

test('the clip loops: the last frame steps into the first like any other frame', () => {
  const period = spec.cycle.period;
  const periodFrames = Math.round(period * spec.fps);
  const cycles = spec.duration / period;
  const advance = spec.cycle.advance.map((a) => a * cycles); // root gain over the clip
  let largestStep = 0;
  for (let k = 1; k < count; k++) {
    for (let j = 0; j < fk.joints.length; j++) {
      largestStep = Math.max(largestStep, Math.hypot(...[0, 1, 2].map((c) => frames[k][j][c] - frames[k - 1][j][c])));
    }
  }
  for (let j = 0; j < fk.joints.length; j++) {
    const first = frames[0][j], last = frames[count - 1][j];
    const seam = [0, 1, 2].map((c) => first[c] + advance[c] - last[c]);
    // the same step one period into the clip
    const inside = [0, 1, 2].map((c) => frames[periodFrames][j][c] - frames[periodFrames - 1][j][c]);
    for (let c = 0; c < 3; c++) {
      assert.ok(Math.abs(seam[c] - inside[c]) < 1e-3,
        `${fk.joints[j]}: seam step ${seam} differs from ${inside}`);
    }
    assert.ok(Math.hypot(...seam) <= largestStep + 1e-9);
  }
});

// ---- the command on small specs -------------------------------------------------

const tinySpec = () => ({
  fps: 10,
  duration: 1,
  joints: [
    { name: 'Hips', parent: null, offset: [0, 0, 0],
      channels: ['Xposition', 'Yposition', 'Zposition', 'Zrotation', 'Xrotation', 'Yrotation'] },
    { name: 'Leg', parent: 'Hips', offset: [0, -10, 0],
      channels: ['Zrotation', 'Xrotation', 'Yrotation'], end: [0, -10, 0] },
  ],
  keys: {
    Hips: [{ t: 0, position: [0, 20, 0] }, { t: 1, position: [0, 20, 10] }],
    Leg: [{ t: 0, rotation: [0, 0, 0] }, { t: 0.5, rotation: [0, 90, 0] }],
  },
});

function writeSpec(dir, value, name = 'spec.json') {
  const file = path.join(dir, name);
  writeFileSync(file, typeof value === 'string' ? value : JSON.stringify(value, null, 1));
  return file;
}

// MOTION rows of a BVH text as arrays of numbers.
function motionRows(text) {
  const lines = text.split('\n');
  const start = lines.indexOf('MOTION') + 3;
  return lines.slice(start).filter((l) => l.length).map((l) => l.split(' ').map(Number));
}

test('keys are slerped, held after the last key and the End Site is written', (t) => {
  const dir = scratch(t);
  const out = path.join(dir, 'tiny.bvh');
  const summary = runJson(['keyframes', writeSpec(dir, tinySpec()), out]);
  assert.deepEqual(summary, { written: out, frames: 10, joints: 3, bytes: summary.bytes });
  const text = readFileSync(out, 'utf8');
  assert.match(text, /JOINT Leg\n\t\{\n\t\tOFFSET 0 -10 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tEnd Site/);
  const rows = motionRows(text);
  assert.equal(rows.length, 10);
  assert.deepEqual(rows[0], [0, 20, 0, 0, 0, 0, 0, 0, 0]);
  assert.deepEqual(rows[2], [0, 20, 2, 0, 0, 0, 0, 36, 0]); // 0.2 s: 2/5 of 90 degrees
  assert.deepEqual(rows[5], [0, 20, 5, 0, 0, 0, 0, 90, 0]);
  assert.deepEqual(rows[9], [0, 20, 9, 0, 0, 0, 0, 90, 0]); // held after 0.5 s
  const info = runJson(['info', out]);
  assert.deepEqual(info.joints.map((j) => j.name), ['Hips', 'Leg', 'Leg_end']);
});

test('a cycle repeats the keys and moves the root on', (t) => {
  const dir = scratch(t);
  const value = tinySpec();
  value.duration = 2;
  value.cycle = { period: 1, advance: [0, 0, 50] };
  value.keys.Hips = [{ t: 0, position: [0, 20, 0] }];
  value.keys.Leg = [{ t: 0, rotation: [0, -30, 0] }, { t: 0.5, rotation: [0, 30, 0] }];
  const out = path.join(dir, 'cycle.bvh');
  runJson(['keyframes', writeSpec(dir, value), out]);
  const rows = motionRows(readFileSync(out, 'utf8'));
  assert.equal(rows.length, 20);
  for (let k = 0; k < 10; k++) {
    assert.deepEqual(rows[k + 10].slice(3), rows[k].slice(3), `frame ${k + 10} repeats frame ${k}`);
    assert.ok(Math.abs(rows[k][2] - 5 * k) < 1e-9, `root z at frame ${k}`);
    assert.ok(Math.abs(rows[k + 10][2] - rows[k][2] - 50) < 1e-9);
  }
  assert.ok(Math.abs(rows[7][7] - 6) < 1e-9, 'back from 30 towards -30 degrees, 2/5 of the way');
});

const badSpecs = [
  ['no fps', (s) => { delete s.fps; }, '$.fps'],
  ['both duration and frames', (s) => { s.frames = 10; }, '$.frames'],
  ['a duration that is not whole frames', (s) => { s.duration = 1.05; }, '$.duration'],
  ['a misspelt field', (s) => { s.joints[0].ofset = [0, 0, 0]; }, '$.joints[0].ofset'],
  ['an offset that is not numbers', (s) => { s.joints[1].offset[2] = 'x'; }, '$.joints[1].offset[2]'],
  ['an unknown channel', (s) => { s.joints[1].channels[0] = 'Zrot'; }, '$.joints[1].channels[0]'],
  ['a parent listed later', (s) => { s.joints[1].parent = 'Leg'; }, '$.joints[1].parent'],
  ['two joints of one name', (s) => { s.joints.push({ ...s.joints[1], parent: 'Hips', end: undefined }); },
    '$.joints[2].name'],
  ['a child of a joint with an End Site', (s) => {
    s.joints.push({ name: 'Foot', parent: 'Leg', offset: [0, -5, 0], channels: [] });
  }, '$.joints[2].parent'],
  ['keys of an unknown joint', (s) => { s.keys.Arm = []; }, '$.keys.Arm'],
  ['keys of an End Site', (s) => { s.keys.Leg_end = []; }, '$.keys.Leg_end'],
  ['two angles for three rotation channels', (s) => { s.keys.Leg[0].rotation = [1, 2]; },
    '$.keys.Leg[0].rotation'],
  ['a position for a joint without position channels', (s) => { s.keys.Leg[1].position = [0, 0, 0]; },
    '$.keys.Leg[1].position'],
  ['key times that do not increase', (s) => { s.keys.Leg[1].t = 0; }, '$.keys.Leg[1].t'],
  ['a key outside the cycle', (s) => { s.cycle = { period: 0.4 }; }, '$.keys.Hips[1].t'],
  ['a key with neither rotation nor position', (s) => { s.keys.Leg[1] = { t: 2 }; }, '$.keys.Leg[1]'],
  ['a cycle without a period', (s) => { s.cycle = { advance: [0, 0, 1] }; }, '$.cycle.period'],
  ['decimals out of range', (s) => { s.decimals = 16; }, '$.decimals'],
  ['an odd joint name in keys', (s) => { s.keys['no such'] = []; }, '$.keys["no such"]'],
];

for (const [what, change, where] of badSpecs) {
  test(`a spec with ${what} fails with status 2 naming ${where}`, (t) => {
    const dir = scratch(t);
    const value = tinySpec();
    change(value);
    const file = writeSpec(dir, value);
    const out = path.join(dir, 'out.bvh');
    const result = run(['keyframes', file, out]);
    assert.equal(result.status, 2, result.stderr);
    assert.ok(result.stderr.startsWith(`${file}: ${where}: `), result.stderr);
    assert.equal(result.stdout, '');
    assert.throws(() => readFileSync(out), 'nothing is written');
  });
}

test('JSON syntax errors name the line; usage errors and --help', (t) => {
  const dir = scratch(t);
  const file = writeSpec(dir, '{\n  "fps": 30,\n  "duration": 4,,\n}\n');
  const result = run(['keyframes', file, path.join(dir, 'out.bvh')]);
  assert.equal(result.status, 2);
  assert.match(result.stderr, new RegExp(`^${file.replace(/[.*+?^${}()|[\]\\]/g, '\\$&')}:3: `));
  assert.equal(run(['keyframes', path.join(dir, 'missing.json'), path.join(dir, 'o.bvh')]).status, 2);
  assert.equal(run(['keyframes', file]).status, 2);
  assert.equal(run(['keyframes', '--bogus', file, 'o.bvh']).status, 2);
  const help = run(['keyframes', '--help']);
  assert.equal(help.status, 0);
  assert.match(help.stdout, /usage: bvhd keyframes SPEC\.json OUT\.bvh/);
  assert.match(help.stdout, /docs\/KEYFRAMES\.md/);
});
