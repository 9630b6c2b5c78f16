// The viewer page: sessions, upload, the view, scrub/compare, blend, keyframes,
// downloads. Every request goes through the client package (api.js: token, readable errors);
// frames come as f32 and are written into the vertex buffer in place.

import { describe, pageClient } from './api.js';
import { parseFrames } from 'shapeshift-client';
import { Channel, edgeChange, edgeLengths, edgesOf } from './frames.js';
import { View, partColour } from './scene.js';

const $ = (id) => document.getElementById(id);
const METHOD_NAMES = { mms: 'shapeshift (parts on arcs)', gradient: 'gradient domain', linear: 'linear vertex blend' };
/// Refinement iterations asked for when "Refine" is on (docs/decisions.md, "Near-isometric
/// refinement": a pair's frames cost about one unrefined frame's once its grid nodes are built).
const REFINE = 16;

/// The iterations the main view asks for.
function refineWanted() {
  return $('refine').checked ? REFINE : 0;
}

/// A drawn frame's method as the page names it.
function methodName(d) {
  return METHOD_NAMES[d.method] + (d.refine ? ', refined' : '');
}
const POLL_MS = 300;
const KEY_FPS = 24;

const api = pageClient(askToken);
const view = new View($('canvas'));

const state = {
  session: null, // the open session's view
  mesh: null, // its /mesh
  components: null,
  opening: 0, // bumps with every open: a stale load stops
  poses: new Map(), // pose index → Promise of positions
  edges: null,
  mode: 'scrub',
  drawn: [null, null], // what each copy of the view shows
  input: { at: 0, delta: null }, // the last slider input (test hook, benchmark)
  chosen: [], // files for the next upload
  referenceFile: null, // the one of them that is the reference pose
  refused: null, // {file, why} of the last refused upload
  sticky: null, // clicked part
  playing: null,
};

// ---- errors and status ----

function showError(err) {
  $('error-text').textContent = describe(err);
  $('error').hidden = false;
}

function clearError() {
  $('error').hidden = true;
}

function status(text) {
  $('status').textContent = text;
}

async function askToken() {
  const dialog = $('token-dialog');
  $('token').value = '';
  dialog.showModal();
  await new Promise((resolve) => dialog.addEventListener('close', resolve, { once: true }));
  return $('token').value.trim();
}

/// Runs `f`, showing its error in the page instead of losing it.
async function guarded(f) {
  try {
    return await f();
  } catch (e) {
    if (e.name !== 'AbortError') showError(e);
    return undefined;
  }
}

// ---- sessions ----

function sessionName(s) {
  const inputs = s.inputs.length > 3 ? `${s.inputs.slice(0, 2).join(', ')} … (${s.inputs.length} files)` : s.inputs.join(', ');
  return `${inputs || 'upload'} · ${s.id.slice(0, 6)}`; // two uploads of one file differ by id
}

async function refreshSessions() {
  const sessions = await api.sessions();
  const list = $('sessions');
  list.replaceChildren();
  for (const s of sessions) {
    const li = document.createElement('li');
    li.dataset.id = s.id;
    li.classList.toggle('open', state.session?.id === s.id);
    const name = document.createElement('span');
    name.className = 'name';
    name.textContent = sessionName(s);
    name.title = `${s.id}\n${s.inputs.join('\n')}`;
    const st = document.createElement('span');
    st.className = 'state';
    st.textContent = s.status === 'ready' ? `${s.stats.poses} poses · ${s.stats.components} parts` : s.status;
    const del = document.createElement('button');
    del.type = 'button';
    del.textContent = 'Delete';
    del.title = 'Delete this session from the server';
    del.addEventListener('click', (ev) => {
      ev.stopPropagation();
      confirmThen(del, () => guarded(() => deleteSession(s.id)));
    });
    li.append(name, st, del);
    li.tabIndex = 0;
    li.setAttribute('role', 'button');
    li.addEventListener('click', () => guarded(() => openSession(s.id)));
    li.addEventListener('keydown', (e) => {
      if (e.target !== li) return; // the Delete button's own keys
      if (e.key === 'Enter' || e.key === ' ') {
        e.preventDefault();
        guarded(() => openSession(s.id));
      } else if (e.key === 'ArrowDown' || e.key === 'ArrowUp') {
        e.preventDefault();
        (e.key === 'ArrowDown' ? li.nextElementSibling : li.previousElementSibling)?.focus();
      }
    });
    list.append(li);
  }
  return sessions;
}

/// A second click within 3 s confirms (no blocking dialog).
function confirmThen(button, action) {
  if (button.dataset.armed) {
    delete button.dataset.armed;
    action();
    return;
  }
  button.dataset.armed = '1';
  const label = button.textContent;
  button.textContent = 'Sure?';
  setTimeout(() => {
    delete button.dataset.armed;
    button.textContent = label;
  }, 3000);
}

async function deleteSession(id) {
  await api.deleteSession(id);
  if (state.session?.id === id) closeSession();
  await refreshSessions();
  status('Session deleted.');
}

