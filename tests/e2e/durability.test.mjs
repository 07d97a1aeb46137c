// durability.test.mjs - no data loss (issue 16, docs/RELIABILITY.md):
//
// - kill -9 while uploads are in flight: 20 concurrent PUTs of multi-MB
//   clips (12 replacing a served clip with its other version, 8 new ids),
//   SIGKILL at a random moment, restart on the same clips_dir; every clip
//   is exactly its old or its new version (the file's bytes and the served
//   GET /clips/{id}/bvh), never partial; an upload answered 201 before the
//   kill is there after it; every clip served before is served after; no
//   temporary is loaded. Several rounds, on make test's sanitizer build
//   (BVHD_BIN) and on the release build (BVHD_RELEASE_BIN, default
//   build/bvhd).
// - a failed upload (a malformed BVH, a body cut off, a full file system
//   on a small tmpfs, a file size limit from prlimit) leaves the old clip
//   on disk and served, leaves no temporary, and the answer says why.
// - files_write_atomic's temporaries (".ID.bvh.XXXXXX") left by a writer
//   that died are never loaded, and a full scan removes the stale ones.
//
// Knobs: BVHD_DURABLE_ROUNDS (kill rounds per build, 3), BVHD_DURABLE_MB
// (size of each upload, 2), BVHD_DURABLE_SEED (the kill moments; printed).
import { after, describe, test } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { createHash } from 'node:crypto';
import { chmodSync, existsSync, mkdirSync, readdirSync, readFileSync, rmSync, utimesSync,
  writeFileSync } from 'node:fs';
import path from 'node:path';
import { bvhdBin, findProgram, projectRoot, tempDir, tinyBvh } from './helpers.mjs';
import { fetchWithTimeout, rawConnection, startServer, stopAll } from './server.mjs';

const TOKEN = 'durable-secret';
const AUTH = { Authorization: `Bearer ${TOKEN}` };
const ROUNDS = Number(process.env.BVHD_DURABLE_ROUNDS || 3);
const UPLOAD_MB = Number(process.env.BVHD_DURABLE_MB || 2);
const SEED = Number(process.env.BVHD_DURABLE_SEED || (Date.now() % 1000000));
const EXISTING = 12; // ids c0..c11: served before every round, replaced in it
const FRESH = 8; // ids n0..n7: new in every round, deleted after it
const releaseBin = process.env.BVHD_RELEASE_BIN || path.join(projectRoot, 'build', 'bvhd');

after(() => stopAll());

// ---- the clips ------------------------------------------------------------

const walk = readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'), 'utf8');
const motionAt = walk.search(/^MOTION\s*$/m);
const hierarchy = walk.slice(0, motionAt);
const walkRows = walk.slice(motionAt).split('\n').slice(3).filter((line) => line.trim());
const rowBytes = walkRows.reduce((sum, row) => sum + row.length + 1, 0) / walkRows.length;
const baseFrames = Math.round((UPLOAD_MB * 1e6) / rowBytes);

// Clip k, version v (0 or 1): walk's skeleton, a frame count and a root
// offset of its own, so that no two texts (nor their prefixes) are alike.
function clipText(k, v) {
  const frames = baseFrames + 13 * k + 7 * v;
  const shift = 1000 * v + k;
  const rows = new Array(frames);
  for (let f = 0; f < frames; f++) {
    const row = walkRows[f % walkRows.length];
    const space = row.indexOf(' ');
    rows[f] = `${(Number(row.slice(0, space)) + shift).toFixed(4)}${row.slice(space)}`;
  }
  return Buffer.from(`${hierarchy}MOTION\nFrames: ${frames}\nFrame Time: 0.0333333\n${rows.join('\n')}\n`);
}

const texts = new Map(); // "k/v" -> Buffer
function text(k, v) {
  const key = `${k}/${v}`;
  if (!texts.has(key)) texts.set(key, clipText(k, v));
  return texts.get(key);
}

const sha = (bytes) => createHash('sha256').update(bytes).digest('hex');

// A tiny deterministic PRNG (mulberry32) for the kill moments.
function prng(seed) {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}

// ---- the daemon -------------------------------------------------------------

function writeConfig(dir, extra = {}) {
  const configPath = path.join(dir, 'bvhd.json');
  // no watcher and no rescans: what is served after a restart is exactly
  // what the startup load made of the directory
  writeFileSync(configPath, JSON.stringify({
    access_log: false, rescan_seconds: 0, watch_inotify: false, threads: 4, ...extra,
  }));
  return configPath;
}

