// The page's shell: the API key field and a router over the URL fragment, so that a reload
// (or a shared link) opens the same page: #/ (jobs), #/?offset=20, #/jobs/<id>?camera=<name>.

import { apiKey, setApiKey } from './api.js';
import { h, replace } from './dom.js';
import { homePage } from './pages/jobs.js';
import { jobPage } from './pages/job.js';

const main = document.getElementById('main');
let page = null;

export function parseRoute(hash) {
  const [path, query] = hash.replace(/^#/, '').split('?');
  const params = new URLSearchParams(query || '');
  const match = /^\/jobs\/([0-9a-f]{32})$/.exec(path || '');
  return match ? { name: 'job', id: match[1], params } : { name: 'home', params };
}

function navigate(path) {
  location.hash = `#${path}`;
}

function show() {
  if (page) page.dispose();
  const route = parseRoute(location.hash);
  document.title = 'G4Splat';
  page = route.name === 'job' ? jobPage(main, route.id, route.params, navigate) : homePage(main, route.params, navigate);
}

function keyField() {
  const input = h('input', { type: 'password', id: 'api-key', autocomplete: 'off', placeholder: 'none (loopback server)', value: apiKey() });
  const form = h(
    'form',
    { class: 'key-form', 'aria-label': 'API key' },
    h('label', { for: 'api-key' }, 'API key'),
    input,
    h('button', { type: 'submit' }, 'Use'),
  );
  form.addEventListener('submit', (e) => {
    e.preventDefault();
    setApiKey(input.value.trim());
    show();
  });
  return form;
}

replace(document.getElementById('key-slot'), keyField());
// The skip link must not change the fragment, which is the router's.
document.querySelector('.skip').addEventListener('click', (e) => {
  e.preventDefault();
  main.focus();
});
window.addEventListener('hashchange', show);
show();
