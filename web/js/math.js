// math.js - small vector, quaternion and 4×4 matrix functions.
//
// Conventions: vectors are arrays (or Float32Arrays) [x, y, z]; quaternions
// are [x, y, z, w] like the server sends them; matrices are column-major
// Float32Array(16) as WebGL expects. Every function that produces a vector
// or matrix takes an optional `dst` to write into and returns it, so hot
// loops can reuse buffers; without `dst` a new array is allocated.

// ---- vec3 -------------------------------------------------------------

export const vec3 = {
  create(x = 0, y = 0, z = 0) {
    return new Float32Array([x, y, z]);
  },

  set(x, y, z, dst) {
    dst = dst || new Float32Array(3);
    dst[0] = x; dst[1] = y; dst[2] = z;
    return dst;
  },

  copy(a, dst) {
    dst = dst || new Float32Array(3);
    dst[0] = a[0]; dst[1] = a[1]; dst[2] = a[2];
    return dst;
  },

  add(a, b, dst) {
    dst = dst || new Float32Array(3);
    dst[0] = a[0] + b[0]; dst[1] = a[1] + b[1]; dst[2] = a[2] + b[2];
    return dst;
  },

  subtract(a, b, dst) {
    dst = dst || new Float32Array(3);
    dst[0] = a[0] - b[0]; dst[1] = a[1] - b[1]; dst[2] = a[2] - b[2];
    return dst;
  },

  scale(a, s, dst) {
    dst = dst || new Float32Array(3);
    dst[0] = a[0] * s; dst[1] = a[1] * s; dst[2] = a[2] * s;
    return dst;
  },

  // a + b · s
  addScaled(a, b, s, dst) {
    dst = dst || new Float32Array(3);
    dst[0] = a[0] + b[0] * s; dst[1] = a[1] + b[1] * s; dst[2] = a[2] + b[2] * s;
    return dst;
  },

  lerp(a, b, t, dst) {
    dst = dst || new Float32Array(3);
    dst[0] = a[0] + (b[0] - a[0]) * t;
    dst[1] = a[1] + (b[1] - a[1]) * t;
    dst[2] = a[2] + (b[2] - a[2]) * t;
    return dst;
  },

  dot(a, b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  },

  cross(a, b, dst) {
    dst = dst || new Float32Array(3);
    const x = a[1] * b[2] - a[2] * b[1];
    const y = a[2] * b[0] - a[0] * b[2];
    const z = a[0] * b[1] - a[1] * b[0];
    dst[0] = x; dst[1] = y; dst[2] = z;
    return dst;
  },

  length(a) {
    return Math.hypot(a[0], a[1], a[2]);
  },

  distance(a, b) {
    return Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
  },

  // Unit vector along a; the zero vector stays zero.
  normalize(a, dst) {
    dst = dst || new Float32Array(3);
    const length = Math.hypot(a[0], a[1], a[2]);
    const inverse = length > 1e-12 ? 1 / length : 0;
    dst[0] = a[0] * inverse; dst[1] = a[1] * inverse; dst[2] = a[2] * inverse;
    return dst;
  },

  // The point m · [a, 1] after the perspective divide.
  transformMat4(a, m, dst) {
    dst = dst || new Float32Array(3);
    const x = a[0], y = a[1], z = a[2];
    const w = m[3] * x + m[7] * y + m[11] * z + m[15] || 1;
    dst[0] = (m[0] * x + m[4] * y + m[8] * z + m[12]) / w;
    dst[1] = (m[1] * x + m[5] * y + m[9] * z + m[13]) / w;
    dst[2] = (m[2] * x + m[6] * y + m[10] * z + m[14]) / w;
    return dst;
  },
};

// ---- quat [x, y, z, w] ------------------------------------------------

export const quat = {
  identity(dst) {
    dst = dst || new Float32Array(4);
    dst[0] = 0; dst[1] = 0; dst[2] = 0; dst[3] = 1;
    return dst;
  },

  // The vector v rotated by the unit quaternion q (q v q*).
  rotateVec3(q, v, dst) {
    dst = dst || new Float32Array(3);
    const qx = q[0], qy = q[1], qz = q[2], qw = q[3];
    const vx = v[0], vy = v[1], vz = v[2];
    // t = 2 · cross(q.xyz, v); v' = v + w t + cross(q.xyz, t)
    const tx = 2 * (qy * vz - qz * vy);
    const ty = 2 * (qz * vx - qx * vz);
    const tz = 2 * (qx * vy - qy * vx);
    dst[0] = vx + qw * tx + (qy * tz - qz * ty);
    dst[1] = vy + qw * ty + (qz * tx - qx * tz);
    dst[2] = vz + qw * tz + (qx * ty - qy * tx);
    return dst;
  },
};

// ---- mat4 (column-major) ---------------------------------------------

