// The console's page logic: maps list, upload and job progress, loading a
// map into the view, route planning, errors in words. Test hooks: the view's
// data-* attributes, #error-banner, and window.orchardConsole.

import * as api from './api.js';
import { MapView } from './view.js';
import { bytes, degrees, duration, el, facts, metres, when, words } from './format.js';

const STAGES = ['read', 'ground', 'detect', 'semantic', 'rows', 'graph', 'write'];
const $ = (id) => document.getElementById(id);

const state = {
  maps: [],
  jobs: new Map(), // latest job per map without a version
  mapId: null,
  detail: null,
  graphVehicle: null,
  start: null,
  goal: null,
  goalTree: null,
  routeSeq: 0,
};

const view = new MapView($('map-view'), $('canvas'), {
  tree: showTree,
  pose: poseSet,
  cursor: (p) => { $('cursor-pos').textContent = p ? `x ${p.x.toFixed(2)}  y ${p.y.toFixed(2)} m` : ''; },
  scale: showScale,
});

// ---- errors ---------------------------------------------------------------

function showError(err) {
  const text = err instanceof Error ? err.message : String(err);
  $('error-text').textContent = text;
  $('error-banner').hidden = false;
}

function clearError() {
  $('error-banner').hidden = true;
  $('error-text').textContent = '';
}

$('error-close').addEventListener('click', clearError);

// ---- API key and service status ---------------------------------------------

$('api-key').value = api.apiKey();
function saveKey() {
  api.setApiKey($('api-key').value.trim());
  clearError();
  loadMaps();
}
$('api-key-save').addEventListener('click', saveKey);
$('api-key').addEventListener('keydown', (e) => { if (e.key === 'Enter') saveKey(); });

async function checkHealth() {
  const dot = $('server-status');
  try {
    await api.get('/v1/health');
    dot.dataset.state = 'ok';
    dot.title = 'The service is up';
  } catch (err) {
    dot.dataset.state = err.status === 0 ? 'down' : 'ok';
    dot.title = err.message;
  }
}

// ---- maps list ------------------------------------------------------------

async function loadMaps() {
  try {
    const page = await api.get('/v1/maps?limit=200');
    state.maps = page.maps;
    await Promise.all(page.maps.filter((m) => m.current_version == null && m.latest_job_id).map(async (m) => {
      try { state.jobs.set(m.id, await api.get(`/v1/jobs/${m.latest_job_id}`)); } catch { /* shown as unknown */ }
    }));
    renderMaps();
  } catch (err) {
    showError(err);
  }
}

function badgeFor(map) {
  if (map.current_version != null) return el('span', { class: 'badge badge-ready', text: `v${map.current_version}` });
  const job = state.jobs.get(map.id);
  if (!job) return el('span', { class: 'badge', text: 'no version' });
  if (job.state === 'failed' || job.state === 'cancelled') return el('span', { class: 'badge badge-failed', text: job.state });
  return el('span', { class: 'badge badge-busy', text: job.state === 'running' ? 'processing' : job.state });
}

function renderMaps() {
  const list = $('maps');
  list.replaceChildren(...state.maps.map((m) => {
    const button = el('button', {
      class: 'map-item', type: 'button', 'data-map-id': m.id, 'aria-current': String(m.id === state.mapId),
    },
    el('span', { class: 'map-name', text: m.name || m.id, title: m.name }),
    badgeFor(m),
    el('span', { class: 'map-sub', text: `${m.format.toUpperCase()} · ${bytes(m.size_bytes)} · ${when(m.created_at)}` }));
    button.addEventListener('click', () => selectMap(m.id));
    return el('li', {}, button);
  }));
  $('maps-empty').hidden = state.maps.length > 0;
}

$('maps-refresh').addEventListener('click', loadMaps);

// ---- one map --------------------------------------------------------------

