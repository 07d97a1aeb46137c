// bench_stream.mjs - load client for bvhd's WebSocket pose stream.
//
//   node bench/bench_stream.mjs --url http://127.0.0.1:PORT --pid PID [options]
//
// Holds N concurrent streams of one clip at a fixed fps against a running
// (optimised) daemon, for growing N, once in JSON and once in binary, and
// prints for each step: frames expected vs received, the share delivered on
// time, how late the late ones were, and the daemon's CPU time per 1000
// frames (utime + stime from /proc/PID/stat, before and after the window).
// A step under 99 % on time is measured once more (a second window, marked
// "again"; bench_stream_client.c does the same: a host stall can take a
// whole window). Growth stops, per format, at the first N whose two windows
// are both under 99 % on time, at the last level, or when the time budget
// would be exceeded.
//
// Definitions:
//   origin     arrival of a stream's "subscribed" reply: the server starts
//              the schedule when it sends it (frame k due at start + k/fps)
//   due        origin + t, with t the frame's clip time, unwrapped across
//              loops (t = k/fps at speed 1 from 0)
//   on time    arrival <= due + one frame interval
//   expected   N × fps × window; a frame counts when its due time falls in
//              the window [warm-up end, warm-up end + window]
//   received   frames of the window that arrived (late ones included);
//              frames the server skipped or replaced never arrive
//   on-time %  on-time frames / expected
//   CPU/1000   daemon CPU ms over the window per 1000 frames received, and
//              its ratio to the same figure at the first N of the format
//              (the baseline measured in the same run)
//
// Options (all optional but --url and --pid):
//   --clip ID (walk)  --fps F (60)  --window S (3)  --warmup S (0.5)
//   --levels 50,100,200,... (50,100,200,400,800,1600,3200)
//   --formats json,binary (both)  --budget S (75: whole run)
// Last line: `SUMMARY stream json_streams=N binary_streams=N json_cpu_ms_per_1000=X
// binary_cpu_ms_per_1000=Y` (bench/README.md defines it; bench_summary.mjs reads it).
// Exit status: 0 when every step ran, 1 on a setup error (no daemon, no
// clip, refused connections). Speed never decides the exit status.
import { execFileSync } from 'node:child_process';
import { readFileSync } from 'node:fs';
import os from 'node:os';
import { setTimeout as sleep } from 'node:timers/promises';
import WebSocket from 'ws';

// ---- options -------------------------------------------------------------

function parseOptions(argv) {
  const options = {
    url: null, pid: null, clip: 'walk', fps: 60, window: 3, warmup: 0.5,
    levels: [50, 100, 200, 400, 800, 1600, 3200], formats: ['json', 'binary'], budget: 75,
  };
  for (let i = 0; i < argv.length; i += 2) {
    const [name, value] = [argv[i], argv[i + 1]];
    if (value === undefined) throw new Error(`${name} needs a value`);
    switch (name) {
      case '--url': options.url = value.replace(/\/$/, ''); break;
      case '--pid': options.pid = Number(value); break;
      case '--clip': options.clip = value; break;
      case '--fps': options.fps = Number(value); break;
      case '--window': options.window = Number(value); break;
      case '--warmup': options.warmup = Number(value); break;
      case '--levels': options.levels = value.split(',').map(Number); break;
      case '--formats': options.formats = value.split(','); break;
      case '--budget': options.budget = Number(value); break;
      default: throw new Error(`unknown option ${name}`);
    }
  }
  if (!options.url || !Number.isInteger(options.pid)) throw new Error('--url and --pid are required');
  if (!(options.fps > 0 && options.window > 0 && options.warmup >= 0)) throw new Error('bad --fps, --window or --warmup');
  if (!options.levels.every((n) => Number.isInteger(n) && n > 0)) throw new Error('bad --levels');
  if (!options.formats.every((f) => f === 'json' || f === 'binary')) throw new Error('bad --formats');
  return options;
}

