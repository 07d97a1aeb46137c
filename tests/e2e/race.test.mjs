// race.test.mjs - every kind of thread at once, against a race detector.
//
// One scenario (docs/RELIABILITY.md; BVHD_RACE=1 runs it), for BVHD_RACE_SECONDS (default
// 10) against the ThreadSanitizer build (BVHD_TSAN_BIN, build/tsan/bvhd)
// and against the AddressSanitizer build make test passes in (BVHD_BIN):
//   - readers of frames (one, a range, binary), poses, info, /clips and
//     /metrics (the stream's client list);
//   - POST /ik on the clips being replaced;
//   - 50 WebSocket streams, half with IK on, that subscribe, seek, pause,
//     turn IK on and off and change clips;
//   - a writer that PUTs and DELETEs the same ids with two skeletons
//     (27 joints and 6), with the admin token;
//   - files of clips_dir written, replaced and removed behind the
//     server's back (inotify, rescan_seconds 1 and SIGHUP rescans).
// Asserted: every HTTP answer has an expected status and a well-formed
// body, every stream message is well formed, no stream is closed by the
// server, the daemon answers /healthz at the end and stops cleanly, and
// its stderr holds no sanitizer report (TSan halts on its first one, with
// exit code 66).
import assert from 'node:assert/strict';
import { readFileSync, writeFileSync, renameSync, rmSync, mkdirSync, copyFileSync } from 'node:fs';
import path from 'node:path';
import { after, describe, test } from 'node:test';
import WebSocket from 'ws';
import { bvhdBin, projectRoot, tempDir } from './helpers.mjs';
import { fetchWithTimeout, startServer, stopAll } from './server.mjs';

const RACE_SECONDS = Number(process.env.BVHD_RACE_SECONDS || 10);
const STREAMS = 50;
const READERS = 8;
const TOKEN = 'race-token-5f2c9e';
const tsanBin = process.env.BVHD_TSAN_BIN || null;
const SANITIZER_REPORT = /WARNING: ThreadSanitizer|ThreadSanitizer:|AddressSanitizer|LeakSanitizer|runtime error:/;

// A six-joint leg rig whose chain has the names of walk.bvh's left leg, so
// one IK request fits both skeletons, at other joint indices and counts.
function legBvh(frames) {
  const rows = [];
  for (let i = 0; i < frames; i++) {
    rows.push([0, 40, i, 0, 0, 0, 0, 10 * Math.sin(i), 0, 0, 20 + i, 0, 0, -5, 0, 0, 0, 0].join(' '));
  }
  return `HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 5 -2 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -20 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftFoot
      {
        OFFSET 0 -20 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT LeftToeBase
        {
          OFFSET 0 -3 5
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {
            OFFSET 0 0 3
          }
        }
      }
    }
  }
}
MOTION
Frames: ${frames}
Frame Time: 0.05
${rows.join('\n')}
`;
}

const WALK = readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), 'utf8');
const SKELETONS = [WALK, legBvh(7), legBvh(300)];
const CHURNED = ['flip', 'flop'];
const SCANNED = ['scan0', 'scan1', 'scan2'];
const IDS = ['walk', ...CHURNED, ...SCANNED];
const IK_CHAIN = { start: 'LeftUpLeg', end: 'LeftToeBase_end' };

const pick = (list) => list[Math.floor(Math.random() * list.length)];
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

// What went wrong, kept (the first few of each kind) for one assertion at the end.
class Problems {
  constructor() {
    this.list = [];
    this.count = 0;
  }
  add(text) {
    this.count++;
    if (this.list.length < 20) this.list.push(text);
  }
}

// An error body: {"error":{"code","message"}}.
function checkErrorBody(what, body, problems) {
  let parsed;
  try {
    parsed = JSON.parse(body);
  } catch {
    return problems.add(`${what}: error body is not JSON: ${body.slice(0, 200)}`);
  }
  if (typeof parsed?.error?.code !== 'string' || typeof parsed.error.message !== 'string') {
    problems.add(`${what}: malformed error body ${body.slice(0, 200)}`);
  }
}

function isVec(value, n) {
  return Array.isArray(value) && value.length === n && value.every(Number.isFinite);
}

// A FRAME object: positions and orientations of the same joint count.
function frameProblem(frame) {
  if (!frame || !Array.isArray(frame.positions) || !Array.isArray(frame.orientations)) return 'no positions/orientations';
  if (frame.positions.length !== frame.orientations.length || frame.positions.length === 0) return 'joint counts differ';
  if (!frame.positions.every((p) => isVec(p, 3))) return 'a position is not 3 finite numbers';
  if (!frame.orientations.every((q) => isVec(q, 4))) return 'an orientation is not 4 finite numbers';
  return null;
}

