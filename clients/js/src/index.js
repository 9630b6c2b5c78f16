// The shapeshift service's client (api/openapi.yaml): an ES module for browsers and
// Node ≥ 20, no build step. Frames and blends are async iterators that yield as the
// bytes arrive; every failure is one ShapeshiftError (or the caller's own AbortError).
// Types: index.d.ts, over schema.d.ts (generated from the contract).

const FRAME_HEADER = 12;
const LITTLE_ENDIAN = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;

/// A failed request: the service's JSON error `code` and `message`, the HTTP status
/// (0 when no answer came: `network`, `timeout`; or a session or job that failed:
/// `session_failed`, `job_failed`) and the request id the server's log has.
export class ShapeshiftError extends Error {
  constructor(status, code, message, requestId = null) {
    super(message);
    this.name = 'ShapeshiftError';
    this.status = status;
    this.code = code;
    this.requestId = requestId;
  }
}

export class Client {
  /// `baseUrl`: the service (in a page, `document.baseURI` works behind a path prefix).
  /// Options: `token`, `timeoutMs` (default 30 s: the answer's head, and for whole
  /// bodies the body too; a stream's reads each get it afresh), `onUnauthorized`
  /// (resolves to a new token after a 401; the request is sent once more), `fetch`.
  constructor(baseUrl, options = {}) {
    const base = String(baseUrl);
    this.baseUrl = new URL(base.endsWith('/') ? base : `${base}/`);
    this.token = options.token ?? null;
    this.timeoutMs = options.timeoutMs ?? 30000;
    this.onUnauthorized = options.onUnauthorized ?? null;
    this.fetch = options.fetch ?? globalThis.fetch.bind(globalThis);
    /// Requests whose answer is still being read, and requests sent.
    this.inflight = 0;
    this.sent = 0;
  }

  // ---- sessions ----

  async sessions(call) {
    return (await this.json('v1/sessions', call)).sessions;
  }

  session(id, call) {
    return this.json(`v1/sessions/${id}`, call);
  }

  async deleteSession(id, call) {
    await this.send(`v1/sessions/${id}`, { ...call, method: 'DELETE' }, drain);
  }

  /// Uploads poses (one session): `File`/`Blob`s, `Uint8Array`s, `{name, data}`, or
  /// file paths in Node. A `.bin` name is a glTF's external buffer. `options` are the
  /// session options (reference, method, levels, anim_times, …). With `call.wait` the
  /// answer is the session once ready (`call.onProgress(session)` at each poll).
  async upload(inputs, options = {}, call = {}) {
    const form = await formOf(inputs, options);
    const created = await this.json('v1/sessions', { timeoutMs: 300000, ...call, method: 'POST', body: form });
    return call.wait ? this.waitReady(created.id, call) : created;
  }

  /// Polls a session until it is ready; a failed extraction is `session_failed`.
  async waitReady(id, call = {}) {
    const s = await this.poll(() => this.session(id, call), (s) => s.status === 'ready' || s.status === 'failed', call);
    if (s.status === 'failed') throw new ShapeshiftError(0, 'session_failed', `session ${id} failed: ${s.error}`);
    return s;
  }

  mesh(id, call) {
    return this.json(`v1/sessions/${id}/mesh`, { timeoutMs: 120000, ...call });
  }

  components(id, call) {
    return this.json(`v1/sessions/${id}/components`, call);
  }

  componentsGlb(id, call) {
    return this.bytes(`v1/sessions/${id}/components?format=glb`, call);
  }

  // ---- frames ----

  /// In-betweens of two poses, `{index, delta, positions}` each as it arrives (format
  /// f32, the default, or ndjson). Leaving the loop, or `query.signal`, closes the
  /// request (the server stops solving).
  frames(id, query) {
    const { signal, timeoutMs, ...q } = query;
    const format = q.format ?? 'f32';
    return this.stream(`v1/sessions/${id}/frames?${framesQuery({ ...q, format })}`, format, { signal, timeoutMs });
  }