// ---- the daemon's CPU time ---------------------------------------------------

const clockTicks = (() => {
  try {
    return Number(execFileSync('getconf', ['CLK_TCK']).toString().trim()) || 100;
  } catch {
    return 100;
  }
})();

// utime + stime of the process in seconds (fields 14 and 15 of
// /proc/PID/stat, counted after the parenthesised command name).
function cpuSeconds(pid) {
  const text = readFileSync(`/proc/${pid}/stat`, 'utf8');
  const fields = text.slice(text.lastIndexOf(')') + 2).split(' ');
  return (Number(fields[11]) + Number(fields[12])) / clockTicks;
}

// ---- one stream -------------------------------------------------------------

// Frames are not parsed beyond their clip time: JSON frames begin with
// {"type":"frame","clip":"…","t":T, binary ones carry t as f64 at byte 16.
const tPattern = /"t":(-?[0-9.eE+-]+)/;

class Stream {
  constructor(port, format, options, measure) {
    this.format = format;
    this.options = options;
    this.measure = measure; // {start, end} in performance.now() ms, set later
    this.origin = null;
    this.loops = 0;
    this.lastT = -Infinity;
    this.arrivals = []; // [due ms, arrival ms] of frames due in the window
    this.error = null;
    this.ws = new WebSocket(`ws://127.0.0.1:${port}/stream`, 'bvhd.v1', { perMessageDeflate: false });
    this.ws.on('message', (data, isBinary) => this.onMessage(data, isBinary));
    this.ws.on('error', (error) => { this.error ??= error.message; });
    this.ws.on('close', (code, reason) => {
      if (!this.closing) this.error ??= `closed by the server: ${code} ${reason}`;
    });
    this.opened = new Promise((resolve) => {
      this.ws.once('open', resolve);
      this.ws.once('close', resolve);
    });
    this.subscribed = new Promise((resolve) => { this.onSubscribed = resolve; });
  }

  subscribe() {
    this.ws.send(JSON.stringify({ type: 'subscribe', clip: this.options.clip, fps: this.options.fps, format: this.format }));
  }

  onMessage(data, isBinary) {
    const at = performance.now();
    let t;
    if (isBinary) {
      if (data.length < 24) return;
      t = data.readDoubleLE(16);
    } else {
      const head = data.subarray(0, 64).toString('latin1');
      if (!head.startsWith('{"type":"frame"')) {
        const message = JSON.parse(data.toString('utf8'));
        if (message.type === 'subscribed') {
          this.origin = at;
          this.duration = null;
          this.onSubscribed();
        } else if (message.type === 'error') this.error ??= `${message.code}: ${message.message}`;
        return;
      }
      t = Number(tPattern.exec(head)[1]);
    }
    if (this.origin === null) return;
    // unwrap the loop: t restarts at 0 after the clip's duration
    if (t < this.lastT - 1e-6) this.loops += 1;
    this.lastT = t;
    const due = this.origin + (t + this.loops * this.options.duration) * 1000;
    if (due >= this.measure.start && due < this.measure.end) this.arrivals.push([due, at]);
  }

  close() {
    this.closing = true;
    this.ws.terminate();
  }
}

// ---- one step: N streams in one format ------------------------------------------

