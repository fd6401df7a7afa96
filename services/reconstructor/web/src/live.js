// Following a job live: its server-sent events read through fetch (so the API key travels as a
// header, which EventSource cannot send), resumed with Last-Event-ID when the stream drops, and
// replaced by polling the job while the stream cannot be opened.

import { authHeaders, getJSON } from './api.js';
import { FINAL } from './format.js';

const RETRY_MS = [500, 1000, 2000, 4000];
const POLL_MS = 2000;
// Failed stream attempts in a row before polling takes over; the stream is tried again
// every STREAM_RETRY_MS meanwhile.
const FAILURES_BEFORE_POLLING = 2;
const STREAM_RETRY_MS = 10000;

/** Split a text/event-stream body into {id, event, data} messages. */
export function parseSse(buffer) {
  const messages = [];
  let rest = buffer;
  let cut;
  while ((cut = rest.search(/\r?\n\r?\n/)) >= 0) {
    const block = rest.slice(0, cut);
    rest = rest.slice(cut + (rest[cut] === '\r' ? 4 : 2));
    const message = { id: null, event: 'message', data: '' };
    let hasData = false;
    for (const line of block.split(/\r?\n/)) {
      if (!line || line.startsWith(':')) continue;
      const colon = line.indexOf(':');
      const field = colon < 0 ? line : line.slice(0, colon);
      const value = colon < 0 ? '' : line.slice(colon + 1).replace(/^ /, '');
      if (field === 'id') message.id = value;
      else if (field === 'event') message.event = value;
      else if (field === 'data') {
        message.data += (hasData ? '\n' : '') + value;
        hasData = true;
      }
    }
    if (hasData) messages.push(message);
  }
  return { messages, rest };
}

/**
 * Follow `jobId` until it is final.
 * handlers: onEvent(type, data) for each event; onJob(job) for each polled record;
 * onMode('live' | 'reconnecting' | 'polling' | 'ended'); onEnd() once the job is final.
 * Returns {stop}.
 */
export function followJob(jobId, handlers) {
  const { onEvent = () => {}, onJob = () => {}, onMode = () => {}, onEnd = () => {} } = handlers;
  let lastId = null;
  let stopped = false;
  let ended = false;
  let failures = 0;
  let controller = null;
  let pollTimer = null;
  let retryTimer = null;

  const end = () => {
    if (ended) return;
    ended = true;
    stop();
    onMode('ended');
    onEnd();
  };

  async function stream() {
    if (stopped) return;
    controller = new AbortController();
    let gotEvent = false;
    try {
      const headers = authHeaders({ Accept: 'text/event-stream', ...(lastId ? { 'Last-Event-ID': lastId } : {}) });
      const resp = await fetch(`/v1/jobs/${jobId}/events`, { headers, signal: controller.signal, cache: 'no-store' });
      if (!resp.ok || !resp.body) throw new Error(`events: HTTP ${resp.status}`);
      onMode('live');
      stopPolling();
      const reader = resp.body.pipeThrough(new TextDecoderStream()).getReader();
      let buffer = '';
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        const parsed = parseSse(buffer + value);
        buffer = parsed.rest;
        for (const m of parsed.messages) {
          if (m.id) lastId = m.id;
          let data;
          try {
            data = JSON.parse(m.data);
          } catch (_) {
            continue;
          }
          gotEvent = true;
          failures = 0;
          onEvent(m.event, data);
          if (m.event === 'status' && FINAL.has(data.status)) {
            end();
            return;
          }
        }
      }
    } catch (err) {
      if (stopped) return;
    }
    if (stopped) return;
    // The stream closed before a final status: the server restarted or the network dropped.
    failures = gotEvent ? 0 : failures + 1;
    if (failures >= FAILURES_BEFORE_POLLING) {
      startPolling();
      retryTimer = setTimeout(stream, STREAM_RETRY_MS);
    } else {
      onMode('reconnecting');
      retryTimer = setTimeout(stream, RETRY_MS[Math.min(failures, RETRY_MS.length - 1)]);
    }
  }

  async function poll() {
    if (stopped) return;
    try {
      const job = await getJSON(`/v1/jobs/${jobId}`);
      onJob(job);
      if (FINAL.has(job.status)) {
        end();
        return;
      }
    } catch (_) {
      // The server is away too; keep trying.
    }
    if (!stopped && pollTimer !== null) pollTimer = setTimeout(poll, POLL_MS);
  }

  function startPolling() {
    onMode('polling');
    if (pollTimer === null) {
      pollTimer = 0;
      poll();
    }
  }

  function stopPolling() {
    if (pollTimer) clearTimeout(pollTimer);
    pollTimer = null;
  }

  function stop() {
    stopped = true;
    stopPolling();
    clearTimeout(retryTimer);
    if (controller) controller.abort();
  }

  stream();
  return { stop };
}