  /// A keyframe animation through the poses `keys`, `count` frames a segment (both
  /// ends included), as it streams: each segment's frames as they arrive, a key shared
  /// by two segments once; `index` runs over the whole animation, `segment` says which.
  async *keyframes(id, query) {
    const { keys, count, ...q } = query;
    let index = 0;
    for (let i = 0; i + 1 < keys.length; i++) {
      for await (const f of this.frames(id, { ...q, from: keys[i], to: keys[i + 1], count })) {
        if (i > 0 && f.index === 0) continue;
        yield { ...f, index: index++, segment: i };
      }
    }
  }

  /// The frames as one body (any format; `glb`: one glb per frame, back to back).
  framesBytes(id, query) {
    const { signal, timeoutMs, ...q } = query;
    return this.bytes(`v1/sessions/${id}/frames?${framesQuery(q)}`, { signal, timeoutMs });
  }

  /// Blends of the poses: one weight vector or a list (δ is 0), as `frames`.
  blend(id, body) {
    const { signal, timeoutMs, ...b } = body;
    const format = b.format ?? 'f32';
    return this.stream(`v1/sessions/${id}/blend`, format, { ...jsonPost({ ...b, format }), signal, timeoutMs });
  }

  blendBytes(id, body) {
    const { signal, timeoutMs, ...b } = body;
    return this.bytes(`v1/sessions/${id}/blend`, { ...jsonPost(b), signal, timeoutMs });
  }

  /// A keyframe animation glb.
  animation(id, body) {
    const { signal, timeoutMs, ...b } = body;
    return this.bytes(`v1/sessions/${id}/animation`, { ...jsonPost(b), signal, timeoutMs: timeoutMs ?? 300000 });
  }

  /// The pose configuration as a skinned glb rig over `keys`.
  rig(id, query) {
    const { signal, timeoutMs, keys, ...q } = query;
    const params = new URLSearchParams({ keys: keys.join(','), ...stringValues(q) });
    return this.bytes(`v1/sessions/${id}/rig?${params}`, { signal, timeoutMs: timeoutMs ?? 300000 });
  }

  // ---- jobs ----

  /// Submits a job: `{session | inputs, requests, callback}`; or, with `poses` (as
  /// `upload` takes) and session `options`, a job that brings its poses.
  async submitJob(job, call = {}) {
    const { poses, options, ...rest } = job;
    if (poses === undefined) return this.json('v1/jobs', { ...call, ...jsonPost(rest) });
    const form = await formOf(poses, options ?? {});
    form.append('job', JSON.stringify(rest));
    return this.json('v1/jobs', { timeoutMs: 300000, ...call, method: 'POST', body: form });
  }

  job(id, call) {
    return this.json(`v1/jobs/${id}`, call);
  }

  async jobs(call) {
    return (await this.json('v1/jobs', call)).jobs;
  }

  async deleteJob(id, call) {
    await this.send(`v1/jobs/${id}`, { ...call, method: 'DELETE' }, drain);
  }

  /// Polls a job until it is done; a failed job is `job_failed`.
  async waitJob(id, call = {}) {
    const j = await this.poll(() => this.job(id, call), (j) => j.status === 'done' || j.status === 'failed', call);
    if (j.status === 'failed') throw new ShapeshiftError(0, 'job_failed', `job ${id} failed: ${j.error}`);
    return j;
  }

  /// The result tar's entries `{name, size, data}` as they arrive (each entry whole,
  /// the tar never held).
  async *jobResult(id, call = {}) {
    const r = await this.send(`v1/jobs/${id}/result`, { timeoutMs: 300000, ...call, stream: true });
    try {
      yield* tarEntries(r.body, r.touch);
    } catch (e) {
      throw brokenOff(e, call.signal, `job ${id}: the result`);
    } finally {
      r.abort();
      r.done();
    }
  }

  // ---- requests ----

  json(path, call) {
    return this.send(path, call, (r) => r.json());
  }

  async bytes(path, call) {
    return new Uint8Array(await this.send(path, call, (r) => r.arrayBuffer()));
  }

