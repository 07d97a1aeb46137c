// bench_summary.mjs - every comparison of issue 12 in one run, one summary table.
//
//   node bench/bench_summary.mjs            (what `make bench` runs, after building)
//
// Runs bvhd and its peers in the same run: three.js (npm `three`, pinned), numpy/scipy
// (Debian's, /usr/bin/python3), nginx (Debian's), the strtod reader of bench_core.
// Process-level comparisons alternate A and B over BENCH_ROUNDS rounds (the order flips
// every round) and report the median over rounds of each side and of the per-round
// ratio. Each step's full output goes to build/bench/logs/STEP.log; the table goes to
// stdout and to build/bench/summary.txt (and .md, .json). docs/BENCHMARKS.md explains
// every row: its command, its method and how to read its ratio.
//
// Knobs (environment):
//   BENCH_ROUNDS     rounds of the alternating comparisons (default 3; 1 with BENCH_QUICK)
//   BENCH_QUICK=1    a short run (about 2 minutes): parse on the longest clip only, short
//                    HTTP and stream runs, no bench_ik table
//   BVHD_SHARED_BVH  the shared corpus (default ../shared/bvh); absent: the rows that need
//                    it say "skipped (no corpus)"
//   BVHD_BIN         the bvhd binary (default build/bvhd)
// Exit status: 1 when a correctness check fails (bvhd's positions against the scipy
// oracle, bench_core's cross-checks) or a step cannot run; speed never decides it.
import { spawn, spawnSync } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, readdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { makeTargets } from './ccd_targets.mjs';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
const build = path.join(root, 'build');
const benchBuild = path.join(build, 'bench');
const logDir = path.join(benchBuild, 'logs');
const quick = process.env.BENCH_QUICK === '1';
const rounds = Math.max(1, Number(process.env.BENCH_ROUNDS || (quick ? 1 : 3)) | 0);
const corpus = path.resolve(process.env.BVHD_SHARED_BVH || path.join(root, '..', 'shared', 'bvh'));
const bvhd = path.resolve(process.env.BVHD_BIN || path.join(build, 'bvhd'));
const python = '/usr/bin/python3';
const started = performance.now();
let failed = false;

mkdirSync(logDir, { recursive: true });

// ---- running things --------------------------------------------------------------

const elapsed = () => `${((performance.now() - started) / 1000).toFixed(0)} s`;
function progress(text) {
  console.log(`[bench ${elapsed().padStart(5)}] ${text}`);
}

// Run a program to its end (bounded by timeoutS), its output appended to logs/LOG.log.
// Returns {status, out, seconds}; status null when it was killed at the time limit.
function run(log, argv, { timeoutS = 300, env = {}, stdoutToNull = false } = {}) {
  const t0 = process.hrtime.bigint();
  const result = spawnSync(argv[0], argv.slice(1), {
    cwd: root,
    env: { ...process.env, ...env },
    stdio: ['ignore', stdoutToNull ? 'ignore' : 'pipe', 'pipe'],
    timeout: timeoutS * 1000,
    killSignal: 'SIGTERM',
    maxBuffer: 64 << 20,
    encoding: 'utf8',
  });
  const seconds = Number(process.hrtime.bigint() - t0) / 1e9;
  const out = (result.stdout || '') + (result.stderr || '');
  writeFileSync(path.join(logDir, `${log}.log`), `$ ${argv.join(' ')}\n${out}` +
    `(exit ${result.status ?? result.signal ?? result.error?.message}, ${seconds.toFixed(3)} s)\n\n`, { flag: 'a' });
  return { status: result.error ? null : result.status, out, seconds };
}

// The key=value fields of the last line of `out` starting with PREFIX, or null.
function fields(out, prefix) {
  const line = out.split('\n').filter((l) => l.startsWith(prefix)).at(-1);
  if (!line) return null;
  const values = {};
  for (const [, key, value] of line.matchAll(/(\w+)=(\S+)/g)) values[key] = Number.isNaN(Number(value)) ? value : Number(value);
  return values;
}

