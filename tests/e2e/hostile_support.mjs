// hostile_support.mjs - what flood.test.mjs and hostile.test.mjs share: a
// daemon on a temporary clips directory, the stream client (stream_client.mjs), pools of
// idle TCP sockets from chosen loopback addresses, and the checks that a
// subscribed client still gets its frames on time.
//
// Loopback only: Linux routes all of 127.0.0.0/8 to lo, so sockets bound to
// 127.0.0.2, 127.0.0.3, … reach a daemon on 127.0.0.1 as distinct peer
// addresses (the daemon caps connections per address). Every socket made
// here is remembered; closeEverything() (call it from `after`) destroys them.
import assert from 'node:assert/strict';
import { rmSync } from 'node:fs';
import net from 'node:net';
import { setTimeout as sleep } from 'node:timers/promises';
import { Worker } from 'node:worker_threads';
import { fetchWithTimeout, stopAll } from './server.mjs';
import { closeAllClients, isFrame, startStreamDaemon, StreamClient as SharedStreamClient } from './stream_client.mjs';

const sockets = new Set();
const pools = new Set(); // idle-pool workers
const tempDirs = [];

// stream_client.mjs's startStreamDaemon; its directory is removed by
// closeEverything().
export function startDaemon({ config = {}, extraClips = {} } = {}) {
  return startStreamDaemon({ prefix: 'bvhd-hostile-', tempDirs, config, extraClips });
}

// Destroy every socket and client made here, kill the daemons, remove the
// temporary directories.
export async function closeEverything() {
  await Promise.all([...pools].map((worker) => worker.terminate()));
  for (const s of sockets) s.destroy();
  sockets.clear();
  closeAllClients();
  await stopAll();
  for (const dir of tempDirs.splice(0)) rmSync(dir, { recursive: true, force: true });
}

// Stop a daemon with SIGTERM: exit 0, no sanitizer report.
export async function stopCleanly(server) {
  const { code, signal, log } = await server.stop(15000);
  assert.equal(signal, null, `bvhd died of ${signal}:\n${log}`);
  assert.equal(code, 0, `bvhd exited ${code}:\n${log}`);
  assert.doesNotMatch(log, /AddressSanitizer|LeakSanitizer|runtime error:/, log);
}

export async function metricsText(server) {
  const response = await fetchWithTimeout(`${server.base}/metrics`);
  assert.equal(response.status, 200);
  return response.text();
}

// Value of the sample `name` (no labels) in Prometheus text, or undefined.
export function metric(text, name) {
  const m = new RegExp(`^${name} (\\S+)$`, 'm').exec(text);
  return m ? Number(m[1]) : undefined;
}

// ---- raw TCP ---------------------------------------------------------------

// One TCP connection from `localAddress` that sends `data` (if any) and
// records what comes back. Resolves {socket, closed} once connected;
// `closed` resolves with {data (latin1 text), error, ms (from connect)}.
export function rawSocket(port, { localAddress = '127.0.0.1', data } = {}) {
  return new Promise((resolve, reject) => {
    const socket = net.connect({ host: '127.0.0.1', port, localAddress });
    sockets.add(socket);
    let text = '';
    let error = null;
    let connectedAt = 0;
    const closed = new Promise((done) => {
      socket.on('close', () => {
        sockets.delete(socket);
        done({ data: text, error, ms: performance.now() - connectedAt });
      });
    });
    socket.on('data', (chunk) => { text += chunk.toString('latin1'); });
    socket.once('connect', () => {
      connectedAt = performance.now();
      if (data !== undefined) socket.write(data);
      resolve({ socket, closed });
    });
    socket.on('error', (e) => {
      error = e.code;
      if (!connectedAt) reject(e);
    });
  });
}

