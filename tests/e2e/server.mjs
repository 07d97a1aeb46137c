// server.mjs - start and stop `bvhd serve` for the end-to-end tests, and
// speak raw HTTP to it when a client library would tidy the request up.
//
// Every daemon started here is remembered until it exits; stopAll() (call
// it from an `after` hook) kills whatever is still running, so a failing
// test never leaves a server behind. Only loopback addresses are used.
import { spawn } from 'node:child_process';
import net from 'node:net';
import { bvhdBin } from './helpers.mjs';

const live = new Set();

// Last resort: a test process that dies without its `after` hooks still
// takes its daemons with it.
process.on('exit', () => {
  for (const child of live) child.kill('SIGKILL');
});

// The environment of a daemon: ours, without an admin token unless the
// caller gives one, plus `env`.
function serverEnv(env) {
  const out = { ...process.env };
  delete out.BVHD_ADMIN_TOKEN;
  return { ...out, ...env };
}

// Spawn `bvhd serve ARGS` (`bin`: another build of bvhd), remembered in
// `live` until it exits, its stderr as text.
function spawnServe(args, env, cwd, bin = bvhdBin) {
  const child = spawn(bin, ['serve', ...args], {
    cwd,
    env: serverEnv(env),
    stdio: ['ignore', 'ignore', 'pipe'],
  });
  live.add(child);
  child.once('exit', () => live.delete(child));
  child.stderr.setEncoding('utf8');
  return child;
}

// Resolves with {code, signal} when the child exits, or rejects after ms.
function exitOf(child, ms) {
  if (child.exitCode !== null || child.signalCode !== null) {
    return Promise.resolve({ code: child.exitCode, signal: child.signalCode });
  }
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`bvhd did not exit within ${ms} ms`)), ms);
    child.once('exit', (code, signal) => {
      clearTimeout(timer);
      resolve({ code, signal });
    });
  });
}

