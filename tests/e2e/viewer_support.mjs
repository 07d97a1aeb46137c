// viewer_support.mjs - pieces of the viewer's end-to-end test: start and
// stop the real daemon with both ports on 0, decode Playwright's PNG
// screenshots, and measure them (pixels that are neither background nor
// grid, pixels that changed between two screenshots).
import { spawn } from 'node:child_process';
import path from 'node:path';
import { inflateSync } from 'node:zlib';

// Debian's Chromium, headless, WebGL2 on SwiftShader (no GPU on the test machines).
export const CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader'];

// ---- the daemon ------------------------------------------------------------

// Start `bin serve ARGS` and wait until it prints both ports:
//   "bvhd: streaming on ws://127.0.0.1:P/stream" and "bvhd: listening on http://127.0.0.1:P/".
// Resolves with {base, port, wsPort, child, log(), stop()}; rejects (after
// killing the child) when it exits or stays silent for timeoutMs.
export function startDaemon(bin, args, { env = {}, cwd, timeoutMs = 20000 } = {}) {
  const childEnv = { ...process.env, ...env };
  if (!('BVHD_ADMIN_TOKEN' in env)) delete childEnv.BVHD_ADMIN_TOKEN;
  const child = spawn(bin, ['serve', ...args], { cwd, env: childEnv, stdio: ['ignore', 'ignore', 'pipe'] });
  let stderr = '';
  child.stderr.setEncoding('utf8');
  const stop = async () => {
    if (child.exitCode !== null || child.signalCode !== null) return { code: child.exitCode, log: stderr };
    child.kill('SIGTERM');
    const exited = new Promise((resolve) => child.once('exit', (code) => resolve({ code, log: stderr })));
    const timer = setTimeout(() => child.kill('SIGKILL'), 10000);
    const status = await exited;
    clearTimeout(timer);
    return status;
  };
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => {
      child.kill('SIGKILL');
      reject(new Error(`bvhd printed no ports within ${timeoutMs} ms:\n${stderr}`));
    }, timeoutMs);
    child.stderr.on('data', (chunk) => {
      stderr += chunk;
      const http = stderr.match(/listening on http:\/\/127\.0\.0\.1:(\d+)\//);
      const ws = stderr.match(/streaming on ws:\/\/127\.0\.0\.1:(\d+)\/stream/);
      if (http && ws) {
        clearTimeout(timer);
        const port = Number(http[1]);
        resolve({ base: `http://127.0.0.1:${port}`, port, wsPort: Number(ws[1]), child, log: () => stderr, stop });
      }
    });
    child.once('exit', (code, signal) => {
      clearTimeout(timer);
      reject(new Error(`bvhd exited (${code ?? signal}) before listening:\n${stderr}`));
    });
  });
}

// ---- PNG -------------------------------------------------------------------

function paeth(a, b, c) {
  const p = a + b - c;
  const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
  return pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
}

// Decode an 8-bit, non-interlaced RGB or RGBA PNG (what Chromium writes)
// into {width, height, rgba: Uint8Array}.
export function decodePng(buffer) {
  const signature = [137, 80, 78, 71, 13, 10, 26, 10];
  signature.forEach((byte, i) => {
    if (buffer[i] !== byte) throw new Error('not a PNG');
  });
  let at = 8, width = 0, height = 0, colorType = 0;
  const idat = [];
  while (at < buffer.length) {
    const length = buffer.readUInt32BE(at);
    const type = buffer.toString('latin1', at + 4, at + 8);
    const body = buffer.subarray(at + 8, at + 8 + length);
    if (type === 'IHDR') {
      width = body.readUInt32BE(0);
      height = body.readUInt32BE(4);
      const depth = body[8];
      colorType = body[9];
      if (depth !== 8 || (colorType !== 2 && colorType !== 6) || body[12] !== 0) {
        throw new Error(`unsupported PNG: depth ${depth}, colour type ${colorType}, interlace ${body[12]}`);
      }
    } else if (type === 'IDAT') {
      idat.push(body);
    } else if (type === 'IEND') {
      break;
    }
    at += 12 + length;
  }
  const channels = colorType === 6 ? 4 : 3;
  const stride = width * channels;
  const raw = inflateSync(Buffer.concat(idat));
  const pixels = new Uint8Array(stride * height);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const out = pixels.subarray(y * stride, (y + 1) * stride);
    const previous = y > 0 ? pixels.subarray((y - 1) * stride, y * stride) : null;
    for (let x = 0; x < stride; x++) {
      const left = x >= channels ? out[x - channels] : 0;
      const up = previous ? previous[x] : 0;
      const upLeft = previous && x >= channels ? previous[x - channels] : 0;
      let value = line[x];
      if (filter === 1) value += left;
      else if (filter === 2) value += up;
      else if (filter === 3) value += (left + up) >> 1;
      else if (filter === 4) value += paeth(left, up, upLeft);
      out[x] = value & 0xff;
    }
  }
  const rgba = new Uint8Array(width * height * 4);
  for (let i = 0, j = 0; i < width * height; i++, j += channels) {
    rgba[i * 4] = pixels[j];
    rgba[i * 4 + 1] = pixels[j + 1];
    rgba[i * 4 + 2] = pixels[j + 2];
    rgba[i * 4 + 3] = channels === 4 ? pixels[j + 3] : 255;
  }
  return { width, height, rgba };
}

// ---- measures ----------------------------------------------------------------

// The most common colour of the top `rows` rows: the sky above the horizon.
export function topColor(image, rows = 4) {
  const counts = new Map();
  for (let i = 0; i < image.width * rows; i++) {
    const key = `${image.rgba[i * 4]},${image.rgba[i * 4 + 1]},${image.rgba[i * 4 + 2]}`;
    counts.set(key, (counts.get(key) || 0) + 1);
  }
  return [...counts.entries()].sort((a, b) => b[1] - a[1])[0][0].split(',').map(Number);
}

// Count the pixels that are not scenery. The background, the grid lines
// blended over it and the blob shadow darkening both are all shades of one
// blue-grey, so they lie near the line through black along `groundColor`
// in RGB space; the skeleton's bones (warm ivory), joints (teal) and the
// IK handle (pink) lie far from it. Returns {figure, ground}: pixels
// further than margin from that line, and non-background pixels near it.
export function classifyPixels(image, groundColor, background, margin = 25) {
  const length = Math.hypot(...groundColor);
  const u = groundColor.map((c) => c / length);
  let figure = 0, ground = 0;
  for (let i = 0; i < image.width * image.height; i++) {
    const r = image.rgba[i * 4], g = image.rgba[i * 4 + 1], b = image.rgba[i * 4 + 2];
    const along = r * u[0] + g * u[1] + b * u[2];
    const off = Math.hypot(r - along * u[0], g - along * u[1], b - along * u[2]);
    if (off > margin) figure++;
    else if (Math.max(Math.abs(r - background[0]), Math.abs(g - background[1]), Math.abs(b - background[2])) > 12) ground++;
  }
  return { figure, ground };
}

// Pixels whose colour differs by more than threshold in some channel.
export function changedPixels(a, b, threshold = 24) {
  if (a.width !== b.width || a.height !== b.height) return a.width * a.height;
  let changed = 0;
  for (let i = 0; i < a.width * a.height; i++) {
    const k = i * 4;
    if (Math.abs(a.rgba[k] - b.rgba[k]) > threshold || Math.abs(a.rgba[k + 1] - b.rgba[k + 1]) > threshold ||
        Math.abs(a.rgba[k + 2] - b.rgba[k + 2]) > threshold) changed++;
  }
  return changed;
}