// One request: its status must be in `statuses`; a 2xx body is checked
// by `check(body bytes, response)`, any other one must be an error object.
async function request(base, problems, stats, what, url, options, statuses, check) {
  let response;
  let body;
  try {
    response = await fetchWithTimeout(`${base}${url}`, options, 20000);
    body = Buffer.from(await response.arrayBuffer());
  } catch (error) {
    problems.add(`${what} ${url}: ${error.message}`);
    return;
  }
  stats.requests++;
  stats.byStatus[response.status] = (stats.byStatus[response.status] || 0) + 1;
  if (!statuses.includes(response.status)) {
    problems.add(`${what} ${url}: status ${response.status} (expected ${statuses}): ${body.toString().slice(0, 200)}`);
    return;
  }
  if (response.status >= 400) return checkErrorBody(`${what} ${url}`, body.toString(), problems);
  if (response.status === 204) {
    if (body.length) problems.add(`${what} ${url}: 204 with a body`);
    return;
  }
  if (check) {
    const problem = check(body, response);
    if (problem) problems.add(`${what} ${url}: ${problem}`);
  }
}

function jsonCheck(inner) {
  return (body) => {
    let value;
    try {
      value = JSON.parse(body.toString());
    } catch {
      return `not JSON: ${body.toString().slice(0, 200)}`;
    }
    return inner ? inner(value) : null;
  };
}

// A BVHF body (api/wire.h): header, then frames × joints × 3 f32.
function bvhfCheck(body) {
  if (body.length < 32 || body.toString('latin1', 0, 4) !== 'BVHF') return `not BVHF (${body.length} bytes)`;
  const frames = body.readUInt32LE(8);
  const joints = body.readUInt32LE(12);
  if (body.length !== 32 + frames * joints * 12) return `BVHF of ${frames} x ${joints} in ${body.length} bytes`;
  return null;
}

// The readers: one request at a time each, of every read kind, until `until`.
async function reader(base, problems, stats, until) {
  while (Date.now() < until) {
    const id = pick(IDS);
    const kind = Math.floor(Math.random() * 8);
    if (kind === 0) {
      await request(base, problems, stats, 'frame', `/clips/${id}/frames/${Math.floor(Math.random() * 130)}`, {},
        [200, 404], jsonCheck(frameProblem));
    } else if (kind === 1) {
      const from = Math.floor(Math.random() * 8);
      await request(base, problems, stats, 'frames', `/clips/${id}/frames?from=${from}&to=${from + 6}`, {}, [200, 400, 404],
        jsonCheck((v) => (Array.isArray(v.frames) ? v.frames.map(frameProblem).find((p) => p) || null : 'no frames')));
    } else if (kind === 2) {
      await request(base, problems, stats, 'binary', `/clips/${id}/frames?from=0&to=5`,
        { headers: { Accept: 'application/octet-stream' } }, [200, 400, 404], bvhfCheck);
    } else if (kind === 3) {
      await request(base, problems, stats, 'pose', `/clips/${id}/pose?t=${(Math.random() * 5).toFixed(3)}&loop=1`, {},
        [200, 404], jsonCheck(frameProblem));
    } else if (kind === 4) {
      await request(base, problems, stats, 'info', `/clips/${id}`, {}, [200, 404],
        jsonCheck((v) => (v.name === id ? null : `info of ${v.name}`)));
    } else if (kind === 5) {
      await request(base, problems, stats, 'ik', '/ik', {
        method: 'POST',
        headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ clip: id, frame: Math.floor(Math.random() * 8), ...IK_CHAIN,
          target: [Math.random() * 20, 5 + Math.random() * 20, Math.random() * 20],
          solver: pick(['ccd', 'fabrik', 'dls', 'two_bone']), iterations: 30 }),
      }, [200, 400, 404], jsonCheck((v) => (v.clip === id && Array.isArray(v.channels) ? frameProblem(v.frame) : 'not an IK result')));
    } else if (kind === 6) {
      await request(base, problems, stats, 'list', '/clips', {}, [200],
        jsonCheck((v) => (Array.isArray(v.clips) ? null : 'no clips')));
    } else {
      // the stream's per-client counters, read while the service thread adds and removes clients
      await request(base, problems, stats, 'metrics', '/metrics', {}, [200],
        (body) => (/bvhd_websocket_clients \d+/.test(body.toString()) ? null : 'no bvhd_websocket_clients'));
    }
  }
}