// Keep `count` idle TCP connections (sending nothing) open to port, spread
// over `addresses` local addresses, and open a new one each time one is
// closed (by the server's handshake timeout) until stop(). They run in a
// worker thread (flood_worker.mjs), as an attacker's own process would, so
// that this thread's clients are not delayed by the flood's bookkeeping.
// Resolves once all are connected: {counts(): {open, reopened, refused},
// stop()}.
export async function idlePool(port, count, addresses) {
  const worker = new Worker(new URL('./flood_worker.mjs', import.meta.url),
    { workerData: { port, count, addresses } });
  pools.add(worker);
  let last = { open: 0, reopened: 0, refused: 0 };
  const waiters = new Set();
  worker.on('message', (m) => {
    last = m;
    for (const w of [...waiters]) w();
  });
  const exited = new Promise((resolve) => worker.once('exit', resolve));
  worker.once('exit', () => pools.delete(worker));
  const poll = (predicate, ms) => new Promise((resolve) => {
    const timer = setTimeout(() => { waiters.delete(check); resolve(false); }, ms);
    const check = () => {
      if (predicate(last)) { clearTimeout(timer); waiters.delete(check); resolve(true); }
    };
    waiters.add(check);
    check();
  });
  const ready = await poll((c) => c.open >= count, 20000);
  if (!ready) {
    await worker.terminate();
    assert.fail(`only ${last.open} of ${count} idle connections open`);
  }
  return {
    counts: () => ({ ...last }),
    async stop() {
      worker.postMessage('stop');
      await Promise.race([exited, sleep(5000).then(() => worker.terminate())]);
    },
  };
}

// ---- a stream client -------------------------------------------------------

export { isFrame };

// stream_client.mjs's client, recording JSON frames light (parseFrames
// false): these tests hold many clients at once.
export class StreamClient extends SharedStreamClient {
  static open(port, options = {}) {
    return SharedStreamClient.open(port, { parseFrames: false, ...options });
  }
}

// A client subscribed to walk (30 fps, a 4 s loop). watch(ms) collects its
// frames for ms: {due, got, onTime (within lateMs, 250, of when due: arrival of
// the window's first frame + clip time elapsed), worstLateMs}.
// onTime(figures, quiet) asserts them: at least 90% of the frames due,
// 90% of those on time. The machine running the tests is shared and
// loaded, so a window that misses this still passes when it is within 90%
// of `quiet`, a window measured just before without the attack (the ratio
// against a baseline of the same run, never one absolute figure alone).
export async function subscribedObserver(port) {
  const client = await StreamClient.open(port);
  await client.subscribe({ clip: 'walk', loop: true });
  await client.next(isFrame, { from: 0, timeoutMs: 3000 });
  return {
    client,
    async watch(ms, { lateMs = 250 } = {}) {
      const from = client.messages.length;
      await sleep(ms);
      const frames = client.messages.slice(from).filter(isFrame);
      assert.ok(frames.length > 0, 'the subscribed client got no frame at all');
      assert.equal(client.closeInfo, null, 'the subscribed client was closed');
      // clip time runs with the wall clock: unwrap the 4 s loop
      let base = 0;
      const times = frames.map((f, i) => {
        if (i > 0 && f.t + base < frames[i - 1].unwrapped - 1) base += 4;
        f.unwrapped = f.t + base;
        return f.unwrapped;
      });
      const lateness = frames.map((f, i) => f.at - frames[0].at - (times[i] - times[0]) * 1000);
      return {
        due: Math.floor((ms / 1000) * 30),
        got: frames.length,
        onTime: lateness.filter((l) => l < lateMs).length,
        worstLateMs: Math.round(Math.max(...lateness)),
      };
    },
    onTime(figures, quiet) {
      const good = (f, due) => f.got >= 0.9 * due && f.onTime >= 0.9 * f.got;
      const relative = quiet && figures.got >= 0.9 * quiet.got &&
        figures.onTime / figures.got >= 0.9 * (quiet.onTime / quiet.got);
      assert.ok(good(figures, figures.due) || relative,
        `the subscribed client's frames: ${JSON.stringify(figures)}, quiet before: ${JSON.stringify(quiet)}`);
      return figures;
    },
  };
}
