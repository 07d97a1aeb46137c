// body.test.mjs - the skinned body (web/js/body.js) alone in a test page
// (tests/e2e/body_page/), driven by playwright-core in Debian's Chromium
// (WebGL2 on SwiftShader). The page gets clips/walk.bvh's FK frames from a
// real bvhd through a tiny static server started here, which also serves
// web/js/ and the page. Screenshots go to test-results/body/ for people to
// look at: a bent knee and a bent elbow, close up.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { copyFileSync, existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import http from 'node:http';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { chromium } from 'playwright-core';
import { projectRoot } from './helpers.mjs';
import { startServer, stopAll } from './server.mjs';
import { decodePng } from './viewer_support.mjs';

const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';
const shots = path.join(projectRoot, 'test-results', 'body');
const BACKGROUND = [30, 34, 42]; // the page's clear colour (0-255)
const TYPES = { '.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css' };

const skip = existsSync(chromiumPath) ? false : `no Chromium at ${chromiumPath}`;
if (skip && process.env.CI === 'true') throw new Error(`CI=true but ${skip}`);

// A loopback server for web/ and tests/e2e/body_page/ from the project,
// passing /clips/... on to bvhd at `api`.
function startStatic(api) {
  const server = http.createServer(async (request, response) => {
    const url = new URL(request.url, 'http://127.0.0.1');
    try {
      if (url.pathname === '/favicon.ico') {
        response.writeHead(204).end();
        return;
      }
      if (url.pathname.startsWith('/clips/')) {
        const upstream = await fetch(api + url.pathname + url.search, { signal: AbortSignal.timeout(10000) });
        response.writeHead(upstream.status, { 'Content-Type': upstream.headers.get('content-type') || 'application/json' });
        response.end(Buffer.from(await upstream.arrayBuffer()));
        return;
      }
      const file = path.normalize(path.join(projectRoot, url.pathname));
      const allowed = [path.join(projectRoot, 'web') + path.sep, path.join(projectRoot, 'tests', 'e2e', 'body_page') + path.sep];
      if (!allowed.some((dir) => file.startsWith(dir)) || !existsSync(file)) {
        response.writeHead(404).end();
        return;
      }
      response.writeHead(200, { 'Content-Type': TYPES[path.extname(file)] || 'application/octet-stream' });
      response.end(readFileSync(file));
    } catch (error) {
      response.writeHead(502).end(String(error));
    }
  });
  return new Promise((resolve) => server.listen(0, '127.0.0.1', () => resolve(server)));
}

// Silhouette: pixels that are not the background colour.
const isBody = (image, x, y) => {
  const k = (y * image.width + x) * 4;
  return Math.max(Math.abs(image.rgba[k] - BACKGROUND[0]), Math.abs(image.rgba[k + 1] - BACKGROUND[1]),
    Math.abs(image.rgba[k + 2] - BACKGROUND[2])) > 12;
};

function silhouette(image) {
  let count = 0, minY = Infinity, maxY = -Infinity;
  for (let y = 0; y < image.height; y++) {
    for (let x = 0; x < image.width; x++) {
      if (!isBody(image, x, y)) continue;
      count++;
      minY = Math.min(minY, y);
      maxY = Math.max(maxY, y);
    }
  }
  return { count, minY, maxY };
}

// Are all points sampled along the polyline through `points` (canvas
// pixels) inside the silhouette? Returns the fraction that are.
function polylineInside(image, points) {
  let inside = 0, total = 0;
  for (let i = 0; i + 1 < points.length; i++) {
    const [x0, y0] = points[i], [x1, y1] = points[i + 1];
    for (let s = 0; s <= 20; s++) {
      const x = Math.round(x0 + ((x1 - x0) * s) / 20), y = Math.round(y0 + ((y1 - y0) * s) / 20);
      if (x < 0 || y < 0 || x >= image.width || y >= image.height) continue;
      total++;
      if (isBody(image, x, y)) inside++;
    }
  }
  return total ? inside / total : 0;
}

