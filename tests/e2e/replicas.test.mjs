// replicas.test.mjs - replicas behind nginx sharing one clips directory
// (server/library.h, server/watch.h): a killed replica costs no request,
// an upload through the proxy is served by every replica, inotify makes it
// faster than the rescan, a half-written file is never served, live
// channels agree across replicas, SIGHUP rescans.
//
// Needs Debian's nginx (/usr/sbin/nginx); without it the test skips, or
// fails under CI=true.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { closeSync, copyFileSync, mkdirSync, openSync, readFileSync, renameSync, utimesSync,
  writeFileSync, writeSync } from 'node:fs';
import path from 'node:path';
import { setTimeout as sleep } from 'node:timers/promises';
import WebSocket from 'ws';
import { findProgram, projectRoot, tempDir, tinyBvh } from './helpers.mjs';
import { fetchWithTimeout, freePort, startServer, stopAll } from './server.mjs';

const TOKEN = 'replica-secret';
const WALK_FRAMES = 120;
const FRAME_MS = 1000 / 30;

function findNginx() {
  const bin = findProgram('nginx');
  if (bin) return { bin, skip: false };
  if (process.env.CI === 'true') throw new Error('CI=true but nginx is missing (Debian package nginx)');
  return { bin: null, skip: 'nginx not installed (Debian package nginx)' };
}
const nginx = findNginx();

// Poll fn() every 20 ms until it returns true; resolves with the ms it took,
// or rejects after ms.
async function within(ms, what, fn) {
  const start = performance.now();
  for (;;) {
    if (await fn()) return performance.now() - start;
    if (performance.now() - start > ms) throw new Error(`${what}: not within ${ms} ms`);
    await sleep(20);
  }
}

async function statusOf(url) {
  try {
    const response = await fetchWithTimeout(url, {}, 2000);
    await response.arrayBuffer();
    return response.status;
  } catch {
    return 0;
  }
}

async function framesServed(base, id) {
  const response = await fetchWithTimeout(`${base}/clips/${id}`, {}, 2000);
  if (response.status === 404) {
    await response.arrayBuffer();
    return null;
  }
  assert.equal(response.status, 200);
  return (await response.json()).frames;
}