function closeSession() {
  state.opening++;
  stopMotion();
  state.session = null;
  state.mesh = null;
  resetChannels();
  $('session-panel').hidden = true;
  $('side').hidden = true;
  $('empty').hidden = false;
  history.replaceState(null, '', location.pathname + location.search);
}

async function openSession(id) {
  clearError();
  const ticket = ++state.opening;
  stopMotion();
  resetChannels();
  if (currentId() !== id) history.replaceState(null, '', `#session=${id}`); // a link's view is kept for load()
  for (const li of $('sessions').children) li.classList.toggle('open', li.dataset.id === id);
  let s = await api.session(id);
  while (s.status === 'queued' || s.status === 'extracting') {
    showProgress(s);
    await new Promise((r) => setTimeout(r, POLL_MS));
    if (ticket !== state.opening) return;
    s = await api.session(id);
  }
  showProgress(s);
  if (s.status === 'failed') {
    await refreshSessions();
    throw new Error(`Extracting the parts failed: ${s.error}`);
  }
  await load(s, ticket);
  await refreshSessions();
}

function showProgress(s) {
  const box = $('progress');
  if (s.status === 'ready' || s.status === 'failed') {
    box.hidden = true;
    return;
  }
  box.hidden = false;
  $('progress-bar').value = s.progress.fraction;
  $('progress-text').textContent =
    s.status === 'queued' ? 'Queued: waiting for the extraction worker…' : `Extracting parts: ${s.progress.stage} (${Math.round(100 * s.progress.fraction)} %)`;
  status(`${sessionName(s)}: ${s.status}`);
}

async function load(s, ticket) {
  const [mesh, components] = await Promise.all([
    api.mesh(s.id),
    api.components(s.id),
  ]);
  if (ticket !== state.opening) return;
  state.session = s;
  state.mesh = mesh;
  state.components = components;
  state.poses = new Map();
  const triangles = Uint32Array.from(mesh.triangles.flat());
  state.edges = edgesOf(triangles, mesh.vertices);
  state.drawn = [null, null];
  fillPoseControls(mesh);
  const restore = restoreHash(s.id, mesh);
  fillPartsTree(mesh, components);
  const from = Number($('from').value);
  const reference = await pose(from);
  if (ticket !== state.opening) return;
  view.setMesh(mesh, triangles, reference);
  $('delta').value = restore.delta;
  $('delta-out').textContent = Number(restore.delta).toFixed(3);
  $('session-title').textContent = sessionName(s);
  $('session-panel').hidden = false;
  $('side').hidden = false;
  $('empty').hidden = true;
  setMode(restore.mode);
  if (restore.mode !== 'scrub') scrubChanged();
  status(`${sessionName(s)}: ${mesh.poses.length} poses, ${components.components} parts, ${mesh.vertices} vertices`);
}

/// Pose `p`'s positions (a frame at δ = 0 from p to p), fetched once per session.
function pose(p) {
  if (!state.poses.has(p)) {
    const got = api.framesBytes(state.session.id, { from: p, to: p, deltas: '0', format: 'f32' }).then((b) => parseFrames(b)[0].positions);
    got.catch(() => state.poses.delete(p));
    state.poses.set(p, got);
  }
  return state.poses.get(p);
}

/// The view a link names (`#session=…&mode=…&from=…&to=…&delta=…&method=…&refine=…`), set
/// into the controls when it is this session's: the mode and δ to start with.
function restoreHash(id, mesh) {
  const h = new URLSearchParams(location.hash.slice(1));
  const out = { mode: 'scrub', delta: '0' };
  if (h.get('session') !== id) return out;
  const pose = (k) => h.has(k) && Number(h.get(k)) >= 0 && Number(h.get(k)) < mesh.poses.length;
  for (const k of ['from', 'to']) if (pose(k)) $(k).value = String(Number(h.get(k)));
  if ([...$('method').options].some((o) => o.value === h.get('method'))) $('method').value = h.get('method');
  if (h.has('refine')) $('refine').checked = Number(h.get('refine')) > 0;
  const d = Number(h.get('delta'));
  if (h.has('delta') && d >= Number($('delta').min) && d <= Number($('delta').max)) out.delta = h.get('delta');
  if (['scrub', 'blend', 'keys'].includes(h.get('mode'))) out.mode = h.get('mode');
  return out;
}

/// The hash names the session and the view: a copied link opens the same frame. Written
/// once the controls rest (a drag would otherwise hit the browser's history rate limit).
function writeHash() {
  clearTimeout(state.hashTimer);
  state.hashTimer = setTimeout(writeHashNow, 200);
}

function writeHashNow() {
  if (!state.session) return;
  const h = new URLSearchParams({
    session: state.session.id,
    mode: state.mode,
    from: $('from').value,
    to: $('to').value,
    delta: $('delta').value,
    method: $('method').value,
    refine: String(refineWanted()),
  });
  history.replaceState(null, '', `#${h}`);
}

function currentId() {
  return new URLSearchParams(location.hash.slice(1)).get('session');
}

