// stream.js - where frames come from: the WebSocket stream (subprotocol
// bvhd.v1 at the URL streamUrlOf() gives, binary frames version 2:
// positions and orientations as float32), or, when it cannot be reached,
// HTTP chunks of /clips/{id}/frames played by a local clock.
//
// Both sources deliver frame messages of one shape to onFrame:
//   {clip, t, frame, time, positions: [[x,y,z]...], orientations: [[x,y,z,w]...],
//    ik?: {reached, error, iterations, trace}}
// (from the stream, positions[j] and orientations[j] are float32 views of
// message.flat = {positions: Float32Array J×3, orientations: Float32Array J×4}).
// where t is the playback clock in seconds of clip time. createFrameSource()
// hides which one is in use, switches to HTTP when the socket drops and back
// when it returns, and re-applies the wanted playback state on every switch.

import { clipFrames } from './api.js';

const HELLO_TIMEOUT_MS = 2500;
const RECONNECT_MS = 5000;
export const HTTP_CHUNK_FRAMES = 200;

// ---- the WebSocket source ----------------------------------------------

// The stream's URL for a page at `page` (a Location or URL) from the
// server's stream object {port, path, url} (GET /clips or /stream-info):
//   url a ws:// or wss:// URL: as given;
//   url a path ("/stream"): the page's own origin, wss: under https: and
//     ws: under http: (a TLS proxy in front carries the stream);
//   url null or empty: ws://PAGE_HOST:port/path, the server's own port.
export function streamUrlOf(info, page) {
  const url = typeof info.url === 'string' ? info.url : '';
  if (/^wss?:\/\//i.test(url)) return url;
  if (url.startsWith('/')) {
    const scheme = page.protocol === 'https:' ? 'wss:' : 'ws:';
    return `${scheme}//${page.host}${url}`;
  }
  const host = page.hostname || '127.0.0.1';
  return `ws://${host}:${info.port}${info.path || '/stream'}`;
}

// Decode a BVHS binary frame (docs/STREAM.md, "The binary frame") of
// `clip` into a frame message, or null when it is not version 2.
export function decodeBinaryFrame(buffer, clip) {
  if (buffer.byteLength < 32) return null;
  const view = new DataView(buffer);
  if (view.getUint32(0, false) !== 0x42564853 || view.getUint32(4, true) !== 2) return null;
  const joints = view.getUint32(12, true);
  const word = view.getUint32(24, true);
  const body = 32 + joints * 28;
  const traced = word & 1 ? word >>> 16 : 0;
  if (buffer.byteLength < body + traced * 4) return null;
  const flat = {
    positions: new Float32Array(buffer, 32, joints * 3),
    orientations: new Float32Array(buffer, 32 + joints * 12, joints * 4),
  };
  const positions = new Array(joints), orientations = new Array(joints);
  for (let j = 0; j < joints; j++) {
    positions[j] = flat.positions.subarray(j * 3, j * 3 + 3);
    orientations[j] = flat.orientations.subarray(j * 4, j * 4 + 4);
  }
  const t = view.getFloat64(16, true);
  const message = { type: 'frame', clip, t, frame: view.getUint32(8, true), time: t, positions, orientations, flat };
  if (word & 1) {
    message.ik = {
      reached: (word & 2) !== 0,
      error: view.getFloat32(28, true),
      iterations: word >>> 16,
      trace: Array.from(new Float32Array(buffer, body, traced)),
    };
  }
  return message;
}

// Connect to url; resolves with the source once the server's hello has
// arrived, rejects when the socket fails or stays silent.
function openStreamSource(url, handlers) {
  return new Promise((resolve, reject) => {
    let socket;
    try {
      socket = new WebSocket(url, 'bvhd.v1');
    } catch (error) {
      reject(error);
      return;
    }
    let ready = false;
    let closing = false; // close() was called: no onClose
    let ik = null; // the last ik message sent
    let subscribed = null; // the clip of the binary frames arriving (from "subscribed")
    socket.binaryType = 'arraybuffer';
    const send = (message) => {
      if (socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(message));
    };
    const timer = setTimeout(() => {
      if (!ready) {
        socket.close();
        reject(new Error(`no hello from ${url} within ${HELLO_TIMEOUT_MS} ms`));
      }
    }, HELLO_TIMEOUT_MS);

    const source = {
      kind: 'stream',
      supportsIk: true,
      hello: null,

      subscribe(clip, { t, loop, speed, playing }) {
        subscribed = null; // frames of the old subscription may still arrive
        send({ type: 'subscribe', clip: clip.id, from: t, loop, speed, format: 'binary', binary_version: 2 });
        if (!playing) {
          send({ type: 'pause' });
          send({ type: 'seek', t });
        }
      },
      play() { send({ type: 'resume' }); },
      pause() { send({ type: 'pause' }); },
      seek(t) { send({ type: 'seek', t }); },
      setSpeed(value) { send({ type: 'speed', value }); },
      setIk(request) {
        ik = { type: 'ik', ...request };
        send(ik);
      },
      clearIk() {
        if (ik) send({ type: 'ik_clear' });
        ik = null;
      },
      close() {
        closing = true;
        socket.close();
      },
    };

    socket.addEventListener('message', (event) => {
      if (typeof event.data !== 'string') {
        const frame = subscribed ? decodeBinaryFrame(event.data, subscribed) : null;
        if (frame) handlers.onFrame(frame);
        return;
      }
      let message;
      try {
        message = JSON.parse(event.data);
      } catch {
        return;
      }
      switch (message.type) {
        case 'hello':
          ready = true;
          clearTimeout(timer);
          source.hello = message;
          resolve(source);
          break;
        case 'subscribed':
          subscribed = message.clip;
          break;
        case 'frame':
          handlers.onFrame(message);
          break;
        case 'ack':
          if (handlers.onAck) handlers.onAck(message);
          break;
        case 'end':
          if (handlers.onEnd) handlers.onEnd(message);
          break;
        case 'error':
          if (handlers.onError) handlers.onError(message);
          break;
        default:
          break;
      }
    });
    socket.addEventListener('error', () => {
      if (!ready) {
        clearTimeout(timer);
        reject(new Error(`cannot connect to ${url}`));
      }
    });
    socket.addEventListener('close', (event) => {
      clearTimeout(timer);
      if (!ready) {
        reject(new Error(`${url} closed before its hello (${event.code})`));
      } else if (!closing) {
        handlers.onClose(event);
      }
    });
  });
}

// ---- the HTTP fallback source ------------------------------------------

// Frames fetched in chunks of HTTP_CHUNK_FRAMES and played by a local
// clock: t = anchorT + (now − anchorMs) · speed. Emits a frame whenever
// the frame under the clock changes (or on seek). IK is not applied here.
function createHttpSource(handlers) {
  let clip = null; // {id, frameCount, frameTime}
  let chunks = new Map(); // chunk index → {frames} | {pending: Promise}
  let playing = false, loop = true, speed = 1;
  let anchorT = 0, anchorMs = 0;
  let lastFrame = -1, force = false;
  let raf = 0;

  const now = () => performance.now();
  const clock = () => (playing ? anchorT + ((now() - anchorMs) / 1000) * speed : anchorT);

  const loadChunk = (index) => {
    if (chunks.has(index) || !clip) return;
    const from = index * HTTP_CHUNK_FRAMES;
    const to = Math.min(from + HTTP_CHUNK_FRAMES, clip.frameCount);
    if (from >= to) return;
    const forClip = clip.id;
    const entry = {};
    chunks.set(index, entry);
    entry.pending = clipFrames(forClip, from, to).then((body) => {
      if (!clip || clip.id !== forClip) return;
      entry.frames = body.frames;
      entry.pending = null;
      force = true;
    }, (error) => {
      chunks.delete(index);
      if (handlers.onError) handlers.onError({ code: error.code, message: error.message });
    });
  };

  const frameAt = (n) => {
    const entry = chunks.get(Math.floor(n / HTTP_CHUNK_FRAMES));
    return entry && entry.frames ? entry.frames[n % HTTP_CHUNK_FRAMES] : null;
  };

  const tick = () => {
    raf = requestAnimationFrame(tick);
    if (!clip || clip.frameCount === 0) return;
    const duration = clip.frameCount * clip.frameTime;
    const last = (clip.frameCount - 1) * clip.frameTime;
    let t = clock();
    let ended = false;
    if (loop) {
      t = ((t % duration) + duration) % duration;
    } else if (t >= last && speed > 0) {
      t = last;
      ended = playing;
    } else if (t <= 0 && speed < 0) {
      t = 0;
      ended = playing;
    } else {
      t = Math.min(Math.max(t, 0), last);
    }
    const n = Math.min(clip.frameCount - 1, Math.max(0, Math.floor(t / clip.frameTime + 1e-6)));
    const chunk = Math.floor(n / HTTP_CHUNK_FRAMES);
    loadChunk(chunk);
    // read ahead in the direction of play
    const ahead = n + (speed >= 0 ? 50 : -50);
    if (ahead >= 0 && ahead < clip.frameCount) loadChunk(Math.floor(ahead / HTTP_CHUNK_FRAMES));
    if (loop && speed >= 0 && n + 50 >= clip.frameCount) loadChunk(0);
    if (ended) {
      playing = false;
      anchorT = t;
      if (handlers.onEnd) handlers.onEnd({ type: 'end', t });
    }
    if (n === lastFrame && !force) return;
    const frame = frameAt(n);
    if (!frame) return;
    lastFrame = n;
    force = false;
    handlers.onFrame({ type: 'frame', clip: clip.id, t, ...frame });
  };

  return {
    kind: 'http',
    supportsIk: false,
    subscribe(next, state) {
      if (!clip || clip.id !== next.id) chunks = new Map();
      clip = next;
      loop = state.loop;
      speed = state.speed;
      playing = state.playing;
      anchorT = state.t;
      anchorMs = now();
      lastFrame = -1;
      force = true;
      if (!raf) raf = requestAnimationFrame(tick);
    },
    play() {
      if (playing) return;
      anchorMs = now();
      playing = true;
    },
    pause() {
      anchorT = clock();
      playing = false;
      force = true;
    },
    seek(t) {
      anchorT = t;
      anchorMs = now();
      force = true;
    },
    setSpeed(value) {
      anchorT = clock();
      anchorMs = now();
      speed = value;
    },
    setIk() {},
    clearIk() {},
    close() {
      cancelAnimationFrame(raf);
      raf = 0;
      clip = null;
    },
  };
}

// ---- the source in use ---------------------------------------------------

// A frame source that prefers the WebSocket.
//   options.streamUrl(): promise of the ws:// or wss:// URL, or null when the server has no stream
//   options.forceHttp: never try the socket
//   handlers: onFrame(message), onStatus({kind, connected, detail}), onAck, onEnd, onError
// Returns {subscribe, play, pause, seek, setSpeed, setLoop, setIk, clearIk,
// start(), kind, connected}. The wanted playback state (clip, t, loop,
// speed, playing, ik) is kept here and re-applied whenever the source
// changes.
export function createFrameSource(options, handlers) {
  const wanted = { clip: null, t: 0, loop: true, speed: 1, playing: true, ik: null };
  let source = null;
  let reconnectTimer = 0;
  let stopped = false;

  const status = (detail) => {
    handlers.onStatus({ kind: source ? source.kind : 'none', connected: !!source && source.kind === 'stream', detail });
  };

  const inner = {
    onFrame(message) {
      if (!wanted.clip || message.clip !== wanted.clip.id) return; // a frame of an older subscription
      wanted.t = message.t;
      handlers.onFrame(message);
    },
    onAck(message) {
      if (typeof message.t === 'number' && message.of !== 'ik_clear') wanted.t = message.t;
      if (handlers.onAck) handlers.onAck(message);
    },
    onEnd(message) {
      wanted.playing = false;
      wanted.t = message.t;
      if (handlers.onEnd) handlers.onEnd(message);
    },
    onError(message) {
      if (handlers.onError) handlers.onError(message);
    },
    onClose() {
      // the stream went away: keep playing from HTTP and try again later
      use(createHttpSource(inner), 'the stream closed; playing over HTTP');
      scheduleReconnect();
    },
  };

  const apply = () => {
    if (!source || !wanted.clip) return;
    source.subscribe(wanted.clip, wanted);
    if (wanted.ik && source.supportsIk) source.setIk(wanted.ik);
  };

  const use = (next, detail) => {
    if (source) source.close();
    source = next;
    apply();
    status(detail);
  };

  const tryStream = async () => {
    const url = await options.streamUrl().catch(() => null);
    if (!url) throw new Error('the server has no stream');
    return openStreamSource(url, inner);
  };

  const scheduleReconnect = () => {
    clearTimeout(reconnectTimer);
    if (stopped || options.forceHttp) return;
    reconnectTimer = setTimeout(async () => {
      try {
        const next = await tryStream();
        use(next, 'stream reconnected');
      } catch {
        scheduleReconnect();
      }
    }, RECONNECT_MS);
  };

  return {
    get kind() { return source ? source.kind : 'none'; },
    get connected() { return !!source && source.kind === 'stream'; },
    get supportsIk() { return !!source && source.supportsIk; },
    wanted,

    // Connect (the stream, else HTTP). Resolves once a source is in use.
    async start() {
      status('connecting');
      if (!options.forceHttp) {
        try {
          use(await tryStream(), 'streaming');
          return;
        } catch (error) {
          use(createHttpSource(inner), `stream unavailable (${error.message}); playing over HTTP`);
          scheduleReconnect();
          return;
        }
      }
      use(createHttpSource(inner), 'playing over HTTP');
    },

    // Play clip = {id, frameCount, frameTime} from state {t, loop, speed, playing}.
    subscribe(clip, state) {
      Object.assign(wanted, state, { clip });
      apply();
    },
    play() {
      wanted.playing = true;
      if (source) source.play();
    },
    pause() {
      wanted.playing = false;
      if (source) source.pause();
    },
    seek(t) {
      wanted.t = t;
      if (source) source.seek(t);
    },
    setSpeed(value) {
      wanted.speed = value;
      if (source) source.setSpeed(value);
    },
    // Loop on or off: the stream takes it only with a new subscription.
    setLoop(loop) {
      wanted.loop = loop;
      apply();
    },
    // IK on the stream: {start, end, target, solver}. False when the source
    // in use cannot (HTTP): the caller solves with POST /ik instead.
    setIk(request) {
      wanted.ik = request;
      if (source && source.supportsIk) {
        source.setIk(request);
        return true;
      }
      return false;
    },
    // IK off; while paused, ask for the frame again so the pose without IK shows.
    clearIk() {
      const had = wanted.ik !== null;
      wanted.ik = null;
      if (!source) return;
      source.clearIk();
      if (had && !wanted.playing && source.supportsIk) source.seek(wanted.t);
    },
    stop() {
      stopped = true;
      clearTimeout(reconnectTimer);
      if (source) source.close();
      source = null;
    },
  };
}