describe('skinned body', { skip, timeout: 180000 }, () => {
  let daemon, server, browser, page, clipsDir, walk;
  const consoleErrors = [];

  const shoot = async (name) => decodePng(await page.locator('#view').screenshot({ path: path.join(shots, `${name}.png`) }));
  const call = (method, ...args) => page.evaluate(([m, a]) => window.bodyPage[m](...a), [method, args]);

  before(async () => {
    mkdirSync(shots, { recursive: true });
    clipsDir = mkdtempSync(path.join(tmpdir(), 'bvhd-body-'));
    copyFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), path.join(clipsDir, 'walk.bvh'));
    daemon = await startServer({ args: ['--clips', clipsDir, '--port', '0', '--ws-port', '0'], cwd: clipsDir });
    server = await startStatic(daemon.base);
    browser = await chromium.launch({
      executablePath: chromiumPath,
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
        '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
    });
    page = await browser.newPage({ viewport: { width: 640, height: 480 } });
    page.on('console', (message) => {
      if (message.type() === 'error') consoleErrors.push(message.text());
    });
    page.on('pageerror', (error) => consoleErrors.push(`page error: ${error.message}`));
    await page.goto(`http://127.0.0.1:${server.address().port}/tests/e2e/body_page/index.html`);
    await page.waitForFunction(() => window.bodyPageReady === true, null, { timeout: 10000, polling: 50 });
    walk = await call('loadClip', 'walk');
  });

  after(async () => {
    if (browser) await browser.close();
    if (server) await new Promise((resolve) => server.close(resolve));
    await stopAll();
    if (clipsDir) rmSync(clipsDir, { recursive: true, force: true });
  });

  test('walk: the silhouette is a whole body, the knee and head inside it', async () => {
    assert.equal(walk.joints, 27);
    assert.equal(walk.frames, 120);
    assert.ok(walk.knee.angle > 40, `the walk bends the left knee: ${walk.knee.angle}°`);
    const shown = await call('show', walk.knee.frame, {
      center: 'Hips', joints: ['LeftLeg', 'RightLeg', 'Head', 'Head_end', 'LeftToeBase', 'Spine1'],
    });
    assert.equal(shown.error, 0);
    const image = await shoot('01-walk-side');
    const s = silhouette(image);
    const area = image.width * image.height;
    assert.ok(s.count > area * 0.03 && s.count < area * 0.4, `body pixels: ${s.count} of ${area}`);
    for (const [name, [x, y]] of Object.entries(shown.pixels)) {
      assert.ok(isBody(image, x, y), `${name} at (${x}, ${y}) is inside the silhouette`);
    }
    // as tall as the skeleton from the head's end to the toes, plus a shell's radius or so
    const top = shown.pixels.Head_end[1], bottom = shown.pixels.LeftToeBase[1];
    const tall = s.maxY - s.minY;
    assert.ok(tall > (bottom - top) * 0.95 && tall < (bottom - top) * 1.3, `silhouette ${tall} px tall, skeleton ${bottom - top} px`);
    assert.ok(!isBody(image, 5, 5) && !isBody(image, image.width - 5, image.height - 5), 'the corners are background');
  });

  test('two frames differ inside the silhouette (the body deforms)', async () => {
    const a = walk.knee.frame, b = (walk.knee.frame + 10) % walk.frames; // a third of a stride later (a stride is 30 frames)
    await call('show', a, { center: 'Hips' });
    const first = await shoot('02-frame-a');
    await call('show', b, { center: 'Hips' });
    const second = await shoot('02-frame-b');
    let union = 0, changed = 0;
    for (let y = 0; y < first.height; y++) {
      for (let x = 0; x < first.width; x++) {
        if (!isBody(first, x, y) && !isBody(second, x, y)) continue;
        union++;
        const k = (y * first.width + x) * 4;
        if (Math.max(Math.abs(first.rgba[k] - second.rgba[k]), Math.abs(first.rgba[k + 1] - second.rgba[k + 1]),
          Math.abs(first.rgba[k + 2] - second.rgba[k + 2])) > 24) changed++;
      }
    }
    assert.ok(union > 5000, `silhouette pixels: ${union}`);
    assert.ok(changed > union * 0.1, `pixels changed inside the silhouettes: ${changed} of ${union}`);
  });

  test('a bent knee and a bent elbow stay whole (close-ups)', async () => {
    const knee = await call('show', walk.knee.frame, {
      center: 'LeftLeg', yaw: Math.PI / 2, distance: 0.55, joints: ['LeftUpLeg', 'LeftLeg', 'LeftFoot'],
    });
    const kneeImage = await shoot('03-knee-bent');
    const kneeLine = polylineInside(kneeImage, [knee.pixels.LeftUpLeg, knee.pixels.LeftLeg, knee.pixels.LeftFoot]);
    assert.equal(kneeLine, 1, `the thigh and shin are covered along the bones through the bent knee (${walk.knee.angle.toFixed(0)}°)`);
    const elbow = await call('show', walk.elbow.frame, {
      center: 'LeftForeArm', yaw: Math.PI / 2, distance: 0.45, joints: ['LeftArm', 'LeftForeArm', 'LeftHand'],
    });
    const elbowImage = await shoot('04-elbow-bent');
    const elbowLine = polylineInside(elbowImage, [elbow.pixels.LeftArm, elbow.pixels.LeftForeArm, elbow.pixels.LeftHand]);
    assert.equal(elbowLine, 1, `the upper arm and forearm are covered through the bent elbow (${walk.elbow.angle.toFixed(0)}°)`);
    await call('show', walk.knee.frame, { center: 'Hips', yaw: 0.7, pitch: 0.25, distance: 1.4 });
    await shoot('05-walk-three-quarter');
  });

  test('1000 frames of update + draw raise no GL error', async (t) => {
    const result = await call('loop', 1000, 'Hips', 160, 120);
    assert.deepEqual(result.errors, []);
    t.diagnostic(`walk (27 joints): update() ${(result.updateMs / 1000 * 1000).toFixed(1)} µs per frame; update + draw ${(result.totalMs / 1000).toFixed(1)} ms per frame in SwiftShader`);
  });

  test('draw() restores the state others rely on', async () => {
    const state = await call('stateAfterDraw');
    assert.deepEqual(state, {
      activeTexture: 2, unit0Kept: true, cull: false, cullFront: true, blend: true, depthMask: false, error: 0,
    });
  });

  test('any skeleton: a 91-joint creature whose reference root stays behind', async (t) => {
    const made = await call('synthetic', 10, 60);
    assert.equal(made.joints, 91);
    // frame 15: the body slid 80 units from the still root along +Z
    const shown = await call('show', 15, { center: 'body', yaw: Math.PI / 2, pitch: 0.05, distance: 2.6, joints: ['ref', 'body', 'spine5'] });
    assert.equal(shown.error, 0);
    const image = await shoot('06-creature');
    for (const [name, [x, y]] of Object.entries(shown.pixels)) {
      assert.ok(x >= 0 && y >= 0 && x < image.width && y < image.height, `${name} at (${x}, ${y}) is on the canvas`);
    }
    const s = silhouette(image);
    assert.ok(s.count > 3000, `creature pixels: ${s.count}`);
    assert.ok(isBody(image, ...shown.pixels.spine5), 'the spine is inside the silhouette');
    // the stretched bone from the root to the body gets no shell
    const [rx, ry] = shown.pixels.ref, [bx, by] = shown.pixels.body;
    const middle = [Math.round((rx + bx) / 2), Math.round((ry + by) / 2)];
    assert.ok(!isBody(image, ...middle), `nothing drawn between the still root and the body at ${middle}`);
    const result = await call('loop', 60, 'body', 160, 120);
    assert.deepEqual(result.errors, []);
    t.diagnostic(`creature (91 joints): update() ${(result.updateMs / 60 * 1000).toFixed(1)} µs per frame`);
  });

  test('dispose frees without errors, and the page logged none', async () => {
    assert.equal(await call('dispose'), 0);
    assert.deepEqual(consoleErrors, []);
  });
});