describe('replicas sharing a clips directory', { skip: nginx.skip, timeout: 60000 }, () => {
  const dir = tempDir('bvhd-replicas-');
  const clipsDir = path.join(dir, 'clips');
  const walkPath = path.join(projectRoot, 'clips', 'walk.bvh');
  const walkText = readFileSync(walkPath, 'utf8');
  const replicas = {}; // name → {server, wsPort}
  let proxyBase;
  let proxy;
  let proxyLog = '';

  async function startReplica(name, settings) {
    const configPath = path.join(dir, `${name}.json`);
    writeFileSync(configPath, JSON.stringify({
      bind: '127.0.0.1', port: 0, ws_port: 0, clips_dir: clipsDir,
      web_dir: path.join(projectRoot, 'web'), access_log: false, ...settings,
    }));
    const server = await startServer({ args: ['--config', configPath], env: { BVHD_ADMIN_TOKEN: TOKEN } });
    const m = await server.waitForLog(/streaming on ws:\/\/127\.0\.0\.1:(\d+)\/stream/);
    replicas[name] = { server, wsPort: Number(m[1]), base: server.base };
  }

  before(async () => {
    mkdirSync(clipsDir);
    copyFileSync(walkPath, path.join(clipsDir, 'walk.bvh'));
    // behind the proxy: a, b (rescans every second), c (rescans every
    // minute: what it sees sooner, inotify showed it). Beside it: d sees the
    // directory through rescans only, e through SIGHUP only.
    await startReplica('a', { rescan_seconds: 1 });
    await startReplica('b', { rescan_seconds: 1 });
    await startReplica('c', { rescan_seconds: 60 });
    await startReplica('d', { rescan_seconds: 1, watch_inotify: false });
    await startReplica('e', { rescan_seconds: 0, watch_inotify: false });

    const prefix = path.join(dir, 'nginx');
    mkdirSync(path.join(prefix, 'temp'), { recursive: true });
    const port = await freePort();
    const upstream = ['a', 'b', 'c']
      .map((name) => `    server 127.0.0.1:${replicas[name].server.port} max_fails=1 fail_timeout=30s;`)
      .join('\n');
    const temp = (kind) => `${kind}_temp_path ${path.join(prefix, 'temp', kind)};`;
    writeFileSync(path.join(prefix, 'nginx.conf'), `master_process off;
worker_processes 1;
pid ${path.join(prefix, 'nginx.pid')};
error_log stderr warn;
events { worker_connections 256; }
http {
  access_log off;
  ${temp('client_body')} ${temp('proxy')} ${temp('fastcgi')} ${temp('uwsgi')} ${temp('scgi')}
  client_max_body_size 64m;
  upstream bvhd {
${upstream}
    keepalive 8;
  }
  server {
    listen 127.0.0.1:${port};
    location / {
      proxy_pass http://bvhd;
      proxy_http_version 1.1;
      proxy_set_header Connection "";
      proxy_next_upstream error timeout http_502 http_503 http_504;
      proxy_connect_timeout 1s;
      proxy_read_timeout 5s;
    }
  }
}
`);
    proxy = spawn(nginx.bin, ['-p', prefix, '-c', path.join(prefix, 'nginx.conf'), '-e', 'stderr',
      '-g', 'daemon off;'], { stdio: ['ignore', 'ignore', 'pipe'] });
    proxy.stderr.setEncoding('utf8');
    proxy.stderr.on('data', (chunk) => { proxyLog += chunk; });
    proxyBase = `http://127.0.0.1:${port}`;
    await within(5000, `nginx answering (log: ${proxyLog})`, async () => (await statusOf(`${proxyBase}/healthz`)) === 200);
  });

  after(async () => {
    if (proxy && proxy.exitCode === null) {
      proxy.kill('SIGKILL');
      await new Promise((resolve) => proxy.once('exit', resolve));
    }
    await stopAll();
  });

  test('a replica killed mid-stream costs no request', async (t) => {
    const statuses = [];
    const pending = [];
    const start = performance.now();
    let killedAt = null;
    for (let i = 0; performance.now() - start < 6000; i++) {
      const url = i % 2 ? `${proxyBase}/clips/walk/frames/${i % WALK_FRAMES}` : `${proxyBase}/clips/walk`;
      pending.push(statusOf(url).then((status) => statuses.push({ i, status, url })));
      if (killedAt === null && performance.now() - start > 2000) {
        replicas.b.server.child.kill('SIGKILL');
        killedAt = i;
      }
      await sleep(50); // 20 requests a second
    }
    await Promise.all(pending);
    const failed = statuses.filter((s) => s.status !== 200);
    t.diagnostic(`${statuses.length} GETs through nginx, replica b SIGKILLed after request ${killedAt}; ${failed.length} not 200`);
    assert.ok(statuses.length >= 100, `${statuses.length} requests sent`);
    assert.deepEqual(failed, [], 'every GET through the proxy answered 200');
    assert.equal(replicas.b.server.child.signalCode, 'SIGKILL');
  });

  test('an upload through the proxy is served by every replica; a delete removes it everywhere', async (t) => {
    const survivors = ['a', 'c', 'd'];
    const put = await fetchWithTimeout(`${proxyBase}/clips/shared`, {
      method: 'PUT', headers: { Authorization: `Bearer ${TOKEN}` }, body: walkText,
    });
    assert.equal(put.status, 201, await put.text());
    const putAt = performance.now();
    const seen = {};
    await Promise.all(survivors.map(async (name) => {
      await within(3000, `replica ${name} serving the upload`, async () =>
        (await framesServed(replicas[name].base, 'shared')) === WALK_FRAMES);
      seen[name] = performance.now() - putAt;
    }));
    t.diagnostic(`upload → served, ms: ${survivors.map((n) => `${n} ${seen[n].toFixed(0)}`).join(', ')} (a, c: inotify; c rescans every 60 s; d: rescans only, every 1 s)`);
    assert.ok(seen.c < 1000, `inotify: replica c (rescan every 60 s) served it after ${seen.c.toFixed(0)} ms`);
    assert.ok(seen.d < 2500, `rescan + second look: replica d served it after ${seen.d.toFixed(0)} ms`);

    const del = await fetchWithTimeout(`${proxyBase}/clips/shared`, {
      method: 'DELETE', headers: { Authorization: `Bearer ${TOKEN}` },
    });
    assert.equal(del.status, 204);
    const deleteAt = performance.now();
    const gone = {};
    await Promise.all(survivors.map(async (name) => {
      await within(2500, `replica ${name} dropping the clip`, async () =>
        (await framesServed(replicas[name].base, 'shared')) === null);
      gone[name] = performance.now() - deleteAt;
    }));
    t.diagnostic(`delete → 404, ms: ${survivors.map((n) => `${n} ${gone[n].toFixed(0)}`).join(', ')}`);
    assert.ok(gone.c < 1000, `inotify: replica c dropped it after ${gone.c.toFixed(0)} ms`);
  });

  test('two replicas uploading the same id at once end up serving the same clip', async () => {
    const bodies = [tinyBvh([[0, 10, 0, 0, 0, 0, 0, 0, 0], [1, 10, 0, 0, 0, 0, 0, 0, 0]]),
      tinyBvh([[0, 10, 0, 0, 0, 0, 0, 0, 0], [1, 10, 0, 0, 0, 0, 0, 0, 0], [2, 10, 0, 0, 0, 0, 0, 0, 0]])];
    const answers = await Promise.all(['a', 'c'].map((name, k) => fetchWithTimeout(`${replicas[name].base}/clips/contested`, {
      method: 'PUT', headers: { Authorization: `Bearer ${TOKEN}` }, body: bodies[k],
    })));
    assert.deepEqual(answers.map((r) => r.status), [201, 201]);
    const onDisk = readFileSync(path.join(clipsDir, 'contested.bvh'), 'utf8');
    const frames = bodies.indexOf(onDisk) + 2; // the last rename won
    assert.ok(frames >= 2, 'the file is one of the two uploads');
    await within(1500, `a and c serving the file's ${frames} frames`, async () => {
      const served = await Promise.all(['a', 'c'].map((name) => framesServed(replicas[name].base, 'contested')));
      return served.every((n) => n === frames);
    });
  });

  test('a file copied in by a slow writer is never served half-written', async (t) => {
    const lines = walkText.split('\n');
    const firstHalf = `${lines.slice(0, 194).join('\n')}\n`; // header + 60 of 120 frames
    const rest = walkText.slice(firstHalf.length);
    const target = path.join(clipsDir, 'slow.bvh');
    const observed = { a: [], c: [], d: [] };
    let writing = true;
    const poll = (async () => {
      while (writing) {
        await Promise.all(Object.keys(observed).map(async (name) => {
          observed[name].push(await framesServed(replicas[name].base, 'slow'));
        }));
        await sleep(50);
      }
    })();
    const fd = openSync(target, 'w');
    writeSync(fd, firstHalf);
    await sleep(2500); // longer than both the second look (1 s) and the mtime age (2 s)
    writeSync(fd, rest);
    closeSync(fd);
    const closedAt = performance.now();
    const took = {};
    await Promise.all(['a', 'c'].map(async (name) => {
      await within(1500, `replica ${name} serving the finished copy`, async () =>
        (await framesServed(replicas[name].base, 'slow')) === WALK_FRAMES);
      took[name] = performance.now() - closedAt;
    }));
    writing = false;
    await poll;
    t.diagnostic(`finished copy served after a ${took.a.toFixed(0)} ms, c ${took.c.toFixed(0)} ms`);
    for (const name of ['a', 'c']) {
      const bad = observed[name].filter((n) => n !== null && n !== WALK_FRAMES);
      assert.deepEqual(bad, [], `replica ${name} (inotify) served only 404 or all ${WALK_FRAMES} frames`);
    }
    // without inotify a pause longer than the second look is indistinguishable
    // from a finished file: why the docs say cp to a dot-name, then mv
    const halfOnD = observed.d.filter((n) => n !== null && n !== WALK_FRAMES).length;
    t.diagnostic(`replica d (rescans only) answered with a partial clip ${halfOnD} of ${observed.d.length} times`);
  });

  test('live subscribers on two replicas see the same frame at the same moment', async (t) => {
    const open = (port) => new Promise((resolve, reject) => {
      const ws = new WebSocket(`ws://127.0.0.1:${port}/stream`, 'bvhd.v1');
      const frames = [];
      ws.on('message', (data, binary) => {
        if (binary) return;
        const m = JSON.parse(data.toString());
        if (m.type === 'hello') ws.send(JSON.stringify({ type: 'subscribe', clip: 'walk', live: true }));
        if (m.type === 'subscribed') resolve({ ws, frames });
        if (m.type === 'frame') frames.push({ frame: m.frame, at: performance.now() });
      });
      ws.once('error', reject);
      setTimeout(() => reject(new Error('no subscribed reply within 5 s')), 5000);
    });
    const [one, two] = await Promise.all([open(replicas.a.wsPort), open(replicas.c.wsPort)]);
    const seen = () => {
      const arrival = new Map(two.frames.map((f) => [f.frame, f.at]));
      return { arrival, common: one.frames.filter((f) => arrival.has(f.frame) && f.at > two.frames[0]?.at) };
    };
    // 1.5 s of frames (45) normally; on a loaded machine gather until 35 reached both, for at most 6 s
    const started = Date.now();
    await sleep(1500);
    while (seen().common.length < 35 && Date.now() - started < 6000) await sleep(100);
    one.ws.close();
    two.ws.close();
    const { arrival, common } = seen();
    assert.ok(common.length >= 35, `${common.length} frames seen on both replicas in ${Date.now() - started} ms ` +
      `(one saw ${one.frames.length}, two ${two.frames.length})`);
    const gaps = common.map((f) => Math.abs(f.at - arrival.get(f.frame))).sort((x, y) => x - y);
    const median = gaps[Math.floor(gaps.length / 2)];
    const worst = gaps[gaps.length - 1];
    const late = gaps.filter((gap) => gap >= FRAME_MS).length;
    t.diagnostic(`${common.length} frames seen on replicas a and c; arrival gap median ${median.toFixed(1)} ms, worst ${worst.toFixed(1)} ms`);
    // the clocks agree to the frame: nearly every frame reaches both clients
    // within one frame time; the rare exception is this test's own event loop
    // stalling (ASan daemons and other test files share the machine)
    assert.ok(late <= Math.floor(common.length * 0.05), `${late} of ${common.length} frames reached the two replicas' clients a frame time or more apart`);
    assert.ok(worst < 3 * FRAME_MS, `the same frame reached the two replicas' clients ${worst.toFixed(1)} ms apart`);
  });

  test('SIGHUP rescans at once on a replica with no rescans and no inotify', async (t) => {
    const { server } = replicas.e;
    const staging = path.join(clipsDir, '.hup.bvh.part');
    writeFileSync(staging, walkText);
    const past = new Date(Date.now() - 60000);
    utimesSync(staging, past, past); // at rest: no second look needed
    renameSync(staging, path.join(clipsDir, 'hup.bvh')); // the cp-then-mv rule
    await within(1500, 'replica a (inotify) serving it', async () => (await framesServed(replicas.a.base, 'hup')) === WALK_FRAMES);
    await sleep(1000);
    assert.equal(await framesServed(server.base, 'hup'), null, 'replica e does not look without SIGHUP');
    server.child.kill('SIGHUP');
    const ms = await within(1000, 'replica e serving it after SIGHUP', async () =>
      (await framesServed(server.base, 'hup')) === WALK_FRAMES);
    t.diagnostic(`SIGHUP → served in ${ms.toFixed(0)} ms`);
    await server.waitForLog(/SIGHUP received, rescanning/);
    assert.equal(server.child.exitCode, null, 'SIGHUP does not stop the server');
  });
});