function start(bin, dir, clipsDir, { env = {}, config = {} } = {}) {
  return startServer({
    bin,
    args: ['--config', writeConfig(dir, config), '--clips', clipsDir, '--port', '0', '--ws-port', '0'],
    env: { BVHD_ADMIN_TOKEN: TOKEN, ...env },
    cwd: dir,
    timeoutMs: 120000,
  });
}

async function kill9(server) {
  const exited = new Promise((resolve) => {
    if (server.child.exitCode !== null || server.child.signalCode !== null) resolve();
    else server.child.once('exit', resolve);
  });
  server.child.kill('SIGKILL');
  await exited;
}

async function put(base, id, body, ms = 60000) {
  const response = await fetchWithTimeout(`${base}/clips/${id}`, { method: 'PUT', headers: AUTH, body }, ms);
  const answer = await response.text();
  return { status: response.status, body: answer };
}

async function servedIds(base) {
  const response = await fetchWithTimeout(`${base}/clips`, {}, 30000);
  assert.equal(response.status, 200);
  return new Set((await response.json()).clips.map((clip) => clip.id));
}

// sha256 of GET /clips/{id}/bvh, or null for a 404.
async function servedBvh(base, id) {
  const response = await fetchWithTimeout(`${base}/clips/${id}/bvh`, {}, 60000);
  const body = Buffer.from(await response.arrayBuffer());
  if (response.status === 404) return null;
  assert.equal(response.status, 200, `GET /clips/${id}/bvh: ${body.toString().slice(0, 300)}`);
  return sha(body);
}

function temporaries(clipsDir) {
  return readdirSync(clipsDir).filter((name) => name.startsWith('.'));
}

// ---- kill -9 while uploads are in flight ----------------------------------------

const bins = [{ name: 'sanitizer build', bin: bvhdBin }];
if (existsSync(releaseBin) && path.resolve(releaseBin) !== path.resolve(bvhdBin)) {
  bins.push({ name: 'release build', bin: releaseBin });
}

