// tinviz viewer page script (docs/viewer.md). Plain JavaScript, no libraries, no build step:
// it is embedded in the binary and served at /viewer.js. It talks only to the HTTP API of
// docs/viewer.md:
//   GET /api/info, GET|PATCH /api/scene, GET /api/frame, GET /api/histogram,
//   POST|DELETE /api/keyframes, GET /api/path.
//
// The feedback loop (the reason for most of the structure below):
//   - every change is a PATCH of a partial scene; at most one PATCH is in flight and the ones
//     waiting are merged into one (the newest camera wins), so a fast drag never builds a queue;
//   - every view (combined, overview, channel-i) has one loader with at most one frame request
//     in flight; a change while it is in flight only marks it dirty, and when the answer comes
//     the loader asks once more for the newest state — never for the states in between;
//   - while the user drags or flies the loaders ask for quality=preview; 150 ms after the last
//     input they ask for quality=full.
// window.tinviz exposes the state that tests and benchmarks read.
'use strict';

(() => {

// ---------------------------------------------------------------------------------------------
// Small helpers

const $ = (sel, root = document) => root.querySelector(sel);
const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));
const now = () => performance.now();

// Vectors as [x, y, z] arrays; the same formulas as host/scene/camera_path.cpp.
const vadd = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const vsub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const vscale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const vdot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const vcross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const vlen = (a) => Math.sqrt(vdot(a, a));
const vnorm = (a) => { const l = vlen(a); return l > 0 ? vscale(a, 1 / l) : a.slice(); };
const radians = (deg) => deg * Math.PI / 180;
// Rodrigues' formula: v rotated by `angle` radians about the unit axis k (right-handed).
const vrotate = (v, k, angle) => {
  const c = Math.cos(angle), s = Math.sin(angle);
  return vadd(vadd(vscale(v, c), vscale(vcross(k, v), s)), vscale(k, (1 - c) * vdot(k, v)));
};

// Numbers for display and for JSON: short, without float noise.
function fmtNum(x, digits) {
  if (!Number.isFinite(x)) return String(x);
  const r = Number(x.toFixed(digits));
  return String(Object.is(r, -0) ? 0 : r);
}
const fmtVec = (v, digits) => v.map((x) => fmtNum(x, digits)).join(', ');
const round6 = (v) => v.map((x) => Number(x.toFixed(6)));

// Colours: the API uses [r, g, b] in [0, 1]; <input type=color> uses #rrggbb.
const toHex = (rgb) => '#' + rgb.map((c) => Math.round(clamp(c, 0, 1) * 255).toString(16).padStart(2, '0')).join('');
const fromHex = (hex) => [1, 3, 5].map((i) => Number((parseInt(hex.slice(i, i + 2), 16) / 255).toFixed(4)));
const cssRgb = (rgb, alpha = 1) => `rgba(${rgb.map((c) => Math.round(clamp(c, 0, 1) * 255)).join(',')},${alpha})`;
// Lighter version of a colour for lines drawn over bars of the same colour.
const lighten = (rgb, t) => rgb.map((c) => c + (1 - c) * t);
// Fiji's channel order, used only when neither the histogram nor the scene names a colour.
const FIJI = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0.5], [0, 1, 1], [1, 0, 1], [1, 1, 0]];

// "1, 2, 3" (commas or spaces) → [1, 2, 3], or null.
function parseVec3(text) {
  const parts = text.trim().split(/[\s,;]+/).filter((s) => s.length);
  if (parts.length !== 3) return null;
  const v = parts.map(Number);
  return v.every(Number.isFinite) ? v : null;
}

// Text inputs swallow the navigation keys; checkboxes and buttons do not.
function isTextInput(el) {
  if (!el) return false;
  if (el.tagName === 'TEXTAREA' || el.tagName === 'SELECT' || el.isContentEditable) return true;
  if (el.tagName !== 'INPUT') return false;
  return !['checkbox', 'radio', 'button', 'submit', 'reset', 'color', 'range', 'file'].includes(el.type);
}

function downloadBlob(blob, name) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);  // after the download has started
}

// ---------------------------------------------------------------------------------------------
// State

const state = {
  info: null,
  scene: null,          // the last scene the server answered with
  version: -1,          // the newest scene version known (PATCH answers, GET /api/scene)
  extent: [1, 1, 1],    // µm, from /api/info extent_um
  diag: 1,              // |extent|: fly step = diag / 100
  integerData: true,    // uint8 / uint16: window and control-point values are whole numbers
  camera: null,         // {eye, look_at, up, fov}: the page's camera, sent with every move
  interacting: false,   // true from an input until 150 ms of stillness
  fullTimer: 0,
  channels: [],         // per channel: {index, view (loader), panel (histogram), ...}
  selectedPanel: null,  // histogram panel holding the selected control point
  keyframeCount: 0,
};

// What tests and benchmarks read (see the brief in docs/viewer.md's "The page").
const tinviz = {
  ready: false,
  camera: null,
  quality: null,
  frameMs: null,
  sceneVersion: null,
  keyframeCount: 0,
  framesShown: 0,
  // Input event -> first preview / the full frame on screen; and the full frame counted from
  // the moment the input stopped (the 150 ms stillness wait excluded), the viewer's target.
  latency: { lastPreviewMs: null, lastFullMs: null, lastFullAfterStillMs: null },
  errors: [],          // uncaught script errors (a test fails on any)
  lastError: null,     // the text of the error line
};
window.tinviz = tinviz;
window.addEventListener('error', (e) => tinviz.errors.push(String(e.message || e)));
window.addEventListener('unhandledrejection', (e) => tinviz.errors.push(String(e.reason && e.reason.stack || e.reason)));

// ---------------------------------------------------------------------------------------------
// Errors and requests

const errorEl = $('#error');
errorEl.addEventListener('click', () => { errorEl.hidden = true; });

function showError(message) {
  tinviz.lastError = message;
  errorEl.textContent = message;
  errorEl.hidden = false;
  console.warn('tinviz:', message);
}
function clearError() {
  errorEl.hidden = true;
}

// One request. Every failure goes to the error line; a 4xx also re-syncs the page from the
// server, since the page's idea of the scene was evidently not the server's.
async function api(method, path, body) {
  const opts = { method, cache: 'no-store', headers: {} };
  if (body !== undefined) {
    opts.headers['Content-Type'] = 'application/json';
    opts.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(path, opts);
  } catch (err) {
    showError(`${method} ${path}: server unreachable (${err.message})`);
    return { ok: false, status: 0, data: null, res: null };
  }
  const type = res.headers.get('Content-Type') || '';
  let data = null;
  if (type.includes('json')) data = await res.json().catch(() => null);
  else if (!res.ok) data = { error: (await res.text().catch(() => '')).trim() };
  if (!res.ok) {
    const msg = (data && data.error) || res.statusText || 'failed';
    showError(`${method} ${path.split('?')[0]}: ${res.status} ${msg}`);
    if (res.status >= 400 && res.status < 500) scheduleResync();
  }
  return { ok: res.ok, status: res.status, data, res };
}

// ---------------------------------------------------------------------------------------------
// PATCH queue: at most one PATCH in flight; what arrives meanwhile is merged into one.

const patchQueue = { inFlight: false, pending: null, waiters: [], records: [], hooks: [] };

// Merge b into a as the server would merge them one after the other: channels element by
// element, other objects field by field (so a later camera replaces an earlier one's fields),
// everything else replaced.
function mergePatch(a, b) {
  if (!a) return JSON.parse(JSON.stringify(b));
  const out = a;
  for (const [key, value] of Object.entries(b)) {
    if (key === 'channels' && Array.isArray(value) && Array.isArray(out.channels)) {
      value.forEach((ch, i) => { out.channels[i] = Object.assign(out.channels[i] || {}, JSON.parse(JSON.stringify(ch))); });
    } else if (value && typeof value === 'object' && !Array.isArray(value) &&
               out[key] && typeof out[key] === 'object' && !Array.isArray(out[key])) {
      out[key] = Object.assign(out[key], JSON.parse(JSON.stringify(value)));
    } else {
      out[key] = JSON.parse(JSON.stringify(value));
    }
  }
  return out;
}

// Returns a promise of {ok, scene, version}; `record` is a latency record of the input;
// `onAnswer(result)` runs synchronously when the answer arrives, before anything it triggers
// (histogram refreshes) is requested.
function patchScene(patch, record, onAnswer) {
  return new Promise((resolve) => {
    patchQueue.pending = mergePatch(patchQueue.pending, patch);
    patchQueue.waiters.push(resolve);
    if (onAnswer) patchQueue.hooks.push(onAnswer);
    if (record) patchQueue.records.push(record);
    pumpPatches();
  });
}

// The patch for channel i only: earlier elements {} leave their channels alone.
function channelPatch(i, fields) {
  const channels = [];
  for (let k = 0; k < i; ++k) channels.push({});
  channels.push(fields);
  return { channels };
}

async function pumpPatches() {
  if (patchQueue.inFlight || !patchQueue.pending) return;
  const body = patchQueue.pending, waiters = patchQueue.waiters, records = patchQueue.records;
  const hooks = patchQueue.hooks;
  patchQueue.pending = null;
  patchQueue.waiters = [];
  patchQueue.records = [];
  patchQueue.hooks = [];
  patchQueue.inFlight = true;
  const touched = new Set();
  if (Array.isArray(body.channels)) body.channels.forEach((c, i) => { if (c && Object.keys(c).length) touched.add(i); });
  const r = await api('PATCH', '/api/scene', body);
  let result = { ok: false, scene: null, version: state.version };
  if (r.ok) {
    const header = r.res.headers.get('X-Tinviz-Scene-Version');
    const version = header !== null ? Number(header) : state.version + 1;
    state.version = Math.max(state.version, version);
    state.scene = r.data;
    records.forEach((rec) => { rec.version = version; });
    result = { ok: true, scene: r.data, version };
    hooks.forEach((h) => h(result));
    // Frames first: the user is waiting for the image, the panels below can follow.
    if (!patchQueue.pending) requestFrames();
    clearError();
    touched.forEach((i) => state.channels[i] && state.channels[i].panel.refresh());
    applySceneToChannels(r.data);
    if (body.render) applyViewSizes();
  } else {
    hooks.forEach((h) => h(result));
    dropLatencyRecords(records);
  }
  patchQueue.inFlight = false;
  waiters.forEach((w) => w(result));
  if (patchQueue.pending) pumpPatches();
  requestFrames();  // the loaders coalesce: this never queues more than one frame per view
}