  /// A request; `read(response)` consumes the body within the time limit. With
  /// `call.stream` the response is returned unread (its `touch()` re-arms the limit,
  /// its `done()` ends the request).
  async send(path, call = {}, read = null) {
    const { method = 'GET', body, headers = {}, signal, timeoutMs = this.timeoutMs, stream = false } = call;
    const url = new URL(path, this.baseUrl);
    for (let attempt = 0; ; attempt++) {
      const limit = new AbortController();
      let timer = setTimeout(() => limit.abort(), timeoutMs);
      const touch = () => {
        clearTimeout(timer);
        timer = setTimeout(() => limit.abort(), timeoutMs);
      };
      const all = signal ? AbortSignal.any([signal, limit.signal]) : limit.signal;
      const h = { ...headers };
      if (this.token) h.Authorization = `Bearer ${this.token}`;
      this.inflight++;
      this.sent++;
      let open = false;
      const done = () => {
        clearTimeout(timer);
        this.inflight--;
      };
      try {
        const r = await this.fetch(url, { method, body, headers: h, signal: all });
        if (r.status === 401 && attempt === 0 && this.onUnauthorized) {
          await r.body?.cancel();
          this.token = await this.onUnauthorized();
          continue;
        }
        if (!r.ok) throw await errorOf(r);
        if (stream) {
          open = true;
          return Object.assign(r, { touch, done, abort: () => limit.abort() });
        }
        return read ? await read(r) : r;
      } catch (e) {
        if (e instanceof ShapeshiftError) throw e;
        if (signal?.aborted) throw signal.reason ?? e;
        if (limit.signal.aborted) {
          throw new ShapeshiftError(0, 'timeout', `${url}: the server did not answer within ${timeoutMs / 1000} s`);
        }
        throw new ShapeshiftError(0, 'network', `${url}: the server could not be reached (${e.cause?.code ?? e.message})`);
      } finally {
        if (!open) done();
      }
    }
  }

  async *stream(path, format, call) {
    const r = await this.send(path, { ...call, stream: true });
    const expected = Number(r.headers.get('x-vertex-count'));
    try {
      const frames = format === 'ndjson' ? ndjsonFrames(r.body, r.touch) : f32Frames(r.body, r.touch);
      for await (const f of frames) {
        if (Number.isFinite(expected) && expected > 0 && f.positions.length !== 3 * expected) {
          throw new ShapeshiftError(r.status, 'bad_stream', `${path}: frame ${f.index} has ${f.positions.length / 3} vertices, not ${expected}`);
        }
        yield f;
      }
    } catch (e) {
      throw brokenOff(e, call.signal, `${path}: the stream`);
    } finally {
      r.abort(); // a loop left early closes the request; after the end, a no-op
      r.done();
    }
  }

  async poll(get, finished, call) {
    const { onProgress, intervalMs = 250, waitMs = 3600000 } = call;
    const until = Date.now() + waitMs;
    for (let wait = Math.min(intervalMs, 100); ; wait = Math.min(wait * 2, intervalMs * 4)) {
      const v = await get();
      onProgress?.(v);
      if (finished(v)) return v;
      if (Date.now() > until) throw new ShapeshiftError(0, 'timeout', `still ${v.status} after ${waitMs / 1000} s`);
      await sleep(wait, call.signal);
    }
  }
}

/// Whether `header` (X-Shapeshift-Signature) signs `body` with `secret`: HMAC-SHA256,
/// compared in constant time (WebCrypto's verify).
export async function verifyCallback(body, header, secret) {
  const m = /^sha256=([0-9a-f]{64})$/.exec(String(header ?? '').trim());
  if (!m) return false;
  const sig = new Uint8Array(m[1].match(/../g).map((b) => parseInt(b, 16)));
  const enc = new TextEncoder();
  const key = await crypto.subtle.importKey('raw', enc.encode(secret), { name: 'HMAC', hash: 'SHA-256' }, false, ['verify']);
  const data = typeof body === 'string' ? enc.encode(body) : body;
  return crypto.subtle.verify('HMAC', key, sig, data);
}

