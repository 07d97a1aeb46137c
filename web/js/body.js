// body.js - a skinned body for any skeleton: a smooth capsule-like shell
// around every bone, built once in the rest pose and deformed on the GPU by
// linear blend skinning (the rigging step of an animation course, made
// visible).
//
// Space and units: everything is GLOBAL (world) space in the clip's units.
// The rest pose is the BVH rest pose: joints at their OFFSET positions with
// identity global orientations, so a joint's bind transform is a pure
// translation to its rest position. Quaternions are [x, y, z, w].
//
// Skinning: a shell from parent P to child C moves with P (in BVH the bone
// P→C is rigid in P's frame). Within a zone around each end its vertices
// blend towards the neighbouring transform (towards C at the child end,
// towards P's parent at the parent end), reaching 50/50 exactly at the
// joint, so the two shells meeting at a knee agree there and the bend is
// spread over the zone instead of folding at one ring. Per frame the CPU
// only computes one 3×4 skin matrix per joint,
//   skin_j = [R(q_j) | p_j] · [I | −rest_j] = [R(q_j) | p_j − R(q_j) rest_j],
// and uploads them to a float texture (any joint count, no uniform limits).
//
// A bone whose length differs from its rest length (its child carries
// translation channels, like a reference root that only carries the hips
// around) cannot be drawn by a rigid shell: its shell is hidden for that
// frame and its neighbours stop blending across it.

import { createBuffer, createProgramInfo, createVertexArray } from './gl.js';
import { mat4 } from './math.js';

const MAX_TEXTURE_WIDTH = 1024; // texels per row of the bone texture, at most (a multiple of 4)
const FLOATS_PER_VERTEX = 11; // position 3, normal 3, skin 4, link 1
const SEGMENTS = 16; // vertices around a shell
const CAP_RINGS = 5; // rings from a cap's pole to its equator
const ZONE_RINGS = 4; // ring intervals inside each blend zone
const MIDDLE_RINGS = 3; // ring intervals between the two zones

const VERTEX_SHADER = `#version 300 es
layout(location = 0) in vec3 a_position; // rest pose, world space
layout(location = 1) in vec3 a_normal;   // rest pose, world space
layout(location = 2) in vec4 a_skin;     // joint A, joint B, weight of B, shell (its child joint)
layout(location = 3) in float a_link;    // the joint whose incoming bone A and B blend across

uniform highp sampler2D u_bones; // per joint 4 texels: the rows of its 3×4 skin matrix, then flags
uniform mat4 u_viewProjection;
uniform int u_textureWidth; // texels per row of u_bones

out vec3 v_world;
out vec3 v_normal;


vec4 boneTexel(int joint, int k) {
  int i = joint * 4 + k;
  return texelFetch(u_bones, ivec2(i % u_textureWidth, i / u_textureWidth), 0);
}

void main() {
  int a = int(a_skin.x + 0.5), b = int(a_skin.y + 0.5);
  int shell = int(a_skin.w + 0.5), link = int(a_link + 0.5);
  // flags.x: 1 when the bone ending at that joint keeps its rest length
  if (boneTexel(shell, 3).x < 0.5) {
    gl_Position = vec4(0.0, 0.0, 2.0, 1.0); // beyond the far plane: clipped
    v_world = vec3(0.0);
    v_normal = vec3(0.0, 1.0, 0.0);
    return;
  }
  float w = a_skin.z * boneTexel(link, 3).x;
  vec4 r0 = mix(boneTexel(a, 0), boneTexel(b, 0), w);
  vec4 r1 = mix(boneTexel(a, 1), boneTexel(b, 1), w);
  vec4 r2 = mix(boneTexel(a, 2), boneTexel(b, 2), w);
  vec4 p = vec4(a_position, 1.0);
  vec3 world = vec3(dot(r0, p), dot(r1, p), dot(r2, p));
  // the blend of rotations is close to orthogonal: its 3×3 part turns normals well enough
  vec4 n = vec4(a_normal, 0.0);
  v_normal = vec3(dot(r0, n), dot(r1, n), dot(r2, n));
  v_world = world;
  gl_Position = u_viewProjection * vec4(world, 1.0);
}
`;