describe('kill -9 while 20 multi-MB uploads are in flight', () => {
  if (bins.length < 2) {
    if (process.env.CI === 'true') throw new Error(`CI=true but no release build at ${releaseBin}`);
    console.log(`# no release build at ${releaseBin} (make build/bvhd): only ${bvhdBin} is killed`);
  }
  for (const { name, bin } of bins) {
    test(`${name}: every clip is its old or its new version after each kill`, { timeout: 900000 }, async () => {
      const random = prng(SEED + (name === 'release build' ? 1 : 0));
      console.log(`# ${name}: seed ${SEED} (BVHD_DURABLE_SEED), ${ROUNDS} kill rounds, ` +
        `${EXISTING + FRESH} PUTs of ${(text(0, 0).length / 1e6).toFixed(1)} MB each per round`);
      const dir = tempDir('bvhd-durable-');
      after(() => rmSync(dir, { recursive: true, force: true }));
      const clipsDir = path.join(dir, 'clips');
      mkdirSync(clipsDir);
      const version = []; // version of c_k on disk
      for (let k = 0; k < EXISTING; k++) {
        writeFileSync(path.join(clipsDir, `c${k}.bvh`), text(k, 0));
        version.push(0);
      }
      // the served /bvh of every text, learnt from an uninterrupted round
      const reference = new Map(); // "k/v" -> sha of GET /bvh
      let server = await start(bin, dir, clipsDir);
      for (let k = 0; k < EXISTING; k++) reference.set(`${k}/0`, await servedBvh(server.base, `c${k}`));
      const uploads = () => [
        ...Array.from({ length: EXISTING }, (_, k) => ({ id: `c${k}`, k, v: 1 - version[k], replacing: true })),
        ...Array.from({ length: FRESH }, (_, j) => ({ id: `n${j}`, k: EXISTING + j, v: 0, replacing: false })),
      ];
      const began = performance.now();
      const calibration = await Promise.all(uploads().map((u) => put(server.base, u.id, text(u.k, u.v))));
      const fullMs = performance.now() - began;
      calibration.forEach((answer) => assert.equal(answer.status, 201, answer.body));
      for (const u of uploads()) reference.set(`${u.k}/${u.v}`, await servedBvh(server.base, u.id));
      for (let k = 0; k < EXISTING; k++) version[k] = 1 - version[k];
      for (let j = 0; j < FRESH; j++) assert.equal((await fetchWithTimeout(`${server.base}/clips/n${j}`, { method: 'DELETE', headers: AUTH })).status, 204);
      console.log(`# ${name}: 20 concurrent PUTs take ${fullMs.toFixed(0)} ms uninterrupted`);

      const outcomes = { old: 0, new: 0, absent: 0, acknowledged: 0 };
      for (let round = 0; round < ROUNDS; round++) {
        const plan = uploads();
        const acknowledged = new Set();
        const inFlight = plan.map((u) => put(server.base, u.id, text(u.k, u.v)).then(
          (answer) => {
            assert.equal(answer.status, 201, `PUT ${u.id}: ${answer.body}`);
            acknowledged.add(u.id);
          },
          () => {}, // cut by the kill
        ));
        const delayMs = (0.05 + 0.9 * random()) * fullMs;
        await new Promise((resolve) => setTimeout(resolve, delayMs));
        await kill9(server);
        await Promise.all(inFlight);
        outcomes.acknowledged += acknowledged.size;

        server = await start(bin, dir, clipsDir);
        const served = await servedIds(server.base);
        const where = `round ${round + 1} (kill at ${delayMs.toFixed(0)} ms, ${acknowledged.size} acknowledged)`;
        for (const u of plan) {
          const file = path.join(clipsDir, `${u.id}.bvh`);
          const onDisk = existsSync(file) ? readFileSync(file) : null;
          const bvh = served.has(u.id) ? await servedBvh(server.base, u.id) : null;
          const oldV = u.replacing ? 1 - u.v : null;
          let found;
          if (onDisk === null) found = 'absent';
          else if (onDisk.equals(text(u.k, u.v))) found = 'new';
          else if (oldV !== null && onDisk.equals(text(u.k, oldV))) found = 'old';
          else assert.fail(`${where}: ${u.id}.bvh is neither version (${onDisk.length} bytes)`);
          if (u.replacing) assert.notEqual(found, 'absent', `${where}: ${u.id} was served before and its file is gone`);
          if (acknowledged.has(u.id)) assert.equal(found, 'new', `${where}: ${u.id} was answered 201 but is ${found}`);
          if (found === 'absent') {
            assert.equal(bvh, null, `${where}: ${u.id} served without a file`);
          } else {
            assert.ok(served.has(u.id), `${where}: ${u.id} (${found}) not served after the restart`);
            assert.equal(bvh, reference.get(`${u.k}/${found === 'new' ? u.v : oldV}`),
              `${where}: ${u.id}'s GET /bvh is not its ${found} version`);
          }
          outcomes[found]++;
          if (u.replacing) version[u.k] = found === 'new' ? u.v : oldV;
        }
        const expected = new Set(plan.filter((u) => existsSync(path.join(clipsDir, `${u.id}.bvh`))).map((u) => u.id));
        assert.deepEqual([...served].sort(), [...expected].sort(), `${where}: served ids (a temporary loaded?)`);
        for (let j = 0; j < FRESH; j++) {
          if (served.has(`n${j}`)) {
            assert.equal((await fetchWithTimeout(`${server.base}/clips/n${j}`, { method: 'DELETE', headers: AUTH })).status, 204);
          }
        }
      }
      const left = temporaries(clipsDir);
      console.log(`# ${name}: after ${ROUNDS} kills: ${JSON.stringify(outcomes)}; ` +
        `${left.length} temporaries left in clips_dir (fresh, kept; none served)`);
      const { code, signal, log } = await server.stop(60000);
      assert.equal(signal, null, log.slice(-3000));
      assert.equal(code, 0, log.slice(-3000));
      assert.doesNotMatch(log, /AddressSanitizer|LeakSanitizer|runtime error:/, log.slice(-3000));
    });
  }
});

// ---- failed uploads --------------------------------------------------------

// A daemon serving walk under `walk`, with its clips_dir; `bin` may be a
// wrapper script. walk.bvh is put in clips_dir, or in DIR/seed with
// `seeded` (the wrapper copies it), and BVHD_SEED, BVHD_CLIPS say where.
async function walkServer(prefix, { bin = bvhdBin, env = {}, seeded = false } = {}) {
  const dir = tempDir(prefix);
  after(() => rmSync(dir, { recursive: true, force: true }));
  const clipsDir = path.join(dir, 'clips');
  const seedDir = path.join(dir, 'seed');
  mkdirSync(clipsDir);
  mkdirSync(seedDir);
  const walkPath = path.join(projectRoot, 'clips', 'walk.bvh');
  writeFileSync(path.join(seeded ? seedDir : clipsDir, 'walk.bvh'), readFileSync(walkPath));
  const server = await start(bin, dir, clipsDir, { env: { ...env, BVHD_SEED: seedDir, BVHD_CLIPS: clipsDir } });
  return { dir, clipsDir, server, walkBvh: await servedBvh(server.base, 'walk') };
}

