// page.js - the page body.test.mjs drives: web/js/body.js alone on a plain
// background, fed with FK frames of a clip from GET /clips/{id}/frames
// (proxied to bvhd by the test's static server) or with a synthetic rig.
// Everything the test calls is on window.bodyPage.
import { createBody } from '../../../web/js/body.js';
import { createContext } from '../../../web/js/gl.js';
import { mat4, quat, vec3 } from '../../../web/js/math.js';

const canvas = document.getElementById('view');
const gl = createContext(canvas, { preserveDrawingBuffer: true });
const body = createBody(gl);
const BACKGROUND = [30 / 255, 34 / 255, 42 / 255];
const LIGHT = vec3.normalize([0.4, 0.8, 0.45]);

const rig = { names: [], parents: null, rest: null, frames: [], size: 1 };
const viewProjection = new Float32Array(16);

async function getJson(url) {
  const response = await fetch(url);
  if (!response.ok) throw new Error(`${url}: ${response.status}`);
  return response.json();
}

const flat = (rows, width) => {
  const out = new Float32Array(rows.length * width);
  rows.forEach((row, i) => out.set(row, i * width));
  return out;
};

// The angle in degrees between the bone into joint j and the bone out of it
// towards child c (0 straight).
function bend(positions, parent, j, c) {
  const p = (k) => [positions[k * 3], positions[k * 3 + 1], positions[k * 3 + 2]];
  const a = vec3.normalize(vec3.subtract(p(j), p(parent))), b = vec3.normalize(vec3.subtract(p(c), p(j)));
  return (Math.acos(Math.max(-1, Math.min(1, vec3.dot(a, b)))) * 180) / Math.PI;
}

function setRig(names, parents, rest, endSites, frames) {
  rig.names = names;
  rig.parents = Int32Array.from(parents);
  rig.rest = rest;
  rig.frames = frames;
  let min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
  for (let j = 0; j < parents.length; j++) {
    for (let i = 0; i < 3; i++) {
      min[i] = Math.min(min[i], rest[j * 3 + i]);
      max[i] = Math.max(max[i], rest[j * 3 + i]);
    }
  }
  rig.size = Math.max(max[0] - min[0], max[1] - min[1], max[2] - min[2]);
  body.setSkeleton(rig.parents, rest, endSites);
}

// Camera looking at point from yaw (radians about +Y, 0 = from +Z) and pitch.
function setCamera(point, yaw, pitch, distance) {
  const eye = [point[0] + distance * Math.cos(pitch) * Math.sin(yaw), point[1] + distance * Math.sin(pitch),
    point[2] + distance * Math.cos(pitch) * Math.cos(yaw)];
  const view = mat4.lookAt(eye, point, [0, 1, 0]);
  const projection = mat4.perspective((40 * Math.PI) / 180, canvas.width / canvas.height, distance * 0.01, distance * 10);
  mat4.multiply(projection, view, viewProjection);
}

function clear() {
  gl.viewport(0, 0, canvas.width, canvas.height);
  gl.clearColor(BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 1);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
}

// Canvas pixel [x, y] (y down) of a world point under the current camera.
function project(point) {
  const ndc = vec3.transformMat4(point, viewProjection);
  return [Math.round((ndc[0] * 0.5 + 0.5) * canvas.width), Math.round((0.5 - ndc[1] * 0.5) * canvas.height)];
}

const index = (name) => {
  const j = rig.names.indexOf(name);
  if (j < 0) throw new Error(`no joint ${name}`);
  return j;
};