function fillPoseControls(mesh) {
  const options = mesh.poses.map((name, i) => {
    const o = document.createElement('option');
    o.value = String(i);
    o.textContent = `${i}: ${name.split('/').pop()}`; // a stored input's path: its file name
    return o;
  });
  $('from').replaceChildren(...options.map((o) => o.cloneNode(true)));
  $('to').replaceChildren(...options);
  $('from').value = '0';
  $('to').value = String(Math.min(1, mesh.poses.length - 1));
  const sliders = $('blend-sliders');
  sliders.replaceChildren();
  mesh.poses.forEach((name, i) => {
    const label = document.createElement('label');
    label.title = name;
    label.append(`${i}`);
    const input = document.createElement('input');
    input.type = 'range';
    input.min = '0';
    input.max = '1';
    input.step = '0.01';
    input.value = i === 0 ? '1' : '0';
    input.dataset.pose = String(i);
    input.addEventListener('input', blendChanged);
    const out = document.createElement('output');
    label.append(input, out);
    sliders.append(label);
  });
  showWeights();
  const n = mesh.poses.length;
  $('keys').value = n > 2 ? `0,1,2,0` : '0,1,0';
}

function fillPartsTree(mesh, components) {
  const counts = new Array(components.components).fill(0);
  for (const p of mesh.parts) if (p !== null) counts[p]++;
  const children = components.parents.map(() => []);
  const roots = [];
  components.parents.forEach((parent, part) => (parent === null ? roots : children[parent]).push(part));
  for (const list of [roots, ...children]) list.sort((a, b) => a - b); // roots, then child order
  const item = (part) => {
    const li = document.createElement('li');
    const span = document.createElement('span');
    span.dataset.part = String(part);
    const swatch = document.createElement('i');
    swatch.className = 'swatch';
    swatch.style.background = `#${partColour(part).getHexString()}`;
    const parent = components.parents[part];
    const where = parent === null ? 'root' : `child of ${parent}`;
    span.append(swatch, `part ${part} · ${where} · ${counts[part]} triangles`);
    span.tabIndex = 0;
    span.setAttribute('role', 'button');
    span.title = 'Highlight this part (click or Enter again to let go)';
    span.addEventListener('pointerenter', () => lightPart(part));
    span.addEventListener('pointerleave', () => lightPart(state.sticky));
    const stick = () => {
      state.sticky = state.sticky === part ? null : part;
      lightPart(state.sticky);
    };
    span.addEventListener('click', stick);
    span.addEventListener('keydown', (e) => {
      if (e.key === 'Enter' || e.key === ' ') {
        e.preventDefault();
        stick();
      }
    });
    li.append(span);
    if (children[part].length) {
      const ul = document.createElement('ul');
      ul.append(...children[part].map(item));
      li.append(ul);
    }
    return li;
  };
  $('parts-tree').replaceChildren(...roots.map(item));
}

function lightPart(part) {
  view.highlight(part);
  for (const s of $('parts-tree').querySelectorAll('span[data-part]')) s.classList.toggle('lit', Number(s.dataset.part) === part);
}

// ---- frames: scrub, compare, blend ----

/// The frame a wish names (a δ between two poses, or a blend) as one body in `format`.
function frameBytes(wish, format, call = {}) {
  const id = state.session.id;
  const common = { method: wish.method, refine: wish.refine, format, ...call };
  if (wish.kind === 'blend') return api.blendBytes(id, { weights: wish.weights, ...common });
  return api.framesBytes(id, { from: wish.from, to: wish.to, deltas: wish.deltaText, ...common });
}

async function fetchPositions(wish, signal) {
  return parseFrames(await frameBytes(wish, 'f32', { signal }))[0].positions;
}

function drawInto(which) {
  return (positions, wish) => {
    const t = performance.now();
    view.onDrawn.push((at) => {
      state.drawn[which] = { ...wish, drawMs: at - t, seq: (state.drawn[which]?.seq ?? 0) + 1, at };
      showEdgeStats();
    });
    view.setFrame(which, positions);
    if (which === 0) assetWanted(wish);
  };
}

/// With part colours off the main view shows the asset as it looks: the shown frame as a
/// glb (the upload written back, materials and textures included), newest wish wins.
const assetChannel = new Channel((w, signal) => frameBytes(w, 'glb', { signal }), (glb) => guarded(() => view.showAsset(glb)), showError);

function assetWanted(wish) {
  if (!$('colours').checked && wish && wish.kind !== 'keys') assetChannel.want(wish);
}

function resetChannels() {
  for (const c of [...channels, assetChannel]) c.reset();
}

const channels = [
  new Channel(fetchPositions, drawInto(0), showError),
  new Channel(fetchPositions, drawInto(1), showError),
];

function scrubWish(method, refine = 0) {
  const deltaText = $('delta').value;
  return { kind: 'scrub', from: Number($('from').value), to: Number($('to').value), deltaText, delta: Number(deltaText), method, refine };
}

