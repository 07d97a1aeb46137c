// stream.test.mjs - the WebSocket pose stream (ws://…/stream, bvhd.v1)
// against the real daemon.
//
// Daemons run on free loopback ports over temporary clips directories (a
// copy of clips/walk.bvh: 30 fps, 120 frames, 27 joints, plus clips written
// here). Every message of docs/STREAM.md is driven with the `ws` client;
// streamed poses are compared with what the HTTP API serves for the same
// frame or time. Timing tolerances are for a 2-core machine running the
// sanitized build. Every wait is bounded; daemons and sockets are closed in
// `after` hooks, so a failure never leaves one behind.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { setTimeout as sleep } from 'node:timers/promises';
import WebSocket from 'ws';
import { projectRoot, tinyBvh } from './helpers.mjs';
import { fetchWithTimeout, stopAll } from './server.mjs';
import { closeAllClients, isControl, isError, isFrame, startStreamDaemon, StreamClient } from './stream_client.mjs';

const TOKEN = 'e2e-stream-token-0123456789';
const WALK = { id: 'walk', fps: 30, frames: 120, joints: 27, duration: 4 };
const FRAME_S = 1 / WALK.fps;

// ---- clips written here ----------------------------------------------------

// A wide skeleton: a root with `children` joints, each with an End Site
// (2 × children + 1 joints), `frames` frames of 1/240 s. At 1001 joints one
// JSON frame is about 50 KB, so a client that stops reading fills the
// socket buffers in well under a second at 240 fps.
function wideBvh(children = 500, frames = 2) {
  const lines = ['HIERARCHY', 'ROOT Root', '{', '  OFFSET 0 0 0',
    '  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation'];
  for (let i = 0; i < children; i++) {
    lines.push(`  JOINT J${i}`, '  {', `    OFFSET ${i % 10} ${1 + (i % 7)} ${i % 5}`,
      '    CHANNELS 3 Zrotation Xrotation Yrotation', '    End Site', '    {', '      OFFSET 0 1 0',
      '    }', '  }');
  }
  lines.push('}', 'MOTION', `Frames: ${frames}`, 'Frame Time: 0.004166666666666667');
  for (let f = 0; f < frames; f++) {
    const row = [f, 0, 0, 0, 0, 0];
    for (let i = 0; i < children; i++) row.push((f * 7 + i) % 90, 0, 0);
    lines.push(row.join(' '));
  }
  return `${lines.join('\n')}\n`;
}

// Three joints, two frames of 0.5 s (a 1 s loop): served as 'tiny', and what
// a clip is replaced with while streamed.
const tinyText = tinyBvh([
  [0, 10, 0, 0, 0, 0, 0, 0, 0],
  [1, 10, 0, 90, 0, 0, 0, 0, 0],
]);

// ---- the daemon ------------------------------------------------------------

// Daemons of stream_client.mjs's startStreamDaemon; their directories are
// removed by removeTempDirs() (call it once the daemon is gone).
const tempDirs = [];

function removeTempDirs() {
  for (const dir of tempDirs.splice(0)) rmSync(dir, { recursive: true, force: true });
}

function startDaemon({ config = {}, env = {}, extraClips = {} } = {}) {
  return startStreamDaemon({ prefix: 'bvhd-stream-', tempDirs, config, env, extraClips });
}

// The daemons with a preloaded shim run the release build (a sanitizer
// runtime must come first in the preload order).
const releaseBin = process.env.BVHD_RELEASE_BIN || path.join(projectRoot, 'build', 'bvhd');

// A shared library built by cc from the C source `lines`, in a new
// temporary directory, for LD_PRELOAD: its path.
function preloadShim(name, lines) {
  const dir = mkdtempSync(path.join(os.tmpdir(), `bvhd-${name}-`));
  tempDirs.push(dir);
  const source = path.join(dir, `${name}.c`), library = path.join(dir, `${name}.so`);
  writeFileSync(source, [...lines, ''].join('\n'));
  execFileSync('cc', ['-shared', '-fPIC', '-o', library, source]);
  return library;
}

// A release-build daemon with `shim` preloaded (more startStreamDaemon options in `more`).
function startPreloaded(shim, more = {}) {
  return startStreamDaemon({ prefix: 'bvhd-stream-', tempDirs, bin: releaseBin,
    env: { LD_PRELOAD: shim }, ...more });
}

// Stop a daemon with SIGTERM and check it went cleanly: exit 0, no
// sanitizer report, no crash.
async function stopCleanly(server, ms = 15000) {
  const { code, signal, log } = await server.stop(ms);
  assert.equal(signal, null, `bvhd died of ${signal}:\n${log}`);
  assert.equal(code, 0, `bvhd exited ${code}:\n${log}`);
  assert.doesNotMatch(log, /AddressSanitizer|LeakSanitizer|runtime error:/, log);
  assert.match(log, /bvhd: stopped/);
}

async function getJson(server, url) {
  const response = await fetchWithTimeout(`${server.base}${url}`);
  assert.equal(response.status, 200, `GET ${url}: ${response.status}`);
  return response.json();
}

async function getMetrics(server) {
  const response = await fetchWithTimeout(`${server.base}/metrics`);
  assert.equal(response.status, 200);
  return response.text();
}

// Value of one sample line `name{labels} value` (labels text as written,
// without braces; '' for none), or undefined.
function metric(text, name, labels = '') {
  const key = labels ? `${name}{${labels}}` : name;
  for (const line of text.split('\n')) {
    if (line.startsWith(`${key} `)) return Number(line.slice(key.length + 1));
  }
  return undefined;
}

// {id: {sent, dropped}} of the per-client stream counters in /metrics.
function clientCounters(text) {
  const out = {};
  for (const m of text.matchAll(/^bvhd_websocket_client_frames_(sent|dropped)\{client="(\d+)"\} (\d+)$/gm)) {
    out[m[2]] ??= {};
    out[m[2]][m[1]] = Number(m[3]);
  }
  return out;
}

// Poll until check() is truthy (returns its value) or fail after ms.
async function eventually(check, ms, what) {
  const deadline = Date.now() + ms;
  let last;
  for (;;) {
    last = await check();
    if (last) return last;
    // `what` may be a function, for a message that says what the last check saw
    if (Date.now() > deadline) assert.fail(`${typeof what === 'function' ? what() : what}: not within ${ms} ms (last: ${JSON.stringify(last)})`);
    await sleep(50);
  }
}

// ---- frames ------------------------------------------------------------------

// A binary frame: "BVHS", u32 version, u32 frame, u32 joints, f64 t,
// u32 flags | iterations << 16, f32 IK error, then float32 positions and,
// in version 2, float32 orientations [x, y, z, w]; with IK, the float32
// trace (one error per iteration).
function parseBinaryFrame(buffer) {
  assert.ok(buffer.length >= 32, `binary frame of ${buffer.length} bytes`);
  assert.equal(buffer.toString('latin1', 0, 4), 'BVHS');
  const version = buffer.readUInt32LE(4);
  assert.ok(version === 1 || version === 2, `version ${version}`);
  const joints = buffer.readUInt32LE(12);
  const perJoint = version === 2 ? 28 : 12;
  const word = buffer.readUInt32LE(24);
  const traced = word & 1 ? word >>> 16 : 0;
  const body = 32 + joints * perJoint;
  assert.equal(buffer.length, body + traced * 4, `binary v${version} frame length = 32 + joints × ${perJoint} + 4 × trace`);
  const trace = Array.from({ length: traced }, (_, i) => buffer.readFloatLE(body + i * 4));
  const positions = [];
  const orientations = [];
  for (let j = 0; j < joints; j++) {
    positions.push([0, 1, 2].map((a) => buffer.readFloatLE(32 + (j * 3 + a) * 4)));
    if (version === 2) orientations.push([0, 1, 2, 3].map((a) => buffer.readFloatLE(32 + joints * 12 + (j * 4 + a) * 4)));
  }
  return {
    version, frame: buffer.readUInt32LE(8), joints, t: buffer.readDoubleLE(16),
    flags: word & 0xffff, iterations: word >>> 16, ikError: buffer.readFloatLE(28), positions, orientations, trace,
  };
}

const distance = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);

function assertPositionsClose(actual, expected, tolerance, what) {
  assert.equal(actual.length, expected.length, `${what}: joint count`);
  for (let j = 0; j < expected.length; j++) {
    for (let a = 0; a < 3; a++) {
      const scale = Math.max(1, Math.abs(expected[j][a]));
      assert.ok(Math.abs(actual[j][a] - expected[j][a]) <= tolerance * scale,
        `${what}: joint ${j} axis ${a}: ${actual[j][a]} vs ${expected[j][a]}`);
    }
  }
}

// Frames that arrived in [start, start + ms) (arrival times in ms).
const framesIn = (frames, start, ms) => frames.filter((f) => f.at >= start && f.at < start + ms);

// A new client of `server` subscribed with `subscribe` (walk at its 30 fps
// unless told), kept 2.3 s: its first 2 s have 60 ± 3 frames, 90 % of them
// within one frame time of their schedule (t: JSON's field, or the binary
// frame's f64 at byte 16).
async function expectFramesOnSchedule(server, subscribe = { clip: 'walk' }) {
  const client = await StreamClient.open(server.wsPort);
  const reply = await client.subscribe(subscribe);
  await sleep(2300);
  client.close();
  const frames = framesIn(client.messages.filter(isFrame), reply.at, 2000);
  assert.ok(Math.abs(frames.length - 60) <= 3, `${frames.length} frames in 2 s, want 60 ± 3`);
  const tOf = (m) => (m.binary ? m.binary.readDoubleLE(16) : m.t);
  const onTime = frames.filter((f) => Math.abs((f.at - reply.at) / 1000 - tOf(f)) < FRAME_S).length;
  assert.ok(onTime >= frames.length * 0.9, `${onTime} of ${frames.length} frames within one frame time of schedule`);
}

// ---- tests -------------------------------------------------------------------

