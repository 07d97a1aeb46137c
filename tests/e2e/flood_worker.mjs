// flood_worker.mjs - a worker thread of hostile_support.mjs' idlePool():
// keeps workerData.count idle TCP connections open to workerData.port from
// workerData.addresses (round robin), re-opening each one the server
// closes, and posts {open, reopened, refused} after every change (at most
// every 50 ms). On the message 'stop' it destroys them all and exits.
import net from 'node:net';
import { parentPort, workerData } from 'node:worker_threads';

const { port, count, addresses } = workerData;
const open = new Set();
let reopened = 0;
let refused = 0;
let stopped = false;
let reportTimer = null;

function report() {
  if (reportTimer) return;
  reportTimer = setTimeout(() => {
    reportTimer = null;
    parentPort.postMessage({ open: open.size, reopened, refused });
  }, open.size >= count ? 50 : 10);
}

function keep(localAddress) {
  if (stopped) return;
  const socket = net.connect({ host: '127.0.0.1', port, localAddress });
  let connected = false;
  let data = '';
  socket.on('connect', () => {
    connected = true;
    open.add(socket);
    report();
  });
  socket.on('data', (chunk) => { data += chunk.toString('latin1'); });
  socket.on('error', () => {});
  socket.on('close', () => {
    open.delete(socket);
    if (stopped) return;
    if (!connected || data.startsWith('HTTP/1.1 503')) refused++;
    else reopened++;
    report();
    setTimeout(() => keep(localAddress), connected ? 0 : 50);
  });
}

for (let i = 0; i < count; i++) keep(addresses[i % addresses.length]);

parentPort.on('message', (m) => {
  if (m !== 'stop') return;
  stopped = true;
  for (const s of open) s.destroy();
  clearTimeout(reportTimer);
  parentPort.close();
});