function scrubChanged() {
  if (!state.session) return;
  $('delta-out').textContent = Number($('delta').value).toFixed(3);
  state.input = { at: performance.now(), delta: Number($('delta').value) };
  channels[0].want(scrubWish($('method').value, refineWanted()));
  const compare = $('compare').checked;
  view.setSplit(compare);
  if (compare) channels[1].want(scrubWish($('compare-method').value));
  $('label-left').textContent = compare ? methodName({ method: $('method').value, refine: refineWanted() }) : '';
  $('label-right').textContent = compare ? METHOD_NAMES[$('compare-method').value] : '';
  // The end poses' edge lengths, for the measure beside the view.
  pose(Number($('from').value)).catch(() => {});
  pose(Number($('to').value)).catch(() => {});
  writeHash();
}

function weights() {
  return [...$('blend-sliders').querySelectorAll('input')].map((i) => Number(i.value));
}

function showWeights() {
  const w = weights();
  const sum = w.reduce((a, b) => a + b, 0);
  const outs = $('blend-sliders').querySelectorAll('output');
  w.forEach((x, i) => (outs[i].textContent = sum > 0 ? (x / sum).toFixed(2) : '—'));
  return sum;
}

function blendWish() {
  return { kind: 'blend', weights: weights(), method: $('method').value, refine: refineWanted() };
}

function blendChanged() {
  if (!state.session) return;
  const sum = showWeights();
  if (!(sum > 0)) {
    status('Give at least one pose a weight.');
    return;
  }
  state.input = { at: performance.now(), delta: null };
  channels[0].want(blendWish());
  // Every pose's edge lengths: the blend's target is their weighted mean.
  state.mesh.poses.forEach((_, p) => pose(p).catch(() => {}));
}

/// Mean edge-length change of what is drawn against its targets, where the poses it
/// needs are already here.
async function showEdgeStats() {
  const parts = [];
  for (const which of view.split ? [0, 1] : [0]) {
    const d = state.drawn[which];
    if (!d || d.kind === 'keys') continue;
    const frame = view.positions(which);
    let change;
    if (d.kind === 'scrub') {
      const [a, b] = await Promise.all([pose(d.from), pose(d.to)]);
      change = edgeChange(state.edges, frame, lengthsOf(a), lengthsOf(b), d.delta);
    } else {
      const ps = await Promise.all(d.weights.map((_, p) => pose(p)));
      const sum = d.weights.reduce((x, y) => x + y, 0);
      const target = new Float64Array(state.edges.length / 2);
      ps.forEach((p, i) => lengthsOf(p).forEach((l, e) => (target[e] += (d.weights[i] / sum) * l)));
      change = edgeChange(state.edges, frame, target, target, 0);
    }
    parts.push(`${methodName(d)} ${(100 * change).toFixed(2)} %`);
  }
  $('edge-stats').textContent = parts.length ? `Mean edge-length change against the end poses: ${parts.join(' · ')}` : '';
}

const lengthCache = new WeakMap();
function lengthsOf(positions) {
  if (!lengthCache.has(positions)) lengthCache.set(positions, edgeLengths(state.edges, positions));
  return lengthCache.get(positions);
}

// ---- motion: play δ, keyframes ----

function stopMotion() {
  if (state.playing) cancelAnimationFrame(state.playing);
  state.playing = null;
  $('play').textContent = 'Play';
  pauseKeys();
  player.abort?.abort();
  Object.assign(player, emptyPlayer());
  $('frame-no').textContent = '';
}

function togglePlay() {
  if (state.playing) {
    stopMotion();
    return;
  }
  $('play').textContent = 'Pause';
  // δ goes 0 → 1 → 0 every 4 s at speed 1; the phase runs 0..2.
  let phase = Number($('delta').value);
  let last = performance.now();
  const tick = (now) => {
    phase = (phase + ((now - last) / 2000) * speed()) % 2;
    last = now;
    $('delta').value = (phase < 1 ? phase : 2 - phase).toFixed(3);
    scrubChanged();
    state.playing = requestAnimationFrame(tick);
  };
  state.playing = requestAnimationFrame(tick);
}

function parseKeys() {
  const n = state.mesh.poses.length;
  const keys = $('keys').value.split(',').map((k) => k.trim()).filter((k) => k !== '').map(Number);
  if (keys.length < 2 || keys.some((k) => !Number.isInteger(k) || k < 0 || k >= n)) {
    throw new Error(`Keys must be at least two pose numbers from 0 to ${n - 1}, comma separated.`);
  }
  return keys;
}

/// The keyframe player: the animation's frames as they stream in (kept, so the timeline
/// scrubs them), a play position in frames, and the configuration they were made for.
const emptyPlayer = () => ({ frames: [], total: 0, made: '', position: 0, shown: -1, abort: null });
const player = { ...emptyPlayer(), raf: null };

function speed() {
  return Number($('speed').value) || 1;
}

function keysConfig() {
  const keys = parseKeys();
  const per = Math.max(1, Math.min(500, Math.round(Number($('keys-frames').value)) || 24));
  const method = $('method').value;
  const refine = refineWanted();
  return { keys, per, method, refine, made: JSON.stringify([state.session.id, keys, per, method, refine]) };
}