async function selectMap(id) {
  state.mapId = id;
  if (location.hash !== `#map=${id}`) history.replaceState(null, '', `#map=${id}`);
  renderMaps();
  resetRoute();
  $('tree-info').hidden = true;
  view.clear('loading');
  setEmptyText('Loading the map…');
  let detail;
  try {
    detail = await api.get(`/v1/maps/${encodeURIComponent(id)}`);
  } catch (err) {
    view.clear();
    setEmptyText('This map could not be loaded.');
    showError(err);
    return;
  }
  if (state.mapId !== id) return;
  state.detail = detail;
  renderDetail(detail);
  if (detail.current_version == null) {
    const job = detail.latest_job_id ? await api.get(`/v1/jobs/${detail.latest_job_id}`).catch(() => null) : null;
    view.clear('pending');
    setEmptyText(job && job.state === 'failed'
      ? `Processing failed: ${job.error || 'no reason given'}`
      : 'This map has no processed version yet. It will appear here when its job finishes.');
    if (job && !api.jobEnded(job)) followJob(job.id);
    return;
  }
  try {
    const base = `/v1/maps/${encodeURIComponent(id)}`;
    const [trees, rows, graph] = await Promise.all([api.get(`${base}/trees`), api.get(`${base}/rows`), api.get(`${base}/graph`)]);
    if (state.mapId !== id) return;
    state.graphVehicle = graph.vehicle;
    $('vehicle').options[0].textContent = `The map's own (${words(graph.vehicle.kind)})`;
    view.setData({ trees, rows, graph });
    view.container.dataset.mapId = id;
    view.container.dataset.mapVersion = String(trees.version);
    clearError();
  } catch (err) {
    view.clear();
    setEmptyText('This map could not be drawn.');
    showError(err);
  }
}

function setEmptyText(text) {
  $('view-empty').firstElementChild.textContent = text;
}

function renderDetail(d) {
  $('map-detail').hidden = false;
  $('detail-name').textContent = d.name || d.id;
  const c = d.counts || {};
  facts($('detail-counts'), [
    ['Trees', c.trees ?? '–'],
    ['Rows', c.rows ?? '–'],
    ['Graph', c.graph_nodes != null ? `${c.graph_nodes} nodes, ${c.graph_edges} edges` : '–'],
    ['File', `${d.format.toUpperCase()}, ${bytes(d.size_bytes)}`],
    ['Uploaded', when(d.created_at)],
    ['Id', d.id],
  ]);
  const rows = (d.versions || []).slice().sort((a, b) => b.version - a.version).map((v) => el('tr',
    { class: v.version === d.current_version ? 'current' : null },
    el('td', { text: `v${v.version}${v.version === d.current_version ? ' (current)' : ''}` }),
    el('td', { text: v.detector || '–' }),
    el('td', { text: when(v.created_at) })));
  $('versions').replaceChildren(...(rows.length ? rows : [el('tr', {}, el('td', { colspan: 3, class: 'muted', text: 'None yet' }))]));
}

function showTree(tree) {
  const box = $('tree-info');
  if (!tree) { box.hidden = true; return; }
  box.hidden = false;
  box.dataset.treeId = String(tree.id);
  $('tree-title').textContent = `Tree ${tree.id}`;
  facts($('tree-facts'), [
    ['Row', tree.row_id ?? 'none'],
    ['Position', `${tree.centre[0].toFixed(2)}, ${tree.centre[1].toFixed(2)} m`],
    ['Height', metres(tree.height)],
    ['Crown', metres(tree.crown_diameter)],
    ['Score', tree.score.toFixed(2)],
  ]);
  if (tree.row_id != null) {
    const go = (side) => {
      const b = el('button', { class: 'btn btn-small btn-ghost', type: 'button', text: `Route to its ${side} side` });
      b.addEventListener('click', () => routeToTree(tree, side));
      return b;
    };
    box.querySelector('.tree-actions')?.remove();
    box.append(el('div', { class: 'tree-actions', style: 'display:flex;gap:6px;margin-top:8px' }, go('left'), go('right')));
  } else {
    box.querySelector('.tree-actions')?.remove();
  }
}

// ---- routes ---------------------------------------------------------------

