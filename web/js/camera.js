// camera.js - an orbit camera (orbit, pan, zoom, follow) and its pointer
// controls (mouse, wheel, touch through pointer events).
//
// The camera is a plain object; the functions below read and change it.
// World space is the clip's: Y up, in the clip's own units. Angles are
// radians: yaw about +Y (0 looks from +Z towards -Z), pitch above the
// horizon.

import { clamp, mat4, vec3 } from './math.js';

const MAX_PITCH = (89 * Math.PI) / 180;

// A camera looking at the origin; frameScene() places it for a clip.
export function createCamera() {
  return {
    target: vec3.create(0, 0, 0),
    distance: 5,
    yaw: 0.6,
    pitch: 0.25,
    fovy: (40 * Math.PI) / 180,
    sceneSize: 2, // the clip's height: scales zoom limits and clip planes
    follow: false,
    followOffset: vec3.create(0, 0, 0), // target − root, kept while following
  };
}

// Aim at the middle of a box ({min, max} in world space) from a distance
// that shows all of it, with the default angles.
export function frameScene(camera, bounds, sceneSize) {
  camera.sceneSize = sceneSize;
  vec3.lerp(bounds.min, bounds.max, 0.5, camera.target);
  const extent = Math.max(vec3.distance(bounds.min, bounds.max) * 0.62, sceneSize * 0.9);
  camera.distance = extent / Math.tan(camera.fovy / 2);
  camera.yaw = 0.6;
  camera.pitch = 0.22;
}

// The eye position in world space.
export function cameraEye(camera, dst) {
  dst = dst || vec3.create();
  const c = Math.cos(camera.pitch);
  return vec3.set(
    camera.target[0] + camera.distance * c * Math.sin(camera.yaw),
    camera.target[1] + camera.distance * Math.sin(camera.pitch),
    camera.target[2] + camera.distance * c * Math.cos(camera.yaw),
    dst,
  );
}

// Near and far planes that keep the whole scene (ground included) and
// depth precision: both scale with the distance and the clip size.
export function clipPlanes(camera) {
  const near = Math.max(camera.distance * 0.01, camera.sceneSize * 1e-4);
  const far = camera.distance * 4 + camera.sceneSize * 60;
  return { near, far };
}

// Fill view, projection, viewProjection, inverseViewProjection (mat4) and
// eye (vec3) of `out` for a viewport of the given aspect ratio.
export function cameraMatrices(camera, aspect, out) {
  out.eye = cameraEye(camera, out.eye);
  out.view = mat4.lookAt(out.eye, camera.target, [0, 1, 0], out.view);
  const { near, far } = clipPlanes(camera);
  out.near = near;
  out.far = far;
  out.projection = mat4.perspective(camera.fovy, aspect, near, far, out.projection);
  out.viewProjection = mat4.multiply(out.projection, out.view, out.viewProjection);
  out.inverseViewProjection = mat4.invert(out.viewProjection, out.inverseViewProjection);
  return out;
}

// Turn by a pointer movement of (dx, dy) CSS pixels.
export function orbit(camera, dx, dy) {
  camera.yaw -= dx * 0.008;
  camera.pitch = clamp(camera.pitch + dy * 0.008, -MAX_PITCH, MAX_PITCH);
}

// Slide the target in the view plane so the scene follows the pointer by
// (dx, dy) CSS pixels in a viewport viewportHeight pixels tall.
export function pan(camera, dx, dy, viewportHeight) {
  const worldPerPixel = (2 * camera.distance * Math.tan(camera.fovy / 2)) / Math.max(viewportHeight, 1);
  const eye = cameraEye(camera);
  const forward = vec3.normalize(vec3.subtract(camera.target, eye));
  const right = vec3.normalize(vec3.cross(forward, [0, 1, 0]));
  const up = vec3.cross(right, forward);
  const move = vec3.scale(right, -dx * worldPerPixel);
  vec3.addScaled(move, up, dy * worldPerPixel, move);
  vec3.add(camera.target, move, camera.target);
  if (camera.follow) vec3.add(camera.followOffset, move, camera.followOffset);
}

// Move closer (factor < 1) or further (factor > 1), within limits set by
// the clip's size.
export function zoom(camera, factor) {
  camera.distance = clamp(camera.distance * factor, camera.sceneSize * 0.05, camera.sceneSize * 200);
}

