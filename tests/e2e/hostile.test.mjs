// hostile.test.mjs - hostile network input against both ports (issue 16):
// slow clients, connections up to the limits and past them, oversized
// headers, URLs, WebSocket frames and messages, a message flood, a
// subscribe storm, a client that never reads. Throughout, a subscribed
// client ("the observer") must keep its frames on time and new clients
// must be served. docs/RELIABILITY.md ("Floods and hostile input") records
// each case: expected, before, now. Loopback only; every socket is closed
// and the daemon killed in `after`.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import crypto from 'node:crypto';
import { setTimeout as sleep } from 'node:timers/promises';
import { rawRequest } from './server.mjs';
import {
  closeEverything, idlePool, isFrame, metric, metricsText, rawSocket, startDaemon, stopCleanly,
  StreamClient, subscribedObserver,
} from './hostile_support.mjs';

const LIMITS = {
  ws_max_clients: 300,
  ws_max_handshakes: 300,
  ws_handshake_timeout_s: 2,
  ws_max_header_bytes: 2048,
  ws_max_message_bytes: 4096,
};

// A root with 500 children, 2 frames of 1/240 s: ~50 KB of JSON a frame.
function wideBvh(children = 500) {
  const lines = ['HIERARCHY', 'ROOT Root', '{', '  OFFSET 0 0 0',
    '  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation'];
  for (let i = 0; i < children; i++) {
    lines.push(`  JOINT J${i}`, '  {', `    OFFSET ${i % 10} ${1 + (i % 7)} ${i % 5}`,
      '    CHANNELS 3 Zrotation Xrotation Yrotation', '    End Site', '    {', '      OFFSET 0 1 0', '    }', '  }');
  }
  lines.push('}', 'MOTION', 'Frames: 2', 'Frame Time: 0.004166666666666667');
  for (let f = 0; f < 2; f++) lines.push([f, 0, 0, 0, 0, 0, ...Array.from({ length: 3 * children }, (_, i) => (f * 7 + i) % 90)].join(' '));
  return `${lines.join('\n')}\n`;
}

// The WebSocket upgrade request, with `extraHeaders` and `target`.
function upgradeRequest({ target = '/stream', extraHeaders = '' } = {}) {
  return `GET ${target} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n` +
    `Sec-WebSocket-Key: ${crypto.randomBytes(16).toString('base64')}\r\nSec-WebSocket-Version: 13\r\n` +
    `Sec-WebSocket-Protocol: bvhd.v1\r\n${extraHeaders}\r\n`;
}

// One client frame (masked): opcode, payload, fin; `declaredLength`
// overrides the length field (a frame that claims more than it carries).
function clientFrame(opcode, payload, { fin = true, declaredLength } = {}) {
  const length = declaredLength ?? payload.length;
  const head = [(fin ? 0x80 : 0) | opcode];
  if (length < 126) head.push(0x80 | length);
  else if (length < 65536) head.push(0x80 | 126, length >> 8, length & 255);
  else {
    head.push(0x80 | 127);
    const big = Buffer.alloc(8);
    big.writeBigUInt64BE(BigInt(length));
    head.push(...big);
  }
  const mask = crypto.randomBytes(4);
  const masked = Buffer.from(payload.map((b, i) => b ^ mask[i % 4]));
  return Buffer.concat([Buffer.from(head), mask, masked]);
}

// The close frame in what the server sent after its 101 (latin1 text):
// {code, reason}, or null when there is none.
function closeFrameIn(text) {
  const bytes = Buffer.from(text, 'latin1');
  let at = bytes.indexOf('\r\n\r\n') + 4;
  while (at > 3 && at + 2 <= bytes.length) {
    const opcode = bytes[at] & 15;
    let length = bytes[at + 1] & 127;
    let start = at + 2;
    if (length === 126) { length = bytes.readUInt16BE(at + 2); start += 2; }
    else if (length === 127) { length = Number(bytes.readBigUInt64BE(at + 2)); start += 8; }
    if (opcode === 8) {
      return { code: length >= 2 ? bytes.readUInt16BE(start) : null,
        reason: bytes.subarray(start + 2, start + length).toString('utf8') };
    }
    at = start + length;
  }
  return null;
}