const FRAGMENT_SHADER = `#version 300 es
precision highp float;

in vec3 v_world;
in vec3 v_normal;

uniform vec3 u_lightDirection; // unit vector towards the light, world space
uniform vec3 u_eye;
uniform vec3 u_color;

out vec4 outColor;

void main() {
  vec3 n = normalize(v_normal);
  vec3 toEye = normalize(u_eye - v_world);
  float diffuse = max(dot(n, u_lightDirection), 0.0);
  vec3 halfway = normalize(u_lightDirection + toEye);
  float specular = pow(max(dot(n, halfway), 0.0), 24.0) * 0.12 * step(0.0, diffuse);
  vec3 sky = vec3(0.44, 0.47, 0.55);
  vec3 ground = vec3(0.22, 0.19, 0.17);
  vec3 ambient = mix(ground, sky, n.y * 0.5 + 0.5);
  float rim = pow(1.0 - max(dot(n, toEye), 0.0), 3.0) * 0.1;
  outColor = vec4(u_color * (ambient + diffuse * vec3(0.7, 0.67, 0.63)) + specular + rim, 1.0);
}
`;

export const BODY_COLOR = [0.8, 0.6, 0.47];


// ---- sizes --------------------------------------------------------------

// The radius of a bone's shell: a fifth of its length, kept between 3 %
// and 5.5 % of the skeleton's size (tiny finger bones stay visible, a long
// tail or reference bone stays slim), grown by up to 2.5× for a bone that
// carries much of the skeleton (`carried`, the share of all joints at and
// beyond its child: the spine of a body, the front of a tail), and at most
// (0.5 + carried) × its length so a tiny end bone is a bead rather than a
// ball swallowing its neighbours, while the short bones of a spine still
// merge into a trunk.
export function shellRadius(length, size, carried = 0) {
  const r = Math.min(Math.max(length * 0.2, size * 0.03), size * 0.055) * (1 + 1.5 * carried);
  return Math.min(r, length * (0.5 + carried));
}

// The length of the blend zone at each end of a shell: about its radius,
// at most half its length so the two zones never overlap.
function zoneLength(length, radius) {
  return Math.min(radius * 1.1, length * 0.5);
}

// An odd ease from −1 to 1 over x in [−1, 1] with zero slope at both ends.
function ease(x) {
  if (x <= -1) return -1;
  if (x >= 1) return 1;
  return x * (1.5 - 0.5 * x * x);
}

// The largest extent of the rest pose's bounding box (at least a tiny
// positive number).
function skeletonSize(rest, jointCount) {
  const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
  for (let j = 0; j < jointCount; j++) {
    for (let i = 0; i < 3; i++) {
      const v = rest[j * 3 + i];
      if (v < min[i]) min[i] = v;
      if (v > max[i]) max[i] = v;
    }
  }
  const size = Math.max(max[0] - min[0], max[1] - min[1], max[2] - min[2]);
  return size > 0 && isFinite(size) ? size : 1;
}

// ---- the mesh -----------------------------------------------------------

