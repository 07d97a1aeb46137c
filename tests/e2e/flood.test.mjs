// flood.test.mjs - the stream port under connection floods (issue 16).
//
// Before the fix, ~80 TCP connections that sent nothing took every header
// buffer of libwebsockets' pool (64): a WebSocket client connecting meanwhile
// waited 5 s and was reset, and re-opening the idle ones as they were cut
// kept the stream down. Now connections are admitted at accept time
// (admission.c: ws_max_handshakes, ws_max_per_address, an HTTP 503 past
// either), the pool is sized for them and a handshake not done within
// ws_handshake_timeout_s is closed. docs/RELIABILITY.md records each case.
// Loopback only; every socket is closed and the daemons killed in `after`.
import { after, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { setTimeout as sleep } from 'node:timers/promises';
import {
  closeEverything, idlePool, rawSocket, startDaemon, stopCleanly, StreamClient, subscribedObserver,
} from './hostile_support.mjs';

// 127.0.0.2 … 127.0.0.(n+1): flood sources apart from the real clients' 127.0.0.1
const floodAddresses = (n) => Array.from({ length: n }, (_, i) => `127.0.0.${i + 2}`);

after(closeEverything);

describe('the stream port under connection floods (default limits)', () => {
  test('80 idle TCP connections from one address do not lock a client out', { timeout: 30000 }, async () => {
    const server = await startDaemon();
    const pool = await idlePool(server.wsPort, 80, ['127.0.0.1']);
    await sleep(300);
    const client = await StreamClient.open(server.wsPort, { timeoutMs: 3000 });
    assert.ok(client.helloMs < 1000, `hello after ${client.helloMs.toFixed(0)} ms beside 80 idle connections`);
    client.close();
    await pool.stop();
    await stopCleanly(server);
  });

  test('1000 idle connections held and re-opened: a new client gets hello within 1 s, a subscribed one keeps its frames',
    { timeout: 50000 }, async () => {
      // a short handshake timeout, so the flood is cut and re-opened during the test
      const server = await startDaemon({ config: { ws_handshake_timeout_s: 2 } });
      const observer = await subscribedObserver(server.wsPort);
      const quiet = await observer.watch(3000);
      // 8 addresses × 125: under the per-address cap (256), as a spread-out attacker would be
      const pool = await idlePool(server.wsPort, 1000, floodAddresses(8));
      await sleep(300); // the server accepts the last of them
      const hellos = [];
      const watched = observer.watch(3000);
      watched.catch(() => {}); // awaited below
      for (let i = 0; i < 3; i++) {
        const client = await StreamClient.open(server.wsPort, { timeoutMs: 5000 });
        hellos.push(Math.round(client.helloMs));
        client.close();
        await sleep(700);
      }
      const figures = observer.onTime(await watched, quiet);
      await sleep(Math.max(0, 2600 - 3 * 700)); // past one handshake timeout
      const { reopened, refused } = pool.counts();
      await pool.stop();
      assert.ok(hellos.every((ms) => ms < 1000), `hello after ${hellos.join(', ')} ms beside 1000 idle connections`);
      assert.ok(reopened >= 500, `only ${reopened} idle connections were cut by the handshake timeout and re-opened`);
      assert.equal(refused, 0, 'idle connections under every limit were refused');
      console.log(`# 1000 idle: hello after ${hellos.join(', ')} ms; observer ${JSON.stringify(figures)} (quiet ${JSON.stringify(quiet)}); ${reopened} cut and re-opened`);
      observer.client.close();
      await stopCleanly(server);
    });

  test('past ws_max_per_address (256) one address gets an HTTP 503; others are served', { timeout: 40000 }, async () => {
    const server = await startDaemon();
    const pool = await idlePool(server.wsPort, 256, ['127.0.0.20']);
    const extra = await rawSocket(server.wsPort, { localAddress: '127.0.0.20', data: 'GET /stream HTTP/1.1\r\nHost: x\r\n\r\n' });
    const refusal = await Promise.race([extra.closed, sleep(3000).then(() => null)]);
    assert.ok(refusal, 'the connection past the cap was not closed');
    assert.match(refusal.data, /^HTTP\/1\.1 503 Service Unavailable\r\n/);
    assert.match(refusal.data, /\r\n\r\ntoo many connections from this address\n$/);
    await assert.rejects(StreamClient.open(server.wsPort, { localAddress: '127.0.0.20' }),
      (error) => error.status === 503 && /too many connections from this address/.test(error.body));
    const client = await StreamClient.open(server.wsPort, { localAddress: '127.0.0.21' });
    assert.ok(client.helloMs < 1000, `hello after ${client.helloMs.toFixed(0)} ms`);
    client.close();
    await pool.stop();
    // the address's slots are given back once its connections are gone
    await sleep(300);
    const again = await StreamClient.open(server.wsPort, { localAddress: '127.0.0.20' });
    again.close();
    await stopCleanly(server);
  });
});
