// stream_client.mjs - the test client of the WebSocket pose stream
// (ws://…/stream, bvhd.v1), shared by stream.test.mjs, hostile.test.mjs and
// flood.test.mjs (through hostile_support.mjs), and the daemon they run
// against (startStreamDaemon).
//
// A StreamClient records every message with its arrival time
// (performance.now(), ms): text messages as parsed JSON objects with an
// extra `at`, binary ones as {binary: Buffer, at}. With parseFrames false,
// JSON frames are recorded as {type: 'frame', t, at} only (load tests:
// parsing thousands of frames would make the client the bottleneck).
// Every client opened here is remembered until it closes;
// closeAllClients() (call it from `after`) terminates the rest.
import assert from 'node:assert/strict';
import { copyFileSync, mkdirSync, writeFileSync } from 'node:fs';
import path from 'node:path';
import { setTimeout as sleep } from 'node:timers/promises';
import WebSocket from 'ws';
import { projectRoot, tempDir } from './helpers.mjs';
import { startServer } from './server.mjs';

const openClients = new Set();

export const isFrame = (m) => m.binary !== undefined || m.type === 'frame';
export const isControl = (m) => !isFrame(m);
export const isError = (m) => m.type === 'error';

export function describeLast(messages) {
  const last = messages.at(-1);
  if (!last) return 'none';
  if (last.binary) return `binary ${last.binary.length} bytes`;
  return JSON.stringify(last).slice(0, 300);
}

export function closeAllClients() {
  for (const client of [...openClients]) client.close();
}

// Start `bvhd serve` over a new temporary directory (named from prefix,
// pushed to tempDirs for the caller to remove) whose clips are walk.bvh
// (30 fps, 120 frames) plus `extraClips` ({id: text}), with `config` over
// {access_log: false} and `env`. Returns the startServer() handle plus
// wsPort.
export async function startStreamDaemon({ prefix, tempDirs, config = {}, env = {}, extraClips = {}, bin }) {
  const dir = tempDir(prefix);
  tempDirs.push(dir);
  const clipsDir = path.join(dir, 'clips');
  mkdirSync(clipsDir);
  copyFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), path.join(clipsDir, 'walk.bvh'));
  for (const [id, text] of Object.entries(extraClips)) writeFileSync(path.join(clipsDir, `${id}.bvh`), text);
  const configPath = path.join(dir, 'bvhd.json');
  writeFileSync(configPath, JSON.stringify({ access_log: false, ...config }));
  const server = await startServer({
    args: ['--config', configPath, '--clips', clipsDir, '--port', '0', '--ws-port', '0',
      '--web', path.join(projectRoot, 'web')],
    env,
    cwd: dir,
    bin,
  });
  const m = server.log().match(/bvhd: streaming on ws:\/\/127\.0\.0\.1:(\d+)\/stream/);
  assert.ok(m, `no "streaming on" line in:\n${server.log()}`);
  return { ...server, wsPort: Number(m[1]) };
}

export class StreamClient {
  constructor(ws, { parseFrames = true } = {}) {
    this.ws = ws;
    this.messages = [];
    this.waiters = new Set();
    this.closeInfo = null;
    this.closed = new Promise((resolve) => {
      ws.on('close', (code, reason) => {
        this.closeInfo = { code, reason: reason.toString() };
        openClients.delete(this);
        resolve(this.closeInfo);
        this.wake();
      });
    });
    ws.on('message', (data, isBinary) => {
      const at = performance.now();
      if (isBinary) this.messages.push({ binary: data, at });
      else if (!parseFrames && data.subarray(0, 15).toString('latin1') === '{"type":"frame"') {
        const head = data.subarray(0, 80).toString('latin1');
        this.messages.push({ type: 'frame', t: Number(/"t":([-0-9.eE+]+)/.exec(head)[1]), at });
      } else this.messages.push({ ...JSON.parse(data.toString('utf8')), at });
      this.wake();
    });
    ws.on('error', () => {}); // surfaced through `closed`
    openClients.add(this);
  }