// ---------------------------------------------------------------------------------------------
// Interaction timing: preview while the input moves, full 150 ms after it stops.

const STILL_MS = 150;

function noteInput() {
  state.interacting = true;
  clearTimeout(state.fullTimer);
  state.fullTimer = setTimeout(onStill, STILL_MS);
}

function onStill() {
  state.interacting = false;
  state.stillAt = performance.now();
  // With a PATCH under way its answer requests the frames (then at full quality).
  if (!patchQueue.inFlight && !patchQueue.pending) requestFrames();
}

const desiredQuality = () => (state.interacting ? 'preview' : 'full');

// Latency records: one per camera-changing input, {t: performance.now() at the event,
// version: the scene version the PATCH carrying it returned}.
let latencyRecords = [];
function newLatencyRecord(t) {
  const rec = { t, version: null, previewDone: false, done: false };
  latencyRecords.push(rec);
  if (latencyRecords.length > 2000) latencyRecords = latencyRecords.slice(-1000);
  return rec;
}
function dropLatencyRecords(records) {
  const gone = new Set(records);
  latencyRecords = latencyRecords.filter((r) => !gone.has(r));
}
// A combined image was shown: settle the records it reflects (time to the newest input).
function settleLatency(version, quality, shownAt) {
  let preview = null, full = null;
  for (const r of latencyRecords) {
    if (r.version === null || version < r.version) continue;
    if (quality === 'preview' && !r.previewDone) {
      r.previewDone = true;
      if (!preview || r.t > preview.t) preview = r;
    }
    if (quality === 'full') {
      r.done = true;
      if (!full || r.t > full.t) full = r;
    }
  }
  if (preview) tinviz.latency.lastPreviewMs = Math.round((shownAt - preview.t) * 10) / 10;
  if (full) tinviz.latency.lastFullMs = Math.round((shownAt - full.t) * 10) / 10;
  if (full && state.stillAt >= full.t) {
    tinviz.latency.lastFullAfterStillMs = Math.round((shownAt - state.stillAt) * 10) / 10;
  }
  latencyRecords = latencyRecords.filter((r) => !r.done);
}

// ---------------------------------------------------------------------------------------------
// Frame loaders: one per view, at most one request in flight each.

class ViewLoader {
  constructor(view, img, onShown) {
    this.view = view;
    this.img = img;
    this.onShown = onShown;
    this.inFlight = false;
    this.dirty = false;
    this.url = null;
    this.shown = { version: -1, quality: null, frameMs: null, size: null };
    this.onDone = null;
  }

  // Ask for the newest state, unless what is on screen already is it (full is never replaced
  // by a preview of the same version). Returns true if a request started or was queued.
  request() {
    if (this.inFlight) { this.dirty = true; return true; }
    const quality = desiredQuality();
    const s = this.shown;
    if (s.version >= state.version && (s.quality === 'full' || s.quality === quality)) return false;
    this.inFlight = true;
    this.fetchOnce(quality).finally(() => {
      this.inFlight = false;
      if (this.onDone) this.onDone(this);
      if (this.dirty) { this.dirty = false; this.request(); }
    });
    return true;
  }

  async fetchOnce(quality) {
    const path = `/api/frame?view=${encodeURIComponent(this.view)}&quality=${quality}`;
    const r = await api('GET', path);
    if (!r.ok) return;
    const h = r.res.headers;
    const version = Number(h.get('X-Tinviz-Scene-Version'));
    const shownQuality = h.get('X-Tinviz-Quality') || quality;
    const frameMs = h.has('X-Tinviz-Frame-Ms') ? Number(h.get('X-Tinviz-Frame-Ms')) : null;
    const size = h.get('X-Tinviz-Size');
    const blob = await r.res.blob();
    const url = URL.createObjectURL(blob);
    // Decode before swapping so the old image stays until the new one can be drawn.
    await new Promise((resolve) => {
      this.img.onload = resolve;
      this.img.onerror = () => { showError(`${this.view}: the image could not be decoded`); resolve(); };
      this.img.src = url;
    });
    const shownAt = now();
    if (this.url) URL.revokeObjectURL(this.url);
    this.url = url;
    if (Number.isFinite(version)) state.version = Math.max(state.version, version);
    this.shown = { version: Number.isFinite(version) ? version : state.version, quality: shownQuality, frameMs, size };
    if (this.onShown) this.onShown(this.shown, shownAt);
  }

  get settled() {
    return !this.inFlight && !this.dirty && this.shown.quality === 'full' && this.shown.version >= state.version;
  }
}

const combinedImg = $('#combined');
const combinedLoader = new ViewLoader('combined', combinedImg, onCombinedShown);
const overviewLoader = new ViewLoader('overview', $('#overview'));
// The channel views and the overview come out of the same render as the combined image (the
// server caches a frame's images by version), so they are asked for after it: cheap, and they
// never compete with the combined view for the browser's connections.
combinedLoader.onDone = () => secondaryLoaders().forEach((l) => l.request());
const secondaryLoaders = () => [overviewLoader, ...state.channels.map((c) => c.view)];
const allLoaders = () => [combinedLoader, ...secondaryLoaders()];

function requestFrames() {
  if (!state.camera) return;  // not initialised yet
  if (!combinedLoader.request()) secondaryLoaders().forEach((l) => l.request());
}

function onCombinedShown(shown, shownAt) {
  tinviz.quality = shown.quality;
  tinviz.frameMs = shown.frameMs;
  tinviz.sceneVersion = shown.version;
  tinviz.framesShown += 1;
  settleLatency(shown.version, shown.quality, shownAt);
  if (shown.quality === 'full') tinviz.ready = true;
  const status = $('#status');
  status.textContent = '';
  const q = document.createElement('span');
  q.className = shown.quality === 'full' ? 'q-full' : 'q-preview';
  q.textContent = shown.quality;
  status.append(q, ` · ${shown.frameMs !== null ? fmtNum(shown.frameMs, 1) + ' ms' : '? ms'}` +
                   ` · ${shown.size || ''} · scene v${shown.version}`);
}

// ---------------------------------------------------------------------------------------------
// Camera: eye / look_at / up / fov, moved as host/scene/camera_path.cpp moves it.

// A "rig" is the camera as eye + orthonormal (forward, up) + distance to look_at.
function toRig(cam) {
  let d = vsub(cam.look_at, cam.eye);
  let dist = vlen(d);
  if (!(dist > 1e-9)) { d = [0, 0, 1]; dist = state.diag / 2; }
  const forward = vnorm(d);
  let up = vsub(cam.up, vscale(forward, vdot(cam.up, forward)));
  if (!(vlen(up) > 1e-9)) up = Math.abs(forward[1]) < 0.9 ? [0, -1, 0] : [0, 0, 1];
  up = vsub(up, vscale(forward, vdot(up, forward)));
  return { eye: cam.eye.slice(), forward, up: vnorm(up), dist, fov: cam.fov };
}
const fromRig = (r) => ({ eye: r.eye, look_at: vadd(r.eye, vscale(r.forward, r.dist)), up: r.up, fov: r.fov });
const rigRight = (r) => vcross(r.forward, r.up);  // forward × up = right (image columns)
// Rounding accumulates over many incremental moves; re-orthonormalising keeps the basis exact.
function orthonormalize(r) {
  r.forward = vnorm(r.forward);
  r.up = vnorm(vsub(r.up, vscale(r.forward, vdot(r.up, r.forward))));
}

const Nav = {
  // The whole pyramid moves: eye and look_at together.
  translate(r, forwardUm, rightUm, upUm) {
    r.eye = vadd(vadd(vadd(r.eye, vscale(r.forward, forwardUm)), vscale(rigRight(r), rightUm)), vscale(r.up, upUm));
  },
  // yaw > 0 turns the view to the right (about −up), at the eye.
  yaw(r, deg) { r.forward = vrotate(r.forward, r.up, -radians(deg)); orthonormalize(r); },
  // pitch > 0 tilts the view up (about right), at the eye.
  pitch(r, deg) {
    const right = rigRight(r);
    r.forward = vrotate(r.forward, right, radians(deg));
    r.up = vrotate(r.up, right, radians(deg));
    orthonormalize(r);
  },
  // roll > 0 turns the up vector towards the right.
  roll(r, deg) { r.up = vrotate(r.up, r.forward, radians(deg)); orthonormalize(r); },
  // A rigid turn of the rig about the target: azimuth about up (> 0 moves the eye right), then
  // elevation about the new right (> 0 moves the eye up); the camera then aims at the target.
  orbit(r, target, azDeg, elDeg) {
    let offset = vsub(r.eye, target);
    const distance = vlen(offset);
    if (!(distance > 1e-9)) return;
    const u = r.up, az = radians(azDeg);
    offset = vrotate(offset, u, az);
    r.forward = vrotate(r.forward, u, az);
    orthonormalize(r);
    const right = rigRight(r), el = -radians(elDeg);
    offset = vrotate(offset, right, el);
    r.forward = vrotate(r.forward, right, el);
    r.up = vrotate(r.up, right, el);
    r.eye = vadd(target, vscale(offset, distance / vlen(offset)));
    const view = vnorm(vsub(target, r.eye));
    let up = vsub(r.up, vscale(view, vdot(r.up, view)));
    if (!(vlen(up) > 1e-9)) up = vsub(r.forward, vscale(view, vdot(r.forward, view)));
    r.forward = view;
    r.up = up;
    r.dist = distance;
    orthonormalize(r);
  },
  // Towards look_at (> 0) or away; the eye may pass into the volume: when it would reach
  // look_at, look_at is pushed ahead by the same amount.
  dolly(r, amountUm) {
    const minDist = state.diag / 200;
    r.eye = vadd(r.eye, vscale(r.forward, amountUm));
    if (amountUm > 0 && r.dist - amountUm < minDist) return;  // look_at moved with the eye
    r.dist -= amountUm;
  },
};

function setCamera(cam) {
  state.camera = { eye: cam.eye.slice(), look_at: cam.look_at.slice(), up: cam.up.slice(), fov: cam.fov };
  tinviz.camera = { eye: cam.eye.slice(), look_at: cam.look_at.slice(), up: cam.up.slice(), fov: cam.fov };
  updateCameraFields();
}

