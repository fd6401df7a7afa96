// A job's page: status, stage timeline, live log; once it has results, the 3D viewer with the
// cameras, the photo strip, test views, metrics, the generative loops' report and downloads.
// The URL keeps the chosen camera and layer (#/jobs/<id>?camera=<name>&layer=splats).

import { download, getBlob, getBytes, getJSON, post, remove } from '../api.js';
import { confirmDialog, errorBox, h, replace } from '../dom.js';
import { FINAL, age, bytes, number, percent, seconds } from '../format.js';
import { followJob } from '../live.js';
import { statusBadge } from './jobs.js';

const LOG_LIMIT = 500;
// Counts and settings that metrics.json keeps beside the measurements.
const BOOKKEEPING = /(points|samples|samples_per_mesh|seed|threshold_cm|voxel_cm|num_views)$/;
const MESH = 'mesh.glb';
const SPLATS = 'splats_3dgs.ply';

function artifactUrl(job, name) {
  const a = job.artifacts.find((x) => x.name === name);
  return a ? a.url : null;
}

/** Object URLs of images fetched with the API key, revoked with the page. */
function imageCache() {
  const urls = new Map();
  return {
    async url(path) {
      if (!urls.has(path)) urls.set(path, getBlob(path).then((b) => URL.createObjectURL(b)));
      return urls.get(path);
    },
    img(path, alt, attrs) {
      const el = h('img', { alt, ...(attrs || {}) });
      if (path) this.url(path).then((u) => (el.src = u), () => el.classList.add('missing'));
      return el;
    },
    dispose() {
      for (const p of urls.values()) p.then((u) => URL.revokeObjectURL(u), () => {});
    },
  };
}

function metricRows(metrics) {
  const groups = [];
  const table = (title, values) => {
    const rows = Object.entries(values || {}).filter(([k, v]) => typeof v === 'number' && !BOOKKEEPING.test(k));
    if (rows.length) groups.push({ title, rows });
  };
  if (metrics.mesh) for (const [k, v] of Object.entries(metrics.mesh)) table(`Mesh vs ground truth (${k})`, v);
  if (metrics.rendering) table(`Test-view rendering (mean of ${metrics.rendering.num_views} views)`, metrics.rendering.mean);
  if (metrics.depth) table(`Test-view depth (mean of ${metrics.depth.num_views} views)`, metrics.depth.mean);
  return groups;
}

function summaryRows(summary) {
  const rows = [];
  const walk = (prefix, value) => {
    if (value === null || value === undefined) return;
    if (typeof value === 'object' && !Array.isArray(value)) {
      for (const [k, v] of Object.entries(value)) walk(prefix ? `${prefix} ${k}` : k, v);
    } else if (!Array.isArray(value)) {
      rows.push([prefix.replaceAll('_', ' '), typeof value === 'number' ? number(value) : String(value)]);
    }
  };
  walk('', summary);
  return rows;
}