// The profile of a capsule of radius r from axial 0 to length, as rings
// {axial, radial, normalAxial, normalRadial}: the parent cap from its pole,
// the blend zone, the middle, the other zone, the child cap to its pole.
function capsuleProfile(length, radius, zone) {
  const rings = [];
  for (let i = 0; i <= CAP_RINGS; i++) { // parent cap: pole (θ = −90°) to equator
    const theta = (-Math.PI / 2) * (1 - i / CAP_RINGS);
    rings.push({ axial: radius * Math.sin(theta), radial: radius * Math.cos(theta),
      normalAxial: Math.sin(theta), normalRadial: Math.cos(theta) });
  }
  const stations = [];
  for (let i = 1; i <= ZONE_RINGS; i++) stations.push((zone * i) / ZONE_RINGS);
  const middle = length - 2 * zone;
  for (let i = 1; i < MIDDLE_RINGS; i++) if (middle > 1e-9) stations.push(zone + (middle * i) / MIDDLE_RINGS);
  for (let i = ZONE_RINGS; i >= 1; i--) stations.push(length - (zone * i) / ZONE_RINGS);
  let last = 0;
  for (const axial of stations) {
    if (axial - last < length * 1e-4) continue; // zones that meet in the middle share a ring
    rings.push({ axial, radial: radius, normalAxial: 0, normalRadial: 1 });
    last = axial;
  }
  for (let i = 0; i <= CAP_RINGS; i++) { // child cap: equator to pole
    const theta = (Math.PI / 2) * (i / CAP_RINGS);
    rings.push({ axial: length + radius * Math.sin(theta), radial: radius * Math.cos(theta),
      normalAxial: Math.sin(theta), normalRadial: Math.cos(theta) });
  }
  return rings;
}

// Two unit vectors perpendicular to the unit vector d and to each other.
function perpendicularBasis(d) {
  const ax = Math.abs(d[0]), ay = Math.abs(d[1]), az = Math.abs(d[2]);
  const helper = ax <= ay && ax <= az ? [1, 0, 0] : ay <= az ? [0, 1, 0] : [0, 0, 1];
  // u = normalize(helper − (helper·d) d), v = d × u
  const k = helper[0] * d[0] + helper[1] * d[1] + helper[2] * d[2];
  const u = [helper[0] - k * d[0], helper[1] - k * d[1], helper[2] - k * d[2]];
  const lu = Math.hypot(u[0], u[1], u[2]);
  u[0] /= lu; u[1] /= lu; u[2] /= lu;
  const v = [d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0]];
  return { u, v };
}