/// Streams the animation's frames into the player (it plays what has arrived).
async function loadKeys(cfg) {
  player.abort?.abort();
  const abort = new AbortController();
  Object.assign(player, emptyPlayer(), { total: (cfg.keys.length - 1) * cfg.per + 1, made: cfg.made, abort, method: cfg.method });
  $('timeline').max = String(player.total - 1);
  $('timeline').value = '0';
  const query = { keys: cfg.keys, count: cfg.per + 1, method: cfg.method, refine: cfg.refine, signal: abort.signal, timeoutMs: 120000 };
  try {
    for await (const f of api.keyframes(state.session.id, query)) player.frames.push(f);
  } catch (e) {
    if (player.abort === abort) player.made = ''; // made again on the next Play
    throw e;
  }
}

function showKeyFrame(i) {
  const f = player.frames[i];
  if (!f || i === player.shown) return;
  player.shown = i;
  const method = player.method;
  view.onDrawn.push((at) => (state.drawn[0] = { kind: 'keys', method, frame: i, seq: (state.drawn[0]?.seq ?? 0) + 1, at }));
  view.setFrame(0, f.positions);
  showEdgeStats();
  $('timeline').value = String(i);
  $('frame-no').textContent = `frame ${i} / ${player.total - 1}`;
}

function pauseKeys() {
  if (player.raf) cancelAnimationFrame(player.raf);
  player.raf = null;
  $('keys-play').textContent = 'Play keys';
}

/// Play / Pause: at KEY_FPS × speed, looping if asked; frames still streaming are waited for.
function playKeys() {
  if (player.raf) return pauseKeys();
  const cfg = keysConfig();
  if (cfg.made !== player.made) guarded(() => loadKeys(cfg));
  else if (player.position >= player.total - 1) player.position = 0;
  $('keys-play').textContent = 'Pause';
  let last = performance.now();
  const tick = (now) => {
    const next = player.position + ((now - last) / 1000) * KEY_FPS * speed();
    last = now;
    const end = player.total - 1;
    // The position runs over [0, total); a frame still streaming is waited for.
    if (next >= player.total && player.frames.length === player.total) {
      if (!$('loop').checked) {
        player.position = end;
        showKeyFrame(end);
        return pauseKeys();
      }
      player.position = next % player.total;
    } else {
      player.position = Math.min(next, Math.max(0, player.frames.length - 1e-6));
    }
    showKeyFrame(Math.min(Math.floor(player.position), end));
    player.raf = requestAnimationFrame(tick);
  };
  player.raf = requestAnimationFrame(tick);
}

/// The timeline: a drag pauses and shows that frame (once it has arrived).
function scrubKeys() {
  pauseKeys();
  player.position = Number($('timeline').value);
  showKeyFrame(player.position);
}

function setMode(mode) {
  stopMotion();
  state.mode = mode;
  if (mode === 'keys') view.showAsset(null); // the key player draws the coloured copy
  for (const b of document.querySelectorAll('.tabs button')) {
    b.setAttribute('aria-selected', String(b.dataset.mode === mode));
    b.tabIndex = b.dataset.mode === mode ? 0 : -1; // one stop in the tab order; arrows move
  }
  $('scrub-panel').hidden = mode !== 'scrub';
  $('blend-panel').hidden = mode !== 'blend';
  $('keys-panel').hidden = mode !== 'keys';
  resetChannels();
  if (mode !== 'scrub') {
    view.setSplit(false);
    $('label-left').textContent = '';
    $('label-right').textContent = '';
  }
  if (mode === 'scrub') scrubChanged();
  if (mode === 'blend') blendChanged();
  writeHash();
}

// ---- upload ----

/// Files are poses in the order given (dropped, or as the chooser lists them); the list
/// reorders them. The reference pose is a file, kept through reorders (the first by
/// default).
function addFiles(files) {
  state.chosen = [...state.chosen, ...files];
  showChosen();
}

/// The reference pose's index among the chosen files (several files), or null.
function referenceIndex() {
  if (state.chosen.length < 2) return null;
  const i = state.chosen.indexOf(state.referenceFile);
  return i >= 0 ? i : 0;
}

function showChosen() {
  const ol = $('chosen');
  ol.replaceChildren();
  const reference = referenceIndex();
  if (reference !== null) $('opt-reference').value = String(reference);
  state.chosen.forEach((f, i) => {
    const li = document.createElement('li');
    li.classList.toggle('reference', i === reference);
    const refused = state.refused?.file === f;
    li.classList.toggle('refused', refused);
    if (refused) li.title = state.refused.why;
    const name = document.createElement('span');
    name.textContent = `pose ${i}: ${f.name}${i === reference ? ' (reference)' : ''}${refused ? ' (refused)' : ''}`;
    const button = (text, title, action) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.textContent = text;
      b.title = title;
      b.addEventListener('click', () => {
        action();
        showChosen();
      });
      return b;
    };
    const swap = (j) => ([state.chosen[i], state.chosen[j]] = [state.chosen[j], state.chosen[i]]);
    li.append(name);
    if (reference !== null && i !== reference) li.append(button('★', 'Make this the reference pose', () => (state.referenceFile = f)));
    if (i > 0) li.append(button('↑', 'Earlier pose', () => swap(i - 1)));
    if (i + 1 < state.chosen.length) li.append(button('↓', 'Later pose', () => swap(i + 1)));
    li.append(button('×', 'Leave out', () => state.chosen.splice(i, 1)));
    ol.append(li);
  });
  $('upload').disabled = state.chosen.length === 0;
  guarded(detectSkin);
}