  // Connect (from localAddress) and resolve once the upgrade succeeded and,
  // unless hello is false, the server's hello arrived: the client, with
  // helloMs (from the start of the connect). Rejects on refusal (error.status:
  // the HTTP status, error.body), on a close before hello (error.closeInfo)
  // or after timeoutMs.
  static open(port, { path: urlPath = '/stream', protocol = 'bvhd.v1', timeoutMs = 5000, parseFrames,
    hello = true, localAddress = '127.0.0.1' } = {}) {
    const startedAt = performance.now();
    const url = `ws://127.0.0.1:${port}${urlPath}`;
    const ws = protocol ? new WebSocket(url, protocol, { localAddress }) : new WebSocket(url, { localAddress });
    const client = new StreamClient(ws, { parseFrames });
    return new Promise((resolve, reject) => {
      const fail = (error) => {
        clearTimeout(timer);
        ws.terminate();
        reject(error);
      };
      const timer = setTimeout(() => fail(new Error(hello ? `no hello within ${timeoutMs} ms`
        : `no WebSocket upgrade on ${urlPath} within ${timeoutMs} ms`)), timeoutMs);
      ws.once('unexpected-response', (request, response) => {
        let body = '';
        response.on('data', (chunk) => { body += chunk; });
        response.on('end', () => fail(Object.assign(new Error(`refused with HTTP ${response.statusCode}: ${body}`),
          { status: response.statusCode, body })));
      });
      ws.once('error', fail);
      ws.once('open', () => {
        if (!hello) {
          clearTimeout(timer);
          resolve(client);
          return;
        }
        client.next((m) => m.type === 'hello', { timeoutMs }).then(() => {
          clearTimeout(timer);
          client.helloMs = performance.now() - startedAt;
          resolve(client);
        }, (error) => fail(Object.assign(error, { closeInfo: client.closeInfo })));
      });
    });
  }

  wake() {
    for (const w of [...this.waiters]) w();
  }

  send(value) {
    this.ws.send(typeof value === 'string' || Buffer.isBuffer(value) ? value : JSON.stringify(value));
  }

  // The first message at index >= from matching predicate; rejects when
  // the connection closes first or after timeoutMs.
  next(predicate, { from = 0, timeoutMs = 3000 } = {}) {
    return new Promise((resolve, reject) => {
      let index = from;
      const check = () => {
        for (; index < this.messages.length; index++) {
          if (predicate(this.messages[index])) {
            done();
            resolve(this.messages[index]);
            return;
          }
        }
        if (this.closeInfo) {
          done();
          reject(new Error(`connection closed (${JSON.stringify(this.closeInfo)}) before the message`));
        }
      };
      const timer = setTimeout(() => {
        done();
        reject(new Error(`no matching message within ${timeoutMs} ms; last: ${describeLast(this.messages)}`));
      }, timeoutMs);
      const done = () => {
        clearTimeout(timer);
        this.waiters.delete(check);
      };
      this.waiters.add(check);
      check();
    });
  }

  // Send a message and resolve with the first later message matching
  // predicate (by default any control message: not a frame).
  request(value, predicate = isControl, options = {}) {
    const from = this.messages.length;
    this.send(value);
    return this.next(predicate, { from, ...options });
  }

  // Subscribe; resolves with the "subscribed" reply, plus sentAt: when the
  // subscribe message was sent (no frame of it can be due before).
  async subscribe(fields, { timeoutMs = 5000 } = {}) {
    const sentAt = performance.now();
    const reply = await this.request({ type: 'subscribe', ...fields }, isControl, { timeoutMs });
    assert.equal(reply.type, 'subscribed', `subscribe ${JSON.stringify(fields)}: ${JSON.stringify(reply)}`);
    reply.sentAt = sentAt;
    return reply;
  }

  framesSince(index) {
    return this.messages.slice(index).filter(isFrame);
  }

  // Resolves with {code, reason} when the server closes, or rejects after ms.
  closedWithin(ms) {
    return Promise.race([
      this.closed,
      sleep(ms).then(() => { throw new Error(`the connection is still open after ${ms} ms`); }),
    ]);
  }

  close() {
    this.ws.terminate();
  }
}