const cameraPatch = () => ({
  camera: {
    eye: round6(state.camera.eye), look_at: round6(state.camera.look_at),
    up: round6(state.camera.up), fov_deg: Number(state.camera.fov.toFixed(6)),
  },
});

// One camera-changing input: apply `move` to the rig, then PATCH (coalesced) and preview.
function moveCamera(move, eventTime) {
  if (!state.camera) return;
  const rig = toRig(state.camera);
  move(rig);
  setCamera(fromRig(rig));
  const rec = newLatencyRecord(eventTime);
  noteInput();
  patchScene(cameraPatch(), rec);
}

// The camera of a scene as the page keeps it (the server sends it explicit; the fallbacks
// cover a scene that says direction / eye_distance_px instead).
function cameraFromScene(scene) {
  const c = (scene && scene.camera) || {};
  if (!Array.isArray(c.eye)) return null;
  let lookAt = c.look_at;
  if (!Array.isArray(lookAt) && Array.isArray(c.direction)) {
    const centre = vscale(state.extent, 0.5);
    lookAt = vadd(c.eye, vscale(vnorm(c.direction), Math.max(vlen(vsub(centre, c.eye)), state.diag / 2)));
  }
  if (!Array.isArray(lookAt)) lookAt = vscale(state.extent, 0.5);
  let fov = c.fov_deg;
  if (!Number.isFinite(fov) && Number.isFinite(c.eye_distance_px))
    fov = 2 * Math.atan(renderSize()[1] / 2 / c.eye_distance_px) * 180 / Math.PI;
  if (!Number.isFinite(fov)) fov = 30;
  return { eye: c.eye.slice(), look_at: lookAt.slice(), up: Array.isArray(c.up) ? c.up.slice() : [0, -1, 0], fov };
}

function resetView() {
  patchScene({ camera: null }).then((r) => {
    // The server re-frames; its answer carries the explicit default camera.
    if (r.ok && !patchQueue.pending) { const cam = cameraFromScene(r.scene); if (cam) setCamera(cam); }
  });
}
// ---- the combined view's mouse ----

const combinedBox = $('#combined-box');
let drag = null;
const ORBIT_DEG_PER_PX = 0.4;

combinedBox.addEventListener('contextmenu', (e) => e.preventDefault());  // right-drag pans
combinedBox.addEventListener('pointerdown', (e) => {
  if (e.button !== 0 && e.button !== 2) return;
  e.preventDefault();
  // Take focus away from any text field, so the keys fly the camera after a click here.
  if (document.activeElement && document.activeElement !== document.body) document.activeElement.blur();
  drag = { id: e.pointerId, mode: e.button === 2 || e.shiftKey ? 'pan' : 'orbit', x: e.clientX, y: e.clientY };
  combinedBox.setPointerCapture(e.pointerId);
  combinedBox.classList.add('dragging');
});
combinedBox.addEventListener('pointermove', (e) => {
  if (!drag || e.pointerId !== drag.id) return;
  const t = now();
  const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
  if (!dx && !dy) return;
  drag.x = e.clientX;
  drag.y = e.clientY;
  if (drag.mode === 'orbit') {
    // Grab-the-specimen feel: dragging right turns it right, i.e. the eye goes left.
    moveCamera((r) => Nav.orbit(r, vadd(r.eye, vscale(r.forward, r.dist)), -dx * ORBIT_DEG_PER_PX, dy * ORBIT_DEG_PER_PX), t);
  } else {
    // The point under the cursor follows it, in the plane of look_at.
    moveCamera((r) => {
      const umPerPx = 2 * r.dist * Math.tan(radians(r.fov) / 2) / combinedBox.clientHeight;
      Nav.translate(r, 0, -dx * umPerPx, dy * umPerPx);
    }, t);
  }
});
function endDrag(e) {
  if (!drag || e.pointerId !== drag.id) return;
  drag = null;
  combinedBox.classList.remove('dragging');
  if (combinedBox.hasPointerCapture(e.pointerId)) combinedBox.releasePointerCapture(e.pointerId);
}
combinedBox.addEventListener('pointerup', endDrag);
combinedBox.addEventListener('pointercancel', endDrag);
combinedBox.addEventListener('wheel', (e) => {
  e.preventDefault();
  const t = now();
  // One notch = 100 px of deltaY (3 lines); a notch moves 10 % of the distance to look_at,
  // but at least 1/100 of the diagonal so that the eye keeps moving once inside the volume.
  const notches = clamp(-e.deltaY / (e.deltaMode === 1 ? 3 : e.deltaMode === 2 ? 0.1 : 100), -5, 5);
  if (!notches) return;
  moveCamera((r) => Nav.dolly(r, notches * Math.max(0.1 * r.dist, state.diag / 100)), t);
}, { passive: false });

// ---- keys (only when no text field has the focus) ----

// A focused slider (iso value, clip position) keeps the keys that move it; the others still fly.
const SLIDER_KEYS = new Set(['ArrowLeft', 'ArrowRight', 'ArrowUp', 'ArrowDown', 'Home', 'End', 'PageUp', 'PageDown']);
document.addEventListener('keydown', (e) => {
  if (isTextInput(document.activeElement) || e.ctrlKey || e.metaKey || e.altKey) return;
  const a = document.activeElement;
  if (a && a.tagName === 'INPUT' && a.type === 'range' && SLIDER_KEYS.has(e.key)) return;
  const t = now();
  const boost = e.shiftKey ? 5 : 1;
  const step = state.diag / 100 * boost;  // fly speed: 1/100 of the diagonal per press
  const turn = 2 * boost;                 // degrees per press
  const moves = {
    KeyW: (r) => Nav.translate(r, step, 0, 0),
    KeyS: (r) => Nav.translate(r, -step, 0, 0),
    KeyA: (r) => Nav.translate(r, 0, -step, 0),
    KeyD: (r) => Nav.translate(r, 0, step, 0),
    KeyQ: (r) => Nav.translate(r, 0, 0, step),
    KeyE: (r) => Nav.translate(r, 0, 0, -step),
    ArrowLeft: (r) => Nav.yaw(r, -turn),
    ArrowRight: (r) => Nav.yaw(r, turn),
    ArrowUp: (r) => Nav.pitch(r, turn),
    ArrowDown: (r) => Nav.pitch(r, -turn),
    KeyZ: (r) => Nav.roll(r, -turn),
    KeyC: (r) => Nav.roll(r, turn),
  };
  if (moves[e.code]) {
    e.preventDefault();
    moveCamera(moves[e.code], t);
  } else if (e.code === 'KeyR' && !e.shiftKey) {
    e.preventDefault();
    resetView();
  } else if (e.key === 'Delete' || e.key === 'Backspace') {
    if (state.selectedPanel) { e.preventDefault(); state.selectedPanel.removeSelected(); }
  }
});

// ---- numeric camera fields ----

const camFields = { eye: $('#eye'), look_at: $('#look-at'), up: $('#up'), fov: $('#fov') };

function updateCameraFields() {
  const c = state.camera;
  if (!c) return;
  const set = (el, text) => { if (document.activeElement !== el) { el.value = text; el.classList.remove('invalid'); } };
  set(camFields.eye, fmtVec(c.eye, 2));
  set(camFields.look_at, fmtVec(c.look_at, 2));
  set(camFields.up, fmtVec(vnorm(c.up), 4));
  set(camFields.fov, fmtNum(c.fov, 2));
}

function applyCameraFields() {
  if (!state.camera) return;
  const eye = parseVec3(camFields.eye.value), lookAt = parseVec3(camFields.look_at.value);
  const up = parseVec3(camFields.up.value), fov = Number(camFields.fov.value);
  const bad = [];
  camFields.eye.classList.toggle('invalid', !eye);
  camFields.look_at.classList.toggle('invalid', !lookAt);
  camFields.up.classList.toggle('invalid', !up);
  const fovOk = Number.isFinite(fov) && fov > 0 && fov <= 179;
  camFields.fov.classList.toggle('invalid', !fovOk);
  if (!eye) bad.push('eye');
  if (!lookAt) bad.push('look at');
  if (!up) bad.push('up');
  if (bad.length) return showError(`camera: ${bad.join(', ')}: expected three numbers "x, y, z"`);
  if (!fovOk) return showError('camera: fov must be a number of degrees in (0, 179]');
  const view = vsub(lookAt, eye);
  if (!(vlen(view) > 1e-9)) return showError('camera: look at must differ from eye');
  if (!(vlen(vcross(vnorm(view), up)) > 1e-6)) return showError('camera: up must not be parallel to the view direction');
  setCamera({ eye, look_at: lookAt, up, fov });
  patchScene(cameraPatch());
}

for (const el of Object.values(camFields)) {
  el.addEventListener('change', applyCameraFields);
  el.addEventListener('keydown', (e) => { if (e.key === 'Enter') { e.preventDefault(); applyCameraFields(); } });
}
$('#reset-view').addEventListener('click', resetView);

// ---------------------------------------------------------------------------------------------
// Histogram panels: bars, opacity curve, Bezier control polygon, window handles.

// Opacity curve of control points, as the casters see it: Bezier pieces split where
// consecutive points share x (a vertical step there; docs/transfer-functions.md).
function bezierAt(pts, s) {
  const p = pts.map((q) => q.slice());
  for (let r = p.length - 1; r > 0; --r)
    for (let i = 0; i < r; ++i) { p[i][0] += (p[i + 1][0] - p[i][0]) * s; p[i][1] += (p[i + 1][1] - p[i][1]) * s; }
  return p[0];
}
function localCurve(pts) {
  const out = [], n = pts.length;
  const emit = (a, b) => {
    const piece = pts.slice(a, b + 1);
    if (piece.length === 1) out.push(piece[0].slice());
    else for (let k = 0; k <= 96; ++k) out.push(bezierAt(piece, k / 96));
  };
  let start = 0, i = 1;
  while (i < n) {
    if (pts[i][0] === pts[i - 1][0]) {
      let j = i;
      while (j + 1 < n && pts[j + 1][0] === pts[i - 1][0]) ++j;
      emit(start, i - 1);
      start = j;
      i = j + 1;
    } else ++i;
  }
  emit(start, n - 1);
  return out;
}

const PAD = { l: 30, r: 8, t: 16, b: 15 };  // plot margins, CSS px (the top one holds the handles' grips)
const HIT_POINT_PX = 7, HIT_HANDLE_PX = 5;

