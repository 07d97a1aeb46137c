// debug.js - the test hook, installed only with ?debug in the URL:
// window.bvhd = {state, project(point), handle(), rendered(), actions}. `state` is a
// read-only view that copies what it hands out only when read (typed
// arrays become plain arrays), so drawing never copies a pose for it.

// A view of value that refuses writes at every depth.
const views = new WeakMap();
function readOnly(value) {
  if (value === null || typeof value !== 'object') return value;
  if (ArrayBuffer.isView(value)) return Array.from(value);
  if (value instanceof Set) return [...value];
  let view = views.get(value);
  if (!view) {
    view = new Proxy(value, {
      get: (target, key) => readOnly(Reflect.get(target, key)),
      set: () => false,
      deleteProperty: () => false,
      defineProperty: () => false,
    });
    views.set(value, view);
  }
  return view;
}

export function installDebugHook(win, store, canvas, afterFrame) {
  const { state } = store;
  win.bvhd = {
    state: readOnly(state),
    // CSS pixel position (client coordinates) of a world point in the last
    // drawn view: {x, y, depth}, depth in [-1, 1] when in front of the camera.
    project(point) {
      const m = state.view.viewProjection;
      if (!m) return null;
      const [x, y, z] = point;
      const w = m[3] * x + m[7] * y + m[11] * z + m[15];
      const ndcX = (m[0] * x + m[4] * y + m[8] * z + m[12]) / w;
      const ndcY = (m[1] * x + m[5] * y + m[9] * z + m[13]) / w;
      const ndcZ = (m[2] * x + m[6] * y + m[10] * z + m[14]) / w;
      const rect = canvas.getBoundingClientRect();
      return { x: rect.left + ((ndcX + 1) / 2) * rect.width, y: rect.top + ((1 - ndcY) / 2) * rect.height, depth: ndcZ };
    },
    // The IK handle's centre in display (world) space, or null.
    handle() {
      const h = store.handle();
      return h ? { center: Array.from(h.center), radius: h.radius } : null;
    },
    // Resolves at the end of the next frame, when the panel and canvas show
    // the state: a test reading state and page together awaits it first.
    rendered: () => new Promise((resolve) => afterFrame(resolve)),
    actions: store.actions,
  };
}
