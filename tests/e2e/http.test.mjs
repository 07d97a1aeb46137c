// http.test.mjs - the real daemon over real HTTP.
//
// `bvhd serve` runs on a free loopback port over a temporary clips directory
// and web root. Every route and every error is checked with real requests;
// served frames are compared with `bvhd fk`, clip objects with `bvhd info`.
// Daemons are killed in `after` hooks, so a failure never leaves one running.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import {
  copyFileSync, existsSync, mkdirSync, mkdtempSync, readdirSync, readFileSync, rmSync, statSync, symlinkSync,
  writeFileSync,
} from 'node:fs';
import net from 'node:net';
import path from 'node:path';
import { setTimeout as sleep } from 'node:timers/promises';
import { projectRoot, runBvhd, runJson, sharedCorpus, tempDir } from './helpers.mjs';
import {
  fetchWithTimeout, rawConnection, rawRequest, runServeExpectingFailure, startServer, stopAll,
} from './server.mjs';

const corpus = sharedCorpus();
const TOKEN = 'e2e-admin-token-0123456789';
const ALLOWED_ORIGIN = 'http://viewer.test';
const FRAME_LIMIT = 40;        // max_frames_per_request of the main server
const IK_BODY_LIMIT = 2048;    // max_ik_body_bytes
const UPLOAD_LIMIT = 262144;   // max_upload_bytes

// ---- clips written here --------------------------------------------------

// An upper body with an arm and a leg: 8 joints (End Sites included), 21
// channels per frame, 4 frames of 0.25 s.
const reachBvh = `HIERARCHY
ROOT Pelvis
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 8 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT UpperArm
    {
      OFFSET 3 4 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT Forearm
      {
        OFFSET 5 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT Hand
        {
          OFFSET 5 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {
            OFFSET 2 0 0
          }
        }
      }
    }
  }
  JOINT Thigh
  {
    OFFSET 1 -1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -10 0
    }
  }
}
MOTION
Frames: 4
Frame Time: 0.25
0 11 0 0 0 0 0 0 0 0 0 0 20 0 0 0 0 0 0 0 0
1 11 0.5 0 10 0 5 0 0 30 0 10 40 0 0 0 15 0 0 0 -10
2 11.5 1 0 20 5 10 5 0 60 -10 20 60 0 0 10 30 0 0 0 -20
3 11 1.5 0 30 10 5 0 5 90 0 0 30 10 0 0 0 0 5 5 -30
`;
const reachJoints = ['Pelvis', 'Chest', 'UpperArm', 'Forearm', 'Hand', 'Hand_end', 'Thigh', 'Thigh_end'];
const reachRows = reachBvh.trim().split('\n').slice(-4).map((row) => row.split(' ').map(Number));

// The same clip with an unknown channel name on one line: bvhd refuses it.
const brokenNeedle = 'CHANNELS 3 Zrotation Xrotation Yrotation\n    JOINT UpperArm';
const brokenBvh = reachBvh.replace(brokenNeedle, 'CHANNELS 3 Zrotation Xrotation Qrotation\n    JOINT UpperArm');
const brokenLine = reachBvh.slice(0, reachBvh.indexOf(brokenNeedle)).split('\n').length;

// Two versions of one clip for replacement: same skeleton and frame count,
// root x offset by `shift` so every frame tells which version it came from.
function spinBvh(shift) {
  return `HIERARCHY
ROOT Base
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT Arm
  {
    OFFSET 0 4 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 0 6
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.1
${shift} 0 0 0 0 0 0 0 0
${shift + 1} 0 0 45 0 0 0 30 0
${shift + 2} 0 0 90 0 0 0 60 0
`;
}
const spinA = spinBvh(0);
const spinB = spinBvh(100);

// ---- small helpers -------------------------------------------------------

// Deep comparison where numbers may differ by rel × |expected| + abs.
function assertNear(actual, expected, { rel = 1e-6, abs = 1e-12 } = {}, where = '$') {
  if (typeof expected === 'number') {
    assert.equal(typeof actual, 'number', `${where}: ${actual} is not a number`);
    assert.ok(Math.abs(actual - expected) <= rel * Math.abs(expected) + abs,
      `${where}: ${actual} differs from ${expected}`);
  } else if (Array.isArray(expected)) {
    assert.ok(Array.isArray(actual), `${where} is not an array`);
    assert.equal(actual.length, expected.length, `${where}: length`);
    expected.forEach((value, i) => assertNear(actual[i], value, { rel, abs }, `${where}[${i}]`));
  } else if (expected !== null && typeof expected === 'object') {
    assert.deepEqual(Object.keys(actual).sort(), Object.keys(expected).sort(), `${where}: keys`);
    for (const key of Object.keys(expected)) assertNear(actual[key], expected[key], { rel, abs }, `${where}.${key}`);
  } else {
    assert.equal(actual, expected, where);
  }
}

// A served FRAME against a `bvhd fk` FRAME. The server prints 7 significant
// digits: positions within 1e-5 × the clip's height, orientations (unit
// quaternions) within 1e-6.
function assertFrameNear(actual, expected, height, where) {
  assert.deepEqual(Object.keys(actual).sort(), ['frame', 'orientations', 'positions', 'time'], where);
  assert.equal(actual.frame, expected.frame, `${where}: frame number`);
  assertNear(actual.time, expected.time, { rel: 1e-6, abs: 1e-9 }, `${where}.time`);
  assertNear(actual.positions, expected.positions, { rel: 0, abs: 1e-5 * Math.max(height, 1) }, `${where}.positions`);
  assertNear(actual.orientations, expected.orientations, { rel: 0, abs: 1e-6 }, `${where}.orientations`);
}

// Asserts the uniform error shape {"error":{"code","message"[, "line"]}}
// with a JSON Content-Type and the given status; returns the error object.
async function expectError(response, status, code) {
  const text = await response.text();
  assert.equal(response.status, status, `status of ${response.url}: ${text}`);
  assert.match(response.headers.get('content-type') || '', /^application\/json/, `content-type: ${text}`);
  const body = JSON.parse(text);
  assert.deepEqual(Object.keys(body), ['error'], text);
  const keys = Object.keys(body.error).sort();
  assert.ok(keys.join() === 'code,message' || keys.join() === 'code,line,message', text);
  assert.equal(typeof body.error.message, 'string');
  assert.ok(body.error.message.length > 0);
  if (code) assert.equal(body.error.code, code, text);
  return body.error;
}

// The same check on a raw response ({status, headers, body: Buffer}).
function expectRawError(response, status, where) {
  const text = response.body.toString('utf8');
  assert.equal(response.status, status, `${where}: ${text}`);
  assert.match(response.headers['content-type'] || '', /^application\/json/, where);
  const body = JSON.parse(text);
  assert.equal(typeof body.error.code, 'string', where);
  assert.equal(typeof body.error.message, 'string', where);
  return body.error;
}

// Prometheus text → {"name{labels}": value}.
function parseMetrics(text) {
  const values = {};
  for (const line of text.split('\n')) {
    if (line === '' || line.startsWith('#')) continue;
    const m = line.match(/^([a-z_]+(?:\{[^}]*\})?) (\S+)$/);
    assert.ok(m, `not an exposition line: ${line}`);
    values[m[1]] = Number(m[2]);
  }
  return values;
}

const escapeRegex = (text) => text.replace(/[.*+?^${}()|[\]\\]/g, '\\$&');
const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);

// ---- the main daemon: config file, admin token, CORS, a web root ---------