class HistogramPanel {
  constructor(channel, root) {
    this.ch = channel;
    this.root = root;
    this.canvas = $('canvas.histogram', root);
    this.canvas.id = `histogram-${channel.index}`;
    this.ctx = this.canvas.getContext('2d');
    this.readout = $('.readout', root);
    this.data = null;        // the last /api/histogram answer
    this.points = [];        // control points as shown (local while editing)
    this.window = [0, 1];
    this.isBezier = false;
    this.log = false;
    this.selected = -1;
    this.drag = null;
    this.hover = null;
    // Edits are numbered; a histogram answer may replace the local points only if every edit
    // was answered before that histogram was asked for (the server runs requests in arrival
    // order, so such an answer reflects them all) and none was made since. Otherwise an
    // answer that overtook a later edit would undo it.
    this.editSeq = 0;        // edits made (sent or queued)
    this.ackSeq = 0;         // edits whose PATCH has been answered
    this.inFlight = false;
    this.dirty = false;
    this.bindEvents();
    new ResizeObserver(() => this.draw()).observe(this.canvas);
  }

  // ---- data ----
  get pendingEdits() { return this.editSeq - this.ackSeq; }

  refresh() {
    if (this.inFlight) { this.dirty = true; return; }
    this.inFlight = true;
    const basis = this.pendingEdits === 0 ? this.editSeq : -1;
    api('GET', `/api/histogram?channel=${this.ch.index}`).then((r) => {
      if (r.ok && r.data) this.adopt(r.data, basis === this.editSeq);
    }).finally(() => {
      this.inFlight = false;
      if (this.dirty) { this.dirty = false; this.refresh(); }
    });
  }

  adopt(data, current) {
    this.data = data;
    // While the user edits, the local points and window are the truth; the server's answer
    // to an older edit would make the point jump back under the cursor.
    if (current && !this.drag) {
      this.points = (data.control_points || []).map((p) => [p[0], p[1]]);
      this.window = (data.window || data.range || [0, 1]).slice();
      this.isBezier = data.transfer === 'bezier';
      if (this.selected >= this.points.length) this.selected = -1;
    }
    if (current) this.ch.onHistogram(data);
    this.draw();
  }

  // True when what the server last drew is what the page shows.
  inSync() {
    return this.data && this.pendingEdits === 0 && !this.drag &&
      JSON.stringify(this.points) === JSON.stringify((this.data.control_points || []).map((p) => [p[0], p[1]])) &&
      Array.isArray(this.data.window) && this.window[0] === this.data.window[0] && this.window[1] === this.data.window[1];
  }

  // The opacity curve [[value, opacity], …] over the window: the server's samples when in
  // sync, else the local evaluation of the points being edited. A hidden channel's samples
  // are all zero (the casters see it transparent), so it shows its points' curve instead.
  curve() {
    if (!this.data) return [];
    if (this.inSync() && this.ch.visible && Array.isArray(this.data.curve) && this.data.curve.length) return this.data.curve;
    return this.points.length >= 2 ? localCurve(this.points) : [];
  }

  // ---- geometry (CSS pixels of the canvas) ----
  get cssW() { return this.canvas.clientWidth || 300; }
  get cssH() { return this.canvas.clientHeight || 170; }
  range() {
    const r = (this.data && this.data.range) || [0, 1];
    const lo = Math.min(r[0], this.window[0]), hi = Math.max(r[1], this.window[1]);
    return hi > lo ? [lo, hi] : [lo, lo + 1];
  }
  xToPx(v) { const [a, b] = this.range(); return PAD.l + (v - a) / (b - a) * (this.cssW - PAD.l - PAD.r); }
  pxToX(px) { const [a, b] = this.range(); return a + (px - PAD.l) / (this.cssW - PAD.l - PAD.r) * (b - a); }
  yToPx(y) { return this.cssH - PAD.b - y * (this.cssH - PAD.t - PAD.b); }
  pxToY(py) { return (this.cssH - PAD.b - py) / (this.cssH - PAD.t - PAD.b); }
  roundX(x) { return state.integerData ? Math.round(x) : Number(x.toPrecision(6)); }
  fmtX(x) { return state.integerData ? fmtNum(x, 1) : fmtNum(x, 4); }

  pointPixel(i) {
    const p = this.points[i];
    return p ? { x: this.xToPx(p[0]), y: this.yToPx(p[1]), width: this.cssW, height: this.cssH } : null;
  }

  hit(px, py) {
    const dLo = Math.abs(this.xToPx(this.window[0]) - px), dHi = Math.abs(this.xToPx(this.window[1]) - px);
    const handle = () => ({ type: dLo < dHi || (dLo === dHi && px < this.xToPx(this.window[0])) ? 'lo' : 'hi' });
    // The tabs above the plot always grab a handle: a control point often sits on the
    // window's end (a ramp's top), right on the handle's bar.
    if (py < PAD.t && Math.min(dLo, dHi) <= HIT_HANDLE_PX + 2) return handle();
    let best = null, bestD = HIT_POINT_PX;
    this.points.forEach((p, i) => {
      const d = Math.hypot(this.xToPx(p[0]) - px, this.yToPx(p[1]) - py);
      if (d <= bestD) { best = { type: 'point', index: i }; bestD = d; }
    });
    if (best) return best;
    if (Math.min(dLo, dHi) <= HIT_HANDLE_PX) return handle();
    return null;
  }

  // ---- edits ----
  sendPoints() {
    this.isBezier = true;
    this.sendPatch({ transfer: { bezier: this.points.map((p) => [p[0], p[1]]) } });
  }
  // Every edit of this channel (curve, window, colour, visibility) goes through here.
  sendPatch(fields) {
    const seq = ++this.editSeq;
    return patchScene(channelPatch(this.ch.index, fields), null, () => {
      this.ackSeq = Math.max(this.ackSeq, seq);  // before the answer asks for a fresh histogram
    }).then((r) => { this.draw(); return r; });
  }
  removePoint(i) {
    if (i < 0 || i >= this.points.length) return;
    if (this.points.length <= 2) { showError(`${this.ch.name}: a Bezier curve keeps at least 2 control points`); return; }
    this.points.splice(i, 1);
    this.selected = -1;
    this.draw();
    this.sendPoints();
  }
  removeSelected() { this.removePoint(this.selected); }
  addPoint(px, py) {
    const x = clamp(this.roundX(this.pxToX(px)), this.window[0], this.window[1]);
    const y = Number(clamp(this.pxToY(py), 0, 1).toFixed(4));
    let j = this.points.findIndex((p) => p[0] > x);
    if (j < 0) j = this.points.length;
    this.points.splice(j, 0, [x, y]);
    this.select(j);
    this.draw();
    this.sendPoints();
  }
  select(i) {
    this.selected = i;
    if (i >= 0) {
      if (state.selectedPanel && state.selectedPanel !== this) { state.selectedPanel.selected = -1; state.selectedPanel.draw(); }
      state.selectedPanel = this;
    } else if (state.selectedPanel === this) state.selectedPanel = null;
  }

  bindEvents() {
    const c = this.canvas;
    const pos = (e) => { const b = c.getBoundingClientRect(); return [e.clientX - b.left, e.clientY - b.top]; };
    c.addEventListener('pointerdown', (e) => {
      if (e.button !== 0 || !this.data) return;
      e.preventDefault();
      if (document.activeElement && document.activeElement !== document.body) document.activeElement.blur();
      const [px, py] = pos(e);
      const h = this.hit(px, py);
      if (!h) { this.select(-1); this.draw(); return; }
      c.setPointerCapture(e.pointerId);
      if (h.type === 'point') {
        this.select(h.index);
        const p = this.points[h.index];
        // Keep the grab offset, so the point does not jump to the cursor.
        this.drag = { type: 'point', index: h.index, id: e.pointerId, offX: this.xToPx(p[0]) - px, offY: this.yToPx(p[1]) - py, moved: false };
      } else {
        const w = this.window;
        this.drag = {
          type: h.type, id: e.pointerId, moved: false, offX: this.xToPx(h.type === 'lo' ? w[0] : w[1]) - px,
          startPoints: this.points.map((p) => p.slice()), startWindow: w.slice(),
        };
      }
      this.draw();
    });
    c.addEventListener('pointermove', (e) => {
      const [px, py] = pos(e);
      if (!this.drag || e.pointerId !== this.drag.id) {
        const h = this.data ? this.hit(px, py) : null;
        c.style.cursor = !h ? 'crosshair' : h.type === 'point' ? 'grab' : 'ew-resize';
        this.hover = [px, py];
        this.updateReadout();
        return;
      }
      this.drag.moved = true;
      noteInput();
      if (this.drag.type === 'point') this.dragPoint(px + this.drag.offX, py + this.drag.offY);
      else this.dragHandle(px + this.drag.offX);
    });
    const end = (e) => {
      if (!this.drag || e.pointerId !== this.drag.id) return;
      const moved = this.drag.moved;
      this.drag = null;
      if (c.hasPointerCapture(e.pointerId)) c.releasePointerCapture(e.pointerId);
      if (moved) this.refresh();  // take the server's points again once it has them all
      this.draw();
    };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('pointerleave', () => { this.hover = null; this.updateReadout(); });
    c.addEventListener('dblclick', (e) => {
      if (!this.data) return;
      const [px, py] = pos(e);
      if (this.hit(px, py)) return;  // double-click on a point or a handle adds nothing
      this.addPoint(px, py);
    });
    c.addEventListener('contextmenu', (e) => {
      if (!this.data) return;
      const [px, py] = pos(e);
      const h = this.hit(px, py);
      e.preventDefault();
      if (h && h.type === 'point') this.removePoint(h.index);
    });
  }

  // A point stays inside the window and between its neighbours (x non-decreasing: the curve
  // stays a function of the data value); its opacity stays in [0, 1].
  dragPoint(px, py) {
    const i = this.drag.index, pts = this.points;
    const lo = Math.max(this.window[0], i > 0 ? pts[i - 1][0] : -Infinity);
    const hi = Math.min(this.window[1], i < pts.length - 1 ? pts[i + 1][0] : Infinity);
    const x = clamp(this.roundX(this.pxToX(px)), lo, hi);
    const y = Number(clamp(this.pxToY(py), 0, 1).toFixed(4));
    if (x === pts[i][0] && y === pts[i][1]) return;
    pts[i] = [x, y];
    this.draw();
    this.sendPoints();
  }

