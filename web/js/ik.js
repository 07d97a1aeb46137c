// ik.js - IK mode: the chain (start and end joints), the target handle
// and its drag on a camera-facing plane, the live solve (stream `ik`
// messages, or POST /ik when the pose does not come from the stream), the
// plot of the error after each iteration, and the solver comparison grid.
//
// The target is kept in the root joint's frame (the API's space "root"), so
// it travels with a walking body; the handle is drawn at its world position
// in the pose drawn last + the display offset of the pose.

import { solveIk } from './api.js';
import { quat, rayPlane, raySphere, vec3 } from './math.js';

export const SOLVERS = ['ccd', 'fabrik', 'dls', 'two_bone'];
export const COMPARE_SOLVERS = ['ccd', 'fabrik', 'dls'];
export const COMPARE_ITERATIONS = [5, 10, 20, 50];
export const DEFAULT_ITERATIONS = 20;  // the server's default max_iterations
export const MAX_ITERATIONS = 10000;   // the most the server accepts
const STREAM_INTERVAL_MS = 1000 / 30; // ik messages: ~30/s (the server allows 200/s)
const TRACE_INTERVAL_MS = 150;        // POST /ik for the trace: ~6/s, one at a time

// The IK part of the page state.
export function createIkState() {
  return {
    enabled: false,
    start: null,         // joint names
    end: null,
    solver: 'ccd',
    maxIterations: DEFAULT_ITERATIONS, // the budget of the live solve
    pickSlot: 'start',   // which joint the next click on the skeleton sets
    target: null,        // [x, y, z] clip (world) space in the pose drawn last, null until placed
    rootTarget: null,    // the same point in the root joint's frame: what is solved for
    humanLimits: true,   // "limits": "human" (the server's default), else "none"
    chainLength: null,   // sum of the chain's bone lengths in the pose drawn last
    startDistance: null, // |start joint − target|: beyond chainLength is out of reach
    endPosition: null,   // the end joint in the last drawn pose (clip space)
    distance: null,      // |endPosition − target|
    reached: null,
    error: null,
    iterations: null,
    trace: [],           // error after each iteration (the stream's ik result, or POST /ik's)
    tolerance: null,     // 1e-3 × the chain's length (the server's default)
    message: '',         // the last IK error from the server
    dragging: false,
    messagesSent: 0,     // stream ik messages
    requestsSent: 0,     // POST /ik
    comparison: { running: false, rows: [], error: '', context: null }, // context: what it was run for
  };
}

// A default chain for a skeleton: a (left) hand or wrist and three joints
// up from it, else the deepest leaf. names, parents: per joint.
export function defaultChain(names, parents) {
  const depth = (j) => {
    let d = 0;
    for (let p = parents[j]; p >= 0; p = parents[p]) d++;
    return d;
  };
  let best = -1, bestScore = -Infinity;
  names.forEach((name, j) => {
    let score = 0;
    if (/hand|wrist/i.test(name)) score += 4;
    if (/left/i.test(name) || /^l[A-Z_]/.test(name)) score += 1;
    if (/finger|thumb|index|middle|ring|pinky/i.test(name)) score -= 6;
    if (/_end$/.test(name)) score += 0.5;
    score += depth(j) * 0.01;
    if (score > bestScore) {
      bestScore = score;
      best = j;
    }
  });
  if (bestScore < 4) {
    // no hand: the deepest joint
    best = 0;
    names.forEach((_, j) => { if (depth(j) > depth(best)) best = j; });
  }
  let start = best;
  for (let k = 0; k < 3 && parents[start] >= 0; k++) start = parents[start];
  return { start: names[start], end: names[best] };
}

// Run `task()` (async) when asked, at most once per interval and never
// twice at a time; a request that arrives meanwhile runs once afterwards.
function createThrottle(task, intervalMs) {
  let pending = false, running = false, last = -Infinity, timer = 0;
  const pump = () => {
    if (!pending || running || timer) return;
    const wait = last + intervalMs - performance.now();
    if (wait > 0) {
      timer = setTimeout(() => { timer = 0; pump(); }, wait);
      return;
    }
    pending = false;
    running = true;
    last = performance.now();
    Promise.resolve().then(task).catch(() => {}).finally(() => {
      running = false;
      pump();
    });
  };
  return {
    request() { pending = true; pump(); },
    cancel() { pending = false; clearTimeout(timer); timer = 0; },
  };
}

