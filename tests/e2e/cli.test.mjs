// cli.test.mjs - the bvhd command line against real files.
import { after, test } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { chmodSync, copyFileSync, mkdirSync, readFileSync, realpathSync, writeFileSync } from 'node:fs';
import path from 'node:path';
import { bvhdBin, neededLibraries, runBvhd, runJson, sharedCorpus, tempDir, tinyBvh, projectRoot } from './helpers.mjs';
import { runServeExpectingFailure, startServer, stopAll } from './server.mjs';

const corpus = sharedCorpus();
const shared = (name) => path.join(corpus.dir, name);

// Three frames: a turn about Z, then also about X.
const tinyText = tinyBvh([
  [0, 10, 0, 0, 0, 0, 0, 0, 0],
  [1, 10, 0, 90, 0, 0, 0, 0, 0],
  [2, 10, 0, 90, 0, 0, 90, 0, 0],
]);

function tinyFile() {
  const dir = tempDir();
  const file = path.join(dir, 'tiny.bvh');
  writeFileSync(file, tinyText);
  return file;
}

const close = (a, b, eps = 1e-6) => assert.ok(Math.abs(a - b) <= eps, `${a} != ${b}`);

test('info describes the skeleton and timing', () => {
  const info = runJson(['info', tinyFile()]);
  assert.equal(info.name, 'tiny');
  assert.equal(info.frames, 3);
  close(info.frame_time, 0.5);
  close(info.fps, 2);
  close(info.duration, 1.5);
  close(info.height, 8); // rest pose spans y = 10 .. 18
  assert.deepEqual(info.joints.map((j) => j.name), ['Hips', 'Spine', 'Spine_end']);
  assert.deepEqual(info.joints.map((j) => j.parent), [-1, 0, 1]);
  assert.deepEqual(info.joints.map((j) => j.end_site), [false, false, true]);
  assert.deepEqual(info.joints[1].channels, ['Zrotation', 'Xrotation', 'Yrotation']);
  assert.deepEqual(info.joints[0].offset, [0, 10, 0]);
  assert.deepEqual(info.warnings, []);
});

test('fk computes positions: 90 degrees about Z turns +Y into -X', () => {
  const doc = runJson(['fk', tinyFile(), '--frame', '1']);
  assert.deepEqual(doc.joints, ['Hips', 'Spine', 'Spine_end']);
  assert.deepEqual(doc.parents, [-1, 0, 1]);
  assert.equal(doc.frames.length, 1);
  const f = doc.frames[0];
  assert.equal(f.frame, 1);
  close(f.time, 0.5);
  // root at its position channels (1,10,0): they replace the OFFSET
  [1, 10, 0].forEach((v, i) => close(f.positions[0][i], v));
  [-4, 10, 0].forEach((v, i) => close(f.positions[1][i], v));
  [-7, 10, 0].forEach((v, i) => close(f.positions[2][i], v));
  const s = Math.SQRT1_2;
  [0, 0, s, s].forEach((v, i) => close(f.orientations[0][i], v));
});

test('fk --rest, --frames A:B:S, --time with and without --loop', () => {
  const file = tinyFile();
  const rest = runJson(['fk', file, '--rest']).frames[0];
  assert.equal(rest.frame, -1);
  [0, 18, 0].forEach((v, i) => close(rest.positions[2][i], v));
  const all = runJson(['fk', file]).frames;
  assert.deepEqual(all.map((f) => f.frame), [0, 1, 2]);
  const range = runJson(['fk', file, '--frames', '0:3:2']).frames;
  assert.deepEqual(range.map((f) => f.frame), [0, 2]);
  assert.deepEqual(range[1].positions, all[2].positions);
  // halfway between frames 0 and 1: 45 degrees, root x halfway
  const half = runJson(['fk', file, '--time', '0.25']).frames[0];
  close(half.positions[0][0], 0.5);
  close(half.positions[1][0], 0.5 - 5 * Math.SQRT1_2);
  close(half.positions[1][1], 10 + 5 * Math.SQRT1_2);
  // clamped past the end, wrapped with --loop
  const clamped = runJson(['fk', file, '--time', '100']).frames[0];
  assert.deepEqual(clamped.positions, all[2].positions);
  const wrapped = runJson(['fk', file, '--time', '2', '--loop']).frames[0];
  assert.equal(wrapped.frame, 1); // 2 s mod 1.5 s = 0.5 s = frame 1
  for (let j = 0; j < 3; j++) for (let a = 0; a < 3; a++) close(wrapped.positions[j][a], all[1].positions[j][a]);
});