  // A window handle: the other handle bounds it; the Bezier points are clamped into the new
  // window (sent in the same patch). A ramp is defined in fractions of the window, so its
  // equivalent points follow the window and only the window is sent.
  dragHandle(px) {
    const [rlo, rhi] = (this.data && this.data.range) || this.range();
    const gap = state.integerData ? 1 : (rhi - rlo) / 1000;
    const w = this.drag.startWindow.slice();
    const v = this.roundX(this.pxToX(px));
    if (this.drag.type === 'lo') w[0] = clamp(v, Math.min(rlo, w[0]), w[1] - gap);
    else w[1] = clamp(v, w[0] + gap, Math.max(rhi, w[1]));
    if (w[0] === this.window[0] && w[1] === this.window[1]) return;
    this.window = w;
    const sw = this.drag.startWindow;
    if (this.isBezier) {
      this.points = this.drag.startPoints.map((p) => [clamp(p[0], w[0], w[1]), p[1]]);
      this.draw();
      this.sendPatch({ window: w.slice(), transfer: { bezier: this.points.map((p) => p.slice()) } });
    } else {
      this.points = this.drag.startPoints.map((p) => [w[0] + (p[0] - sw[0]) / (sw[1] - sw[0]) * (w[1] - w[0]), p[1]]);
      this.draw();
      this.sendPatch({ window: w.slice() });
    }
  }

  updateReadout() {
    if (!this.data) { this.readout.textContent = ''; return; }
    const n = this.points.length;
    let text = `${this.isBezier ? 'bezier' : 'ramp'} · ${n} points (degree ${n - 1}) · window ${this.fmtX(this.window[0])}–${this.fmtX(this.window[1])}`;
    if (this.selected >= 0 && this.points[this.selected]) {
      const p = this.points[this.selected];
      text += ` · #${this.selected}: ${this.fmtX(p[0])}, α ${fmtNum(p[1], 3)}`;
    } else if (this.hover) {
      const [px, py] = this.hover;
      const [a, b] = this.range();
      const x = this.pxToX(px), y = this.pxToY(py);
      if (x >= a && x <= b && y >= 0 && y <= 1) {
        const bins = this.data.bins || [];
        const k = Math.floor((x - this.data.range[0]) / ((this.data.range[1] - this.data.range[0]) / bins.length));
        text += ` · value ${this.fmtX(x)}, α ${fmtNum(y, 3)}` + (k >= 0 && k < bins.length ? `, count ${bins[k]}` : '');
      }
    }
    this.readout.textContent = text;
  }

  // ---- drawing ----
  draw() {
    const c = this.canvas, dpr = window.devicePixelRatio || 1;
    const w = this.cssW, h = this.cssH;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr);
      c.height = Math.round(h * dpr);
    }
    const g = this.ctx;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    scheduleCurvesDraw();
    this.updateReadout();
    if (!this.data) return;
    const color = this.ch.color;
    const top = PAD.t, bottom = h - PAD.b, left = PAD.l, right = w - PAD.r;

    // Opacity grid lines (0, .25, .5, .75, 1) and labels.
    g.font = '10px ' + getComputedStyle(document.body).fontFamily;
    g.textBaseline = 'middle';
    g.textAlign = 'right';
    for (const y of [0, 0.25, 0.5, 0.75, 1]) {
      const py = Math.round(this.yToPx(y)) + 0.5;
      g.strokeStyle = y === 0 || y === 1 ? '#2e343d' : '#1d2127';
      g.beginPath(); g.moveTo(left, py); g.lineTo(right, py); g.stroke();
      if (y === 0 || y === 0.5 || y === 1) { g.fillStyle = '#7f8894'; g.fillText(String(y), left - 4, py); }
    }

    // Histogram bars over `range`, linear or log counts.
    const bins = this.data.bins || [], [r0, r1] = this.data.range || this.range();
    const max = bins.reduce((m, v) => Math.max(m, v), 0) || 1;
    const scale = this.log ? (v) => Math.log1p(v) / Math.log1p(max) : (v) => v / max;
    g.fillStyle = cssRgb(color, 0.55);
    const bw = (r1 - r0) / (bins.length || 1);
    for (let i = 0; i < bins.length; ++i) {
      if (!bins[i]) continue;
      const x0 = this.xToPx(r0 + i * bw), x1 = this.xToPx(r0 + (i + 1) * bw);
      const bh = scale(bins[i]) * (bottom - top);
      g.fillRect(x0, bottom - bh, Math.max(1, x1 - x0 - 0.3), bh);
    }

    // Outside the window: dimmed (those values take the curve's end opacities).
    const wl = this.xToPx(this.window[0]), wh = this.xToPx(this.window[1]);
    g.fillStyle = 'rgba(0,0,0,0.55)';
    g.fillRect(left, top, Math.max(0, wl - left), bottom - top);
    g.fillRect(wh, top, Math.max(0, right - wh), bottom - top);

    // The opacity curve, flat outside the window.
    const curve = this.curve();
    if (curve.length) {
      const line = cssRgb(lighten(color, 0.55));
      g.strokeStyle = line;
      g.lineWidth = 1;
      g.setLineDash([2, 3]);
      g.beginPath();
      g.moveTo(left, this.yToPx(curve[0][1])); g.lineTo(this.xToPx(curve[0][0]), this.yToPx(curve[0][1]));
      const last = curve[curve.length - 1];
      g.moveTo(this.xToPx(last[0]), this.yToPx(last[1])); g.lineTo(right, this.yToPx(last[1]));
      g.stroke();
      g.setLineDash(this.ch.visible ? [] : [5, 4]);  // dashed: hidden, the casters skip it
      g.lineWidth = 2;
      g.beginPath();
      curve.forEach((p, i) => { const x = this.xToPx(p[0]), y = this.yToPx(p[1]); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
      g.stroke();
      g.setLineDash([]);
    }

    // The Bezier control polygon and its points.
    g.lineWidth = 1;
    g.strokeStyle = 'rgba(220,225,232,0.45)';
    g.setLineDash([4, 3]);
    g.beginPath();
    this.points.forEach((p, i) => { const x = this.xToPx(p[0]), y = this.yToPx(p[1]); if (i) g.lineTo(x, y); else g.moveTo(x, y); });
    g.stroke();
    g.setLineDash([]);
    this.points.forEach((p, i) => {
      const x = this.xToPx(p[0]), y = this.yToPx(p[1]), sel = i === this.selected;
      g.beginPath();
      g.arc(x, y, sel ? 5.5 : 4, 0, 2 * Math.PI);
      g.fillStyle = sel ? cssRgb(lighten(color, 0.3)) : '#101215';
      g.fill();
      g.lineWidth = sel ? 2 : 1.5;
      g.strokeStyle = sel ? '#ffffff' : '#dfe3e8';
      g.stroke();
    });

    // Window handles: full-height bars with a tab at the top, and their values.
    g.fillStyle = '#c9ced6';
    for (const [x, v, side] of [[wl, this.window[0], 1], [wh, this.window[1], -1]]) {
      g.fillRect(Math.round(x) - 1, top, 2, bottom - top);
      g.fillRect(Math.round(x) - 5, top - 10, 10, 10);  // the grip
      g.textAlign = side > 0 ? 'left' : 'right';
      g.fillText(this.fmtX(v), x + side * 8, top - 5);
    }
    // The range's ends along the bottom.
    g.fillStyle = '#7f8894';
    g.textBaseline = 'alphabetic';
    g.textAlign = 'left';
    g.fillText(this.fmtX(r0), left, h - 3);
    g.textAlign = 'right';
    g.fillText(this.fmtX(r1), right, h - 3);
    g.textAlign = 'center';
    g.fillText(this.log ? 'log counts' : 'counts', (left + right) / 2, h - 3);
  }
}

// ---- all channels' opacity curves in one plot (Figure 6, top right) ----

const curvesCanvas = $('#curves');
let curvesQueued = false;
function scheduleCurvesDraw() {
  if (curvesQueued) return;
  curvesQueued = true;
  requestAnimationFrame(() => { curvesQueued = false; drawCurves(); });
}
function drawCurves() {
  const c = curvesCanvas, dpr = window.devicePixelRatio || 1;
  const w = c.clientWidth || 280, h = c.clientHeight || 150;
  c.width = Math.round(w * dpr);
  c.height = Math.round(h * dpr);
  const g = c.getContext('2d');
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  const l = 24, r = w - 6, t = 6, b = h - 14;
  g.font = '10px ' + getComputedStyle(document.body).fontFamily;
  g.textAlign = 'right';
  g.textBaseline = 'middle';
  for (const y of [0, 0.5, 1]) {
    const py = Math.round(b - y * (b - t)) + 0.5;
    g.strokeStyle = '#1d2127';
    g.beginPath(); g.moveTo(l, py); g.lineTo(r, py); g.stroke();
    g.fillStyle = '#7f8894';
    g.fillText(String(y), l - 4, py);
  }
  g.textAlign = 'center';
  g.textBaseline = 'alphabetic';
  g.fillText('window low → high', (l + r) / 2, h - 2);
  for (const ch of state.channels) {
    const panel = ch.panel, curve = panel.curve();
    if (!curve.length) continue;
    const [w0, w1] = panel.window, span = w1 - w0 || 1;
    g.strokeStyle = cssRgb(lighten(ch.color, 0.25), ch.visible ? 1 : 0.5);
    g.lineWidth = 1.5;
    g.setLineDash(ch.visible ? [] : [3, 3]);
    g.beginPath();
    curve.forEach((p, i) => {
      const x = l + clamp((p[0] - w0) / span, 0, 1) * (r - l), y = b - p[1] * (b - t);
      if (i) g.lineTo(x, y); else g.moveTo(x, y);
    });
    g.stroke();
    g.setLineDash([]);
  }
}
new ResizeObserver(scheduleCurvesDraw).observe(curvesCanvas);

// ---------------------------------------------------------------------------------------------
// Channels: a view, a histogram panel, colour, visibility, pre-processing.

function describePipeline(steps) {
  if (!Array.isArray(steps) || !steps.length) return 'raw';
  return steps.map((s) => {
    const [k, v] = Object.entries(s)[0] || ['?', ''];
    if (k === 'stretch') return v === true ? 'stretch 0.5–99.8 %' : `stretch ${v[0]}–${v[1]} %`;
    if (k === 'equalize') return 'equalise';
    if (k === 'median3d') return `median3d ${v}`;
    return `${k} ${v}`;
  }).join(' → ');
}