describe('stream: one daemon over walk.bvh (and a wide clip)', () => {
  let server;
  let walkFrames; // GET /clips/walk/frames: every FRAME
  let walkInfo;   // GET /clips/walk
  const joint = (name) => {
    const index = walkInfo.joints.findIndex((j) => j.name === name);
    assert.ok(index >= 0, `no joint ${name}`);
    return index;
  };

  before(async () => {
    server = await startDaemon({
      env: { BVHD_ADMIN_TOKEN: TOKEN },
      extraClips: { wide: wideBvh(), tiny: tinyText },
    });
    walkInfo = await getJson(server, '/clips/walk');
    walkFrames = (await getJson(server, '/clips/walk/frames')).frames;
    assert.equal(walkFrames.length, WALK.frames);
  });
  after(async () => {
    closeAllClients();
    await stopAll();
    removeTempDirs();
  });

  test('every stream thread sends its batches through io_uring, where the kernel allows it', async (t) => {
    const text = await getMetrics(server);
    const threads = metric(text, 'bvhd_websocket_io_uring_threads');
    const refused = /bvhd: streams: io_uring is not available: ([^;]*);/.exec(server.log());
    if (refused) {
      assert.equal(threads, 0);
      t.skip(`this kernel refuses io_uring (${refused[1]}): frames are sent one by one`);
      return;
    }
    assert.equal(threads, Math.min(os.cpus().length, 64), 'threads sending through io_uring (ws_threads 0: one per core)');
    assert.match(text, /^# TYPE bvhd_websocket_short_sends_total counter$/m);
  });

  test('hello: the first message names the server, protocol and clips; /stream-info agrees', async () => {
    const info = await getJson(server, '/stream-info');
    assert.deepEqual(info, { port: server.wsPort, path: '/stream', protocol: 'bvhd.v1', url: null });
    const client = await StreamClient.open(server.wsPort);
    assert.equal(client.ws.protocol, 'bvhd.v1');
    const hello = client.messages[0];
    assert.equal(hello.type, 'hello');
    assert.equal(hello.server, 'bvhd');
    assert.equal(hello.protocol, 'bvhd.v1');
    assert.match(hello.version, /^\d+\.\d+\.\d+/);
    assert.deepEqual([...hello.clips].sort(), ['tiny', 'walk', 'wide']);
    // no frames without a subscription
    await sleep(300);
    assert.equal(client.messages.filter(isFrame).length, 0);
    client.close();
  });

  test('a client offering no subprotocol is served bvhd.v1; one offering only another is refused', async () => {
    const plain = await StreamClient.open(server.wsPort, { protocol: null });
    assert.equal(plain.messages[0].type, 'hello');
    plain.close();
    await assert.rejects(StreamClient.open(server.wsPort, { protocol: 'other.v9' }));
  });

  test('paths other than /stream are refused', async () => {
    for (const urlPath of ['/', '/other', '/stream/x', '/streams', '/clips/walk']) {
      await assert.rejects(StreamClient.open(server.wsPort, { path: urlPath }), `${urlPath} upgraded`);
    }
    // a query string does not change the path
    const client = await StreamClient.open(server.wsPort, { path: '/stream?v=1' });
    assert.equal(client.messages[0].type, 'hello');
    client.close();
  });

  test('subscribe: 30 fps for 2 s gives 60 ± 3 frames on a monotonic schedule', async () => {
    const client = await StreamClient.open(server.wsPort);
    const reply = await client.subscribe({ clip: 'walk' });
    const { at, sentAt, ...fields } = reply;
    assert.ok(at >= sentAt);
    assert.deepEqual(fields, { type: 'subscribed', clip: 'walk', fps: 30, live: false, format: 'json', joints: 27 });
    await sleep(2300);
    client.close();
    const frames = framesIn(client.messages.filter(isFrame), reply.at, 2000);
    assert.ok(Math.abs(frames.length - 60) <= 3, `${frames.length} frames in 2 s, want 60 ± 3`);
    // frame k carries t = k / 30: increasing multiples of the frame time,
    // each arriving close to its due time (subscribe + t)
    let onTime = 0;
    frames.forEach((f, i) => {
      assert.equal(f.type, 'frame');
      assert.equal(f.clip, 'walk');
      const k = f.t * WALK.fps;
      assert.ok(Math.abs(k - Math.round(k)) < 1e-4, `t ${f.t} is not a multiple of 1/30`);
      if (i > 0) assert.ok(f.t > frames[i - 1].t, `t went ${frames[i - 1].t} → ${f.t}`);
      assert.equal(f.frame, Math.round(k) % WALK.frames);
      assert.ok(Math.abs(f.time - f.t) < 1e-6);
      if (Math.abs((f.at - reply.at) / 1000 - f.t) < FRAME_S) onTime++;
    });
    assert.ok(onTime >= frames.length * 0.9, `${onTime} of ${frames.length} frames within one frame time of schedule`);
    assert.ok(frames.at(-1).t >= 1.9, `the schedule fell behind: last t ${frames.at(-1).t} after 2 s`);
  });

  test('no drift: 60 fps for 10 s gives 600 ± 2 frames, the last due at 9.983 s', async () => {
    const client = await StreamClient.open(server.wsPort);
    const reply = await client.subscribe({ clip: 'walk', fps: 60 });
    await sleep(10300);
    client.close();
    const frames = client.messages.filter(isFrame);
    assert.ok(frames.length > 0);
    // count from the first frame's arrival, so connection set-up does not count
    const first = frames[0].at;
    const inWindow = frames.filter((f) => f.at >= first && f.at < first + 10000);
    assert.ok(Math.abs(inWindow.length - 600) <= 2, `${inWindow.length} frames in 10 s at 60 fps, want 600 ± 2`);
    // frame k shows t = k / 60 (the walk clip loops every 4 s)
    const last = inWindow.at(-1);
    const k = Math.round((last.at - first) / 1000 * 60);
    const off = Math.abs(last.t - ((k / 60) % WALK.duration)) % WALK.duration;
    assert.ok(Math.min(off, WALK.duration - off) < 0.05, `last frame t ${last.t}, due ${k / 60}`);
    assert.ok(reply.at <= first);
  });

  test('streamed frames equal GET /clips/walk/frames/{n}', async () => {
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk', from: 1 });
    await sleep(500);
    client.close();
    const frames = client.messages.filter(isFrame);
    assert.ok(frames.length >= 10);
    assert.ok(Math.abs(frames[0].t - 1) < 1e-6, `"from": 1 starts at t 1, got ${frames[0].t}`);
    for (const f of frames.slice(0, 6)) {
      const served = await getJson(server, `/clips/walk/frames/${f.frame}`);
      assert.deepEqual(
        { frame: f.frame, time: f.time, positions: f.positions, orientations: f.orientations }, served);
    }
  });

  test('fps 60 on the 30 fps clip: 120 ± 5 frames in 2 s, odd ones interpolated between neighbours', async () => {
    const client = await StreamClient.open(server.wsPort);
    const reply = await client.subscribe({ clip: 'walk', fps: 60 });
    assert.equal(reply.fps, 60);
    await sleep(2300);
    client.close();
    const frames = framesIn(client.messages.filter(isFrame), reply.at, 2000);
    assert.ok(Math.abs(frames.length - 120) <= 5, `${frames.length} frames in 2 s at 60 fps, want 120 ± 5`);
    let exact = 0;
    let between = 0;
    for (const f of frames) {
      const k = f.t * 60;
      assert.ok(Math.abs(k - Math.round(k)) < 1e-4, `t ${f.t} is not a multiple of 1/60`);
      const position = f.t * WALK.fps; // in frames of the clip
      const lower = walkFrames[f.frame];
      assert.equal(f.frame, Math.floor(position + 1e-4) % WALK.frames);
      if (Math.abs(position - Math.round(position)) < 1e-4) {
        exact++;
        assert.deepEqual(f.positions, lower.positions);
        continue;
      }
      between++;
      const upper = walkFrames[(f.frame + 1) % WALK.frames];
      const w = position - Math.floor(position);
      assert.ok(Math.abs(w - 0.5) < 1e-3);
      // the root translation is interpolated linearly
      for (let a = 0; a < 3; a++) {
        const want = lower.positions[0][a] * (1 - w) + upper.positions[0][a] * w;
        assert.ok(Math.abs(f.positions[0][a] - want) < 1e-3, `root axis ${a}: ${f.positions[0][a]} vs ${want}`);
      }
      // every joint lies between its two neighbouring poses (rotations are
      // slerped, so a joint may leave the straight segment by a sagitta:
      // allow 15 % of its travel plus 0.15 clip units, under 0.1 % of the
      // skeleton's height)
      for (let j = 0; j < WALK.joints; j++) {
        const travel = distance(lower.positions[j], upper.positions[j]);
        const slack = 0.15 * travel + 0.15;
        for (let a = 0; a < 3; a++) {
          const lo = Math.min(lower.positions[j][a], upper.positions[j][a]);
          const hi = Math.max(lower.positions[j][a], upper.positions[j][a]);
          const v = f.positions[j][a];
          assert.ok(v >= lo - slack && v <= hi + slack,
            `t ${f.t} joint ${j} axis ${a}: ${v} outside [${lo}, ${hi}] ± ${slack}`);
        }
      }
    }
    assert.ok(exact >= 50 && between >= 50, `${exact} exact and ${between} interpolated frames`);
    // and an interpolated frame is the pose GET /clips/walk/pose?t= samples
    const sample = frames.find((f) => Math.abs(f.t * WALK.fps - f.frame - 0.5) < 1e-3);
    const pose = await getJson(server, `/clips/walk/pose?t=${sample.t}&loop=1`);
    assertPositionsClose(sample.positions, pose.positions, 1e-5, `pose at t ${sample.t}`);
  });

  test('binary format: BVHS v2 carries positions and orientations equal to the JSON frame; v1 on request', async () => {
    for (const version of [2, 1]) {
      const client = await StreamClient.open(server.wsPort);
      const fields = version === 1 ? { binary_version: 1 } : {};
      const reply = await client.subscribe({ clip: 'walk', format: 'binary', ...fields });
      assert.equal(reply.format, 'binary');
      assert.equal(reply.binary_version, version);
      await sleep(400);
      client.close();
      const frames = client.messages.filter(isFrame);
      assert.ok(frames.length >= 8, `${frames.length} binary frames in 0.4 s`);
      assert.ok(frames.every((m) => m.binary !== undefined), 'a JSON frame in a binary subscription');
      let previousT = -1;
      for (const message of frames.slice(0, 6)) {
        const f = parseBinaryFrame(message.binary);
        assert.equal(f.version, version);
        assert.equal(f.joints, WALK.joints);
        assert.equal(f.flags, 0);
        assert.equal(f.iterations, 0);
        assert.equal(f.ikError, 0);
        assert.ok(f.t > previousT);
        previousT = f.t;
        assert.equal(f.frame, Math.round(f.t * WALK.fps) % WALK.frames);
        const served = await getJson(server, `/clips/walk/frames/${f.frame}`);
        assertPositionsClose(f.positions, served.positions, 1e-6, `binary frame ${f.frame}`);
        if (version === 2) {
          for (let j = 0; j < WALK.joints; j++) {
            for (let a = 0; a < 4; a++) {
              assert.ok(Math.abs(f.orientations[j][a] - served.orientations[j][a]) < 1e-6,
                `frame ${f.frame} joint ${j} orientation`);
            }
          }
        }
      }
    }
    // binary_version without the binary format is refused
    const client = await StreamClient.open(server.wsPort);
    const refused = await client.request({ type: 'subscribe', clip: 'walk', binary_version: 1 });
    assert.equal(refused.code, 'bad_argument');
    client.close();
  });

  test('pause, seek, resume and speed', async () => {
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk' });
    await sleep(300);

    const paused = await client.request({ type: 'pause' });
    assert.equal(paused.type, 'ack');
    assert.equal(paused.of, 'pause');
    assert.equal(paused.clip, 'walk');
    assert.equal(paused.paused, true);
    assert.equal(paused.speed, 1);
    assert.ok(paused.t > 0.15 && paused.t < 1, `paused at t ${paused.t} after 0.3 s`);
    let mark = client.messages.indexOf(paused) + 1;
    await sleep(500);
    // at most the one frame that was already waiting, none later than the pause
    const afterPause = client.framesSince(mark);
    assert.ok(afterPause.length <= 1, `${afterPause.length} frames while paused`);
    for (const f of afterPause) assert.ok(f.t <= paused.t + 1e-6);

    // seek while paused: acknowledged, and the new pose is sent once
    mark = client.messages.length;
    const seek = await client.request({ type: 'seek', t: 1.5 });
    assert.deepEqual({ of: seek.of, paused: seek.paused, t: seek.t }, { of: 'seek', paused: true, t: 1.5 });
    const shown = await client.next(isFrame, { from: mark });
    assert.equal(shown.frame, 45);
    assert.ok(Math.abs(shown.t - 1.5) < 1e-6);
    assert.deepEqual(shown.positions, walkFrames[45].positions);
    await sleep(300);
    assert.equal(client.framesSince(mark).length, 1, 'a paused seek sends exactly one frame');

    // resume: playback continues from t 1.5 at 30 fps
    mark = client.messages.length;
    const resumed = await client.request({ type: 'resume' });
    assert.deepEqual({ of: resumed.of, paused: resumed.paused }, { of: 'resume', paused: false });
    assert.ok(Math.abs(resumed.t - 1.5) < 0.05, `resumed at t ${resumed.t}`);
    await sleep(1000);
    let frames = client.framesSince(mark);
    assert.ok(Math.abs(frames.length - 30) <= 3, `${frames.length} frames in 1 s after resume`);
    assert.ok(Math.abs(frames[0].t - 1.5) < 1e-6, `first frame after resume at t ${frames[0].t}`);
    assert.ok(Math.abs(frames.at(-1).t - 2.5) < 0.12, `t ${frames.at(-1).t} after 1 s from 1.5`);

    // speed 2: still 30 frames a second, clip time advancing 2/30 per frame
    const fast = await client.request({ type: 'speed', value: 2 });
    assert.deepEqual({ of: fast.of, speed: fast.speed, paused: fast.paused }, { of: 'speed', speed: 2, paused: false });
    mark = client.messages.indexOf(fast) + 1;
    await sleep(1000);
    frames = client.framesSince(mark);
    assert.ok(Math.abs(frames.length - 30) <= 3, `${frames.length} frames in 1 s at speed 2`);
    const steps = frames.slice(1).map((f, i) => (f.t - frames[i].t + WALK.duration) % WALK.duration);
    const regular = steps.filter((s) => Math.abs(s - 2 * FRAME_S) < 1e-4).length;
    assert.ok(regular >= steps.length - 2, `steps at speed 2: ${steps.map((s) => s.toFixed(4)).join(' ')}`);

    // speed -1: time runs backwards
    const back = await client.request({ type: 'speed', value: -1 });
    assert.equal(back.speed, -1);
    mark = client.messages.indexOf(back) + 1;
    await sleep(500);
    frames = client.framesSince(mark);
    const backSteps = frames.slice(1).map((f, i) => (frames[i].t - f.t + WALK.duration) % WALK.duration);
    assert.ok(frames.length >= 12, `${frames.length} frames in 0.5 s at speed -1`);
    assert.ok(backSteps.filter((s) => Math.abs(s - FRAME_S) < 1e-4).length >= backSteps.length - 2,
      `steps at speed -1: ${backSteps.map((s) => s.toFixed(4)).join(' ')}`);

    // seek while playing past the end of a looping clip: wraps
    await client.request({ type: 'speed', value: 1 });
    mark = client.messages.length;
    const wrapped = await client.request({ type: 'seek', t: 5 });
    assert.equal(wrapped.paused, false);
    const next = await client.next(isFrame, { from: client.messages.indexOf(wrapped) + 1 });
    assert.ok(Math.abs(next.t - 1) < 0.07, `seek 5 on a 4 s loop plays t ${next.t}`);
    client.close();
  });

  test('at the loop point the last frame is followed by frame 0 at t 0', async () => {
    // tiny: 2 frames of 0.5 s. At 30 fps and speed 15 every frame is due on
    // a clip frame (t = k × 0.5), and the clip loops every second frame
    const tinyFrames = (await getJson(server, '/clips/tiny/frames')).frames;
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'tiny', fps: 30, speed: 15 });
    await sleep(1000);
    client.close();
    const frames = client.messages.filter(isFrame);
    assert.ok(frames.length >= 25, `${frames.length} frames in 1 s`);
    const wrong = frames.filter((f) => !(f.t >= 0 && f.t < 1) || f.frame !== Math.round(f.t / 0.5) % 2);
    assert.deepEqual(wrong.map((f) => `frame ${f.frame} at t ${f.t}`), [],
      'frames outside the clip\'s [0, 1) s or not the frame at their time');
    for (const f of frames) assertPositionsClose(f.positions, tinyFrames[f.frame].positions, 1e-6, `frame ${f.frame}`);
  });

  test('loop false: the stream ends with an "end" message at the last frame', async () => {
    const client = await StreamClient.open(server.wsPort);
    const last = (WALK.frames - 1) / WALK.fps;
    await client.subscribe({ clip: 'walk', loop: false, from: 3.8 });
    const end = await client.next((m) => m.type === 'end', { timeoutMs: 2000 });
    assert.ok(Math.abs(end.t - last) < 1e-6, `end at t ${end.t}`);
    await sleep(300);
    const frames = client.messages.filter(isFrame);
    const order = client.messages.map((m) => (m.type === 'frame' ? m.frame : m.type)).join(' ');
    // "end" is the last word: every frame comes before it
    const endIndex = client.messages.indexOf(end);
    assert.equal(client.framesSince(endIndex + 1).length, 0, `frames after "end": ${order}`);
    assert.deepEqual(frames.map((f) => f.frame), [114, 115, 116, 117, 118, 119],
      `frames 114 … 119 once each: ${order}`);
    const mark = client.messages.length;
    // backwards to the start
    await client.subscribe({ clip: 'walk', loop: false, from: 0.1, speed: -1 });
    const start = await client.next((m) => m.type === 'end', { from: mark, timeoutMs: 2000 });
    assert.equal(start.t, 0);
    client.close();
  });

  test('IK messages move the end joint to the target; ik_clear restores the motion', async () => {
    const start = joint('LeftUpLeg');
    const end = joint('LeftToeBase_end');
    const head = joint('Head');
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk' });
    await client.request({ type: 'pause' });
    const seek = await client.request({ type: 'seek', t: 0 });
    assert.equal(seek.t, 0);
    await client.next(isFrame, { from: client.messages.indexOf(seek) + 1 }); // the paused seek's frame
    const rest = walkFrames[0].positions;
    const target = [rest[end][0] + 4, rest[end][1] + 12, rest[end][2] + 10];

    // while paused, an ik message sends the solved pose at once
    let mark = client.messages.length;
    client.send({ type: 'ik', start: 'LeftUpLeg', end: 'LeftToeBase_end', target });
    const solved = await client.next(isFrame, { from: mark });
    assert.equal(solved.frame, 0);
    assert.equal(typeof solved.ik, 'object', JSON.stringify(solved).slice(0, 200));
    assert.equal(solved.ik.reached, true, JSON.stringify(solved.ik));
    assert.ok(solved.ik.iterations >= 1);
    const miss = distance(solved.positions[end], target);
    assert.ok(miss < 0.2, `end joint ${miss} from the target`);
    assert.ok(Math.abs(miss - solved.ik.error) < 1e-3, `reported error ${solved.ik.error}, measured ${miss}`);
    assert.ok(distance(solved.positions[start], rest[start]) < 1e-4, 'the chain start moved');
    assert.ok(distance(solved.positions[head], rest[head]) < 1e-4, 'a joint off the chain moved');
    assert.ok(distance(rest[end], target) > 10, 'the target is not where the toe already was');

    // another solver, same target
    mark = client.messages.length;
    client.send({ type: 'ik', start: 'LeftUpLeg', end: 'LeftToeBase_end', target, solver: 'fabrik', iterations: 50 });
    const fabrik = await client.next(isFrame, { from: mark });
    assert.ok(distance(fabrik.positions[end], target) < 0.2, JSON.stringify(fabrik.ik));

    // playing with IK on: every frame carries the IK result, consistent
    // with its own positions (the walk carries the hips away from the
    // fixed target, so it is not always reachable)
    await client.request({ type: 'resume' });
    mark = client.messages.length;
    await sleep(400);
    const playing = client.framesSince(mark);
    assert.ok(playing.length >= 8);
    for (const f of playing) {
      assert.equal(typeof f.ik, 'object');
      assert.ok(Math.abs(distance(f.positions[end], target) - f.ik.error) < 1e-3);
      assert.equal(f.ik.trace.length, f.ik.iterations, 'the JSON ik result carries the trace');
    }

    // binary frames flag IK (bit 0), reached (bit 1), iterations, error
    await client.subscribe({ clip: 'walk', format: 'binary' }); // a new subscription clears IK
    await client.request({ type: 'pause' });
    const seekBinary = await client.request({ type: 'seek', t: 0 });
    await client.next(isFrame, { from: client.messages.indexOf(seekBinary) + 1 });
    mark = client.messages.length;
    client.send({ type: 'ik', start: 'LeftUpLeg', end: 'LeftToeBase_end', target });
    const binary = parseBinaryFrame((await client.next(isFrame, { from: mark })).binary);
    assert.equal(binary.flags & 1, 1, `flags ${binary.flags}`);
    assert.equal(binary.flags & 2, 2, `flags ${binary.flags}: not reached`);
    assert.ok(binary.iterations >= 1);
    assert.ok(Math.abs(distance(binary.positions[end], target) - binary.ikError) < 1e-3);
    assert.equal(binary.trace.length, binary.iterations);
    assert.equal(binary.trace.at(-1), binary.ikError, 'the trace ends at the final error');

    // ik_clear: acknowledged, frames are the plain motion again
    const cleared = await client.request({ type: 'ik_clear' });
    assert.deepEqual({ type: cleared.type, of: cleared.of }, { type: 'ack', of: 'ik_clear' });
    await client.request({ type: 'resume' });
    mark = client.messages.length;
    await sleep(300);
    const plain = client.framesSince(mark).map((m) => parseBinaryFrame(m.binary));
    assert.ok(plain.length >= 5);
    for (const f of plain) {
      assert.equal(f.flags, 0);
      assertPositionsClose(f.positions, walkFrames[f.frame].positions, 1e-6, `frame ${f.frame} after ik_clear`);
    }
    client.close();
  });

  test('an IK target far out of range is reported, never silently dropped', async () => {
    // 1e300 is a finite JSON number the server accepts; every later frame
    // must carry its IK result (reached false), or the server must refuse
    // the target with an error
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk' });
    for (const target of [[1e30, 0, 0], [1e300, 0, 0]]) {
      const mark = client.messages.length;
      client.send({ type: 'ik', start: 'LeftUpLeg', end: 'LeftToeBase_end', target });
      await sleep(400);
      const later = client.messages.slice(mark);
      const refused = later.some(isError);
      const frames = later.filter(isFrame).slice(2); // past any frame sent before the ik message
      assert.ok(frames.length >= 5);
      if (!refused) {
        for (const f of frames) {
          assert.equal(typeof f.ik, 'object', `target ${target}: a frame without its IK result and no error`);
          assert.equal(f.ik.reached, false);
        }
      }
      await client.request({ type: 'ik_clear' });
    }
    client.close();
  });

  test('live subscribers on two connections see the same frame index at the same time', async () => {
    const a = await StreamClient.open(server.wsPort);
    const b = await StreamClient.open(server.wsPort);
    const replyA = await a.subscribe({ clip: 'walk', live: true });
    assert.equal(replyA.live, true);
    assert.equal(replyA.fps, 30);
    await sleep(250);
    const replyB = await b.subscribe({ clip: 'walk', live: true, fps: 60, speed: 3 }); // both ignored
    assert.equal(replyB.fps, 30);
    // 1.5 s of frames (45) normally; a loaded machine may skip some, so gather until 38
    // frame indices reached both clients, for at most 6 s
    const seen = () => {
      const framesA = a.messages.filter(isFrame).filter((f) => f.at >= replyB.at);
      const framesB = b.messages.filter(isFrame);
      const arrivalB = new Map(framesB.map((f) => [f.frame, f.at]));
      return { framesA, framesB, arrivalB, common: framesA.filter((f) => arrivalB.has(f.frame)) };
    };
    const started = Date.now();
    await sleep(1500);
    while (seen().common.length < 38 && Date.now() - started < 6000) await sleep(100);
    // a live stream follows the shared clock: playback controls do not apply
    const refused = await a.request({ type: 'pause' });
    assert.equal(refused.type, 'error');
    assert.equal(refused.code, 'bad_argument');
    a.close();
    b.close();
    const { framesA, framesB, arrivalB, common } = seen();
    assert.ok(common.length >= 38, `${common.length} frames seen by both in ${Date.now() - started} ms ` +
      `(a saw ${framesA.length}, b ${framesB.length})`);
    for (const f of common) {
      assert.equal(f.live, true);
      assert.ok(Math.abs(f.t - f.frame * FRAME_S) < 1e-6);
      const gap = Math.abs(f.at - arrivalB.get(f.frame));
      assert.ok(gap < FRAME_S * 1000, `frame ${f.frame} reached the two clients ${gap.toFixed(1)} ms apart`);
    }
    // the index is the wall clock's frame: floor(unix time × 30) mod 120
    const onClock = framesA.filter((f) => {
      const wall = Math.floor(((performance.timeOrigin + f.at) / 1000) * WALK.fps);
      return [0, 1].includes((((wall - f.frame) % WALK.frames) + WALK.frames) % WALK.frames);
    }).length;
    assert.ok(onClock >= framesA.length * 0.9, `${onClock} of ${framesA.length} live frames on the wall clock`);
  });

  test('malformed and invalid messages get error replies; the connection stays open', async () => {
    const client = await StreamClient.open(server.wsPort);
    const cases = [
      ['{bad', 'bad_json'],
      ['', 'bad_json'],
      ['[1,2]', 'bad_argument'],
      ['"subscribe"', 'bad_json'],                      // a message is an object
      ['{"no":"type"}', 'bad_argument'],
      ['{"type":42}', 'bad_argument'],
      ['{"type":"dance"}', 'bad_argument'],
      ['{"type":"pause"}', 'bad_argument'],             // no subscription yet
      ['{"type":"ik","start":"LeftUpLeg","end":"LeftToeBase_end","target":[0,0,0]}', 'bad_argument'],
      ['{"type":"subscribe"}', 'bad_argument'],
      ['{"type":"subscribe","clip":7}', 'bad_argument'],
      ['{"type":"subscribe","clip":"walk","fps":0}', 'bad_argument'],
      ['{"type":"subscribe","clip":"walk","fps":241}', 'bad_argument'],
      ['{"type":"subscribe","clip":"walk","fps":"fast"}', 'bad_argument'],
      ['{"type":"subscribe","clip":"walk","speed":17}', 'bad_argument'],
      ['{"type":"subscribe","clip":"walk","from":"start"}', 'bad_argument'],
      ['{"type":"subscribe","clip":"walk","loop":"yes"}', 'bad_argument'],
      ['{"type":"subscribe","clip":"walk","live":1}', 'bad_argument'],
      ['{"type":"subscribe","clip":"walk","format":"xml"}', 'bad_argument'],
    ];
    const subscribed = [
      ['{"type":"seek"}', 'bad_argument'],
      ['{"type":"seek","t":"soon"}', 'bad_argument'],
      ['{"type":"speed"}', 'bad_argument'],
      ['{"type":"speed","value":100}', 'bad_argument'],
      ['{"type":"ik","start":"LeftUpLeg","end":"LeftToeBase_end"}', 'bad_argument'],
      ['{"type":"ik","start":"LeftUpLeg","end":"LeftToeBase_end","target":[1,2]}', 'bad_argument'],
      ['{"type":"ik","start":"LeftUpLeg","end":"LeftToeBase_end","target":[1,2,"x"]}', 'bad_argument'],
      ['{"type":"ik","start":"LeftUpLeg","end":"NoSuchJoint","target":[1,2,3]}', 'not_found'],
      ['{"type":"ik","start":"LeftUpLeg","end":"LeftToeBase_end","target":[1,2,3],"solver":"magic"}', 'bad_argument'],
      ['{"type":"ik","start":"LeftUpLeg","end":"LeftToeBase_end","target":[1,2,3],"iterations":0}', 'bad_argument'],
      ['{"type":"ik","start":"LeftUpLeg","end":"LeftToeBase_end","target":[1,2,3],"tolerance":-1}', 'bad_argument'],
    ];
    const check = async (text, code) => {
      const reply = await client.request(text);
      assert.equal(reply.type, 'error', `${text} → ${JSON.stringify(reply)}`);
      assert.equal(reply.code, code, `${text} → ${JSON.stringify(reply)}`);
      assert.equal(typeof reply.message, 'string');
      assert.ok(reply.message.length > 0);
    };
    for (const [text, code] of cases) await check(text, code);
    // a binary message is refused the same way
    const binary = await client.request(Buffer.from('{"type":"pause"}'));
    assert.equal(binary.code, 'bad_argument');
    // no subscription was made by any of those
    await sleep(200);
    assert.equal(client.messages.filter(isFrame).length, 0);
    await client.subscribe({ clip: 'walk' });
    await client.request({ type: 'pause' });
    for (const [text, code] of subscribed) await check(text, code);
    // still served: resume and frames flow
    const mark = client.messages.length;
    await client.request({ type: 'resume' });
    await client.next(isFrame, { from: mark });
    assert.equal(client.closeInfo, null);
    client.close();
  });

  test('an unknown clip gets a not_found error and the connection stays open', async () => {
    const client = await StreamClient.open(server.wsPort);
    for (const clip of ['nope', '../walk', 'walk.bvh', '']) {
      const reply = await client.request({ type: 'subscribe', clip });
      assert.deepEqual({ type: reply.type, code: reply.code }, { type: 'error', code: 'not_found' }, clip);
    }
    await client.subscribe({ clip: 'walk' });
    const frame = await client.next(isFrame);
    assert.equal(frame.clip, 'walk');
    client.close();
  });

  test('a new subscribe replaces the old one', async () => {
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk' });
    await sleep(300);
    const replaced = await client.subscribe({ clip: 'walk', fps: 10, format: 'binary', from: 2 });
    assert.equal(replaced.fps, 10);
    const mark = client.messages.indexOf(replaced) + 1;
    await sleep(1000);
    client.close();
    const frames = client.framesSince(mark);
    assert.ok(frames.every((m) => m.binary !== undefined), 'a JSON frame of the old subscription after the new one');
    assert.ok(Math.abs(frames.length - 10) <= 2, `${frames.length} frames in 1 s at 10 fps`);
    const first = parseBinaryFrame(frames[0].binary);
    assert.equal(first.frame, 60); // from 2 s
    const subscribedReplies = client.messages.filter((m) => m.type === 'subscribed');
    assert.equal(subscribedReplies.length, 2);
  });

  test('a ping is accepted: no error reply, also on a live subscription', async () => {
    // stream.c lets "ping" through the live-subscription check, so it is
    // meant to be a valid message; it must not be answered with an error
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk', live: true });
    let mark = client.messages.length;
    client.send({ type: 'ping' });
    await sleep(300);
    let errors = client.messages.slice(mark).filter(isError);
    assert.deepEqual(errors.map((m) => m.message), [], 'ping on a live subscription');
    await client.subscribe({ clip: 'walk' });
    mark = client.messages.length;
    client.send({ type: 'ping' });
    await sleep(300);
    errors = client.messages.slice(mark).filter(isError);
    assert.deepEqual(errors.map((m) => m.message), [], 'ping on a playback subscription');
    client.close();
  });

  test('a burst of messages under ws_max_messages_per_s is answered in full', async () => {
    // 30 seeks written back to back: far under the default 200 per second,
    // from a client that reads every reply
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk' });
    const mark = client.messages.length;
    for (let i = 0; i < 30; i++) client.send({ type: 'seek', t: i / 10 });
    const deadline = Date.now() + 3000;
    while (client.messages.slice(mark).filter((m) => m.of === 'seek').length < 30 && !client.closeInfo && Date.now() < deadline) {
      await sleep(20);
    }
    assert.equal(client.closeInfo, null, `closed: ${JSON.stringify(client.closeInfo)}`);
    assert.equal(client.messages.slice(mark).filter((m) => m.of === 'seek').length, 30);
    client.close();
  });

  test('a clip replaced over HTTP is followed; a deleted one ends with clip_deleted', async () => {
    const auth = { Authorization: `Bearer ${TOKEN}` };
    const walkText = readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'));
    let response = await fetchWithTimeout(`${server.base}/clips/doomed`, { method: 'PUT', body: walkText, headers: auth });
    assert.equal(response.status, 201, await response.text());
    const client = await StreamClient.open(server.wsPort);
    assert.ok(client.messages[0].clips.includes('doomed'));
    await client.subscribe({ clip: 'doomed' });
    const first = await client.next(isFrame);
    assert.equal(first.clip, 'doomed');
    assert.equal(first.positions.length, WALK.joints);

    // replaced by a 3-joint clip: the stream follows the new skeleton
    response = await fetchWithTimeout(`${server.base}/clips/doomed`, { method: 'PUT', body: tinyText, headers: auth });
    assert.equal(response.status, 201, await response.text());
    let mark = client.messages.length;
    const small = await client.next((m) => isFrame(m) && m.positions.length === 3, { from: mark, timeoutMs: 2000 });
    assert.equal(small.clip, 'doomed');

    // deleted: one error message, then no frames; the connection is open
    response = await fetchWithTimeout(`${server.base}/clips/doomed`, { method: 'DELETE', headers: auth });
    assert.equal(response.status, 204);
    mark = client.messages.length;
    const ended = await client.next(isError, { from: mark, timeoutMs: 2000 });
    assert.equal(ended.code, 'clip_deleted');
    assert.equal(typeof ended.message, 'string');
    const afterEnd = client.messages.indexOf(ended) + 1;
    await sleep(400);
    assert.equal(client.framesSince(afterEnd).length, 0, 'frames after clip_deleted');
    assert.equal(client.messages.slice(afterEnd).filter(isError).length, 0, 'more than one clip_deleted');
    assert.equal(client.closeInfo, null);
    const again = await client.request({ type: 'subscribe', clip: 'doomed' });
    assert.equal(again.code, 'not_found');
    await client.subscribe({ clip: 'walk' });
    await client.next(isFrame, { from: client.messages.length - 1 });
    assert.equal((await fetchWithTimeout(`${server.base}/healthz`)).status, 200);
    client.close();
  });

  test('a paused subscription is also told when its clip is deleted', async () => {
    const auth = { Authorization: `Bearer ${TOKEN}` };
    const walkText = readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'));
    let response = await fetchWithTimeout(`${server.base}/clips/paused-doomed`, { method: 'PUT', body: walkText, headers: auth });
    assert.equal(response.status, 201);
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'paused-doomed' });
    await client.request({ type: 'pause' });
    response = await fetchWithTimeout(`${server.base}/clips/paused-doomed`, { method: 'DELETE', headers: auth });
    assert.equal(response.status, 204);
    const mark = client.messages.length;
    await sleep(1000);
    const told = client.messages.slice(mark).filter(isError).map((m) => m.code);
    // today nothing arrives until the client sends "resume" (then an ack
    // claiming playback resumed, then clip_deleted)
    assert.deepEqual(told, ['clip_deleted'], 'a paused stream of a deleted clip got no clip_deleted within 1 s');
    client.close();
  });

  test('/metrics shows bvhd_websocket_clients and per-client frame counters', async () => {
    const before = metric(await getMetrics(server), 'bvhd_websocket_clients');
    assert.equal(typeof before, 'number');
    const known = Object.keys(clientCounters(await getMetrics(server)));
    const clients = [];
    for (let i = 0; i < 3; i++) clients.push(await StreamClient.open(server.wsPort));
    await clients[0].subscribe({ clip: 'walk' });
    await clients[1].subscribe({ clip: 'walk', format: 'binary' });
    await sleep(700);
    // a client of an earlier test may still be closing, so compare the gauge with the
    // clients listed in the same scrape rather than with the count before; the scrape
    // reads the gauge and the list one after the other, so a client that closes
    // between the two reads makes one scrape disagree: scrape again (for up to 1 s)
    let scrape = null;
    const { receivedBefore, text, received } = await eventually(async () => {
      const counts = clients.map((c) => c.messages.filter(isFrame).length);
      const t = await getMetrics(server);
      scrape = { receivedBefore: counts, text: t, received: clients.map((c) => c.messages.filter(isFrame).length) };
      return metric(t, 'bvhd_websocket_clients') === Object.keys(clientCounters(t)).length && scrape;
    }, 1000, () => `one scrape's gauge and client list agree (last: gauge ${metric(scrape.text, 'bvhd_websocket_clients')}, ` +
      `listed ${Object.keys(clientCounters(scrape.text)).length})`);
    assert.equal(metric(text, 'bvhd_websocket_clients'), Object.keys(clientCounters(text)).length);
    assert.ok(metric(text, 'bvhd_websocket_clients') >= 3);
    assert.match(text, /^# TYPE bvhd_websocket_clients gauge$/m);
    assert.match(text, /^# TYPE bvhd_websocket_frames_sent_total counter$/m);
    assert.match(text, /^# TYPE bvhd_websocket_frames_dropped_total counter$/m);
    const counters = clientCounters(text);
    const fresh = Object.keys(counters).filter((id) => !known.includes(id)).sort((x, y) => x - y);
    assert.equal(fresh.length, 3, `per-client lines: ${JSON.stringify(counters)}`);
    for (const [i, id] of fresh.entries()) {
      assert.equal(typeof counters[id].dropped, 'number');
      // sent counts what the server wrote: at least what the client had read
      // before the scrape, at most what it read after it (plus two in flight)
      assert.ok(counters[id].sent >= receivedBefore[i] && counters[id].sent <= received[i] + 2,
        `client ${id}: sent ${counters[id].sent}, received ${receivedBefore[i]} … ${received[i]}`);
    }
    assert.ok(received[0] >= 15 && received[1] >= 15 && received[2] === 0);
    assert.ok(metric(text, 'bvhd_websocket_frames_sent_total') >= receivedBefore[0] + receivedBefore[1]);
    for (const c of clients) c.close();
    // `before` may count a client of an earlier test that was still closing: the
    // gauge can reach it while one of these three is still being unlisted, so wait
    // for both (the server unlists a client before it lowers the gauge)
    let state = null;
    await eventually(async () => {
      const t = await getMetrics(server);
      const listed = clientCounters(t);
      state = { gauge: metric(t, 'bvhd_websocket_clients'), before, stillListed: fresh.filter((id) => listed[id] !== undefined) };
      return state.gauge <= before && state.stillListed.length === 0;
    }, 3000, () => `the closed clients unlisted and bvhd_websocket_clients back down (last: ${JSON.stringify(state)})`);
  });

  test('/metrics: each metric family is one group with one TYPE (Prometheus text format)', async () => {
    const client = await StreamClient.open(server.wsPort);
    const other = await StreamClient.open(server.wsPort);
    const text = await getMetrics(server);
    client.close();
    other.close();
    const family = (name) => name.replace(/_(bucket|sum|count)$/, '');
    const seen = new Set();
    let current = null;
    for (const line of text.split('\n')) {
      if (line === '') continue;
      const name = line.startsWith('#') ? line.split(' ')[2] : line.split(/[{ ]/)[0];
      const f = family(name);
      if (f !== current) {
        assert.ok(!seen.has(f), `samples of ${f} are split into more than one group`);
        seen.add(f);
        current = f;
      }
    }
    assert.match(text, /^# TYPE bvhd_websocket_client_frames_sent /m);
  });

  test('a slow client does not delay others, and its waiting frames are replaced, not queued', async () => {
    // the wide clip's frame 0 is ~50 KB of JSON: build it into the server's
    // frame cache over HTTP first, and stream it at speed 0 (always frame 0,
    // never an interpolated pose), so the stream thread only copies it
    const warm = await getJson(server, '/clips/wide/frames/0');
    assert.equal(warm.positions.length, 1001);
    const known = Object.keys(clientCounters(await getMetrics(server)));
    const slow = await StreamClient.open(server.wsPort);
    const slowId = await eventually(async () => {
      const ids = Object.keys(clientCounters(await getMetrics(server))).filter((id) => !known.includes(id));
      return ids.length === 1 ? ids[0] : null;
    }, 2000, 'the slow client in /metrics');
    const steady = await StreamClient.open(server.wsPort);
    await slow.subscribe({ clip: 'wide', fps: 240, speed: 0 });
    slow.ws._socket.pause(); // stop reading: the kernel buffers fill, then bvhd's
    const reply = await steady.subscribe({ clip: 'walk' });
    await sleep(1500);
    const middle = clientCounters(await getMetrics(server))[slowId];
    await sleep(1500);
    const late = clientCounters(await getMetrics(server))[slowId];
    const steadyFrames = framesIn(steady.messages.filter(isFrame), reply.at, 3000);
    assert.ok(Math.abs(steadyFrames.length - 90) <= 4,
      `the steady client got ${steadyFrames.length} frames in 3 s beside a stalled one, want 90 ± 4`);
    const lateness = steadyFrames.map((f) => (f.at - reply.at) / 1000 - f.t);
    assert.ok(lateness.filter((s) => s < FRAME_S).length >= steadyFrames.length * 0.9,
      `steady frames late by up to ${Math.max(...lateness).toFixed(3)} s`);
    // in the last 1.5 s the server wrote almost nothing to the stalled
    // client and replaced (dropped) frame after frame instead
    const sentLate = late.sent - middle.sent;
    const droppedLate = late.dropped - middle.dropped;
    assert.ok(sentLate <= 36, `${sentLate} frames written to a client that reads nothing (of 360 due)`);
    assert.ok(droppedLate >= 240, `${droppedLate} frames dropped in 1.5 s at 240 fps`);
    assert.ok(late.sent + late.dropped >= 600, `sent ${late.sent} + dropped ${late.dropped} after 3 s at 240 fps`);
    const text = await getMetrics(server);
    const total = metric(text, 'bvhd_websocket_frames_dropped_total');
    assert.ok(total >= late.dropped);
    // frames sent from the io_uring ring that the full socket took part of,
    // or none of: their rest went to libwebsockets' buffer, and what the
    // client reads next (below) is still whole WebSocket frames
    if (metric(text, 'bvhd_websocket_io_uring_threads') > 0) {
      assert.ok(metric(text, 'bvhd_websocket_short_sends_total') >= 1,
        'no short send counted for a client whose socket filled');
    }
    // reading again: the backlog is what the socket held, then live frames
    const mark = slow.messages.length;
    slow.ws._socket.resume();
    await slow.next(isFrame, { from: mark, timeoutMs: 3000 });
    const resumedAt = performance.now();
    await sleep(1500);
    const received = slow.messages.length - mark;
    assert.ok(received < late.sent + 400, `${received} messages after resuming`);
    assert.ok(slow.messages.slice(mark).some((m) => isFrame(m) && m.at > resumedAt + 500),
      'the slow client gets fresh frames once it reads again');
    slow.close();
    steady.close();
  });

  test('200 concurrent clients all receive their frames', { timeout: 30000 }, async () => {
    const count = 200;
    const clients = await Promise.all(
      Array.from({ length: count }, () => StreamClient.open(server.wsPort, { parseFrames: false, timeoutMs: 10000 })));
    const replies = await Promise.all(clients.map((c, i) =>
      c.subscribe({ clip: 'walk', format: i % 2 ? 'binary' : 'json' })));
    await sleep(2300);
    const text = await getMetrics(server);
    assert.ok(metric(text, 'bvhd_websocket_clients') >= count);
    for (const c of clients) c.close();
    // frame k carries t = k / 30: the first 2 s of clip time are 60 frames,
    // none arriving before it can be due (the subscribe was sent + t, less
    // 3/4 of a frame interval: frames go out on a shared tick up to that
    // early, src/core/player.h), all of them within 2.5 s of the subscribe (under
    // 200 clients the reply itself may come late, so it is not the origin
    // here)
    const tOf = (m) => (m.binary ? m.binary.readDoubleLE(16) : m.t);
    const problems = [];
    const counts = clients.map((c, i) => {
      const frames = c.messages.filter(isFrame).filter((m) => tOf(m) < 2 - 1e-6);
      const early = frames.filter((m) => m.at < replies[i].sentAt + tOf(m) * 1000 - 750 / WALK.fps - 5).length;
      const tardy = frames.filter((m) => m.at > replies[i].sentAt + 2500).length;
      const distinct = new Set(frames.map((m) => Math.round(tOf(m) * WALK.fps))).size;
      if (early || tardy || distinct !== frames.length) problems.push(`client ${i}: ${early} early, ${tardy} after 2.5 s, ${frames.length - distinct} repeated`);
      return frames.length;
    });
    const off = counts.filter((n) => n < 57 || n > 60);
    assert.deepEqual(off, [], `frames of the first 2 s outside 57 … 60: ${off.join(' ')} (min ${Math.min(...counts)}, max ${Math.max(...counts)})`);
    assert.deepEqual(problems, []);
    // the right content: binary frames parse, JSON ones are walk frames
    const binary = parseBinaryFrame(clients[1].messages.find((m) => m.binary).binary);
    assertPositionsClose(binary.positions, walkFrames[binary.frame].positions, 1e-6, 'a binary frame under load');
  });

  test('the daemon stops cleanly after all of it', async () => {
    closeAllClients();
    await stopCleanly(server);
  });
});

describe('stream limits: a daemon with small ws_* limits', () => {
  const LIMITS = { ws_max_message_bytes: 256, ws_max_messages_per_s: 10, ws_max_clients: 4 };
  let server;

  before(async () => {
    server = await startDaemon({ config: LIMITS });
  });
  after(async () => {
    closeAllClients();
    await stopAll();
    removeTempDirs();
  });

  // A message of exactly `bytes` bytes: {"type":"ik_clear"} padded with
  // JSON whitespace (every decoder refuses unknown fields, so no padding field).
  const padded = (bytes) => {
    const base = '{"type":"ik_clear"}';
    return `${base.slice(0, -1)}${' '.repeat(bytes - base.length)}}`;
  };

  test('a message of ws_max_message_bytes is served; one byte more closes with 1008', async () => {
    const client = await StreamClient.open(server.wsPort);
    const atLimit = padded(LIMITS.ws_max_message_bytes);
    assert.equal(Buffer.byteLength(atLimit), LIMITS.ws_max_message_bytes);
    const reply = await client.request(atLimit);
    assert.equal(reply.of, 'ik_clear');
    client.send(padded(LIMITS.ws_max_message_bytes + 1));
    const closed = await client.closedWithin(3000);
    assert.equal(closed.code, 1008);
    assert.equal(closed.reason, 'message too large');
  });

  test('a large message in fragments is measured whole: closed with 1008', async () => {
    const client = await StreamClient.open(server.wsPort);
    const text = padded(600);
    client.ws.send(text.slice(0, 200), { fin: false });
    client.ws.send(text.slice(200, 400), { fin: false });
    client.ws.send(text.slice(400), { fin: true });
    const closed = await client.closedWithin(3000);
    assert.equal(closed.code, 1008);
  });

  test('a flood past ws_max_messages_per_s closes with 1008', async () => {
    const client = await StreamClient.open(server.wsPort);
    const started = Date.now();
    for (let i = 0; i < 40 && !client.closeInfo; i++) {
      client.send({ type: 'ik_clear' });
      await sleep(10);
    }
    const closed = await client.closedWithin(3000);
    assert.ok(Date.now() - started < 1000, 'the flood took over a second');
    assert.equal(closed.code, 1008);
    assert.equal(closed.reason, 'message rate limit');
    const acks = client.messages.filter((m) => m.of === 'ik_clear').length;
    assert.ok(acks <= LIMITS.ws_max_messages_per_s, `${acks} replies before the close`);
  });

  test('messages at the allowed rate are all served', async () => {
    const client = await StreamClient.open(server.wsPort);
    for (let i = 0; i < 15; i++) {
      const reply = await client.request({ type: 'ik_clear' });
      assert.equal(reply.of, 'ik_clear');
      await sleep(150); // under 10 a second
    }
    assert.equal(client.closeInfo, null);
    client.close();
  });

  test('text that is not UTF-8 is refused with a close', async () => {
    const client = await StreamClient.open(server.wsPort);
    client.ws.send(Buffer.from([0x7b, 0x22, 0xff, 0xfe, 0x22, 0x7d]), { binary: false });
    const closed = await client.closedWithin(3000);
    assert.equal(closed.code, 1007);
  });

  test('past ws_max_clients a connection is closed with 1008; a freed slot is reused', async () => {
    closeAllClients();
    await eventually(async () => metric(await getMetrics(server), 'bvhd_websocket_clients') === 0, 3000,
      'the clients of earlier tests gone');
    const clients = [];
    for (let i = 0; i < LIMITS.ws_max_clients; i++) {
      const c = await StreamClient.open(server.wsPort);
      clients.push(c);
    }
    const extra = await StreamClient.open(server.wsPort, { hello: false });
    const closed = await extra.closedWithin(3000);
    assert.equal(closed.code, 1008);
    assert.equal(closed.reason, 'too many clients');
    assert.equal(extra.messages.length, 0, 'a refused client got messages');
    for (const c of clients) assert.equal(c.closeInfo, null);
    clients.pop().close();
    await eventually(async () => metric(await getMetrics(server), 'bvhd_websocket_clients') === LIMITS.ws_max_clients - 1,
      3000, 'a slot freed');
    const again = await StreamClient.open(server.wsPort);
    assert.equal(again.messages[0].type, 'hello');
    for (const c of [...clients, again]) c.close();
  });

  test('the limits daemon stops cleanly', async () => {
    closeAllClients();
    await stopCleanly(server);
  });
});

describe('stream idle timeout: pings keep idle connections honest', () => {
  let server;
  before(async () => {
    server = await startDaemon({ config: { ws_idle_timeout_s: 4 } });
  });
  after(async () => {
    await stopAll();
    removeTempDirs();
  });

  test('a silent client that answers pings stays; one that does not is hung up after the timeout', async () => {
    const url = `ws://127.0.0.1:${server.wsPort}/stream`;
    const started = Date.now();
    const answering = new WebSocket(url, 'bvhd.v1');
    const mute = new WebSocket(url, 'bvhd.v1', { autoPong: false });
    let pings = 0;
    answering.on('ping', () => pings++);
    const muteClosed = new Promise((resolve) => mute.on('close', (code) => resolve({ code, at: Date.now() })));
    const { code, at } = await Promise.race([
      muteClosed,
      new Promise((_, reject) => setTimeout(() => reject(new Error('the mute client was never hung up')), 10000)),
    ]);
    const seconds = (at - started) / 1000;
    assert.ok(seconds >= 3 && seconds <= 8, `hung up after ${seconds} s, the idle timeout is 4 s`);
    assert.notEqual(code, 1000);
    await sleep(Math.max(0, 7000 - (Date.now() - started)));
    assert.equal(answering.readyState, WebSocket.OPEN, 'the client answering pings was closed');
    assert.ok(pings >= 2, `${pings} pings in 7 s (every min(timeout / 2, 30) = 2 s)`);
    answering.close();
    await stopCleanly(server);
  });
});

describe('stream: without epoll_pwait2 (a kernel before 5.11, an older seccomp profile)', () => {
  // The service loop sleeps in epoll_pwait2 and falls back to epoll_wait when
  // it is refused. A preloaded shim refuses it (ENOSYS) and says so once.
  let server;
  before(async () => {
    const shim = preloadShim('no_pwait2', [
      '#define _GNU_SOURCE',
      '#include <errno.h>',
      '#include <signal.h>',
      '#include <sys/epoll.h>',
      '#include <unistd.h>',
      'int epoll_pwait2(int fd, struct epoll_event *ev, int max, const struct timespec *t,',
      '                 const sigset_t *mask)',
      '{',
      '    static int said;',
      '    (void)fd; (void)ev; (void)max; (void)t; (void)mask;',
      '    if (!__atomic_exchange_n(&said, 1, __ATOMIC_RELAXED)) {',
      '        static const char line[] = "no_pwait2: epoll_pwait2 refused\\n";',
      '        if (write(2, line, sizeof line - 1) < 0) {}',
      '    }',
      '    errno = ENOSYS;',
      '    return -1;',
      '}',
    ]);
    server = await startPreloaded(shim);
  });
  after(async () => {
    closeAllClients();
    await stopAll();
    removeTempDirs();
  });

  test('the loop falls back to epoll_wait: frames keep their schedule, an idle daemon sleeps', async () => {
    await server.waitForLog(/no_pwait2: epoll_pwait2 refused/);
    const cpu = () => {
      const fields = readFileSync(`/proc/${server.child.pid}/stat`, 'utf8').split(') ')[1].split(' ');
      return (Number(fields[11]) + Number(fields[12])) / 100; // utime + stime, clock ticks
    };
    const idleFrom = cpu();
    await sleep(1000);
    const idle = cpu() - idleFrom;
    assert.ok(idle < 0.2, `an idle daemon used ${idle.toFixed(2)} s of CPU in 1 s`);
    await expectFramesOnSchedule(server);
    await stopCleanly(server);
  });
});

describe('stream: without io_uring (ws_io_uring false, or a kernel that refuses it)', () => {
  // Frames go out one send() each through libwebsockets. A preloaded shim
  // refuses io_uring_queue_init (EPERM, as Docker's default seccomp profile
  // does since Docker 25).
  let refused, sendless, off;
  before(async () => {
    const noUring = preloadShim('no_uring', [
      '#include <errno.h>',
      'struct io_uring;',
      'int io_uring_queue_init(unsigned entries, struct io_uring *ring, unsigned flags)',
      '{',
      '    (void)entries; (void)ring; (void)flags;',
      '    return -EPERM;',
      '}',
    ]);
    // Linux 5.1 .. 5.5: a ring, but no IORING_OP_SEND and no probe (it came
    // with 5.6): liburing's probe call answers NULL there
    const noProbe = preloadShim('no_probe', [
      'struct io_uring;',
      'void *io_uring_get_probe_ring(struct io_uring *ring)',
      '{',
      '    (void)ring;',
      '    return 0;',
      '}',
    ]);
    refused = await startPreloaded(noUring, { extraClips: { wide: wideBvh() } });
    sendless = await startPreloaded(noProbe);
    off = await startDaemon({ config: { ws_io_uring: false } });
  });
  after(async () => {
    closeAllClients();
    await stopAll();
    removeTempDirs();
  });

  test('refused by the kernel: said once at start, and frames go out one by one on schedule', async () => {
    await refused.waitForLog(/bvhd: streams: io_uring is not available/);
    const log = refused.log();
    assert.match(log, /bvhd: streams: io_uring is not available: Operation not permitted; each frame is sent by itself \(ws_io_uring\)\n/);
    assert.equal(log.match(/io_uring is not available/g).length, 1, log);
    assert.equal(metric(await getMetrics(refused), 'bvhd_websocket_io_uring_threads'), 0);
    await expectFramesOnSchedule(refused);
    // a client that stops reading and reads again gets whole frames (the
    // partial writes are libwebsockets' own here)
    const slow = await StreamClient.open(refused.wsPort);
    await slow.subscribe({ clip: 'wide', fps: 240, speed: 0 });
    slow.ws._socket.pause();
    await sleep(1500);
    const mark = slow.messages.length;
    slow.ws._socket.resume();
    await slow.next(isFrame, { from: mark, timeoutMs: 3000 });
    const resumedAt = performance.now();
    await sleep(800);
    assert.ok(slow.messages.slice(mark).some((m) => isFrame(m) && m.at > resumedAt + 300),
      'the slow client gets fresh frames once it reads again');
    assert.equal(metric(await getMetrics(refused), 'bvhd_websocket_short_sends_total'), 0);
    slow.close();
    await stopCleanly(refused);
  });

  test('a ring that cannot send (Linux 5.1 .. 5.5): said once at start, frames one by one', async () => {
    await sendless.waitForLog(/bvhd: streams: io_uring is not available/);
    assert.match(sendless.log(), /bvhd: streams: io_uring is not available: no send operation \(Linux 5\.6 brought it\), or its probe \(io_uring_register\) is refused; each frame is sent by itself \(ws_io_uring\)\n/);
    assert.equal(metric(await getMetrics(sendless), 'bvhd_websocket_io_uring_threads'), 0);
    await expectFramesOnSchedule(sendless);
    await stopCleanly(sendless);
  });

  test('ws_io_uring false: no ring, nothing said, frames on schedule', async () => {
    assert.doesNotMatch(off.log(), /io_uring/);
    assert.equal(metric(await getMetrics(off), 'bvhd_websocket_io_uring_threads'), 0);
    await expectFramesOnSchedule(off, { clip: 'walk', format: 'binary' });
    await stopCleanly(off);
  });
});

describe('stream: hostile timing values', () => {
  let server;
  before(async () => {
    server = await startDaemon();
  });
  after(async () => {
    closeAllClients();
    await stopAll(); // SIGKILL: a daemon whose stream thread spins does not stop on SIGTERM
    removeTempDirs();
  });

  // The service loop sleeps in epoll_wait and serves libwebsockets after a
  // socket event; a ping makes libwebsockets ask for a write without telling
  // bvhd, so its pong waited for the 0.1 s housekeeping.
  test('a WebSocket ping is answered at once, also between frames of a subscription', async () => {
    const ws = new WebSocket(`ws://127.0.0.1:${server.wsPort}/stream`, 'bvhd.v1');
    await new Promise((resolve, reject) => {
      ws.once('open', resolve);
      ws.once('error', reject);
    });
    const times = [];
    const pingOnce = () =>
      new Promise((resolve) => {
        const sent = process.hrtime.bigint();
        ws.once('pong', () => resolve(Number(process.hrtime.bigint() - sent) / 1e6));
        ws.ping();
      });
    for (let i = 0; i < 6; i++) {
      if (i === 3) ws.send(JSON.stringify({ type: 'subscribe', clip: 'walk', fps: 5 }));
      await sleep(250);
      times.push(await pingOnce());
    }
    ws.close();
    const sorted = [...times].sort((a, b) => a - b);
    const median = (sorted[2] + sorted[3]) / 2;
    assert.ok(median < 40, `pong after ${times.map((t) => t.toFixed(1)).join(', ')} ms`);
  });

  // A request on the stream port that is not a WebSocket upgrade: libwebsockets
  // hands it to the protocol as LWS_CALLBACK_HTTP; left open with a byte after
  // it, libwebsockets reported buffered input on every service call, and the
  // stream thread spun until the handshake timeout (5 s).
  test('a plain HTTP request on the stream port is closed at once and costs no CPU', async () => {
    const net = await import('node:net');
    const cpu = () => {
      const fields = readFileSync(`/proc/${server.child.pid}/stat`, 'utf8').split(') ')[1].split(' ');
      return (Number(fields[11]) + Number(fields[12])) / 100; // utime + stime, clock ticks
    };
    const cpuBefore = cpu();
    const started = Date.now();
    const closedAfter = await new Promise((resolve, reject) => {
      const socket = net.connect(server.wsPort, '127.0.0.1', () =>
        socket.write('GET / HTTP/1.1\r\nHost: x\r\n\r\nX'));
      socket.on('data', () => {});
      socket.on('error', () => {});
      socket.on('close', () => resolve(Date.now() - started));
      setTimeout(() => reject(new Error('still open after 3 s')), 3000);
    });
    await sleep(Math.max(0, 1500 - (Date.now() - started)));
    const used = cpu() - cpuBefore;
    assert.ok(closedAfter < 1000, `closed after ${closedAfter} ms`);
    assert.ok(used < 0.5, `the daemon used ${used.toFixed(2)} s of CPU in 1.5 s`);
  });

  test('a tiny fps is refused or served slowly; it never stalls the stream thread', async () => {
    // fps 1e-15 passes the (0, 240] check; the delay to frame 1 is 1e15 s,
    // 1e21 µs, beyond the int64 microseconds handed to the timer
    const other = await StreamClient.open(server.wsPort);
    await other.subscribe({ clip: 'walk' });
    const client = await StreamClient.open(server.wsPort);
    const reply = await client.request({ type: 'subscribe', clip: 'walk', fps: 1e-15 }, isControl, { timeoutMs: 2000 });
    assert.ok(reply.type === 'subscribed' || reply.type === 'error', JSON.stringify(reply));
    const mark = other.messages.length;
    await sleep(500);
    assert.ok(other.framesSince(mark).length >= 12, 'another client stopped getting frames');
    assert.ok(client.messages.filter(isFrame).length <= 1, 'a subscription at 1e-15 fps sent many frames');
    const late = await StreamClient.open(server.wsPort, { timeoutMs: 2000 });
    late.close();
    client.close();
    other.close();
    await stopCleanly(server, 5000);
  });
});

// ---- regressions of the server-layer redesign (issue 10) ---------------------

// Four joints (Hips, Spine, Neck, Neck_end), two frames of 0.5 s: what the
// walk is replaced with under a stream that has IK on.
const fourJointText = `HIERARCHY
ROOT Hips
{
  OFFSET 0 10 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Neck
    {
      OFFSET 0 4 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 2 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 10 0 0 0 0 0 0 0 0 0 0
1 10 0 30 0 0 0 0 0 0 0 0
`;

describe('stream regressions: state derived from a clip, IK parity, seek acks', () => {
  let server;
  const auth = { Authorization: `Bearer ${TOKEN}` };

  before(async () => {
    server = await startDaemon({ env: { BVHD_ADMIN_TOKEN: TOKEN }, extraClips: { wide: wideBvh(200, 240) } });
  });
  after(async () => {
    closeAllClients();
    await stopAll();
    removeTempDirs();
  });

  test('a subscription replaced while a slow client holds its last frame: its "end" never lands among the new frames', async () => {
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'wide', fps: 240 });
    await sleep(200);
    client.ws._socket.pause(); // stop reading: buffers fill, a frame stays waiting in bvhd
    await sleep(2500);
    // ends within 0.2 s while the frame waits: its "end" waits for that frame
    client.send({ type: 'subscribe', clip: 'wide', loop: false, from: 0.8, fps: 240 });
    await sleep(400);
    client.send({ type: 'subscribe', clip: 'walk' });
    await sleep(300);
    client.ws._socket.resume();
    const walkSubscribed = await client.next((m) => m.type === 'subscribed' && m.clip === 'walk', { timeoutMs: 10000 });
    await client.next((m) => isFrame(m) && m.clip === 'walk', { from: client.messages.indexOf(walkSubscribed) + 1, timeoutMs: 10000 });
    await sleep(500);
    const after = client.messages.slice(client.messages.indexOf(walkSubscribed) + 1);
    assert.deepEqual(after.filter(isControl).map((m) => m.type), [], 'control messages after the new subscription');
    assert.ok(after.filter(isFrame).every((m) => m.clip === 'walk'), 'a frame of the old subscription after the new one');
    client.close();
  });

  test('ik, ik_clear, the clip replaced by a 4-joint skeleton, the same ik again: an error, no use-after-free', async () => {
    const walkText = readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'));
    let response = await fetchWithTimeout(`${server.base}/clips/victim`, { method: 'PUT', body: walkText, headers: auth });
    assert.equal(response.status, 201, await response.text());
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'victim', fps: 60 });
    const ik = { type: 'ik', start: 'LeftUpLeg', end: 'LeftToeBase_end', target: [10, 20, 5] };
    let mark = client.messages.length;
    client.send(ik);
    await client.next((m) => isFrame(m) && typeof m.ik === 'object', { from: mark });
    await client.request({ type: 'ik_clear' });

    response = await fetchWithTimeout(`${server.base}/clips/victim`, { method: 'PUT', body: fourJointText, headers: auth });
    assert.equal(response.status, 201, await response.text());
    mark = client.messages.length;
    await client.next((m) => isFrame(m) && m.positions.length === 4, { from: mark, timeoutMs: 2000 });

    mark = client.messages.length;
    client.send(ik);
    const refused = await client.next(isError, { from: mark });
    assert.equal(refused.code, 'not_found', JSON.stringify(refused));
    assert.match(refused.message, /LeftUpLeg/);
    // frames go on, on the new skeleton, without IK
    const later = await client.next((m) => isFrame(m) && m.positions.length === 4,
      { from: client.messages.indexOf(refused) + 1 });
    assert.equal(later.ik, undefined);

    // IK on the new skeleton works; the clip replaced again (back to 27
    // joints) while IK is on: the chain is rebuilt on the new joints
    mark = client.messages.length;
    client.send({ type: 'ik', start: 'Hips', end: 'Neck', target: [3, 16, 2] });
    await client.next((m) => isFrame(m) && m.ik && m.positions.length === 4, { from: mark });
    response = await fetchWithTimeout(`${server.base}/clips/victim`, { method: 'PUT', body: walkText, headers: auth });
    assert.equal(response.status, 201);
    mark = client.messages.length;
    const big = await client.next((m) => isFrame(m) && m.positions.length === WALK.joints, { from: mark, timeoutMs: 2000 });
    assert.equal(typeof big.ik, 'object', 'Hips → Neck exists in walk too: IK stays on');
    client.close();
  });

  test('a failed solve turns IK off and says so once; the next clip change does not revive it', async () => {
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk' });
    let mark = client.messages.length;
    // two_bone needs exactly three joints: LeftUpLeg → LeftToeBase_end has five
    client.send({ type: 'ik', start: 'LeftUpLeg', end: 'LeftToeBase_end', target: [10, 20, 5], solver: 'two_bone' });
    const failed = await client.next(isError, { from: mark });
    assert.equal(failed.code, 'bad_argument');
    mark = client.messages.indexOf(failed) + 1;
    await sleep(300);
    const frames = client.framesSince(mark);
    assert.ok(frames.length >= 5);
    for (const f of frames) assert.equal(f.ik, undefined);
    assert.equal(client.messages.slice(mark).filter(isError).length, 0, 'the failure is reported once');
    client.close();
  });

  test('the stream\'s ik is POST /ik: same limits, same refusals', async () => {
    const target = [20, 60, 30];
    const limits = [{ joint: 'LeftForeArm', max_angle: 5 }, { joint: 'LeftArm', max_angle: 10 }];
    const body = { clip: 'walk', frame: 0, start: 'LeftArm', end: 'LeftHand_end', target, iterations: 50 };
    const post = async (extra) => {
      const r = await fetchWithTimeout(`${server.base}/ik`, {
        method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ ...body, ...extra }),
      });
      return { status: r.status, json: await r.json() };
    };
    const free = await post({});
    const limited = await post({ limits });
    assert.equal(limited.status, 200, JSON.stringify(limited.json));
    assert.ok(limited.json.error - free.json.error > 1, `limits change the answer: ${free.json.error} vs ${limited.json.error}`);

    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk' });
    await client.request({ type: 'pause' });
    const seek = await client.request({ type: 'seek', frame: 0 });
    await client.next(isFrame, { from: client.messages.indexOf(seek) + 1 });
    let mark = client.messages.length;
    client.send({ type: 'ik', start: 'LeftArm', end: 'LeftHand_end', target, iterations: 50, limits });
    const solved = await client.next(isFrame, { from: mark });
    assert.ok(Math.abs(solved.ik.error - limited.json.error) < 1e-4,
      `stream ${solved.ik.error}, POST /ik with limits ${limited.json.error}, without ${free.json.error}`);

    // an unknown field: POST /ik refuses it with 400, the stream with an error
    const unknown = await post({ bogus: 1 });
    assert.equal(unknown.status, 400);
    mark = client.messages.length;
    client.send({ type: 'ik', start: 'LeftArm', end: 'LeftHand_end', target, bogus: 1 });
    const refused = await client.next(isError, { from: mark });
    assert.equal(refused.code, unknown.json.error.code);
    assert.equal(refused.message, unknown.json.error.message);
    client.close();
  });

  test('the ack of a seek reports the state after it, as the frame shows it', async () => {
    const client = await StreamClient.open(server.wsPort);
    const cases = [
      { loop: false, seek: { frame: 200 }, t: 119 / 30, frame: 119 },
      { loop: true, seek: { frame: 200 }, t: 80 / 30, frame: 80 },
      { loop: false, seek: { t: -5 }, t: 0, frame: 0 },
      { loop: true, seek: { t: -5 }, t: 3, frame: 90 },
      { loop: false, seek: { t: 99 }, t: 119 / 30, frame: 119 },
    ];
    for (const c of cases) {
      await client.subscribe({ clip: 'walk', loop: c.loop });
      await client.request({ type: 'pause' });
      const ack = await client.request({ type: 'seek', ...c.seek });
      const what = `${JSON.stringify(c.seek)} loop ${c.loop}`;
      assert.equal(ack.of, 'seek');
      assert.ok(Math.abs(ack.t - c.t) < 1e-5, `${what}: ack t ${ack.t}, want ${c.t}`);
      const shown = await client.next(isFrame, { from: client.messages.indexOf(ack) + 1 });
      assert.equal(shown.frame, c.frame, what);
      assert.ok(Math.abs(shown.t - ack.t) < 1e-5, `${what}: frame t ${shown.t}, ack t ${ack.t}`);
    }
    client.close();
  });

  test('IK space "root": the target travels with the character (POST /ik and the stream)', async () => {
    // a point beside the left hip, in the root's frame: reachable by the
    // left leg on every frame of the walk, wherever the hips are. CCD gets
    // there with a straight leg, the knee bent backward and the foot folded
    // up 95°; this test is about the space, so it asks for no human limits
    // (with them CCD stalls at the straight knee; FABRIK bends it instead)
    const target = [12, -70, 12];
    const rotate = (q, v) => { // q = [x, y, z, w] applied to v
      const [x, y, z, w] = q;
      const t = [2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])];
      return [v[0] + w * t[0] + y * t[2] - z * t[1], v[1] + w * t[1] + z * t[0] - x * t[2], v[2] + w * t[2] + x * t[1] - y * t[0]];
    };
    for (const t of [0, 1.3, 2.9]) {
      const r = await fetchWithTimeout(`${server.base}/ik`, {
        method: 'POST', headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ clip: 'walk', t, start: 'LeftUpLeg', end: 'LeftToeBase', target, space: 'root', iterations: 100, limits: 'none' }),
      });
      const result = await r.json();
      assert.equal(r.status, 200, JSON.stringify(result));
      assert.equal(result.space, 'root');
      assert.equal(result.limits, 'none');
      const pose = await getJson(server, `/clips/walk/pose?t=${t}`);
      const turned = rotate(pose.orientations[0], target);
      const world = pose.positions[0].map((p, a) => p + turned[a]);
      for (let a = 0; a < 3; a++) assert.ok(Math.abs(result.target[a] - world[a]) < 1e-6, `t ${t}: target ${result.target} vs ${world}`);
      assert.equal(result.reached, true, `t ${t}: error ${result.error}`);
    }
    const bad = await fetchWithTimeout(`${server.base}/ik`, {
      method: 'POST', headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify({ clip: 'walk', start: 'LeftUpLeg', end: 'LeftToeBase', target, space: 'hips' }),
    });
    assert.equal(bad.status, 400);
    assert.equal((await bad.json()).error.message, '$.space: must be "world" or "root"');

    // the stream, playing: with space root every frame reaches the target;
    // the same numbers as a world target fall behind as the body walks
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk', fps: 30 });
    const errors = {};
    for (const space of ['root', 'world']) {
      const mark = client.messages.length;
      client.send({ type: 'ik', start: 'LeftUpLeg', end: 'LeftToeBase', target, space, iterations: 100, limits: 'none' });
      await sleep(1200);
      const frames = client.framesSince(mark).filter((f) => f.ik).slice(2);
      assert.ok(frames.length >= 20, `${space}: ${frames.length} frames with IK`);
      errors[space] = Math.max(...frames.map((f) => f.ik.error));
    }
    assert.ok(errors.root < 0.1, `space root: worst error ${errors.root}`);
    assert.ok(errors.world > 10, `space world: worst error ${errors.world}`);
    client.close();
  });

  test('the daemon stops cleanly after the regressions', async () => {
    closeAllClients();
    await stopCleanly(server);
  });
});