// The answer is a JSON error with this code and a message matching `why`.
function assertError(answer, status, code, why) {
  assert.equal(answer.status, status, answer.body);
  const { error } = JSON.parse(answer.body);
  assert.equal(error.code, code, answer.body);
  assert.match(error.message, why, answer.body);
}

async function assertWalkKept(server, walkBvh, clipsDir) {
  assert.equal(await servedBvh(server.base, 'walk'), walkBvh, 'the old walk is not served any more');
  const health = await fetchWithTimeout(`${server.base}/healthz`, {}, 10000);
  assert.equal(health.status, 200);
  if (clipsDir) {
    assert.ok(readFileSync(path.join(clipsDir, 'walk.bvh')).equals(readFileSync(path.join(projectRoot, 'clips', 'walk.bvh'))),
      'walk.bvh on disk changed');
    assert.deepEqual(temporaries(clipsDir), [], 'a temporary was left behind');
  }
}

describe('a failed upload leaves the old clip in place and says why', () => {
  test('a malformed BVH: 422 syntax with the line', async () => {
    const { clipsDir, server, walkBvh } = await walkServer('bvhd-durable-bad-');
    const bad = walk.replace('OFFSET 9 -6 0', 'OFFSET 9 -six 0');
    assert.notEqual(bad, walk);
    assertError(await put(server.base, 'walk', bad), 422, 'syntax', /^line 8: /);
    await assertWalkKept(server, walkBvh, clipsDir);
    const { code, log } = await server.stop();
    assert.equal(code, 0, log);
  });

  test('an upload cut off mid-body (the client goes away) stores nothing', async () => {
    const { clipsDir, server, walkBvh } = await walkServer('bvhd-durable-cut-');
    const whole = text(0, 1);
    const head = `PUT /clips/walk HTTP/1.1\r\nHost: 127.0.0.1:${server.port}\r\n` +
      `Authorization: Bearer ${TOKEN}\r\nContent-Length: ${whole.length}\r\n\r\n`;
    const connection = rawConnection(server.port, Buffer.concat([Buffer.from(head), whole.subarray(0, whole.length >> 1)]));
    connection.response.catch(() => {});
    await new Promise((resolve) => setTimeout(resolve, 300));
    connection.close();
    await new Promise((resolve) => setTimeout(resolve, 300));
    await assertWalkKept(server, walkBvh, clipsDir);
    const { code, log } = await server.stop();
    assert.equal(code, 0, log);
  });

  test('a file size limit (prlimit --fsize): 507 insufficient_storage, the daemon lives', async () => {
    const prlimit = findProgram('prlimit');
    if (!prlimit) {
      if (process.env.CI === 'true') throw new Error('CI=true but prlimit (util-linux) is missing');
      console.log('# skipped: no prlimit (util-linux)');
      return;
    }
    const wrapperDir = tempDir('bvhd-durable-fsize-');
    after(() => rmSync(wrapperDir, { recursive: true, force: true }));
    const wrapper = path.join(wrapperDir, 'bvhd-fsize');
    // RLIMIT_FSIZE of 256 KiB: a 2 MB clip cannot be written
    writeFileSync(wrapper, `#!/bin/sh\nexec ${prlimit} --fsize=262144 -- "$BVHD_REAL" "$@"\n`);
    chmodSync(wrapper, 0o755);
    const { clipsDir, server, walkBvh } = await walkServer('bvhd-durable-fsize-',
      { bin: wrapper, env: { BVHD_REAL: bvhdBin } });
    assertError(await put(server.base, 'walk', text(0, 1)), 507, 'insufficient_storage', /File too large/);
    await assertWalkKept(server, walkBvh, clipsDir);
    // under the limit, an upload still works
    assert.equal((await put(server.base, 'tiny', tinyBvh([[0, 0, 0, 0, 0, 0, 0, 0, 0]]))).status, 201);
    const { code, signal, log } = await server.stop();
    assert.equal(signal, null, log);
    assert.equal(code, 0, log);
    assert.match(log, /writing .*walk\.bvh failed: File too large/);
  });

  // A 1 MiB tmpfs mounted over clips_dir in a mount namespace of the
  // daemon's own (nothing outside it sees the mount), seeded with walk.
  const unshare = findProgram('unshare');
  const nsenter = findProgram('nsenter');
  let mountSkip = !unshare || !nsenter ? 'no unshare/nsenter (util-linux)' : false;
  if (!mountSkip) {
    const probeDir = tempDir('bvhd-durable-probe-');
    const probe = spawnSync(unshare, ['-m', '--propagation', 'private', 'mount', '-t', 'tmpfs', '-o', 'size=64k', 'probe', probeDir]);
    rmSync(probeDir, { recursive: true, force: true });
    if (probe.status !== 0) mountSkip = `cannot mount a tmpfs in a mount namespace here: ${probe.stderr.toString().trim()}`;
  }
  test('a full file system (a 1 MiB tmpfs): 507 insufficient_storage, no temporary left', { skip: mountSkip }, async () => {
    const wrapperDir = tempDir('bvhd-durable-tmpfs-');
    after(() => rmSync(wrapperDir, { recursive: true, force: true }));
    const wrapper = path.join(wrapperDir, 'bvhd-tmpfs');
    writeFileSync(wrapper, `#!/bin/sh
exec ${unshare} -m --propagation private /bin/sh -c '
  mount -t tmpfs -o size=1m bvhd-full "$BVHD_CLIPS" || exit 97
  cp "$BVHD_SEED"/walk.bvh "$BVHD_CLIPS"/ || exit 98
  exec "$BVHD_REAL" "$@"' sh "$@"
`);
    chmodSync(wrapper, 0o755);
    const { server, walkBvh, clipsDir } = await walkServer('bvhd-durable-full-',
      { bin: wrapper, env: { BVHD_REAL: bvhdBin }, seeded: true });
    const listing = () => {
      const ls = spawnSync(nsenter, ['-t', String(server.child.pid), '-m', 'ls', '-A', clipsDir]);
      assert.equal(ls.status, 0, ls.stderr.toString());
      return ls.stdout.toString().split('\n').filter(Boolean).sort();
    };
    assert.deepEqual(listing(), ['walk.bvh']);
    assertError(await put(server.base, 'walk', text(0, 1)), 507, 'insufficient_storage', /No space left on device/);
    await assertWalkKept(server, walkBvh);
    assert.deepEqual(listing(), ['walk.bvh'], 'the temporary of the failed upload is still there');
    // the space of the failed upload came back: a small one fits
    assert.equal((await put(server.base, 'tiny', tinyBvh([[0, 0, 0, 0, 0, 0, 0, 0, 0]]))).status, 201);
    assert.deepEqual(listing(), ['tiny.bvh', 'walk.bvh']);
    const { code, log } = await server.stop();
    assert.equal(code, 0, log);
  });
});

