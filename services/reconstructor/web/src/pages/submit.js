// The submit form: drop photos, a zip or a video; options with the server's defaults; the
// upload's progress; the API's refusal in its own words.

import { getJSON, submitJob } from '../api.js';
import { h, errorBox, replace } from '../dom.js';
import { bytes, percent } from '../format.js';

const ACCEPT = 'image/jpeg,image/png,.jpg,.jpeg,.png,.zip,application/zip,video/*,.mp4,.mov,.mkv,.avi';

function select(name, label, values, defaultValue, defaultNote) {
  const id = `opt-${name}`;
  return h(
    'div',
    { class: 'field' },
    h('label', { for: id }, label),
    h(
      'select',
      { id, name },
      h('option', { value: '' }, `${defaultValue} (server default${defaultNote ? `, ${defaultNote}` : ''})`),
      values.filter((v) => v !== defaultValue).map((v) => h('option', { value: v }, v)),
    ),
  );
}

export function submitForm(onCreated) {
  let files = [];
  let upload = null;
  const status = h('div', { class: 'submit-status', 'aria-live': 'polite' });
  const fileList = h('ul', { class: 'file-list', 'aria-label': 'Chosen files' });
  const input = h('input', { type: 'file', id: 'files', name: 'files', multiple: true, accept: ACCEPT, class: 'visually-hidden' });
  const options = h('div', { class: 'options' }, h('p', { class: 'muted' }, 'Loading the server\u2019s options\u2026'));
  const submit = h('button', { type: 'submit', id: 'submit-job', class: 'primary', disabled: true }, 'Reconstruct');
  const drop = h(
    'label',
    { for: 'files', class: 'dropzone', id: 'dropzone' },
    h('strong', {}, 'Drop photos, a zip or a video here'),
    h('span', {}, 'or press to choose files (JPEG/PNG photos, one scene zip, or one video)'),
  );

  function showFiles() {
    replace(
      fileList,
      files.map((f, i) =>
        h(
          'li',
          {},
          h('span', { class: 'file-name' }, f.name),
          h('span', { class: 'muted' }, bytes(f.size)),
          h('button', { type: 'button', class: 'link', 'aria-label': `Remove ${f.name}`, onClick: () => {
            files.splice(i, 1);
            showFiles();
          } }, 'remove'),
        ),
      ),
    );
    submit.disabled = files.length === 0 || upload !== null;
  }

  function addFiles(list) {
    files = files.concat(Array.from(list));
    replace(status);
    showFiles();
  }

  input.addEventListener('change', () => {
    addFiles(input.files);
    input.value = '';
  });
  for (const type of ['dragenter', 'dragover']) {
    drop.addEventListener(type, (e) => {
      e.preventDefault();
      drop.classList.add('over');
    });
  }
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    drop.classList.remove('over');
    addFiles(e.dataTransfer.files);
  });

  const form = h(
    'form',
    { class: 'card submit', 'aria-labelledby': 'submit-title', novalidate: true },
    h('h2', { id: 'submit-title' }, 'New reconstruction'),
    input,
    drop,
    fileList,
    options,
    h('div', { class: 'row' }, submit),
    status,
  );

  getJSON('/v1/options').then(
    (o) => {
      replace(
        options,
        select('method', 'Method', o.methods, o.default_method),
        select('preset', 'Preset', o.presets, o.default_preset),
        h(
          'div',
          { class: 'field' },
          h('label', { for: 'opt-views' }, 'Training views'),
          h('input', { id: 'opt-views', name: 'views', type: 'number', min: 1, max: o.max_views, placeholder: 'all (server default)', inputmode: 'numeric' }),
        ),
        select('inpainter', 'Inpainter', o.inpainters, o.default_inpainter),
        h(
          'div',
          { class: 'field' },
          h('label', { for: 'opt-seed' }, 'Seed'),
          h('input', { id: 'opt-seed', name: 'seed', type: 'number', min: 0, max: o.max_seed, value: String(o.default_seed), inputmode: 'numeric' }),
        ),
        h('p', { class: 'muted limits' }, `Up to ${o.limits.max_files} files, ${bytes(o.limits.max_file_bytes)} each, ${bytes(o.limits.max_total_bytes)} in all.`),
      );
    },
    (err) => replace(options, errorBox(err)),
  );

  form.addEventListener('submit', (e) => {
    e.preventDefault();
    if (!files.length || upload) return;
    const body = new FormData();
    for (const el of form.querySelectorAll('.options select, .options input')) {
      if (el.value !== '') body.append(el.name, el.value);
    }
    for (const f of files) body.append('files', f, f.name);
    const bar = h('progress', { max: 1, value: 0, id: 'upload-progress', 'aria-label': 'Upload progress' });
    const label = h('span', {}, 'Uploading\u2026');
    const stop = h('button', { type: 'button', onClick: () => upload && upload.abort() }, 'Stop');
    replace(status, h('div', { class: 'upload' }, bar, label, stop));
    upload = submitJob(body, (sent, total) => {
      if (!total) return;
      bar.value = sent / total;
      label.textContent = sent < total ? `Uploading ${bytes(sent)} of ${bytes(total)} (${percent(sent / total)})` : 'Checking the files\u2026';
    });
    submit.disabled = true;
    upload.promise.then(
      (job) => {
        upload = null;
        files = [];
        showFiles();
        replace(status);
        onCreated(job);
      },
      (err) => {
        upload = null;
        showFiles();
        replace(status, errorBox(err));
      },
    );
  });

  return form;
}