class Channel {
  constructor(index) {
    this.index = index;
    this.name = `c${index}`;
    this.color = FIJI[index % FIJI.length];
    this.visible = true;
    this.colorRamp = null;
    this.busy = false;
    this.serverPipeline = null;  // JSON of the pipeline the server last reported

    const viewRoot = $('#tpl-channel-view').content.firstElementChild.cloneNode(true);
    this.viewRoot = viewRoot;
    const img = $('img', viewRoot);
    img.id = `channel-view-${index}`;
    this.view = new ViewLoader(`channel-${index}`, img);
    $('#row-channels').appendChild(viewRoot);

    const root = $('#tpl-histogram').content.firstElementChild.cloneNode(true);
    this.root = root;
    $('#row-histograms').appendChild(root);
    this.panel = new HistogramPanel(this, root);
    this.colorInput = $('.ch-color', root);
    this.visibleInput = $('.ch-visible', root);
    this.logInput = $('.ch-log', root);
    this.colorInput.id = `color-${index}`;
    this.visibleInput.id = `visible-${index}`;

    // Colour: a colour replaces a colour ramp, so the ramp is removed in the same patch.
    this.colorInput.addEventListener('input', () => {
      const rgb = fromHex(this.colorInput.value);
      const fields = { color: rgb };
      if (this.colorRamp) fields.color_ramp = null;
      this.color = rgb;
      this.colorRamp = null;
      this.paintLabels();
      this.panel.draw();
      noteInput();
      this.panel.sendPatch(fields);
    });
    this.visibleInput.addEventListener('change', () => {
      this.visible = this.visibleInput.checked;
      this.paintLabels();
      this.panel.draw();
      this.panel.sendPatch({ visible: this.visible });
    });
    this.logInput.addEventListener('change', () => { this.panel.log = this.logInput.checked; this.panel.draw(); });

    // Pre-processing: built in the fixed order median, median3d, stretch, equalize, threshold.
    const q = (cls) => $(`.${cls}`, root);
    this.pp = {
      median: q('pp-median'), medianK: q('pp-median-k'), median3d: q('pp-median3d'), median3dK: q('pp-median3d-k'),
      stretch: q('pp-stretch'), stretchLo: q('pp-stretch-lo'), stretchHi: q('pp-stretch-hi'),
      equalize: q('pp-equalize'), threshold: q('pp-threshold'), level: q('pp-threshold-level'),
      apply: q('pp-apply'), raw: q('pp-raw'), busy: q('busy'), current: q('pp-current'),
    };
    for (const [key, el] of Object.entries(this.pp)) if (el && el.tagName === 'INPUT') el.id = `pp-${index}-${key}`;
    this.pp.apply.addEventListener('click', () => { const steps = this.buildPipeline(); if (steps) this.runPipeline(steps); });
    this.pp.raw.addEventListener('click', () => this.runPipeline([]));

    // Render mode: "" is "as scene" (the field removed: null), else the channel's own mode.
    this.modeSelect = $('.ch-mode', root);
    this.modeSelect.id = `ch-mode-${index}`;
    this.isoBox = $('.ch-iso', root);
    this.isoBox.id = `ch-iso-${index}`;
    this.isoSlider = $('.ch-iso-slider', root);
    this.isoSlider.id = `ch-iso-slider-${index}`;
    this.isoInput = $('.ch-iso-value', root);
    this.isoInput.id = `ch-iso-value-${index}`;
    this.mode = null;        // the scene's channels[i].mode, null = as scene
    this.isoValue = null;    // the scene's channels[i].iso_value, null = the window's middle
    this.modeSelect.addEventListener('change', () => {
      this.mode = this.modeSelect.value || null;
      this.paintMode();
      this.panel.sendPatch({ mode: this.mode });
    });
    // The slider sends while it moves (previews, as a drag does); the number on change.
    this.isoSlider.addEventListener('input', () => {
      const v = this.panel.roundX(Number(this.isoSlider.value));
      this.isoValue = v;
      this.isoInput.value = this.panel.fmtX(v);
      noteInput();
      this.panel.sendPatch({ iso_value: v });
    });
    this.isoInput.addEventListener('change', () => {
      const v = numberOrNull(this.isoInput);
      this.isoInput.classList.toggle('invalid', v === undefined);
      if (v === undefined) return showError(`${this.name}: iso value "${this.isoInput.value}" is not a number`);
      this.isoValue = v;
      this.paintMode();
      this.panel.sendPatch({ iso_value: v });  // null: back to the window's middle
    });
  }

  // The mode this channel is rendered with: its own, else the scene's.
  effectiveMode() {
    const r = (state.scene && state.scene.render) || {};
    return this.mode || r.mode || 'composite';
  }

  // The mode select and, for an iso channel only, the iso value over the channel's window.
  paintMode() {
    if (document.activeElement !== this.modeSelect) this.modeSelect.value = this.mode || '';
    const iso = this.effectiveMode() === 'iso';
    this.isoBox.hidden = !iso;
    const w = this.panel.window;
    const value = this.isoValue ?? (w[0] + w[1]) / 2;
    this.isoSlider.min = String(w[0]);
    this.isoSlider.max = String(w[1]);
    this.isoSlider.step = state.integerData ? '1' : 'any';
    if (document.activeElement !== this.isoSlider) this.isoSlider.value = String(value);
    if (document.activeElement !== this.isoInput) this.isoInput.value = this.panel.fmtX(value);
    this.isoInput.placeholder = this.isoValue === null ? 'middle' : '';
    this.isoSlider.title = `iso value ${this.panel.fmtX(value)} (window ${this.panel.fmtX(w[0])}–${this.panel.fmtX(w[1])})`;
  }

  paintLabels() {
    const bg = this.colorRamp && this.colorRamp.length
      ? `linear-gradient(90deg, ${this.colorRamp.map((s) => cssRgb(s[1])).join(', ')})`
      : cssRgb(this.color);
    for (const root of [this.viewRoot, this.root]) {
      $('.swatch', root).style.background = bg;
      $('.ch-name', root).textContent = this.name;
    }
    $('.ch-state', this.viewRoot).textContent = this.visible ? '' : 'hidden';
    this.viewRoot.classList.toggle('hidden-channel', !this.visible);
    if (document.activeElement !== this.colorInput) this.colorInput.value = toHex(this.color);
    this.visibleInput.checked = this.visible;
    this.view.img.alt = `channel ${this.index}: ${this.name}`;
    scheduleCurvesDraw();
  }

  onHistogram(data) {
    if (typeof data.name === 'string') this.name = data.name;
    if (Array.isArray(data.color) && !this.colorRamp) this.color = data.color;
    if (typeof data.visible === 'boolean') this.visible = data.visible;
    this.paintLabels();
    this.paintMode();  // the iso slider spans the window the histogram reports
  }

  // From the scene: colour ramp, colour, visibility, pre-processing.
  onScene(sc) {
    if (!sc) return;
    if (typeof sc.name === 'string') this.name = sc.name;
    this.colorRamp = Array.isArray(sc.color_ramp) ? sc.color_ramp : null;
    if (Array.isArray(sc.color)) this.color = sc.color;
    else if (this.colorRamp && this.colorRamp.length) this.color = this.colorRamp[this.colorRamp.length - 1][1];
    if (typeof sc.visible === 'boolean') this.visible = sc.visible;
    // The form is reset only when the server's pipeline changed: a scene answer to a camera
    // move must not undo steps the user has ticked but not applied yet.
    const pipeline = JSON.stringify(sc.preprocess || []);
    if (!this.busy && pipeline !== this.serverPipeline) this.showPipeline(sc.preprocess || []);
    this.mode = typeof sc.mode === 'string' ? sc.mode : null;
    this.isoValue = Number.isFinite(sc.iso_value) ? sc.iso_value : null;
    this.paintLabels();
    this.paintMode();
  }

  showPipeline(steps) {
    const p = this.pp;
    for (const k of ['median', 'median3d', 'stretch', 'equalize', 'threshold']) p[k].checked = false;
    for (const s of steps) {
      const [k, v] = Object.entries(s)[0] || [];
      if (k === 'median') { p.median.checked = true; p.medianK.value = v; }
      if (k === 'median3d') { p.median3d.checked = true; p.median3dK.value = v; }
      if (k === 'stretch') { p.stretch.checked = true; const lh = v === true ? [0.5, 99.8] : v; p.stretchLo.value = lh[0]; p.stretchHi.value = lh[1]; }
      if (k === 'equalize') p.equalize.checked = true;
      if (k === 'threshold') { p.threshold.checked = true; p.level.value = v; }
    }
    p.current.textContent = describePipeline(steps);
    p.current.title = JSON.stringify(steps);
    this.serverPipeline = JSON.stringify(steps);
  }

  buildPipeline() {
    const p = this.pp, steps = [], where = `${this.name}: pre-processing`;
    const int = (el) => { const v = Number(el.value); return el.value.trim() !== '' && Number.isInteger(v) ? v : NaN; };
    if (p.median.checked) {
      const k = int(p.medianK);
      if (!(k >= 3 && k <= 15 && k % 2 === 1)) return showError(`${where}: median 2-D k must be odd, 3..15`), null;
      steps.push({ median: k });
    }
    if (p.median3d.checked) {
      const k = int(p.median3dK);
      if (!(k >= 3 && k <= 7 && k % 2 === 1)) return showError(`${where}: median 3-D k must be odd, 3..7`), null;
      steps.push({ median3d: k });
    }
    if (p.stretch.checked) {
      const lo = Number(p.stretchLo.value), hi = Number(p.stretchHi.value);
      if (p.stretchLo.value === '' || p.stretchHi.value === '' || !(lo >= 0 && hi <= 100 && lo < hi))
        return showError(`${where}: stretch needs percentiles 0 ≤ low < high ≤ 100`), null;
      steps.push({ stretch: [lo, hi] });
    }
    if (p.equalize.checked) steps.push({ equalize: true });
    if (p.threshold.checked) {
      const level = int(p.level);
      if (!(level >= 0 && level <= 65535)) return showError(`${where}: threshold level must be a whole number 0..65535`), null;
      steps.push({ threshold: level });
    }
    return steps;
  }

  setBusy(busy) {
    this.busy = busy;
    this.pp.busy.hidden = !busy;
    for (const el of this.root.querySelectorAll('.preprocess input, .preprocess button')) el.disabled = busy;
  }

