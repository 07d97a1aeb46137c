// viewer_layout.test.mjs - the viewer at a desktop size (1400×900) and a
// phone size (390×844), on real rigs of the shared corpus (BVHD_SHARED_BVH):
// no horizontal scroll with the corpus's longest clip name, the canvas's
// size, messages inside the viewport, a Bandai Namco clip (a reference root
// at the origin, the hips walking) kept in frame by the follow camera, a
// dragged hand that walks with the body, the comparison table's labels, the
// upload button and its refusal, the skinned body (drawn and deforming at
// both sizes, with the bones' display transform, no shell on a reference
// root's bone; its update + draw cost on a 60-bone rig is printed, not
// asserted). Screenshots go to test-results/viewer/ (layout-*.png).
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { copyFileSync, existsSync, mkdirSync, mkdtempSync, readdirSync, rmSync, symlinkSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { CHROMIUM_ARGS, decodePng, startDaemon } from './viewer_support.mjs';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const bin = process.env.BVHD_BIN || path.join(root, 'build', 'san', 'bvhd');
const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';
const shared = process.env.BVHD_SHARED_BVH || path.join(root, '..', 'shared', 'bvh');
const shots = path.join(root, 'test-results', 'viewer');
const TOKEN = 'layout-test-token';
const BANDAI = 'bandainamco1_walk_normal_001';

let skip = false;
if (!existsSync(chromiumPath)) skip = `no Chromium at ${chromiumPath}`;
else if (!existsSync(path.join(shared, `${BANDAI}.bvh`))) skip = `no shared corpus at ${shared}`;
if (skip && process.env.CI === 'true') throw new Error(`CI=true but ${skip}`);

const SIZES = [{ name: 'desktop', width: 1400, height: 900 }, { name: 'phone', width: 390, height: 844 }];

describe('the viewer at 1400×900 and 390×844 on real rigs', { skip, timeout: 480000 }, () => {
  let daemon, closed, browser, clipsDir, longest;
  const consoleErrors = [];

  before(async () => {
    mkdirSync(shots, { recursive: true });
    clipsDir = mkdtempSync(path.join(tmpdir(), 'bvhd-layout-'));
    copyFileSync(path.join(root, 'clips', 'walk.bvh'), path.join(clipsDir, 'walk.bvh'));
    // the corpus is linked, not copied; its longest name is the widest <option>
    const names = readdirSync(shared).filter((n) => n.endsWith('.bvh'));
    longest = names.reduce((a, b) => (b.length > a.length ? b : a)).replace(/\.bvh$/, '');
    for (const name of new Set([`${BANDAI}.bvh`, `${longest}.bvh`])) symlinkSync(path.join(shared, name), path.join(clipsDir, name));
    const args = ['--clips', clipsDir, '--web', path.join(root, 'web'), '--port', '0', '--ws-port', '0'];
    daemon = await startDaemon(bin, args, { cwd: clipsDir, env: { BVHD_ADMIN_TOKEN: TOKEN } });
    closed = await startDaemon(bin, args, { cwd: clipsDir }); // no admin token: uploads off
    browser = await chromium.launch({ executablePath: chromiumPath, args: CHROMIUM_ARGS });
  });

  after(async () => {
    if (browser) await browser.close();
    if (daemon) await daemon.stop();
    if (closed) await closed.stop();
    if (clipsDir) rmSync(clipsDir, { recursive: true, force: true });
  });

  const open = async (size, query, base = daemon.base) => {
    const page = await browser.newPage({ viewport: { width: size.width, height: size.height } });
    page.on('console', (message) => {
      if (message.type() === 'error') {
        consoleErrors.push(`${size.name}: ${message.text()}`);
      }
    });
    page.on('pageerror', (error) => consoleErrors.push(`${size.name}: page error: ${error.message}`));
    await page.goto(`${base}/?debug&${query}`);
    await page.waitForFunction(() => window.bvhd && window.bvhd.state.connected && window.bvhd.state.drawn.count > 2,
      null, { timeout: 20000, polling: 50 });
    return page;
  };
  // Is every shown message (upload, IK, error banner) inside the viewport?
  const messagesInside = (page) => page.evaluate(() => ['upload-error', 'upload-message', 'ik-message', 'error-banner']
    .map((id) => document.getElementById(id))
    .filter((e) => e.textContent && e.offsetParent !== null)
    .map((e) => {
      const r = e.getBoundingClientRect();
      return { id: e.id, inside: r.top >= 0 && r.left >= 0 && r.bottom <= innerHeight + 0.5 && r.right <= innerWidth + 0.5 };
    }));

  for (const size of SIZES) {
    test(`${size.name}: no horizontal scroll with the longest clip name, the canvas's size`, async () => {
      const page = await open(size, `clip=${encodeURIComponent(longest)}`);
      try {
        const m = await page.evaluate(() => window.bvhd.rendered().then(() => ({
          scrollWidth: document.documentElement.scrollWidth, innerWidth, innerHeight,
          canvas: [document.getElementById('view').clientWidth, document.getElementById('view').clientHeight],
          clip: window.bvhd.state.clipId, info: document.getElementById('clip-info').textContent,
          height: window.bvhd.state.clip.height,
        })));
        assert.equal(m.clip, longest);
        assert.ok(m.scrollWidth <= m.innerWidth, `page ${m.scrollWidth} px wide in a ${m.innerWidth} px window`);
        assert.ok(m.canvas[1] >= m.innerHeight / 2, `canvas ${m.canvas[1]} px tall of ${m.innerHeight}`);
        if (size.name === 'desktop') assert.ok(m.canvas[0] >= 900, `canvas ${m.canvas[0]} px wide`);
        assert.match(m.info, /units tall/);
        const walkHeight = (await (await fetch(`${daemon.base}/clips/walk`)).json()).height;
        assert.equal(walkHeight, 175);
        await page.screenshot({ path: path.join(shots, `layout-${size.name}-long-name.png`) });
        // the panel folds away and the canvas takes the room
        await page.click('#panel-toggle');
        await page.waitForFunction(() => document.body.classList.contains('panel-closed'));
        const closedHeight = await page.evaluate(() => document.getElementById('view').clientHeight);
        assert.ok(closedHeight >= m.canvas[1], `canvas ${closedHeight} px with the panel closed`);
        await page.click('#panel-toggle');
        // "?" lists the shortcuts
        await page.keyboard.press('?');
        await page.waitForSelector('#help:not([hidden])');
        assert.match(await page.textContent('#help'), /reverse/);
        await page.screenshot({ path: path.join(shots, `layout-${size.name}-help.png`) });
        await page.keyboard.press('Escape');
        await page.waitForSelector('#help', { state: 'hidden' });
      } finally {
        await page.close();
      }
    });

    // The status numbers change width as they count (3 → 12 fps, 9 → 19
    // dropped): the header must not reflow with them, or the 3D view jumps
    // under the user's finger (it once wrapped Panel and ? onto a line of
    // their own on a phone, moving the canvas 19 px down).
    test(`${size.name}: the 3D view stays put while the status numbers grow`, async () => {
      const page = await open(size, 'clip=walk');
      try {
        await page.keyboard.press('Space');
        await page.waitForFunction(() => !window.bvhd.state.transport.playing);
        // the texts the page writes, set and measured in one task (the layout is
        // computed on the read, before the page's next frame writes its own)
        const place = (fps, dropped) => page.evaluate(([f, d]) => {
          document.getElementById('status-fps').textContent = `${f} fps drawn`;
          document.getElementById('status-dropped').textContent = `${d} dropped`;
          const r = document.getElementById('view').getBoundingClientRect();
          const h = document.getElementById('header-buttons').getBoundingClientRect();
          return { view: [r.x, r.y, r.width, r.height], buttonsInside: h.right <= innerWidth + 0.5 && h.left >= -0.5 };
        }, [fps, dropped]);
        const seen = [];
        for (const [fps, dropped] of [[0, 0], [9, 9], [60, 19], [120, 4321], [144, 1234567], [3, 0]]) {
          seen.push({ fps, dropped, ...(await place(fps, dropped)) });
        }
        for (const s of seen) {
          assert.deepEqual(s.view, seen[0].view, `the view at ${s.fps} fps drawn, ${s.dropped} dropped: ${JSON.stringify(seen)}`);
          assert.ok(s.buttonsInside, `Panel and ? inside the window at ${s.fps} fps, ${s.dropped} dropped`);
        }
      } finally {
        await page.close();
      }
    });

    test(`${size.name}: a Bandai Namco walk stays framed with follow on; the reference root is not drawn`, async () => {
      const page = await open(size, `clip=${BANDAI}`);
      try {
        const rig = await page.evaluate(() => {
          const c = window.bvhd.state.clip;
          return { follow: c.names[c.follow], hidden: c.hidden.map((j) => c.names[j]), following: window.bvhd.state.followCamera };
        });
        assert.equal(rig.follow, 'Hips');
        assert.deepEqual(rig.hidden, ['joint_Root']);
        assert.equal(rig.following, true, 'a clip that walks away turns follow on');
        let outside = 0, samples = 0;
        const began = Date.now();
        while (Date.now() - began < 2500) {
          const at = await page.evaluate(() => {
            const s = window.bvhd.state;
            const r = document.getElementById('view').getBoundingClientRect();
            return { p: window.bvhd.project(s.drawn.positions[s.clip.follow]), r: [r.left, r.top, r.right, r.bottom] };
          });
          samples++;
          if (!(at.p.x > at.r[0] && at.p.x < at.r[2] && at.p.y > at.r[1] && at.p.y < at.r[3])) outside++;
          await page.waitForTimeout(150);
        }
        const t = await page.evaluate(() => window.bvhd.state.transport);
        assert.ok(t.playing);
        assert.equal(outside, 0, `hips outside the canvas in ${outside} of ${samples} samples`);
        await page.screenshot({ path: path.join(shots, `layout-${size.name}-bandai.png`) });
      } finally {
        await page.close();
      }
    });
  }

  // Pause, turn IK on, drag the hand's handle a little, give CCD a budget
  // that converges on every frame, play two seconds: the end joint stays
  // within tolerance of the target, which travels with the body root.
  // humanLimits false: the Bandai arm under human limits cannot hold a target
  // fixed beside the hips on every frame of its swing (CCD ends 1-2.6 units off on
  // some frames whatever the budget), so that case tests the travelling frame alone
  const walkingHand = async (page, { humanLimits = true } = {}) => {
    await page.keyboard.press('Space');
    await page.waitForFunction(() => !window.bvhd.state.transport.playing);
    // a fixed frame, so the drag starts from the same arm pose every run (a frame
    // where the arm is stretched leaves a dragged target out of its reach)
    await page.fill('#frame-input', '100');
    await page.press('#frame-input', 'Enter');
    await page.waitForFunction(() => window.bvhd.state.drawn.frame === 100);
    await page.check('#ik-enabled');
    if (!humanLimits) await page.uncheck('#ik-limits');
    // a budget that lets CCD converge on every frame of the walk, set before the
    // drag: at the default 20 CCD may end short of a target the drag happens to
    // leave (deterministic, but the drag's end point depends on the projection)
    await page.fill('#ik-max-iterations', '200');
    await page.press('#ik-max-iterations', 'Enter');
    await page.waitForFunction(() => window.bvhd.state.ik.maxIterations === 200);
    await page.waitForFunction(() => window.bvhd.handle() && window.bvhd.state.ik.target);
    const handle = await page.evaluate(() => window.bvhd.project(window.bvhd.handle().center));
    await page.mouse.move(handle.x, handle.y);
    await page.mouse.down();
    for (let i = 1; i <= 8; i++) {
      await page.mouse.move(handle.x + i * 4, handle.y - i * 4);
      await page.waitForTimeout(25);
    }
    await page.mouse.up();
    try {
      await page.waitForFunction(() => {
        const ik = window.bvhd.state.ik;
        return !ik.dragging && ik.reached === true && ik.distance < ik.tolerance && ik.trace.length > 0;
      }, null, { timeout: 20000 }); // the ASan daemon on a loaded machine answers slowly
    } catch (e) {
      const ik = await page.evaluate(() => { const k = window.bvhd.state.ik; return JSON.stringify({ dragging: k.dragging, reached: k.reached, distance: k.distance, tolerance: k.tolerance, trace: k.trace && k.trace.length, error: k.error, message: k.message, target: k.target, start: k.start, end: k.end, maxIterations: k.maxIterations }); });
      throw new Error(`${e.message}; ik state ${ik}`);
    }
    const sentBefore = await page.evaluate(() => window.bvhd.state.ik.requestsSent);
    await page.click('#play');
    await page.waitForFunction(() => window.bvhd.state.transport.playing);
    await page.waitForTimeout(300);
    const began = Date.now();
    const seen = [];
    while (Date.now() - began < 2000) {
      seen.push(await page.evaluate(() => {
        const s = window.bvhd.state;
        return { d: s.ik.distance, error: s.ik.error, tol: s.ik.tolerance, z: s.drawn.positions[s.clip.follow][2], frame: s.drawn.frame };
      }));
      await page.waitForTimeout(100);
    }
    const worst = Math.max(...seen.map((x) => x.d));
    const walked = Math.max(...seen.map((x) => x.z)) - Math.min(...seen.map((x) => x.z));
    assert.ok(walked > 30, `the hips moved ${walked} units`);
    // float32 positions of a body 400 units from the origin: a little slack over the tolerance
    assert.ok(worst <= seen[0].tol * 1.5, `end → target at most ${worst} while playing (tolerance ${seen[0].tol}): ${JSON.stringify(seen)}`);
    assert.equal(await page.evaluate(() => window.bvhd.state.ik.requestsSent), sentBefore,
      'no POST /ik while the stream solves: its frames carry the trace');
  };

  test('desktop, Bandai Namco: a dragged hand walks with the hips (not the still joint_Root) for two seconds', async () => {
    const page = await open(SIZES[0], `clip=${BANDAI}`);
    try {
      assert.equal(await page.evaluate(() => window.bvhd.state.clip.names[window.bvhd.state.clip.follow]), 'Hips');
      await walkingHand(page, { humanLimits: false });
      await page.screenshot({ path: path.join(shots, 'layout-desktop-bandai-ik.png') });
    } finally {
      await page.close();
    }
  });

  test('desktop: a dragged hand walks with the body for two seconds; the comparison table says what it ran', async () => {
    const page = await open(SIZES[0], 'clip=walk');
    try {
      await walkingHand(page);

      // far out of reach, then compare (the comparison pauses)
      const far = await page.evaluate(() => window.bvhd.project(window.bvhd.handle().center));
      await page.click('#play');
      await page.mouse.move(far.x, far.y);
      await page.mouse.down();
      for (let i = 1; i <= 10; i++) {
        await page.mouse.move(far.x + i * 40, far.y - i * 8);
        await page.waitForTimeout(20);
      }
      await page.mouse.up();
      await page.waitForFunction(() => window.bvhd.state.ik.startDistance > window.bvhd.state.ik.chainLength);
      await page.click('#ik-compare');
      await page.waitForFunction(() => document.querySelectorAll('#ik-table tbody tr').length === 12 &&
        !window.bvhd.state.ik.comparison.running, null, { timeout: 20000 });
      const label = await page.textContent('#ik-compare-label');
      const frame = await page.evaluate(() => window.bvhd.state.drawn.frame);
      assert.match(label, new RegExp(`frame ${frame} · target \\(`));
      assert.match(label, /tolerance \d/);
      assert.match(label, /chain LeftArm → LeftForeArm → LeftHand → LeftHand_end \(4 joints\)/);
      assert.match(label, /out of reach: the target is [\d.]+ from LeftArm, the chain is [\d.]+ long/);
      await page.screenshot({ path: path.join(shots, 'layout-desktop-compare.png') });
      // the table goes with the pose it was run on, and with IK mode
      await page.keyboard.press('ArrowRight');
      await page.waitForFunction(() => document.getElementById('ik-table').hidden &&
        document.getElementById('ik-compare-label').textContent === '');
      await page.click('#ik-compare');
      await page.waitForFunction(() => document.querySelectorAll('#ik-table tbody tr').length === 12);
      await page.uncheck('#ik-enabled');
      await page.waitForFunction(() => document.getElementById('ik-table').hidden);

      // two_bone on this 4-joint chain: the error, and no stale readout beside it
      await page.check('#ik-enabled');
      await page.waitForFunction(() => window.bvhd.state.ik.target);
      await page.selectOption('#ik-solver', 'two_bone');
      await page.waitForFunction(() => /three joints/.test(document.getElementById('ik-message').textContent));
      assert.deepEqual(await page.evaluate(() => ['ik-reached', 'ik-error'].map((id) => document.getElementById(id).textContent)), ['–', '–']);
      // Iterations: 0 snaps back to the budget in force
      await page.selectOption('#ik-solver', 'ccd');
      await page.fill('#ik-max-iterations', '0');
      await page.press('#ik-max-iterations', 'Enter');
      await page.waitForFunction(() => document.getElementById('ik-max-iterations').value === '200');
    } finally {
      await page.close();
    }
  });

  for (const size of SIZES) {
    test(`${size.name}: the upload button, its refusal in view, and none when uploads are off`, async () => {
      const page = await open(size, 'clip=walk');
      try {
        if (size.name === 'phone') {
          // the refusal must show even with a comparison table filling the panel
          await page.check('#ik-enabled');
          await page.waitForFunction(() => window.bvhd.state.ik.target);
          await page.click('#ik-compare');
          await page.waitForFunction(() => document.querySelectorAll('#ik-table tbody tr').length === 12, null, { timeout: 20000 });
        }
        assert.equal(await page.isVisible('#upload-row'), true);
        await page.setInputFiles('#upload-file', { name: 'picked.bvh', mimeType: 'text/plain', buffer: Buffer.from('HIERARCHY\n') });
        await page.waitForSelector('#token-form:not([hidden])');
        await page.fill('#token-input', 'not-the-token');
        await page.click('#token-form button[type="submit"]');
        await page.waitForFunction(() => /refused: 401/.test(document.getElementById('upload-error').textContent));
        await page.waitForTimeout(300);
        const inside = await messagesInside(page);
        assert.ok(inside.some((m) => m.id === 'upload-error'));
        for (const m of inside) assert.ok(m.inside, `${m.id} is outside the viewport`);
        assert.ok(await page.evaluate(() => document.documentElement.scrollWidth <= innerWidth));
        await page.screenshot({ path: path.join(shots, `layout-${size.name}-upload-refused.png`) });
      } finally {
        await page.close();
      }
      const off = await open(size, 'clip=walk', closed.base);
      try {
        assert.equal(await off.isVisible('#upload-row'), false);
        assert.match(await off.textContent('#upload-hint'), /Uploads are off/);
      } finally {
        await off.close();
      }
    });
  }

  // Pixels that differ by more than threshold in some channel: a mask.
  const diffMask = (a, b, threshold = 24) => {
    const mask = new Uint8Array(a.width * a.height);
    for (let i = 0; i < mask.length; i++) {
      const k = i * 4;
      mask[i] = Math.abs(a.rgba[k] - b.rgba[k]) > threshold || Math.abs(a.rgba[k + 1] - b.rgba[k + 1]) > threshold ||
        Math.abs(a.rgba[k + 2] - b.rgba[k + 2]) > threshold ? 1 : 0;
    }
    return mask;
  };
  const count = (mask) => mask.reduce((n, v) => n + v, 0);
  // Is some pixel of mask within r px of the client point p (canvas rect r0)?
  const near = (mask, width, rect, p, r = 3) => {
    const cx = Math.round(p.x - rect.x), cy = Math.round(p.y - rect.y);
    for (let y = cy - r; y <= cy + r; y++) {
      for (let x = cx - r; x <= cx + r; x++) {
        if (x >= 0 && y >= 0 && x < width && y < mask.length / width && mask[y * width + x]) return true;
      }
    }
    return false;
  };
  const shot = async (page) => decodePng(await page.locator('#view').screenshot());
  // Show frame n (paused) and wait until it is drawn twice.
  const showFrame = async (page, n) => {
    await page.evaluate((frame) => window.bvhd.actions.seekFrame(frame), n);
    await page.waitForFunction((frame) => window.bvhd.state.drawn.frame === frame, n, { timeout: 10000 });
    await settle(page);
  };
  const settle = async (page) => {
    const drawn = await page.evaluate(() => window.bvhd.state.drawn.count);
    await page.evaluate(() => window.bvhd.actions.cameraChanged()); // ask for a draw
    await page.waitForFunction((c) => window.bvhd.state.drawn.count > c, drawn, { timeout: 10000 });
    await page.waitForTimeout(150);
  };
  const setBodyByKey = async (page, on) => {
    if ((await page.evaluate(() => window.bvhd.state.body.enabled)) !== on) await page.keyboard.press('b');
    await page.waitForFunction((o) => window.bvhd.state.body.enabled === o && document.getElementById('body').checked === o, on);
    await settle(page);
  };

  for (const size of SIZES) {
    test(`${size.name}: the Body toggle (always shown, key B) draws a body around the bones that deforms from frame to frame`, async () => {
      const page = await open(size, 'clip=walk');
      try {
        assert.equal(await page.isVisible('#body'), true, 'the Body toggle is part of the page');
        await page.keyboard.press('Space');
        await page.waitForFunction(() => !window.bvhd.state.transport.playing);
        await showFrame(page, 10);
        const off = await shot(page);
        await setBodyByKey(page, true);
        const a = await shot(page);
        const silhouette = diffMask(off, a);
        const area = count(silhouette);
        const rect = await page.evaluate(() => document.getElementById('view').getBoundingClientRect().toJSON());
        assert.ok(area > (size.name === 'desktop' ? 3000 : 800), `the body covers ${area} px`);
        // the same display transform as the bones: the drawn joints lie inside the silhouette
        const joints = await page.evaluate(() => {
          const s = window.bvhd.state;
          return ['Hips', 'Head', 'LeftForeArm', 'RightLeg', 'LeftFoot'].map((name) => {
            const j = s.clip.names.indexOf(name);
            return { name, p: window.bvhd.project(s.drawn.positions[j].map((v, i) => v + s.drawn.offset[i])) };
          });
        });
        for (const { name, p } of joints) assert.ok(near(silhouette, a.width, rect, p), `${name} is outside the body`);
        await page.screenshot({ path: path.join(shots, `layout-${size.name}-body-frame10.png`) });
        // another frame: the limbs bend, the silhouette changes inside itself
        await showFrame(page, 25);
        const b = await shot(page);
        const moved = diffMask(a, b);
        let inside = 0;
        for (let i = 0; i < moved.length; i++) if (moved[i] && silhouette[i]) inside++;
        assert.ok(inside > area * 0.05, `${inside} of the ${area} body pixels changed between frames 10 and 25`);
        await page.screenshot({ path: path.join(shots, `layout-${size.name}-body-frame25.png`) });
        // the rest pose is drawn shifted to where the body stands: the body goes with it
        await page.check('#rest');
        await page.waitForFunction(() => window.bvhd.state.transport.rest && window.bvhd.state.drawn.frame === -1);
        await settle(page);
        const restOn = await shot(page);
        await setBodyByKey(page, false);
        const restOff = await shot(page);
        const restSilhouette = diffMask(restOff, restOn);
        const restJoints = await page.evaluate(() => {
          const s = window.bvhd.state;
          return { offset: s.drawn.offset, points: ['Hips', 'Head', 'LeftHand', 'RightFoot'].map((name) => {
            const j = s.clip.names.indexOf(name);
            return { name, p: window.bvhd.project(s.drawn.positions[j].map((v, i) => v + s.drawn.offset[i])) };
          }) };
        });
        assert.ok(restJoints.offset.some((v) => Math.abs(v) > 1), `rest offset ${restJoints.offset}`);
        // the canvas's place now, not at frame 10 (a header that reflowed in
        // between once moved it 19 px and failed this)
        const restRect = await page.evaluate(() => document.getElementById('view').getBoundingClientRect().toJSON());
        for (const { name, p } of restJoints.points) assert.ok(near(restSilhouette, restOn.width, restRect, p), `rest pose: ${name} is outside the body`);
        await setBodyByKey(page, true);
        await page.screenshot({ path: path.join(shots, `layout-${size.name}-body-rest.png`) });
      } finally {
        await page.close();
      }
    });

    test(`${size.name}: on a Bandai Namco walk the body follows the hips and no shell joins them to the still joint_Root`, async () => {
      const page = await open(size, `clip=${BANDAI}`);
      try {
        await page.keyboard.press('Space');
        await page.waitForFunction(() => !window.bvhd.state.transport.playing);
        await showFrame(page, 40);
        const off = await shot(page);
        await setBodyByKey(page, true);
        const on = await shot(page);
        const silhouette = diffMask(off, on);
        const rect = await page.evaluate(() => document.getElementById('view').getBoundingClientRect().toJSON());
        assert.ok(count(silhouette) > (size.name === 'desktop' ? 3000 : 800), `the body covers ${count(silhouette)} px`);
        const along = await page.evaluate(() => {
          const s = window.bvhd.state;
          const hips = s.drawn.positions[s.clip.names.indexOf('Hips')], root = s.drawn.positions[0];
          return {
            hips: window.bvhd.project(hips),
            points: [0.3, 0.4, 0.5, 0.6, 0.7].map((t) => window.bvhd.project(hips.map((v, i) => v + (root[i] - v) * t))),
          };
        });
        assert.ok(near(silhouette, on.width, rect, along.hips), 'the hips are inside the body');
        let checked = 0;
        for (const p of along.points) {
          if (p.depth < -1 || p.depth > 1 || p.x < rect.x + 4 || p.y < rect.y + 4 || p.x > rect.x + rect.width - 4 || p.y > rect.y + rect.height - 4) continue;
          checked++;
          assert.ok(!near(silhouette, on.width, rect, p, 2), `a shell between Hips and joint_Root at ${JSON.stringify(p)}`);
        }
        console.log(`# ${size.name}: ${checked} points of the joint_Root → Hips segment in view, none covered by the body`);
        await page.screenshot({ path: path.join(shots, `layout-${size.name}-body-bandai.png`) });
      } finally {
        await page.close();
      }
    });
  }

  test('the cost of body update + draw on a 60-bone rig in the page (printed, not asserted); no console errors', async () => {
    const page = await open(SIZES[0], 'clip=walk');
    try {
      const cost = await page.evaluate(async () => {
        const { createBody } = await import('/js/body.js');
        const canvas = document.createElement('canvas');
        canvas.width = 1024; canvas.height = 640;
        const gl = canvas.getContext('webgl2');
        const body = createBody(gl);
        // 61 joints: a spine of 6 and five chains of 11 joints (60 bones)
        const parents = [-1], rest = [0, 100, 0];
        for (let k = 1; k < 6; k++) { parents.push(k - 1); rest.push(0, 100 + k * 10, 0); }
        for (let limb = 0; limb < 5; limb++) {
          const angle = (limb / 5) * Math.PI * 2;
          let parent = 5 - (limb % 3);
          for (let k = 0; k < 11 && parents.length < 61; k++) {
            const p = parents.length;
            parents.push(parent);
            rest.push(rest[parent * 3] + Math.cos(angle) * 6, rest[parent * 3 + 1] - 4, rest[parent * 3 + 2] + Math.sin(angle) * 6);
            parent = p;
          }
        }
        const joints = parents.length;
        body.setSkeleton(Int32Array.from(parents), Float32Array.from(rest), parents.map((_, j) => !parents.includes(j)));
        const positions = Float32Array.from(rest), orientations = new Float32Array(joints * 4);
        const vp = new Float32Array([0.01, 0, 0, 0, 0, 0.016, 0, 0, 0, 0, -0.001, 0, 0, -1.6, 0, 1]);
        const light = [0.45, 0.85, 0.35];
        const pose = (f) => {
          for (let j = 0; j < joints; j++) {
            const a = 0.3 * Math.sin(f * 0.1 + j);
            orientations.set([Math.sin(a / 2), 0, 0, Math.cos(a / 2)], j * 4);
          }
        };
        const rounds = 200;
        gl.viewport(0, 0, canvas.width, canvas.height);
        pose(0); body.update(positions, orientations); body.draw(vp, light); gl.finish(); // warm up
        let t0 = performance.now();
        for (let f = 0; f < rounds; f++) { pose(f); body.update(positions, orientations); }
        const update = (performance.now() - t0) / rounds;
        t0 = performance.now();
        for (let f = 0; f < rounds; f++) {
          pose(f);
          gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
          body.update(positions, orientations);
          body.draw(vp, light);
          if (f % 10 === 9) gl.finish();
        }
        gl.finish();
        const both = (performance.now() - t0) / rounds;
        const error = gl.getError();
        body.dispose();
        return { joints, update, both, error };
      });
      assert.equal(cost.error, 0);
      console.log(`# body cost, ${cost.joints} joints: update ${(cost.update * 1000).toFixed(1)} µs/frame (skin matrices), ` +
        `update + draw + finish ${cost.both.toFixed(2)} ms/frame at 1024×640 (SwiftShader: CPU rasterisation)`);
    } finally {
      await page.close();
    }
    assert.deepEqual(consoleErrors.filter((t) => !/status of 401/.test(t)), []);
  });
});