async function runStep(port, format, count, options) {
  const measure = { start: Infinity, end: Infinity };
  const streams = [];
  // open in batches so the listen backlog is not the limit being measured
  for (let i = 0; i < count; i += 100) {
    const batch = [];
    for (let j = i; j < Math.min(count, i + 100); j++) batch.push(new Stream(port, format, options, measure));
    await Promise.all(batch.map((s) => s.opened));
    streams.push(...batch);
  }
  const refused = streams.filter((s) => s.ws.readyState !== WebSocket.OPEN);
  if (refused.length) {
    for (const s of streams) s.close();
    throw new Error(`${refused.length} of ${count} connections failed: ${refused[0].error}`);
  }
  for (const s of streams) s.subscribe();
  const all = Promise.all(streams.map((s) => s.subscribed));
  const subscribedInTime = await Promise.race([all.then(() => true), sleep(10000).then(() => false)]);
  if (!subscribedInTime) {
    for (const s of streams) s.close();
    throw new Error(`not every stream was subscribed within 10 s (N=${count})`);
  }
  const lastOrigin = Math.max(...streams.map((s) => s.origin));
  measure.start = lastOrigin + options.warmup * 1000;
  measure.end = measure.start + options.window * 1000;
  await sleep(Math.max(0, measure.start - performance.now()));
  const cpuBefore = cpuSeconds(options.pid);
  const clientBefore = process.cpuUsage();
  const wallBefore = performance.now();
  await sleep(Math.max(0, measure.end - performance.now()));
  const cpuAfter = cpuSeconds(options.pid);
  const client = process.cpuUsage(clientBefore);
  const wall = (performance.now() - wallBefore) / 1000;
  await sleep(500); // grace for frames due at the end of the window
  for (const s of streams) s.close();

  const interval = 1000 / options.fps;
  const expected = Math.round(count * options.fps * options.window);
  let received = 0;
  let onTime = 0;
  const lateness = [];
  for (const s of streams) {
    for (const [due, at] of s.arrivals) {
      received++;
      const late = at - due;
      if (late <= interval) onTime++;
      lateness.push(late);
    }
  }
  lateness.sort((a, b) => a - b);
  const errors = streams.filter((s) => s.error).map((s) => s.error);
  await sleep(300); // let the server close the connections before the next step
  return {
    format, count, expected, received, onTime,
    onTimeShare: onTime / expected,
    p99Late: lateness.length ? lateness[Math.min(lateness.length - 1, Math.floor(lateness.length * 0.99))] : NaN,
    serverCpu: cpuAfter - cpuBefore,
    clientCpu: (client.user + client.system) / 1e6,
    wall,
    errors,
  };
}

// ---- report -------------------------------------------------------------------

const pad = (value, width) => String(value).padStart(width);

function printHeader(options) {
  console.log(`bench_stream: ${options.fps} fps streams of '${options.clip}' (${options.clipFps} fps clip${options.fps > options.clipFps ? ', in-between frames interpolated' : ''}), ` +
    `${options.window} s measured per step after ${options.warmup} s of warm-up`);
  console.log(`note: this load client runs on the same ${os.availableParallelism()} cores as bvhd (pid ${options.pid}); ` +
    'its CPU share is shown and limits what can be measured.');
  console.log('on time = arrival <= origin + t + 1 frame interval (origin: arrival of the "subscribed" reply); ' +
    'on-time % is over the frames expected, so skipped frames count as late.');
  console.log('srv CPU% / client CPU%: share of one core over the window (the stream has one service thread, ' +
    'so about 100 % is its ceiling); "-bound" marks 90 % and more.');
  console.log(`${'format'.padEnd(7)}${pad('N', 6)}${pad('expected', 10)}${pad('received', 10)}${pad('on-time%', 10)}` +
    `${pad('p99 late ms', 13)}${pad('srv CPU%', 10)}${pad('srv ms/1k fr', 14)}${pad('vs first N', 12)}${pad('client CPU%', 13)}`);
}

function printRow(row, baseline) {
  const perThousand = row.received ? (row.serverCpu * 1000) / (row.received / 1000) : NaN;
  row.perThousand = perThousand;
  const ratio = baseline ? perThousand / baseline.perThousand : 1;
  console.log(`${row.format.padEnd(7)}${pad(row.count, 6)}${pad(row.expected, 10)}${pad(row.received, 10)}` +
    `${pad((row.onTimeShare * 100).toFixed(2), 10)}${pad(row.p99Late.toFixed(1), 13)}` +
    `${pad(((row.serverCpu / row.wall) * 100).toFixed(0), 10)}${pad(perThousand.toFixed(2), 14)}` +
    `${pad(`${ratio.toFixed(2)}x`, 12)}${pad(((row.clientCpu / row.wall) * 100).toFixed(0), 13)}` +
    (row.serverCpu / row.wall >= 0.9 ? '  server-bound' : '') +
    (row.clientCpu / row.wall >= 0.9 ? '  client-bound' : '') +
    (row.errors.length ? `  (${row.errors.length} stream errors, e.g. ${row.errors[0]})` : ''));
}