function setMode(mode) {
  view.setMode(mode);
  for (const b of document.querySelectorAll('.seg')) b.setAttribute('aria-pressed', String(b.dataset.mode === mode));
  const hint = $('hint');
  hint.hidden = mode === 'pan';
  hint.textContent = mode === 'start'
    ? 'Click where the robot starts; drag to point its heading.'
    : 'Click the goal; drag to point the heading it should arrive with.';
}

for (const b of document.querySelectorAll('.seg')) b.addEventListener('click', () => setMode(b.dataset.mode));

function poseSet(kind, pose) {
  if (kind === 'start') {
    state.start = pose;
    setMode(state.goal || state.goalTree ? 'pan' : 'goal');
  } else {
    state.goal = pose;
    state.goalTree = null;
    setMode('pan');
  }
  plan();
}

function routeToTree(tree, side) {
  if (!state.start) {
    showError('Set a start pose first (Set start, then click and drag on the map).');
    return;
  }
  state.goal = null;
  state.goalTree = { tree_id: tree.id, side };
  view.setPose('goal', null);
  plan();
}

function resetRoute() {
  state.start = null;
  state.goal = null;
  state.goalTree = null;
  state.routeSeq += 1;
  view.setPose('start', null);
  view.setPose('goal', null);
  view.setRoute(null);
  routeText('none', 'Set a start and a goal on the map.');
}

function routeText(kind, text) {
  $('route-info').dataset.state = kind;
  $('route-text').textContent = text;
  $('route-text').className = kind === 'ok' ? '' : 'muted';
}

const poseJson = (p) => ({ x: p.x, y: p.y, heading: p.heading });

async function plan() {
  if (!state.mapId || !state.start || !(state.goal || state.goalTree)) return;
  const seq = ++state.routeSeq;
  const body = {
    start: poseJson(state.start),
    goal: state.goalTree ? { tree: state.goalTree } : { pose: poseJson(state.goal) },
  };
  const vehicle = $('vehicle').value;
  if (vehicle) body.vehicle = vehicle;
  routeText('busy', 'Planning…');
  try {
    const route = await api.request('POST', `/v1/maps/${encodeURIComponent(state.mapId)}/routes`, body);
    if (seq !== state.routeSeq) return;
    view.setRoute(route);
    clearError();
    const goal = state.goalTree ? `tree ${state.goalTree.tree_id}, ${state.goalTree.side} side` : `heading ${degrees(state.goal.heading)}`;
    routeText('ok', `${metres(route.length_m)}, about ${duration(route.time_s)} through ${route.node_ids.length} graph nodes `
      + `(start heading ${degrees(state.start.heading)}, goal ${goal}).`);
  } catch (err) {
    if (seq !== state.routeSeq) return;
    view.setRoute(null);
    routeText('error', 'No route for these poses.');
    showError(err);
  }
}

$('vehicle').addEventListener('change', plan);
$('route-clear').addEventListener('click', () => { resetRoute(); setMode('pan'); });
$('fit').addEventListener('click', () => view.fit());
for (const box of document.querySelectorAll('[data-layer]')) {
  box.addEventListener('change', () => view.setLayer(box.dataset.layer, box.checked));
}

document.addEventListener('keydown', (e) => {
  if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) return;
  if (e.key === 'Escape') setMode('pan');
  else if (e.key === 's' || e.key === 'S') setMode('start');
  else if (e.key === 'g' || e.key === 'G') setMode('goal');
  else if (e.key === 'f' || e.key === 'F') view.fit();
});

function showScale(scale) {
  const target = 110 / scale;
  const nice = [0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000].find((s) => s >= target * 0.6) || target;
  $('scale-bar').style.width = `${nice * scale}px`;
  $('scale-label').textContent = nice >= 1000 ? `${nice / 1000} km` : `${nice} m`;
}

// ---- upload and jobs ------------------------------------------------------

