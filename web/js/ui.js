// ui.js - the page's controls and readouts: clip picker, transport
// (play/pause, step, scrubber, frame field, reverse, slower/faster, speed,
// loop, rest pose), view buttons, the panel sheet, the shortcuts list, the
// IK panel's inputs, uploads (file picker, token field), the status line
// and the joint tooltip. Events become calls on `actions`; render(state)
// writes the state back into the DOM, touching only what changed.

import { glbUrl } from './api.js';
import { drawTrace, renderComparison } from './ik.js';
import { SHORTCUTS } from './input.js';
import { MAX_SPEED, MIN_SPEED } from './state.js';

// Speed ↔ slider position in [0, 1], logarithmic so 1× sits mid-way.
const speedFromSlider = (v) => MIN_SPEED * Math.pow(MAX_SPEED / MIN_SPEED, v);
const sliderFromSpeed = (s) => Math.log(s / MIN_SPEED) / Math.log(MAX_SPEED / MIN_SPEED);

const formatNumber = (value, digits = 4) =>
  typeof value === 'number' && isFinite(value) ? Number(value.toPrecision(digits)).toString() : '–';

function setText(element, text) {
  if (element.textContent !== text) element.textContent = text;
}

function setOptions(select, values, key) {
  if (select.dataset.key === key) return;
  select.dataset.key = key;
  select.replaceChildren(...values.map(({ value, label }) => {
    const option = document.createElement('option');
    option.value = value;
    option.textContent = label;
    return option;
  }));
}

function setSelectValue(select, value) {
  if (value != null && select.value !== value && document.activeElement !== select) select.value = value;
}

const point = (p) => `(${p.map((v) => formatNumber(v, 4)).join(', ')})`;

// What a comparison was run for, one line; out of reach says by how much.
function comparisonLabel(context) {
  if (!context) return '';
  const pose = context.rest ? 'rest pose' : `frame ${context.frame}`;
  let text = `${pose} · target ${point(context.target)} · tolerance ${formatNumber(context.tolerance, 3)} · ` +
    `chain ${context.chain.join(' → ')} (${context.chain.length} joints) · limits ${context.limits}`;
  if (context.startDistance != null && context.chainLength != null && context.startDistance > context.chainLength) {
    text += ` · out of reach: the target is ${formatNumber(context.startDistance, 4)} from ${context.chain[0]}, ` +
      `the chain is ${formatNumber(context.chainLength, 4)} long`;
  }
  return text;
}

