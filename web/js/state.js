// state.js - the viewer's state and the only code that changes it: the
// clip list and the clip in view, the frame source, the transport, the
// camera's framing, the selection, IK (through ik.js's controller) and
// uploads (through upload.js's uploader). Everything else reads `state`
// and calls `actions`; onChange(fn) says when to draw again.

import * as api from './api.js';
import { measureClip } from './bones.js';
import { createCamera, frameScene, setFollow } from './camera.js';
import { createIkController, createIkState } from './ik.js';
import { vec3 } from './math.js';
import { createFrameSource, streamUrlOf } from './stream.js';
import { createUploadState, createUploader } from './upload.js';

export const MIN_SPEED = 0.1;  // |speed|, clip seconds per second
export const MAX_SPEED = 4;
export const SPEED_STEPS = [0.1, 0.25, 0.5, 1, 2, 4]; // slower / faster
const ZERO = Object.freeze([0, 0, 0]);

// Seconds per frame, as exactly as the rounded numbers of GET /clips allow:
// a whole fps (30.0) is exact, else the printed frame_time is.
function frameTimeOf(summary) {
  const fps = summary.fps;
  if (fps > 0 && Math.abs(fps - Math.round(fps)) < 1e-9) return 1 / Math.round(fps);
  return summary.frame_time;
}

export function boundsOf(positions, offset = ZERO) {
  const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
  for (const p of positions) {
    for (let i = 0; i < 3; i++) {
      min[i] = Math.min(min[i], p[i] + offset[i]);
      max[i] = Math.max(max[i], p[i] + offset[i]);
    }
  }
  return { min, max };
}

function unionBounds(list) {
  const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
  for (const b of list) {
    for (let i = 0; i < 3; i++) {
      min[i] = Math.min(min[i], b.min[i]);
      max[i] = Math.max(max[i], b.max[i]);
    }
  }
  return { min, max };
}

// The body of a rig and the reference joints that only carry it.
//   info: GET /clips/{id} (joints, and "body": the server's body root)
// Returns {follow: the joint the camera follows and IK's space "root" is
// the frame of, hidden: [joints not drawn]}. The body root is the server's
// (src/core/rig.h, rig_body_root: the humanoid map's hips, else the child
// of a still reference root, else the root), so the page and the API agree
// on it. The hidden joints are the body's ancestors when each has that one
// child only (a reference root, not a part of the body).
export function rigOf(info) {
  const joints = info.joints;
  const children = joints.map(() => 0);
  joints.forEach((j) => { if (j.parent >= 0) children[j.parent]++; });
  const body = typeof info.body === 'string' ? joints.findIndex((j) => j.name === info.body) : -1;
  const hidden = [];
  for (let j = body >= 0 ? joints[body].parent : -1; j >= 0; j = joints[j].parent) {
    if (children[j] !== 1) return { follow: body, hidden: [] };
    hidden.push(j);
  }
  return { follow: Math.max(0, body), hidden };
}

