// ik_body_root.test.mjs - IK's space "root" on a rig with a reference root
// (src/core/rig.h, rig_body_root): on the shared Bandai Namco walk,
// joint_Root stays at the origin while Hips walks from z = -407 to 345, so
// "root" means the Hips' frame. Through POST /ik (the world target the
// solver used is P_hips + Q_hips · target on every frame) and the stream
// (a hand target given once stays beside the hips on every frame while the
// clip plays). The corpus is linked into a temporary clips folder, never
// copied.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync, rmSync, symlinkSync, writeFileSync } from 'node:fs';
import path from 'node:path';
import WebSocket from 'ws';
import { projectRoot, sharedCorpus, tempDir } from './helpers.mjs';
import { fetchWithTimeout, startServer, stopAll } from './server.mjs';

const BANDAI = 'bandainamco1_walk_normal_001';
const corpus = sharedCorpus();

// q = [x, y, z, w] applied to v, and its inverse
const rotate = (q, v) => {
  const [x, y, z, w] = q;
  const t = [2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])];
  return [v[0] + w * t[0] + y * t[2] - z * t[1], v[1] + w * t[1] + z * t[0] - x * t[2], v[2] + w * t[2] + x * t[1] - y * t[0]];
};
const unrotate = (q, v) => rotate([-q[0], -q[1], -q[2], q[3]], v);
const sub = (a, b) => a.map((x, i) => x - b[i]);
const dist = (a, b) => Math.hypot(...sub(a, b));

describe('IK space "root" follows the body root of a Bandai Namco walk', { skip: corpus.skip }, () => {
  let server, wsPort, dir, info;
  const joint = (name) => info.joints.findIndex((j) => j.name === name);
  const getJson = async (url) => {
    const response = await fetchWithTimeout(`${server.base}${url}`);
    assert.equal(response.status, 200, url);
    return response.json();
  };
  const postIk = async (body) => {
    const response = await fetchWithTimeout(`${server.base}/ik`, {
      method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ clip: BANDAI, ...body }),
    });
    const result = await response.json();
    assert.equal(response.status, 200, JSON.stringify(result));
    return result;
  };

  before(async () => {
    dir = tempDir('bvhd-body-root-');
    const clips = path.join(dir, 'clips');
    mkdirSync(clips);
    symlinkSync(path.join(corpus.dir, `${BANDAI}.bvh`), path.join(clips, `${BANDAI}.bvh`));
    const config = path.join(dir, 'bvhd.json');
    writeFileSync(config, JSON.stringify({ access_log: false }));
    server = await startServer({ args: ['--config', config, '--clips', clips, '--port', '0', '--ws-port', '0'], cwd: dir });
    wsPort = Number(server.log().match(/streaming on ws:\/\/127\.0\.0\.1:(\d+)\/stream/)[1]);
    info = await getJson(`/clips/${BANDAI}`);
  });
  after(async () => {
    await stopAll();
    if (dir) rmSync(dir, { recursive: true, force: true });
  });

  test('GET /clips/{id} names Hips, not the still joint_Root, as the body', async () => {
    assert.equal(info.joints[0].name, 'joint_Root');
    assert.equal(info.body, 'Hips');
  });

  // The left hand's position at frame 0, in the hips' frame, moved 4 units
  // up: a target the arm reaches on every frame.
  const handTarget = async () => {
    const f0 = (await getJson(`/clips/${BANDAI}/frames/0`));
    const hips = joint('Hips'), hand = joint('Hand_L');
    const local = unrotate(f0.orientations[hips], sub(f0.positions[hand], f0.positions[hips]));
    return [local[0], local[1] + 4, local[2]];
  };

  test('POST /ik: the world target is P_hips + Q_hips · target on every frame, and it is reached', async () => {
    const target = await handTarget();
    const hips = joint('Hips'), hand = joint('Hand_L');
    const worlds = [];
    for (const frame of [0, 60, 120, 194]) {
      const result = await postIk({ frame, start: 'UpperArm_L', end: 'Hand_L', target, space: 'root', solver: 'fabrik', iterations: 100, limits: 'none' });
      const pose = await getJson(`/clips/${BANDAI}/frames/${frame}`);
      const expected = pose.positions[hips].map((p, a) => p + rotate(pose.orientations[hips], target)[a]);
      // GET …/frames prints json_precision digits: 1e-4 at 400 units
      assert.ok(dist(result.target, expected) < 1e-4, `frame ${frame}: target ${result.target} vs ${expected}`);
      assert.equal(result.reached, true, `frame ${frame}: error ${result.error}`);
      // the solved hand sits at the target in the solved pose's hips frame
      const solved = result.frame;
      const inHips = unrotate(solved.orientations[hips], sub(solved.positions[hand], solved.positions[hips]));
      assert.ok(dist(inHips, target) <= result.tolerance + 1e-6, `frame ${frame}: hand ${inHips} vs ${target}`);
      worlds.push(result.target);
    }
    // it travelled with the walk: the clip's root frame (the origin) would not have
    assert.ok(dist(worlds[0], worlds[3]) > 300, `the target moved ${dist(worlds[0], worlds[3])} units`);
  });

  test('the stream: a hand target in root space stays beside the hips while the clip plays', async () => {
    const target = await handTarget();
    const hips = joint('Hips'), hand = joint('Hand_L');
    const ws = new WebSocket(`ws://127.0.0.1:${wsPort}/stream`, 'bvhd.v1');
    const frames = [];
    const errors = [];
    try {
      await new Promise((resolve, reject) => {
        const timer = setTimeout(() => reject(new Error('no hello within 5 s')), 5000);
        ws.on('message', (data, binary) => {
          if (binary) return;
          const m = JSON.parse(data.toString('utf8'));
          if (m.type === 'hello') { clearTimeout(timer); resolve(); }
          if (m.type === 'frame' && m.ik) frames.push(m);
          if (m.type === 'error') errors.push(m);
        });
        ws.on('error', reject);
      });
      ws.send(JSON.stringify({ type: 'subscribe', clip: BANDAI, fps: 30, speed: 2 }));
      ws.send(JSON.stringify({ type: 'ik', start: 'UpperArm_L', end: 'Hand_L', target, space: 'root', solver: 'fabrik', iterations: 100, limits: 'none' }));
      const began = Date.now();
      while (frames.length < 40 && Date.now() - began < 10000 && errors.length === 0) await new Promise((r) => setTimeout(r, 50));
    } finally {
      ws.close();
    }
    assert.deepEqual(errors, []);
    assert.ok(frames.length >= 40, `${frames.length} frames with IK`);
    let worst = 0;
    for (const f of frames) {
      const inHips = unrotate(f.orientations[hips], sub(f.positions[hand], f.positions[hips]));
      worst = Math.max(worst, dist(inHips, target));
    }
    const travelled = dist(frames[0].positions[hips], frames[frames.length - 1].positions[hips]);
    assert.ok(travelled > 100, `the hips moved ${travelled} units`);
    // the solver's tolerance is 1e-3 × the arm's length (about 0.05)
    assert.ok(worst < 0.1, `the hand left its place beside the hips by ${worst}`);
  });
});