async function main() {
  const options = parseOptions(process.argv.slice(2));
  const started = performance.now();
  const info = await (await fetch(`${options.url}/stream-info`, { signal: AbortSignal.timeout(5000) })).json();
  const clip = await (await fetch(`${options.url}/clips/${options.clip}`, { signal: AbortSignal.timeout(5000) })).json();
  if (!info.port || !clip.frames) throw new Error(`no stream or no clip '${options.clip}' at ${options.url}`);
  options.duration = clip.duration;
  options.clipFps = clip.fps;
  cpuSeconds(options.pid); // fails early when the pid is wrong
  printHeader(options);
  const best = {};
  const rows = [];
  for (const format of options.formats) {
    let baseline = null;
    best[format] = null;
    for (const count of options.levels) {
      // a step costs about warm-up + window + 1 s, plus connecting
      const stepCost = options.warmup + options.window + 1.5 + count / 1000;
      const spent = (performance.now() - started) / 1000;
      const remainingFormats = options.formats.length - options.formats.indexOf(format) - 1;
      if (spent + stepCost + remainingFormats * (options.warmup + options.window + 1.5) > options.budget) {
        console.log(`${format.padEnd(7)}${pad(count, 6)}  not run: the ${options.budget} s budget would be exceeded`);
        break;
      }
      let row = await runStep(info.port, format, count, options);
      printRow(row, baseline);
      rows.push(row);
      baseline ??= row;
      if (row.onTimeShare < 0.99) {
        console.log(`${format.padEnd(7)}${pad(count, 6)}  again:`);
        row = await runStep(info.port, format, count, options);
        printRow(row, baseline);
        rows.push(row);
      }
      if (row.onTimeShare >= 0.99) best[format] = count;
      else break;
    }
  }
  for (const json of rows.filter((r) => r.format === 'json' && r.onTimeShare >= 0.99)) {
    const binary = rows.find((r) => r.format === 'binary' && r.count === json.count);
    if (binary) {
      console.log(`server CPU per frame at N=${json.count}: json / binary = ${(json.perThousand / binary.perThousand).toFixed(2)}x`);
    }
  }
  for (const format of options.formats) {
    console.log(`largest N with >= 99 % of frames on time, ${format}: ${best[format] ?? `none (under 99 % at N=${options.levels[0]})`}` +
      `${best[format] === options.levels.at(-1) ? ' (the last level: the limit is higher)' : ''}`);
  }
  console.log(`total ${((performance.now() - started) / 1000).toFixed(1)} s`);
  // The machine-readable last line (bench/README.md, "The stream SUMMARY line"): per
  // format, the largest N that held >= 99 % on time (0: none did) and the server CPU ms
  // per 1000 frames at that N (at the first N measured when none held; nan: none measured).
  const summary = {};
  for (const format of ['json', 'binary']) {
    const held = rows.find((r) => r.format === format && r.count === best[format]);
    const row = held ?? rows.find((r) => r.format === format);
    summary[format] = { streams: best[format] ?? 0, cpu: row && Number.isFinite(row.perThousand) ? row.perThousand.toFixed(2) : 'nan' };
  }
  console.log(`SUMMARY stream json_streams=${summary.json.streams} binary_streams=${summary.binary.streams} ` +
    `json_cpu_ms_per_1000=${summary.json.cpu} binary_cpu_ms_per_1000=${summary.binary.cpu}`);
}

main().catch((error) => {
  console.error(`bench_stream: ${error.message}`);
  process.exit(1);
});