function stepFailed(what, log) {
  failed = true;
  progress(`${what} FAILED: see build/bench/logs/${log}.log`);
}

const median = (values) => {
  const v = values.filter((x) => Number.isFinite(x)).sort((a, b) => a - b);
  if (!v.length) return NaN;
  const mid = v.length >> 1;
  return v.length % 2 ? v[mid] : (v[mid - 1] + v[mid]) / 2;
};

// ---- the corpus and its longest clip --------------------------------------------

const corpusFiles = existsSync(corpus)
  ? readdirSync(corpus).filter((f) => f.endsWith('.bvh')).sort().map((f) => path.join(corpus, f))
  : [];
const haveCorpus = corpusFiles.length > 0;

// The clip with the most frames, from MANIFEST.md's table ("frames" column; "N (M present)"
// counts M); without a manifest, the largest file.
function longestClip() {
  const manifest = path.join(corpus, 'MANIFEST.md');
  if (existsSync(manifest)) {
    let column = -1;
    let best = null;
    for (const line of readFileSync(manifest, 'utf8').split('\n')) {
      const cells = line.split('|').map((c) => c.trim());
      if (cells[1] === 'file' && cells.includes('frames')) { column = cells.indexOf('frames'); continue; }
      if (column < 0 || !cells[1]?.endsWith('.bvh')) continue;
      const text = cells[column] || '';
      const present = /\((\d+) present\)/.exec(text);
      const frames = Number(present ? present[1] : (/^\d+/.exec(text) || [0])[0]);
      if (existsSync(path.join(corpus, cells[1])) && (!best || frames > best.frames)) best = { file: cells[1], frames };
    }
    if (best) return path.join(corpus, best.file);
  }
  return corpusFiles.reduce((a, b) => (readFileSync(b).length > readFileSync(a).length ? b : a));
}
const clip = haveCorpus ? longestClip() : null;

// ---- the table -------------------------------------------------------------------

const rows = [];
function row(measure, bvhdText, peerText, ratioText, goal, verdict) {
  rows.push({ measure, bvhd: bvhdText, peer: peerText, ratio: ratioText, goal, verdict });
}
const skippedNoCorpus = (measure, goal) => row(measure, 'skipped (no corpus)', '', '', goal, '-');
const verdictOf = (ok) => (ok === null ? '-' : ok ? 'PASS' : 'BELOW');
const fmt = (value, digits = 1) => (Number.isFinite(value) ? value.toFixed(digits) : 'n/a');
const x = (value, digits = 1) => (Number.isFinite(value) ? `${value.toFixed(digits)}x` : 'n/a');

// ---- 1. accuracy: bvhd's FK against the scipy oracle, every frame of every clip ----

let accuracy = null;
function checkAccuracy() {
  if (!haveCorpus) return;
  progress(`accuracy: bvhd fk_frames vs the numpy/scipy oracle on ${corpusFiles.length} clips`);
  const dumps = mkdtempSync(path.join(os.tmpdir(), 'bench_oracle.'));
  try {
    const pairs = [];
    for (const file of corpusFiles) {
      const dump = path.join(dumps, `${path.basename(file, '.bvh')}.f64`);
      if (run('accuracy', [path.join(benchBuild, 'bench_peers'), 'dump', file, dump]).status !== 0) {
        stepFailed(`dump of ${path.basename(file)}`, 'accuracy');
        continue;
      }
      pairs.push(file, dump);
    }
    const r = run('accuracy', [python, 'bench/peer_numpy.py', 'check', ...pairs], { timeoutS: 300 });
    const checks = r.out.split('\n').filter((l) => l.startsWith('CHECK '));
    const rel = checks.map((l) => Number((/ rel=(\S+)/.exec(l) || [])[1]));
    const onClip = checks.find((l) => l.startsWith(`CHECK ${path.basename(clip)} `));
    accuracy = {
      clips: checks.length,
      worst: Math.max(...rel),
      clipRel: onClip ? Number(/ rel=(\S+)/.exec(onClip)[1]) : NaN,
      ok: r.status === 0 && checks.length === corpusFiles.length,
    };
    if (!accuracy.ok) stepFailed('accuracy check', 'accuracy');
  } finally {
    rmSync(dumps, { recursive: true, force: true });
  }
}