/// The frames of one whole f32 body.
export function parseFrames(bytes) {
  const queue = new ByteQueue();
  queue.push(bytes instanceof Uint8Array ? bytes : new Uint8Array(bytes));
  const out = [];
  for (let f; (f = nextF32(queue)); ) out.push(f);
  if (queue.length) throw new ShapeshiftError(0, 'bad_stream', 'the frames end inside a frame');
  return out;
}

// ---- bodies ----

async function* chunksOf(body, touch) {
  const reader = body.getReader();
  try {
    for (;;) {
      const { done, value } = await reader.read();
      if (done) return;
      touch?.();
      yield value;
    }
  } finally {
    reader.releaseLock();
  }
}

async function* f32Frames(body, touch) {
  const queue = new ByteQueue();
  for await (const chunk of chunksOf(body, touch)) {
    queue.push(chunk);
    for (let f; (f = nextF32(queue)); ) yield f;
  }
  if (queue.length) throw new ShapeshiftError(0, 'bad_stream', 'the frame stream ended inside a frame');
}

function nextF32(queue) {
  if (queue.length < FRAME_HEADER) return null;
  const head = new DataView(queue.peek(FRAME_HEADER).buffer);
  const count = head.getUint32(8, true);
  const size = FRAME_HEADER + count * 12;
  if (queue.length < size) return null;
  const bytes = queue.take(size);
  const positions = new Float32Array(bytes.buffer, FRAME_HEADER, count * 3);
  if (!LITTLE_ENDIAN) {
    const v = new DataView(bytes.buffer);
    for (let k = 0; k < positions.length; k++) positions[k] = v.getFloat32(FRAME_HEADER + 4 * k, true);
  }
  return { index: head.getUint32(0, true), delta: head.getFloat32(4, true), positions };
}

async function* ndjsonFrames(body, touch) {
  const decoder = new TextDecoder();
  let text = '';
  const frame = (line) => {
    const f = JSON.parse(line);
    return { index: f.index, delta: f.delta, positions: Float32Array.from(f.positions) };
  };
  for await (const chunk of chunksOf(body, touch)) {
    text += decoder.decode(chunk, { stream: true });
    let nl;
    while ((nl = text.indexOf('\n')) >= 0) {
      const line = text.slice(0, nl);
      text = text.slice(nl + 1);
      if (line.trim()) yield frame(line);
    }
  }
  text += decoder.decode();
  if (text.trim()) yield frame(text);
}

/// ustar entries (regular files; pax and GNU long names included).
async function* tarEntries(body, touch) {
  const queue = new ByteQueue();
  const chunks = chunksOf(body, touch);
  const need = async (n) => {
    while (queue.length < n) {
      const { done, value } = await chunks.next();
      if (done) throw new ShapeshiftError(0, 'bad_stream', 'the result tar ends inside an entry');
      queue.push(value);
    }
  };
  let longName = null;
  for (;;) {
    await need(512);
    const header = queue.take(512);
    if (header.every((b) => b === 0)) return;
    const text = (from, len) => new TextDecoder().decode(header.subarray(from, from + len)).replace(/\0.*$/s, '');
    const size = parseInt(text(124, 12).trim() || '0', 8);
    const type = String.fromCharCode(header[156] || 48);
    await need(size + ((512 - (size % 512)) % 512));
    const data = queue.take(size);
    queue.take((512 - (size % 512)) % 512);
    const prefix = text(345, 155);
    const name = longName ?? (prefix ? `${prefix}/${text(0, 100)}` : text(0, 100));
    longName = null;
    if (type === 'x') longName = /(?:^|\n)\d+ path=([^\n]*)\n/.exec(new TextDecoder().decode(data))?.[1] ?? null;
    else if (type === 'L') longName = new TextDecoder().decode(data).replace(/\0.*$/s, '');
    else if (type === '0' || type === '\0') yield { name, size, data };
  }
}

/// Bytes as they arrive, taken off the front without joining every chunk.
class ByteQueue {
  constructor() {
    this.chunks = [];
    this.head = 0;
    this.length = 0;
  }

  push(chunk) {
    if (chunk.length) {
      this.chunks.push(chunk);
      this.length += chunk.length;
    }
  }

  peek(n) {
    return this.copy(n, false);
  }

  take(n) {
    return this.copy(n, true);
  }

