// bones.js - skeleton geometry and rendering: tapered octahedral bones
// from each joint's parent to the joint, and a sphere at every joint, all
// drawn instanced with one lit shader (a directional key light plus a sky
// and ground ambient). The same renderer draws the IK target handle.
//
// Positions are GLOBAL, in the clip's units, one [x, y, z] per joint in
// joint order; orientations (optional) are global unit quaternions
// [x, y, z, w] used only to give each bone a stable roll.

import { createBuffer, createProgramInfo, createVertexArray, updateBuffer } from './gl.js';
import { quat, vec3 } from './math.js';

// Colours (linear-ish RGB, 0–1).
export const palette = {
  bone: [0.87, 0.8, 0.66],
  joint: [0.28, 0.7, 0.8],
  endSite: [0.42, 0.62, 0.7],
  hover: [1.0, 1.0, 1.0],
  selected: [1.0, 0.82, 0.18],
  chain: [0.97, 0.52, 0.22],
  chainBone: [0.96, 0.66, 0.4],
  handle: [0.96, 0.24, 0.56],
};

const VERTEX_SHADER = `#version 300 es
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
// per instance: the model matrix as an origin and three scaled axes
layout(location = 2) in vec3 a_origin;
layout(location = 3) in vec3 a_axisX;
layout(location = 4) in vec3 a_axisY;
layout(location = 5) in vec3 a_axisZ;
layout(location = 6) in vec4 a_color;

uniform mat4 u_viewProjection;

out vec3 v_world;
out vec3 v_normal;
out vec4 v_color;

void main() {
  vec3 world = a_origin + a_axisX * a_position.x + a_axisY * a_position.y + a_axisZ * a_position.z;
  // the axes are orthogonal, so the inverse transpose scales each by 1/|axis|²
  v_normal = a_axisX * (a_normal.x / dot(a_axisX, a_axisX))
           + a_axisY * (a_normal.y / dot(a_axisY, a_axisY))
           + a_axisZ * (a_normal.z / dot(a_axisZ, a_axisZ));
  v_world = world;
  v_color = a_color;
  gl_Position = u_viewProjection * vec4(world, 1.0);
}
`;

const FRAGMENT_SHADER = `#version 300 es
precision highp float;

in vec3 v_world;
in vec3 v_normal;
in vec4 v_color;

uniform vec3 u_lightDirection; // unit vector towards the light, world space
uniform vec3 u_eye;
uniform float u_opacity;       // multiplies the instance alpha (the see-through pass)

out vec4 outColor;

void main() {
  vec3 n = normalize(v_normal);
  if (!gl_FrontFacing) n = -n;
  vec3 toEye = normalize(u_eye - v_world);
  float diffuse = max(dot(n, u_lightDirection), 0.0);
  vec3 halfway = normalize(u_lightDirection + toEye);
  float specular = pow(max(dot(n, halfway), 0.0), 40.0) * 0.22 * step(0.0, diffuse);
  vec3 sky = vec3(0.42, 0.46, 0.55);
  vec3 ground = vec3(0.2, 0.18, 0.16);
  vec3 ambient = mix(ground, sky, n.y * 0.5 + 0.5);
  float rim = pow(1.0 - max(dot(n, toEye), 0.0), 3.0) * 0.12;
  vec3 color = v_color.rgb * (ambient + diffuse * vec3(0.66, 0.63, 0.6)) + specular + rim;
  outColor = vec4(color, v_color.a * u_opacity);
}
`;

const FLOATS_PER_INSTANCE = 16; // origin, axisX, axisY, axisZ (3 each), color (4)

// ---- meshes ------------------------------------------------------------