window.bodyPage = {
  // Load a clip's skeleton, rest pose and every frame; returns the frames
  // where the left knee and the left elbow bend most, with their angles.
  async loadClip(id) {
    const info = await getJson(`/clips/${id}`);
    const rest = await getJson(`/clips/${id}/rest`);
    const all = await getJson(`/clips/${id}/frames?from=0&to=${info.frames}`);
    const frames = all.frames.map((f) => ({ positions: flat(f.positions, 3), orientations: flat(f.orientations, 4) }));
    setRig(info.joints.map((j) => j.name), info.joints.map((j) => j.parent), flat(rest.positions, 3),
      info.joints.map((j) => j.end_site), frames);
    const most = (a, b, c) => {
      let best = { frame: 0, angle: -1 };
      frames.forEach((f, n) => {
        const angle = bend(f.positions, index(a), index(b), index(c));
        if (angle > best.angle) best = { frame: n, angle };
      });
      return best;
    };
    return { joints: info.joints.length, frames: frames.length, height: info.height,
      knee: most('LeftUpLeg', 'LeftLeg', 'LeftFoot'), elbow: most('LeftArm', 'LeftForeArm', 'LeftHand') };
  },

  // A synthetic non-humanoid of 1 + segments × 9 joints: a still reference
  // root at the origin carrying a body that slides along +Z (a bone that
  // stretches), a chain of `segments` spine joints along +Z, each with two
  // three-bone legs. Frames are made by FK here.
  synthetic(segments, frameCount) {
    const names = [], parents = [], offsets = [], endSites = [];
    const add = (name, parent, offset, end = false) => {
      names.push(name); parents.push(parent); offsets.push(offset); endSites.push(end);
      return names.length - 1;
    };
    add('ref', -1, [0, 0, 0]);
    let spine = add('body', 0, [0, 30, 0]);
    for (let s = 0; s < segments; s++) {
      if (s > 0) spine = add(`spine${s}`, spine, [0, 0, 8]);
      for (const side of [1, -1]) {
        const hip = add(`hip${s}${side}`, spine, [side * 6, 0, 0]);
        const knee = add(`knee${s}${side}`, hip, [side * 12, 0, 0]);
        const ankle = add(`ankle${s}${side}`, knee, [0, -22, 0]);
        add(`toe${s}${side}`, ankle, [0, -8, 0], true);
      }
    }
    const count = names.length;
    const rest = new Float32Array(count * 3);
    for (let j = 0; j < count; j++) {
      for (let i = 0; i < 3; i++) rest[j * 3 + i] = (parents[j] >= 0 ? rest[parents[j] * 3 + i] : 0) + offsets[j][i];
    }
    const multiply = (a, b) => [
      a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1],
      a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
      a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3],
      a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2]];
    const axisAngle = (axis, angle) => [axis[0] * Math.sin(angle / 2), axis[1] * Math.sin(angle / 2), axis[2] * Math.sin(angle / 2), Math.cos(angle / 2)];
    const frames = [];
    for (let f = 0; f < frameCount; f++) {
      const t = (2 * Math.PI * f) / frameCount;
      const positions = new Float32Array(count * 3), orientations = new Float32Array(count * 4);
      const q = [];
      for (let j = 0; j < count; j++) {
        const name = names[j];
        let local = [0, 0, 0, 1];
        let offset = offsets[j];
        if (name === 'body') offset = [0, 30, 40 + 40 * Math.sin(t)]; // translation channels: the bone stretches
        else if (name.startsWith('spine')) local = axisAngle([0, 1, 0], 0.12 * Math.sin(t + j));
        else if (name.startsWith('hip')) local = axisAngle([0, 0, 1], 0.4 * Math.sin(t + j));
        else if (name.startsWith('knee')) local = axisAngle([1, 0, 0], 0.6 * Math.sin(t + j));
        const parent = parents[j];
        const pq = parent >= 0 ? q[parent] : [0, 0, 0, 1];
        q[j] = multiply(pq, local);
        const rotated = quat.rotateVec3(pq, offset);
        for (let i = 0; i < 3; i++) positions[j * 3 + i] = (parent >= 0 ? positions[parent * 3 + i] : 0) + rotated[i];
        orientations.set(q[j], j * 4);
      }
      frames.push({ positions, orientations });
    }
    setRig(names, parents, rest, endSites, frames);
    return { joints: count };
  },

  // Draw frame n seen from yaw/pitch at distance × the rig's size, aimed at
  // joint `center` (a name). Returns the canvas pixels of the named joints.
  show(n, { center, yaw = Math.PI / 2, pitch = 0.1, distance = 1.6, joints = [] } = {}) {
    const frame = rig.frames[n];
    body.update(frame.positions, frame.orientations);
    const c = index(center);
    setCamera([frame.positions[c * 3], frame.positions[c * 3 + 1], frame.positions[c * 3 + 2]], yaw, pitch, distance * rig.size);
    clear();
    body.draw(viewProjection, LIGHT);
    const pixels = {};
    for (const name of joints) {
      const j = index(name);
      pixels[name] = project([frame.positions[j * 3], frame.positions[j * 3 + 1], frame.positions[j * 3 + 2]]);
    }
    return { pixels, error: gl.getError() };
  },

  // update + draw `count` times over the frames into a width × height
  // corner of the canvas (SwiftShader fills pixels on the CPU); the GL
  // errors seen and the milliseconds spent in update() (the per-frame CPU
  // cost of the body) and in all.
  loop(count, center, width = canvas.width, height = canvas.height) {
    const errors = [];
    let updateMs = 0;
    const start = performance.now();
    const c = index(center);
    for (let k = 0; k < count; k++) {
      const frame = rig.frames[k % rig.frames.length];
      const t0 = performance.now();
      body.update(frame.positions, frame.orientations);
      updateMs += performance.now() - t0;
      setCamera([frame.positions[c * 3], frame.positions[c * 3 + 1], frame.positions[c * 3 + 2]], Math.PI / 2, 0.1, 1.6 * rig.size);
      gl.viewport(0, 0, width, height);
      gl.enable(gl.SCISSOR_TEST);
      gl.scissor(0, 0, width, height);
      gl.clearColor(BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      gl.disable(gl.SCISSOR_TEST);
      body.draw(viewProjection, LIGHT);
      if (k % 100 === 99) {
        const e = gl.getError();
        if (e !== gl.NO_ERROR) errors.push(e);
      }
    }
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4)); // wait for the GPU
    const e = gl.getError();
    if (e !== gl.NO_ERROR) errors.push(e);
    return { errors, updateMs, totalMs: performance.now() - start };
  },

  // Set state others rely on, draw, and report it afterwards.
  stateAfterDraw() {
    const other = gl.createTexture();
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, other);
    gl.activeTexture(gl.TEXTURE2);
    gl.disable(gl.CULL_FACE);
    gl.cullFace(gl.FRONT);
    gl.enable(gl.BLEND);
    gl.depthMask(false);
    const frame = rig.frames[0];
    body.update(frame.positions, frame.orientations);
    body.draw(viewProjection, LIGHT);
    const activeTexture = gl.getParameter(gl.ACTIVE_TEXTURE) - gl.TEXTURE0;
    gl.activeTexture(gl.TEXTURE0);
    const state = {
      activeTexture,
      unit0Kept: gl.getParameter(gl.TEXTURE_BINDING_2D) === other,
      cull: gl.isEnabled(gl.CULL_FACE),
      cullFront: gl.getParameter(gl.CULL_FACE_MODE) === gl.FRONT,
      blend: gl.isEnabled(gl.BLEND),
      depthMask: gl.getParameter(gl.DEPTH_WRITEMASK),
      error: gl.getError(),
    };
    gl.bindTexture(gl.TEXTURE_2D, null);
    gl.deleteTexture(other);
    gl.disable(gl.BLEND);
    gl.depthMask(true);
    gl.cullFace(gl.BACK);
    return state;
  },

  dispose() {
    body.dispose();
    return gl.getError();
  },
};
window.bodyPageReady = true;