test('fk --format f32 writes little-endian float32 frames x joints x 3', () => {
  const file = tinyFile();
  const raw = runBvhd(['fk', file, '--format', 'f32']);
  assert.equal(raw.status, 0);
  assert.equal(raw.stdout.length, 3 * 3 * 3 * 4);
  const all = runJson(['fk', file]).frames;
  for (let f = 0; f < 3; f++)
    for (let j = 0; j < 3; j++)
      for (let a = 0; a < 3; a++)
        close(raw.stdout.readFloatLE(((f * 3 + j) * 3 + a) * 4), all[f].positions[j][a], 1e-5);
});

test('convert re-exports a clip that reads back the same', { skip: corpus.skip }, () => {
  const out = path.join(tempDir(), 'samba.bvh');
  const source = shared('alinen_bvhpython_samba_dancing.bvh');
  const summary = runJson(['convert', source, out]);
  assert.equal(summary.frames, 717);
  const a = runJson(['info', source]);
  const b = runJson(['info', out]);
  assert.deepEqual(b.joints, a.joints);
  assert.equal(b.frames, a.frames);
  const fa = runJson(['fk', source, '--frames', '0:717:50']).frames;
  const fb = runJson(['fk', out, '--frames', '0:717:50']).frames;
  assert.deepEqual(fb, fa);
});

test('every shared clip loads through the CLI', { skip: corpus.skip }, () => {
  const manifest = readFileSync(path.join(corpus.dir, 'MANIFEST.md'), 'utf8');
  const names = [...manifest.matchAll(/^\| ([\w.-]+\.bvh) \|/gm)].map((m) => m[1]);
  assert.ok(names.length >= 20, 'manifest lists the corpus');
  for (const name of names) {
    const info = runJson(['info', shared(name)]);
    assert.ok(info.frames >= 1 && info.joints.length >= 2, name);
  }
});

test('a malformed file is refused with file:line: message and exit status 2', () => {
  const dir = tempDir();
  const file = path.join(dir, 'bad.bvh');
  writeFileSync(file, tinyText.replace('Xrotation Yrotation\n  JOINT', 'Xrotation Wrotation\n  JOINT'));
  const r = runBvhd(['info', file]);
  assert.equal(r.status, 2);
  assert.equal(r.stdout.length, 0);
  assert.match(r.stderr, new RegExp(`^${file.replace(/[.*+?^${}()|[\]\\]/g, '\\$&')}:5: .*Wrotation`));
  const missing = runBvhd(['info', path.join(dir, 'nope.bvh')]);
  assert.equal(missing.status, 2);
  assert.match(missing.stderr, /nope\.bvh: No such file/);
});

test('bad flags are usage errors; --help describes every flag', () => {
  const file = tinyFile();
  for (const args of [['fk', file, '--frame', 'x'], ['fk', file, '--frame', '3'], ['fk', file, '--bogus'],
    ['fk', file, '--frames', '2:1'], ['fk', file, '--rest', '--frame', '1'], ['info'], ['nosuch']]) {
    const r = runBvhd(args);
    assert.equal(r.status, 2, args.join(' '));
    assert.ok(r.stderr.length > 0);
  }
  const top = runBvhd(['--help']);
  assert.equal(top.status, 0);
  for (const sub of ['info', 'fk', 'convert', 'keyframes']) assert.match(top.stdout.toString(), new RegExp(sub));
  const fkHelp = runBvhd(['fk', '--help']).stdout.toString();
  for (const flag of ['--rest', '--frame ', '--frames', '--time', '--loop', '--format']) assert.ok(fkHelp.includes(flag), flag);
  for (const sub of ['info', 'convert', 'keyframes']) {
    const r = runBvhd([sub, '--help']);
    assert.equal(r.status, 0, sub);
    assert.match(r.stdout.toString(), /usage: bvhd/);
  }
});

// ---- --version ----------------------------------------------------------------