export const mat4 = {
  identity(dst) {
    dst = dst || new Float32Array(16);
    dst.fill(0);
    dst[0] = dst[5] = dst[10] = dst[15] = 1;
    return dst;
  },

  // a · b (b applied first).
  multiply(a, b, dst) {
    dst = dst || new Float32Array(16);
    const out = dst === a || dst === b ? new Float32Array(16) : dst;
    for (let column = 0; column < 4; column++) {
      const b0 = b[column * 4], b1 = b[column * 4 + 1], b2 = b[column * 4 + 2], b3 = b[column * 4 + 3];
      for (let row = 0; row < 4; row++) {
        out[column * 4 + row] = a[row] * b0 + a[4 + row] * b1 + a[8 + row] * b2 + a[12 + row] * b3;
      }
    }
    if (out !== dst) dst.set(out);
    return dst;
  },

  // OpenGL-style projection: fovy in radians, depth mapped to [-1, 1].
  perspective(fovy, aspect, near, far, dst) {
    dst = dst || new Float32Array(16);
    const f = 1 / Math.tan(fovy / 2);
    const rangeInverse = 1 / (near - far);
    dst.fill(0);
    dst[0] = f / aspect;
    dst[5] = f;
    dst[10] = (near + far) * rangeInverse;
    dst[11] = -1;
    dst[14] = 2 * near * far * rangeInverse;
    return dst;
  },

  // The view matrix of a camera at eye looking at target (world → eye).
  lookAt(eye, target, up, dst) {
    dst = dst || new Float32Array(16);
    const zAxis = vec3.normalize(vec3.subtract(eye, target));
    let xAxis = vec3.normalize(vec3.cross(up, zAxis));
    if (vec3.length(xAxis) === 0) xAxis = vec3.set(1, 0, 0);
    const yAxis = vec3.cross(zAxis, xAxis);
    dst[0] = xAxis[0]; dst[1] = yAxis[0]; dst[2] = zAxis[0]; dst[3] = 0;
    dst[4] = xAxis[1]; dst[5] = yAxis[1]; dst[6] = zAxis[1]; dst[7] = 0;
    dst[8] = xAxis[2]; dst[9] = yAxis[2]; dst[10] = zAxis[2]; dst[11] = 0;
    dst[12] = -vec3.dot(xAxis, eye);
    dst[13] = -vec3.dot(yAxis, eye);
    dst[14] = -vec3.dot(zAxis, eye);
    dst[15] = 1;
    return dst;
  },

  // The inverse of m by Gauss-Jordan elimination with partial pivoting;
  // the identity when m is singular.
  invert(m, dst) {
    dst = dst || new Float32Array(16);
    // rows of [m | I] in doubles; element (row, column) of m is m[column * 4 + row]
    const rows = [];
    for (let row = 0; row < 4; row++) {
      const r = new Float64Array(8);
      for (let column = 0; column < 4; column++) r[column] = m[column * 4 + row];
      r[4 + row] = 1;
      rows.push(r);
    }
    for (let column = 0; column < 4; column++) {
      let pivot = column;
      for (let row = column + 1; row < 4; row++) {
        if (Math.abs(rows[row][column]) > Math.abs(rows[pivot][column])) pivot = row;
      }
      if (Math.abs(rows[pivot][column]) < 1e-300) return mat4.identity(dst);
      [rows[column], rows[pivot]] = [rows[pivot], rows[column]];
      const lead = rows[column];
      const inverseLead = 1 / lead[column];
      for (let k = 0; k < 8; k++) lead[k] *= inverseLead;
      for (let row = 0; row < 4; row++) {
        if (row === column) continue;
        const factor = rows[row][column];
        if (factor === 0) continue;
        for (let k = 0; k < 8; k++) rows[row][k] -= factor * lead[k];
      }
    }
    for (let row = 0; row < 4; row++) {
      for (let column = 0; column < 4; column++) dst[column * 4 + row] = rows[row][4 + column];
    }
    return dst;
  },
};

// ---- rays -------------------------------------------------------------

// The world-space ray under a point given in normalized device coordinates
// (x, y in [-1, 1], y up): {origin, direction (unit)}.
export function rayFromNdc(inverseViewProjection, ndcX, ndcY) {
  const near = vec3.transformMat4([ndcX, ndcY, -1], inverseViewProjection);
  const far = vec3.transformMat4([ndcX, ndcY, 1], inverseViewProjection);
  return { origin: near, direction: vec3.normalize(vec3.subtract(far, near)) };
}

// Distance along the ray to its first hit of the sphere, or -1.
export function raySphere(ray, center, radius) {
  const ox = ray.origin[0] - center[0], oy = ray.origin[1] - center[1], oz = ray.origin[2] - center[2];
  const b = ox * ray.direction[0] + oy * ray.direction[1] + oz * ray.direction[2];
  const c = ox * ox + oy * oy + oz * oz - radius * radius;
  const discriminant = b * b - c;
  if (discriminant < 0) return -1;
  const root = Math.sqrt(discriminant);
  const near = -b - root;
  if (near >= 0) return near;
  const far = -b + root;
  return far >= 0 ? 0 : -1; // the origin is inside the sphere
}

// Distance along the ray to the plane through point with normal, or -1.
export function rayPlane(ray, point, normal) {
  const denominator = vec3.dot(ray.direction, normal);
  if (Math.abs(denominator) < 1e-9) return -1;
  const distance = vec3.dot(vec3.subtract(point, ray.origin), normal) / denominator;
  return distance >= 0 ? distance : -1;
}

export function clamp(value, lo, hi) {
  return value < lo ? lo : value > hi ? hi : value;
}
