// main.js - puts the viewer together: the state module (state.js, the only
// mutator), the input module (input.js: pointer, keyboard, picking), the
// draw module (draw.js, draws a given state), the page's controls (ui.js),
// the skinned body (body.js, drawn when the Body toggle is on) and, with
// ?debug, the test hook (debug.js). A frame is drawn only when something
// changed.

import { createBody } from './body.js';
import { createContext, needsResize } from './gl.js';
import { createRenderer } from './draw.js';
import { attachInput } from './input.js';
import { createStore } from './state.js';
import { createUi } from './ui.js';

const params = new URLSearchParams(location.search);
const canvas = document.getElementById('view');
const gl = createContext(canvas);
const renderer = createRenderer(gl, canvas);
let ui = null;
const store = createStore({
  forceHttp: params.get('transport') === 'http',
  askToken: () => ui.askToken(),
});
const { state, actions, camera } = store;
ui = createUi(document, actions);
attachInput(document, canvas, store, ui);

let needsDraw = true;
store.onChange(() => { needsDraw = true; });

renderer.setBody(createBody(gl));

// Callbacks run at the end of the next frame, once the page shows the state
// (the debug hook's rendered()).
const afterFrame = [];
if (params.has('debug')) {
  import('./debug.js').then((module) => module.installDebugHook(window, store, canvas, (done) => afterFrame.push(done)));
}

let drawsThisSecond = 0;
let secondStart = performance.now();

function frame(now) {
  requestAnimationFrame(frame);
  if (needsResize(canvas)) needsDraw = true;
  if (needsDraw) {
    needsDraw = false;
    const pose = store.displayedPose();
    actions.posing(pose);
    const drawn = renderer.draw(state, camera, pose, store.handle());
    actions.drawn(drawn.pose, drawn.view);
    drawsThisSecond++;
  }
  if (now - secondStart >= 1000) {
    actions.setFps(Math.round((drawsThisSecond * 1000) / (now - secondStart)));
    drawsThisSecond = 0;
    secondStart = now;
  }
  ui.render(state);
  for (const done of afterFrame.splice(0)) done();
}

requestAnimationFrame(frame);
store.start();