// Joint indices on the tree path from a to b (both included), in order.
export function chainIndices(parents, a, b) {
  if (a < 0 || b < 0) return [];
  const up = (j) => {
    const path = [];
    for (let k = j; k >= 0; k = parents[k]) path.push(k);
    return path;
  };
  const fromA = up(a), fromB = up(b);
  const common = fromA.find((j) => fromB.includes(j));
  if (common === undefined) return [];
  return [...fromA.slice(0, fromA.indexOf(common) + 1), ...fromB.slice(0, fromB.indexOf(common)).reverse()];
}

// The IK controller: the IK half of the state module's actions (only the
// state module calls it; it writes state.ik and nothing else).
//   state: the page state (reads state.clip, state.transport; writes state.ik)
//   source: the frame source (setIk/clearIk)
//   hooks: {changed(), poseOverride(frame | null), displayOffset(), view(), pause()}
//
// The target lives in the BODY root's frame (the API's "space": "root":
// state.clip.follow, the server's body root, e.g. Hips under a still
// reference root):
// ik.rootTarget is what is sent, ik.target its world position in the pose
// drawn last, so a target dragged beside the hand walks with the body.
export function createIkController(state, source, hooks) {
  const ik = state.ik;
  let dragPlane = null; // {point, normal, grab} in display space
  let root = { position: [0, 0, 0], orientation: [0, 0, 0, 1] }; // the body root's, in the pose drawn last

  const jointIndex = (name) => (state.clip ? state.clip.names.indexOf(name) : -1);
  const conjugate = (q) => [-q[0], -q[1], -q[2], q[3]];
  const toWorld = (local) => vec3.add(root.position, quat.rotateVec3(root.orientation, local));
  const toRoot = (world) => Array.from(quat.rotateVec3(conjugate(root.orientation), vec3.subtract(world, root.position)));

  // Where the pose being solved comes from, as POST /ik fields.
  const poseFields = () => {
    if (state.transport.rest) return { rest: true };
    if (!source.supportsIk) return { frame: Math.max(0, state.transport.frame) };
    return { t: state.transport.t, loop: state.transport.loop };
  };
  // The pose comes from the HTTP solve rather than the stream's frames.
  const solvedOverHttp = () => state.transport.rest || !source.supportsIk;

  const request = () => {
    const body = {
      start: ik.start, end: ik.end, target: Array.from(ik.rootTarget), space: 'root',
      solver: ik.solver, iterations: ik.maxIterations,
    };
    if (!ik.humanLimits) body.limits = 'none';
    return body;
  };

  const clearReadout = () => {
    ik.reached = ik.error = ik.iterations = null;
    ik.trace = [];
  };
  const clearComparison = () => {
    if (ik.comparison.running) return;
    if (ik.comparison.rows.length || ik.comparison.error || ik.comparison.context) {
      ik.comparison = { running: false, rows: [], error: '', context: null };
    }
  };

  const streamThrottle = createThrottle(() => {
    if (!ik.enabled || !ik.rootTarget || solvedOverHttp()) return;
    if (source.setIk(request())) ik.messagesSent++;
  }, STREAM_INTERVAL_MS);

  // POST /ik: only when the stream does not solve the pose shown (rest
  // pose, HTTP fallback); the stream's frames carry their own trace.
  let solveKey = '';
  const httpThrottle = createThrottle(async () => {
    if (!ik.enabled || !ik.rootTarget || !state.clip || !solvedOverHttp()) return;
    const clipId = state.clip.id;
    const body = { clip: clipId, ...request(), ...poseFields() };
    const key = JSON.stringify(body);
    ik.requestsSent++;
    try {
      const result = await solveIk(body);
      if (!state.clip || state.clip.id !== clipId || !ik.enabled || !solvedOverHttp()) return;
      solveKey = key;
      ik.trace = result.trace || [];
      ik.tolerance = result.tolerance;
      ik.message = '';
      ik.reached = result.reached;
      ik.error = result.error;
      ik.iterations = result.iterations;
      hooks.poseOverride(result.frame);
    } catch (error) {
      if (!state.clip || state.clip.id !== clipId) return;
      solveKey = key; // the same request would fail again: wait for a change
      ik.message = `POST /ik ${error.status || ''}: ${error.message}`;
      clearReadout();
      hooks.poseOverride(null);
    }
    hooks.changed();
  }, TRACE_INTERVAL_MS);

  const send = () => {
    if (!ik.enabled || !ik.rootTarget) return;
    ik.message = '';
    if (solvedOverHttp()) httpThrottle.request();
    else streamThrottle.request();
  };

  const api = {
    // Turn IK mode on or off; on, the target starts at the end joint.
    setEnabled(on) {
      ik.enabled = on;
      ik.message = '';
      if (!on) {
        streamThrottle.cancel();
        httpThrottle.cancel();
        source.clearIk();
        hooks.poseOverride(null);
        ik.target = ik.rootTarget = null;
        clearReadout();
        ik.comparison = { running: false, rows: [], error: '', context: null };
      } else {
        api.resetTarget();
      }
      hooks.changed();
    },

    // A new clip: keep the chain when its joints exist there, else the default.
    clipChanged() {
      const clip = state.clip;
      if (!clip) return;
      if (jointIndex(ik.start) < 0 || jointIndex(ik.end) < 0) {
        const chain = defaultChain(clip.names, clip.parents);
        ik.start = chain.start;
        ik.end = chain.end;
      }
      ik.target = ik.rootTarget = null;
      clearReadout();
      ik.comparison = { running: false, rows: [], error: '', context: null };
      solveKey = '';
    },

    setChain(start, end) {
      if (start === ik.start && end === ik.end) return;
      ik.start = start;
      ik.end = end;
      clearComparison();
      if (ik.enabled) api.resetTarget();
      hooks.changed();
    },

    setSolver(solver) {
      ik.solver = solver;
      clearReadout();
      send();
      hooks.changed();
    },

    setHumanLimits(on) {
      ik.humanLimits = on;
      clearComparison();
      send();
      hooks.changed();
    },

    // The live solve's iteration budget: a whole number in 1..MAX_ITERATIONS
    // (anything else is ignored and the field shows the budget again).
    setMaxIterations(count) {
      if (Number.isInteger(count) && count >= 1 && count <= MAX_ITERATIONS) {
        ik.maxIterations = count;
        send();
      }
      hooks.changed();
    },

    // A click on joint index j in IK mode sets the start or the end.
    pickJoint(j) {
      const name = state.clip.names[j];
      if (ik.pickSlot === 'start') {
        api.setChain(name, ik.end);
        ik.pickSlot = 'end';
      } else {
        api.setChain(ik.start, name);
        ik.pickSlot = 'start';
      }
      hooks.changed();
    },

    // Put the target back on the end joint of the pose drawn next.
    resetTarget() {
      ik.target = ik.rootTarget = null;
      clearReadout();
      hooks.poseOverride(null);
      source.clearIk();
      hooks.changed();
    },

    // After each drawn pose (clip-space positions and orientations, the
    // frame number or -1): follow the body root, place a pending target, track
    // the end joint, and keep the HTTP solve current.
    poseDrawn(positions, orientations, frame) {
      if (!ik.enabled || !state.clip) return;
      const end = jointIndex(ik.end), start = jointIndex(ik.start);
      if (end < 0 || !positions[end]) return;
      const body = positions[state.clip.follow] ? state.clip.follow : 0;
      root = { position: Array.from(positions[body]), orientation: orientations ? Array.from(orientations[body]) : [0, 0, 0, 1] };
      ik.endPosition = Array.from(positions[end]);
      const chain = chainIndices(state.clip.parents, start, end);
      let length = 0;
      for (let k = 1; k < chain.length; k++) length += vec3.distance(positions[chain[k - 1]], positions[chain[k]]);
      ik.chainLength = length;
      if (!solvedOverHttp() || ik.tolerance == null) ik.tolerance = 1e-3 * length; // the server's default
      if (!ik.rootTarget) {
        ik.rootTarget = toRoot(positions[end]);
        send();
      }
      ik.target = Array.from(toWorld(ik.rootTarget));
      ik.distance = vec3.distance(ik.endPosition, ik.target);
      ik.startDistance = start >= 0 ? vec3.distance(positions[start], ik.target) : null;
      const context = ik.comparison.context;
      if (context && (context.frame !== frame || context.rest !== state.transport.rest)) clearComparison();
      if (solvedOverHttp()) {
        const key = JSON.stringify({ clip: state.clip.id, ...request(), ...poseFields() });
        if (key !== solveKey) httpThrottle.request();
      }
    },

    // Results carried by a stream frame: its solve, or none (IK is off on
    // the server after a failure: the readout clears).
    frameReceived(message) {
      if (!ik.enabled || solvedOverHttp()) return;
      if (!message.ik) {
        if (ik.rootTarget && ik.messagesSent > 0) clearReadout();
        return;
      }
      ik.reached = message.ik.reached;
      ik.error = message.ik.error;
      ik.iterations = message.ik.iterations;
      ik.trace = message.ik.trace || [];
    },

    // An error message from the stream: IK is off on the server until the
    // next ik message, and the readout shows nothing of an earlier solve.
    streamError(message) {
      if (!ik.enabled) return;
      ik.message = `stream: ${message.message}`;
      clearReadout();
    },

    // The handle in display space: {center, radius} or null.
    handle() {
      if (!ik.enabled || !ik.target || !state.clip) return null;
      return { center: vec3.add(ik.target, hooks.displayOffset()), radius: state.clip.scale.handleRadius };
    },

    // Is the ray on the handle? (a little generous for fingers)
    hitHandle(ray) {
      const handle = api.handle();
      return !!handle && raySphere(ray, handle.center, handle.radius * 1.6) >= 0;
    },

    // Start a drag with the ray under the pointer: the plane faces the
    // camera and passes through the handle.
    beginDrag(ray) {
      const handle = api.handle();
      if (!handle) return false;
      const view = hooks.view();
      const normal = vec3.normalize(vec3.subtract(view.eye, handle.center));
      const distance = rayPlane(ray, handle.center, normal);
      const hit = distance >= 0 ? vec3.addScaled(ray.origin, ray.direction, distance) : vec3.copy(handle.center);
      dragPlane = { point: vec3.copy(handle.center), normal, grab: vec3.subtract(handle.center, hit) };
      ik.dragging = true;
      hooks.changed();
      return true;
    },

    // Move the target to where the ray crosses the drag plane.
    dragTo(ray) {
      if (!dragPlane || !ray) return;
      const distance = rayPlane(ray, dragPlane.point, dragPlane.normal);
      if (distance < 0) return;
      const point = vec3.addScaled(ray.origin, ray.direction, distance);
      vec3.add(point, dragPlane.grab, point);
      vec3.subtract(point, hooks.displayOffset(), point);
      ik.target = Array.from(point);
      ik.rootTarget = toRoot(point);
      clearComparison();
      send();
      hooks.changed();
    },

    endDrag() {
      dragPlane = null;
      ik.dragging = false;
      send();
      hooks.changed();
    },

    // The comparison grid: every solver × iteration budget on the current
    // chain, target and pose (playback pauses: a comparison is of one
    // pose), one POST /ik at a time. The table says what it was run for.
    async runComparison() {
      if (!state.clip || !ik.rootTarget || ik.comparison.running) return;
      hooks.pause();
      const context = {
        frame: state.transport.rest ? -1 : state.transport.frame, rest: state.transport.rest,
        t: state.transport.t, target: Array.from(ik.target), tolerance: ik.tolerance,
        chain: chainIndices(state.clip.parents, jointIndex(ik.start), jointIndex(ik.end)).map((j) => state.clip.names[j]),
        chainLength: ik.chainLength, startDistance: ik.startDistance,
        limits: ik.humanLimits ? 'human' : 'none',
      };
      const comparison = { running: true, rows: [], error: '', context };
      ik.comparison = comparison;
      hooks.changed();
      const base = { clip: state.clip.id, ...request(), ...(state.transport.rest ? { rest: true } : { frame: Math.max(0, context.frame) }) };
      try {
        for (const solver of COMPARE_SOLVERS) {
          for (const iterations of COMPARE_ITERATIONS) {
            const result = await solveIk({ ...base, solver, iterations });
            ik.requestsSent++;
            if (ik.comparison !== comparison) return;
            context.tolerance = result.tolerance;
            comparison.rows.push({
              solver,
              iterationsAllowed: iterations,
              iterationsUsed: result.iterations,
              error: result.error,
              reached: result.reached,
              elapsedUs: result.elapsed_us,
            });
            hooks.changed();
          }
        }
      } catch (error) {
        comparison.error = `${error.status || ''} ${error.message}`.trim();
      }
      comparison.running = false;
      hooks.changed();
    },
  };
  return api;
}