/// A single glTF/glb with a skin and no morph targets needs animation times.
async function detectSkin() {
  const models = state.chosen.filter((f) => /\.(glb|gltf)$/i.test(f.name));
  let skinned = false;
  if (models.length === 1) {
    const gltf = await gltfOf(models[0]).catch(() => null);
    const json = gltf?.json;
    const morphs = json?.meshes?.some((m) => m.primitives?.some((p) => p.targets?.length));
    skinned = Boolean(json?.skins?.length && json?.animations?.length && !morphs);
    if (skinned) showClips(gltf);
  }
  $('anim-times-row').hidden = !skinned;
}

/// The clips of a skinned glTF, each with its name and span, and the sample times the
/// service would take (its rule, docs/decisions.md "Import"), shown before upload.
function showClips(gltf) {
  const clips = gltf.json.animations.map((a, i) => clipOf(gltf, a, i));
  const select = $('anim-clip');
  select.replaceChildren(
    ...clips.map((c) => {
      const o = document.createElement('option');
      o.value = String(c.index);
      o.textContent = `${c.name}: ${c.start.toFixed(2)}–${c.end.toFixed(2)} s (${(c.end - c.start).toFixed(2)} s)`;
      return o;
    }),
  );
  const pick = () => {
    const c = clips[Number(select.value)];
    const times = sampleTimes(c);
    $('anim-times').value = times.map((t) => Number(t.toFixed(4))).join(',');
    previewTimes();
  };
  select.onchange = pick;
  $('anim-times').oninput = previewTimes;
  pick();
}

function previewTimes() {
  const times = $('anim-times').value.split(',').map((t) => t.trim()).filter(Boolean);
  $('anim-preview').textContent = `${times.length} poses will be sampled, at ${times.join(', ')} s.`;
}

/// A clip's name, span and key times (read from the glb's binary chunk when it can be).
function clipOf(gltf, anim, index) {
  const { json, bin } = gltf;
  const keys = [];
  let start = Infinity;
  let end = -Infinity;
  for (const s of anim.samplers ?? []) {
    const a = json.accessors?.[s.input];
    if (!a) continue;
    start = Math.min(start, a.min?.[0] ?? Infinity);
    end = Math.max(end, a.max?.[0] ?? -Infinity);
    const view = json.bufferViews?.[a.bufferView];
    if (bin && view && view.buffer === 0 && a.componentType === 5126 && !a.sparse) {
      const dv = new DataView(bin.buffer, bin.byteOffset, bin.byteLength);
      const base = (view.byteOffset ?? 0) + (a.byteOffset ?? 0);
      const stride = view.byteStride ?? 4;
      for (let k = 0; k < a.count && base + k * stride + 4 <= bin.byteLength; k++) keys.push(dv.getFloat32(base + k * stride, true));
    }
  }
  keys.sort((x, y) => x - y);
  const unique = keys.filter((t, i) => i === 0 || t - keys[i - 1] > 1e-6);
  if (unique.length) {
    start = Math.min(start, unique[0]);
    end = Math.max(end, unique.at(-1));
  }
  if (!Number.isFinite(start) || !Number.isFinite(end)) start = end = 0;
  return { index, name: anim.name || `animation ${index}`, start, end, keys: unique };
}

/// One a second over the clip, both ends (at least 2), or its key times when fewer.
function sampleTimes(c, maxPoses = 256) {
  const perSecond = Math.min(maxPoses, Math.max(2, Math.floor(c.end - c.start) + 1));
  if (c.keys.length >= 2 && c.keys.length < perSecond) return c.keys;
  return Array.from({ length: perSecond }, (_, k) => c.start + ((c.end - c.start) * k) / (perSecond - 1));
}

/// A glTF's JSON, and a glb's binary chunk.
async function gltfOf(file) {
  const bytes = new Uint8Array(await file.arrayBuffer());
  if (bytes.length >= 20 && new TextDecoder().decode(bytes.subarray(0, 4)) === 'glTF') {
    const dv = new DataView(bytes.buffer);
    const length = dv.getUint32(12, true);
    const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + length)));
    const at = 20 + length;
    const bin = at + 8 <= bytes.length && dv.getUint32(at + 4, true) === 0x004e4942 ? bytes.subarray(at + 8, at + 8 + dv.getUint32(at, true)) : null;
    return { json, bin };
  }
  return { json: JSON.parse(new TextDecoder().decode(bytes)), bin: null };
}