// ---- 2. the alternating rounds ---------------------------------------------------------

const perRound = {
  bvhdWholeS: [], threeWholeS: [], wholeRatio: [],
  bvhdFk: [], bvhdFkDouble: [], threeFk: [], numpyFk: [], fkVsThree: [], fkVsNumpy: [],
  warm: [], cold: [], strtod: [], parseRatio: [], parseScope: null,
  bvhdCcd: [], threeCcd: [], ccdRatio: [], bvhdSuccess: [], threeSuccess: [],
};

function roundWhole(order) {
  const sides = {
    bvhd: () => run('whole', [bvhd, 'fk', clip, '--format', 'f32'], { stdoutToNull: true }),
    three: () => run('whole', ['node', 'bench/peer_three.mjs', 'whole', clip, '/dev/null']),
  };
  const seconds = {};
  for (const side of order) {
    const r = sides[side]();
    if (r.status !== 0) { stepFailed(`whole process (${side})`, 'whole'); return; }
    seconds[side] = r.seconds;
  }
  perRound.bvhdWholeS.push(seconds.bvhd);
  perRound.threeWholeS.push(seconds.three);
  perRound.wholeRatio.push(seconds.three / seconds.bvhd);
}

function roundCore() {
  // parse: bench_core over the corpus (warm, cold, strtod), or the longest clip when quick
  const r = run('core', [path.join(benchBuild, 'bench_core'), ...(quick ? [clip] : [corpus])], { timeoutS: 300 });
  const s = fields(r.out, 'SUMMARY core');
  if (r.status !== 0 || !s) { stepFailed('bench_core', 'core'); return; }
  perRound.parseScope = quick ? `${path.basename(clip)} only (BENCH_QUICK)` : `${s.files} files, ${(s.bytes / 1e6).toFixed(1)} MB`;
  perRound.warm.push(s.parse_warm_mb_s);
  perRound.cold.push(s.parse_cold_mb_s);
  perRound.strtod.push(s.strtod_mb_s);
  perRound.parseRatio.push(s.parse_warm_mb_s / s.strtod_mb_s);
}

function roundFk(order) {
  const sides = {
    bvhd: () => {
      const r = run('fk', [path.join(benchBuild, 'bench_core'), clip]);
      const s = fields(r.out, 'SUMMARY core');
      if (r.status !== 0 || !s) return null;
      // the whole-clip path (float32, positions and orientations, as three.js's
      // float32 matrices) is the row; the double per-frame path is kept beside it
      perRound.bvhdFkDouble.push(1e3 / s.fk_ns_per_joint);
      return 1e3 / (s.fk_f32_ns_per_joint || s.fk_ns_per_joint);
    },
    three: () => fields(run('fk', ['node', 'bench/peer_three.mjs', 'fk', clip]).out, 'RESULT three_fk')?.mjt_per_s ?? null,
    numpy: () => fields(run('fk', [python, 'bench/peer_numpy.py', 'fk', clip]).out, 'RESULT numpy_fk')?.mjt_per_s ?? null,
  };
  const rate = {};
  for (const side of order) {
    rate[side] = sides[side]();
    if (rate[side] === null) { stepFailed(`FK (${side})`, 'fk'); return; }
  }
  perRound.bvhdFk.push(rate.bvhd);
  perRound.threeFk.push(rate.three);
  perRound.numpyFk.push(rate.numpy);
  perRound.fkVsThree.push(rate.bvhd / rate.three);
  perRound.fkVsNumpy.push(rate.bvhd / rate.numpy);
}

