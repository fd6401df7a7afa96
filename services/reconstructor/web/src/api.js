// The JSON API, as the page calls it: the API key (kept in sessionStorage) on every request,
// and errors carried in the API's own words ({"error": {"code", "message"}}).

const KEY_ITEM = 'g4splat.apiKey';

export function apiKey() {
  return sessionStorage.getItem(KEY_ITEM) || '';
}

export function setApiKey(key) {
  if (key) sessionStorage.setItem(KEY_ITEM, key);
  else sessionStorage.removeItem(KEY_ITEM);
}

export function authHeaders(extra) {
  const key = apiKey();
  return { ...(key ? { Authorization: `Bearer ${key}` } : {}), ...(extra || {}) };
}

export class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

function parseError(status, text, statusText) {
  try {
    const body = JSON.parse(text);
    if (body && body.error && body.error.message) return new ApiError(status, body.error.code, body.error.message);
  } catch (_) {
    // Not the API's JSON: a proxy's page or an empty body.
  }
  return new ApiError(status, `http_${status}`, statusText || `the server answered HTTP ${status}`);
}

const NETWORK = () => new ApiError(0, 'network_error', 'the server did not answer; check that it is running');

async function request(method, path, { signal, headers } = {}) {
  let resp;
  try {
    resp = await fetch(path, { method, headers: authHeaders(headers), signal });
  } catch (err) {
    if (err.name === 'AbortError') throw err;
    throw NETWORK();
  }
  if (!resp.ok) throw parseError(resp.status, await resp.text(), resp.statusText);
  return resp;
}

export async function getJSON(path, options) {
  return (await request('GET', path, options)).json();
}

export async function getBytes(path, options) {
  return (await request('GET', path, options)).arrayBuffer();
}

export async function getBlob(path, options) {
  return (await request('GET', path, options)).blob();
}

export async function post(path, options) {
  const resp = await request('POST', path, options);
  return resp.status === 204 ? null : resp.json();
}

export async function remove(path, options) {
  await request('DELETE', path, options);
}

function newIdempotencyKey() {
  if (crypto.randomUUID) return crypto.randomUUID();
  return Array.from(crypto.getRandomValues(new Uint8Array(16)), (b) => b.toString(16).padStart(2, '0')).join('');
}

/**
 * POST a multipart form to /v1/jobs with upload progress.
 * onProgress(sentBytes, totalBytes) while the body goes out; resolves to the new job.
 * Returns {promise, abort}.
 */
export function submitJob(form, onProgress) {
  const xhr = new XMLHttpRequest();
  const promise = new Promise((resolve, reject) => {
    xhr.open('POST', '/v1/jobs');
    for (const [name, value] of Object.entries(authHeaders({ 'Idempotency-Key': newIdempotencyKey() }))) {
      xhr.setRequestHeader(name, value);
    }
    xhr.upload.addEventListener('progress', (e) => onProgress(e.loaded, e.lengthComputable ? e.total : 0));
    xhr.addEventListener('load', () => {
      if (xhr.status >= 200 && xhr.status < 300) resolve(JSON.parse(xhr.responseText));
      else reject(parseError(xhr.status, xhr.responseText, xhr.statusText));
    });
    xhr.addEventListener('error', () => reject(NETWORK()));
    xhr.addEventListener('abort', () => reject(new ApiError(0, 'aborted', 'the upload was stopped')));
    xhr.send(form);
  });
  return { promise, abort: () => xhr.abort() };
}

/** Save a downloaded blob under `name` (the API needs the key header, so no plain link). */
export async function download(path, name) {
  const blob = await getBlob(path);
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
}