// Create the state and its actions.
//   env: {forceHttp, askToken(): Promise<string | null>}
export function createStore(env) {
  const state = {
    clips: [],            // GET /clips
    streamInfo: null,     // {port, path, protocol, url} from GET /clips (or GET /stream-info)
    uploadsEnabled: false,// GET /clips "uploads": the server has an admin token
    clipId: null,
    // {id, names, parents, endSites, frameCount, frameTime, fps, height, rest,
    //  restOrientations, scale, follow, hidden, motionBounds}
    clip: null,
    connection: { kind: 'none', connected: false, detail: 'starting' },
    connected: false,     // the WebSocket stream is in use
    transport: { playing: true, frame: 0, t: 0, speed: 1, loop: true, rest: false },
    pose: null,           // the last frame message received
    override: null,       // a pose solved by POST /ik, shown instead of the frame (rest pose, HTTP fallback)
    restOffset: [0, 0, 0],// the rest pose is drawn standing on the ground where the body was
    // what was drawn last (references, not copies): positions, orientations, frame, t, offset, count, clip
    drawn: { positions: null, orientations: null, frame: -1, t: 0, offset: [0, 0, 0], count: 0, clip: null },
    stats: { framesDrawn: 0, framesReceived: 0, fps: 0, dropped: 0, superseded: 0, skipped: 0 },
    selection: { hover: -1, selected: -1 },
    followCamera: false,
    body: { enabled: false }, // the skinned mesh (web/js/body.js) drawn around the bones
    panelOpen: true,      // the side panel, a sheet on narrow screens
    help: false,          // the keyboard shortcuts list
    ik: createIkState(),
    upload: createUploadState(),
    view: { viewProjection: null, inverseViewProjection: null, eye: null, cssWidth: 0, cssHeight: 0 },
    error: '',
    ready: false,         // a pose has been drawn
  };
  const camera = createCamera();
  const listeners = [];
  const changed = () => { for (const fn of listeners) fn(); };
  let posePending = false;   // a received frame not drawn yet
  let expectJump = true;     // the next frame may jump (subscribe, seek, speed)
  let lastFrameSeen = null;  // {clip, frame} of the previous received frame
  let clipToken = 0;
  let errorTimer = 0;

  function showError(text) {
    state.error = text;
    clearTimeout(errorTimer);
    errorTimer = setTimeout(() => { state.error = ''; changed(); }, 8000);
  }

  // The pose to draw now: {positions, orientations, flat?, offset, frame}, or null.
  function displayedPose() {
    const tr = state.transport;
    const useOverride = state.override && (tr.rest || !source.supportsIk);
    if (tr.rest && state.clip) {
      const pose = useOverride ? state.override : { positions: state.clip.rest, orientations: state.clip.restOrientations };
      return { ...pose, offset: state.restOffset, frame: -1 };
    }
    if (!state.pose) return null;
    const pose = useOverride ? state.override : state.pose;
    return { positions: pose.positions, orientations: pose.orientations, flat: pose.flat, offset: ZERO, frame: state.pose.frame };
  }
  const bodyPoint = (pose) => vec3.add(pose.positions[state.clip.follow] || pose.positions[0], pose.offset);

  // ---- the frame source ------------------------------------------------------

  const source = createFrameSource({
    forceHttp: env.forceHttp,
    streamUrl: async () => {
      let info = state.streamInfo;
      if (!info) info = await api.streamInfo();
      return streamUrlOf(info, location);
    },
  }, {
    onFrame(message) {
      const stats = state.stats;
      stats.framesReceived++;
      if (posePending && !document.hidden) stats.superseded++; // a hidden page draws nothing
      // frames the server skipped: at speed s the frame number advances by
      // about max(|s|, 1) per message, in the direction of play
      if (!expectJump && lastFrameSeen && lastFrameSeen.clip === message.clip && state.transport.playing) {
        const step = (message.frame - lastFrameSeen.frame) * Math.sign(state.transport.speed);
        const expected = Math.max(1, Math.abs(state.transport.speed));
        if (step > 0) stats.skipped += Math.max(0, Math.round(step / expected) - 1);
      }
      stats.dropped = stats.superseded + stats.skipped;
      expectJump = false;
      lastFrameSeen = { clip: message.clip, frame: message.frame };
      state.pose = message;
      posePending = true;
      if (!state.transport.rest) {
        state.transport.t = message.t;
        state.transport.frame = message.frame;
      }
      ik.frameReceived(message);
      changed();
    },
    onStatus(status) {
      const kindChanged = status.kind !== state.connection.kind;
      state.connection = status;
      state.connected = status.connected;
      if (kindChanged) {
        state.override = null;
        expectJump = true;
      }
      changed();
    },
    onAck(message) {
      if (message.clip !== state.clipId || !['pause', 'resume', 'seek', 'speed'].includes(message.of)) return;
      if (!state.transport.rest) state.transport.playing = !message.paused;
    },
    onEnd() {
      state.transport.playing = false;
      changed();
    },
    onError(message) {
      if (state.ik.enabled && /ik|joint|chain|solve/i.test(message.message)) ik.streamError(message);
      else showError(`stream: ${message.message}`);
      changed();
    },
  });

  // ---- IK and uploads --------------------------------------------------------

  const ik = createIkController(state, source, {
    changed,
    poseOverride(frame) {
      state.override = frame ? { positions: frame.positions, orientations: frame.orientations } : null;
      changed();
    },
    displayOffset: () => (state.transport.rest ? state.restOffset : ZERO),
    view: () => state.view,
    // pause on the frame shown (frames already on their way land before the seek's)
    pause: () => {
      if (!state.transport.playing) return;
      actions.togglePlay();
      if (!state.transport.rest) actions.seekFrame(state.transport.frame);
    },
  });

  const uploader = createUploader(state, {
    changed,
    askToken: env.askToken,
    uploadsEnabled: () => state.uploadsEnabled,
    async uploaded(info, id) {
      await refreshClips();
      await selectClip(id);
    },
  });

  // ---- clips -----------------------------------------------------------------

  // Place the camera for the clip: the whole motion when it stays within a
  // small area, else the pose given with the follow camera on (when choose
  // is true: a new clip; reset keeps the choice).
  function frameView(pose, choose) {
    const clip = state.clip;
    const motion = clip.motionBounds;
    const travel = motion ? Math.max(motion.max[0] - motion.min[0], motion.max[2] - motion.min[2]) : 0;
    const stays = motion && travel <= clip.scale.size * 1.5 && !state.transport.rest;
    if (choose) state.followCamera = !stays;
    if (stays && !state.followCamera) frameScene(camera, motion, clip.scale.size);
    else frameScene(camera, boundsOf(pose.positions, pose.offset), clip.scale.size);
    setFollow(camera, state.followCamera, bodyPoint(pose));
  }

  async function refreshClips() {
    const list = await api.listClips();
    state.clips = list.clips;
    state.uploadsEnabled = list.uploads === true;
    if (list.stream) state.streamInfo = list.stream;
    changed();
    return list;
  }

  // Load a clip's skeleton and sizes, then play it from the start.
  async function selectClip(id) {
    const token = ++clipToken;
    try {
      const summary = state.clips.find((c) => c.id === id);
      const [info, rest] = await Promise.all([api.clipInfo(id), api.clipRest(id)]);
      const frames = info.frames;
      const step = Math.max(1, Math.ceil(frames / 40));
      const samples = frames > 0 ? (await api.clipFrames(id, 0, frames, step)).frames : [];
      if (token !== clipToken) return;
      const rig = rigOf(info);
      const hidden = new Set(rig.hidden);
      const shown = (positions) => positions.filter((_, j) => !hidden.has(j));
      const scale = measureClip(shown(rest.positions), samples.map((f) => shown(f.positions)));
      state.clip = {
        id,
        names: info.joints.map((j) => j.name),
        parents: info.joints.map((j) => j.parent),
        endSites: info.joints.map((j) => !!j.end_site),
        frameCount: frames,
        frameTime: frameTimeOf(summary || info),
        fps: info.fps,
        height: typeof info.height === 'number' ? info.height : scale.size,
        humanoid: !!(info.humanoid && info.humanoid.humanoid),
        rest: rest.positions,
        restOrientations: rest.orientations,
        scale,
        follow: rig.follow,
        hidden: rig.hidden,
        motionBounds: samples.length ? unionBounds(samples.map((f) => boundsOf(shown(f.positions)))) : null,
      };
      state.clipId = id;
      state.pose = null;
      state.override = null;
      state.selection = { hover: -1, selected: -1 };
      Object.assign(state.transport, { frame: 0, t: 0, rest: false });
      expectJump = true;
      lastFrameSeen = null;
      const first = samples.length ? samples[0].positions : rest.positions;
      frameView({ positions: first, offset: ZERO }, true);
      ik.clipChanged();
      source.subscribe({ id, frameCount: frames, frameTime: state.clip.frameTime }, {
        t: 0, loop: state.transport.loop, speed: state.transport.speed, playing: state.transport.playing,
      });
      const url = new URL(location.href);
      url.searchParams.set('clip', id);
      history.replaceState(null, '', url);
      changed();
    } catch (error) {
      showError(`cannot load clip ${id}: ${error.message}`);
      changed();
    }
  }

  // ---- actions ---------------------------------------------------------------

  const clampSpeed = (value) => Math.sign(value || 1) * Math.min(Math.max(Math.abs(value), MIN_SPEED), MAX_SPEED);

  const actions = {
    selectClip,

    togglePlay() {
      const tr = state.transport;
      if (tr.playing) {
        tr.playing = false;
        source.pause();
      } else {
        if (tr.rest) actions.setRest(false);
        const last = state.clip ? state.clip.frameCount - 1 : 0;
        if (!tr.loop && tr.speed > 0 && tr.frame >= last) actions.seekFrame(0);
        if (!tr.loop && tr.speed < 0 && tr.frame <= 0) actions.seekFrame(last);
        tr.playing = true;
        expectJump = true;
        source.play();
      }
      changed();
    },

    step(delta) {
      if (!state.clip) return;
      const tr = state.transport;
      if (tr.playing) {
        tr.playing = false;
        source.pause();
      }
      const count = state.clip.frameCount;
      let n = tr.frame + delta;
      n = tr.loop ? ((n % count) + count) % count : Math.min(Math.max(n, 0), count - 1);
      actions.seekFrame(n);
    },

    // Show frame n (a whole number; clamped to the clip).
    seekFrame(n) {
      if (!state.clip || !Number.isFinite(n)) return;
      n = Math.min(Math.max(Math.round(n), 0), Math.max(0, state.clip.frameCount - 1));
      const tr = state.transport;
      if (tr.rest) actions.setRest(false);
      tr.frame = n;
      tr.t = n * state.clip.frameTime;
      expectJump = true;
      source.seek(tr.t);
      changed();
    },

    // Clip seconds per second: |value| in [MIN_SPEED, MAX_SPEED], negative plays backwards.
    setSpeed(value) {
      if (!Number.isFinite(value)) return;
      const speed = clampSpeed(value);
      state.transport.speed = speed;
      expectJump = true;
      source.setSpeed(speed);
      changed();
    },
    // The same speed in the current direction.
    setSpeedMagnitude(value) {
      actions.setSpeed(Math.sign(state.transport.speed) * Math.abs(value));
    },
    reverse() {
      actions.setSpeed(-state.transport.speed);
    },
    // One step of SPEED_STEPS slower (-1) or faster (+1).
    changeSpeed(direction) {
      const magnitude = Math.abs(state.transport.speed);
      let next = direction > 0 ? SPEED_STEPS.find((s) => s > magnitude + 1e-9) : [...SPEED_STEPS].reverse().find((s) => s < magnitude - 1e-9);
      if (next === undefined) next = magnitude;
      actions.setSpeedMagnitude(next);
    },

    setLoop(loop) {
      state.transport.loop = loop;
      expectJump = true;
      source.setLoop(loop);
      changed();
    },

    // The rest pose (GET /clips/{id}/rest), standing on the ground where the
    // body is now. Playback pauses while it shows.
    setRest(on) {
      const tr = state.transport;
      if (on === tr.rest || !state.clip) return;
      if (on) {
        if (tr.playing) {
          tr.playing = false;
          source.pause();
        }
        const rest = state.clip.rest, follow = state.clip.follow;
        const body = state.drawn.positions ? state.drawn.positions[follow] : rest[follow];
        const lowest = boundsOf(rest.filter((_, j) => !state.clip.hidden.includes(j))).min[1];
        state.restOffset = [body[0] - rest[follow][0], state.clip.scale.ground - lowest, body[2] - rest[follow][2]];
      }
      tr.rest = on;
      state.override = null;
      if (state.ik.enabled) ik.resetTarget();
      changed();
    },

    setFollow(on) {
      state.followCamera = on;
      const pose = displayedPose();
      setFollow(camera, on, pose ? bodyPoint(pose) : null);
      changed();
    },

    resetView() {
      const pose = displayedPose();
      if (!state.clip || !pose) return;
      frameView(pose, false);
      changed();
    },

    // The camera moved (camera.js changed it in place).
    cameraChanged() { changed(); },

    hover(joint) {
      if (joint === state.selection.hover) return;
      state.selection.hover = joint;
      changed();
    },
    select(joint) {
      state.selection.selected = joint;
      if (joint >= 0 && state.ik.enabled) ik.pickJoint(joint);
      changed();
    },

    setIkEnabled(on) { ik.setEnabled(on); },
    setIkChain(start, end) { ik.setChain(start, end); },
    setIkSolver(solver) { ik.setSolver(solver); },
    setIkIterations(count) { ik.setMaxIterations(count); },
    setIkHumanLimits(on) { ik.setHumanLimits(on); },
    setPickSlot(slot) {
      state.ik.pickSlot = slot;
      changed();
    },
    runComparison() { ik.runComparison(); },
    beginIkDrag(ray) { return ik.hitHandle(ray) && ik.beginDrag(ray); },
    dragIk(ray) { ik.dragTo(ray); },
    endIkDrag() { ik.endDrag(); },

    setBody(on) {
      state.body.enabled = !!on;
      changed();
    },
    togglePanel(open = !state.panelOpen) {
      state.panelOpen = open;
      changed();
    },
    toggleHelp(open = !state.help) {
      state.help = open;
      changed();
    },

    upload(file) { return uploader.send(file); },

    // `pose` is about to be drawn: the IK target follows its root.
    posing(pose) {
      if (pose && state.clip) ik.poseDrawn(pose.positions, pose.orientations, pose.frame);
    },
    // The draw module drew `pose` with `view`: record it (no copies).
    drawn(pose, view) {
      Object.assign(state.view, view);
      if (!pose) return;
      state.drawn = {
        positions: pose.positions,
        orientations: pose.orientations,
        frame: pose.frame,
        t: state.transport.t,
        offset: pose.offset,
        count: state.drawn.count + 1,
        clip: state.clip.id,
      };
      state.stats.framesDrawn++;
      state.ready = true;
      posePending = false;
    },
    setFps(fps) { state.stats.fps = fps; },
  };

  async function start() {
    const started = source.start();
    try {
      await refreshClips();
    } catch (error) {
      showError(`cannot list clips: ${error.message}`);
      return;
    }
    const wanted = new URLSearchParams(location.search).get('clip');
    const id = state.clips.some((c) => c.id === wanted) ? wanted : state.clips[0] && state.clips[0].id;
    if (id) await selectClip(id);
    else showError('the server has no clips yet: upload a .bvh file to add one');
    await started;
  }

  return {
    state, actions, camera, start, displayedPose,
    handle: () => ik.handle(),
    hitHandle: (ray) => ik.hitHandle(ray),
    onChange(fn) { listeners.push(fn); },
  };
}