function roundCcd(order, targetsPath) {
  const sides = {
    bvhd: () => fields(run('ccd', [path.join(benchBuild, 'bench_peers'), 'ccd', targetsPath]).out, 'RESULT bvhd_ccd'),
    three: () => fields(run('ccd', ['node', 'bench/peer_three.mjs', 'ccd', targetsPath]).out, 'RESULT three_ccd'),
  };
  const result = {};
  for (const side of order) {
    result[side] = sides[side]();
    if (!result[side]) { stepFailed(`CCD (${side})`, 'ccd'); return; }
  }
  perRound.bvhdCcd.push(result.bvhd.us_median);
  perRound.threeCcd.push(result.three.us_median);
  perRound.ccdRatio.push(result.three.us_median / result.bvhd.us_median);
  perRound.bvhdSuccess.push(result.bvhd.success);
  perRound.threeSuccess.push(result.three.success);
}

// ---- 3. the servers: HTTP against nginx, streams, memory --------------------------------

let http = null;
function benchHttp() {
  progress('HTTP: bench/bench_http.sh (wrk -t2 -c16, bvhd vs nginx serving the same bytes)');
  const env = { BENCH_HTTP_CONNECTIONS: '16', BENCH_HTTP_THREADS: '2' };
  if (quick) Object.assign(env, { BENCH_HTTP_ROUNDS: '1', BENCH_HTTP_DURATION: '1', BENCH_HTTP_WARMUP: '0.5' });
  const r = run('http', ['bench/bench_http.sh', bvhd], { env, timeoutS: 300 });
  http = fields(r.out, 'SUMMARY http');
  if (r.status !== 0 || !http) { http = null; stepFailed('bench_http.sh', 'http'); }
}

let stream = null;
function benchStream() {
  progress('streams: bench/bench_stream.sh (60 fps WebSocket streams, JSON and binary)');
  const env = quick ? { BENCH_STREAM_LEVELS: '50,200,800', BENCH_STREAM_WINDOW: '1', BENCH_STREAM_BUDGET: '25' } : {};
  const r = run('stream', ['bench/bench_stream.sh', bvhd], { env, timeoutS: 400 });
  stream = fields(r.out, 'SUMMARY stream');
  if (r.status !== 0 || !stream) { stream = null; stepFailed('bench_stream.sh', 'stream'); }
}

// VmRSS of a process in bytes
const rssOf = (pid) => Number(/VmRSS:\s+(\d+) kB/.exec(readFileSync(`/proc/${pid}/status`, 'utf8'))[1]) * 1024;

// The memory measure. The bounded caches are stated, not left to defaults: frame_cache_mb
// BENCH_MEMORY_CACHE_MB (2) for the judged figures, stream_cache_mb as configured (no stream
// runs here, so the grid cache stays empty). The empty daemon (no clips) is the fixed
// overhead: shared libraries, thread stacks, allocator.
const memoryCacheMb = Number(process.env.BENCH_MEMORY_CACHE_MB ?? 2);
const memoryStreamCacheMb = 64;
let memory = null;