// A tapered octahedron from (0,0,0) to (0,1,0), widest (radius 1 in X and
// Z) at WAIST of its length: flat-shaded, so every face has its own three
// vertices. Interleaved position, normal.
const WAIST = 0.14;
function octahedronMesh() {
  const base = [0, 0, 0], tip = [0, 1, 0];
  const ring = [[1, WAIST, 0], [0, WAIST, -1], [-1, WAIST, 0], [0, WAIST, 1]];
  const data = [];
  const triangle = (a, b, c) => {
    const n = vec3.normalize(vec3.cross(vec3.subtract(b, a), vec3.subtract(c, a)));
    for (const p of [a, b, c]) data.push(p[0], p[1], p[2], n[0], n[1], n[2]);
  };
  for (let i = 0; i < 4; i++) {
    const a = ring[i], b = ring[(i + 1) % 4];
    triangle(base, b, a); // lower pyramid, facing outwards and down
    triangle(tip, a, b); // upper pyramid, facing outwards and up
  }
  return { data: new Float32Array(data), count: data.length / 6, indices: null };
}

// A unit UV sphere with smooth normals, indexed.
function sphereMesh(rings = 12, segments = 18) {
  const data = [];
  const indices = [];
  for (let r = 0; r <= rings; r++) {
    const phi = (r / rings) * Math.PI;
    for (let s = 0; s <= segments; s++) {
      const theta = (s / segments) * 2 * Math.PI;
      const x = Math.sin(phi) * Math.cos(theta), y = Math.cos(phi), z = Math.sin(phi) * Math.sin(theta);
      data.push(x, y, z, x, y, z);
    }
  }
  for (let r = 0; r < rings; r++) {
    for (let s = 0; s < segments; s++) {
      const a = r * (segments + 1) + s, b = a + segments + 1;
      indices.push(a, a + 1, b, b, a + 1, b + 1);
    }
  }
  return { data: new Float32Array(data), count: indices.length, indices: new Uint16Array(indices) };
}

function createMesh(gl, mesh) {
  const vertices = createBuffer(gl, mesh.data);
  const instanceCapacity = 64 * FLOATS_PER_INSTANCE * 4;
  const instances = createBuffer(gl, instanceCapacity, gl.DYNAMIC_DRAW);
  const indexBuffer = mesh.indices ? createBuffer(gl, mesh.indices, gl.STATIC_DRAW, gl.ELEMENT_ARRAY_BUFFER) : null;
  const stride = FLOATS_PER_INSTANCE * 4;
  const vao = createVertexArray(gl, [
    { location: 0, buffer: vertices, size: 3, stride: 24, offset: 0 },
    { location: 1, buffer: vertices, size: 3, stride: 24, offset: 12 },
    { location: 2, buffer: instances, size: 3, stride, offset: 0, divisor: 1 },
    { location: 3, buffer: instances, size: 3, stride, offset: 12, divisor: 1 },
    { location: 4, buffer: instances, size: 3, stride, offset: 24, divisor: 1 },
    { location: 5, buffer: instances, size: 3, stride, offset: 36, divisor: 1 },
    { location: 6, buffer: instances, size: 4, stride, offset: 48, divisor: 1 },
  ], indexBuffer);
  return { vao, instances, instanceCapacity, count: mesh.count, indexed: !!mesh.indices };
}

// ---- instance lists ----------------------------------------------------

// A growable list of instances, FLOATS_PER_INSTANCE floats each.
function createInstanceList() {
  return { data: new Float32Array(64 * FLOATS_PER_INSTANCE), count: 0 };
}

function pushInstance(list, origin, axisX, axisY, axisZ, color, alpha) {
  if ((list.count + 1) * FLOATS_PER_INSTANCE > list.data.length) {
    const grown = new Float32Array(list.data.length * 2);
    grown.set(list.data);
    list.data = grown;
  }
  const d = list.data, o = list.count * FLOATS_PER_INSTANCE;
  d[o] = origin[0]; d[o + 1] = origin[1]; d[o + 2] = origin[2];
  d[o + 3] = axisX[0]; d[o + 4] = axisX[1]; d[o + 5] = axisX[2];
  d[o + 6] = axisY[0]; d[o + 7] = axisY[1]; d[o + 8] = axisY[2];
  d[o + 9] = axisZ[0]; d[o + 10] = axisZ[1]; d[o + 11] = axisZ[2];
  d[o + 12] = color[0]; d[o + 13] = color[1]; d[o + 14] = color[2]; d[o + 15] = alpha;
  list.count++;
}