// The writer: PUT and DELETE the churned ids, alternating skeletons.
async function writer(base, problems, stats, until) {
  const auth = { Authorization: `Bearer ${TOKEN}` };
  let round = 0;
  while (Date.now() < until) {
    const id = pick(CHURNED);
    if (Math.random() < 0.3) {
      await request(base, problems, stats, 'delete', `/clips/${id}`, { method: 'DELETE', headers: auth }, [204, 404]);
    } else {
      const text = SKELETONS[round++ % SKELETONS.length];
      await request(base, problems, stats, 'put', `/clips/${id}`, { method: 'PUT', headers: auth, body: text }, [201],
        jsonCheck((v) => (v.name === id ? null : `created ${v.name}`)));
    }
    await sleep(5);
  }
}

// Files changed behind the server's back: written whole (rename) or in
// place, replaced with another skeleton, removed; and a SIGHUP rescan now
// and then.
async function rescanner(clipsDir, child, until) {
  let round = 0;
  while (Date.now() < until) {
    const id = pick([...SCANNED, 'flip']);
    const file = path.join(clipsDir, `${id}.bvh`);
    const step = round++ % 5;
    if (step === 4) {
      rmSync(file, { force: true });
    } else if (step % 2 === 0) {
      const temp = path.join(clipsDir, `.${id}.tmp`);
      writeFileSync(temp, SKELETONS[round % SKELETONS.length]);
      renameSync(temp, file);
    } else {
      writeFileSync(file, SKELETONS[round % SKELETONS.length]);
    }
    if (round % 10 === 0 && child.exitCode === null) child.kill('SIGHUP');
    await sleep(40);
  }
}

const STREAM_TYPES = new Set(['hello', 'subscribed', 'frame', 'ack', 'end', 'error', 'pong']);

// One stream client: subscribes, seeks, pauses, turns IK on and off and
// changes clips until `until`; every message it gets is checked.
function streamClient(wsPort, problems, stats, until, withIk) {
  return new Promise((resolve) => {
    const ws = new WebSocket(`ws://127.0.0.1:${wsPort}/stream`, 'bvhd.v1');
    let closing = false;
    let timer = null;
    const send = (message) => {
      if (ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(message));
    };
    const subscribe = () => {
      send({ type: 'subscribe', clip: pick(IDS), format: pick(['json', 'binary']), loop: true });
      if (withIk) send({ type: 'ik', ...IK_CHAIN, target: [10, 5, 10], solver: pick(['ccd', 'fabrik', 'two_bone']) });
    };
    const act = () => {
      if (Date.now() >= until) {
        closing = true;
        ws.close(1000);
        return;
      }
      const r = Math.random();
      if (r < 0.25) subscribe();
      else if (r < 0.45) send({ type: 'seek', t: Math.random() * 4 });
      else if (r < 0.55) send({ type: 'pause' });
      else if (r < 0.65) send({ type: pick(['resume', 'ping']) });
      else if (r < 0.7) send({ type: 'speed', value: pick([-2, 0.5, 1, 3]) });
      else if (r < 0.85 && withIk) send({ type: 'ik', ...IK_CHAIN, target: [Math.random() * 20, 5, Math.random() * 20] });
      else if (withIk) send({ type: 'ik_clear' });
      timer = setTimeout(act, 100 + Math.random() * 150);
    };
    ws.on('open', () => {
      subscribe();
      timer = setTimeout(act, 50);
    });
    ws.on('message', (data, isBinary) => {
      stats.messages++;
      if (isBinary) {
        if (data.length < 32 || data.toString('latin1', 0, 4) !== 'BVHS') problems.add(`stream: a binary message that is not BVHS (${data.length} bytes)`);
        else if (data.length < 32 + data.readUInt32LE(12) * 12) problems.add(`stream: BVHS of ${data.readUInt32LE(12)} joints in ${data.length} bytes`);
        return;
      }
      let message;
      try {
        message = JSON.parse(data.toString());
      } catch {
        return problems.add(`stream: not JSON: ${data.toString().slice(0, 200)}`);
      }
      if (!STREAM_TYPES.has(message.type)) return problems.add(`stream: unknown type in ${data.toString().slice(0, 200)}`);
      if (message.type === 'frame') {
        const problem = frameProblem(message);
        if (problem) problems.add(`stream: frame: ${problem}`);
      } else if (message.type === 'error') {
        if (typeof message.code !== 'string' || typeof message.message !== 'string') problems.add(`stream: malformed error ${data}`);
        else stats.streamErrors[message.code] = (stats.streamErrors[message.code] || 0) + 1;
      }
    });
    ws.on('error', (error) => problems.add(`stream: ${error.message}`));
    ws.on('close', (code) => {
      clearTimeout(timer);
      if (!closing) problems.add(`stream: closed by the server (${code})`);
      resolve();
    });
  });
}