const dropzone = $('dropzone');
$('file-input').addEventListener('change', (e) => {
  const file = e.target.files && e.target.files[0];
  if (file) uploadFile(file);
  e.target.value = '';
});
for (const ev of ['dragenter', 'dragover']) {
  dropzone.addEventListener(ev, (e) => { e.preventDefault(); dropzone.classList.add('dragging'); });
}
for (const ev of ['dragleave', 'drop']) {
  dropzone.addEventListener(ev, () => dropzone.classList.remove('dragging'));
}
dropzone.addEventListener('drop', (e) => {
  e.preventDefault();
  const file = e.dataTransfer && e.dataTransfer.files[0];
  if (file) uploadFile(file);
});
dropzone.addEventListener('keydown', (e) => { if (e.key === 'Enter' || e.key === ' ') { e.preventDefault(); $('file-input').click(); } });
// Dropping a file beside the zone must not make the browser open it.
window.addEventListener('dragover', (e) => e.preventDefault());
window.addEventListener('drop', (e) => e.preventDefault());

function setUpload(fraction, label) {
  $('upload').hidden = false;
  $('upload-bar').style.width = `${Math.round(fraction * 100)}%`;
  $('upload-pct').textContent = `${Math.round(fraction * 100)}%`;
  if (label) $('upload-label').textContent = label;
}

async function uploadFile(file) {
  clearError();
  $('job-progress').hidden = true;
  setUpload(0, `Uploading ${file.name} (${bytes(file.size)})`);
  let accepted;
  try {
    accepted = await api.upload(file, (f) => setUpload(f));
  } catch (err) {
    setUpload(0, 'Upload failed');
    showError(err);
    return;
  }
  setUpload(1, accepted.duplicate ? `${file.name} was uploaded before` : `Uploaded ${file.name}`);
  await loadMaps();
  selectMap(accepted.map_id);
  await followJob(accepted.job_id);
}

let followed = null;

async function followJob(jobId) {
  if (followed === jobId) return;
  followed = jobId;
  const box = $('job-progress');
  box.hidden = false;
  box.dataset.jobId = jobId;
  const update = (job) => {
    const known = state.jobs.get(job.map_id);
    state.jobs.set(job.map_id, job);
    if (!known || known.state !== job.state) renderMaps();
    box.dataset.jobState = job.state;
    const pct = Math.round((job.progress || 0) * 100);
    $('job-bar').style.width = `${pct}%`;
    $('job-pct').textContent = `${pct}%`;
    $('job-label').textContent = {
      queued: 'Waiting for a worker',
      running: `Processing: ${words(job.stage || 'starting')}`,
      succeeded: `Processed in ${duration((job.timings || []).reduce((s, t) => s + t.seconds, 0))}`,
      failed: 'Processing failed',
      cancelled: 'Processing was cancelled',
    }[job.state] || job.state;
    const done = new Set((job.timings || []).map((t) => t.stage));
    $('job-stages').replaceChildren(...STAGES.map((s) => el('li', {
      class: done.has(s) && !(job.state === 'running' && job.stage === s) ? 'done' : (job.state === 'running' && job.stage === s ? 'active' : null),
      text: s,
    })));
  };
  try {
    const job = await api.watchJob(jobId, update);
    update(job);
    if (job.state === 'failed') showError(`Processing failed: ${job.error || 'no reason given'}`);
    await loadMaps();
    const shown = view.container.dataset;
    const current = shown.state === 'ready' && shown.mapId === job.map_id && shown.mapVersion === String(job.version);
    if (state.mapId === job.map_id && !current) await selectMap(job.map_id);
  } catch (err) {
    showError(err);
  } finally {
    if (followed === jobId) followed = null;
  }
}

// ---- start ----------------------------------------------------------------

window.orchardConsole = {
  toScreen: (x, y) => view.toScreen(x, y),
  toMap: (x, y) => view.toMap(x, y),
  view,
  state,
  selectMap,
};

async function start() {
  checkHealth();
  await loadMaps();
  const fromHash = /^#map=(.+)$/.exec(location.hash);
  const wanted = fromHash && state.maps.find((m) => m.id === decodeURIComponent(fromHash[1]));
  const first = wanted || state.maps.find((m) => m.current_version != null);
  if (first) selectMap(first.id);
}

start();