// ---- the trace plot and the comparison table -----------------------------

// Draw the error after each iteration on a 2D canvas (log scale).
export function drawTrace(canvas, trace, tolerance) {
  const ratio = window.devicePixelRatio || 1;
  const width = Math.max(1, Math.round(canvas.clientWidth * ratio));
  const height = Math.max(1, Math.round(canvas.clientHeight * ratio));
  if (canvas.width !== width || canvas.height !== height) {
    canvas.width = width;
    canvas.height = height;
  }
  const g = canvas.getContext('2d');
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  const w = canvas.clientWidth, h = canvas.clientHeight;
  g.clearRect(0, 0, w, h);
  g.font = '11px system-ui, sans-serif';
  g.fillStyle = '#8b93a1';
  const left = 38, right = 8, top = 8, bottom = 18;
  if (!trace || trace.length === 0) {
    g.fillText('no trace yet: drag the handle', left, h / 2);
    return;
  }
  const logs = trace.map((e) => Math.log10(Math.max(e, 1e-9)));
  let lo = Math.min(...logs), hi = Math.max(...logs);
  if (tolerance > 0) lo = Math.min(lo, Math.log10(tolerance));
  lo = Math.floor(lo);
  hi = Math.ceil(hi);
  if (hi - lo < 1) hi = lo + 1;
  const x = (i) => left + (trace.length === 1 ? 0.5 : i / (trace.length - 1)) * (w - left - right);
  const y = (log) => top + (1 - (log - lo) / (hi - lo)) * (h - top - bottom);
  // decades
  g.strokeStyle = '#2c323c';
  g.lineWidth = 1;
  for (let d = lo; d <= hi; d++) {
    g.beginPath();
    g.moveTo(left, y(d));
    g.lineTo(w - right, y(d));
    g.stroke();
    g.fillText(`1e${d}`, 2, y(d) + 4);
  }
  if (tolerance > 0) {
    g.strokeStyle = '#3f7f5a';
    g.setLineDash([4, 3]);
    g.beginPath();
    g.moveTo(left, y(Math.log10(tolerance)));
    g.lineTo(w - right, y(Math.log10(tolerance)));
    g.stroke();
    g.setLineDash([]);
  }
  g.strokeStyle = '#f0883e';
  g.lineWidth = 1.5;
  g.beginPath();
  logs.forEach((log, i) => (i ? g.lineTo(x(i), y(log)) : g.moveTo(x(i), y(log))));
  g.stroke();
  g.fillStyle = '#f0883e';
  logs.forEach((log, i) => {
    g.beginPath();
    g.arc(x(i), y(log), 2.2, 0, 2 * Math.PI);
    g.fill();
  });
  g.fillStyle = '#8b93a1';
  g.textAlign = 'right';
  g.fillText(`${trace.length} iteration${trace.length === 1 ? '' : 's'}, error (log scale)`, w - right, h - 4);
  g.textAlign = 'left';
}

const format = (value, digits = 4) =>
  typeof value === 'number' && isFinite(value) ? Number(value.toPrecision(digits)).toString() : '–';

// Fill a <tbody> with the comparison rows (rebuilt only when they change).
const shown = new WeakMap(); // tbody → the rows it shows, as JSON

export function renderComparison(tbody, rows) {
  const key = JSON.stringify(rows);
  if (shown.get(tbody) === key) return;
  shown.set(tbody, key);
  tbody.replaceChildren(...rows.map((row) => {
    const tr = document.createElement('tr');
    const cells = [row.solver, row.iterationsAllowed, row.iterationsUsed, format(row.error),
      row.reached ? 'yes' : 'no', format(row.elapsedUs, 3)];
    for (const value of cells) {
      const td = document.createElement('td');
      td.textContent = String(value);
      tr.appendChild(td);
    }
    if (row.reached) tr.classList.add('reached');
    return tr;
  }));
}