// Start bvhd serve on clipsDir with frame_cache_mb = cacheMb; VmRSS after the clips are
// listed (loaded) and, when serveFrames, after every frame of every clip was requested once
// (four in flight). Resolves { clips, frames, channelBytes, rssLoaded, rssFrames, cache }.
async function measureServe(tmp, clipsDir, cacheMb, serveFrames, log) {
  const configPath = path.join(tmp, `bvhd-${cacheMb}.json`);
  writeFileSync(configPath, `${JSON.stringify({ bind: '127.0.0.1', port: 0, ws_port: 0, access_log: false,
    frame_cache_mb: cacheMb, stream_cache_mb: memoryStreamCacheMb })}\n`);
  const lines = [];
  const child = spawn(bvhd, ['serve', '--config', configPath, '--clips', clipsDir,
    '--web', path.join(tmp, 'web'), '--port', '0'], { stdio: ['ignore', 'ignore', 'pipe'] });
  child.stderr.on('data', (d) => lines.push(d.toString()));
  const exited = new Promise((resolve) => child.on('exit', resolve));
  try {
    let url = null;
    for (let i = 0; i < 300 && !url && child.exitCode === null; i++) {
      const m = /listening on (http:\/\/127\.0\.0\.1:\d+)\//.exec(lines.join(''));
      if (m) url = m[1];
      else await new Promise((resolve) => setTimeout(resolve, 100));
    }
    if (!url) throw new Error('bvhd serve did not report its port within 30 s');
    const get = async (route) => {
      const response = await fetch(url + route, { signal: AbortSignal.timeout(10000) });
      if (response.status !== 200) throw new Error(`GET ${route} answered ${response.status}`);
      return response;
    };
    const list = (await (await get('/clips')).json()).clips;
    const rssLoaded = rssOf(child.pid);
    let channelBytes = 0;
    let frames = 0;
    const requests = [];
    for (const entry of list) {
      const info = await (await get(`/clips/${encodeURIComponent(entry.id)}`)).json();
      const channels = info.joints.reduce((sum, j) => sum + j.channels.length, 0);
      channelBytes += info.frames * channels * 8;
      frames += info.frames;
      for (let n = 0; n < info.frames; n++) requests.push(`/clips/${encodeURIComponent(entry.id)}/frames/${n}`);
    }
    let rssFrames = null;
    let cache = null;
    if (serveFrames) {
      let next = 0;
      await Promise.all([0, 1, 2, 3].map(async () => {
        while (next < requests.length) await (await get(requests[next++])).arrayBuffer();
      }));
      rssFrames = rssOf(child.pid);
      const metricsText = await (await get('/metrics')).text();
      cache = Object.fromEntries([...metricsText.matchAll(/^bvhd_frame_cache_(\w+) (\d+)$/gm)].map((m) => [m[1], Number(m[2])]));
    }
    return { clips: list.length, frames, channelBytes, rssLoaded, rssFrames, cache };
  } finally {
    child.kill('SIGTERM');
    const timer = setTimeout(() => child.kill('SIGKILL'), 5000);
    await exited;
    clearTimeout(timer);
    log.push(`--- frame_cache_mb ${cacheMb}, ${clipsDir}\n${lines.join('')}`);
  }
}

async function benchMemory() {
  if (!haveCorpus) return;
  progress(`memory: bvhd serve, empty and with the ${corpusFiles.length} shared clips (frame_cache_mb ${memoryCacheMb}, then 64), VmRSS`);
  const tmp = mkdtempSync(path.join(os.tmpdir(), 'bench_memory.'));
  mkdirSync(path.join(tmp, 'web'));
  mkdirSync(path.join(tmp, 'empty'));
  const log = [];
  try {
    const empty = await measureServe(tmp, path.join(tmp, 'empty'), memoryCacheMb, false, log);
    const judged = await measureServe(tmp, corpus, memoryCacheMb, true, log);
    const defaults = await measureServe(tmp, corpus, 64, true, log);
    memory = { ...judged, cacheMb: memoryCacheMb, streamCacheMb: memoryStreamCacheMb, rssEmpty: empty.rssLoaded,
      rssFramesDefaultCache: defaults.rssFrames, cacheDefault: defaults.cache };
    writeFileSync(path.join(logDir, 'memory.log'), `${log.join('')}\n${JSON.stringify(memory)}\n`);
  } catch (error) {
    writeFileSync(path.join(logDir, 'memory.log'), `${log.join('')}\n${error.stack}\n`);
    stepFailed('memory', 'memory');
  } finally {
    rmSync(tmp, { recursive: true, force: true });
  }
}

// ---- main ------------------------------------------------------------------------------