async function runScenario(bin, env) {
  const dir = tempDir('bvhd-race-');
  after(() => rmSync(dir, { recursive: true, force: true }));
  const clipsDir = path.join(dir, 'clips');
  mkdirSync(clipsDir);
  copyFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), path.join(clipsDir, 'walk.bvh'));
  const configPath = path.join(dir, 'bvhd.json');
  writeFileSync(configPath, JSON.stringify({
    access_log: false, rescan_seconds: 1, watch_inotify: true, frame_cache_mb: 1, threads: 4,
  }));
  const server = await startServer({
    bin,
    args: ['--config', configPath, '--clips', clipsDir, '--port', '0', '--ws-port', '0'],
    env: { BVHD_ADMIN_TOKEN: TOKEN, ...env },
    cwd: dir,
    timeoutMs: 60000,
  });
  const wsPort = Number(server.log().match(/streaming on ws:\/\/127\.0\.0\.1:(\d+)\//)[1]);
  const problems = new Problems();
  const stats = { requests: 0, byStatus: {}, messages: 0, streamErrors: {} };
  const until = Date.now() + RACE_SECONDS * 1000;
  const work = [writer(server.base, problems, stats, until), rescanner(clipsDir, server.child, until)];
  for (let i = 0; i < READERS; i++) work.push(reader(server.base, problems, stats, until));
  for (let i = 0; i < STREAMS; i++) work.push(streamClient(wsPort, problems, stats, until, i % 2 === 0));
  await Promise.all(work);

  const health = await fetchWithTimeout(`${server.base}/healthz`, {}, 20000).then((r) => r.status, (e) => e.message);
  const { code, signal, log } = await server.stop(60000);
  const report = log.match(SANITIZER_REPORT) ? log.slice(Math.max(0, log.search(SANITIZER_REPORT) - 200), log.search(SANITIZER_REPORT) + 6000) : '';
  assert.equal(report, '', `a sanitizer report:\n${report}`);
  assert.equal(health, 200, `/healthz after the scenario: ${health}\n${log.slice(-3000)}`);
  assert.equal(signal, null, `bvhd died of ${signal}:\n${log.slice(-3000)}`);
  assert.equal(code, 0, `bvhd exited ${code}:\n${log.slice(-3000)}`);
  assert.deepEqual(problems.list, [], `${problems.count} problems (first ${problems.list.length})`);
  // the scenario did what it says: writes landed, reads and streams ran
  assert.ok(stats.byStatus[201] > 5, `PUTs that succeeded: ${JSON.stringify(stats.byStatus)}`);
  assert.ok(stats.byStatus[200] > 50, `reads that succeeded: ${JSON.stringify(stats.byStatus)}`);
  assert.ok(stats.messages > STREAMS * 5, `stream messages: ${stats.messages}`);
  return stats;
}

// Run alone (make race-test; make e2e-test runs it after the other files):
// its load would disturb the timing of the tests running beside it.
const raceSkip = process.env.BVHD_RACE === '1' ? false
  : 'run alone by make race-test / make e2e-test (BVHD_RACE=1), not beside the other e2e files';

describe('threads and state changes at once', { concurrency: false, skip: raceSkip }, () => {
  after(stopAll);

  const tsanSkip = tsanBin ? false
    : process.env.CI === 'true' ? false : 'BVHD_TSAN_BIN is not set (make e2e-test sets it to build/tsan/bvhd)';
  test('under ThreadSanitizer: no report, every answer well formed', { skip: tsanSkip, timeout: 180000 }, async () => {
    assert.ok(tsanBin, 'CI=true needs BVHD_TSAN_BIN (build/tsan/bvhd)');
    const supp = path.join(projectRoot, 'tests', 'tsan.supp');
    const stats = await runScenario(tsanBin, {
      TSAN_OPTIONS: `halt_on_error=1:exitcode=66:second_deadlock_stack=1:suppressions=${supp}`,
    });
    console.log(`tsan: ${JSON.stringify(stats)}`);
  });

  test(`under ${path.basename(path.dirname(bvhdBin))}/bvhd (make test: ASan + UBSan): no report`, { timeout: 180000 }, async () => {
    const stats = await runScenario(bvhdBin, {});
    console.log(`asan: ${JSON.stringify(stats)}`);
  });
});