async function upload() {
  clearError();
  const options = {
    method: $('opt-method').value,
    levels: $('opt-levels').value,
    epsilon: $('opt-epsilon').value,
    reference: $('opt-reference').value,
    anim_times: $('anim-times-row').hidden ? undefined : $('anim-times').value || undefined,
    animation: $('anim-times-row').hidden ? undefined : $('anim-clip').value,
  };
  $('upload').disabled = true;
  status('Uploading…');
  try {
    state.refused = null;
    const s = await api.upload(state.chosen, options);
    state.chosen = [];
    state.referenceFile = null;
    showChosen();
    await refreshSessions();
    await openSession(s.id);
  } catch (e) {
    // The status says so, and the file the error names is marked in the list.
    status('The upload was refused.');
    state.refused = { file: state.chosen.find((f) => e.message?.includes(f.name)) ?? null, why: e.message };
    showChosen();
    throw e;
  } finally {
    $('upload').disabled = state.chosen.length === 0;
  }
}

// ---- downloads ----

/// Saves the bytes `fetch()` resolves to (a glb unless `type` says else) as `name`.
async function download(name, fetch, type = 'model/gltf-binary') {
  const blob = new Blob([await fetch()], { type });
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

function downloadFrame() {
  const method = $('method').value;
  const refine = refineWanted();
  const glb = (wish) => () => frameBytes(wish, 'glb', { timeoutMs: 300000 });
  if (state.mode === 'blend') return download(`blend-${method}.glb`, glb(blendWish()));
  const w = scrubWish(method, refine);
  return download(`frame-${w.from}-${w.to}-${w.deltaText}-${method}.glb`, glb(w));
}

/// The frame in the main view as an OBJ (uploaded vertices and triangles, 1-based).
function downloadObj() {
  const p = view.positions(0);
  const lines = [`# shapeshift: ${sessionName(state.session)}, ${describeShown()}`];
  for (let i = 0; i < p.length; i += 3) lines.push(`v ${p[i]} ${p[i + 1]} ${p[i + 2]}`);
  for (const [a, b, c] of state.mesh.triangles) lines.push(`f ${a + 1} ${b + 1} ${c + 1}`);
  return download(`frame-${shownName()}.obj`, async () => new TextEncoder().encode(`${lines.join('\n')}\n`), 'text/plain');
}

/// What the main view shows, in words and as a file name.
function describeShown() {
  const d = state.drawn[0];
  if (state.mode === 'scrub') return `poses ${$('from').value} → ${$('to').value}, δ = ${$('delta').value}, ${methodName(d ?? { method: $('method').value })}`;
  return `${state.mode}, ${$('method').value}`;
}

function shownName() {
  return state.mode === 'scrub' ? `${$('from').value}-${$('to').value}-${$('delta').value}-${$('method').value}` : `${state.mode}-${$('method').value}`;
}

/// The key list and its frame count, as the keyframe player plays them.
function keyTiming() {
  const keys = parseKeys();
  const per = Math.max(1, Math.round(Number($('keys-frames').value)) || 24);
  return { keys, frames: Math.min(2000, (keys.length - 1) * per + 1) };
}

function downloadAnimation() {
  const { keys, frames } = keyTiming();
  const method = $('method').value;
  const refine = refineWanted();
  return download(`animation-${keys.join('-')}.glb`, () => api.animation(state.session.id, { keys, frames, method, refine, fps: KEY_FPS }));
}

/// The parts as a skinned rig over the keys (one joint per part).
function downloadRig() {
  const { keys, frames } = keyTiming();
  return download(`rig-${keys.join('-')}.glb`, () => api.rig(state.session.id, { keys, frames, fps: KEY_FPS }));
}

// ---- wiring ----

function wire() {
  $('error-close').addEventListener('click', clearError);
  $('opt-reference').addEventListener('change', () => {
    const f = state.chosen[Number($('opt-reference').value)];
    if (f && state.chosen.length > 1) {
      state.referenceFile = f;
      showChosen();
    }
  });
  $('refresh').addEventListener('click', () => guarded(refreshSessions));
  $('files').addEventListener('change', (e) => {
    addFiles([...e.target.files]);
    e.target.value = '';
  });
  const drop = $('drop');
  drop.addEventListener('dragover', (e) => {
    e.preventDefault();
    drop.classList.add('over');
  });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('keydown', (e) => {
    if (e.target === drop && (e.key === 'Enter' || e.key === ' ')) {
      e.preventDefault();
      $('files').click(); // the chooser, from the keyboard
    }
  });
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    drop.classList.remove('over');
    addFiles([...e.dataTransfer.files]);
  });
  $('upload').addEventListener('click', () => guarded(upload));
  for (const id of ['delta', 'from', 'to', 'compare', 'compare-method']) $(id).addEventListener('input', scrubChanged);
  for (const id of ['method', 'refine']) $(id).addEventListener('input', () => (state.mode === 'blend' ? blendChanged() : scrubChanged()));
  $('play').addEventListener('click', togglePlay);
  $('keys-play').addEventListener('click', () => guarded(playKeys));
  $('timeline').addEventListener('input', scrubKeys);
  $('wireframe').addEventListener('input', () => view.setWireframe($('wireframe').checked));
  const tabs = [...document.querySelectorAll('.tabs button')];
  for (const b of tabs) {
    b.addEventListener('click', () => setMode(b.dataset.mode));
    // Arrow keys move between the tabs (and select), as a tablist does.
    b.addEventListener('keydown', (e) => {
      const i = tabs.indexOf(b);
      const to = { ArrowRight: i + 1, ArrowLeft: i - 1, Home: 0, End: tabs.length - 1 }[e.key];
      if (to === undefined) return;
      e.preventDefault();
      const next = tabs[(to + tabs.length) % tabs.length];
      next.focus();
      setMode(next.dataset.mode);
    });
  }
  // δ by keyboard: arrows step 0.01, PageUp/PageDown 0.1 (the mouse drags in 0.001s).
  $('delta').addEventListener('keydown', (e) => {
    const step = { ArrowRight: 0.01, ArrowUp: 0.01, ArrowLeft: -0.01, ArrowDown: -0.01, PageUp: 0.1, PageDown: -0.1 }[e.key];
    if (step === undefined) return;
    e.preventDefault();
    const s = $('delta');
    const v = Math.min(Number(s.max), Math.max(Number(s.min), Math.round((Number(s.value) + step) * 100) / 100));
    s.value = v.toFixed(2);
    scrubChanged();
  });
  $('colours').addEventListener('input', () => {
    view.setColoured($('colours').checked);
    if ($('colours').checked) {
      assetChannel.reset();
      view.showAsset(null);
    } else assetWanted(state.drawn[0]);
  });
  $('dl-frame').addEventListener('click', () => guarded(downloadFrame));
  $('dl-obj').addEventListener('click', () => guarded(downloadObj));
  $('view-reset').addEventListener('click', () => view.reset());
  $('canvas').addEventListener('keydown', (e) => {
    if (e.key === 'r' || e.key === 'R' || e.key === 'Home') view.reset();
  });
  $('dl-animation').addEventListener('click', () => guarded(downloadAnimation));
  $('dl-rig').addEventListener('click', () => guarded(downloadRig));
  $('dl-components').addEventListener('click', () => guarded(() => download('parts.glb', () => api.componentsGlb(state.session.id))));
  let hover = null;
  $('canvas').addEventListener('pointermove', (e) => {
    if (hover !== null || !state.mesh) return;
    hover = requestAnimationFrame(() => {
      hover = null;
      lightPart(view.partAt(e.clientX, e.clientY) ?? state.sticky);
    });
  });
  $('canvas').addEventListener('pointerleave', () => lightPart(state.sticky));
  $('canvas').addEventListener('dblclick', (e) => {
    const part = view.partAt(e.clientX, e.clientY);
    state.sticky = state.sticky === part ? null : part;
    lightPart(state.sticky);
  });
}