// The shells of a skeleton in its rest pose: {vertices: Float32Array
// (FLOATS_PER_VERTEX each), indices: Uint32Array, shells: count}. A bone
// gets a shell when it is longer than a millionth of the skeleton's size.
export function buildBodyMesh(parents, rest, isEndSite) {
  const jointCount = parents.length;
  const size = skeletonSize(rest, jointCount);
  // joints at and beyond each joint (parents come before children in BVH
  // order, but do not rely on it: walk up from every joint)
  const carried = new Float64Array(jointCount);
  for (let j = 0; j < jointCount; j++) {
    for (let k = j, steps = 0; k >= 0 && k < jointCount && steps < jointCount; k = parents[k], steps++) carried[k]++;
  }
  const bones = [];
  for (let c = 0; c < jointCount; c++) {
    const p = parents[c];
    if (p < 0 || p >= jointCount) continue;
    const d = [rest[c * 3] - rest[p * 3], rest[c * 3 + 1] - rest[p * 3 + 1], rest[c * 3 + 2] - rest[p * 3 + 2]];
    const length = Math.hypot(d[0], d[1], d[2]);
    if (!(length > size * 1e-6)) continue;
    d[0] /= length; d[1] /= length; d[2] /= length;
    const radius = shellRadius(length, size, carried[c] / jointCount);
    bones.push({ p, c, d, length, radius, rings: capsuleProfile(length, radius, zoneLength(length, radius)) });
  }
  let vertexCount = 0, indexCount = 0;
  for (const bone of bones) {
    vertexCount += bone.rings.length * SEGMENTS;
    indexCount += (bone.rings.length - 1) * SEGMENTS * 6;
  }
  const vertices = new Float32Array(vertexCount * FLOATS_PER_VERTEX);
  const indices = new Uint32Array(indexCount);
  let v = 0, ix = 0;
  for (const bone of bones) {
    const { p, c, d, length, radius } = bone;
    const zone = zoneLength(length, radius);
    const grand = parents[p];
    const blendsChild = !isEndSite[c];
    const blendsParent = grand >= 0 && grand < jointCount;
    const { u, v: w } = perpendicularBasis(d);
    const first = v;
    for (const ring of bone.rings) {
      // the neighbour this ring blends towards, and how much (0.5 at the joint)
      let other = p, weight = 0, link = c;
      if (blendsChild && ring.axial > length - zone) {
        other = c; link = c;
        weight = 0.5 * (1 + ease((ring.axial - length) / zone));
      } else if (blendsParent && ring.axial < zone) {
        other = grand; link = p;
        weight = 0.5 * (1 - ease(ring.axial / zone));
      }
      for (let s = 0; s < SEGMENTS; s++) {
        const angle = (2 * Math.PI * s) / SEGMENTS;
        const cos = Math.cos(angle), sin = Math.sin(angle);
        const o = v * FLOATS_PER_VERTEX;
        for (let i = 0; i < 3; i++) {
          const radial = u[i] * cos + w[i] * sin;
          vertices[o + i] = rest[p * 3 + i] + d[i] * ring.axial + radial * ring.radial;
          vertices[o + 3 + i] = d[i] * ring.normalAxial + radial * ring.normalRadial;
        }
        vertices[o + 6] = p;
        vertices[o + 7] = other;
        vertices[o + 8] = weight;
        vertices[o + 9] = c;
        vertices[o + 10] = link;
        v++;
      }
    }
    // quads between consecutive rings, counter-clockwise seen from outside
    for (let r = 0; r + 1 < bone.rings.length; r++) {
      for (let s = 0; s < SEGMENTS; s++) {
        const a = first + r * SEGMENTS + s, b = first + r * SEGMENTS + ((s + 1) % SEGMENTS);
        const a2 = a + SEGMENTS, b2 = b + SEGMENTS;
        indices[ix++] = a; indices[ix++] = b; indices[ix++] = a2;
        indices[ix++] = b; indices[ix++] = b2; indices[ix++] = a2;
      }
    }
  }
  return { vertices, indices, shells: bones.length, size };
}

// ---- skin matrices --------------------------------------------------------

// Fill out (4 texels = 16 floats per joint) with each joint's skin matrix
// rows [R | p − R·rest] and its flag (1 when the bone from its parent keeps
// its rest length within 5 %, else 0; 0 for a root).
//   parents: Int32Array, rest and positions: Float32Array joint×3,
//   orientations: Float32Array joint×4 [x, y, z, w] (normalised here).
export function computeSkinMatrices(parents, rest, positions, orientations, out) {
  const jointCount = parents.length;
  for (let j = 0; j < jointCount; j++) {
    let x = orientations[j * 4], y = orientations[j * 4 + 1], z = orientations[j * 4 + 2], w = orientations[j * 4 + 3];
    const norm = Math.hypot(x, y, z, w);
    if (norm > 1e-9 && isFinite(norm)) {
      x /= norm; y /= norm; z /= norm; w /= norm;
    } else {
      x = 0; y = 0; z = 0; w = 1;
    }
    // rotation matrix of the unit quaternion, row by row
    const m00 = 1 - 2 * (y * y + z * z), m01 = 2 * (x * y - z * w), m02 = 2 * (x * z + y * w);
    const m10 = 2 * (x * y + z * w), m11 = 1 - 2 * (x * x + z * z), m12 = 2 * (y * z - x * w);
    const m20 = 2 * (x * z - y * w), m21 = 2 * (y * z + x * w), m22 = 1 - 2 * (x * x + y * y);
    const rx = rest[j * 3], ry = rest[j * 3 + 1], rz = rest[j * 3 + 2];
    const px = positions[j * 3], py = positions[j * 3 + 1], pz = positions[j * 3 + 2];
    const o = j * 16;
    out[o] = m00; out[o + 1] = m01; out[o + 2] = m02; out[o + 3] = px - (m00 * rx + m01 * ry + m02 * rz);
    out[o + 4] = m10; out[o + 5] = m11; out[o + 6] = m12; out[o + 7] = py - (m10 * rx + m11 * ry + m12 * rz);
    out[o + 8] = m20; out[o + 9] = m21; out[o + 10] = m22; out[o + 11] = pz - (m20 * rx + m21 * ry + m22 * rz);
    let keeps = 0;
    const p = parents[j];
    if (p >= 0 && p < jointCount) {
      const restLength = Math.hypot(rx - rest[p * 3], ry - rest[p * 3 + 1], rz - rest[p * 3 + 2]);
      const length = Math.hypot(px - positions[p * 3], py - positions[p * 3 + 1], pz - positions[p * 3 + 2]);
      keeps = Math.abs(length - restLength) <= restLength * 0.05 + 1e-6 ? 1 : 0;
    }
    out[o + 12] = keeps; out[o + 13] = 0; out[o + 14] = 0; out[o + 15] = 0;
  }
  return out;
}

