import crypto from 'node:crypto';
import { setTimeout as sleep } from 'node:timers/promises';
import { startDaemon, rawSocket, closeEverything } from './hostile_support.mjs';
const server = await startDaemon({ config: { ws_max_message_bytes: 4096 } });
function frame(op, payload) {
  const head = [0x80|op, 0x80|126, payload.length>>8, payload.length&255];
  const mask = crypto.randomBytes(4); return Buffer.concat([Buffer.from(head), mask, Buffer.from(payload.map((x,i)=>x^mask[i%4]))]);
}
const c = await rawSocket(server.wsPort, { data: `GET /stream HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: ${crypto.randomBytes(16).toString('base64')}\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: bvhd.v1\r\n\r\n` });
let got = ''; c.socket.on('data', d => got += d.toString('latin1'));
await sleep(200);
c.socket.write(frame(9, Buffer.alloc(200, 1)));
const t0 = performance.now();
const end = await Promise.race([c.closed, sleep(8000).then(() => null)]);
console.log('after', Math.round(performance.now() - t0), end ? 'closed' : 'open', JSON.stringify(got.slice(-60)));
c.socket.destroy();
console.log(server.log().split('\n').slice(-5).join('\n'));
await closeEverything();