/// Read-only hook for the browser test and the benchmark.
window.__shapeshift = Object.freeze({
  get session() {
    return state.session?.id ?? null;
  },
  get mode() {
    return state.mode;
  },
  drawn: (which = 0) => (state.drawn[which] ? { ...state.drawn[which] } : null),
  input: () => ({ ...state.input }),
  positions: (which = 0) => Array.from(view.positions(which)),
  coverage: () => view.centreCoverage(),
  camera: () => view.camera.position.toArray(),
  fits: () => view.fitsViews(),
  assetTextures: () => view.assetTextures(),
  wireframe: () => view.copies[0]?.mesh.material.wireframe ?? null,
  get inflight() {
    return api.inflight;
  },
  get sent() {
    return api.sent;
  },
  get renders() {
    return view.renders;
  },
  get settles() {
    return view.settles;
  },
  error: () => ($('error').hidden ? null : $('error-text').textContent),
});

/// Below 1200 px wide the side column (measures, parts, downloads) joins the panel's end,
/// so the view keeps its width; above, it is a column of its own, in sight without scrolling.
function placeSide() {
  const narrow = matchMedia('(max-width: 1199px)').matches;
  const side = $('side');
  if (narrow && side.parentElement !== $('panel')) $('panel').append(side);
  if (!narrow && side.previousElementSibling !== $('viewport')) $('viewport').after(side);
}

async function start() {
  wire();
  placeSide();
  matchMedia('(max-width: 1199px)').addEventListener('change', placeSide);
  const sessions = await guarded(refreshSessions);
  if (!sessions) return;
  // A link names its session; a first visit opens the oldest (in a fresh store, the
  // demo session).
  const named = currentId();
  const first = sessions.find((s) => s.id === named) ?? sessions.find((s) => s.status !== 'failed');
  if (first) await guarded(() => openSession(first.id));
  else status('No sessions yet: upload poses to start.');
}

start();
