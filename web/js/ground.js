// ground.js - the ground: an antialiased procedural grid on the plane
// y = ground (minor lines every `spacing`, major lines every 5), fading
// with distance, and a soft blob shadow under the root.

import { createBuffer, createProgramInfo, createVertexArray } from './gl.js';

// The colours the page clears to and draws grid lines with (0–1 RGB);
// tests compare screenshots against them.
export const BACKGROUND = [0.118, 0.133, 0.165];
const LINE_COLOR = [0.42, 0.46, 0.52];

const GRID_VERTEX = `#version 300 es
layout(location = 0) in vec2 a_corner; // [-1, 1]²

uniform mat4 u_viewProjection;
uniform vec2 u_center;   // world xz the grid is centred on
uniform float u_radius;  // half the side of the grid square
uniform float u_height;  // the ground's y

out vec2 v_ground;       // world xz

void main() {
  v_ground = u_center + a_corner * u_radius;
  gl_Position = u_viewProjection * vec4(v_ground.x, u_height, v_ground.y, 1.0);
}
`;

const GRID_FRAGMENT = `#version 300 es
precision highp float;

in vec2 v_ground;

uniform vec2 u_center;
uniform float u_radius;
uniform float u_spacing;
uniform vec3 u_lineColor;
uniform vec3 u_background;

out vec4 outColor;

// Coverage (0–1) of lines every period around the fragment, about one
// pixel wide whatever the distance.
float lines(vec2 coordinate, float period, float width) {
  vec2 c = coordinate / period;
  vec2 w = fwidth(c);
  vec2 d = abs(fract(c - 0.5) - 0.5) / max(w, vec2(1e-6));
  float line = 1.0 - min(min(d.x, d.y) / width, 1.0);
  // fade lines that crowd into less than a few pixels
  float crowd = clamp(1.0 - max(w.x, w.y) * 3.0, 0.0, 1.0);
  return line * crowd;
}

void main() {
  float minor = lines(v_ground, u_spacing, 1.0);
  float major = lines(v_ground, u_spacing * 5.0, 1.4);
  float fade = 1.0 - smoothstep(u_radius * 0.25, u_radius * 0.95, distance(v_ground, u_center));
  float coverage = max(minor * 0.4, major * 0.85) * fade;
  // a faint floor under the lines, brightest near the centre
  float floorTint = 0.12 * fade;
  vec3 color = mix(u_background, u_lineColor, max(coverage, floorTint));
  outColor = vec4(color, 1.0);
}
`;

const SHADOW_VERTEX = `#version 300 es
layout(location = 0) in vec2 a_corner;

uniform mat4 u_viewProjection;
uniform vec3 u_center;  // the shadow's centre on the ground
uniform float u_radius;

out vec2 v_corner;

void main() {
  v_corner = a_corner;
  vec3 world = u_center + vec3(a_corner.x * u_radius, 0.0, a_corner.y * u_radius);
  gl_Position = u_viewProjection * vec4(world, 1.0);
}
`;

const SHADOW_FRAGMENT = `#version 300 es
precision highp float;

in vec2 v_corner;
uniform float u_strength;

out vec4 outColor;

void main() {
  float r2 = dot(v_corner, v_corner);
  float alpha = u_strength * exp(-r2 * 4.0) * (1.0 - smoothstep(0.8, 1.0, r2));
  outColor = vec4(0.0, 0.0, 0.0, alpha);
}
`;

// A ground renderer on gl: {draw(view, ground)} where ground is
//   {height, spacing, radius, center: [x, z], shadow: {center: [x, y, z], radius, strength} | null}
export function createGroundRenderer(gl) {
  const grid = createProgramInfo(gl, GRID_VERTEX, GRID_FRAGMENT, 'grid');
  const shadow = createProgramInfo(gl, SHADOW_VERTEX, SHADOW_FRAGMENT, 'shadow');
  const corners = createBuffer(gl, new Float32Array([-1, -1, 1, -1, 1, 1, -1, -1, 1, 1, -1, 1]));
  const vao = createVertexArray(gl, [{ location: 0, buffer: corners, size: 2 }]);

  return {
    draw(view, ground) {
      gl.bindVertexArray(vao);
      gl.disable(gl.CULL_FACE);
      gl.enable(gl.DEPTH_TEST);
      gl.depthMask(true);
      gl.disable(gl.BLEND);
      gl.useProgram(grid.program);
      gl.uniformMatrix4fv(grid.uniforms.u_viewProjection, false, view.viewProjection);
      gl.uniform2f(grid.uniforms.u_center, ground.center[0], ground.center[1]);
      gl.uniform1f(grid.uniforms.u_radius, ground.radius);
      gl.uniform1f(grid.uniforms.u_height, ground.height);
      gl.uniform1f(grid.uniforms.u_spacing, ground.spacing);
      gl.uniform3fv(grid.uniforms.u_lineColor, LINE_COLOR);
      gl.uniform3fv(grid.uniforms.u_background, BACKGROUND);
      gl.drawArrays(gl.TRIANGLES, 0, 6);

      if (ground.shadow) {
        gl.useProgram(shadow.program);
        gl.enable(gl.BLEND);
        gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
        gl.depthMask(false);
        gl.enable(gl.POLYGON_OFFSET_FILL);
        gl.polygonOffset(-2, -2);
        gl.uniformMatrix4fv(shadow.uniforms.u_viewProjection, false, view.viewProjection);
        gl.uniform3fv(shadow.uniforms.u_center, ground.shadow.center);
        gl.uniform1f(shadow.uniforms.u_radius, ground.shadow.radius);
        gl.uniform1f(shadow.uniforms.u_strength, ground.shadow.strength);
        gl.drawArrays(gl.TRIANGLES, 0, 6);
        gl.disable(gl.POLYGON_OFFSET_FILL);
        gl.depthMask(true);
        gl.disable(gl.BLEND);
      }
      gl.bindVertexArray(null);
    },
  };
}