describe('bvhd serve: every route over HTTP', () => {
  let root, clipsDir, webDir, secretText, server, base;
  let clips = []; // {id, file, info} of every clip that should load, in id order

  const clipFile = (id) => path.join(clipsDir, `${id}.bvh`);
  const scratchDir = () => mkdtempSync(path.join(root, 'scratch', 'x-'));
  const get = (urlPath, options) => fetchWithTimeout(base + urlPath, options);
  const getJson = async (urlPath, options) => {
    const response = await get(urlPath, options);
    const text = await response.text();
    assert.equal(response.status, 200, `GET ${urlPath}: ${text}`);
    assert.match(response.headers.get('content-type'), /^application\/json/);
    return JSON.parse(text);
  };
  const put = (id, body, token = TOKEN) => fetchWithTimeout(`${base}/clips/${id}`, {
    method: 'PUT',
    body,
    headers: token === null ? {} : { Authorization: `Bearer ${token}` },
  });
  const postIk = (body, headers = { 'Content-Type': 'application/json' }) => fetchWithTimeout(`${base}/ik`, {
    method: 'POST',
    body: typeof body === 'string' ? body : JSON.stringify(body),
    headers,
  });

  before(async () => {
    root = tempDir('bvhd-http-');
    clipsDir = path.join(root, 'clips');
    webDir = path.join(root, 'web');
    mkdirSync(clipsDir);
    mkdirSync(path.join(webDir, 'sub'), { recursive: true });
    mkdirSync(path.join(root, 'outside'));
    mkdirSync(path.join(root, 'scratch'));

    writeFileSync(clipFile('reach'), reachBvh);
    writeFileSync(clipFile('spin'), spinA);
    writeFileSync(clipFile('broken'), brokenBvh);
    const walk = path.join(projectRoot, 'clips', 'walk.bvh');
    if (existsSync(walk)) copyFileSync(walk, clipFile('walk'));
    if (!corpus.skip) {
      for (const name of ['pybvh_rotation_first_root', 'comp3360_2024_motion_running', 'lafan1resolved_geno_bind']) {
        copyFileSync(path.join(corpus.dir, `${name}.bvh`), clipFile(name));
      }
    }
    const ids = readdirSync(clipsDir).filter((n) => n !== 'broken.bvh').map((n) => n.slice(0, -4)).sort();
    clips = ids.map((id) => ({ id, file: clipFile(id), info: runJson(['info', clipFile(id)]) }));

    // the web root, a secret beside it, and symlinks that point out of it
    secretText = `TOP-SECRET-${process.pid}-${Date.now()}`;
    writeFileSync(path.join(root, 'secret.txt'), secretText);
    writeFileSync(path.join(root, 'outside', 'secret2.txt'), secretText);
    writeFileSync(path.join(webDir, 'index.html'), '<!doctype html>\n<title>bvhd</title>\n<script type="module" src="app.js"></script>\n');
    writeFileSync(path.join(webDir, 'app.js'), 'export const answer = 42;\n');
    writeFileSync(path.join(webDir, 'style.css'), 'body { margin: 0; }\n');
    writeFileSync(path.join(webDir, 'sub', 'index.html'), '<p>sub</p>\n');
    symlinkSync(path.join(root, 'secret.txt'), path.join(webDir, 'leak.txt'));
    symlinkSync(path.join(root, 'outside'), path.join(webDir, 'outside'));
    symlinkSync('style.css', path.join(webDir, 'alias.css'));

    const config = path.join(root, 'bvhd.json');
    writeFileSync(config, JSON.stringify({
      _comment: 'written by http.test.mjs',
      threads: 4,
      max_frames_per_request: FRAME_LIMIT,
      max_ik_body_bytes: IK_BODY_LIMIT,
      max_upload_bytes: UPLOAD_LIMIT,
      cors_origins: [ALLOWED_ORIGIN],
    }, null, 2));
    server = await startServer({
      args: ['--config', config, '--clips', clipsDir, '--port', '0', '--ws-port', '0', '--web', webDir],
      env: { BVHD_ADMIN_TOKEN: TOKEN },
      cwd: root,
    });
    base = server.base;
  });

  after(async () => {
    await stopAll();
    if (root) rmSync(root, { recursive: true, force: true });
  });

  test('startup loads every good clip and refuses the malformed one with file:line: message', async () => {
    const log = server.log();
    assert.match(log, /uploads enabled/);
    assert.match(log, new RegExp(`bvhd: clip refused: ${escapeRegex(clipFile('broken'))}:${brokenLine}: .*Qrotation`));
    assert.match(log, new RegExp(`bvhd: ${clips.length} clips loaded, 1 refused, from `));
    for (const clip of clips) {
      assert.match(log, new RegExp(`bvhd: clip ${escapeRegex(clip.id)} loaded: ${clip.info.joints.length} joints, ${clip.info.frames} frames`));
    }
    const list = await getJson('/clips');
    assert.deepEqual(list.clips.map((c) => c.id), clips.map((c) => c.id));
    for (const [i, entry] of list.clips.entries()) {
      const info = clips[i].info;
      assertNear(entry, {
        id: clips[i].id, frames: info.frames, frame_time: info.frame_time, fps: info.fps,
        duration: info.duration, joints: info.joints.length,
      }, { rel: 1e-6 }, entry.id);
    }
    await expectError(await get('/clips/broken'), 404, 'not_found');
    // --ws-port 0: the stream, when there is one, took a free port and /clips names it
    const streaming = log.match(/bvhd: streaming on ws:\/\/127\.0\.0\.1:(\d+)\/stream/);
    if (streaming) {
      assert.deepEqual(list.stream, { port: Number(streaming[1]), path: '/stream', protocol: 'bvhd.v1', url: null });
      assert.notEqual(list.stream.port, 0);
    }
  });

  test('every socket the daemon listens on is bound to the bind address 127.0.0.1', { skip: !existsSync('/proc/net/tcp') && 'needs /proc/net/tcp (Linux)' }, async () => {
    // bind defaults to 127.0.0.1: neither the HTTP port nor the WebSocket
    // port may be reachable on other interfaces. /proc/net/tcp{,6} lists the
    // listening sockets (state 0A) with their local address in hex.
    const list = await getJson('/clips');
    const ports = [server.port, ...(list.stream ? [list.stream.port] : [])];
    const listening = [];
    for (const table of ['/proc/net/tcp', '/proc/net/tcp6']) {
      if (!existsSync(table)) continue;
      for (const line of readFileSync(table, 'utf8').split('\n').slice(1)) {
        const fields = line.trim().split(/\s+/);
        if (fields.length < 4 || fields[3] !== '0A') continue;
        const [address, port] = fields[1].split(':');
        if (ports.includes(parseInt(port, 16))) listening.push({ port: parseInt(port, 16), address });
      }
    }
    const loopback = ['0100007F', '0000000000000000FFFF00000100007F'];
    for (const port of ports) {
      const sockets = listening.filter((l) => l.port === port);
      assert.ok(sockets.length >= 1, `nothing listens on ${port}`);
      for (const socket of sockets) {
        assert.ok(loopback.includes(socket.address.toUpperCase()),
          `port ${port}${port === server.port ? ' (HTTP)' : ' (WebSocket)'} listens on ${socket.address}, not 127.0.0.1`);
      }
    }
  });

  test('GET /clips/{id} is the object `bvhd info` prints; ETag, 304 and HEAD', async () => {
    for (const clip of clips) {
      const response = await get(`/clips/${clip.id}`);
      assert.equal(response.status, 200);
      const etag = response.headers.get('etag');
      assert.match(etag, /^"[0-9a-f]+-c\d+-info"$/);
      assertNear(await response.json(), clip.info, { rel: 1e-6 }, clip.id);
      const again = await get(`/clips/${clip.id}`, { headers: { 'If-None-Match': etag } });
      assert.equal(again.status, 304);
      assert.equal((await again.arrayBuffer()).byteLength, 0);
      assert.equal(again.headers.get('etag'), etag);
    }
    const head = await get('/clips/reach', { method: 'HEAD' });
    assert.equal(head.status, 200);
    assert.equal((await head.arrayBuffer()).byteLength, 0);
    const error = await expectError(await get('/clips/ghost'), 404, 'not_found');
    assert.match(error.message, /no clip 'ghost'/);
    await expectError(await get('/clips/.hidden'), 404, 'not_found');
  });

  test('GET /clips/{id}/frames/{n} equals `bvhd fk --frame n` for every clip', async () => {
    for (const clip of clips) {
      const last = clip.info.frames - 1;
      for (const n of [...new Set([0, Math.floor(last / 2), last])]) {
        const response = await get(`/clips/${clip.id}/frames/${n}`);
        assert.equal(response.status, 200);
        assert.match(response.headers.get('content-type'), /^application\/json/);
        const expected = runJson(['fk', clip.file, '--frame', String(n)]).frames[0];
        assertFrameNear(await response.json(), expected, clip.info.height, `${clip.id} frame ${n}`);
        const etag = response.headers.get('etag');
        assert.match(etag, new RegExp(`^"[0-9a-f]+-c\\d+-f${n}"$`));
        assert.equal((await get(`/clips/${clip.id}/frames/${n}`, { headers: { 'If-None-Match': etag } })).status, 304);
      }
      for (const bad of [String(clip.info.frames), '-1', 'abc', '1e2', '0x1']) {
        const error = await expectError(await get(`/clips/${clip.id}/frames/${bad}`), 404, 'not_found');
        assert.match(error.message, new RegExp(`frames 0 to ${last}`));
      }
    }
    await expectError(await get('/clips/ghost/frames/0'), 404, 'not_found');
  });

  test('GET /clips/{id}/frames?from&to&step equals `bvhd fk --frames`; ranges over the limit are 422 limit', async () => {
    for (const clip of clips) {
      const n = clip.info.frames;
      const step = Math.max(1, Math.ceil(n / FRAME_LIMIT));
      const body = await getJson(`/clips/${clip.id}/frames?from=0&to=${n}&step=${step}`);
      const expected = runJson(['fk', clip.file, '--frames', `0:${n}:${step}`]).frames;
      assert.deepEqual(Object.keys(body), ['frames']);
      assert.equal(body.frames.length, expected.length);
      body.frames.forEach((f, i) => assertFrameNear(f, expected[i], clip.info.height, `${clip.id} range[${i}]`));
    }
    // defaults: from 0, to the end, step 1; an empty range is allowed
    const reach = await getJson('/clips/reach/frames');
    assert.deepEqual(reach.frames.map((f) => f.frame), [0, 1, 2, 3]);
    assert.deepEqual((await getJson('/clips/reach/frames?from=1&to=4&step=2')).frames.map((f) => f.frame), [1, 3]);
    assert.deepEqual((await getJson('/clips/reach/frames?from=2&to=2')).frames, []);
    // more frames than max_frames_per_request: 422 naming the limit (the
    // status of `limit` everywhere, uploads too)
    const many = clips.find((c) => c.info.frames > FRAME_LIMIT);
    if (many) {
      const error = await expectError(await get(`/clips/${many.id}/frames`), 422, 'limit');
      assert.match(error.message, new RegExp(`${many.info.frames} frames, over the limit of ${FRAME_LIMIT}`));
      assert.match(error.message, /max_frames_per_request/);
      await expectError(await get(`/clips/${many.id}/frames?from=0&to=${FRAME_LIMIT + 1}`), 422, 'limit');
      const exact = await getJson(`/clips/${many.id}/frames?from=0&to=${FRAME_LIMIT}`);
      assert.equal(exact.frames.length, FRAME_LIMIT);
    }
    for (const query of ['from=5', 'from=-1', 'from=x', 'from=2&to=1', 'to=5', 'step=0', 'step=-2', 'step=1.5', 'to=']) {
      const error = await expectError(await get(`/clips/reach/frames?${query}`), 400, 'bad_argument');
      const name = query.split('=')[0] === 'from' && query.includes('to=') ? 'to' : query.split('=')[0];
      assert.match(error.message, new RegExp(`^\\?${name}: `), query);
    }
    assert.match((await expectError(await get('/clips/reach/frames?to=5'), 400)).message, /0 <= from <= to <= 4/);
    // every decoder is strict: an unknown parameter is refused, on every route
    for (const url of ['/clips/reach/frames?form=1', '/clips/reach/frames/0?x', '/clips?limit=2', '/healthz?verbose=1']) {
      const error = await expectError(await get(url), 400, 'bad_argument');
      assert.match(error.message, /unknown parameter/, url);
    }
    await expectError(await get('/clips/ghost/frames'), 404, 'not_found');
  });

  test('binary frames: the BVHF header and float32 positions identical to `bvhd fk --format f32`', async () => {
    for (const clip of clips) {
      const n = clip.info.frames;
      const from = Math.min(1, n - 1);
      const step = Math.max(1, Math.ceil((n - from) / FRAME_LIMIT));
      const response = await get(`/clips/${clip.id}/frames?from=${from}&to=${n}&step=${step}`,
        { headers: { Accept: 'application/octet-stream' } });
      assert.equal(response.status, 200);
      assert.equal(response.headers.get('content-type'), 'application/octet-stream');
      const data = Buffer.from(await response.arrayBuffer());
      const joints = clip.info.joints.length;
      const count = Math.floor((n - from - 1) / step) + 1;
      assert.equal(data.length, 32 + count * joints * 3 * 4, clip.id);
      assert.equal(data.toString('latin1', 0, 4), 'BVHF');
      assert.equal(data.readUInt32LE(4), 1, 'version');
      assert.equal(data.readUInt32LE(8), count, 'frames');
      assert.equal(data.readUInt32LE(12), joints, 'joints');
      assert.equal(data.readUInt32LE(16), from, 'first');
      assert.equal(data.readUInt32LE(20), step, 'step');
      assert.equal(data.readFloatLE(24), Math.fround(clip.info.frame_time), 'frame_time');
      assert.equal(data.readUInt32LE(28), 0, 'reserved');
      const cli = runBvhd(['fk', clip.file, '--frames', `${from}:${n}:${step}`, '--format', 'f32']);
      assert.equal(cli.status, 0, cli.stderr);
      // both are fk_frames_f32 (float32 FK), whatever the frame split
      assert.ok(data.subarray(32).equals(cli.stdout), `${clip.id}: positions differ from bvhd fk --format f32`);
    }
    // the limit holds for the binary form too
    const many = clips.find((c) => c.info.frames > FRAME_LIMIT);
    if (many) {
      await expectError(await get(`/clips/${many.id}/frames`, { headers: { Accept: 'application/octet-stream' } }), 422, 'limit');
    }
  });

  test('GET /clips/{id}/pose?t=&loop= equals `bvhd fk --time T [--loop]`', async () => {
    for (const clip of clips) {
      const d = clip.info.duration;
      const cases = [[0, false], [d * 0.37, false], [d + 0.3, false], [-0.5, false], [d * 1.37, true], [d * 2 + 0.01, true]];
      for (const [t, loop] of cases) {
        const query = `t=${t}${loop ? '&loop=1' : ''}`;
        const served = await getJson(`/clips/${clip.id}/pose?${query}`);
        const expected = runJson(['fk', clip.file, '--time', String(t), ...(loop ? ['--loop'] : [])]).frames[0];
        assertFrameNear(served, expected, clip.info.height, `${clip.id} pose ${query}`);
      }
    }
    // loop=true and loop=0 spellings
    const a = await getJson('/clips/reach/pose?t=1.3&loop=true');
    const b = await getJson('/clips/reach/pose?t=0.3');
    assert.deepEqual(a.positions, b.positions);
    const clamped = await getJson('/clips/reach/pose?t=1.3&loop=0');
    assert.equal(clamped.frame, 3);
    for (const query of ['', 't=', 't=abc', 't=1e999', 't=nan', 't=1s', 't=1&loop=yes']) {
      await expectError(await get(`/clips/reach/pose?${query}`), 400, 'bad_argument');
    }
    await expectError(await get('/clips/ghost/pose?t=0'), 404, 'not_found');
  });

  test('GET /clips/{id}/rest is frame -1, equal to `bvhd fk --rest`', async () => {
    for (const clip of clips) {
      const response = await get(`/clips/${clip.id}/rest`);
      assert.equal(response.status, 200);
      assert.match(response.headers.get("etag"), /^"[0-9a-f]+-c\d+-rest"$/);
      const served = await response.json();
      assert.equal(served.frame, -1);
      assertFrameNear(served, runJson(['fk', clip.file, '--rest']).frames[0], clip.info.height, `${clip.id} rest`);
    }
    await expectError(await get('/clips/ghost/rest'), 404, 'not_found');
  });

  test('GET /clips/{id}/bvh is an attachment that `bvhd` reads back to the same clip', async () => {
    for (const clip of clips) {
      const response = await get(`/clips/${clip.id}/bvh`);
      assert.equal(response.status, 200);
      assert.equal(response.headers.get('content-type'), 'text/plain; charset=utf-8');
      assert.equal(response.headers.get('content-disposition'), `attachment; filename="${clip.id}.bvh"`);
      const file = path.join(scratchDir(), `${clip.id}.bvh`);
      writeFileSync(file, Buffer.from(await response.arrayBuffer()));
      const back = runJson(['info', file]);
      assert.deepEqual(back.joints.map((j) => [j.name, j.parent, j.channels, j.end_site]),
        clip.info.joints.map((j) => [j.name, j.parent, j.channels, j.end_site]), clip.id);
      assertNear(back.joints.map((j) => j.offset), clip.info.joints.map((j) => j.offset), { rel: 1e-9, abs: 1e-9 }, clip.id);
      assert.equal(back.frames, clip.info.frames);
      assertNear(back.frame_time, clip.info.frame_time, { rel: 1e-9 });
      const n = clip.info.frames - 1;
      assertFrameNear(runJson(['fk', file, '--frame', String(n)]).frames[0],
        runJson(['fk', clip.file, '--frame', String(n)]).frames[0], clip.info.height, `${clip.id} via /bvh`);
    }
    await expectError(await get('/clips/ghost/bvh'), 404, 'not_found');
  });

  test('POST /ik returns the result object; its channels row reproduces the pose', async () => {
    const target = [8, 16, 3];
    const request = { clip: 'reach', frame: 0, start: 'UpperArm', end: 'Hand_end', target, solver: 'fabrik', iterations: 100 };
    const response = await postIk(request);
    assert.equal(response.status, 200);
    assert.match(response.headers.get('content-type'), /^application\/json/);
    const result = await response.json();
    for (const key of ['solver', 'reached', 'error', 'iterations', 'trace', 'elapsed_us', 'chain', 'frame', 'rotations', 'root_position', 'channels', 'clip']) {
      assert.ok(key in result, key);
    }
    assert.equal(result.clip, 'reach');
    assert.equal(result.solver, 'fabrik');
    assert.equal(result.reached, true);
    assert.deepEqual(result.chain, ['UpperArm', 'Forearm', 'Hand', 'Hand_end']);
    assert.equal(result.trace.length, result.iterations);
    assert.equal(result.rotations.length, reachJoints.length);
    assert.equal(result.channels.length, 21);
    const end = reachJoints.indexOf('Hand_end');
    assert.ok(Math.abs(dist(result.frame.positions[end], target) - result.error) < 1e-9);
    assert.ok(result.error < 0.05, `error ${result.error}`);
    // the channels row, written into the clip's MOTION and read back by bvhd fk
    const file = path.join(scratchDir(), 'solved.bvh');
    writeFileSync(file, `${reachBvh.slice(0, reachBvh.indexOf('MOTION'))}MOTION\nFrames: 1\nFrame Time: 0.25\n${result.channels.join(' ')}\n`);
    const back = runJson(['fk', file, '--frame', '0']).frames[0];
    assertNear(back.positions, result.frame.positions, { rel: 0, abs: 1e-7 }, 'fk of the solved channels');
    // the same pose given as "channels" instead of "frame" gives the same answer
    const fromChannels = await postIk({ ...request, frame: undefined, channels: reachRows[0] });
    assert.equal(fromChannels.status, 200);
    const same = await fromChannels.json();
    assertNear(same.frame.positions, result.frame.positions, { rel: 0, abs: 1e-9 });
    assertNear(same.channels, result.channels, { rel: 0, abs: 1e-9 });
    // "t" and "rest" sources, and the default solver
    const atTime = await postIk({ clip: 'reach', t: 0.25, start: 'Chest', end: 'Hand', target: [6, 20, 2] });
    assert.equal(atTime.status, 200);
    assert.deepEqual((await atTime.json()).chain, ['Chest', 'UpperArm', 'Forearm', 'Hand']);
    const atRest = await postIk({ clip: 'reach', rest: true, start: 'UpperArm', end: 'Hand', target: [9, 20, 0], solver: 'two_bone' });
    assert.equal(atRest.status, 200);
    const two = await atRest.json();
    assert.equal(two.frame.frame, -1);
    assert.equal(two.reached, true);
  });

  test('POST /ik errors: 400 with line and for a non-finite target, 404 unknown joint, 415, 413, 404, 405', async () => {
    const good = { clip: 'reach', frame: 0, start: 'UpperArm', end: 'Hand_end', target: [8, 16, 3] };
    const syntax = await expectError(await postIk('{\n  "clip": "reach",\n  "start": oops\n}'), 400, 'bad_json');
    assert.equal(syntax.line, 3);
    assert.match(syntax.message, /line 3/);
    await expectError(await postIk(''), 400, 'bad_json');
    // an unknown joint is not_found, whose status is 404 wherever it is used
    const joint = await expectError(await postIk({ ...good, start: 'Tail' }), 404, 'not_found');
    assert.match(joint.message, /Tail/);
    const endJoint = await expectError(await postIk({ ...good, end: 'Nope' }), 404, 'not_found');
    assert.match(endJoint.message, /Nope/);
    // JSON has no NaN or Infinity: an overflowing literal, a literal NaN, a non-number
    for (const text of ['[1, 1e999, 0]', '[1, NaN, 0]', '[1, -Infinity, 0]']) {
      await expectError(await postIk(`{"clip":"reach","frame":0,"start":"UpperArm","end":"Hand_end","target":${text}}`), 400);
    }
    for (const target of [[1, null, 0], [1, 2], [1, 2, 3, 4], 'up']) {
      const error = await expectError(await postIk({ ...good, target }), 400, 'bad_argument');
      assert.match(error.message, /^\$\.target: must be \[x, y, z\] of finite numbers/);
    }
    const wrongRow = await expectError(await postIk({ ...good, frame: undefined, channels: [1, 2, 3] }), 400, 'bad_argument');
    assert.match(wrongRow.message, /21 numbers/);
    await expectError(await postIk({ ...good, rest: true }), 400, 'bad_argument');
    const unknown = await expectError(await postIk({ ...good, frobnicate: 1 }), 400, 'bad_argument');
    assert.equal(unknown.message, '$.frobnicate: unknown field');
    const limit = await expectError(await postIk({ ...good, limits: [{ joint: 'Forearm', max_angle: 'x' }] }), 400, 'bad_argument');
    assert.match(limit.message, /^\$\.limits\[0\]\.max_angle: must be a positive number/);
    await expectError(await postIk('[1, 2, 3]'), 400, 'bad_argument');
    await expectError(await postIk({ ...good, solver: 'magic' }), 400, 'bad_argument');
    await expectError(await postIk({ ...good, iterations: 0 }), 400, 'bad_argument');
    // the media type
    for (const type of ['text/plain', 'application/jsonx', 'application/x-www-form-urlencoded']) {
      const error = await expectError(await postIk(good, { 'Content-Type': type }), 415, 'unsupported_media_type');
      assert.match(error.message, /application\/json/);
    }
    const untyped = await rawRequest(server.port, '/ik', { method: 'POST', body: JSON.stringify(good) });
    expectRawError(untyped, 415, 'POST /ik without Content-Type');
    assert.equal((await postIk(good, { 'Content-Type': 'application/json; charset=utf-8' })).status, 200);
    // bodies over max_ik_body_bytes: declared by Content-Length, and chunked
    const big = JSON.stringify({ ...good, pad: 'x'.repeat(IK_BODY_LIMIT) });
    const large = await expectError(await postIk(big), 413, 'too_large');
    assert.match(large.message, new RegExp(`${big.length} bytes, over the limit of ${IK_BODY_LIMIT}`));
    const chunked = rawConnection(server.port,
      `POST /ik HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n`);
    for (let sent = 0; sent < IK_BODY_LIMIT + 1000; sent += 500) chunked.send(`1f4\r\n${' '.repeat(500)}\r\n`);
    chunked.send('0\r\n\r\n');
    const overflow = expectRawError(await chunked.response, 413, 'chunked POST /ik');
    assert.match(overflow.message, new RegExp(`over the limit of ${IK_BODY_LIMIT} bytes`));
    // unknown clip and frame
    const ghost = await expectError(await postIk({ ...good, clip: 'ghost' }), 404, 'not_found');
    assert.match(ghost.message, /no clip 'ghost'/);
    await expectError(await postIk({ ...good, frame: 4 }), 404, 'out_of_range');
    // other methods
    for (const method of ['GET', 'PUT', 'DELETE']) {
      const response = await get('/ik', { method });
      await expectError(response, 405, 'method_not_allowed');
      assert.equal(response.headers.get('allow'), 'POST');
    }
  });

  test('PUT /clips/{id}: 201 with the info object, the file appears, the clip is served', async () => {
    const before = (await getJson('/healthz')).clips;
    const response = await put('fresh', reachBvh);
    assert.equal(response.status, 201);
    assert.match(response.headers.get('content-type'), /^application\/json/);
    const info = await response.json();
    assert.equal(readFileSync(clipFile('fresh'), 'utf8'), reachBvh, 'the file holds the uploaded bytes');
    assertNear(info, runJson(['info', clipFile('fresh')]), { rel: 1e-6 });
    assert.equal(info.name, 'fresh');
    assertNear(await getJson('/clips/fresh'), info, { rel: 0 });
    assert.ok((await getJson('/clips')).clips.some((c) => c.id === 'fresh'));
    assert.equal((await getJson('/healthz')).clips, before + 1);
    const frame = await getJson('/clips/fresh/frames/2');
    assertFrameNear(frame, runJson(['fk', clipFile('fresh'), '--frame', '2']).frames[0], info.height, 'fresh frame 2');
    await server.waitForLog(/bvhd: clip fresh uploaded \(8 joints, 4 frames\)/);
    // replacing it publishes a new generation: old ETags no longer match
    const etag = (await get('/clips/fresh/frames/1')).headers.get('etag');
    assert.equal((await put('fresh', reachBvh.replace('Frame Time: 0.25', 'Frame Time: 0.5'))).status, 201);
    const after = await get('/clips/fresh/frames/1', { headers: { 'If-None-Match': etag } });
    assert.equal(after.status, 200);
    assert.notEqual(after.headers.get('etag'), etag);
    assertNear((await after.json()).time, 0.5, { rel: 1e-9 });
    assert.equal((await put('fresh', reachBvh)).status, 201);
  });

  test('PUT refusals: 422 for bad BVH, 401 without the token, 400 for a bad id, 413 over the limit; nothing changes', async () => {
    assert.equal((await put('fresh', reachBvh)).status, 201);
    const infoBefore = await getJson('/clips/fresh');
    const frameBefore = await getJson('/clips/fresh/frames/3');
    const fileBefore = readFileSync(clipFile('fresh'));
    const listBefore = readdirSync(clipsDir).sort();
    const rootBefore = readdirSync(root).sort();
    const unchanged = async (why) => {
      assert.ok(readFileSync(clipFile('fresh')).equals(fileBefore), `${why}: the file changed`);
      assert.deepEqual(readdirSync(clipsDir).sort(), listBefore, `${why}: the clips directory changed`);
      assert.deepEqual(readdirSync(root).sort(), rootBefore, `${why}: a file appeared beside the clips`);
      assert.deepEqual(await getJson('/clips/fresh'), infoBefore, `${why}: the served clip changed`);
      assert.deepEqual(await getJson('/clips/fresh/frames/3'), frameBefore, `${why}: the served frame changed`);
    };

    const bad = await expectError(await put('fresh', brokenBvh), 422, 'syntax');
    assert.equal(bad.line, brokenLine);
    assert.match(bad.message, new RegExp(`^line ${brokenLine}: .*Qrotation`));
    await unchanged('422');
    for (const body of ['', 'HIERARCHY\n', 'not a bvh at all', reachBvh.replace('Frame Time: 0.25', 'Frame Time: soon'), reachBvh.replace('Frames: 4', 'Frames: -4')]) {
      const error = await expectError(await put('fresh', body), 422);
      assert.equal(typeof error.line, 'number', JSON.stringify(error));
    }
    await unchanged('422 variants');

    const missing = await put('fresh', reachBvh, null);
    assert.equal(missing.headers.get('www-authenticate'), 'Bearer');
    assert.match((await expectError(missing, 401, 'unauthorized')).message, /missing 'Authorization: Bearer TOKEN'/);
    for (const header of [`Bearer wrong`, `Bearer ${TOKEN}x`, `Bearer ${TOKEN.slice(0, -1)}`, `Bearer `, `Basic ${TOKEN}`, TOKEN]) {
      const response = await fetchWithTimeout(`${base}/clips/fresh`, { method: 'PUT', body: reachBvh, headers: { Authorization: header } });
      const error = await expectError(response, 401, 'unauthorized');
      assert.match(error.message, /not the admin token/, header);
    }
    await expectError(await fetchWithTimeout(`${base}/clips/fresh`, { method: 'DELETE' }), 401, 'unauthorized');
    await expectError(await fetchWithTimeout(`${base}/clips/fresh`, { method: 'DELETE', headers: { Authorization: 'Bearer nope' } }), 401, 'unauthorized');
    await unchanged('401');

    for (const id of ['.hidden', 'bad%20id', 'a'.repeat(129), 'semi%3Bcolon', 'caf%C3%A9']) {
      const error = await expectError(await put(id, reachBvh), 400, 'bad_argument');
      assert.match(error.message, /must be 1-128 characters/, id);
    }
    // a traversal in the id never writes outside the clips directory
    for (const target of ['/clips/..%2f..%2fescaped', '/clips/%2e%2e%2fescaped', '/clips/..', '/clips/%2e%2e']) {
      const response = await rawRequest(server.port, target, {
        method: 'PUT', body: reachBvh, headers: { Authorization: `Bearer ${TOKEN}` },
      });
      assert.ok(response.status >= 400 && response.status < 500, `${target}: ${response.status}`);
      expectRawError(response, response.status, target);
    }
    assert.ok(!existsSync(path.join(root, 'escaped.bvh')) && !existsSync(path.join(path.dirname(root), 'escaped.bvh')));
    await unchanged('400');

    const huge = reachBvh + `${'0 '.repeat(20)}0\n`.repeat(Math.ceil(UPLOAD_LIMIT / 40));
    const tooLarge = await expectError(await put('fresh', huge), 413, 'too_large');
    assert.match(tooLarge.message, new RegExp(`over the limit of ${UPLOAD_LIMIT}`));
    await unchanged('413');
  });

  test('concurrent readers during replacement always get 200 and one whole version', async () => {
    // what each version serves
    assert.equal((await put('spin', spinA)).status, 201);
    const frameA = await getJson('/clips/spin/frames/1');
    const rangeA = await getJson('/clips/spin/frames?from=0&to=3');
    assert.equal((await put('spin', spinB)).status, 201);
    const frameB = await getJson('/clips/spin/frames/1');
    const rangeB = await getJson('/clips/spin/frames?from=0&to=3');
    assert.notDeepEqual(frameA, frameB);

    let writing = true;
    const seen = { A: 0, B: 0 };
    const failures = [];
    const reader = async (which) => {
      for (let i = 0; i < 400 && (writing || i < 5); i++) {
        const ranged = (i + which) % 2 === 0;
        const response = await get(ranged ? '/clips/spin/frames?from=0&to=3' : '/clips/spin/frames/1');
        const text = await response.text();
        if (response.status !== 200) {
          failures.push(`${response.status} ${text}`);
          continue;
        }
        const body = JSON.parse(text);
        const [a, b] = ranged ? [rangeA, rangeB] : [frameA, frameB];
        if (JSON.stringify(body) === JSON.stringify(a)) seen.A++;
        else if (JSON.stringify(body) === JSON.stringify(b)) seen.B++;
        else failures.push(`a mixed or unknown body: ${text.slice(0, 200)}`);
      }
    };
    const writer = async () => {
      try {
        for (let i = 0; i < 12; i++) {
          const response = await put('spin', i % 2 === 0 ? spinA : spinB);
          if (response.status !== 201) failures.push(`PUT ${response.status} ${await response.text()}`);
          else await response.arrayBuffer();
        }
      } finally {
        writing = false;
      }
    };
    await Promise.all([writer(), ...Array.from({ length: 6 }, (_, k) => reader(k))]);
    assert.deepEqual(failures, []);
    assert.ok(seen.A + seen.B >= 30, `only ${seen.A + seen.B} reads`);
    // the last PUT (version B) is what is served and stored
    assert.deepEqual(await getJson('/clips/spin/frames/1'), frameB);
    assert.equal(readFileSync(clipFile('spin'), 'utf8'), spinB);
    assert.deepEqual(readdirSync(clipsDir).filter((n) => n.startsWith('.')), [], 'no temporary files left');
  });

  test('DELETE /clips/{id}: 204, then 404; the file is gone', async () => {
    assert.equal((await put('doomed', spinA)).status, 201);
    const count = (await getJson('/healthz')).clips;
    const response = await fetchWithTimeout(`${base}/clips/doomed`, { method: 'DELETE', headers: { Authorization: `Bearer ${TOKEN}` } });
    assert.equal(response.status, 204);
    assert.equal((await response.arrayBuffer()).byteLength, 0);
    assert.ok(!existsSync(clipFile('doomed')));
    await expectError(await get('/clips/doomed'), 404, 'not_found');
    await expectError(await get('/clips/doomed/frames/0'), 404, 'not_found');
    assert.ok(!(await getJson('/clips')).clips.some((c) => c.id === 'doomed'));
    assert.equal((await getJson('/healthz')).clips, count - 1);
    await server.waitForLog(/bvhd: clip doomed deleted/);
    const again = await fetchWithTimeout(`${base}/clips/doomed`, { method: 'DELETE', headers: { Authorization: `Bearer ${TOKEN}` } });
    await expectError(again, 404, 'not_found');
  });

  test('every answer, errors and static files included, names the server: Server: bvhd/VERSION', async () => {
    const header = readFileSync(path.join(projectRoot, 'src', 'api', 'version.h'), 'utf8');
    const version = /#define BVHD_VERSION "([^"]+)"/.exec(header)[1];
    for (const [url, options] of [['/healthz'], ['/clips/reach'], ['/nope'], ['/'], ['/ik', { method: 'GET' }],
      ['/clips/reach/frames/0', { method: 'OPTIONS' }]]) {
      const response = await get(url, options);
      await response.arrayBuffer();
      assert.equal(response.headers.get('server'), `bvhd/${version}`, url);
    }
  });

  test('GET /healthz and GET /metrics: counters that grow, the latency histogram, the clips gauge', async () => {
    const health = await getJson('/healthz');
    assert.deepEqual(health, { status: 'ok', clips: (await getJson('/clips')).clips.length });
    const scrape = async () => {
      const response = await get('/metrics');
      assert.equal(response.status, 200);
      assert.equal(response.headers.get('content-type'), 'text/plain; version=0.0.4; charset=utf-8');
      const text = await response.text();
      for (const type of ['bvhd_http_requests_total counter', 'bvhd_http_request_duration_seconds histogram', 'bvhd_clips_loaded gauge']) {
        assert.ok(text.includes(`# TYPE ${type}\n`), type);
      }
      return parseMetrics(text);
    };
    const healthKey = 'bvhd_http_requests_total{route="healthz",status="200"}';
    const staticKey = 'bvhd_http_requests_total{route="static",status="404"}';
    const frameKey = 'bvhd_http_requests_total{route="frame",status="200"}';
    const first = await scrape();
    assert.ok(first[healthKey] >= 1);
    for (let i = 0; i < 3; i++) await getJson('/healthz');
    await get('/no-such-page').then((r) => r.arrayBuffer());
    await getJson('/clips/reach/frames/0');
    // a request is counted when it completes, just after its response is sent
    let second;
    for (let tries = 0; tries < 40; tries++) {
      second = await scrape();
      if (second[healthKey] >= first[healthKey] + 3 && second[staticKey] >= (first[staticKey] || 0) + 1) break;
      await sleep(50);
    }
    assert.equal(second[healthKey], first[healthKey] + 3);
    assert.equal(second[staticKey], (first[staticKey] || 0) + 1);
    assert.ok(second[frameKey] >= (first[frameKey] || 0) + 1);
    assert.ok(second['bvhd_http_requests_total{route="metrics",status="200"}'] >= 1);
    assert.ok(second['bvhd_http_requests_total{route="ik",status="415"}'] >= 1, 'earlier errors are counted by status');
    assert.ok(second['bvhd_http_requests_total{route="clip",status="422"}'] >= 1);
    // the histogram: cumulative buckets ending at +Inf = count
    const buckets = Object.entries(second).filter(([k]) => k.startsWith('bvhd_http_request_duration_seconds_bucket'));
    assert.ok(buckets.length >= 2);
    assert.equal(buckets.at(-1)[0], 'bvhd_http_request_duration_seconds_bucket{le="+Inf"}');
    for (let i = 1; i < buckets.length; i++) assert.ok(buckets[i][1] >= buckets[i - 1][1], 'cumulative buckets');
    const count = second.bvhd_http_request_duration_seconds_count;
    assert.equal(buckets.at(-1)[1], count);
    assert.ok(count > first.bvhd_http_request_duration_seconds_count);
    assert.ok(second.bvhd_http_request_duration_seconds_sum > 0);
    assert.ok(second.bvhd_http_response_bytes_total > first.bvhd_http_response_bytes_total);
    assert.equal(second.bvhd_clips_loaded, (await getJson('/healthz')).clips);
  });

  test('GET /metrics: the frame cache counters move with frame requests', async () => {
    const scrape = async () => parseMetrics(await (await get('/metrics')).text());
    const before = await scrape();
    for (const family of ['hits_total', 'misses_total', 'evictions_total', 'bytes', 'limit_bytes', 'texts']) {
      assert.equal(typeof before[`bvhd_frame_cache_${family}`], 'number', family);
    }
    assert.equal(before.bvhd_frame_cache_limit_bytes, 64 * 1024 * 1024); // frame_cache_mb default
    const { frames } = await getJson('/clips/reach');
    const frame = frames - 1;
    const first = await getJson(`/clips/reach/frames/${frame}`);
    const again = await getJson(`/clips/reach/frames/${frame}`); // now certainly cached
    assert.deepEqual(again, first);
    const after = await scrape();
    const looks = (m) => m.bvhd_frame_cache_hits_total + m.bvhd_frame_cache_misses_total;
    assert.ok(looks(after) >= looks(before) + 2);
    assert.ok(after.bvhd_frame_cache_hits_total >= before.bvhd_frame_cache_hits_total + 1);
    assert.ok(after.bvhd_frame_cache_texts >= 1);
    assert.ok(after.bvhd_frame_cache_bytes > 0);
    assert.ok(after.bvhd_frame_cache_bytes <= after.bvhd_frame_cache_limit_bytes);
  });

  test('static files: MIME types, ETag with If-None-Match 304, Last-Modified', async () => {
    const files = [
      ['/', 'index.html', 'text/html; charset=utf-8'],
      ['/index.html', 'index.html', 'text/html; charset=utf-8'],
      ['/app.js', 'app.js', 'text/javascript; charset=utf-8'],
      ['/style.css', 'style.css', 'text/css; charset=utf-8'],
      ['/alias.css', 'style.css', 'text/css; charset=utf-8'],
      ['/sub/', path.join('sub', 'index.html'), 'text/html; charset=utf-8'],
    ];
    for (const [urlPath, file, type] of files) {
      const response = await get(urlPath);
      assert.equal(response.status, 200, urlPath);
      assert.equal(response.headers.get('content-type'), type, urlPath);
      assert.equal(response.headers.get('x-content-type-options'), 'nosniff');
      assert.equal(await response.text(), readFileSync(path.join(webDir, file), 'utf8'), urlPath);
      const stat = statSync(path.join(webDir, file));
      assert.equal(response.headers.get('last-modified'), new Date(Math.floor(stat.mtimeMs / 1000) * 1000).toUTCString(), urlPath);
      const etag = response.headers.get('etag');
      assert.match(etag, /^"[0-9a-f]+-[0-9a-f]+"$/);
      const cached = await get(urlPath, { headers: { 'If-None-Match': etag } });
      assert.equal(cached.status, 304, urlPath);
      assert.equal(cached.headers.get('etag'), etag);
      assert.equal((await cached.arrayBuffer()).byteLength, 0);
      assert.equal((await get(urlPath, { headers: { 'If-None-Match': '"something-else"' } })).status, 200);
    }
    await expectError(await get('/missing.js'), 404, 'not_found');
    await expectError(await get('/sub/missing.css'), 404, 'not_found');
  });

  test('path traversal never leaves the web root: 404, never the file', async () => {
    const secretPath = path.join(root, 'secret.txt');
    const targets = [
      '/../../etc/passwd', '/%2e%2e/%2e%2e/etc/passwd', '/%2E%2E/%2E%2E/etc/passwd', '/..%2f..%2fetc%2fpasswd',
      '/%2e%2e%2f%2e%2e%2fetc%2fpasswd', '/sub/../../secret.txt', '/../secret.txt', '/%2e%2e/secret.txt',
      '/..\\..\\etc\\passwd', '/..%5c..%5cetc%5cpasswd', '/./index.html/../../secret.txt',
      '//etc/passwd', '/%2fetc%2fpasswd', '/etc/passwd', secretPath, `/${secretPath}`, `/..${secretPath}`,
      '/leak.txt', '/outside/secret2.txt', '/outside/', '/outside', '/%6ceak.txt',
      '/clips/..%2f..%2fsecret', '/clips/../../secret.txt', '/clips/%2e%2e/bvh',
      `http://127.0.0.1:${server.port}/../secret.txt`, 'http://127.0.0.1/etc/passwd', '*',
    ];
    for (const target of targets) {
      const response = await rawRequest(server.port, target);
      const text = response.body.toString('latin1');
      assert.ok(!text.includes(secretText), `${target} leaked the secret`);
      assert.ok(!/root:.*:0:0:/.test(text), `${target} leaked /etc/passwd`);
      expectRawError(response, 404, target);
    }
    // the web root itself still works over the same raw client
    const index = await rawRequest(server.port, '/');
    assert.equal(index.status, 200);
  });

  test('a percent-encoded NUL in the path is refused, not a cut-off path', async () => {
    // static_files.h: "NUL bytes ... are refused". libmicrohttpd decodes
    // %00 into the URL string, which then ends there: without a check the
    // request below is answered as if it were for the shorter path.
    for (const target of ['/index.html%00.js', '/app.js%00/../../secret.txt', '/clips/reach%00/frames/0', '/healthz%00x']) {
      const response = await rawRequest(server.port, target);
      expectRawError(response, 404, target);
    }
  });

  test('unknown routes and methods: JSON errors with Allow', async () => {
    for (const urlPath of ['/nope', '/clips/reach/skeleton', '/clips/reach/frames/0/extra', '/clips/reach//frames', '/healthz/x']) {
      const error = await expectError(await get(urlPath), 404, 'not_found');
      assert.match(error.message, /nothing at/, urlPath);
    }
    await expectError(await get('/nope', { method: 'POST', body: '{}' }), 404, 'not_found');
    const cases = [
      ['POST', '/clips', 'GET, HEAD'], ['PUT', '/clips', 'GET, HEAD'], ['DELETE', '/healthz', 'GET, HEAD'],
      ['POST', '/clips/reach/frames/0', 'GET, HEAD'], ['DELETE', '/clips/reach/bvh', 'GET, HEAD'],
      ['PATCH', '/clips/reach', 'GET, HEAD, PUT, DELETE'], ['DELETE', '/', 'GET, HEAD'], ['POST', '/metrics', 'GET, HEAD'],
    ];
    for (const [method, urlPath, allow] of cases) {
      const response = await get(urlPath, { method, ...(method === 'POST' || method === 'PATCH' ? { body: '' } : {}) });
      await expectError(response, 405, 'method_not_allowed');
      assert.equal(response.headers.get('allow'), allow, `${method} ${urlPath}`);
    }
    // the reach clip survived the PATCH and friends
    assert.equal((await getJson('/clips/reach')).frames, 4);
    // /stream-info agrees with /clips about the stream
    const list = await getJson('/clips');
    const info = await get('/stream-info');
    if (list.stream) {
      assert.equal(info.status, 200);
      assert.deepEqual(await info.json(), list.stream);
    } else {
      assert.match((await expectError(info, 404, 'not_found')).message, /no stream/);
    }
  });

  test('CORS: Access-Control-Allow-Origin only for an allowed Origin; preflight', async () => {
    const none = await get('/healthz');
    assert.equal(none.headers.get('access-control-allow-origin'), null);
    const allowed = await get('/healthz', { headers: { Origin: ALLOWED_ORIGIN } });
    assert.equal(allowed.headers.get('access-control-allow-origin'), ALLOWED_ORIGIN);
    assert.match(allowed.headers.get('vary') || '', /Origin/);
    const errorAllowed = await get('/clips/ghost', { headers: { Origin: ALLOWED_ORIGIN } });
    assert.equal(errorAllowed.headers.get('access-control-allow-origin'), ALLOWED_ORIGIN, 'errors carry CORS too');
    await errorAllowed.arrayBuffer();
    // a frame's answer is kept and queued again (src/server/http_reply.c):
    // the allowed Origin still gets its header, the others never do
    const frameHeaders = [];
    for (const origin of [null, null, ALLOWED_ORIGIN, null, 'http://evil.test', ALLOWED_ORIGIN]) {
      const response = await get('/clips/reach/frames/3', { headers: origin ? { Origin: origin } : {} });
      assert.equal(response.status, 200);
      assert.equal(response.headers.get('access-control-allow-origin'),
                   origin === ALLOWED_ORIGIN ? ALLOWED_ORIGIN : null, `frame, Origin ${origin}`);
      assert.match(response.headers.get('vary') || '', /Origin/, `frame, Origin ${origin}`);
      frameHeaders.push([response.headers.get('etag'), response.headers.get('content-type'),
                         response.headers.get('server'), await response.text()]);
    }
    for (const seen of frameHeaders) assert.deepEqual(seen, frameHeaders[0]);
    const head = await get('/clips/reach/frames/3', { method: 'HEAD' });
    assert.equal(head.status, 200);
    assert.equal(Number(head.headers.get('content-length')), Buffer.byteLength(frameHeaders[0][3]));
    assert.equal(await head.text(), '');
    for (const origin of ['http://evil.test', `${ALLOWED_ORIGIN}.evil`, 'null']) {
      const response = await get('/healthz', { headers: { Origin: origin } });
      assert.equal(response.headers.get('access-control-allow-origin'), null, origin);
    }
    const preflight = await get('/clips/reach', {
      method: 'OPTIONS',
      headers: { Origin: ALLOWED_ORIGIN, 'Access-Control-Request-Method': 'PUT' },
    });
    assert.equal(preflight.status, 204);
    assert.equal(preflight.headers.get('allow'), 'GET, HEAD, PUT, DELETE');
    assert.equal(preflight.headers.get('access-control-allow-origin'), ALLOWED_ORIGIN);
    assert.equal(preflight.headers.get('access-control-allow-methods'), 'GET, HEAD, PUT, DELETE');
    assert.match(preflight.headers.get('access-control-allow-headers'), /Authorization/);
    const foreign = await get('/ik', { method: 'OPTIONS', headers: { Origin: 'http://evil.test' } });
    assert.equal(foreign.status, 204);
    assert.equal(foreign.headers.get('allow'), 'POST');
    assert.equal(foreign.headers.get('access-control-allow-origin'), null);
    assert.equal(foreign.headers.get('access-control-allow-methods'), null);
  });

  test('the access log: one METHOD PATH STATUS BYTES NNNus line per request', async () => {
    const clip = await get('/clips/reach');
    const clipBytes = (await clip.arrayBuffer()).byteLength;
    await server.waitForLog(new RegExp(`^GET /clips/reach 200 ${clipBytes} \\d+us$`, 'm'));
    const missing = await get('/log-probe-missing');
    const missingBytes = (await missing.arrayBuffer()).byteLength;
    await server.waitForLog(new RegExp(`^GET /log-probe-missing 404 ${missingBytes} \\d+us$`, 'm'));
    const ik = await postIk({ clip: 'reach', start: 'UpperArm', end: 'Hand', target: [1, 1, 1] }, { 'Content-Type': 'text/plain' });
    const ikBytes = (await ik.arrayBuffer()).byteLength;
    await server.waitForLog(new RegExp(`^POST /ik 415 ${ikBytes} \\d+us$`, 'm'));
    const uploaded = await put('logged', spinA);
    const uploadedBytes = (await uploaded.arrayBuffer()).byteLength;
    await server.waitForLog(new RegExp(`^PUT /clips/logged 201 ${uploadedBytes} \\d+us$`, 'm'));
    const deleted = await fetchWithTimeout(`${base}/clips/logged`, { method: 'DELETE', headers: { Authorization: `Bearer ${TOKEN}` } });
    assert.equal(deleted.status, 204);
    await server.waitForLog(/^DELETE \/clips\/logged 204 0 \d+us$/m);
    // every request line of the log has the format
    const requestLines = server.log().split('\n').filter((line) => /^[A-Z]+ \//.test(line));
    assert.ok(requestLines.length >= 5);
    for (const line of requestLines) assert.match(line, /^[A-Z]+ \/.* \d{3} \d+ \d+us$/);
  });

  test('the access log keeps the path one field when the request escapes a space', async () => {
    // GET /clips/two%20words reaches the handler as "/clips/two words"; logged
    // as is, the line has six fields and cannot be split on spaces.
    const response = await get('/clips/two%20words');
    const bytes = (await response.arrayBuffer()).byteLength;
    assert.equal(response.status, 404);
    const [line] = await server.waitForLog(new RegExp(`^GET /clips/two\\S*words 404 ${bytes} \\d+us$|^GET /clips/two words 404 ${bytes} \\d+us$`, 'm'));
    assert.equal(line.split(' ').length, 5, `the access log line "${line}" does not have five fields`);
  });

  test('after all of it the daemon still serves, and SIGTERM stops it with status 0', async () => {
    assert.equal(server.child.exitCode, null, 'the daemon is still running');
    assert.deepEqual(await getJson('/healthz'), { status: 'ok', clips: (await getJson('/clips')).clips.length });
    assertFrameNear(await getJson('/clips/reach/frames/1'), runJson(['fk', clipFile('reach'), '--frame', '1']).frames[0], 12, 'reach');
    const { code, signal, log } = await server.stop();
    assert.equal(signal, null);
    assert.equal(code, 0, log.slice(-2000));
    assert.match(log, /SIGTERM received, finishing in-flight requests/);
    assert.match(log, /bvhd: stopped\n$/);
    assert.doesNotMatch(log, /AddressSanitizer|LeakSanitizer|runtime error:/);
  });
});

// ---- defaults: no config file, no admin token, no web root ---------------

describe('bvhd serve: built-in defaults', () => {
  let root, server;

  before(async () => {
    root = tempDir('bvhd-http-defaults-');
    mkdirSync(path.join(root, 'clips'));
    writeFileSync(path.join(root, 'clips', 'reach.bvh'), reachBvh);
    server = await startServer({
      args: ['--clips', 'clips', '--port', '0', '--ws-port', '0', '--web', 'no-such-web'],
      cwd: root, // no config/bvhd.json here: built-in defaults
    });
  });

  after(async () => {
    await stopAll();
    if (root) rmSync(root, { recursive: true, force: true });
  });

  test('without an admin token PUT and DELETE are 403; no CORS headers; no viewer', async () => {
    const log = server.log();
    assert.match(log, /uploads disabled: no admin token, built-in defaults/);
    assert.match(log, /no web directory at no-such-web/);
    for (const [method, body] of [['PUT', reachBvh], ['DELETE', undefined]]) {
      for (const headers of [{}, { Authorization: 'Bearer anything' }]) {
        const response = await fetchWithTimeout(`${server.base}/clips/reach`, { method, body, headers });
        const error = await expectError(response, 403, 'forbidden');
        assert.match(error.message, /no admin_token is configured/);
      }
    }
    assert.ok(readFileSync(path.join(root, 'clips', 'reach.bvh'), 'utf8') === reachBvh);
    const health = await fetchWithTimeout(`${server.base}/healthz`, { headers: { Origin: ALLOWED_ORIGIN } });
    assert.deepEqual(await health.json(), { status: 'ok', clips: 1 });
    assert.equal(health.headers.get('access-control-allow-origin'), null);
    await expectError(await fetchWithTimeout(`${server.base}/`), 404, 'not_found');
    // the default frame limit (1000) is far above this clip
    const all = await fetchWithTimeout(`${server.base}/clips/reach/frames`);
    assert.equal((await all.json()).frames.length, 4);
  });

  test('SIGTERM lets an in-flight request finish, refuses new connections, exits 0', async () => {
    const body = JSON.stringify({ clip: 'reach', frame: 1, start: 'UpperArm', end: 'Hand_end', target: [8, 16, 3] });
    const half = Math.floor(body.length / 2);
    const connection = rawConnection(server.port,
      `POST /ik HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: ${body.length}\r\nConnection: close\r\n\r\n${body.slice(0, half)}`,
      { timeoutMs: 15000 });
    await sleep(500); // the headers are in: the request is in flight
    server.child.kill('SIGTERM');
    await server.waitForLog(/SIGTERM received, finishing in-flight requests/);
    let refused = false;
    for (let i = 0; i < 40 && !refused; i++) {
      refused = await new Promise((resolve) => {
        const probe = net.connect({ host: '127.0.0.1', port: server.port });
        probe.once('connect', () => { probe.destroy(); resolve(false); });
        probe.once('error', (error) => resolve(error.code === 'ECONNREFUSED'));
      });
      if (!refused) await sleep(50);
    }
    assert.ok(refused, 'new connections are refused while stopping');
    assert.equal(server.child.exitCode, null, 'still waiting for the request in flight');
    connection.send(body.slice(half));
    const response = await connection.response;
    assert.equal(response.status, 200, response.body.toString());
    const result = JSON.parse(response.body.toString());
    assert.equal(result.reached, true);
    assert.equal(result.frame.frame, 1);
    const { code, signal, log } = await server.stop();
    assert.equal(signal, null);
    assert.equal(code, 0, log.slice(-2000));
    assert.match(log, /^POST \/ik 200 \d+ \d+us$/m);
    assert.match(log, /bvhd: stopped\n$/);
    assert.doesNotMatch(log, /AddressSanitizer|LeakSanitizer|runtime error:/);
  });
});

// ---- a restart: cached validators must not match changed clips -----------

describe('bvhd serve: kept frame responses', () => {
  let root, server;

  before(async () => {
    root = tempDir('bvhd-http-kept-');
    mkdirSync(path.join(root, 'clips'));
    copyFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), path.join(root, 'clips', 'walk.bvh'));
    // no frame cache: every text is freed after its answer, so the next
    // one is likely to be made at the same address
    writeFileSync(path.join(root, 'bvhd.json'), JSON.stringify({ frame_cache_mb: 0, access_log: false }));
    server = await startServer({
      args: ['--config', 'bvhd.json', '--clips', 'clips', '--port', '0', '--ws-port', '0'], cwd: root,
    });
  });

  after(async () => {
    await stopAll();
    if (root) rmSync(root, { recursive: true, force: true });
  });

  const kept = async () => {
    const text = await (await fetchWithTimeout(`${server.base}/metrics`)).text();
    const m = /^bvhd_http_kept_responses (\d+)$/m.exec(text);
    assert.ok(m, 'no bvhd_http_kept_responses in /metrics');
    return Number(m[1]);
  };

  test('a walk over every frame, each asked once, keeps none; a frame asked twice is kept', async () => {
    assert.equal(await kept(), 0);
    for (let pass = 0; pass < 2; pass++) {
      for (let n = 0; n < 120; n++) {
        const response = await fetchWithTimeout(`${server.base}/clips/walk/frames/${n}`);
        assert.equal(response.status, 200);
        await response.arrayBuffer();
      }
      // the second pass asks each frame again: every one is then kept (up
      // to the 512 slots, 4 per set)
      if (pass === 0) assert.equal(await kept(), 0, 'kept after a walk asking each frame once');
    }
    const after = await kept();
    assert.ok(after > 60 && after <= 120, `${after} kept after every frame was asked twice`);
  });
});