// Start or stop tracking the root: while following, the target keeps its
// horizontal offset from the root (and its height).
export function setFollow(camera, on, rootPosition) {
  camera.follow = on;
  if (on && rootPosition) {
    vec3.subtract(camera.target, rootPosition, camera.followOffset);
  }
}

// Apply the follow mode for the root's current position; true when the
// target moved.
export function updateFollow(camera, rootPosition) {
  if (!camera.follow || !rootPosition) return false;
  const x = rootPosition[0] + camera.followOffset[0];
  const z = rootPosition[2] + camera.followOffset[2];
  if (x === camera.target[0] && z === camera.target[2]) return false;
  camera.target[0] = x;
  camera.target[2] = z;
  return true;
}

// ---- pointer controls --------------------------------------------------

// Orbit with the primary button (or one finger), pan with the secondary or
// middle button, shift + primary, or two fingers; zoom with the wheel or a
// pinch. `claim(event)` is asked on every pointerdown: returning true leaves
// that pointer to another tool (the IK handle). `onChange()` runs after
// every camera change. Returns a function that removes the listeners.
export function attachCameraControls(canvas, camera, { onChange, claim }) {
  const pointers = new Map(); // pointerId → {x, y, mode}
  let pinchDistance = 0;
  let pinchCenter = null;

  const twoFingerState = () => {
    const [a, b] = [...pointers.values()];
    return {
      distance: Math.hypot(a.x - b.x, a.y - b.y),
      center: { x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 },
    };
  };

  const onPointerDown = (event) => {
    if (claim && claim(event)) return;
    const mode = event.button === 2 || event.button === 1 || event.shiftKey ? 'pan' : 'orbit';
    pointers.set(event.pointerId, { x: event.clientX, y: event.clientY, mode });
    canvas.setPointerCapture(event.pointerId);
    if (pointers.size === 2) {
      const s = twoFingerState();
      pinchDistance = s.distance;
      pinchCenter = s.center;
    }
  };

  const onPointerMove = (event) => {
    const p = pointers.get(event.pointerId);
    if (!p) return;
    const dx = event.clientX - p.x;
    const dy = event.clientY - p.y;
    p.x = event.clientX;
    p.y = event.clientY;
    if (pointers.size === 1) {
      if (p.mode === 'pan') pan(camera, dx, dy, canvas.clientHeight);
      else orbit(camera, dx, dy);
    } else if (pointers.size === 2) {
      const s = twoFingerState();
      if (pinchDistance > 0 && s.distance > 0) zoom(camera, pinchDistance / s.distance);
      pan(camera, s.center.x - pinchCenter.x, s.center.y - pinchCenter.y, canvas.clientHeight);
      pinchDistance = s.distance;
      pinchCenter = s.center;
    }
    onChange();
  };

  const onPointerUp = (event) => {
    if (!pointers.delete(event.pointerId)) return;
    if (canvas.hasPointerCapture(event.pointerId)) canvas.releasePointerCapture(event.pointerId);
    if (pointers.size === 2) {
      const s = twoFingerState();
      pinchDistance = s.distance;
      pinchCenter = s.center;
    }
  };

  const onWheel = (event) => {
    event.preventDefault();
    const lines = event.deltaMode === 1 ? 16 : event.deltaMode === 2 ? 400 : 1;
    zoom(camera, Math.exp(clamp(event.deltaY * lines, -400, 400) * 0.0015));
    onChange();
  };

  const onContextMenu = (event) => event.preventDefault();

  canvas.addEventListener('pointerdown', onPointerDown);
  canvas.addEventListener('pointermove', onPointerMove);
  canvas.addEventListener('pointerup', onPointerUp);
  canvas.addEventListener('pointercancel', onPointerUp);
  canvas.addEventListener('wheel', onWheel, { passive: false });
  canvas.addEventListener('contextmenu', onContextMenu);
  return () => {
    canvas.removeEventListener('pointerdown', onPointerDown);
    canvas.removeEventListener('pointermove', onPointerMove);
    canvas.removeEventListener('pointerup', onPointerUp);
    canvas.removeEventListener('pointercancel', onPointerUp);
    canvas.removeEventListener('wheel', onWheel);
    canvas.removeEventListener('contextmenu', onContextMenu);
  };
}