  // The server re-runs the pipeline from the raw channel before it answers (seconds on large
  // stacks): the controls stay disabled until then.
  runPipeline(steps) {
    this.setBusy(true);
    this.panel.sendPatch({ preprocess: steps }).then((r) => {
      this.setBusy(false);
      if (r.ok) {
        const sc = (r.scene.channels || [])[this.index];
        this.showPipeline((sc && sc.preprocess) || []);
        state.channels.forEach((c) => c.panel.refresh());
      }
    });
  }
}

function applySceneToChannels(scene) {
  const list = (scene && scene.channels) || [];
  state.channels.forEach((ch, i) => ch.onScene(list[i] || {}));
}

// ---------------------------------------------------------------------------------------------
// Render settings

const R = {
  width: $('#r-width'), height: $('#r-height'), step: $('#r-step'), classification: $('#r-classification'),
  early: $('#r-early'), shading: $('#l-shading'), ambient: $('#l-ambient'), diffuse: $('#l-diffuse'),
  specular: $('#l-specular'), shininess: $('#l-shininess'), background: $('#bg-color'),
  sampling: $('#r-sampling'), jitter: $('#r-jitter'), lod: $('#r-lod'), lodBias: $('#r-lod-bias'),
  storedLevels: $('#r-stored-levels'),
};
const DEFAULTS = { width: 512, height: 512, ambient: 0.3, diffuse: 0.7, specular: 0.25, shininess: 20, early: 1 / 512 };

function renderSize() {
  const r = (state.scene && state.scene.render) || {};
  return [Number.isFinite(r.width) ? r.width : DEFAULTS.width, Number.isFinite(r.height) ? r.height : DEFAULTS.height];
}

// The combined view fills a 512 px box with the image's aspect; the channel views follow it.
function applyViewSizes() {
  const [w, h] = renderSize();
  const s = 512 / Math.max(w, h);
  combinedBox.style.width = `${Math.round(w * s)}px`;
  combinedBox.style.height = `${Math.round(h * s)}px`;
  for (const ch of state.channels) $('.viewport', ch.viewRoot).style.aspectRatio = `${w} / ${h}`;
}

function applySceneToRenderFields(scene) {
  const r = scene.render || {}, l = scene.lighting || {};
  const set = (el, v) => { if (document.activeElement !== el) el.value = v; };
  set(R.width, r.width ?? DEFAULTS.width);
  set(R.height, r.height ?? DEFAULTS.height);
  set(R.step, r.step_um ?? '');
  set(R.classification, r.classification || 'post');
  set(R.sampling, r.sampling || 'exact');
  R.jitter.checked = r.jitter === true;
  R.lod.checked = r.lod === true || r.lod === 'on';
  set(R.lodBias, r.lod_bias ?? '');
  R.storedLevels.checked = !(r.stored_levels === false || r.stored_levels === 'off');
  set(R.early, fmtNum(r.early_termination ?? DEFAULTS.early, 6));
  R.shading.checked = l.shading === undefined ? true : l.shading === true || l.shading === 'on';
  set(R.ambient, l.ambient ?? DEFAULTS.ambient);
  set(R.diffuse, l.diffuse ?? DEFAULTS.diffuse);
  set(R.specular, l.specular ?? DEFAULTS.specular);
  set(R.shininess, l.shininess ?? DEFAULTS.shininess);
  R.background.value = toHex(Array.isArray(scene.background) ? scene.background : [0, 0, 0]);
  set(modeSelect, r.mode || 'composite');
  paintClip(scene);
}

// A number field: empty means "back to the default" (null).
function numberOrNull(el, { integer = false } = {}) {
  const text = el.value.trim();
  if (text === '') return null;
  const v = Number(text);
  if (!Number.isFinite(v) || (integer && !Number.isInteger(v))) return undefined;
  return v;
}
function bindRender(el, section, key, opts) {
  el.addEventListener('change', () => {
    const v = numberOrNull(el, opts);
    el.classList.toggle('invalid', v === undefined);
    if (v === undefined) return showError(`${section}.${key}: "${el.value}" is not a${opts && opts.integer ? ' whole' : ''} number`);
    patchScene({ [section]: { [key]: v } });
  });
}
bindRender(R.width, 'render', 'width', { integer: true });
bindRender(R.height, 'render', 'height', { integer: true });
bindRender(R.step, 'render', 'step_um');
bindRender(R.early, 'render', 'early_termination');
bindRender(R.lodBias, 'render', 'lod_bias');
bindRender(R.ambient, 'lighting', 'ambient');
bindRender(R.diffuse, 'lighting', 'diffuse');
bindRender(R.specular, 'lighting', 'specular');
bindRender(R.shininess, 'lighting', 'shininess');
R.classification.addEventListener('change', () => patchScene({ render: { classification: R.classification.value } }));
R.sampling.addEventListener('change', () => patchScene({ render: { sampling: R.sampling.value } }));
R.jitter.addEventListener('change', () => patchScene({ render: { jitter: R.jitter.checked } }));
R.lod.addEventListener('change', () => patchScene({ render: { lod: R.lod.checked ? 'on' : 'off' } }));
R.storedLevels.addEventListener('change', () => patchScene({ render: { stored_levels: R.storedLevels.checked ? 'on' : 'off' } }));
R.shading.addEventListener('change', () => patchScene({ lighting: { shading: R.shading.checked } }));
R.background.addEventListener('input', () => { noteInput(); patchScene({ background: fromHex(R.background.value) }); });

// The scene's render mode; the channels "as scene" follow it (their iso rows too).
const modeSelect = $('#r-mode');
modeSelect.addEventListener('change', () => {
  patchScene({ render: { mode: modeSelect.value } }).then(() => state.channels.forEach((c) => c.paintMode()));
});

// ---------------------------------------------------------------------------------------------
// Clipping: the crop box (render.crop) and one plane (render.clip_planes[0]).
//
// The box is six numbers in µm; a box equal to the volume's extent is "no crop" (the field is
// removed), so the scene stays what it was. The server checks the box (X0 < X1, ...) and
// refuses a bad one whole; the page shows its message and re-syncs the fields from the scene.
//
// The plane is what a biologist asks for: "cut across x at 12 µm, keep this side". The page
// keeps it axis-aligned through the box's centre, so its point is the centre with the axis's
// coordinate replaced, and its normal ±the axis (the kept side is where the normal points).
// A plane from a scene file with another normal shows as "custom": the slider then moves it
// along its normal (the offset from the box's centre) and flip reverses its normal.
// Planes after the first (a scene file may hold up to 4) are kept as they are.

const C = {
  crop: ['x0', 'y0', 'z0', 'x1', 'y1', 'z1'].map((k) => $(`#crop-${k}`)),
  reset: $('#crop-reset'), extent: $('#crop-extent'),
  enable: $('#clip-enable'), axis: $('#clip-axis'), flip: $('#clip-flip'), pos: $('#clip-pos'),
  posText: $('#clip-pos-text'), side: $('#clip-side'), more: $('#clip-more'),
};
// The page's plane, also while it is off (so that "on" again brings back the same cut).
const clipPlane = { axis: 0, sign: 1, pos: null, normal: null, offset: 0 };

const boxCentre = () => vscale(state.extent, 0.5);
const cropOf = (scene) => (scene && scene.render && Array.isArray(scene.render.crop) ? scene.render.crop : null);
const planesOf = (scene) => (scene && scene.render && Array.isArray(scene.render.clip_planes) ? scene.render.clip_planes : []);

// The scene's plane as the page's: axis-aligned when its normal is ±x, ±y or ±z.
function adoptPlane(p) {
  const n = vnorm(p.normal);
  const a = [0, 1, 2].find((k) => Math.abs(Math.abs(n[k]) - 1) < 1e-9);
  if (a !== undefined) {
    Object.assign(clipPlane, { axis: a, sign: n[a] > 0 ? 1 : -1, pos: p.point[a], normal: null });
  } else {
    Object.assign(clipPlane, { axis: 'custom', normal: n, offset: vdot(vsub(p.point, boxCentre()), n) });
  }
}

function planeJson() {
  if (clipPlane.axis === 'custom') {
    const n = clipPlane.normal;
    return { point: round6(vadd(boxCentre(), vscale(n, clipPlane.offset))), normal: round6(n) };
  }
  const a = clipPlane.axis, point = boxCentre(), normal = [0, 0, 0];
  point[a] = clipPlane.pos ?? state.extent[a] / 2;
  normal[a] = clipPlane.sign;
  return { point: round6(point), normal };
}

function paintClip(scene) {
  const e = state.extent;
  const crop = cropOf(scene) || [0, 0, 0, e[0], e[1], e[2]];
  C.crop.forEach((el, i) => {
    if (document.activeElement !== el) el.value = fmtNum(crop[i], 3);
    el.min = '0';
    el.max = String(e[i % 3]);
    el.step = String(Number((e[i % 3] / 100).toPrecision(2)));  // arrows move by 1 % of the axis
    el.classList.remove('invalid');
  });
  C.extent.textContent = `volume ${e.map((x) => fmtNum(x, 2)).join(' × ')}`;
  C.reset.disabled = !cropOf(scene);
  const planes = planesOf(scene);
  if (planes.length) adoptPlane(planes[0]);
  C.enable.checked = planes.length > 0;
  C.more.hidden = planes.length < 2;
  C.more.textContent = `+ ${planes.length - 1} more plane(s) from the scene, kept as they are`;
  const custom = clipPlane.axis === 'custom';
  C.axis.value = String(clipPlane.axis);
  C.axis.options[3].disabled = !custom;
  let lo, hi, v, text;
  if (custom) {
    lo = -state.diag / 2; hi = state.diag / 2; v = clipPlane.offset;
    text = `${fmtNum(v, 2)} µm from the centre`;
    C.side.textContent = `keeps n = ${fmtVec(clipPlane.normal, 2)}`;
  } else {
    const a = clipPlane.axis, name = 'xyz'[a];
    lo = 0; hi = e[a]; v = clipPlane.pos ?? e[a] / 2;
    text = `${name} = ${fmtNum(v, 2)} µm`;
    C.side.textContent = `keeps ${name} ${clipPlane.sign > 0 ? '>' : '<'} ${fmtNum(v, 2)}`;
  }
  C.pos.min = String(lo);
  C.pos.max = String(hi);
  if (document.activeElement !== C.pos) C.pos.value = String(v);
  C.posText.textContent = text;
  for (const el of [C.axis, C.flip, C.pos]) el.disabled = !C.enable.checked;
}