// A sphere of radius at center.
export function pushSphere(list, center, radius, color, alpha = 1) {
  pushInstance(list, center, [radius, 0, 0], [0, radius, 0], [0, 0, radius], color, alpha);
}

const scratch = {
  direction: vec3.create(), side: vec3.create(), other: vec3.create(), axis: vec3.create(),
  from: vec3.create(), to: vec3.create(),
};

// A bone from `from` to `to` of half-width radius; `roll` is a global
// orientation whose axes give the cross-section a stable orientation.
function pushBone(list, from, to, radius, roll, color) {
  const s = scratch;
  const axisY = vec3.subtract(to, from, s.axis);
  const length = vec3.length(axisY);
  if (length < 1e-9) return;
  const direction = vec3.scale(axisY, 1 / length, s.direction);
  // the local axis of the parent that is furthest from the bone's direction
  let best = null, bestDot = 2;
  for (const unit of [[1, 0, 0], [0, 0, 1], [0, 1, 0]]) {
    const axis = roll ? quat.rotateVec3(roll, unit, s.other) : vec3.copy(unit, s.other);
    const d = Math.abs(vec3.dot(axis, direction));
    if (d < bestDot) {
      bestDot = d;
      best = vec3.copy(axis, s.side);
    }
  }
  // Gram–Schmidt: the side axis perpendicular to the bone
  vec3.addScaled(best, direction, -vec3.dot(best, direction), best);
  vec3.normalize(best, best);
  const axisZ = vec3.cross(best, direction);
  pushInstance(list, from, vec3.scale(best, radius), axisY, vec3.scale(axisZ, radius), color, 1);
}

// ---- the renderer ------------------------------------------------------

// A renderer owning its programs and buffers on gl. Returns
//   {bones, spheres: instance lists to fill, clear(), draw(frame)}
export function createSkeletonRenderer(gl) {
  const program = createProgramInfo(gl, VERTEX_SHADER, FRAGMENT_SHADER, 'skeleton');
  const octahedron = createMesh(gl, octahedronMesh());
  const sphere = createMesh(gl, sphereMesh());
  const lists = {
    bones: createInstanceList(),
    spheres: createInstanceList(),
    overlay: createInstanceList(), // drawn again see-through over everything
  };

  const drawMesh = (mesh, list) => {
    if (list.count === 0) return;
    mesh.instanceCapacity = updateBuffer(gl, mesh.instances,
      list.data.subarray(0, list.count * FLOATS_PER_INSTANCE), mesh.instanceCapacity);
    gl.bindVertexArray(mesh.vao);
    if (mesh.indexed) gl.drawElementsInstanced(gl.TRIANGLES, mesh.count, gl.UNSIGNED_SHORT, 0, list.count);
    else gl.drawArraysInstanced(gl.TRIANGLES, 0, mesh.count, list.count);
    gl.bindVertexArray(null);
  };

  return {
    lists,

    clear() {
      lists.bones.count = 0;
      lists.spheres.count = 0;
      lists.overlay.count = 0;
    },

    // Draw the lists with the view's matrices: opaque bones and joints,
    // then the overlay spheres, depth-tested and again faintly through
    // whatever hides them.
    draw(view) {
      gl.useProgram(program.program);
      gl.uniformMatrix4fv(program.uniforms.u_viewProjection, false, view.viewProjection);
      gl.uniform3fv(program.uniforms.u_lightDirection, view.lightDirection);
      gl.uniform3fv(program.uniforms.u_eye, view.eye);
      gl.uniform1f(program.uniforms.u_opacity, 1);
      gl.enable(gl.DEPTH_TEST);
      gl.depthMask(true);
      gl.enable(gl.CULL_FACE);
      gl.disable(gl.BLEND);
      drawMesh(octahedron, lists.bones);
      drawMesh(sphere, lists.spheres);
      if (lists.overlay.count) {
        gl.enable(gl.BLEND);
        gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
        drawMesh(sphere, lists.overlay);
        gl.disable(gl.DEPTH_TEST);
        gl.uniform1f(program.uniforms.u_opacity, 0.35);
        drawMesh(sphere, lists.overlay);
        gl.enable(gl.DEPTH_TEST);
        gl.disable(gl.BLEND);
      }
      gl.disable(gl.CULL_FACE);
    },
  };
}

