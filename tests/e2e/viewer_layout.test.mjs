// viewer_layout.test.mjs - the viewer at a desktop size (1400×900) and a
// phone size (390×844), on real rigs of the shared corpus (BVHD_SHARED_BVH):
// no horizontal scroll with the corpus's longest clip name, the canvas's
// size, messages inside the viewport, a Bandai Namco clip (a reference root
// at the origin, the hips walking) kept in frame by the follow camera, a
// dragged hand that walks with the body, the comparison table's labels, the
// upload button and its refusal, the Body toggle. Screenshots go to
// test-results/viewer/ (layout-*.png).
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { copyFileSync, existsSync, mkdirSync, mkdtempSync, readdirSync, rmSync, symlinkSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { CHROMIUM_ARGS, missingBodyModule, startDaemon } from './viewer_support.mjs';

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

describe('the viewer at 1400×900 and 390×844 on real rigs', { skip, timeout: 240000 }, () => {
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
      if (message.type() === 'error' && !missingBodyModule(message, path.join(root, 'web'))) {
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
        const m = await page.evaluate(() => ({
          scrollWidth: document.documentElement.scrollWidth, innerWidth, innerHeight,
          canvas: [document.getElementById('view').clientWidth, document.getElementById('view').clientHeight],
          clip: window.bvhd.state.clipId, info: document.getElementById('clip-info').textContent,
          height: window.bvhd.state.clip.height,
        }));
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

  test('desktop: a dragged hand walks with the body for two seconds; the comparison table says what it ran', async () => {
    const page = await open(SIZES[0], 'clip=walk');
    try {
      await page.keyboard.press('Space');
      await page.waitForFunction(() => !window.bvhd.state.transport.playing);
      await page.check('#ik-enabled');
      await page.waitForFunction(() => window.bvhd.handle() && window.bvhd.state.ik.target);
      const handle = await page.evaluate(() => window.bvhd.project(window.bvhd.handle().center));
      await page.mouse.move(handle.x, handle.y);
      await page.mouse.down();
      for (let i = 1; i <= 8; i++) {
        await page.mouse.move(handle.x + i * 4, handle.y - i * 4);
        await page.waitForTimeout(25);
      }
      await page.mouse.up();
      await page.waitForFunction(() => {
        const ik = window.bvhd.state.ik;
        return !ik.dragging && ik.reached === true && ik.distance < ik.tolerance && ik.trace.length > 0;
      }, null, { timeout: 10000 });
      // a budget that lets CCD converge on every frame of the walk
      await page.fill('#ik-max-iterations', '200');
      await page.press('#ik-max-iterations', 'Enter');
      await page.waitForFunction(() => window.bvhd.state.ik.maxIterations === 200);
      const sentBefore = await page.evaluate(() => window.bvhd.state.ik.requestsSent);
      await page.click('#play');
      await page.waitForFunction(() => window.bvhd.state.transport.playing);
      await page.waitForTimeout(300);
      const began = Date.now();
      const seen = [];
      while (Date.now() - began < 2000) {
        seen.push(await page.evaluate(() => {
          const s = window.bvhd.state;
          return { d: s.ik.distance, error: s.ik.error, tol: s.ik.tolerance, z: s.drawn.positions[0][2], frame: s.drawn.frame };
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

  test('the Body toggle shows only with web/js/body.js; no console errors', async () => {
    const page = await open(SIZES[0], 'clip=walk');
    try {
      await page.waitForTimeout(500);
      const available = await page.evaluate(() => window.bvhd.state.body.available);
      const present = existsSync(path.join(root, 'web', 'js', 'body.js'));
      assert.equal(await page.isVisible('#body-row'), available);
      if (!present) assert.equal(available, false, 'no body.js: no toggle');
      else console.log(`# body.js present: toggle ${available ? 'shown' : 'hidden (no real mesh)'}`);
    } finally {
      await page.close();
    }
    assert.deepEqual(consoleErrors.filter((t) => !/status of 401/.test(t)), []);
  });
});