describe('stream frame grid: shared frames on k / fps of clip time', () => {
  let server;
  const auth = { Authorization: `Bearer ${TOKEN}` };
  const strip = ({ at, ...frame }) => frame; // eslint-disable-line no-unused-vars

  before(async () => {
    server = await startDaemon({ env: { BVHD_ADMIN_TOKEN: TOKEN } });
  });
  after(async () => {
    closeAllClients();
    await stopAll();
    removeTempDirs();
  });

  test('two subscribers at the same fps get identical frames at identical grid times', async () => {
    const a = await StreamClient.open(server.wsPort);
    await a.subscribe({ clip: 'walk', fps: 60 });
    await sleep(137); // b starts off a's phase, and at a clip time off the grid
    const b = await StreamClient.open(server.wsPort);
    await b.subscribe({ clip: 'walk', fps: 60, from: 0.3 + 0.4 / 60 });
    const ba = await StreamClient.open(server.wsPort);
    await ba.subscribe({ clip: 'walk', fps: 60, format: 'binary' });
    const bb = await StreamClient.open(server.wsPort);
    await bb.subscribe({ clip: 'walk', fps: 60, format: 'binary', from: 0.3 });
    await sleep(1500);
    for (const c of [a, b, ba, bb]) c.close();
    const byT = (client) => new Map(client.messages.filter(isFrame).map((f) => [f.t, f]));
    const [fa, fb] = [byT(a), byT(b)];
    // from 0.3 + 0.4/60 snaps to 18/60; a thread late for that first tick
    // (a loaded CI host) skips to the frame it is on time for, so a step or
    // two later is allowed here (the seek test below judges the rounding on a
    // paused client, where nothing can be late)
    const firstB = b.messages.find(isFrame).t * 60;
    assert.ok(Math.abs(firstB - Math.round(firstB)) < 1e-4 && Math.round(firstB) >= 18 && Math.round(firstB) <= 20,
      `from 0.3 + 0.4/60 starts at ${firstB}/60, want 18/60`);
    let common = 0;
    for (const [t, frame] of fa) {
      assert.ok(Math.abs(t * 60 - Math.round(t * 60)) < 1e-4, `t ${t} is on the 1/60 grid`);
      if (!fb.has(t)) continue;
      common++;
      assert.deepEqual(strip(fb.get(t)), strip(frame), `frames at t ${t}`);
    }
    assert.ok(common >= 30, `${common} grid times seen by both`);
    const binaryByT = (client) => new Map(client.messages.filter(isFrame).map((f) => [f.binary.readDoubleLE(16), f.binary]));
    const [xa, xb] = [binaryByT(ba), binaryByT(bb)];
    let commonBinary = 0;
    for (const [t, bytes] of xa) {
      if (!xb.has(t)) continue;
      commonBinary++;
      assert.ok(bytes.equals(xb.get(t)), `binary frames at t ${t}`);
    }
    assert.ok(commonBinary >= 30, `${commonBinary} binary grid times seen by both`);
  });

  test('seek snaps to the nearest grid point, and the paused frame shows it', async () => {
    const client = await StreamClient.open(server.wsPort);
    await client.subscribe({ clip: 'walk', fps: 60 });
    await client.request({ type: 'pause' });
    for (const [t, snapped] of [[1.004, 1], [1.0091, 61 / 60], [2.5 + 0.49 / 60, 2.5], [-0.004, 0]]) {
      const ack = await client.request({ type: 'seek', t });
      assert.ok(Math.abs(ack.t - snapped) < 1e-6, `seek ${t} at 60 fps acks ${ack.t}, want ${snapped}`);
      const shown = await client.next(isFrame, { from: client.messages.indexOf(ack) + 1 });
      assert.ok(Math.abs(shown.t - snapped) < 1e-6, `seek ${t} shows ${shown.t}`);
    }
    // speed 2 at 60 fps: the grid is 1/30 s
    await client.request({ type: 'speed', value: 2 });
    const ack = await client.request({ type: 'seek', t: 1.02 });
    assert.ok(Math.abs(ack.t - 31 / 30) < 1e-6, `seek 1.02 at speed 2 acks ${ack.t}, want 31/30`);
    client.close();
  });

  test('a replaced clip switches every subscriber of its grid to the new entry', async () => {
    const walkText = readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'));
    let response = await fetchWithTimeout(`${server.base}/clips/shared`, { method: 'PUT', body: walkText, headers: auth });
    assert.equal(response.status, 201);
    const clients = [];
    for (let i = 0; i < 2; i++) {
      const c = await StreamClient.open(server.wsPort);
      await c.subscribe({ clip: 'shared', fps: 20 });
      clients.push(c);
    }
    await sleep(300);
    const marks = clients.map((c) => c.messages.length);
    response = await fetchWithTimeout(`${server.base}/clips/shared`, { method: 'PUT', body: tinyText, headers: auth });
    assert.equal(response.status, 201);
    await sleep(600);
    for (const c of clients) c.close();
    const news = clients.map((c, i) => {
      const frames = c.framesSince(marks[i]);
      const first = frames.findIndex((f) => f.positions.length !== WALK.joints);
      assert.ok(first >= 0, 'the new skeleton arrives');
      const after = frames.slice(first);
      assert.ok(after.every((f) => f.positions.length === after[0].positions.length), 'no old frame after the first new one');
      return new Map(after.map((f) => [f.t, f]));
    });
    let common = 0;
    for (const [t, frame] of news[0]) {
      if (!news[1].has(t)) continue;
      common++;
      assert.deepEqual(strip(news[1].get(t)), strip(frame));
    }
    assert.ok(common >= 5, `${common} new frames seen by both`);
    const tiny = await getJson(server, '/clips/shared/frames/1');
    const shown = [...news[0].values()].find((f) => f.frame === 1 && Math.abs(f.time - tiny.time) < 1e-9);
    if (shown) assert.deepEqual(shown.positions, tiny.positions);
  });
});

