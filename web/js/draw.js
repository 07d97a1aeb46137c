// draw.js - draws a given state: ground, skeleton, IK handle and, when on,
// the skinned body. draw() reads the state and writes nothing but GL and
// the canvas's drawing-buffer size; it returns the view it drew with.

import { buildSkeleton, createSkeletonRenderer, palette, pushSphere } from './bones.js';
import { cameraMatrices, updateFollow } from './camera.js';
import { resizeCanvasToDisplaySize } from './gl.js';
import { BACKGROUND, createGroundRenderer } from './ground.js';
import { chainIndices } from './ik.js';
import { vec3 } from './math.js';

export const LIGHT_DIRECTION = vec3.normalize([0.45, 0.85, 0.35]);

// A pose's positions and orientations as flat float32 arrays (J×3, J×4):
// the stream's own when it sent them so, else packed into `into`.
function flatPose(pose, into) {
  if (pose.flat) return pose.flat;
  const joints = pose.positions.length;
  if (!into.positions || into.positions.length !== joints * 3) {
    into.positions = new Float32Array(joints * 3);
    into.orientations = new Float32Array(joints * 4);
  }
  for (let j = 0; j < joints; j++) {
    into.positions.set(pose.positions[j], j * 3);
    into.orientations.set(pose.orientations ? pose.orientations[j] : [0, 0, 0, 1], j * 4);
  }
  return into;
}

// The skeleton the body is skinned to: the clip's, with the hidden joints
// (a reference root that only carries the body) cut off, so no shell is
// drawn from a still root to the walking hips, even on a frame where that
// bone happens to have its rest length, and the hips do not blend towards it.
function bodySkeleton(clip) {
  const hidden = new Set(clip.hidden);
  const parents = Int32Array.from(clip.parents, (p, j) => (hidden.has(j) || hidden.has(p) ? -1 : p));
  const rest = new Float32Array(clip.rest.length * 3);
  clip.rest.forEach((p, j) => rest.set(p, j * 3));
  return { parents, rest, endSites: clip.endSites };
}

// The renderer of one canvas. `body` is the skinned mesh of web/js/body.js
// (createBody(gl)), set once by main.js; it is drawn when state.body.enabled.
export function createRenderer(gl, canvas) {
  const skeleton = createSkeletonRenderer(gl);
  const ground = createGroundRenderer(gl);
  const view = { lightDirection: LIGHT_DIRECTION };
  const scratch = {};
  let shifted = new Float32Array(0); // positions + the display offset (rest pose shown where the body stands)
  let body = null, bodyClip = null;

  return {
    setBody(next) { body = next; bodyClip = null; },

    // Draw `pose` ({positions, orientations, flat?, offset, frame} or null)
    // of state.clip with `camera` (its follow target moves with the body).
    // `handle` is the IK handle {center, radius} or null. Returns {pose,
    // view: {viewProjection, inverseViewProjection, eye, cssWidth, cssHeight}}.
    draw(state, camera, pose, handle) {
      resizeCanvasToDisplaySize(canvas);
      gl.viewport(0, 0, canvas.width, canvas.height);
      gl.clearColor(BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      const clip = state.clip;
      if (!clip) return { pose: null, view: {} };
      const center = pose ? vec3.add(pose.positions[clip.follow] || pose.positions[0], pose.offset) : null;
      updateFollow(camera, center);
      cameraMatrices(camera, canvas.clientWidth / Math.max(1, canvas.clientHeight), view);
      const scale = clip.scale;
      ground.draw(view, {
        height: scale.ground,
        spacing: scale.gridSpacing,
        radius: scale.size * 12,
        center: [camera.target[0], camera.target[2]],
        shadow: center ? { center: [center[0], scale.ground, center[2]], radius: scale.size * 0.38, strength: 0.55 } : null,
      });
      skeleton.clear();
      const withBody = pose && body && state.body.enabled;
      if (pose) {
        const chain = new Set();
        if (state.ik.enabled) {
          const s = clip.names.indexOf(state.ik.start), e = clip.names.indexOf(state.ik.end);
          for (const j of chainIndices(clip.parents, s, e)) chain.add(j);
        }
        const hidden = new Set(clip.hidden);
        buildSkeleton(skeleton.lists, pose.positions, pose.orientations, clip.parents, clip.endSites, pose.offset,
          withBody ? { ...scale, boneRadius: scale.boneRadius * 0.5, jointRadius: scale.jointRadius * 0.8 } : scale,
          { hover: state.selection.hover, selected: state.selection.selected, chain, hidden });
        if (handle) pushSphere(skeleton.lists.overlay, handle.center, handle.radius, palette.handle, 0.9);
      }
      if (withBody) {
        if (bodyClip !== clip) { // a new clip, or the same id uploaded again
          const skeleton = bodySkeleton(clip);
          body.setSkeleton(skeleton.parents, skeleton.rest, skeleton.endSites);
          bodyClip = clip;
        }
        // the same display transform as the bones: clip space + pose.offset
        const flat = flatPose(pose, scratch);
        let positions = flat.positions;
        const [ox, oy, oz] = pose.offset;
        if (ox || oy || oz) {
          if (shifted.length !== positions.length) shifted = new Float32Array(positions.length);
          for (let i = 0; i < positions.length; i += 3) {
            shifted[i] = positions[i] + ox; shifted[i + 1] = positions[i + 1] + oy; shifted[i + 2] = positions[i + 2] + oz;
          }
          positions = shifted;
        }
        body.update(positions, flat.orientations);
        body.draw(view.viewProjection, LIGHT_DIRECTION);
      }
      skeleton.draw(view);
      return {
        pose,
        view: {
          viewProjection: view.viewProjection,
          inverseViewProjection: view.inverseViewProjection,
          eye: view.eye,
          cssWidth: canvas.clientWidth,
          cssHeight: canvas.clientHeight,
        },
      };
    },
  };
}