for (const name of readdirSync(logDir)) rmSync(path.join(logDir, name));
for (const program of [bvhd, path.join(benchBuild, 'bench_core'), path.join(benchBuild, 'bench_peers')]) {
  if (!existsSync(program)) {
    console.error(`bench_summary: ${program} is missing (make bench builds it)`);
    process.exit(1);
  }
}
console.log(`bench_summary: ${rounds} round(s)${quick ? ' (BENCH_QUICK)' : ''}; corpus ${haveCorpus ? corpus : 'absent'}` +
  `${clip ? `; longest clip ${path.basename(clip)}` : ''}; ${os.availableParallelism()} cores, load average ${os.loadavg().map((l) => l.toFixed(2)).join(' ')}`);

checkAccuracy();

const targetsPath = path.join(benchBuild, 'ccd_targets.json');
writeFileSync(targetsPath, `${JSON.stringify(makeTargets(200))}\n`);
for (let r = 0; r < rounds; r++) {
  const forward = r % 2 === 0;
  progress(`round ${r + 1}/${rounds}: ${forward ? 'bvhd first' : 'peers first'}`);
  if (haveCorpus) {
    roundWhole(forward ? ['bvhd', 'three'] : ['three', 'bvhd']);
    roundCore();
    roundFk(forward ? ['bvhd', 'three', 'numpy'] : ['numpy', 'three', 'bvhd']);
  }
  roundCcd(forward ? ['bvhd', 'three'] : ['three', 'bvhd'], targetsPath);
}
if (!quick) {
  progress('IK solvers table: build/bench/bench_ik clips/walk.bvh (log only)');
  if (run('bench_ik', [path.join(benchBuild, 'bench_ik'), 'clips/walk.bvh']).status !== 0) stepFailed('bench_ik', 'bench_ik');
}
benchHttp();
benchStream();
await benchMemory();

// ---- the summary -----------------------------------------------------------------------

const m = (key) => median(perRound[key]);
const n = perRound.wholeRatio.length;
if (haveCorpus) {
  row('whole process: parse + FK, all frames, f32 out (ms)',
    fmt(m('bvhdWholeS') * 1e3, 0), `three.js ${fmt(m('threeWholeS') * 1e3, 0)}`, x(m('wholeRatio')),
    '>= 20x three.js', verdictOf(n ? m('wholeRatio') >= 20 : null));
  row('FK, one core, float32 whole clip (M joint-transforms/s)', fmt(m('bvhdFk')), `three.js ${fmt(m('threeFk'), 2)}`,
    x(m('fkVsThree')), '>= 400 M/s', verdictOf(perRound.bvhdFk.length ? m('bvhdFk') >= 400 : null));
  row('', '', `numpy/scipy ${fmt(m('numpyFk'), 2)}`, x(m('fkVsNumpy')), '', '');
  row('FK, double per-frame path (M/s)', fmt(m('bvhdFkDouble')), '', '', '', '');
  row(`parse warm MB/s${quick ? ' (longest clip only)' : ''}`, fmt(m('warm')), `strtod reader ${fmt(m('strtod'))}`,
    x(m('parseRatio'), 2), '>= 600 MB/s', verdictOf(perRound.warm.length ? m('warm') >= 600 : null));
  row('parse cold MB/s', fmt(m('cold')), '', '', '>= 300 MB/s', verdictOf(perRound.cold.length ? m('cold') >= 300 : null));
} else {
  skippedNoCorpus('whole process: parse + FK of the longest clip', '>= 20x three.js');
  skippedNoCorpus('FK per joint-frame, one core', '>= 400 M/s');
  skippedNoCorpus('parse warm / cold MB/s', '>= 600 / >= 300');
}
row('CCD 4-link arm, 10 iter. (us per solve)', fmt(m('bvhdCcd'), 2), `three.js ${fmt(m('threeCcd'), 2)}`,
  x(m('ccdRatio')), '>= 20x three.js', verdictOf(perRound.ccdRatio.length ? m('ccdRatio') >= 20 : null));