// Start `bvhd serve ARGS` and wait for its "listening on" line. Returns
//   {port, base, child, log(), waitForLog(regex, ms), stop(ms)}
// where log() is everything written to stderr so far and stop() sends
// SIGTERM and resolves with {code, signal, log} once the daemon has exited.
// Rejects (after killing the child) when the daemon exits or stays silent.
// `bin` runs another build (the ThreadSanitizer one) instead of BVHD_BIN's.
export async function startServer({ args = [], env = {}, cwd, timeoutMs = 20000, bin } = {}) {
  const child = spawnServe(args, env, cwd, bin);
  let stderr = '';
  const waiters = new Set();
  child.stderr.on('data', (chunk) => {
    stderr += chunk;
    for (const w of waiters) w();
  });

  // Resolves with the first match of regex in stderr, or rejects after ms
  // (or when the daemon exits without printing it).
  const waitForLog = (regex, ms = 5000) =>
    new Promise((resolve, reject) => {
      const check = () => {
        const m = stderr.match(regex);
        if (m) {
          done();
          resolve(m);
        } else if (child.exitCode !== null || child.signalCode !== null) {
          done();
          reject(new Error(`bvhd exited before printing ${regex}; stderr:\n${stderr}`));
        }
      };
      const onExit = () => setImmediate(check);
      const timer = setTimeout(() => {
        done();
        reject(new Error(`no ${regex} on bvhd's stderr within ${ms} ms; stderr:\n${stderr}`));
      }, ms);
      const done = () => {
        clearTimeout(timer);
        waiters.delete(check);
        child.off('exit', onExit);
      };
      waiters.add(check);
      child.on('exit', onExit);
      check();
    });

  let port;
  try {
    const m = await waitForLog(/bvhd: listening on http:\/\/127\.0\.0\.1:(\d+)\//, timeoutMs);
    port = Number(m[1]);
  } catch (error) {
    child.kill('SIGKILL');
    throw error;
  }
  return {
    port,
    base: `http://127.0.0.1:${port}`,
    child,
    log: () => stderr,
    waitForLog,
    async stop(ms = 15000) {
      if (child.exitCode === null && child.signalCode === null) child.kill('SIGTERM');
      try {
        const status = await exitOf(child, ms);
        return { ...status, log: stderr };
      } catch (error) {
        child.kill('SIGKILL');
        throw error;
      }
    },
  };
}

// Run `bvhd serve ARGS` expecting it to refuse to start. Resolves with
// {code, signal, stderr}; when the daemon starts listening (or hangs)
// instead, it is killed and the promise rejects.
export async function runServeExpectingFailure({ args = [], env = {}, cwd, timeoutMs = 15000 } = {}) {
  const child = spawnServe(args, env, cwd);
  let stderr = '';
  child.stderr.on('data', (chunk) => {
    stderr += chunk;
    if (/listening on/.test(stderr)) child.kill('SIGKILL');
  });
  let status;
  try {
    status = await exitOf(child, timeoutMs);
  } catch (error) {
    child.kill('SIGKILL');
    throw error;
  }
  if (/listening on/.test(stderr)) throw new Error(`bvhd serve started instead of failing:\n${stderr}`);
  return { ...status, stderr };
}

// A free loopback TCP port (closed again before it is used: another
// process could take it in between, which only fails the test).
export function freePort() {
  return new Promise((resolve, reject) => {
    const server = net.createServer();
    server.once('error', reject);
    server.listen(0, '127.0.0.1', () => {
      const { port } = server.address();
      server.close(() => resolve(port));
    });
  });
}

// Kill every daemon still running (SIGKILL) and wait for them to go.
export async function stopAll() {
  const children = [...live];
  for (const child of children) child.kill('SIGKILL');
  await Promise.all(children.map((child) => exitOf(child, 5000).catch(() => {})));
}

// Parse one HTTP/1.1 response from a buffer: {status, headers, body}, or
// null when it is not complete yet. Header names are lower case. Bodies
// are framed by Content-Length (or end at the end of the data).
function parseResponse(data, complete) {
  const end = data.indexOf('\r\n\r\n');
  if (end < 0) return null;
  const lines = data.subarray(0, end).toString('latin1').split('\r\n');
  const status = Number(lines[0].split(' ')[1]);
  const headers = {};
  for (const line of lines.slice(1)) {
    const colon = line.indexOf(':');
    headers[line.slice(0, colon).trim().toLowerCase()] = line.slice(colon + 1).trim();
  }
  const rest = data.subarray(end + 4);
  if (headers['content-length'] !== undefined) {
    const length = Number(headers['content-length']);
    if (rest.length < length) return complete ? { status, headers, body: rest, truncated: true } : null;
    return { status, headers, body: rest.subarray(0, length) };
  }
  return complete ? { status, headers, body: rest } : null;
}

// Open a loopback connection to port and write `head` (bytes or text,
// sent as is). Returns {send(bytes), response: Promise<{status, headers,
// body}>, close()}; the response promise rejects after timeoutMs.
export function rawConnection(port, head, { timeoutMs = 10000 } = {}) {
  const socket = net.connect({ host: '127.0.0.1', port });
  const chunks = [];
  let settled = false;
  const response = new Promise((resolve, reject) => {
    const timer = setTimeout(() => {
      settled = true;
      socket.destroy();
      reject(new Error(`no complete HTTP response within ${timeoutMs} ms`));
    }, timeoutMs);
    const finish = (complete) => {
      if (settled) return;
      const parsed = parseResponse(Buffer.concat(chunks), complete);
      if (parsed || complete) {
        settled = true;
        clearTimeout(timer);
        socket.destroy();
        if (parsed) resolve(parsed);
        else reject(new Error(`the connection closed without a response: ${Buffer.concat(chunks)}`));
      }
    };
    socket.on('data', (chunk) => {
      chunks.push(chunk);
      finish(false);
    });
    socket.on('end', () => finish(true));
    socket.on('close', () => finish(true));
    socket.on('error', (error) => {
      if (settled) return;
      if (chunks.length) return finish(true);
      settled = true;
      clearTimeout(timer);
      reject(error);
    });
  });
  socket.write(head);
  return {
    send: (bytes) => socket.write(bytes),
    response,
    close: () => socket.destroy(),
  };
}

// One request written byte for byte: `GET <target> HTTP/1.1` with the
// target untouched (no normalisation of "..", "%2e" or "//"), plus headers.
export function rawRequest(port, target, { method = 'GET', headers = {}, body, timeoutMs } = {}) {
  const all = { Host: `127.0.0.1:${port}`, Connection: 'close', ...headers };
  const payload = body === undefined ? Buffer.alloc(0) : Buffer.from(body);
  if (body !== undefined && all['Content-Length'] === undefined) all['Content-Length'] = String(payload.length);
  const head = `${method} ${target} HTTP/1.1\r\n${Object.entries(all).map(([k, v]) => `${k}: ${v}\r\n`).join('')}\r\n`;
  const connection = rawConnection(port, Buffer.concat([Buffer.from(head, 'latin1'), payload]), { timeoutMs });
  return connection.response;
}

// fetch with a deadline: a hung server fails the test instead of the run.
export function fetchWithTimeout(url, options = {}, ms = 10000) {
  return fetch(url, { ...options, signal: AbortSignal.timeout(ms) });
}