describe('bvhd serve: ETags across a restart', () => {
  let root;
  after(async () => {
    await stopAll();
    if (root) rmSync(root, { recursive: true, force: true });
  });

  test('an ETag from before a restart never matches a clip that changed meanwhile', async () => {
    root = tempDir('bvhd-http-restart-');
    mkdirSync(path.join(root, 'clips'));
    const file = path.join(root, 'clips', 'reach.bvh');
    const args = ['--clips', 'clips', '--port', '0', '--ws-port', '0', '--web', 'no-such-web'];
    writeFileSync(file, reachBvh);
    let server = await startServer({ args, cwd: root });
    const validators = {};
    for (const urlPath of ['/clips/reach', '/clips/reach/frames/1', '/clips/reach/rest']) {
      const response = await fetchWithTimeout(server.base + urlPath);
      assert.equal(response.status, 200);
      validators[urlPath] = { etag: response.headers.get('etag'), body: await response.text() };
    }
    assert.equal((await server.stop()).code, 0);
    // the same clip id, a different skeleton: every representation changes
    writeFileSync(file, reachBvh.replace('OFFSET 3 4 0', 'OFFSET 3 6 0'));
    server = await startServer({ args, cwd: root });
    for (const [urlPath, before] of Object.entries(validators)) {
      const response = await fetchWithTimeout(server.base + urlPath, { headers: { 'If-None-Match': before.etag } });
      const text = await response.text();
      assert.notEqual(text, before.body, `${urlPath}: the representation changed`);
      assert.equal(response.status, 200,
        `${urlPath}: If-None-Match ${before.etag} from the previous run answered ${response.status} for a changed clip`);
    }
    assert.equal((await server.stop()).code, 0);
  });
});