row('CCD success rate (%)', fmt(m('bvhdSuccess')), `three.js ${fmt(m('threeSuccess'))}`, '',
  ">= three's", verdictOf(perRound.bvhdSuccess.length ? m('bvhdSuccess') >= m('threeSuccess') : null));
if (http) {
  // cycling is judged against nginx cycling over the same frames with the same wrk script
  const cyclePeer = Number.isFinite(http.nginx_cycle_rps) ? `nginx cycling ${fmt(http.nginx_cycle_rps, 0)}`
    : `nginx ${fmt(http.nginx_rps, 0)}`;
  row('GET frames/{n}, cycling (req/s)', fmt(http.frame_cycle_rps, 0), cyclePeer,
    x(http.frame_cycle_vs_nginx, 2), '>= 1.0x nginx', verdictOf(http.frame_cycle_vs_nginx >= 1));
  row('GET frames/0 (req/s)', fmt(http.frame_fixed_rps, 0), `nginx ${fmt(http.nginx_rps, 0)}`,
    x(http.frame_fixed_vs_nginx, 2), '>= 1.0x nginx', verdictOf(http.frame_fixed_vs_nginx >= 1));
  row('POST /ik (req/s)', fmt(http.ik_rps, 0), `nginx ${fmt(http.nginx_rps, 0)}`, x(http.ik_vs_nginx, 2),
    '>= 0.5x nginx', verdictOf(http.ik_vs_nginx >= 0.5));
} else {
  row('HTTP frames and POST /ik vs nginx', 'failed (see logs/http.log)', '', '', '>= 1.0x / >= 0.5x', '-');
}
if (stream) {
  for (const format of ['json', 'binary']) {
    const streams = stream[`${format}_streams`];
    const cpu = Number(stream[`${format}_cpu_ms_per_1000`]);
    // the kernel's own cost of a send() per frame here, at the same level (bench_send_floor.c)
    const floor = Number(stream[`${format}_floor_ms_per_1000`]);
    row(`${format === 'json' ? 'JSON' : 'binary'} 60 fps streams; CPU/1000 frames`,
      `${streams}; ${fmt(cpu, 2)} ms`, Number.isFinite(floor) ? `bare send() ${fmt(floor, 2)} ms` : '',
      Number.isFinite(floor) ? x(cpu / floor, 2) : '', '>= 2000; <= 5 ms', verdictOf(streams >= 2000 && cpu <= 5));
  }
} else {
  row('WebSocket streams at 60 fps', 'failed (see logs/stream.log)', '', '', '>= 2000; <= 5 ms', '-');
}
if (memory) {
  // Two verdicts, each on the whole process's RSS: with the clips loaded (issue 12's row:
  // "resident memory with the 23 shared clips loaded"), and the stricter one after every
  // frame was served once, with the frame cache full at its stated size. Only when the empty
  // daemon alone is above 2x the channel data (a corpus smaller than the fixed overhead) are
  // they judged on (RSS - empty) instead, and the rows say so.
  const channel = memory.channelBytes;
  const overheadRules = memory.rssEmpty > 2 * channel;
  const judged = (rss) => (overheadRules ? (rss - memory.rssEmpty) / channel : rss / channel);
  const goalText = overheadRules ? '<= 2x channel data (judged on RSS - empty)' : '<= 2x channel data (whole RSS)';
  row(`RSS, ${memory.clips} clips loaded: empty / loaded (MB)`,
    `${fmt(memory.rssEmpty / 1e6)} / ${fmt(memory.rssLoaded / 1e6)}`,
    `channel data ${fmt(channel / 1e6)}`,
    `${x(memory.rssEmpty / channel, 2)} / ${x(memory.rssLoaded / channel, 2)}`,
    goalText, verdictOf(judged(memory.rssLoaded) <= 2));
  row(`RSS after every frame served, frame cache ${memory.cacheMb} MiB (MB)`, fmt(memory.rssFrames / 1e6), '',
    x(memory.rssFrames / channel, 2), goalText, verdictOf(judged(memory.rssFrames) <= 2));
  row('  RSS above the empty daemon: loaded / all frames served', '', '',
    `${x((memory.rssLoaded - memory.rssEmpty) / channel, 2)} / ${x((memory.rssFrames - memory.rssEmpty) / channel, 2)}`, '', '');
  if (memory.rssFramesDefaultCache !== null)
    row('  all frames served at frame_cache_mb 64 (the default; MB)', fmt(memory.rssFramesDefaultCache / 1e6),
      `cached ${fmt((memory.cacheDefault?.bytes ?? NaN) / 1e6)}`, x(memory.rssFramesDefaultCache / channel, 2), '', '');
} else if (!haveCorpus) {
  skippedNoCorpus('resident memory with the shared clips', '<= 2x channel data');
} else {
  row('resident memory with the shared clips', 'failed (see logs/memory.log)', '', '', '<= 2x channel data', '-');
}
if (accuracy) {
  row(`accuracy max|dP|/H: ${accuracy.clips} clips; longest`,
    `${accuracy.worst.toExponential(1)}; ${accuracy.clipRel.toExponential(1)}`, 'numpy/scipy oracle', '',
    '<= 1e-5 (exit status)', accuracy.ok ? 'ok' : 'FAIL');
} else {
  skippedNoCorpus('accuracy vs the scipy oracle', '<= 1e-5 (exit status)');
}