  copy(n, consume) {
    const out = new Uint8Array(n);
    let at = 0;
    let c = 0;
    let head = this.head;
    while (at < n) {
      const chunk = this.chunks[c];
      const k = Math.min(n - at, chunk.length - head);
      out.set(chunk.subarray(head, head + k), at);
      at += k;
      head += k;
      if (head === chunk.length) {
        c++;
        head = 0;
      }
    }
    if (consume) {
      this.chunks.splice(0, c);
      this.head = head;
      this.length -= n;
    }
    return out;
  }
}

// ---- helpers ----

/// What a body that stopped while read becomes: the caller's own abort as it is, our
/// time limit `timeout`, anything else `network`.
function brokenOff(e, signal, what) {
  if (e instanceof ShapeshiftError) return e;
  if (signal?.aborted) return signal.reason ?? e;
  return new ShapeshiftError(0, e.name === 'AbortError' ? 'timeout' : 'network', `${what} broke off (${e.message})`);
}

/// The multipart form of pose files (a `.bin` is a glTF's buffer) and session options.
async function formOf(inputs, options) {
  const form = new FormData();
  let i = 0;
  for (const input of Array.isArray(inputs) ? inputs : [inputs]) {
    const { name, blob } = await fileOf(input, i++);
    form.append(/\.bin$/i.test(name) ? 'buffer' : 'pose', blob, name);
  }
  for (const [k, v] of Object.entries(options)) if (v !== undefined) form.append(k, String(v));
  return form;
}

async function fileOf(input, i) {
  if (typeof input === 'string') {
    const [{ readFile }, { basename }] = await Promise.all([import('node:fs/promises'), import('node:path')]);
    let data;
    try {
      data = await readFile(input);
    } catch (e) {
      throw new ShapeshiftError(0, 'bad_input', `${input}: cannot read (${e.code ?? e.message})`);
    }
    return { name: basename(input), blob: new Blob([data]) };
  }
  if (typeof Blob !== 'undefined' && input instanceof Blob) return { name: input.name ?? `pose-${i}${await sniff(input)}`, blob: input };
  const { name, data } = input instanceof Uint8Array || input instanceof ArrayBuffer ? { name: null, data: input } : input;
  const bytes = data instanceof Uint8Array ? data : new Uint8Array(data);
  return { name: name ?? `pose-${i}${isGlb(bytes) ? '.glb' : '.obj'}`, blob: new Blob([bytes]) };
}

async function sniff(blob) {
  return isGlb(new Uint8Array(await blob.slice(0, 4).arrayBuffer())) ? '.glb' : '.obj';
}

function isGlb(b) {
  return b.length >= 4 && b[0] === 0x67 && b[1] === 0x6c && b[2] === 0x54 && b[3] === 0x46;
}

function framesQuery(q) {
  const { deltas, ...rest } = q;
  const params = new URLSearchParams(stringValues(rest));
  if (deltas !== undefined) params.set('deltas', Array.isArray(deltas) ? deltas.join(',') : String(deltas));
  return params;
}

function stringValues(o) {
  return Object.fromEntries(Object.entries(o).filter(([, v]) => v !== undefined).map(([k, v]) => [k, String(v)]));
}

function jsonPost(value) {
  return { method: 'POST', body: JSON.stringify(value), headers: { 'Content-Type': 'application/json' } };
}

async function drain(r) {
  await r.arrayBuffer();
}

function sleep(ms, signal) {
  return new Promise((resolve, reject) => {
    if (signal?.aborted) return reject(signal.reason);
    const t = setTimeout(resolve, ms);
    signal?.addEventListener('abort', () => {
      clearTimeout(t);
      reject(signal.reason);
    }, { once: true });
  });
}

async function errorOf(r) {
  const requestId = r.headers.get('x-request-id');
  let code = 'http';
  let message = r.statusText || `HTTP ${r.status}`;
  try {
    const body = await r.json();
    if (body?.error) ({ code, message } = body.error);
  } catch {
    // Not the JSON error shape (a proxy in between): keep the status text.
  }
  return new ShapeshiftError(r.status, code, message, requestId);
}