// Upgrade a raw connection; resolves {socket, closed, seen()} once the 101
// and the hello are in (seen(): everything received so far, latin1).
async function rawWebSocket(port) {
  const conn = await rawSocket(port, { data: upgradeRequest() });
  const deadline = Date.now() + 3000;
  let seen = '';
  conn.socket.on('data', (chunk) => { seen += chunk.toString('latin1'); });
  while (!/"type":"hello"/.test(seen) && Date.now() < deadline) await sleep(10);
  assert.match(seen, /^HTTP\/1\.1 101 /, `no upgrade: ${JSON.stringify(seen.slice(0, 200))}`);
  return { ...conn, seen: () => seen };
}

const closedWithin = (conn, ms) => Promise.race([conn.closed, sleep(ms).then(() => null)]);

after(closeEverything);

describe('hostile input on a daemon with ws_* limits', () => {
  let server;
  let observer;

  before(async () => {
    server = await startDaemon({ config: LIMITS, extraClips: { wide: wideBvh() } });
    observer = await subscribedObserver(server.wsPort);
  });

  test('slow clients (a header byte a second) are cut at ws_handshake_timeout_s and block nobody', { timeout: 20000 }, async () => {
    const quiet = await observer.watch(1500);
    const request = upgradeRequest();
    const slow = await Promise.all(Array.from({ length: 20 }, () => rawSocket(server.wsPort)));
    let sent = 0;
    const drip = setInterval(() => {
      sent++;
      for (const s of slow) if (!s.socket.destroyed) s.socket.write(request[sent - 1]);
    }, 1000);
    try {
      await sleep(500);
      const client = await StreamClient.open(server.wsPort);
      assert.ok(client.helloMs < 1000, `hello after ${client.helloMs.toFixed(0)} ms beside 20 slow clients`);
      client.close();
      const figures = observer.onTime(await observer.watch(1500), quiet);
      const ends = await Promise.all(slow.map((s) => closedWithin(s, 5000)));
      assert.ok(ends.every((e) => e !== null), 'a slow client was still open after 5 s');
      const ms = ends.map((e) => e.ms);
      assert.ok(Math.min(...ms) > 1500 && Math.max(...ms) < 4500,
        `slow clients cut after ${Math.round(Math.min(...ms))} … ${Math.round(Math.max(...ms))} ms (timeout 2 s)`);
      assert.ok(ends.every((e) => !/^HTTP\/1\.1 101/.test(e.data)), 'a slow client was upgraded');
      assert.ok(sent < request.length, 'the whole request went out before the cut');
      console.log(`# slow: cut after ${Math.round(Math.min(...ms))} … ${Math.round(Math.max(...ms))} ms; observer ${JSON.stringify(figures)}`);
    } finally {
      clearInterval(drip);
    }
  });

  test('oversized headers and URLs on the stream port are refused; a large header under the limit is served', async () => {
    const cases = {
      header: upgradeRequest({ extraHeaders: `X-Big: ${'a'.repeat(3000)}\r\n` }),
      headers: upgradeRequest({ extraHeaders: Array.from({ length: 400 }, (_, i) => `X-H${i}: v\r\n`).join('') }),
      url: upgradeRequest({ target: `/stream?${'a'.repeat(3000)}` }),
    };
    for (const [name, data] of Object.entries(cases)) {
      const conn = await rawSocket(server.wsPort, { data });
      const end = await closedWithin(conn, 1500);
      assert.ok(end, `${name}: still open 1.5 s after an oversized request`);
      assert.doesNotMatch(end.data, /^HTTP\/1\.1 101/, `${name}: upgraded`);
    }
    const fits = await rawSocket(server.wsPort, { data: upgradeRequest({ extraHeaders: `X-Big: ${'a'.repeat(1500)}\r\n` }) });
    await sleep(300);
    fits.socket.destroy();
    const served = await fits.closed;
    assert.match(served.data, /^HTTP\/1\.1 101 /);
    assert.match(served.data, /"type":"hello"/);
  });

  test('oversized WebSocket frames and messages are closed with 1008; an oversized control frame is hung up on', async () => {
    // 10 KB: libwebsockets hands a long frame over in 4 KB pieces, so the
    // limit (4 KB here) is seen to be passed once the third piece is in
    const payload = Buffer.from(`{"type":"ik_clear"${' '.repeat(10000)}}`);
    const cases = {
      // a frame that claims 2^40 bytes and carries 10 KB
      'huge declared frame': [clientFrame(1, payload, { declaredLength: 2 ** 40 })],
      'one frame over the message limit': [clientFrame(1, payload)],
      'fragments over the message limit': [clientFrame(1, payload.subarray(0, 3000), { fin: false }),
        clientFrame(0, payload.subarray(3000))],
    };
    // the server's close frame comes at once; it then waits (5 s) for the
    // client's, which a raw socket never sends, and hangs up
    const quiet = await observer.watch(1000);
    const ends = [];
    for (const [name, frames] of Object.entries(cases)) {
      const conn = await rawWebSocket(server.wsPort);
      for (const f of frames) conn.socket.write(f);
      const deadline = Date.now() + 3000;
      let close = null;
      while (!(close = closeFrameIn(conn.seen())) && Date.now() < deadline) await sleep(20);
      assert.ok(close, `${name}: no close frame within 3 s`);
      assert.equal(close.code, 1008, `${name}: ${JSON.stringify(close)}`);
      assert.equal(close.reason, 'message too large');
      ends.push(closedWithin(conn, 8000).then((end) => assert.ok(end, `${name}: not hung up 8 s after the close frame`)));
    }
    await Promise.all(ends);
    // a control frame over 125 bytes is a protocol error: libwebsockets
    // hangs up at once, without a close frame
    const ping = await rawWebSocket(server.wsPort);
    ping.socket.write(clientFrame(9, Buffer.alloc(200, 1)));
    const end = await closedWithin(ping, 2000);
    assert.ok(end, 'a 200-byte ping: still open after 2 s');
    assert.equal(closeFrameIn(end.data), null);
    observer.onTime(await observer.watch(1000), quiet);
  });

  test('oversized URLs and headers on the HTTP port: 414 and 431 from libmicrohttpd, then /healthz is 200', async () => {
    const url = await rawRequest(server.port, `/healthz?${'a'.repeat(100000)}`);
    assert.equal(url.status, 414);
    const header = await rawRequest(server.port, '/healthz', { headers: { 'X-Big': 'a'.repeat(100000) } });
    assert.equal(header.status, 431);
    const many = Object.fromEntries(Array.from({ length: 3000 }, (_, i) => [`X-H${i}`, 'v']));
    assert.equal((await rawRequest(server.port, '/healthz', { headers: many })).status, 431);
    assert.equal((await rawRequest(server.port, '/healthz')).status, 200);
    // under the 8 KB of request memory a connection gets (src/server/http.c)
    const fits = await rawRequest(server.port, '/healthz', { headers: { 'X-Big': 'a'.repeat(6000) } });
    assert.equal(fits.status, 200);
  });

  test('a flood of 5000 messages closes that client with 1008; others are not slowed', { timeout: 20000 }, async () => {
    const flooder = await StreamClient.open(server.wsPort);
    const quiet = await observer.watch(2000);
    const watched = observer.watch(2000);
    watched.catch(() => {});
    const bystander = await StreamClient.open(server.wsPort);
    // in bursts of 250, letting this thread's other clients read in between
    for (let i = 0; i < 5000 && !flooder.closeInfo; i++) {
      flooder.send({ type: 'ik_clear' });
      if (i % 250 === 249) await new Promise(setImmediate);
    }
    // 1008 "message rate limit" is sent at once; a client still writing may
    // see a reset instead (the server hangs up on its unread messages)
    const closed = await flooder.closedWithin(6000);
    assert.ok(closed.code === 1006 || (closed.code === 1008 && closed.reason === 'message rate limit'),
      JSON.stringify(closed));
    const started = performance.now();
    assert.equal((await bystander.send({ type: 'ik_clear' }), await bystander.next((m) => m.of === 'ik_clear', { timeoutMs: 2000 })).of, 'ik_clear');
    assert.ok(performance.now() - started < 500, 'a bystander waited over 500 ms for a reply');
    const figures = observer.onTime(await watched, quiet);
    bystander.close();
    console.log(`# message flood: closed ${JSON.stringify(closed)}; observer ${JSON.stringify(figures)} (quiet ${JSON.stringify(quiet)})`);
  });

  test('a subscribe storm (20 clients × 100 subscribes a second for 2 s) does not slow the observer', { timeout: 20000 }, async () => {
    const stormers = await Promise.all(Array.from({ length: 20 }, () => StreamClient.open(server.wsPort)));
    const quiet = await observer.watch(2000);
    const watched = observer.watch(2000);
    watched.catch(() => {});
    const ends = performance.now() + 2000;
    while (performance.now() < ends) {
      for (const c of stormers) c.send({ type: 'subscribe', clip: 'walk', fps: 60, from: Math.random() * 4 });
      await sleep(10);
    }
    const figures = observer.onTime(await watched, quiet);
    await sleep(300);
    for (const c of stormers) {
      assert.equal(c.closeInfo, null, 'a client under the rate limit was closed');
      assert.ok(c.messages.filter((m) => m.type === 'subscribed').length > 50);
      c.close();
    }
    console.log(`# subscribe storm: observer ${JSON.stringify(figures)} (quiet ${JSON.stringify(quiet)})`);
  });

  test('a client that never reads has its frames dropped (/metrics) and slows nobody', { timeout: 20000 }, async () => {
    await (await fetch(`${server.base}/clips/wide/frames/0`)).arrayBuffer(); // into the frame cache
    const quiet = await observer.watch(2000);
    const before = metric(await metricsText(server), 'bvhd_websocket_frames_dropped_total');
    const stalled = await StreamClient.open(server.wsPort);
    await stalled.subscribe({ clip: 'wide', fps: 240, speed: 0 });
    stalled.ws._socket.pause();
    const figures = observer.onTime(await observer.watch(2000), quiet);
    const dropped = metric(await metricsText(server), 'bvhd_websocket_frames_dropped_total') - before;
    assert.ok(dropped >= 160, `${dropped} frames dropped for a client that read nothing for 2 s at 240 fps`);
    const fresh = await StreamClient.open(server.wsPort);
    assert.ok(fresh.helloMs < 1000, `hello after ${fresh.helloMs.toFixed(0)} ms`);
    fresh.close();
    stalled.close();
    console.log(`# never reads: ${dropped} dropped; observer ${JSON.stringify(figures)} (quiet ${JSON.stringify(quiet)})`);
  });

  test('idle WebSocket and TCP connections up to the limits, then 1008 and 503; the observer is served throughout', { timeout: 45000 }, async () => {
    await sleep(300); // earlier clients gone
    const quiet = await observer.watch(2000);
    const base = metric(await metricsText(server), 'bvhd_websocket_clients');
    const addresses = ['127.0.0.30', '127.0.0.31', '127.0.0.32'];
    const idle = [];
    for (let i = base; i < LIMITS.ws_max_clients; i += 25) {
      const batch = Array.from({ length: Math.min(25, LIMITS.ws_max_clients - i) }, (_, k) =>
        StreamClient.open(server.wsPort, { localAddress: addresses[(i + k) % 3], timeoutMs: 10000 }));
      idle.push(...await Promise.all(batch));
    }
    assert.equal(metric(await metricsText(server), 'bvhd_websocket_clients'), LIMITS.ws_max_clients);
    const refused = await StreamClient.open(server.wsPort, { localAddress: '127.0.0.33' }).catch((e) => e);
    assert.equal(refused.closeInfo?.code, 1008, `past ws_max_clients: ${refused.message}`);
    assert.equal(refused.closeInfo.reason, 'too many clients');
    // the handshake slots, all taken by idle TCP connections
    const pool = await idlePool(server.wsPort, LIMITS.ws_max_handshakes, ['127.0.0.34', '127.0.0.35']);
    const extra = await rawSocket(server.wsPort, { localAddress: '127.0.0.36', data: upgradeRequest() });
    const refusal = await closedWithin(extra, 1500);
    assert.ok(refusal, 'a connection past ws_max_handshakes was held');
    assert.match(refusal.data, /^HTTP\/1\.1 503 Service Unavailable\r\n[^]*too many connections in their handshake/);
    const figures = observer.onTime(await observer.watch(2000), quiet);
    await pool.stop();
    for (const c of idle) c.close();
    await sleep(500);
    const after = await StreamClient.open(server.wsPort);
    after.close();
    console.log(`# limits: ${LIMITS.ws_max_clients} clients and ${LIMITS.ws_max_handshakes} handshakes held; observer ${JSON.stringify(figures)} (quiet ${JSON.stringify(quiet)})`);
  });

  test('the daemon is alive and stops cleanly', async () => {
    assert.ok(observer.client.messages.filter(isFrame).length > 0);
    observer.client.close();
    await stopCleanly(server);
  });
});