const header = { measure: 'measure', bvhd: 'bvhd', peer: 'peer (same run)', ratio: 'ratio', goal: 'goal (issue 12)', verdict: '' };
const widths = {};
for (const key of Object.keys(header)) widths[key] = Math.max(...[header, ...rows].map((r) => String(r[key]).length));
const line = (r) => Object.keys(header).map((k) => String(r[k]).padEnd(widths[k])).join('  ').trimEnd();
const date = new Date().toISOString().slice(0, 10);
const notes = [
  `whole process and FK: ${clip ? path.basename(clip) : '(no corpus)'}, the longest shared clip; parse: ${perRound.parseScope ?? 'n/a'};`,
  'CCD: 200 seeded reachable targets from the straight rest pose, tolerance 1e-3 x chain length (build/bench/ccd_targets.json);',
  `${rounds} round(s); bvhd and each peer alternate within a round (order flipped every round); medians over rounds;`,
  'ratio = the median of the per-round ratios, > 1 means bvhd is faster (smaller for memory: RSS / channel data);',
  'HTTP: median over bench_http.sh rounds; streams: one sweep of bench_stream.sh; goals: issue 12 (speed never sets the exit status).',
  `${date}, ${os.availableParallelism()} cores, load average after ${os.loadavg().map((l) => l.toFixed(2)).join(' ')}; ` +
    `total ${elapsed()}; full outputs in build/bench/logs/`,
];
const text = [line(header), Object.keys(header).map((k) => '-'.repeat(widths[k])).join('  '), ...rows.map(line), '', ...notes].join('\n');
const escape = (s) => String(s).replace(/\|/g, '\\|');
const markdown = [
  '| measure | bvhd | peer (same run) | ratio | goal | |',
  '|---|---|---|---|---|---|',
  ...rows.map((r) => `| ${escape(r.measure)} | ${escape(r.bvhd)} | ${escape(r.peer)} | ${r.ratio} | ${escape(r.goal)} | ${r.verdict} |`),
].join('\n');
console.log(`\n==== make bench summary ====\n${text}`);
writeFileSync(path.join(benchBuild, 'summary.txt'), `${text}\n`);
writeFileSync(path.join(benchBuild, 'summary.md'), `${markdown}\n\n${notes.join('\n')}\n`);
writeFileSync(path.join(benchBuild, 'summary.json'), `${JSON.stringify({ date, rounds, quick, perRound, http, stream, memory, accuracy, rows }, null, 1)}\n`);
if (failed) console.log('bench_summary: FAILED (a correctness check failed or a step could not run; see above)');
process.exit(failed ? 1 : 0);