// ---- startup errors -------------------------------------------------------

describe('bvhd serve: startup errors', () => {
  let root;
  before(() => {
    root = tempDir('bvhd-http-config-');
    mkdirSync(path.join(root, 'clips'));
    writeFileSync(path.join(root, 'clips', 'reach.bvh'), reachBvh);
  });
  after(async () => {
    await stopAll();
    if (root) rmSync(root, { recursive: true, force: true });
  });

  test('an unknown config key, a wrong type or a value out of range: exit 2 naming the key', async () => {
    const cases = [
      ['{"port": 0, "no_such_key": 1}', /:1:13: unknown config key 'no_such_key'/],
      ['{"port": "8080"}', /config key 'port' must be an integer/],
      ['{"threads": 1.5}', /config key 'threads' must be an integer/],
      ['{"access_log": "yes"}', /config key 'access_log' must be true or false/],
      ['{"clips_dir": 7}', /config key 'clips_dir' must be a string/],
      ['{"cors_origins": "http://viewer.test"}', /config key 'cors_origins' must be an array/],
      ['{"cors_origins": [1]}', /config key 'cors_origins'\[0\] must be a string/],
      ['{"max_frames_per_request": 0}', /config key 'max_frames_per_request': 0 is outside 1 \.\. 10000000/],
      ['{"json_precision": 40}', /config key 'json_precision': 40 is outside 3 \.\. 17/],
      ['{"stream_cache_mb": -1}', /config key 'stream_cache_mb': -1 is outside 0 \.\. 1048576/],
      ['{"port": 0,\n "bind": }\n', /:2:\d+: /],
      ['[1, 2]', /the config must be a JSON object/],
      ['{"port": 0, "port": 1}', /duplicate/],
    ];
    for (const [text, message] of cases) {
      const file = path.join(root, 'bad.json');
      writeFileSync(file, text);
      const result = await runServeExpectingFailure({ args: ['--config', file, '--clips', 'clips', '--port', '0', '--ws-port', '0'], cwd: root });
      assert.equal(result.code, 2, `${text}: ${result.stderr}`);
      assert.match(result.stderr, new RegExp(`^${escapeRegex(file)}:`), text);
      assert.match(result.stderr, message, text);
    }
  });

  test('a busy HTTP or WebSocket port: exit 2 and one line naming the address, no library noise', async () => {
    const blocker = net.createServer();
    await new Promise((resolve) => blocker.listen(0, '127.0.0.1', resolve));
    const port = blocker.address().port;
    try {
      for (const [flags, what] of [[['--port', String(port), '--ws-port', '0'], 'http'], [['--port', '0', '--ws-port', String(port)], 'ws']]) {
        const result = await runServeExpectingFailure({ args: ['--clips', 'clips', ...flags], cwd: root });
        assert.equal(result.code, 2, `${what}: ${result.stderr}`);
        const lines = result.stderr.trim().split('\n').filter((line) => !/loaded|no web directory/.test(line));
        assert.deepEqual(lines, [`bvhd: cannot listen on 127.0.0.1:${port}: address already in use`], what);
      }
    } finally {
      blocker.close();
    }
  });

  test('bad flags and a missing clips directory: exit 2', async () => {
    const cases = [
      [['--port', 'abc'], /'abc' for port is not a whole number/],
      [['--port', '70000'], /config key 'port': 70000 is outside 0 \.\. 65535/],
      [['--bogus'], /unknown option '--bogus'/],
      [['--port'], /--port needs a value/],
      [['extra'], /unexpected argument 'extra'/],
      [['--config', 'missing.json'], /missing\.json/],
    ];
    for (const [args, message] of cases) {
      const result = await runServeExpectingFailure({ args: ['--clips', 'clips', '--ws-port', '0', ...args], cwd: root });
      assert.equal(result.code, 2, `${args.join(' ')}: ${result.stderr}`);
      assert.match(result.stderr, message, args.join(' '));
    }
    const noClips = await runServeExpectingFailure({ args: ['--clips', 'no-such-dir', '--port', '0', '--ws-port', '0'], cwd: root });
    assert.equal(noClips.code, 2, noClips.stderr);
    assert.match(noClips.stderr, /cannot read clips directory no-such-dir/);
  });
});