// Plane 0 (the page's whenever the scene has planes) replaced or removed, the others kept.
function sendPlane(enabled) {
  const rest = planesOf(state.scene).slice(1);
  return patchScene({ render: { clip_planes: enabled ? [planeJson(), ...rest] : (rest.length ? rest : null) } });
}

C.crop.forEach((el) => el.addEventListener('change', () => {
  const values = C.crop.map((x) => numberOrNull(x));
  const bad = values.findIndex((v) => v === undefined || v === null);
  if (bad >= 0) {
    C.crop[bad].classList.add('invalid');
    return showError(`render.crop: ${'XYZ'[bad % 3]}${bad < 3 ? 0 : 1} "${C.crop[bad].value}" is not a number`);
  }
  const e = state.extent;
  const whole = values.every((v, i) => Math.abs(v - (i < 3 ? 0 : e[i % 3])) < 1e-9);
  // A bad box (X0 ≥ X1, ...) is sent as it is: the server's message says what is wrong.
  patchScene({ render: { crop: whole ? null : values } }).then(() => paintClip(state.scene));
}));
C.reset.addEventListener('click', () => patchScene({ render: { crop: null } }).then(() => paintClip(state.scene)));

C.enable.addEventListener('change', () => {
  const on = C.enable.checked;
  sendPlane(on).then(() => paintClip(state.scene));
  // Until the answer the page's plane is what it shows.
  for (const el of [C.axis, C.flip, C.pos]) el.disabled = !on;
});
C.axis.addEventListener('change', () => {
  if (C.axis.value === 'custom') return;
  const a = Number(C.axis.value);
  Object.assign(clipPlane, { axis: a, sign: 1, pos: state.extent[a] / 2, normal: null });
  sendPlane(true).then(() => paintClip(state.scene));
});
C.flip.addEventListener('click', () => {
  if (clipPlane.axis === 'custom') clipPlane.normal = vscale(clipPlane.normal, -1).map((x) => x + 0);
  else clipPlane.sign = -clipPlane.sign;
  sendPlane(true).then(() => paintClip(state.scene));
});
// The slider sends while it moves (previews, as a drag does).
C.pos.addEventListener('input', () => {
  const v = Number(C.pos.value);
  if (clipPlane.axis === 'custom') clipPlane.offset = v; else clipPlane.pos = v;
  noteInput();
  sendPlane(true);
  C.posText.textContent = clipPlane.axis === 'custom' ? `${fmtNum(v, 2)} µm from the centre` : `${'xyz'[clipPlane.axis]} = ${fmtNum(v, 2)} µm`;
});
C.pos.addEventListener('change', () => paintClip(state.scene));

// ---------------------------------------------------------------------------------------------
// Outputs: scene, key frames, path, snapshots

function setKeyframeCount(n) {
  state.keyframeCount = n;
  tinviz.keyframeCount = n;
  $('#keyframe-count').textContent = String(n);
}
const keyframesOf = (path) => (path && Array.isArray(path.keyframes) ? path.keyframes.length : 0);

$('#save-scene').addEventListener('click', async () => {
  const r = await api('GET', '/api/scene');
  if (r.ok) downloadBlob(new Blob([JSON.stringify(r.data, null, 2) + '\n'], { type: 'application/json' }), 'scene.json');
});
$('#add-keyframe').addEventListener('click', async () => {
  const button = $('#add-keyframe');
  const gap = Number($('#kf-gap').value);
  const body = Number.isInteger(gap) && gap !== 24 ? { frames_after_previous: gap } : {};
  button.disabled = true;
  // After any camera change still on its way, so the key frame holds what is on screen.
  await waitForPatches();
  const r = await api('POST', '/api/keyframes', body);
  button.disabled = false;
  if (r.ok) setKeyframeCount(keyframesOf(r.data));
});
$('#clear-path').addEventListener('click', async () => {
  const r = await api('DELETE', '/api/keyframes');
  if (r.ok) setKeyframeCount(r.data ? keyframesOf(r.data) : 0);
});
$('#download-path').addEventListener('click', async () => {
  const r = await api('GET', '/api/path');
  if (r.ok) downloadBlob(new Blob([JSON.stringify(r.data, null, 2) + '\n'], { type: 'application/json' }), 'path.json');
});
$('#snapshot').addEventListener('click', async () => {
  const view = $('#snapshot-view').value;
  await waitForPatches();
  const r = await api('GET', `/api/frame?view=${encodeURIComponent(view)}&quality=full&format=png`);
  if (!r.ok) return;
  const version = r.res.headers.get('X-Tinviz-Scene-Version');
  downloadBlob(await r.res.blob(), `tinviz-${view}-v${version}.png`);
});

function waitForPatches() {
  if (!patchQueue.inFlight && !patchQueue.pending) return Promise.resolve();
  return new Promise((resolve) => {
    const check = () => (!patchQueue.inFlight && !patchQueue.pending ? resolve() : setTimeout(check, 20));
    check();
  });
}

// ---------------------------------------------------------------------------------------------
// Sync with the server

let resyncTimer = 0;
function scheduleResync() {
  clearTimeout(resyncTimer);
  resyncTimer = setTimeout(resync, 50);  // one re-sync for a burst of errors
}
async function resync() {
  const r = await api('GET', '/api/scene');
  if (!r.ok) return;
  adoptScene(r, { camera: !drag });
  state.channels.forEach((c) => c.panel.refresh());
  requestFrames();
}

function adoptScene(r, { camera }) {
  const v = Number(r.res.headers.get('X-Tinviz-Scene-Version'));
  if (Number.isFinite(v)) state.version = Math.max(state.version, v);
  state.scene = r.data;
  if (camera) { const cam = cameraFromScene(r.data); if (cam) setCamera(cam); }
  applySceneToRenderFields(r.data);
  applySceneToChannels(r.data);
  applyViewSizes();
}

function describeVolume(info) {
  const size = info.size ? info.size.join('×') : '?';
  const sp = info.spacing_um ? info.spacing_um.map((s) => fmtNum(s, 3)).join('×') + ' µm' : '';
  const inputs = Array.isArray(info.inputs) ? info.inputs.map((i) => String(i.path || '').split('/').pop()).join(', ') : '';
  const n = Array.isArray(info.channels) ? info.channels.length : info.channels;
  const backend = typeof info.backend === 'string' ? info.backend : info.backend ? JSON.stringify(info.backend) : '';
  return [inputs, `${n} channels`, `${size} ${info.dtype || ''}`.trim(), sp && `spacing ${sp}`, backend]
    .filter(Boolean).join(' · ');
}

async function init() {
  const info = await api('GET', '/api/info');
  if (!info.ok) return;
  state.info = info.data;
  const d = info.data;
  if (Array.isArray(d.extent_um)) state.extent = d.extent_um;
  state.diag = vlen(state.extent) || 1;
  state.integerData = !/float/i.test(String(d.dtype || ''));
  $('#volume-info').textContent = describeVolume(d);
  // The store's levels switch, for an input that stores coarser levels (OME-Zarr).
  $('#r-stored-levels-tick').hidden = !(Array.isArray(d.inputs) && d.inputs.some((i) => Array.isArray(i.levels) && i.levels.length > 1));
  // `channels` is the count in `tinviz info --json` (names under `stats`); accept a list too.
  const count = Array.isArray(d.channels) ? d.channels.length : Number(d.channels) || (d.stats || []).length;
  document.documentElement.style.setProperty('--columns', String(Math.min(Math.max(count, 1), 4)));
  const stats = d.stats || (Array.isArray(d.channels) ? d.channels : []);
  const snap = $('#snapshot-view');
  for (let i = 0; i < count; ++i) {
    const ch = new Channel(i);
    const st = stats[i];
    if (st && st.name) ch.name = st.name;
    // A sensible starting threshold level: the channel's 99th percentile.
    const p99 = st && st.percentiles && st.percentiles['99'];
    if (Number.isFinite(p99)) ch.pp.level.value = Math.round(p99);
    state.channels.push(ch);
    const opt = document.createElement('option');
    opt.value = `channel-${i}`;
    opt.textContent = `channel ${i}`;
    snap.appendChild(opt);
  }
  const scene = await api('GET', '/api/scene');
  if (!scene.ok) return;
  adoptScene(scene, { camera: true });
  state.channels.forEach((c, i) => { c.paintLabels(); snap.options[3 + i].textContent = `channel ${i}: ${c.name}`; });
  state.channels.forEach((c) => c.panel.refresh());
  const path = await api('GET', '/api/path');
  if (path.ok) setKeyframeCount(keyframesOf(path.data));
  requestFrames();
}

// ---------------------------------------------------------------------------------------------
// For tests and benchmarks

// Where control point `index` of channel `channel` is drawn, in CSS pixels from the canvas's
// top-left corner (plus the canvas's size), so a test can press exactly on it.
tinviz.controlPointPixel = (channel, index) => {
  const ch = state.channels[channel];
  return ch ? ch.panel.pointPixel(index) : null;
};
tinviz.windowHandlePixel = (channel, which) => {
  const ch = state.channels[channel];
  if (!ch) return null;
  const p = ch.panel;
  // The grip above the plot, which no control point can cover.
  return { x: p.xToPx(p.window[which === 'hi' ? 1 : 0]), y: PAD.t - 5, width: p.cssW, height: p.cssH };
};
// What a view shows: {version, quality, frameMs, size}.
tinviz.shown = (view) => { const l = allLoaders().find((x) => x.view === view); return l ? { ...l.shown } : null; };
tinviz.controlPoints = (channel) => (state.channels[channel] ? state.channels[channel].panel.points.map((p) => p.slice()) : null);
// Nothing in flight, nothing waiting, every view at full quality of the newest scene.
Object.defineProperty(tinviz, 'settled', {
  get: () => !!state.camera && !state.interacting && !patchQueue.inFlight && !patchQueue.pending &&
    allLoaders().every((l) => l.settled) && state.channels.every((c) => !c.panel.inFlight && !c.panel.dirty && c.panel.pendingEdits === 0),
});
Object.defineProperty(tinviz, 'channelCount', { get: () => state.channels.length });

init().catch((err) => showError(`start-up failed: ${err.message}`));

})();