test('--version prints the version from src/api/version.h and exits 0; --help lists it', () => {
  const header = readFileSync(path.join(projectRoot, 'src', 'api', 'version.h'), 'utf8');
  const version = header.match(/#define BVHD_VERSION "([^"]+)"/)[1];
  const result = runBvhd(['--version']);
  assert.equal(result.status, 0, result.stderr);
  assert.equal(result.stdout.toString(), `bvhd ${version}\n`);
  assert.equal(result.stderr, '');
  const help = runBvhd(['--help']);
  assert.equal(help.status, 0);
  assert.match(help.stdout.toString(), /^ {2}--version +print 'bvhd VERSION' and exit$/m);
});

// ---- did you mean: unknown joint names ------------------------------------------

// An arm whose names a user may miscase or misspell: Shoulder, LeftArm,
// LeftHand and its End Site LeftHand_end.
const armText = `HIERARCHY
ROOT Shoulder
{
  OFFSET 0 10 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT LeftArm
  {
    OFFSET 0 5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftHand
    {
      OFFSET 0 4 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 1 0
      }
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.5
0 0 0 0 0 0 0 0 0
`;

test('ik: an unknown start or end joint names the closest joint', () => {
  const dir = tempDir();
  const file = path.join(dir, 'arm.bvh');
  writeFileSync(file, armText);
  const cases = [
    [['--start', 'Shoulder', '--end', 'lefthand_end'], "unknown end joint 'lefthand_end'; did you mean 'LeftHand_end'?"],
    [['--start', 'left_arm', '--end', 'LeftHand'], "unknown start joint 'left_arm'; did you mean 'LeftArm'?"],
    [['--start', 'Shoulder', '--end', 'LeftHnad'], "unknown end joint 'LeftHnad'; did you mean 'LeftHand'?"],
    [['--start', 'Pelvis', '--end', 'LeftHand'], "unknown start joint 'Pelvis'"],
  ];
  for (const [args, message] of cases) {
    const result = runBvhd(['ik', file, '--rest', ...args, '--target', '1,2,3']);
    assert.equal(result.status, 2, result.stderr);
    assert.equal(result.stderr, `${file}: ${message}\n`);
  }
  const compare = runBvhd(['ik-compare', file, '--rest', '--chain', 'shoulder:LeftHand_End', '--target', '1,2,3']);
  assert.equal(compare.status, 2, compare.stderr);
  assert.equal(compare.stderr, `${file}: --chain 'shoulder:LeftHand_End' does not name two joints as ` +
    "START:END; did you mean 'Shoulder:LeftHand_end'?\n");
});

test('keyframes: keys of an unknown joint name the closest joint', () => {
  const dir = tempDir();
  const spec = {
    fps: 10, duration: 1,
    joints: [
      { name: 'Hips', parent: null, offset: [0, 10, 0], channels: ['Xposition', 'Yposition', 'Zposition'] },
      { name: 'LeftLeg', parent: 'Hips', offset: [0, -5, 0], channels: ['Xrotation'] },
    ],
    keys: { 'left leg': [{ t: 0, rotation: [10] }] },
  };
  const file = path.join(dir, 'spec.json');
  writeFileSync(file, JSON.stringify(spec));
  const result = runBvhd(['keyframes', file, path.join(dir, 'out.bvh')]);
  assert.equal(result.status, 2, result.stderr);
  assert.equal(result.stderr, `${file}: $.keys["left leg"]: no joint named "left leg" in $.joints; did you mean "LeftLeg"?\n`);
});

// ---- config file errors: FILE:LINE:COLUMN: message, exit 2 ----------------------

after(stopAll);

test('serve: every config file error names the file, line and column of the key or value', async () => {
  const root = tempDir('bvhd-cli-config-');
  mkdirSync(path.join(root, 'clips'));
  const cases = [
    // unknown keys point at the key, with the closest key when one is close
    ['{"port": 0, "prot": 1}', "1:13: unknown config key 'prot'; did you mean 'port'?"],
    ['{\n  "port": 0,\n  "ws_prot": 0\n}\n', "3:3: unknown config key 'ws_prot'; did you mean 'ws_port'?"],
    ['{"Threads": 2}', "1:2: unknown config key 'Threads'; did you mean 'threads'?"],
    ['{"port": 0, "no_such_key": 1}', "1:13: unknown config key 'no_such_key'"],
    // a key spelt with escapes is found by what it decodes to
    ['{"_c": "x", "p\\u006frt": 99999}', "1:26: config key 'port': 99999 is outside 0 .. 65535"],
    // wrong types and ranges point at the value, not at a same-named key nested elsewhere
    ['{\n  "_doc": {"threads": "x"},\n  "threads": 1.5\n}', "3:14: config key 'threads' must be an integer"],
    ['{"access_log": "yes"}', "1:16: config key 'access_log' must be true or false"],
    ['{"clips_dir": "\u00e9t\u00e9", "json_precision": 40}', "1:40: config key 'json_precision': 40 is outside 3 .. 17"],
    ['{"cors_origins": ["http://a.test",\n   7]}', "2:4: config key 'cors_origins'[1] must be a string of under 256 bytes"],
    // public_stream_url: empty, a path on the page's origin, or a ws(s) URL
    ['{"public_stream_url": "stream"}', "1:23: config key 'public_stream_url' must be empty, a path starting with '/' or a ws:// or wss:// URL"],
    ['{"public_stream_url": "//cdn.test/stream"}', "1:23: config key 'public_stream_url' must be empty, a path starting with '/' or a ws:// or wss:// URL"],
    ['{"public_stream_url": "https://a.test/stream"}', "1:23: config key 'public_stream_url' must be empty, a path starting with '/' or a ws:// or wss:// URL"],
    // syntax errors: jansson's line and column
    ['{"port": 0,\n "bind": }\n', "2:10: unexpected token near '}'"],
    ['{"port": 0, "port": 1}', "1:18: duplicate object key near '\"port\"'"],
    ['\n\n  [1, 2]', '3:3: the config must be a JSON object'],
  ];
  for (const [text, message] of cases) {
    const file = path.join(root, 'bad.json');
    writeFileSync(file, text);
    const result = await runServeExpectingFailure({
      args: ['--config', file, '--clips', 'clips', '--port', '0', '--ws-port', '0'], cwd: root,
    });
    assert.equal(result.code, 2, `${text}: ${result.stderr}`);
    assert.equal(result.stderr, `${file}:${message}\n`, text);
  }
  // a file that cannot be read has no line: FILE: reason
  const missing = path.join(root, 'missing.json');
  const result = await runServeExpectingFailure({
    args: ['--config', missing, '--clips', 'clips', '--port', '0', '--ws-port', '0'], cwd: root,
  });
  assert.equal(result.code, 2, result.stderr);
  assert.equal(result.stderr, `${missing}: No such file or directory\n`);
});

// `bvhd serve` execs bvhd-server from bvhd's own directory: the command loads
// neither libmicrohttpd nor libwebsockets (and what they bring: GnuTLS,
// OpenSSL, ...), the daemon runs in the same process, and without the
// daemon beside it the command says so.
test('serve: bvhd execs bvhd-server beside it; bvhd itself links no server library', async () => {
  const server = path.join(path.dirname(bvhdBin), 'bvhd-server');
  const cli = neededLibraries(bvhdBin), daemon = neededLibraries(server);
  assert.ok(cli.some((s) => s.startsWith('libjansson')), `bvhd NEEDED: ${cli}`);
  for (const heavy of ['libmicrohttpd', 'libwebsockets', 'liburing', 'libgnutls', 'libssl', 'libcrypto']) {
    assert.ok(!cli.some((s) => s.startsWith(heavy)), `bvhd needs ${heavy}: ${cli}`);
  }
  for (const lib of ['libmicrohttpd', 'libwebsockets', 'liburing']) {
    assert.ok(daemon.some((s) => s.startsWith(lib)), `bvhd-server NEEDED: ${daemon}`);
  }
  // the same process: the pid bvhd was started as runs bvhd-server
  const root = tempDir('bvhd-cli-exec-');
  mkdirSync(path.join(root, 'clips'));
  const daemonProcess = await startServer({ args: ['--clips', 'clips', '--port', '0', '--ws-port', '0'], cwd: root });
  assert.equal(realpathSync(`/proc/${daemonProcess.child.pid}/exe`), realpathSync(server));
  assert.match(readFileSync(`/proc/${daemonProcess.child.pid}/cmdline`, 'utf8').split('\0')[0], /\/bvhd-server$/);
  const stopped = await daemonProcess.stop();
  assert.equal(stopped.code, 0, stopped.log);
  // a bvhd copied away from its daemon
  const alone = tempDir('bvhd-cli-alone-');
  copyFileSync(bvhdBin, path.join(alone, 'bvhd'));
  chmodSync(path.join(alone, 'bvhd'), 0o755);
  const r = spawnSync(path.join(alone, 'bvhd'), ['serve', '--port', '0'], { encoding: 'utf8' });
  assert.equal(r.status, 1, r.stderr);
  assert.equal(r.stderr, `bvhd: cannot start the server ${alone}/bvhd-server: No such file or directory ` +
    '(make builds it, and make install installs it, beside bvhd)\n');
});
