// viewer.test.mjs - the browser viewer (web/) against the real daemon,
// driven by playwright-core in Debian's Chromium (WebGL2 on SwiftShader).
//
// One daemon (the sanitized build, BVHD_BIN, default build/san/bvhd) serves
// a temporary clips folder holding a copy of clips/walk.bvh (centimetres)
// and a small clip written here (metres). One page is driven through the
// viewer's features in order; screenshots go to test-results/viewer/ for
// people to look at.
import { after, before, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { copyFileSync, existsSync, mkdirSync, mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { CHROMIUM_ARGS, changedPixels, classifyPixels, decodePng, startDaemon, topColor } from './viewer_support.mjs';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const bin = process.env.BVHD_BIN || path.join(root, 'build', 'san', 'bvhd');
const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';
const shots = path.join(root, 'test-results', 'viewer');
const TOKEN = 'viewer-test-token';

// The colours web/js/ground.js clears to and draws grid lines with (0-255).
const BACKGROUND = [30, 34, 42];
const GRID_LINE = [107, 117, 133];

// A three-bone arm in METRES (1.3 tall) that swings: 40 frames at 30 fps.
function swingClip() {
  const rows = [];
  for (let k = 0; k < 40; k++) {
    const a = (2 * Math.PI * k) / 40;
    rows.push(`0 0 0 0 0 0 ${(35 * Math.sin(a)).toFixed(3)} 0 0 ${(50 * Math.sin(a + 1)).toFixed(3)} 0 0`);
  }
  return `HIERARCHY
ROOT Base
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Upper
  {
    OFFSET 0 0.5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Lower
    {
      OFFSET 0 0.45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0.35 0
      }
    }
  }
}
MOTION
Frames: 40
Frame Time: 0.0333333
${rows.join('\n')}
`;
}

// Line 15 holds a word where a number belongs.
const BROKEN_BVH = `HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  End Site
  {
    OFFSET 0 10 0
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0 0 0 0 0
0 0 zero 0 0 0
`;

const distance = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);

// Chromium logs refused requests as console errors; the upload step causes
// one on purpose (422 for the broken file). The page learns from GET /clips
// whether uploads are on, so it no longer probes with a tokenless PUT (401).
const EXPECTED_CONSOLE = /Failed to load resource: the server responded with a status of (422)/;


const skip = existsSync(chromiumPath) ? false : `no Chromium at ${chromiumPath}`;
if (skip && process.env.CI === 'true') throw new Error(`CI=true but ${skip}`);

describe('browser viewer', { skip, timeout: 120000 }, () => {
  let daemon, browser, page, clipsDir;
  const consoleErrors = [];

  // Screenshot the canvas (saved as NAME.png) and decode it.
  const shoot = async (name) => {
    const buffer = await page.locator('#view').screenshot({ path: path.join(shots, `${name}.png`) });
    return decodePng(buffer);
  };
  // Read the page after its next frame, so the state and what the panel
  // shows of it agree (the panel renders once per animation frame).
  const state = (expression) => page.evaluate(`window.bvhd.rendered().then(${expression})`);
  const waitFor = (predicate, arg, timeout = 10000) => page.waitForFunction(predicate, arg, { timeout, polling: 50 });

  before(async () => {
    assert.ok(existsSync(bin), `no bvhd binary at ${bin} (make build/san/bvhd, or set BVHD_BIN)`);
    mkdirSync(shots, { recursive: true });
    clipsDir = mkdtempSync(path.join(tmpdir(), 'bvhd-viewer-'));
    copyFileSync(path.join(root, 'clips', 'walk.bvh'), path.join(clipsDir, 'walk.bvh'));
    writeFileSync(path.join(clipsDir, 'swing.bvh'), swingClip());
    daemon = await startDaemon(bin, ['--clips', clipsDir, '--web', path.join(root, 'web'), '--port', '0', '--ws-port', '0'],
      { cwd: clipsDir, env: { BVHD_ADMIN_TOKEN: TOKEN } });
    browser = await chromium.launch({
      executablePath: chromiumPath,
      args: CHROMIUM_ARGS,
    });
    page = await browser.newPage({ viewport: { width: 1200, height: 760 } });
    page.on('console', (message) => {
      if (message.type() === 'error') consoleErrors.push(message.text());
    });
    page.on('pageerror', (error) => consoleErrors.push(`page error: ${error.message}`));
  });

  after(async () => {
    if (browser) await browser.close();
    if (daemon) await daemon.stop();
    if (clipsDir) rmSync(clipsDir, { recursive: true, force: true });
  });

  test('loads without console errors, streams walk and draws the skeleton', async () => {
    await page.goto(`${daemon.base}/?debug&clip=walk`);
    await waitFor(() => {
      const s = window.bvhd && window.bvhd.state;
      return s && s.connected && s.clipId === 'walk' && s.drawn.count >= 3;
    });
    const s = await state(() => {
      const st = window.bvhd.state;
      return { connection: st.connection, joints: st.drawn.positions.length, clips: st.clips.map((c) => c.id),
        scale: st.clip.scale, playing: st.transport.playing, status: document.getElementById('status').textContent };
    });
    assert.equal(s.connection.kind, 'stream');
    assert.equal(s.joints, 27);
    assert.deepEqual(s.clips.sort(), ['swing', 'walk']);
    assert.ok(s.playing);
    assert.ok(s.scale.size > 150 && s.scale.size < 200, `walk is about 175 cm tall, measured ${s.scale.size}`);
    assert.match(s.status, /stream connected/);
    assert.match(s.status, /fps drawn/);
    assert.match(s.status, /dropped/);
    await page.mouse.move(1190, 700); // off the canvas: no hover highlight
    const image = await shoot('01-walk-playing');
    assert.deepEqual(topColor(image), BACKGROUND, 'the sky above the horizon is the background colour');
    const pixels = classifyPixels(image, GRID_LINE, BACKGROUND);
    assert.ok(pixels.figure > 1500, `skeleton pixels: ${pixels.figure}`);
    assert.ok(pixels.ground > 5000, `grid and shadow pixels: ${pixels.ground}`);
    assert.deepEqual(consoleErrors, []);
  });

  test('screenshots a second apart differ while playing and match while paused', async () => {
    const first = await shoot('02-playing-a');
    await page.waitForTimeout(1000);
    const second = await shoot('02-playing-b');
    const moving = changedPixels(first, second);
    assert.ok(moving > 300, `pixels changed while playing: ${moving}`);

    await page.keyboard.press('Space');
    await waitFor(() => !window.bvhd.state.transport.playing);
    await page.waitForTimeout(400); // a frame already on its way may still land
    const frame = await state(() => window.bvhd.state.drawn.frame);
    const third = await shoot('02-paused-a');
    await page.waitForTimeout(1000);
    const fourth = await shoot('02-paused-b');
    assert.equal(changedPixels(third, fourth, 0), 0, 'paused: the two screenshots are identical');
    assert.equal(await state(() => window.bvhd.state.drawn.frame), frame);
  });

  test('the speed control makes clip time run faster', async () => {
    // 2× through the slider (logarithmic from 0.1× to 4×)
    await page.evaluate(() => {
      const slider = document.getElementById('speed');
      slider.value = String(Math.log(2 / 0.1) / Math.log(4 / 0.1));
      slider.dispatchEvent(new Event('input', { bubbles: true }));
    });
    assert.equal(await state(() => window.bvhd.state.transport.speed), 2);
    await waitFor(() => document.getElementById('speed-label').textContent === '2.00×');
    await page.keyboard.press('Space');
    await waitFor(() => window.bvhd.state.transport.playing);
    await page.waitForTimeout(300);
    const t0 = await state(() => [window.bvhd.state.transport.t, performance.now()]);
    await page.waitForTimeout(1000);
    const t1 = await state(() => [window.bvhd.state.transport.t, performance.now()]);
    const clipSeconds = (((t1[0] - t0[0]) % 4) + 4) % 4; // walk is 4 s long and loops
    const rate = clipSeconds / ((t1[1] - t0[1]) / 1000);
    assert.ok(rate > 1.6 && rate < 2.4, `clip seconds per second at 2×: ${rate}`);
    await page.evaluate(() => {
      const slider = document.getElementById('speed');
      slider.value = String(Math.log(1 / 0.1) / Math.log(4 / 0.1));
      slider.dispatchEvent(new Event('input', { bubbles: true }));
    });
    await page.keyboard.press('Space');
    await waitFor(() => !window.bvhd.state.transport.playing && window.bvhd.state.transport.speed === 1);
  });

  test('scrubbing and stepping change the frame shown', async () => {
    const before = await state(() => ({ frame: window.bvhd.state.drawn.frame, positions: window.bvhd.state.drawn.positions }));
    const paused = await shoot('03-before-scrub');
    const target = before.frame === 60 ? 90 : 60;
    await page.evaluate((n) => {
      const scrubber = document.getElementById('scrubber');
      scrubber.value = String(n);
      scrubber.dispatchEvent(new Event('input', { bubbles: true }));
    }, target);
    await waitFor((n) => window.bvhd.state.drawn.frame === n, target);
    const after = await state(() => ({ frame: window.bvhd.state.drawn.frame, positions: window.bvhd.state.drawn.positions,
      label: document.getElementById('frame-label').textContent, transport: window.bvhd.state.transport }));
    assert.equal(after.transport.frame, target);
    assert.ok(Math.abs(after.transport.t - target / 30) < 1e-3, `t = ${after.transport.t}`);
    assert.match(after.label, new RegExp(`frame ${target} / 119 · ${(target / 30).toFixed(3)} s`));
    assert.ok(distance(before.positions[5], after.positions[5]) > 1, 'the left toe moved');
    // the drawn frame reaches the page's pixels with the compositor's next
    // frame, which a screenshot can precede (once in a clean-clone run both
    // shots were the old frame while the state already held the new one):
    // shoot again until it shows, for 2 s at most
    let scrubbed = await shoot('03-after-scrub');
    for (let tries = 0; tries < 20 && changedPixels(paused, scrubbed) <= 200; tries++) {
      await page.waitForTimeout(100);
      scrubbed = await shoot('03-after-scrub');
    }
    assert.ok(changedPixels(paused, scrubbed) > 200, 'the picture changed');

    // a click on the track a quarter of the way along
    const box = await page.locator('#scrubber').boundingBox();
    await page.mouse.click(box.x + box.width * 0.25, box.y + box.height / 2);
    await waitFor(() => Math.abs(window.bvhd.state.drawn.frame - 30) <= 6);
    // the arrow keys step one frame
    const now = await state(() => window.bvhd.state.drawn.frame);
    await page.locator('#view').focus();
    await page.keyboard.press('ArrowRight');
    await waitFor((n) => window.bvhd.state.drawn.frame === n, now + 1);
    await page.keyboard.press('ArrowLeft');
    await page.keyboard.press('ArrowLeft');
    await waitFor((n) => window.bvhd.state.drawn.frame === n, now - 1);
    assert.equal(await state(() => window.bvhd.state.transport.playing), false);
  });

  test('hovering a joint names it and clicking selects it', async () => {
    const head = await state(() => {
      const st = window.bvhd.state;
      const index = st.clip.names.indexOf('Head');
      return { index, at: window.bvhd.project(st.drawn.positions[index]) };
    });
    await page.mouse.move(head.at.x, head.at.y);
    await waitFor(() => !document.getElementById('tooltip').hidden);
    assert.equal(await page.textContent('#tooltip'), 'Head');
    await page.mouse.click(head.at.x, head.at.y);
    await waitFor((j) => window.bvhd.state.selection.selected === j, head.index);
    await waitFor(() => document.getElementById('selection').textContent.startsWith('Head (#15) at '));
    await page.mouse.move(1190, 700);
    await waitFor(() => window.bvhd.state.selection.hover === -1);
  });

  test('switching clips plays the other clip at its own scale', async () => {
    await page.selectOption('#clip-select', 'swing');
    await waitFor(() => {
      const s = window.bvhd.state;
      return s.clipId === 'swing' && s.drawn.clip === 'swing' && s.drawn.positions.length === 4;
    });
    const s = await state(() => ({ scale: window.bvhd.state.clip.scale, names: window.bvhd.state.clip.names }));
    assert.deepEqual(s.names, ['Base', 'Upper', 'Lower', 'Lower_end']);
    assert.ok(Math.abs(s.scale.size - 1.3) < 0.05, `swing is 1.3 m tall, measured ${s.scale.size}`);
    assert.ok(s.scale.gridSpacing < 1, `grid spacing follows the clip: ${s.scale.gridSpacing}`);
    await page.mouse.move(1190, 700);
    await page.waitForTimeout(200);
    const image = await shoot('04-swing');
    const pixels = classifyPixels(image, GRID_LINE, BACKGROUND);
    assert.ok(pixels.figure > 600, `skeleton pixels of the metre clip: ${pixels.figure}`);

    await page.selectOption('#clip-select', 'walk');
    await waitFor(() => window.bvhd.state.clipId === 'walk' && window.bvhd.state.drawn.clip === 'walk');
  });

  test('the rest pose toggle shows the T-pose standing on the ground', async () => {
    await page.check('#rest');
    await waitFor(() => window.bvhd.state.drawn.frame === -1 && window.bvhd.state.transport.rest);
    const s = await state(() => {
      const st = window.bvhd.state;
      return { positions: st.drawn.positions, offset: st.drawn.offset, names: st.clip.names, label: document.getElementById('frame-label').textContent };
    });
    const rest = await (await fetch(`${daemon.base}/clips/walk/rest`)).json();
    assert.deepEqual(s.positions, rest.positions, 'the drawn pose is GET /clips/walk/rest');
    const lowest = Math.min(...s.positions.map((p) => p[1] + s.offset[1]));
    assert.ok(Math.abs(lowest) < 1e-6, `the rest pose stands on y = 0 (lowest ${lowest})`);
    const hand = s.positions[s.names.indexOf('LeftHand_end')], arm = s.positions[s.names.indexOf('LeftArm')];
    assert.ok(Math.abs(hand[1] - arm[1]) < 1e-6, 'T-pose: the arm is horizontal');
    assert.equal(s.label, 'rest pose');
    await page.mouse.move(1190, 700);
    await shoot('05-rest-pose');
    await page.uncheck('#rest');
    await waitFor(() => window.bvhd.state.drawn.frame >= 0 && !window.bvhd.state.transport.rest);
  });

  test('dragging the IK handle pulls the end joint to it', async () => {
    if (await state(() => window.bvhd.state.transport.playing)) await page.keyboard.press('Space');
    await waitFor(() => !window.bvhd.state.transport.playing);
    await page.check('#ik-enabled');
    await waitFor(() => window.bvhd.state.ik.target && window.bvhd.handle());
    const start = await state(() => {
      const s = window.bvhd.state;
      const rect = document.getElementById('view').getBoundingClientRect();
      return { ik: s.ik, viewProjection: s.view.viewProjection, rect: { x: rect.left, y: rect.top, w: rect.width, h: rect.height },
        handle: window.bvhd.handle(), projected: window.bvhd.project(window.bvhd.handle().center) };
    });
    assert.equal(start.ik.start, 'LeftArm');
    assert.equal(start.ik.end, 'LeftHand_end');
    // the handle's screen position from the exposed view-projection matrix
    const m = start.viewProjection, [x, y, z] = start.handle.center;
    const w = m[3] * x + m[7] * y + m[11] * z + m[15];
    const screen = {
      x: start.rect.x + (((m[0] * x + m[4] * y + m[8] * z + m[12]) / w + 1) / 2) * start.rect.w,
      y: start.rect.y + ((1 - (m[1] * x + m[5] * y + m[9] * z + m[13]) / w) / 2) * start.rect.h,
    };
    assert.ok(Math.abs(screen.x - start.projected.x) < 1 && Math.abs(screen.y - start.projected.y) < 1);

    const began = Date.now();
    await page.mouse.move(screen.x, screen.y);
    await page.mouse.down();
    for (let i = 1; i <= 12; i++) {
      await page.mouse.move(screen.x + i * 6, screen.y - i * 5);
      await page.waitForTimeout(25);
    }
    await page.mouse.up();
    const seconds = (Date.now() - began) / 1000;
    const moved = await state(() => window.bvhd.state.ik.target);
    const reach = distance(start.ik.endPosition, moved);
    assert.ok(reach > 10, `the target moved ${reach} units`);
    await waitFor((t) => {
      const ik = window.bvhd.state.ik;
      return !ik.dragging && ik.distance !== null && ik.distance < 1 && ik.trace.length > 0 &&
        ik.target[0] === t[0] && ik.target[1] === t[1] && ik.target[2] === t[2];
    }, moved);
    const end = await state(() => ({ ik: window.bvhd.state.ik, drawn: window.bvhd.state.drawn.positions,
      readout: ['ik-reached', 'ik-error', 'ik-iterations'].map((id) => document.getElementById(id).textContent) }));
    const after = distance(end.ik.endPosition, end.ik.target);
    assert.ok(after < reach / 10, `end joint → target: ${reach} before, ${after} after`);
    assert.deepEqual(end.ik.endPosition, end.drawn[21], 'the end joint is LeftHand_end of the drawn pose');
    assert.equal(end.ik.reached, true);
    assert.ok(end.ik.iterations >= 1);
    assert.equal(end.readout[0], 'yes');
    assert.notEqual(end.readout[1], '–');
    assert.ok(end.ik.messagesSent >= 2, 'the pose followed through stream ik messages');
    assert.ok(end.ik.messagesSent <= seconds * 31 + 3, `${end.ik.messagesSent} ik messages in ${seconds} s: throttled`);
    await page.mouse.move(1190, 700);
    const image = await shoot('06-ik');
    assert.ok(classifyPixels(image, GRID_LINE, BACKGROUND).figure > 1500);
  });

  test('the iterations field sets the live solve\'s budget', async () => {
    const setIterations = async (value) => {
      await page.fill('#ik-max-iterations', value);
      await page.press('#ik-max-iterations', 'Enter');
      await page.mouse.click(1190, 700); // blur: the field shows the state again
    };
    await setIterations('1');
    // the stream's solve (readout) and POST /ik's (trace) both stop after one
    await waitFor(() => {
      const ik = window.bvhd.state.ik;
      return ik.maxIterations === 1 && ik.iterations === 1 && ik.trace.length === 1;
    });
    const one = await state(() => ({ ik: window.bvhd.state.ik,
      readout: document.getElementById('ik-iterations').textContent }));
    assert.equal(one.readout, '1');
    assert.equal(one.ik.reached, false, 'one CCD sweep does not reach the dragged target');
    assert.ok(one.ik.distance > one.ik.tolerance, `end → target ${one.ik.distance} after one iteration`);
    // out of range: refused, the field shows the budget in force
    await setIterations('0');
    assert.equal(await state(() => window.bvhd.state.ik.maxIterations), 1);
    await waitFor(() => document.getElementById('ik-max-iterations').value === '1');
    await setIterations('20');
    await waitFor(() => {
      const ik = window.bvhd.state.ik;
      return ik.maxIterations === 20 && ik.reached === true && ik.trace.length > 1 && ik.distance < ik.tolerance;
    });
  });

  // The wrist's bend: the angle (degrees) between the forearm
  // (LeftForeArm -> LeftHand) and the hand (LeftHand -> LeftHand_end).
  const wristBend = (positions, names) => {
    const [e, w, h] = ['LeftForeArm', 'LeftHand', 'LeftHand_end'].map((n) => positions[names.indexOf(n)]);
    const a = [w[0] - e[0], w[1] - e[1], w[2] - e[2]], b = [h[0] - w[0], h[1] - w[1], h[2] - w[2]];
    const cos = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (Math.hypot(...a) * Math.hypot(...b));
    return (Math.acos(Math.max(-1, Math.min(1, cos))) * 180) / Math.PI;
  };

  test('an arm drag toward the shoulder does not fold the hand back (human limits)', async () => {
    // drag the handle most of the way to the shoulder's screen position: a
    // target near the shoulder, which CCD without limits reaches by folding
    // the wrist
    const setup = await state(() => {
      const s = window.bvhd.state;
      const names = s.clip.names;
      return { shoulder: window.bvhd.project(s.drawn.positions[names.indexOf('LeftArm')]),
        handle: window.bvhd.project(window.bvhd.handle().center) };
    });
    const to = { x: setup.handle.x + 0.55 * (setup.shoulder.x - setup.handle.x),
      y: setup.handle.y + 0.55 * (setup.shoulder.y - setup.handle.y) + 15 };
    await page.mouse.move(setup.handle.x, setup.handle.y);
    await page.mouse.down();
    for (let i = 1; i <= 10; i++) {
      await page.mouse.move(setup.handle.x + (i / 10) * (to.x - setup.handle.x), setup.handle.y + (i / 10) * (to.y - setup.handle.y));
      await page.waitForTimeout(25);
    }
    await page.mouse.up();
    const target = await state(() => window.bvhd.state.ik.target);
    await waitFor((t) => {
      const ik = window.bvhd.state.ik;
      return !ik.dragging && ik.distance !== null && ik.distance < ik.tolerance && ik.trace.length > 0 &&
        ik.target[0] === t[0] && ik.target[1] === t[1] && ik.target[2] === t[2];
    }, target).catch(async (error) => {
      throw new Error(`${error.message}: ${JSON.stringify(await state(() => [window.bvhd.state.transport, window.bvhd.state.ik.target]))}`);
    });
    const shown = await state(() => ({ positions: window.bvhd.state.drawn.positions, names: window.bvhd.state.clip.names,
      transport: window.bvhd.state.transport, ik: window.bvhd.state.ik }));
    const bend = wristBend(shown.positions, shown.names);
    // human ranges: flexion 80, extension 70, deviation 35 at most
    assert.ok(bend <= 86, `the drawn wrist bends ${bend.toFixed(1)} degrees`);
    // the same goal through POST /ik: by default (human) the same bend; with
    // "limits": "none" the hand folds back (what the page used to show)
    const solve = async (extra) => {
      const r = await fetch(`${daemon.base}/ik`, { method: 'POST', headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ clip: 'walk', t: shown.transport.t, loop: shown.transport.loop, start: 'LeftArm',
          end: 'LeftHand_end', target, solver: shown.ik.solver, iterations: shown.ik.maxIterations, ...extra }) });
      assert.equal(r.status, 200);
      return r.json();
    };
    const human = await solve({});
    assert.equal(human.limits, 'human');
    assert.equal(human.reached, true);
    assert.ok(Math.abs(wristBend(human.frame.positions, shown.names) - bend) < 1, 'the page shows the human solve');
    const none = await solve({ limits: 'none' });
    const folded = wristBend(none.frame.positions, shown.names);
    assert.ok(folded > 90, `without limits the wrist bends ${folded.toFixed(1)} degrees`);
    console.log(`# wrist bend: human ${bend.toFixed(1)} deg (drawn), none ${folded.toFixed(1)} deg; target ${target.map((v) => v.toFixed(2))}`);
    await page.mouse.move(1190, 700);
    const buffer = await page.locator('#view').screenshot({ path: path.join(clipsDir, '07-ik-human-wrist.png') });
    writeFileSync(path.join(shots, '07-ik-human-wrist.png'), buffer);
    assert.ok(classifyPixels(decodePng(buffer), GRID_LINE, BACKGROUND).figure > 1500);
  });

  test('the comparison button fills a table of 12 runs', async () => {
    await page.click('#ik-compare');
    await waitFor(() => document.querySelectorAll('#ik-table tbody tr').length === 12 &&
      !window.bvhd.state.ik.comparison.running);
    const rows = await page.$$eval('#ik-table tbody tr', (trs) => trs.map((tr) => [...tr.cells].map((td) => td.textContent)));
    assert.equal(rows.length, 12);
    for (const row of rows) assert.equal(row.length, 6);
    assert.deepEqual([...new Set(rows.map((r) => r[0]))], ['ccd', 'fabrik', 'dls']);
    assert.deepEqual([...new Set(rows.map((r) => r[1]))], ['5', '10', '20', '50']);
    for (const row of rows) {
      assert.ok(Number(row[2]) >= 0 && Number(row[2]) <= Number(row[1]), `iterations used ${row[2]} of ${row[1]}`);
      assert.ok(Number(row[3]) >= 0, `final error ${row[3]}`);
      assert.match(row[4], /^(yes|no)$/);
      assert.ok(Number(row[5]) > 0, `µs ${row[5]}`);
    }
    await page.screenshot({ path: path.join(shots, '07-compare.png') });
  });

  test('dropping a broken .bvh shows the server\'s error; a good one becomes a clip', async () => {
    // what the server says about this file
    const direct = await fetch(`${daemon.base}/clips/broken_clip`, {
      method: 'PUT', headers: { Authorization: `Bearer ${TOKEN}` }, body: BROKEN_BVH,
    });
    assert.equal(direct.status, 422);
    const expected = (await direct.json()).error.message;
    assert.match(expected, /^line 15: /);

    const drop = (name, text) => page.evaluate(([fileName, content]) => {
      const transfer = new DataTransfer();
      transfer.items.add(new File([content], fileName, { type: 'text/plain' }));
      for (const type of ['dragenter', 'dragover', 'drop']) {
        document.body.dispatchEvent(new DragEvent(type, { bubbles: true, cancelable: true, dataTransfer: transfer }));
      }
    }, [name, text]);

    await drop('broken clip.bvh', BROKEN_BVH);
    await page.waitForSelector('#token-form:not([hidden])');
    await page.fill('#token-input', TOKEN);
    await page.click('#token-form button[type="submit"]');
    await page.waitForFunction((text) => document.getElementById('upload-error').textContent.includes(text), expected);
    const shown = await page.textContent('#upload-error');
    assert.match(shown, /422/);
    assert.ok((await state(() => window.bvhd.state.upload.error)).includes(expected));
    await page.screenshot({ path: path.join(shots, '08-upload-error.png') });

    // the token is kept: the next drop goes straight up
    await drop('dropped.bvh', swingClip());
    await waitFor(() => window.bvhd.state.clipId === 'dropped' && window.bvhd.state.drawn.clip === 'dropped');
    assert.equal(await page.isHidden('#token-form'), true);
    assert.equal(await state(() => window.bvhd.state.upload.error), '');
    assert.ok((await state(() => window.bvhd.state.clips.map((c) => c.id))).includes('dropped'));
    const errors = consoleErrors.filter((text) => !EXPECTED_CONSOLE.test(text));
    assert.deepEqual(errors, []);
  });

  test('the drawing buffer follows resizes and the device pixel ratio', async () => {
    await page.setViewportSize({ width: 1000, height: 700 });
    await waitFor(() => {
      const c = document.getElementById('view');
      return c.width === c.clientWidth && c.height === c.clientHeight && c.clientWidth < 700;
    });
    const hidpi = await browser.newPage({ viewport: { width: 900, height: 600 }, deviceScaleFactor: 2 });
    try {
      await hidpi.goto(`${daemon.base}/?debug&clip=swing`);
      await hidpi.waitForFunction(() => window.bvhd && window.bvhd.state.drawn.count > 0, null, { timeout: 10000 });
      // the buffer follows the CSS size at the next frame: the layout may
      // still change as the panel fills in, so wait for them to agree
      await hidpi.waitForFunction(() => {
        const c = document.getElementById('view');
        return c.width === c.clientWidth * 2 && c.height === c.clientHeight * 2;
      }, null, { timeout: 5000 }).catch(() => {});
      const size = await hidpi.evaluate(() => {
        const c = document.getElementById('view');
        return { width: c.width, height: c.height, cssWidth: c.clientWidth, cssHeight: c.clientHeight,
          ratio: devicePixelRatio, antialias: c.getContext('webgl2').getContextAttributes().antialias };
      });
      assert.equal(size.ratio, 2);
      assert.equal(size.width, size.cssWidth * 2);
      assert.equal(size.height, size.cssHeight * 2);
      assert.equal(size.antialias, true);
      await hidpi.locator('#view').screenshot({ path: path.join(shots, '09-hidpi.png') });
    } finally {
      await hidpi.close();
    }
  });

  test('without the stream it plays over HTTP', async () => {
    const fallback = await browser.newPage({ viewport: { width: 900, height: 600 } });
    try {
      await fallback.goto(`${daemon.base}/?debug&clip=walk&transport=http`);
      await fallback.waitForFunction(() => window.bvhd && window.bvhd.state.connection.kind === 'http' &&
        window.bvhd.state.drawn.count > 2, null, { timeout: 10000 });
      const first = await fallback.evaluate(() => window.bvhd.state.drawn.frame);
      await fallback.waitForFunction((f) => window.bvhd.state.drawn.frame !== f, first, { timeout: 5000 });
      const s = await fallback.evaluate(() => ({ connected: window.bvhd.state.connected,
        status: document.getElementById('status-connection').textContent }));
      assert.equal(s.connected, false);
      assert.equal(s.status, 'HTTP fallback');
    } finally {
      await fallback.close();
    }
  });
});