// ---- the renderer ---------------------------------------------------------

// A body renderer owning its program, buffers and bone texture on gl:
//   setSkeleton(parents, restPositions, isEndSite): build the shells (once
//     per skeleton; the arrays are copied),
//   update(positions, orientations): this frame's global pose (Float32Array
//     joint×3 and joint×4 [x, y, z, w]); only the skin matrices are computed,
//   draw(viewProjection, lightDir): draw the last pose given (nothing before
//     the first update); enables the depth test; changes the bound program,
//     vertex array and buffers; restores every other state it touches,
//   dispose(): free everything on gl.
export function createBody(gl) {
  const program = createProgramInfo(gl, VERTEX_SHADER, FRAGMENT_SHADER, 'body');
  const texture = gl.createTexture();
  const body = {
    parents: new Int32Array(0),
    rest: new Float32Array(0),
    vertexBuffer: null,
    indexBuffer: null,
    vao: null,
    indexCount: 0,
    textureRows: 0,
    textureWidth: 4,
    skin: new Float32Array(0), // textureRows × textureWidth × 4 floats
    posed: false,
    dirty: false,
  };
  const inverse = new Float32Array(16);
  const eye = new Float32Array(3);

  const freeMesh = () => {
    if (body.vao) gl.deleteVertexArray(body.vao);
    if (body.vertexBuffer) gl.deleteBuffer(body.vertexBuffer);
    if (body.indexBuffer) gl.deleteBuffer(body.indexBuffer);
    body.vao = body.vertexBuffer = body.indexBuffer = null;
    body.indexCount = 0;
  };

  // The eye of a perspective viewProjection: the world point that maps to
  // clip (0, 0, 1, 0) up to scale (a direction far away for an orthographic one).
  const eyeOf = (viewProjection) => {
    mat4.invert(viewProjection, inverse);
    const w = inverse[11];
    const scale = Math.abs(w) > 1e-12 ? 1 / w : 1e6;
    eye[0] = inverse[8] * scale; eye[1] = inverse[9] * scale; eye[2] = inverse[10] * scale;
    return eye;
  };

  return {
    setSkeleton(parents, restPositions, isEndSite) {
      freeMesh();
      gl.bindVertexArray(null); // the index buffer below must not land in a caller's vertex array
      const jointCount = parents.length;
      body.parents = Int32Array.from(parents);
      body.rest = Float32Array.from(restPositions.subarray ? restPositions.subarray(0, jointCount * 3) : restPositions);
      const mesh = buildBodyMesh(body.parents, body.rest, Array.from(isEndSite, Boolean));
      body.vertexBuffer = createBuffer(gl, mesh.vertices);
      body.indexBuffer = createBuffer(gl, mesh.indices, gl.STATIC_DRAW, gl.ELEMENT_ARRAY_BUFFER);
      const stride = FLOATS_PER_VERTEX * 4;
      body.vao = createVertexArray(gl, [
        { location: 0, buffer: body.vertexBuffer, size: 3, stride, offset: 0 },
        { location: 1, buffer: body.vertexBuffer, size: 3, stride, offset: 12 },
        { location: 2, buffer: body.vertexBuffer, size: 4, stride, offset: 24 },
        { location: 3, buffer: body.vertexBuffer, size: 1, stride, offset: 40 },
      ], body.indexBuffer);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, null);
      body.indexCount = mesh.indices.length;
      body.textureWidth = Math.max(4, Math.min(MAX_TEXTURE_WIDTH, jointCount * 4));
      body.textureRows = Math.max(1, Math.ceil((jointCount * 4) / body.textureWidth));
      body.skin = new Float32Array(body.textureRows * body.textureWidth * 4);
      const previous = gl.getParameter(gl.TEXTURE_BINDING_2D);
      gl.bindTexture(gl.TEXTURE_2D, texture);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, body.textureWidth, body.textureRows, 0, gl.RGBA, gl.FLOAT, null);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
      gl.bindTexture(gl.TEXTURE_2D, previous);
      body.posed = false;
      body.dirty = false;
    },

    update(positions, orientations) {
      if (body.parents.length === 0) return;
      computeSkinMatrices(body.parents, body.rest, positions, orientations, body.skin);
      body.posed = true;
      body.dirty = true;
    },

    draw(viewProjection, lightDir) {
      if (!body.posed || body.indexCount === 0) return;
      const saved = {
        activeTexture: gl.getParameter(gl.ACTIVE_TEXTURE),
        cull: gl.isEnabled(gl.CULL_FACE),
        cullFace: gl.getParameter(gl.CULL_FACE_MODE),
        frontFace: gl.getParameter(gl.FRONT_FACE),
        blend: gl.isEnabled(gl.BLEND),
        depthMask: gl.getParameter(gl.DEPTH_WRITEMASK),
      };
      gl.activeTexture(gl.TEXTURE0);
      const boundTexture = gl.getParameter(gl.TEXTURE_BINDING_2D);
      gl.bindTexture(gl.TEXTURE_2D, texture);
      if (body.dirty) {
        gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, body.textureWidth, body.textureRows, gl.RGBA, gl.FLOAT, body.skin);
        body.dirty = false;
      }
      gl.useProgram(program.program);
      gl.uniform1i(program.uniforms.u_bones, 0);
      gl.uniform1i(program.uniforms.u_textureWidth, body.textureWidth);
      gl.uniformMatrix4fv(program.uniforms.u_viewProjection, false, viewProjection);
      gl.uniform3fv(program.uniforms.u_lightDirection, lightDir);
      gl.uniform3fv(program.uniforms.u_eye, eyeOf(viewProjection));
      gl.uniform3fv(program.uniforms.u_color, BODY_COLOR);
      gl.enable(gl.DEPTH_TEST);
      gl.depthMask(true);
      gl.disable(gl.BLEND);
      gl.enable(gl.CULL_FACE);
      gl.cullFace(gl.BACK);
      gl.frontFace(gl.CCW);
      gl.bindVertexArray(body.vao);
      gl.drawElements(gl.TRIANGLES, body.indexCount, gl.UNSIGNED_INT, 0);
      gl.bindVertexArray(null);
      gl.bindTexture(gl.TEXTURE_2D, boundTexture);
      gl.activeTexture(saved.activeTexture);
      if (!saved.cull) gl.disable(gl.CULL_FACE);
      gl.cullFace(saved.cullFace);
      gl.frontFace(saved.frontFace);
      if (saved.blend) gl.enable(gl.BLEND);
      gl.depthMask(saved.depthMask);
    },

    dispose() {
      freeMesh();
      gl.deleteTexture(texture);
      gl.deleteProgram(program.program);
      body.parents = new Int32Array(0);
      body.posed = false;
    },
  };
}
