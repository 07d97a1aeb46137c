// gl.js - thin WebGL2 helpers: context, shaders, buffers, vertex arrays,
// canvas sizing. Every function takes the context it works on; nothing
// here keeps a global `gl`.

// A WebGL2 context for canvas with antialiasing, or throws with a reason.
export function createContext(canvas, attributes = {}) {
  const gl = canvas.getContext('webgl2', {
    antialias: true,
    alpha: false,
    depth: true,
    premultipliedAlpha: false,
    ...attributes,
  });
  if (!gl) throw new Error('this browser has no WebGL2');
  return gl;
}

function compileShader(gl, type, source, label) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
    const log = gl.getShaderInfoLog(shader);
    gl.deleteShader(shader);
    throw new Error(`${label} ${type === gl.VERTEX_SHADER ? 'vertex' : 'fragment'} shader: ${log}`);
  }
  return shader;
}

// A linked program with its uniform and attribute locations:
//   {program, uniforms: {name: location}, attributes: {name: index}}.
// Throws with the compiler's log on failure.
export function createProgramInfo(gl, vertexSource, fragmentSource, label = 'program') {
  const vertex = compileShader(gl, gl.VERTEX_SHADER, vertexSource, label);
  const fragment = compileShader(gl, gl.FRAGMENT_SHADER, fragmentSource, label);
  const program = gl.createProgram();
  gl.attachShader(program, vertex);
  gl.attachShader(program, fragment);
  gl.linkProgram(program);
  gl.deleteShader(vertex);
  gl.deleteShader(fragment);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
    const log = gl.getProgramInfoLog(program);
    gl.deleteProgram(program);
    throw new Error(`${label}: link failed: ${log}`);
  }
  const uniforms = {};
  const uniformCount = gl.getProgramParameter(program, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < uniformCount; i++) {
    const info = gl.getActiveUniform(program, i);
    uniforms[info.name.replace(/\[0\]$/, '')] = gl.getUniformLocation(program, info.name);
  }
  const attributes = {};
  const attributeCount = gl.getProgramParameter(program, gl.ACTIVE_ATTRIBUTES);
  for (let i = 0; i < attributeCount; i++) {
    const info = gl.getActiveAttrib(program, i);
    attributes[info.name] = gl.getAttribLocation(program, info.name);
  }
  return { program, uniforms, attributes };
}

// A buffer holding data (a typed array, or a byte size to allocate).
export function createBuffer(gl, data, usage, target) {
  const bindTarget = target || gl.ARRAY_BUFFER;
  const buffer = gl.createBuffer();
  gl.bindBuffer(bindTarget, buffer);
  gl.bufferData(bindTarget, data, usage || gl.STATIC_DRAW);
  return buffer;
}

// A vertex array over attribute descriptions:
//   [{location, buffer, size, stride = 0, offset = 0, divisor = 0}], plus an
// optional index buffer. Attributes whose location is missing (-1 or
// undefined: optimised out of the shader) are skipped. Byte strides and
// offsets are of FLOAT components.
export function createVertexArray(gl, attributes, indexBuffer) {
  const vao = gl.createVertexArray();
  gl.bindVertexArray(vao);
  for (const a of attributes) {
    if (a.location === undefined || a.location < 0) continue;
    gl.bindBuffer(gl.ARRAY_BUFFER, a.buffer);
    gl.enableVertexAttribArray(a.location);
    gl.vertexAttribPointer(a.location, a.size, gl.FLOAT, false, a.stride || 0, a.offset || 0);
    gl.vertexAttribDivisor(a.location, a.divisor || 0);
  }
  if (indexBuffer) gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, indexBuffer);
  gl.bindVertexArray(null);
  return vao;
}

// Replace the start of a buffer's contents, growing it when data is larger.
// Returns the buffer's capacity in bytes.
export function updateBuffer(gl, buffer, data, capacityBytes) {
  gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
  if (data.byteLength > capacityBytes) {
    gl.bufferData(gl.ARRAY_BUFFER, data, gl.DYNAMIC_DRAW);
    return data.byteLength;
  }
  gl.bufferSubData(gl.ARRAY_BUFFER, 0, data);
  return capacityBytes;
}

// The drawing-buffer size for the canvas's CSS size × devicePixelRatio
// (capped at maxRatio): {width, height} in device pixels.
export function displaySize(canvas, maxRatio = 3) {
  const ratio = Math.min(window.devicePixelRatio || 1, maxRatio);
  return {
    width: Math.max(1, Math.round(canvas.clientWidth * ratio)),
    height: Math.max(1, Math.round(canvas.clientHeight * ratio)),
  };
}

// Does the drawing buffer differ from displaySize()?
export function needsResize(canvas, maxRatio = 3) {
  const { width, height } = displaySize(canvas, maxRatio);
  return canvas.width !== width || canvas.height !== height;
}

// Size the drawing buffer to displaySize(). Returns true when it changed.
export function resizeCanvasToDisplaySize(canvas, maxRatio = 3) {
  const { width, height } = displaySize(canvas, maxRatio);
  if (canvas.width === width && canvas.height === height) return false;
  canvas.width = width;
  canvas.height = height;
  return true;
}