// Fill the renderer's lists with a skeleton.
//   positions: [[x, y, z]...] (global), orientations: [[x, y, z, w]...] or null,
//   parents: parent index per joint (-1 for a root), endSites: bool per joint,
//   offset: [x, y, z] added to every position (display shift),
//   scale: {boneRadius, jointRadius},
//   highlight: {hover, selected: joint index or -1, chain: Set of indices,
//     hidden: Set of joints not drawn (a reference root that only carries
//     the body), nor their bones to their children}
export function buildSkeleton(lists, positions, orientations, parents, endSites, offset, scale, highlight) {
  const s = scratch;
  const count = positions.length;
  for (let j = 0; j < count; j++) {
    const parent = parents[j];
    if (parent < 0 || parent >= count || (highlight.hidden && highlight.hidden.has(parent))) continue;
    vec3.add(positions[parent], offset, s.from);
    vec3.add(positions[j], offset, s.to);
    const length = vec3.distance(s.from, s.to);
    const radius = Math.min(Math.max(length * 0.11, scale.boneRadius * 0.45), scale.boneRadius * 1.25);
    const inChain = highlight.chain.has(j) && highlight.chain.has(parent);
    pushBone(lists.bones, s.from, s.to, radius, orientations ? orientations[parent] : null,
      inChain ? palette.chainBone : palette.bone);
  }
  for (let j = 0; j < count; j++) {
    if (highlight.hidden && highlight.hidden.has(j)) continue;
    let color = endSites[j] ? palette.endSite : palette.joint;
    let radius = endSites[j] ? scale.jointRadius * 0.7 : scale.jointRadius;
    if (highlight.chain.has(j)) color = palette.chain;
    if (j === highlight.selected) {
      color = palette.selected;
      radius *= 1.35;
    }
    if (j === highlight.hover) {
      color = palette.hover;
      radius *= 1.35;
    }
    pushSphere(lists.spheres, vec3.add(positions[j], offset, s.from), radius, color);
  }
}

// Nice spacing (1, 2 or 5 × a power of ten) near value.
function niceNumber(value) {
  const power = Math.pow(10, Math.floor(Math.log10(value)));
  const fraction = value / power;
  return (fraction < 1.5 ? 1 : fraction < 3.5 ? 2 : fraction < 7.5 ? 5 : 10) * power;
}

// The sizes that follow from a clip's units: from the rest pose (its
// largest extent is the skeleton's size) and sample frames (the lowest
// joint over the clip gives the ground height).
//   rest: [[x, y, z]...], samples: [[[x, y, z]...] per frame]
// Returns {size, ground, boneRadius, jointRadius, gridSpacing, handleRadius}.
export function measureClip(rest, samples) {
  const extent = (points) => {
    const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
    for (const p of points) {
      for (let i = 0; i < 3; i++) {
        if (p[i] < min[i]) min[i] = p[i];
        if (p[i] > max[i]) max[i] = p[i];
      }
    }
    return { min, max };
  };
  let size = 0;
  if (rest && rest.length) {
    const box = extent(rest);
    size = Math.max(box.max[0] - box.min[0], box.max[1] - box.min[1], box.max[2] - box.min[2]);
  }
  let lowest = Infinity;
  for (const frame of samples) {
    const box = extent(frame);
    lowest = Math.min(lowest, box.min[1]);
    if (!(size > 0)) size = Math.max(box.max[0] - box.min[0], box.max[1] - box.min[1], box.max[2] - box.min[2]);
  }
  if (!(size > 0) || !isFinite(size)) size = 1;
  if (!isFinite(lowest)) lowest = 0;
  // a clip whose lowest joint is near y = 0 stands on y = 0
  const ground = Math.abs(lowest) < size * 0.06 ? 0 : lowest;
  return {
    size,
    ground,
    boneRadius: size * 0.028,
    jointRadius: size * 0.013,
    handleRadius: size * 0.03,
    gridSpacing: niceNumber(size / 8),
  };
}