export function jobPage(root, id, params, navigate) {
  const images = imageCache();
  let job = null;
  let live = null;
  let viewer = null;
  let views = null;
  let disposed = false;
  let resultsShown = false;
  const defaults = {};
  getJSON('/v1/options').then((o) => {
    defaults.inpainter = o.default_inpainter;
    if (job) showJob();
  }, () => {});
  const state = { camera: params.get('camera'), layer: params.get('layer') === 'splats' ? 'splats' : 'mesh' };

  const title = h('h1', { id: 'job-title' }, 'Job ', h('code', {}, id.slice(0, 8)));
  const badges = h('span', { class: 'badges' });
  const actions = h('div', { class: 'row-actions' });
  const meta = h('dl', { class: 'meta' });
  const progress = h('div', { class: 'job-progress-block' });
  const failure = h('div');
  const timeline = h('ol', { class: 'timeline', 'aria-label': 'Stages' });
  const log = h('ol', { class: 'log', 'aria-live': 'polite', 'aria-label': 'Events' });
  const results = h('div', { class: 'results' });
  const pageError = h('div');

  replace(
    root,
    h('p', {}, h('a', { href: '#/' }, '\u2190 All jobs')),
    pageError,
    h('section', { class: 'card', 'aria-labelledby': 'job-title' }, h('div', { class: 'title-row' }, title, badges, actions), meta, progress, failure),
    h(
      'div',
      { class: 'two-col' },
      h('section', { class: 'card', 'aria-labelledby': 'stages-title' }, h('h2', { id: 'stages-title' }, 'Stages'), timeline),
      h('section', { class: 'card', 'aria-labelledby': 'log-title' }, h('h2', { id: 'log-title' }, 'Live log'), log),
    ),
    results,
  );

  function setUrl() {
    const q = new URLSearchParams();
    if (state.camera) q.set('camera', state.camera);
    if (state.layer !== 'mesh') q.set('layer', state.layer);
    const hash = `#/jobs/${id}${q.toString() ? `?${q}` : ''}`;
    if (location.hash !== hash) history.replaceState(null, '', hash);
  }

  async function act(what) {
    const question =
      what === 'cancel'
        ? 'Cancel this job? A running job stops at its next check.'
        : 'Delete this job and all its files? This cannot be undone.';
    if (!(await confirmDialog(question, what === 'cancel' ? 'Cancel job' : 'Delete job'))) return;
    try {
      if (what === 'cancel') {
        job = await post(`/v1/jobs/${id}/cancel`);
        showJob();
      } else {
        await remove(`/v1/jobs/${id}`);
        navigate('/');
      }
    } catch (err) {
      replace(pageError, errorBox(err));
    }
  }

  function showJob() {
    replace(badges, statusBadge(job.status), job.cancel_requested && !FINAL.has(job.status) ? h('span', { class: 'badge' }, 'cancel requested') : null);
    replace(
      actions,
      !FINAL.has(job.status) ? h('button', { type: 'button', onClick: () => act('cancel') }, 'Cancel') : null,
      h('button', { type: 'button', class: 'danger', onClick: () => act('delete') }, 'Delete'),
    );
    const input = job.input;
    const entries = [
      ['Method', job.method],
      ['Preset', job.preset],
      ['Seed', job.seed],
      ['Views', job.views ?? 'all'],
      ['Inpainter', job.inpainter ?? `${defaults.inpainter || 'pipeline'} (default)`],
      ['Input', `${input.kind}${input.images ? `, ${input.images} images` : ''}, ${bytes(input.bytes)}${input.posed ? ', posed' : ''}`],
      ['Created', h('time', { datetime: job.created_at, title: job.created_at }, age(job.created_at))],
      ['Attempts', job.attempts],
    ];
    replace(meta, entries.map(([k, v]) => h('div', {}, h('dt', {}, k), h('dd', {}, v))));
    replace(
      progress,
      h('progress', { max: 1, value: job.progress, id: 'job-progress', 'aria-label': 'Job progress' }),
      h('span', { id: 'job-progress-text' }, `${percent(job.progress)}${job.stage ? ` \u00b7 ${job.stage}` : ''}`),
    );
    replace(failure, job.error ? errorBox(job.error) : null);
    const longest = Math.max(1e-6, ...job.stages.map((s) => s.seconds || 0));
    replace(
      timeline,
      job.stages.length
        ? job.stages.map((s) =>
            h(
              'li',
              { class: `stage stage-${s.status}`, 'data-stage': s.name },
              h('span', { class: 'stage-name' }, s.name),
              h('span', { class: 'stage-status' }, s.status),
              h('span', { class: 'stage-bar', 'aria-hidden': 'true' }, h('span', { style: `width:${(100 * (s.seconds || 0)) / longest}%` })),
              h('span', { class: 'stage-time' }, s.seconds !== null && s.seconds !== undefined ? seconds(s.seconds) : ''),
            ),
          )
        : h('li', { class: 'muted' }, 'No stage has started yet.'),
    );
    if (!resultsShown && (job.status === 'succeeded' || (FINAL.has(job.status) && job.artifacts.length))) {
      resultsShown = true;
      showResults();
    }
    const listed = job.artifacts.map((a) => `${a.name}:${a.sha256}`).join(' ');
    if (resultsShown && listed !== downloadsListed) {
      downloadsListed = listed;
      replace(downloadList, downloadItems());
    }
  }

  function logEvent(type, data) {
    const time = data.ts ? new Date(data.ts).toLocaleTimeString() : '';
    const what = [data.stage, data.status, data.message].filter(Boolean).join(' \u00b7 ');
    log.append(
      h(
        'li',
        { class: `event event-${type}` },
        h('time', { datetime: data.ts || '' }, time),
        h('span', { class: 'event-type' }, type.replace('_', ' ')),
        h('span', {}, what),
        data.progress !== null && data.progress !== undefined ? h('span', { class: 'muted' }, percent(data.progress)) : null,
      ),
    );
    while (log.children.length > LOG_LIMIT) log.firstElementChild.remove();
    log.scrollTop = log.scrollHeight;
  }

  // One read of the job at a time; a request made meanwhile reads again once it is done, so
  // the last read always starts after the last event.
  let reading = false;
  let readAgain = false;
  async function refresh() {
    if (reading) {
      readAgain = true;
      return;
    }
    reading = true;
    do {
      readAgain = false;
      try {
        const fresh = await getJSON(`/v1/jobs/${id}`);
        if (disposed) return;
        job = fresh;
        replace(pageError);
        showJob();
      } catch (err) {
        if (!disposed) replace(pageError, errorBox(err));
      }
    } while (readAgain && !disposed);
    reading = false;
  }

  const modeBadge = h('span', { class: 'badge mode', id: 'live-mode' });
  function startLive() {
    badges.after(modeBadge);
    live = followJob(id, {
      onEvent(type, data) {
        logEvent(type, data);
        // Progress shows at once; a status change waits for the record (its artifacts, its error).
        if (job) {
          job.progress = data.progress ?? job.progress;
          job.stage = data.stage || job.stage;
          showJob();
        }
        if (type !== 'stage_progress') refresh();
      },
      onJob(fresh) {
        job = fresh;
        showJob();
      },
      onMode(mode) {
        modeBadge.textContent = { live: 'live', reconnecting: 'reconnecting\u2026', polling: 'polling', ended: 'final' }[mode];
        modeBadge.dataset.mode = mode;
      },
      onEnd: refresh,
    });
  }

  // Results ---------------------------------------------------------------------------------

  const downloadList = h('ul', { class: 'downloads' });
  let downloadsListed = null;
  function downloads() {
    return h(
      'section',
      { class: 'card', 'aria-labelledby': 'downloads-title', id: 'downloads' },
      h('h2', { id: 'downloads-title' }, 'Downloads'),
      downloadList,
    );
  }

  function downloadItems() {
    return job.artifacts.map((a) =>
      h(
        'li',
        {},
        h('button', { type: 'button', onClick: (e) => {
          const button = e.currentTarget;
          button.disabled = true;
          download(a.url, a.name).catch((err) => replace(pageError, errorBox(err))).finally(() => (button.disabled = false));
        } }, `Download ${a.name}`),
        h('span', { class: 'muted' }, a.size !== null ? bytes(a.size) : 'zip, built on request'),
      ),
    );
  }

  async function showResults() {
    const viewerSection = h('section', { class: 'card', 'aria-labelledby': 'viewer-title', id: 'viewer' }, h('h2', { id: 'viewer-title' }, '3D view'));
    const strip = h('section', { class: 'card', 'aria-labelledby': 'photos-title', id: 'photos' }, h('h2', { id: 'photos-title' }, 'Photos and cameras'));
    const tests = h('div');
    const metrics = h('div');
    const loops = h('div');
    replace(results, viewerSection, strip, tests, metrics, loops, downloads());
    try {
      views = await getJSON(`/v1/jobs/${id}/views`);
    } catch (err) {
      replace(strip, errorBox(err));
      views = { cameras: [], test: [], renders: [] };
    }
    if (disposed) return;
    showStrip(strip);
    showTests(tests);
    showViewer(viewerSection);
    showMetrics(metrics);
    showLoops(loops);
  }

  function selectCamera(view, buttons) {
    state.camera = view.name;
    setUrl();
    for (const b of buttons) b.setAttribute('aria-pressed', String(b.dataset.camera === view.name));
    if (viewer) viewer.goTo(view);
  }

  let stripButtons = [];
  function showStrip(section) {
    const cams = views.cameras;
    if (!cams.length) {
      section.append(h('p', { class: 'muted' }, 'This job published no cameras.'));
      return;
    }
    stripButtons = cams.map((v) =>
      h(
        'button',
        { type: 'button', class: `thumb thumb-${v.kind}`, 'data-camera': v.name, 'aria-pressed': String(v.name === state.camera), title: `Look through ${v.name}`, onClick: () => selectCamera(v, stripButtons) },
        images.img(v.image_url, `${v.kind === 'generated' ? 'Generated view' : 'Photo'} ${v.name}`),
        h('span', { class: 'thumb-label' }, v.kind === 'generated' ? `generated \u00b7 ${v.name}` : v.name),
      ),
    );
    const trained = cams.filter((v) => v.kind === 'train').length;
    section.append(
      h('p', { class: 'muted' }, `${trained} training photos and ${cams.length - trained} generated views. Press one to look through its camera.`),
      h('div', { class: 'strip', role: 'group', 'aria-label': 'Cameras' }, stripButtons),
    );
  }

  function showTests(section) {
    if (!views.test.length) return;
    replace(
      section,
      h(
        'section',
        { class: 'card', 'aria-labelledby': 'tests-title', id: 'test-views' },
        h('h2', { id: 'tests-title' }, 'Test views'),
        h('p', { class: 'muted' }, 'Held-out photos beside the reconstruction rendered from their cameras.'),
        h(
          'div',
          { class: 'pairs' },
          views.test.map((t) =>
            h(
              'figure',
              { class: 'pair' },
              h('div', { class: 'pair-images' }, images.img(t.photo_url, `Photo ${t.name}`), images.img(t.render_url, `Render ${t.name}`)),
              h('figcaption', {}, `${t.name}: photo | render`),
            ),
          ),
        ),
      ),
    );
  }

  async function showViewer(section) {
    const meshUrl = artifactUrl(job, MESH);
    const splatsUrl = artifactUrl(job, SPLATS);
    if (!meshUrl && !splatsUrl) {
      section.append(h('p', { class: 'muted' }, 'This job has no mesh or splats to show.'));
      return;
    }
    const stage = h('div', { class: 'viewer-stage', id: 'viewer-stage' });
    const note = h('div', { class: 'viewer-note', 'aria-live': 'polite' }, 'Loading the viewer\u2026');
    const layerButtons = [
      meshUrl ? h('button', { type: 'button', 'data-layer': 'mesh', onClick: () => setLayer('mesh') }, 'Mesh') : null,
      splatsUrl ? h('button', { type: 'button', 'data-layer': 'splats', onClick: () => setLayer('splats') }, 'Splats') : null,
    ].filter(Boolean);
    const wire = h('input', { type: 'checkbox', id: 'wireframe' });
    const cams = h('input', { type: 'checkbox', id: 'show-cameras', checked: true });
    const toolbar = h(
      'div',
      { class: 'toolbar', role: 'toolbar', 'aria-label': 'Viewer' },
      h('span', { class: 'segmented', role: 'group', 'aria-label': 'Layer' }, layerButtons),
      h('label', { for: 'wireframe' }, wire, ' Wireframe'),
      h('label', { for: 'show-cameras' }, cams, ' Cameras'),
      h('button', { type: 'button', id: 'fit-view', onClick: () => viewer && viewer.fit() }, 'Fit to view'),
      h('span', { class: 'legend' }, h('span', { class: 'swatch train' }), 'training', h('span', { class: 'swatch generated' }), 'generated', h('span', { class: 'swatch selected' }), 'selected'),
    );
    section.append(toolbar, stage, note);

    let mod;
    try {
      mod = await import('../viewer/viewer.js');
    } catch (err) {
      replace(note, errorBox({ code: 'viewer_unavailable', message: `the 3D viewer did not load: ${err.message}` }));
      return;
    }
    if (disposed) return;
    try {
      viewer = mod.createViewer(stage);
    } catch (err) {
      replace(note, errorBox({ code: 'webgl_unavailable', message: `this browser cannot draw 3D (WebGL 2): ${err.message}` }));
      return;
    }
    viewer.setViews(views.cameras);
    wire.addEventListener('change', () => viewer.setWireframe(wire.checked));
    cams.addEventListener('change', () => viewer.setCamerasVisible(cams.checked));

    const loaded = { mesh: false, splats: false };
    async function ensure(layer) {
      if (loaded[layer]) return;
      const url = layer === 'mesh' ? meshUrl : splatsUrl;
      const name = layer === 'mesh' ? MESH : SPLATS;
      note.textContent = `Loading ${name}\u2026`;
      const buffer = await getBytes(url);
      if (disposed) return;
      if (layer === 'mesh') await viewer.loadMesh(buffer);
      else await viewer.loadSplats(buffer);
      loaded[layer] = true;
    }
    async function setLayer(layer) {
      if (layer === 'mesh' && !meshUrl) layer = 'splats';
      if (layer === 'splats' && !splatsUrl) layer = 'mesh';
      state.layer = layer;
      setUrl();
      for (const b of layerButtons) b.setAttribute('aria-pressed', String(b.dataset.layer === layer));
      try {
        await ensure(layer);
        viewer.setLayer(layer);
        stage.dataset.layer = layer;
        stage.dataset.ready = 'true';
        note.textContent = layer === 'mesh' ? 'Mesh: drag to orbit, scroll or pinch to zoom.' : 'Splats: drag to orbit, scroll or pinch to zoom.';
      } catch (err) {
        replace(note, errorBox(err));
      }
    }
    await setLayer(state.layer);
    if (disposed) return;
    const chosen = views.cameras.find((v) => v.name === state.camera);
    if (chosen) viewer.goTo(chosen);
    else viewer.initialPose();
  }

  async function showMetrics(section) {
    const url = artifactUrl(job, 'metrics.json');
    if (!url) return;
    let metrics;
    try {
      metrics = await getJSON(url);
    } catch (err) {
      replace(section, errorBox(err));
      return;
    }
    const groups = metricRows(metrics);
    replace(
      section,
      h(
        'section',
        { class: 'card', 'aria-labelledby': 'metrics-title', id: 'metrics' },
        h('h2', { id: 'metrics-title' }, 'Metrics'),
        groups.map((g) =>
          h(
            'table',
            { class: 'figures' },
            h('caption', {}, g.title),
            h('tbody', {}, g.rows.map(([k, v]) => h('tr', {}, h('th', { scope: 'row' }, k.replaceAll('_', ' ')), h('td', {}, number(v))))),
          ),
        ),
        metrics.absent && metrics.absent.length ? h('p', { class: 'muted' }, `Not computed: ${metrics.absent.join(', ')}.`) : null,
      ),
    );
  }

  async function showLoops(section) {
    let loops;
    try {
      loops = await getJSON(`/v1/jobs/${id}/loops`);
    } catch (err) {
      replace(section, errorBox(err));
      return;
    }
    if (!loops.data.length) return;
    const kinds = [
      ['render', 'render'],
      ['mask', 'unseen mask'],
      ['completed', 'inpainted'],
      ['image', 'trained on'],
    ];
    replace(
      section,
      h(
        'section',
        { class: 'card', 'aria-labelledby': 'loops-title', id: 'loops' },
        h('h2', { id: 'loops-title' }, 'Generative loops'),
        loops.data.map((loop) =>
          h(
            'details',
            { class: 'loop', open: loop.loop === 1 },
            h('summary', {}, `Loop ${loop.loop}`, loop.seconds !== null ? ` \u00b7 ${seconds(loop.seconds)}` : '', ` \u00b7 ${loop.views.length} generated views`),
            h('table', { class: 'figures' }, h('tbody', {}, summaryRows(loop.summary).map(([k, v]) => h('tr', {}, h('th', { scope: 'row' }, k), h('td', {}, v))))),
            loop.views.map((v) =>
              h(
                'figure',
                { class: 'loop-view' },
                h('div', { class: 'loop-pictures' }, kinds.map(([kind, label]) => (v.pictures[kind] ? h('div', {}, images.img(v.pictures[kind], `${v.name} ${label}`), h('span', {}, label)) : null))),
                h('figcaption', {}, v.name),
              ),
            ),
          ),
        ),
      ),
    );
  }

  // Start -----------------------------------------------------------------------------------

  getJSON(`/v1/jobs/${id}`).then(
    (fresh) => {
      if (disposed) return;
      job = fresh;
      document.title = `Job ${id.slice(0, 8)} \u00b7 G4Splat`;
      showJob();
      startLive();
    },
    (err) => {
      if (disposed) return;
      replace(root, h('p', {}, h('a', { href: '#/' }, '\u2190 All jobs')), errorBox(err));
    },
  );

  return {
    dispose() {
      disposed = true;
      if (live) live.stop();
      if (viewer) viewer.dispose();
      images.dispose();
    },
  };
}