// ws_threads 3 (more threads than this machine may have cores): the first
// thread accepts and hands sockets to the least loaded one, so clients
// opened together land on every thread; each has its own schedule and
// grid cache, and they share the admission table and the counters.
describe('stream threads: a daemon with ws_threads 3', () => {
  const CONFIG = { ws_threads: 3, ws_max_per_address: 7 };
  let server;

  before(async () => {
    server = await startDaemon({ config: CONFIG });
  });
  after(async () => {
    closeAllClients();
    await stopAll();
    removeTempDirs();
  });

  test('clients on every thread get their frames; /metrics counts them all', async () => {
    const clients = await Promise.all(Array.from({ length: 6 }, () => StreamClient.open(server.wsPort)));
    try {
      await Promise.all(clients.map((c, i) => c.subscribe({ clip: 'walk', fps: 60, format: i % 2 ? 'binary' : 'json' })));
      // counts, not timing (the stream tests above judge the schedule)
      await eventually(() => clients.every((c) => c.messages.filter(isFrame).length >= 30), 10000,
        'every client has 30 frames');
      // paused (the ack follows any frame already written): the counters stand still
      await Promise.all(clients.map((c) => c.request({ type: 'pause' })));
      const text = await getMetrics(server);
      assert.equal(metric(text, 'bvhd_websocket_clients'), 6);
      const counters = clientCounters(text);
      assert.equal(Object.keys(counters).length, 6, `per-client lines: ${JSON.stringify(counters)}`);
      const sent = Object.values(counters).reduce((sum, c) => sum + c.sent, 0);
      assert.equal(metric(text, 'bvhd_websocket_frames_sent_total'), sent);
      const received = clients.reduce((sum, c) => sum + c.messages.filter(isFrame).length, 0);
      assert.ok(sent >= received && sent <= received + 6, `sent ${sent}, received ${received}`);
      // the same frame on every thread: each thread's grid encodes it alike.
      // Compared at the grid times every JSON client got, not their first
      // frames: a thread that falls behind (a loaded CI host) skips the frames
      // it is late for, so two first frames may lie a grid step apart.
      const byTime = clients.filter((c, i) => i % 2 === 0)
        .map((c) => new Map(c.messages.filter(isFrame).map((f) => [f.t, f.positions])));
      const common = [...byTime[0].keys()].filter((t) => byTime.every((m) => m.has(t)));
      assert.ok(common.length >= 10, `${common.length} grid times seen by every JSON client`);
      for (const t of common) {
        const positions = byTime[0].get(t);
        assert.ok(Array.isArray(positions) && positions.length > 0);
        for (const m of byTime) assert.deepEqual(m.get(t), positions, `frame at t ${t}`);
      }
    } finally {
      // a failure above must not leave the slots of the next test taken
      for (const c of clients) c.close();
    }
    await eventually(async () => metric(await getMetrics(server), 'bvhd_websocket_clients') === 0, 3000,
      'bvhd_websocket_clients back to 0');
  });

  test('ws_max_per_address counts the connections of every thread', async () => {
    const clients = [];
    for (let i = 0; i < CONFIG.ws_max_per_address; i++) clients.push(await StreamClient.open(server.wsPort));
    await assert.rejects(StreamClient.open(server.wsPort), 'one past ws_max_per_address was served');
    clients.pop().close();
    await eventually(async () => {
      try {
        clients.push(await StreamClient.open(server.wsPort));
        return true;
      } catch {
        return false;
      }
    }, 3000, 'a slot freed by a close');
    for (const c of clients) c.close();
    // the next test opens 6 of the 7 slots at once: let these closes free theirs first
    // (without the wait it was once refused "too many connections from this address")
    await eventually(async () => metric(await getMetrics(server), 'bvhd_websocket_clients') === 0, 3000,
      'bvhd_websocket_clients back to 0');
  });

  test('the daemon stops cleanly with streaming clients on every thread', async () => {
    const clients = await Promise.all(Array.from({ length: 6 }, () => StreamClient.open(server.wsPort)));
    await Promise.all(clients.map((c) => c.subscribe({ clip: 'walk', fps: 60 })));
    await sleep(300);
    await stopCleanly(server);
  });
});