// ---- temporaries left by a writer that died -------------------------------------

test('temporaries of a dead writer are never loaded; a full scan removes the stale ones', async () => {
  const dir = tempDir('bvhd-durable-temp-');
  after(() => rmSync(dir, { recursive: true, force: true }));
  const clipsDir = path.join(dir, 'clips');
  mkdirSync(clipsDir);
  writeFileSync(path.join(clipsDir, 'walk.bvh'), walk);
  const tiny = tinyBvh([[0, 0, 0, 0, 0, 0, 0, 0, 0]]);
  const hoursAgo = Date.now() / 1000 - 7200;
  const files = {
    '.walk.bvh.a1B2c3': { text: tiny, old: true, kept: false }, // a dead writer's, stale
    '.gone.bvh.Zz9Yy8': { text: walk.slice(0, 20000), old: true, kept: false }, // half a clip, stale
    '.walk.bvh.Q7w8E9': { text: tiny, old: false, kept: true }, // may be another writer's, at work
    '.keep': { text: 'not ours', old: true, kept: true },
    'notes.txt': { text: 'not ours', old: true, kept: true },
    '.walk.bvh.toolongname': { text: tiny, old: true, kept: true }, // not mkstemp's pattern
  };
  for (const [name, file] of Object.entries(files)) {
    writeFileSync(path.join(clipsDir, name), file.text);
    if (file.old) utimesSync(path.join(clipsDir, name), hoursAgo, hoursAgo);
  }
  const server = await start(bvhdBin, dir, clipsDir);
  assert.deepEqual([...await servedIds(server.base)], ['walk']);
  const left = new Set(readdirSync(clipsDir));
  for (const [name, file] of Object.entries(files)) {
    assert.equal(left.has(name), file.kept, `${name} ${file.kept ? 'removed' : 'left'} by the startup scan`);
  }
  const { code, log } = await server.stop();
  assert.equal(code, 0, log);
  assert.match(log, /removed a stale temporary .*\.walk\.bvh\.a1B2c3/);
});
