// soak.test.mjs - the short soak of make test (issue 16; bench/soak.sh is
// the long one, docs/RELIABILITY.md has both): on the release build
// (BVHD_RELEASE_BIN, default build/bvhd: the sanitizer build's quarantine
// would make its RSS meaningless), at once for about 20 s:
//
//   - wrk, 64 connections: GET /clips/walk/frames/N cycling over every
//     frame (bench/wrk_frames.lua), then POST /ik (bench/wrk_ik.lua);
//   - 50 WebSocket streams of walk (the ws package), half JSON and half
//     binary, half of them with IK on.
//
// Asserted: no non-2xx answer and no socket error (wrk); no stream error
// message, no stream closed by the server, every stream receiving frames;
// the daemon's VmRSS at the end at most 1.1 x its value after a warm-up of
// every load (sampled every 250 ms between: the peak is printed); the daemon
// alive and stopping with exit 0.
// Without wrk the wrk parts are skipped with a message (a failure under
// CI=true; tools/deps.sh test installs wrk).
import { after, test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { existsSync, mkdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import path from 'node:path';
import { setTimeout as sleep } from 'node:timers/promises';
import WebSocket from 'ws';
import { findProgram, projectRoot, tempDir } from './helpers.mjs';
import { fetchWithTimeout, startServer, stopAll } from './server.mjs';

const WARMUP_S = 2; // per wrk load, the sequence twice, the streams during it
const MEASURE_S = 5; // per wrk load
const STREAMS = 50;
const RSS_RATIO = 1.1;
const IK_BODY = JSON.stringify({ clip: 'walk', frame: 0, start: 'LeftUpLeg', end: 'LeftToeBase_end', target: [15, -70, 20] });
const releaseBin = process.env.BVHD_RELEASE_BIN || path.join(projectRoot, 'build', 'bvhd');

after(() => stopAll());

function findWrk() {
  const bin = findProgram('wrk');
  if (bin) return { bin, skip: false };
  if (process.env.CI === 'true') throw new Error('CI=true but wrk is missing (Debian package wrk; tools/deps.sh test)');
  return { bin: null, skip: 'wrk not installed (Debian package wrk; tools/deps.sh test): its parts are skipped' };
}

function rssKiB(pid) {
  const m = readFileSync(`/proc/${pid}/status`, 'utf8').match(/^VmRSS:\s+(\d+) kB/m);
  return Number(m[1]);
}

// Run wrk; resolves with {requests, non2xx, socketErrors, text}.
function wrk(bin, base, seconds, script, args) {
  return new Promise((resolve, reject) => {
    const child = spawn(bin, ['-t2', '-c64', `-d${seconds}s`, '--timeout', '10s', '-s', script, base, '--', ...args],
      { stdio: ['ignore', 'pipe', 'pipe'] });
    let text = '';
    child.stdout.on('data', (chunk) => { text += chunk; });
    child.stderr.on('data', (chunk) => { text += chunk; });
    const timer = setTimeout(() => child.kill('SIGKILL'), (seconds + 30) * 1000);
    child.on('error', reject);
    child.on('exit', (code) => {
      clearTimeout(timer);
      if (code !== 0) return reject(new Error(`wrk exited ${code}:\n${text}`));
      const requests = Number((text.match(/(\d+) requests in/) || [])[1]);
      const non2xx = Number((text.match(/Non-2xx or 3xx responses: (\d+)/) || [0, 0])[1]);
      const sockets = text.match(/Socket errors: connect (\d+), read (\d+), write (\d+), timeout (\d+)/);
      const socketErrors = sockets ? sockets.slice(1).reduce((sum, n) => sum + Number(n), 0) : 0;
      resolve({ requests, non2xx, socketErrors, text });
    });
  });
}

// One stream until stop(): subscribes to walk, counts frames and problems.
function stream(wsPort, index, problems) {
  const ws = new WebSocket(`ws://127.0.0.1:${wsPort}/stream`, 'bvhd.v1');
  const state = { frames: 0, closing: false };
  const closed = new Promise((resolve) => ws.on('close', resolve));
  ws.on('open', () => {
    ws.send(JSON.stringify({ type: 'subscribe', clip: 'walk', format: index % 2 ? 'binary' : 'json', loop: true }));
    if (index % 4 < 2) {
      ws.send(JSON.stringify({ type: 'ik', start: 'LeftUpLeg', end: 'LeftToeBase_end', target: [15, -70, 20] }));
    }
  });
  ws.on('message', (data, isBinary) => {
    if (isBinary) {
      if (data.toString('latin1', 0, 4) === 'BVHS') state.frames++;
      else problems.push(`stream ${index}: a binary message that is not BVHS`);
      return;
    }
    const message = JSON.parse(data.toString());
    if (message.type === 'frame') state.frames++;
    else if (message.type === 'error') problems.push(`stream ${index}: ${data}`);
  });
  ws.on('error', (error) => problems.push(`stream ${index}: ${error.message}`));
  ws.on('close', (code) => {
    if (!state.closing) problems.push(`stream ${index}: closed by the server (${code})`);
  });
  return {
    state,
    stop() {
      state.closing = true;
      ws.close(1000);
      return Promise.race([closed, sleep(5000)]);
    },
  };
}

// walk's skeleton with `frames` frames (its rows repeated): the clip that
// gives the daemon a resident set of a served library (about 25 MB with
// 20000 frames) rather than walk's 13 MB alone, against which the
// allocator's swing of 1 to 2 MB between wrk runs (64 connections opened
// and closed each time) does not decide the 10 % bar; a leak of 4 bytes per
// request still would. It is not requested: the frames of the load are
// walk's, all cached during the warm-up.
function longClip(walk, frames) {
  const at = walk.search(/^MOTION\s*$/m);
  const rows = walk.slice(at).split('\n').slice(3).filter((line) => line.trim());
  const motion = Array.from({ length: frames }, (_, f) => rows[f % rows.length]).join('\n');
  return `${walk.slice(0, at)}MOTION\nFrames: ${frames}\nFrame Time: 0.0333333\n${motion}\n`;
}

const wrkTool = findWrk();
if (wrkTool.skip) console.log(`# ${wrkTool.skip}`);

test('short soak: frames, /ik and 50 streams at once, zero errors, RSS flat', { timeout: 120000 }, async () => {
  if (!existsSync(releaseBin)) {
    if (process.env.CI === 'true') throw new Error(`CI=true but no release build at ${releaseBin}`);
    console.log(`# skipped: no release build at ${releaseBin} (make build/bvhd)`);
    return;
  }
  const dir = tempDir('bvhd-soak-');
  after(() => rmSync(dir, { recursive: true, force: true }));
  const configPath = path.join(dir, 'bvhd.json');
  writeFileSync(configPath, JSON.stringify({ access_log: false, threads: 4 }));
  const clipsDir = path.join(dir, 'clips');
  mkdirSync(clipsDir);
  const walk = readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), 'utf8');
  writeFileSync(path.join(clipsDir, 'walk.bvh'), walk);
  writeFileSync(path.join(clipsDir, 'library.bvh'), longClip(walk, 20000));
  const server = await startServer({
    bin: releaseBin,
    args: ['--config', configPath, '--clips', clipsDir, '--port', '0', '--ws-port', '0'],
    cwd: dir,
  });
  const pid = server.child.pid;
  const wsPort = Number(server.log().match(/streaming on ws:\/\/127\.0\.0\.1:(\d+)\//)[1]);
  const frames = (await (await fetchWithTimeout(`${server.base}/clips/walk`)).json()).frames;
  const ik = await fetchWithTimeout(`${server.base}/ik`, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: IK_BODY });
  assert.equal(ik.status, 200, await ik.text());

  const problems = [];
  const streams = Array.from({ length: STREAMS }, (_, i) => stream(wsPort, i, problems));
  const framesScript = path.join(projectRoot, 'bench', 'wrk_frames.lua');
  const ikScript = path.join(projectRoot, 'bench', 'wrk_ik.lua');
  const loads = [];
  // warm-up: the measured sequence twice, with the streams running (each
  // wrk run opens 64 new connections: libmicrohttpd's per-connection pools
  // land in malloc's per-thread arenas, which take a few runs to settle)
  for (let round = 0; round < 2; round++) {
    if (wrkTool.bin) {
      loads.push(['frames warm-up', await wrk(wrkTool.bin, server.base, WARMUP_S, framesScript, ['walk', String(frames)])]);
      loads.push(['ik warm-up', await wrk(wrkTool.bin, server.base, WARMUP_S, ikScript, [IK_BODY])]);
    } else {
      await sleep(2 * WARMUP_S * 1000);
    }
  }
  const baseline = rssKiB(pid);
  const framesAtBaseline = streams.map((s) => s.state.frames);
  const samples = [];
  const sampler = setInterval(() => samples.push(rssKiB(pid)), 250);
  try {
    if (wrkTool.bin) {
      loads.push(['frames', await wrk(wrkTool.bin, server.base, MEASURE_S, framesScript, ['walk', String(frames)])]);
      loads.push(['ik', await wrk(wrkTool.bin, server.base, MEASURE_S, ikScript, [IK_BODY])]);
    } else {
      await sleep(2 * MEASURE_S * 1000);
    }
  } finally {
    clearInterval(sampler);
  }
  const end = rssKiB(pid);
  samples.push(end);
  await Promise.all(streams.map((s) => s.stop()));
  const peak = Math.max(...samples);
  const streamFrames = streams.map((s, i) => s.state.frames - framesAtBaseline[i]);
  console.log(`# soak: ${loads.map(([name, r]) => `${name} ${r.requests} requests`).join(', ')}; ` +
    `${STREAMS} streams, ${streamFrames.reduce((a, b) => a + b, 0)} frames measured; ` +
    `VmRSS ${baseline} KiB after warm-up, end ${end} KiB (x${(end / baseline).toFixed(3)}), ` +
    `peak ${peak} KiB (x${(peak / baseline).toFixed(3)})${process.env.BVHD_SOAK_SAMPLES ? `; ${samples.join(" ")}` : ""}`);

  for (const [name, result] of loads) {
    assert.ok(result.requests > 0, `${name}: no requests:\n${result.text}`);
    assert.equal(result.non2xx, 0, `${name}: non-2xx answers:\n${result.text}`);
    assert.equal(result.socketErrors, 0, `${name}: socket errors:\n${result.text}`);
  }
  assert.deepEqual(problems.slice(0, 10), [], `${problems.length} stream problems`);
  streamFrames.forEach((n, i) => assert.ok(n > 0, `stream ${i} got no frame during the measured run`));
  assert.ok(end <= RSS_RATIO * baseline, `VmRSS grew from ${baseline} KiB to ${end} KiB: ${samples.join(' ')}`);
  const health = await fetchWithTimeout(`${server.base}/healthz`);
  assert.equal(health.status, 200);
  const { code, signal, log } = await server.stop();
  assert.equal(signal, null, log.slice(-2000));
  assert.equal(code, 0, log.slice(-2000));
});
