// input.js - the pointer, the keyboard and picking: camera orbit/pan/zoom
// (camera.js), hover and click on joints, the IK handle's drag, keyboard
// shortcuts, and file drops. Events become actions; nothing here writes
// the state.

import { attachCameraControls } from './camera.js';
import { rayFromNdc, raySphere, vec3 } from './math.js';
import { attachDrop } from './upload.js';

// The keyboard shortcuts: [keys shown, what they do, the action].
export const SHORTCUTS = [
  ['Space', 'play / pause', (a) => a.togglePlay()],
  ['← →', 'previous / next frame', null],
  ['Shift + ← →', '10 frames back / on', null],
  ['Home End', 'first / last frame', null],
  ['R', 'reverse', (a) => a.reverse()],
  ['[ ]', 'slower / faster', null],
  ['F', 'follow the body', (a, s) => a.setFollow(!s.followCamera)],
  ['B', 'skinned body on / off', (a, s) => a.setBody(!s.body.enabled)],
  ['I', 'IK mode on / off', (a, s) => a.setIkEnabled(!s.ik.enabled)],
  ['P', 'show / hide the panel', (a) => a.togglePanel()],
  ['?', 'this list', (a) => a.toggleHelp()],
];

// The joint under a ray (nearest hit of a generous sphere), or -1.
export function pickJoint(ray, pose, clip) {
  if (!ray || !pose || !clip) return -1;
  const radius = clip.scale.jointRadius * 1.8;
  let best = -1, bestDistance = Infinity;
  const center = vec3.create();
  const hidden = new Set(clip.hidden);
  pose.positions.forEach((p, j) => {
    if (hidden.has(j)) return;
    vec3.add(p, pose.offset, center);
    const d = raySphere(ray, center, radius);
    if (d >= 0 && d < bestDistance) {
      bestDistance = d;
      best = j;
    }
  });
  return best;
}

// Wire the canvas and the document to the store ({state, actions, camera,
// displayedPose, hitHandle}) and the ui (tooltip, cursor).
export function attachInput(doc, canvas, store, ui) {
  const { state, actions, camera } = store;

  // The world ray under a client (CSS pixel) position, from the last drawn view.
  const rayAt = (clientX, clientY) => {
    if (!state.view.inverseViewProjection) return null;
    const rect = canvas.getBoundingClientRect();
    const x = ((clientX - rect.left) / rect.width) * 2 - 1;
    const y = 1 - ((clientY - rect.top) / rect.height) * 2;
    return rayFromNdc(state.view.inverseViewProjection, x, y);
  };

  let dragPointer = null;
  let press = null; // {x, y, id} of a press that may become a click

  attachCameraControls(canvas, camera, {
    onChange: () => actions.cameraChanged(),
    claim(event) {
      if (event.button !== 0) return false;
      const ray = rayAt(event.clientX, event.clientY);
      if (!ray || !actions.beginIkDrag(ray)) return false;
      dragPointer = event.pointerId;
      canvas.setPointerCapture(event.pointerId);
      ui.setCanvasCursor('dragging');
      return true;
    },
  });

  canvas.addEventListener('pointerdown', (event) => {
    press = { x: event.clientX, y: event.clientY, id: event.pointerId };
    ui.tooltip(null);
  });

  canvas.addEventListener('pointermove', (event) => {
    if (event.pointerId === dragPointer) {
      actions.dragIk(rayAt(event.clientX, event.clientY));
      return;
    }
    if (press && Math.hypot(event.clientX - press.x, event.clientY - press.y) > 4) press = null;
    if (event.buttons) return;
    const ray = rayAt(event.clientX, event.clientY);
    const onHandle = ray && store.hitHandle(ray);
    const joint = onHandle ? -1 : pickJoint(ray, store.displayedPose(), state.clip);
    actions.hover(joint);
    const rect = canvas.getBoundingClientRect();
    ui.tooltip(joint >= 0 ? state.clip.names[joint] : onHandle ? 'IK target: drag to move' : null,
      event.clientX - rect.left, event.clientY - rect.top);
    ui.setCanvasCursor(onHandle ? 'handle' : joint >= 0 ? 'joint' : null);
  });

  const endPointer = (event) => {
    if (event.pointerId === dragPointer) {
      dragPointer = null;
      actions.endIkDrag();
      ui.setCanvasCursor('handle');
      press = null;
      return;
    }
    if (event.type === 'pointerup' && press && press.id === event.pointerId) {
      actions.select(pickJoint(rayAt(event.clientX, event.clientY), store.displayedPose(), state.clip));
    }
    press = null;
  };
  canvas.addEventListener('pointerup', endPointer);
  canvas.addEventListener('pointercancel', endPointer);
  canvas.addEventListener('pointerleave', () => {
    actions.hover(-1);
    ui.tooltip(null);
  });

  // Keys: not while typing or choosing.
  doc.addEventListener('keydown', (event) => {
    const t = event.target;
    const typing = t instanceof HTMLSelectElement || t instanceof HTMLTextAreaElement ||
      (t instanceof HTMLInputElement && !['range', 'checkbox', 'radio', 'button', 'file'].includes(t.type));
    if (typing || event.ctrlKey || event.metaKey || event.altKey) return;
    const key = event.key;
    let handled = true;
    if (key === ' ') actions.togglePlay();
    else if (key === 'ArrowLeft' || key === 'ArrowRight') actions.step((key === 'ArrowLeft' ? -1 : 1) * (event.shiftKey ? 10 : 1));
    else if (key === 'Home') actions.seekFrame(0);
    else if (key === 'End') actions.seekFrame(state.clip ? state.clip.frameCount - 1 : 0);
    else if (key === '[' || key === '-') actions.changeSpeed(-1);
    else if (key === ']' || key === '+' || key === '=') actions.changeSpeed(1);
    else if (key === 'Escape' && state.help) actions.toggleHelp(false);
    else {
      const row = SHORTCUTS.find(([keys, , run]) => run && keys.toLowerCase() === key.toLowerCase());
      if (row) row[2](actions, state);
      else handled = false;
    }
    if (handled) event.preventDefault();
  });

  attachDrop(doc.body, {
    dropping: (on) => ui.setDropping(on),
    file: (file) => actions.upload(file),
  });
}
