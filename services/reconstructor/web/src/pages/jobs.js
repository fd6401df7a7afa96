// The home page: the submit form and the caller's jobs, live.

import { getJSON, post, remove } from '../api.js';
import { confirmDialog, errorBox, h, replace } from '../dom.js';
import { FINAL, age, percent } from '../format.js';
import { followJob } from '../live.js';
import { submitForm } from './submit.js';

const PAGE = 20;
// Live streams at most for this many jobs (browsers open ~6 connections per server); the
// list itself is re-read every REFRESH_MS, which covers the rest.
const MAX_STREAMS = 4;
const REFRESH_MS = 10000;

export function statusBadge(status) {
  return h('span', { class: `badge status-${status}` }, status);
}

export function homePage(root, params, navigate) {
  const offset = Math.max(0, parseInt(params.get('offset') || '0', 10) || 0);
  const streams = new Map();
  let jobs = [];
  let count = 0;
  let refreshTimer = null;
  let disposed = false;

  const listBody = h('div', { class: 'job-list', id: 'job-list' }, h('p', { class: 'muted' }, 'Loading jobs\u2026'));
  const listError = h('div');
  const pager = h('nav', { class: 'pager', 'aria-label': 'Job pages' });
  replace(
    root,
    submitForm((job) => navigate(`/jobs/${job.id}`)),
    h('section', { class: 'card', 'aria-labelledby': 'jobs-title' }, h('h2', { id: 'jobs-title' }, 'Jobs'), listError, listBody, pager),
  );

  async function act(job, what) {
    const question =
      what === 'cancel'
        ? `Cancel job ${job.id.slice(0, 8)}? A running job stops at its next check.`
        : `Delete job ${job.id.slice(0, 8)} and all its files? This cannot be undone.`;
    if (!(await confirmDialog(question, what === 'cancel' ? 'Cancel job' : 'Delete job'))) return;
    try {
      if (what === 'cancel') await post(`/v1/jobs/${job.id}/cancel`);
      else await remove(`/v1/jobs/${job.id}`);
      replace(listError);
    } catch (err) {
      replace(listError, errorBox(err));
    }
    load();
  }

  function row(job) {
    const active = !FINAL.has(job.status);
    return h(
      'article',
      { class: 'job-row', 'data-job': job.id, 'data-status': job.status },
      h('a', { href: `#/jobs/${job.id}`, class: 'job-link' }, h('code', {}, job.id.slice(0, 8)), ' ', job.method, ' \u00b7 ', job.preset),
      statusBadge(job.status),
      h('span', { class: 'job-stage' }, job.stage || (job.status === 'queued' ? 'waiting for a worker' : '')),
      h('progress', { max: 1, value: job.progress, 'aria-label': `Progress of job ${job.id.slice(0, 8)}` }),
      h('span', { class: 'job-progress' }, percent(job.progress)),
      h('time', { datetime: job.created_at, title: job.created_at }, age(job.created_at)),
      h(
        'span',
        { class: 'row-actions' },
        active ? h('button', { type: 'button', onClick: () => act(job, 'cancel') }, 'Cancel') : null,
        h('button', { type: 'button', class: 'danger', onClick: () => act(job, 'delete') }, 'Delete'),
      ),
    );
  }

  function show() {
    // Rows are rebuilt on every event: keep the keyboard focus on the same control.
    const focused = document.activeElement;
    const focusedRow = focused && listBody.contains(focused) ? focused.closest('[data-job]') : null;
    const focusKey = focusedRow ? [focusedRow.dataset.job, focused.textContent] : null;
    if (!jobs.length) {
      replace(listBody, h('p', { class: 'muted' }, offset ? 'No jobs on this page.' : 'No jobs yet: submit photos above.'));
    } else {
      replace(listBody, jobs.map(row));
    }
    if (focusKey) {
      const again = listBody.querySelector(`[data-job="${focusKey[0]}"]`);
      const control = again && [...again.querySelectorAll('a, button')].find((el) => el.textContent === focusKey[1]);
      if (control) control.focus();
    }
    replace(
      pager,
      offset > 0 ? h('a', { href: `#/?offset=${Math.max(0, offset - PAGE)}` }, '\u2190 Newer') : null,
      count ? h('span', { class: 'muted' }, `${offset + 1}\u2013${offset + jobs.length} of ${count}`) : null,
      offset + jobs.length < count ? h('a', { href: `#/?offset=${offset + PAGE}` }, 'Older \u2192') : null,
    );
  }

  function follow() {
    const wanted = new Set(jobs.filter((j) => !FINAL.has(j.status)).slice(0, MAX_STREAMS).map((j) => j.id));
    for (const [id, s] of streams) {
      if (!wanted.has(id)) {
        s.stop();
        streams.delete(id);
      }
    }
    for (const id of wanted) {
      if (streams.has(id)) continue;
      streams.set(
        id,
        followJob(id, {
          onEvent(type, data) {
            const job = jobs.find((j) => j.id === id);
            if (!job) return;
            if (data.progress !== null && data.progress !== undefined) job.progress = data.progress;
            if (data.stage) job.stage = data.stage;
            if (data.status) job.status = data.status;
            show();
          },
          onJob(fresh) {
            jobs = jobs.map((j) => (j.id === id ? fresh : j));
            show();
          },
          onEnd() {
            streams.delete(id);
            load();
          },
        }),
      );
    }
  }

  async function load() {
    clearTimeout(refreshTimer);
    try {
      const page = await getJSON(`/v1/jobs?limit=${PAGE}&offset=${offset}`);
      if (disposed) return;
      jobs = page.data;
      count = page.count;
      replace(listError);
      show();
      follow();
    } catch (err) {
      if (disposed) return;
      replace(listError, errorBox(err));
      if (!jobs.length) replace(listBody);
    }
    if (!disposed) refreshTimer = setTimeout(load, REFRESH_MS);
  }

  load();
  return {
    dispose() {
      disposed = true;
      clearTimeout(refreshTimer);
      for (const s of streams.values()) s.stop();
    },
  };
}