// Bind the page. actions: {selectClip, togglePlay, step, seekFrame, setSpeed,
// setLoop, setRest, setFollow, resetView, setIkEnabled, setIkChain,
// setIkSolver, setIkIterations, setPickSlot, runComparison}.
export function createUi(doc, actions) {
  const $ = (id) => doc.getElementById(id);
  const el = {
    clipSelect: $('clip-select'), clipInfo: $('clip-info'), downloadGlb: $('download-glb'),
    connection: $('status-connection'), fps: $('status-fps'), dropped: $('status-dropped'),
    canvas: $('view'), tooltip: $('tooltip'), errorBanner: $('error-banner'), dropOverlay: $('drop-overlay'),
    follow: $('follow'), resetView: $('reset-view'),
    selection: $('selection'),
    ikPanel: $('ik-panel'), ikEnabled: $('ik-enabled'), ikStart: $('ik-start'), ikEnd: $('ik-end'),
    ikSolver: $('ik-solver'), ikMaxIterations: $('ik-max-iterations'), ikReached: $('ik-reached'), ikError: $('ik-error'),
    ikIterations: $('ik-iterations'), ikDistance: $('ik-distance'), ikMessage: $('ik-message'),
    ikTrace: $('ik-trace'), ikCompare: $('ik-compare'), ikCompareStatus: $('ik-compare-status'),
    ikTable: $('ik-table').tBodies[0], pickSlots: [...doc.querySelectorAll('input[name="pick-slot"]')],
    tokenForm: $('token-form'), tokenInput: $('token-input'), tokenCancel: $('token-cancel'),
    uploadMessage: $('upload-message'), uploadError: $('upload-error'),
    play: $('play'), stepBack: $('step-back'), stepForward: $('step-forward'),
    scrubber: $('scrubber'), frameLabel: $('frame-label'),
    speed: $('speed'), speedLabel: $('speed-label'), loop: $('loop'), rest: $('rest'),
    frameInput: $('frame-input'), reverse: $('reverse'), slower: $('slower'), faster: $('faster'),
    panelToggle: $('panel-toggle'), helpToggle: $('help-toggle'), help: $('help'), helpList: $('help-list'),
    body: $('body'), ikLimits: $('ik-limits'), ikCompareLabel: $('ik-compare-label'),
    ikTableWhole: $('ik-table'), uploadHint: $('upload-hint'), uploadRow: $('upload-row'), uploadFile: $('upload-file'),
  };
  let syncIterations = false; // the field shows the budget in force after each change
  let syncFrame = false;
  let uploadsEnabled = false;
  let shownMessages = { upload: '', ik: '' };
  const touch = typeof matchMedia === 'function' && matchMedia('(hover: none)').matches;
  el.helpList.replaceChildren(...SHORTCUTS.flatMap(([keys, what]) => {
    const dt = doc.createElement('dt'), dd = doc.createElement('dd');
    dt.textContent = keys;
    dd.textContent = what;
    return [dt, dd];
  }));
  let scrubbing = false;
  let traceKey = '';

  el.clipSelect.addEventListener('change', () => actions.selectClip(el.clipSelect.value));
  el.play.addEventListener('click', () => actions.togglePlay());
  el.stepBack.addEventListener('click', () => actions.step(-1));
  el.stepForward.addEventListener('click', () => actions.step(1));
  el.scrubber.addEventListener('pointerdown', () => { scrubbing = true; });
  el.scrubber.addEventListener('pointerup', () => { scrubbing = false; });
  el.scrubber.addEventListener('input', () => actions.seekFrame(Number(el.scrubber.value)));
  el.scrubber.addEventListener('change', () => { scrubbing = false; });
  el.speed.value = String(sliderFromSpeed(1));
  el.speed.addEventListener('input', () => {
    let speed = speedFromSlider(Number(el.speed.value));
    if (Math.abs(speed - 1) < 0.04) speed = 1; // snap to 1×
    actions.setSpeedMagnitude(Number(speed.toFixed(2)));
  });
  el.speed.addEventListener('dblclick', () => actions.setSpeedMagnitude(1));
  el.reverse.addEventListener('click', () => actions.reverse());
  el.slower.addEventListener('click', () => actions.changeSpeed(-1));
  el.faster.addEventListener('click', () => actions.changeSpeed(1));
  el.frameInput.addEventListener('change', () => {
    const n = Number(el.frameInput.value);
    if (el.frameInput.value !== '' && Number.isInteger(n)) actions.seekFrame(n);
    syncFrame = true;
  });
  el.panelToggle.addEventListener('click', () => actions.togglePanel());
  el.helpToggle.addEventListener('click', () => actions.toggleHelp());
  el.body.addEventListener('change', () => actions.setBody(el.body.checked));
  el.ikLimits.addEventListener('change', () => actions.setIkHumanLimits(el.ikLimits.checked));
  el.uploadFile.addEventListener('change', () => {
    const file = el.uploadFile.files[0];
    el.uploadFile.value = '';
    if (file) actions.upload(file);
  });
  el.loop.addEventListener('change', () => actions.setLoop(el.loop.checked));
  el.rest.addEventListener('change', () => actions.setRest(el.rest.checked));
  el.follow.addEventListener('change', () => actions.setFollow(el.follow.checked));
  el.resetView.addEventListener('click', () => actions.resetView());
  el.ikEnabled.addEventListener('change', () => actions.setIkEnabled(el.ikEnabled.checked));
  el.ikStart.addEventListener('change', () => actions.setIkChain(el.ikStart.value, el.ikEnd.value));
  el.ikEnd.addEventListener('change', () => actions.setIkChain(el.ikStart.value, el.ikEnd.value));
  el.ikSolver.addEventListener('change', () => actions.setIkSolver(el.ikSolver.value));
  el.ikMaxIterations.addEventListener('change', () => {
    const text = el.ikMaxIterations.value.trim();
    actions.setIkIterations(text === '' ? NaN : Number(text));
    syncIterations = true; // an invalid entry snaps back to the budget
  });
  for (const radio of el.pickSlots) {
    radio.addEventListener('change', () => { if (radio.checked) actions.setPickSlot(radio.value); });
  }
  el.ikCompare.addEventListener('click', () => actions.runComparison());

  const ui = {
    elements: el,

    // Ask for the admin token in the page; resolves with it, or null.
    askToken() {
      el.tokenForm.hidden = false;
      el.tokenInput.value = '';
      el.tokenInput.focus();
      return new Promise((resolve) => {
        const finish = (value) => {
          el.tokenForm.hidden = true;
          el.tokenForm.removeEventListener('submit', onSubmit);
          el.tokenCancel.removeEventListener('click', onCancel);
          resolve(value);
        };
        const onSubmit = (event) => {
          event.preventDefault();
          finish(el.tokenInput.value.trim() || null);
        };
        const onCancel = () => finish(null);
        el.tokenForm.addEventListener('submit', onSubmit);
        el.tokenCancel.addEventListener('click', onCancel);
      });
    },

    setDropping(on) {
      el.dropOverlay.hidden = !(on && uploadsEnabled);
    },

    // The joint name under the pointer at (x, y) in stage pixels, or hide.
    tooltip(text, x, y) {
      if (!text) {
        el.tooltip.hidden = true;
        return;
      }
      setText(el.tooltip, text);
      el.tooltip.style.left = `${x}px`;
      el.tooltip.style.top = `${y}px`;
      el.tooltip.hidden = false;
    },

    setCanvasCursor(kind) {
      el.canvas.classList.toggle('over-joint', kind === 'joint');
      el.canvas.classList.toggle('over-handle', kind === 'handle');
      el.canvas.classList.toggle('dragging', kind === 'dragging');
    },

    render(state) {
      // clips
      setOptions(el.clipSelect, state.clips.map((c) => ({ value: c.id, label: c.id })),
        state.clips.map((c) => c.id).join('\n'));
      setSelectValue(el.clipSelect, state.clipId);
      const clip = state.clip;
      setText(el.clipInfo, clip
        ? `${clip.names.length} joints · ${clip.frameCount} frames · ${formatNumber(clip.fps, 4)} fps · ${formatNumber(clip.height, 4)} units tall`
        : '');
      const glb = state.clipId ? glbUrl(state.clipId) : '';
      if (el.downloadGlb.getAttribute('href') !== glb) {
        el.downloadGlb.setAttribute('href', glb);
        el.downloadGlb.setAttribute('download', state.clipId ? `${state.clipId}.glb` : '');
      }
      el.downloadGlb.hidden = !state.clipId;

      // status line
      const c = state.connection;
      setText(el.connection, c.kind === 'stream' ? 'stream connected'
        : c.kind === 'http' ? 'HTTP fallback' : c.detail || 'connecting');
      el.connection.title = c.detail || '';
      el.connection.className = c.kind === 'stream' ? 'connected' : c.kind === 'http' ? 'fallback' : 'offline';
      setText(el.fps, `${state.stats.fps} fps drawn`);
      setText(el.dropped, `${state.stats.dropped} dropped`);
      el.errorBanner.hidden = !state.error;
      setText(el.errorBanner, state.error || '');

      // transport
      const tr = state.transport;
      setText(el.play, tr.playing ? 'Pause' : 'Play');
      const last = clip ? Math.max(0, clip.frameCount - 1) : 0;
      if (el.scrubber.max !== String(last)) el.scrubber.max = String(last);
      if (!scrubbing && el.scrubber.value !== String(Math.max(0, tr.frame))) el.scrubber.value = String(Math.max(0, tr.frame));
      setText(el.frameLabel, tr.rest ? 'rest pose'
        : `frame ${Math.max(0, tr.frame)} / ${last} · ${tr.t.toFixed(3)} s`);
      el.frameInput.max = String(last);
      if ((syncFrame || doc.activeElement !== el.frameInput) && el.frameInput.value !== String(Math.max(0, tr.frame))) {
        el.frameInput.value = String(Math.max(0, tr.frame));
      }
      syncFrame = false;
      if (document.activeElement !== el.speed) {
        const position = String(sliderFromSpeed(Math.abs(tr.speed)));
        if (Math.abs(Number(el.speed.value) - Number(position)) > 0.002) el.speed.value = position;
      }
      setText(el.speedLabel, `${tr.speed.toFixed(2)}×`);
      el.reverse.setAttribute('aria-pressed', String(tr.speed < 0));
      el.reverse.classList.toggle('on', tr.speed < 0);
      el.slower.disabled = Math.abs(tr.speed) <= MIN_SPEED + 1e-9;
      el.faster.disabled = Math.abs(tr.speed) >= MAX_SPEED - 1e-9;
      doc.body.classList.toggle('panel-closed', !state.panelOpen);
      el.panelToggle.setAttribute('aria-expanded', String(state.panelOpen));
      el.help.hidden = !state.help;
      el.body.checked = state.body.enabled;
      el.loop.checked = tr.loop;
      el.rest.checked = tr.rest;
      el.follow.checked = state.followCamera;

      // selection
      const names = clip ? clip.names : [];
      const selected = state.selection.selected;
      if (selected >= 0 && names[selected] && state.drawn.positions) {
        const p = state.drawn.positions[selected];
        setText(el.selection, `${names[selected]} (#${selected}) at ${p.map((v) => formatNumber(v, 4)).join(', ')}`);
      } else {
        setText(el.selection, touch ? 'Tap a joint to select it and see its name.'
          : 'Point at a joint to see its name; click it to select it.');
      }

      // IK panel
      const ik = state.ik;
      el.ikPanel.classList.toggle('off', !ik.enabled);
      el.ikEnabled.checked = ik.enabled;
      const jointOptions = names.map((name) => ({ value: name, label: name }));
      setOptions(el.ikStart, jointOptions, state.clipId + '\n' + names.join('\n'));
      setOptions(el.ikEnd, jointOptions, state.clipId + '\n' + names.join('\n'));
      setSelectValue(el.ikStart, ik.start);
      setSelectValue(el.ikEnd, ik.end);
      setSelectValue(el.ikSolver, ik.solver);
      if ((syncIterations || doc.activeElement !== el.ikMaxIterations) && el.ikMaxIterations.value !== String(ik.maxIterations))
        el.ikMaxIterations.value = String(ik.maxIterations);
      syncIterations = false;
      el.ikLimits.checked = ik.humanLimits;
      for (const radio of el.pickSlots) radio.checked = radio.value === ik.pickSlot;
      const live = ik.enabled && ik.target;
      setText(el.ikReached, live && ik.reached != null ? (ik.reached ? 'yes' : 'no') : '–');
      el.ikReached.className = live && ik.reached != null ? (ik.reached ? 'yes' : 'no') : '';
      setText(el.ikError, live ? formatNumber(ik.error) : '–');
      setText(el.ikIterations, live && ik.iterations != null ? String(ik.iterations) : '–');
      setText(el.ikDistance, live ? formatNumber(ik.distance) : '–');
      setText(el.ikMessage, ik.message || '');
      const key = `${ik.enabled}|${ik.trace.join(',')}|${ik.tolerance}|${el.ikTrace.clientWidth}`;
      if (key !== traceKey) {
        traceKey = key;
        drawTrace(el.ikTrace, ik.enabled ? ik.trace : [], ik.tolerance || 0);
      }
      el.ikCompare.disabled = !live || ik.comparison.running;
      setText(el.ikCompareStatus, ik.comparison.running ? `running ${ik.comparison.rows.length} / 12…`
        : ik.comparison.error ? `failed: ${ik.comparison.error}` : ik.comparison.rows.length ? `${ik.comparison.rows.length} runs` : '');
      renderComparison(el.ikTable, ik.comparison.rows);
      el.ikTableWhole.hidden = !ik.enabled || ik.comparison.rows.length === 0;
      setText(el.ikCompareLabel, ik.enabled ? comparisonLabel(ik.comparison.context) : '');

      // upload
      uploadsEnabled = state.uploadsEnabled;
      el.uploadRow.hidden = !state.uploadsEnabled;
      setText(el.uploadHint, state.uploadsEnabled
        ? 'Choose a .bvh file, or drop one anywhere on the page, to add it as a clip.'
        : 'Uploads are off on this server (it has no admin token).');
      setText(el.uploadMessage, state.upload.status === 'error' ? '' : state.upload.message);
      setText(el.uploadError, state.upload.status === 'error' ? state.upload.error : '');

      // a new message is brought into view (the panel scrolls, a closed sheet opens)
      const messages = { upload: el.uploadError.textContent, ik: el.ikMessage.textContent };
      for (const [key, element] of [['upload', el.uploadError], ['ik', el.ikMessage]]) {
        if (messages[key] && messages[key] !== shownMessages[key]) {
          if (!state.panelOpen) actions.togglePanel(true);
          requestAnimationFrame(() => element.scrollIntoView({ block: 'nearest' }));
        }
      }
      shownMessages = messages;
    },
  };
  return ui;
}
