// The client against a real `shapeshift serve` (test/server.js): upload → ready, frames
// byte-equal to the server's own f32, an abandoned stream frees the server's solver,
// blends, animation and rig, a job round trip with its signed callback, and every
// error path as one ShapeshiftError.

import assert from 'node:assert/strict';
import { createServer } from 'node:http';
import { readFileSync } from 'node:fs';
import { after, before, describe, test } from 'node:test';

import { Client, ShapeshiftError, parseFrames, verifyCallback } from '../src/index.js';
import { cpuSeconds, demoPoses, sleep, startServer } from './server.js';

const SECRET = 'callback-secret-for-tests';
let server;
let callbacks; // a receiver for job callbacks
const received = [];
let client;
let poses;
let session;

before(async () => {
  callbacks = createServer((req, res) => {
    const parts = [];
    req.on('data', (d) => parts.push(d));
    req.on('end', () => {
      received.push({ body: Buffer.concat(parts), signature: req.headers['x-shapeshift-signature'] });
      res.writeHead(204).end();
    });
  });
  await new Promise((ok) => callbacks.listen(0, '127.0.0.1', ok));
  // Two long streams at once are over the client budget: one must be released before
  // the next is taken (the abort test).
  server = await startServer(['--callback-secret', SECRET, '--allow-fetch', '127.0.0.1', '--max-client-work', '100']);
  client = new Client(server.base);
  poses = demoPoses();
  const progress = [];
  session = await client.upload(poses, { method: 'mms' }, { wait: true, onProgress: (s) => progress.push(s.status) });
  assert.equal(session.status, 'ready');
  assert.equal(progress.at(-1), 'ready');
});

after(async () => {
  await server?.stop();
  callbacks?.close();
});

/// The server's own bytes for a path, through plain fetch.
async function raw(path, init) {
  const r = await fetch(new URL(path, server.base), init);
  assert.equal(r.status, 200, `${path}: ${r.status}`);
  return new Uint8Array(await r.arrayBuffer());
}

function f32Of(frames) {
  const parts = frames.map((f) => {
    const b = new Uint8Array(12 + f.positions.byteLength);
    const v = new DataView(b.buffer);
    v.setUint32(0, f.index, true);
    v.setFloat32(4, f.delta, true);
    v.setUint32(8, f.positions.length / 3, true);
    b.set(new Uint8Array(f.positions.buffer, f.positions.byteOffset, f.positions.byteLength), 12);
    return b;
  });
  return Buffer.concat(parts);
}

async function collect(iterable) {
  const out = [];
  for await (const x of iterable) out.push(x);
  return out;
}

describe('sessions', () => {
  test('an upload of paths is ready with its parts, and listed', async () => {
    assert.equal(session.stats.poses, 3);
    assert.ok(session.stats.components > 1, `${session.stats.components} components`);
    const listed = await client.sessions();
    assert.ok(listed.some((s) => s.id === session.id));
    const mesh = await client.mesh(session.id);
    assert.equal(mesh.poses.length, 3);
    const parts = await client.components(session.id);
    assert.equal(parts.components, session.stats.components);
  });

  test('bytes, named bytes and a Blob upload the same poses', async () => {
    const bytes = poses.map((p) => new Uint8Array(readFileSync(p)));
    const a = await client.upload(bytes, {}, { wait: true });
    const b = await client.upload([new Blob([bytes[0]]), { name: 'second.glb', data: bytes[1] }, bytes[2]], {}, { wait: true });
    assert.deepEqual(a.inputs, ['pose-0.glb', 'pose-1.glb', 'pose-2.glb']);
    assert.deepEqual(b.inputs, ['pose-0.glb', 'second.glb', 'pose-2.glb']);
    assert.equal(a.stats.components, session.stats.components);
    await client.deleteSession(a.id);
    await client.deleteSession(b.id);
    await assert.rejects(client.session(a.id), (e) => e instanceof ShapeshiftError && e.status === 404);
  });
});

describe('frames', () => {
  test('f32 frames equal the server\'s own bytes, as do ndjson frames', async () => {
    const q = { from: 0, to: 2, count: 9, refine: 2 };
    const frames = await collect(client.frames(session.id, q));
    assert.equal(frames.length, 9);
    assert.deepEqual(frames.map((f) => f.index), [0, 1, 2, 3, 4, 5, 6, 7, 8]);
    assert.equal(frames[4].delta, 0.5);
    const own = await raw(`v1/sessions/${session.id}/frames?from=0&to=2&count=9&refine=2&format=f32`);
    assert.deepEqual(f32Of(frames), Buffer.from(own));
    const ndjson = await collect(client.frames(session.id, { ...q, format: 'ndjson' }));
    assert.deepEqual(f32Of(ndjson), Buffer.from(own));
    assert.deepEqual(await client.framesBytes(session.id, { ...q, format: 'f32' }), own);
    assert.deepEqual(f32Of(parseFrames(own)), Buffer.from(own));
  });

  test('deltas as a list, and glb frames back to back', async () => {
    const frames = await collect(client.frames(session.id, { from: 1, to: 2, deltas: [0, 0.25, 1.5] }));
    assert.deepEqual(frames.map((f) => f.delta), [0, 0.25, 1.5]);
    const glbs = await client.framesBytes(session.id, { from: 1, to: 2, deltas: [0, 0.25], format: 'glb' });
    assert.equal(new TextDecoder().decode(glbs.subarray(0, 4)), 'glTF');
    const first = new DataView(glbs.buffer, glbs.byteOffset).getUint32(8, true);
    assert.equal(new TextDecoder().decode(glbs.subarray(first, first + 4)), 'glTF');
  });

  test('frames are yielded as they arrive, before the stream ends', async () => {
    const t0 = performance.now();
    let first = null;
    let n = 0;
    for await (const f of client.frames(session.id, { from: 0, to: 1, count: 3000 })) {
      first ??= performance.now() - t0;
      n += f.index >= 0;
    }
    const total = performance.now() - t0;
    assert.equal(n, 3000);
    assert.ok(first < total / 4, `first frame after ${first.toFixed(0)} ms of ${total.toFixed(0)} ms`);
  });

  test('a stream stopped by an AbortSignal, or by leaving its loop, frees the server\'s solver', async () => {
    // 9,000 frames of the biped's 8,564 vertices are 77 M vertex-solves (~30 s of one
    // core), booked against the client: the server lets it have 100 M at once, so one
    // such stream runs, and the next is taken only once the one before is released.
    const long = { from: 0, to: 1, count: 9000 };
    /// The long stream, its first frame read: taken within 2 s (else the 429 fails).
    async function taken(signal) {
      for (const t0 = performance.now(); ; ) {
        const frames = client.frames(session.id, { ...long, signal });
        try {
          assert.equal((await frames.next()).value.index, 0);
          return frames;
        } catch (e) {
          if (!(e instanceof ShapeshiftError && e.status === 429) || performance.now() - t0 > 2000) throw e;
          await sleep(50);
        }
      }
    }
    /// CPU seconds the server uses in the second after a short settling.
    async function idleCpu() {
      await sleep(300);
      const cpu0 = cpuSeconds(server.pid);
      await sleep(1000);
      return cpuSeconds(server.pid) - cpu0;
    }

    const abort = new AbortController();
    const first = await taken(abort.signal);
    await first.next();
    abort.abort();
    await assert.rejects(first.next(), (e) => e.name === 'AbortError');
    assert.equal(client.inflight, 0);
    let cpu = await idleCpu();
    assert.ok(cpu < 0.3, `the server used ${cpu.toFixed(2)} s of CPU in the second after the abort`);

    const second = await taken();
    let seen = 1;
    for await (const f of second) if ((seen = f.index + 1) === 3) break;
    assert.equal(client.inflight, 0);
    cpu = await idleCpu();
    assert.ok(cpu < 0.3, `the server used ${cpu.toFixed(2)} s of CPU in the second after the loop was left`);
    await (await taken()).return();
    assert.equal(client.inflight, 0);
  });

  test('keyframes stream through the keys, each key once', async () => {
    const frames = await collect(client.keyframes(session.id, { keys: [0, 1, 2, 0], count: 5, refine: 1 }));
    assert.deepEqual(frames.map((f) => f.index), [...Array(13).keys()]);
    assert.deepEqual(frames.map((f) => f.segment), [0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2]);
    const pieces = [];
    for (const [i, [from, to]] of [[0, 1], [1, 2], [2, 0]].entries()) {
      const part = await collect(client.frames(session.id, { from, to, count: 5, refine: 1 }));
      pieces.push(...(i ? part.slice(1) : part));
    }
    assert.deepEqual(frames.map((f) => f.positions), pieces.map((f) => f.positions));
    assert.deepEqual(frames.map((f) => f.delta), pieces.map((f) => f.delta));
  });

  test('a blend of one weight vector and of a list', async () => {
    const one = await collect(client.blend(session.id, { weights: [0.2, 0.3, 0.5] }));
    assert.equal(one.length, 1);
    assert.equal(one[0].delta, 0);
    const body = JSON.stringify({ weights: [0.2, 0.3, 0.5], format: 'f32' });
    const own = await raw(`v1/sessions/${session.id}/blend`, { method: 'POST', body, headers: { 'content-type': 'application/json' } });
    assert.deepEqual(f32Of(one), Buffer.from(own));
    const list = await collect(client.blend(session.id, { weights: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], method: 'linear', format: 'ndjson' }));
    assert.deepEqual(list.map((f) => f.index), [0, 1, 2]);
    const pose1 = await collect(client.frames(session.id, { from: 0, to: 1, deltas: [1], method: 'linear' }));
    assert.deepEqual(list[1].positions, pose1[0].positions);
  });

  test('an animation and a rig are glbs', async () => {
    const anim = await client.animation(session.id, { keys: [0, 1, 2, 0], frames: 13 });
    const rig = await client.rig(session.id, { keys: [0, 1, 2], frames: 9 });
    for (const glb of [anim, rig]) {
      assert.equal(new TextDecoder().decode(glb.subarray(0, 4)), 'glTF');
      assert.equal(new DataView(glb.buffer, glb.byteOffset).getUint32(8, true), glb.length);
    }
    const rigJson = JSON.parse(new TextDecoder().decode(rig.subarray(20, 20 + new DataView(rig.buffer, rig.byteOffset).getUint32(12, true))));
    assert.equal(rigJson.skins[0].joints.length, session.stats.components);
  });
});

describe('jobs', () => {
  test('a job round trip: progress, result entries equal to the streamed frames, a signed callback', async () => {
    const callback = `http://127.0.0.1:${callbacks.address().port}/done`;
    const job = await client.submitJob({
      session: session.id,
      callback,
      requests: [
        { type: 'frames', from: 0, to: 2, count: 12 },
        { type: 'animation', keys: [0, 1, 0], frames: 8 },
      ],
    });
    const seen = [];
    const done = await client.waitJob(job.id, { onProgress: (j) => seen.push(j.progress.frames_done) });
    assert.equal(done.status, 'done');
    assert.equal(seen.at(-1), done.progress.frames_total);
    const entries = await collect(client.jobResult(job.id));
    assert.deepEqual(entries.map((e) => e.name), ['manifest.json', '000-frames.f32', '001-animation.glb']);
    const frames = await client.framesBytes(session.id, { from: 0, to: 2, count: 12 });
    assert.deepEqual(entries[1].data, frames);
    assert.equal(entries[1].size, frames.length);
    JSON.parse(new TextDecoder().decode(entries[0].data));

    for (let t = 0; received.length === 0 && t < 100; t++) await sleep(100);
    assert.equal(received.length, 1, 'the callback arrived');
    const { body, signature } = received[0];
    assert.equal(JSON.parse(body).job, job.id);
    assert.equal(await verifyCallback(body, signature, SECRET), true);
    assert.equal(await verifyCallback(body.toString(), signature, SECRET), true);
    assert.equal(await verifyCallback(body, signature, 'another secret'), false);
    const tampered = Buffer.from(body.toString().replace('"done"', '"failed"'));
    assert.equal(await verifyCallback(tampered, signature, SECRET), false);
    assert.equal(await verifyCallback(body, undefined, SECRET), false);
    await client.deleteJob(job.id);
    await assert.rejects(client.job(job.id), (e) => e.status === 404 && e.code === 'not_found');
  });

  test('a job that brings its poses', async () => {
    const job = await client.submitJob({ poses, options: { reference: 1 }, requests: [{ type: 'frames', from: 0, to: 1, count: 3, format: 'ndjson' }] });
    await client.waitJob(job.id);
    const entries = await collect(client.jobResult(job.id));
    assert.equal(entries[1].name, '000-frames.ndjson');
    const lines = new TextDecoder().decode(entries[1].data).trim().split('\n');
    assert.equal(lines.length, 3);
    assert.equal((await client.jobs()).filter((j) => j.id === job.id).length, 1);
  });
});

describe('errors', () => {
  const rejectsWith = (promise, status, code, pattern) =>
    assert.rejects(promise, (e) => {
      assert.ok(e instanceof ShapeshiftError, `not a ShapeshiftError: ${e}`);
      assert.equal(e.status, status, e.message);
      assert.equal(e.code, code, e.message);
      if (pattern) assert.match(e.message, pattern);
      if (status) assert.match(e.requestId, /^[0-9a-f]{32}$/);
      else assert.equal(e.requestId, null);
      return true;
    });
  const unknown = '0123456789abcdef0123456789abcdef';

  test('an unknown session, a bad id, a bad query', async () => {
    await rejectsWith(client.session(unknown), 404, 'not_found');
    await rejectsWith(client.session('nope'), 400, 'bad_id');
    await rejectsWith(client.frames(session.id, { from: 0, to: 9, count: 3 }).next(), 400, 'bad_request', /pose|9/);
    await rejectsWith(client.frames(session.id, { from: 0, to: 1, deltas: [5] }).next(), 400, 'bad_request', /δ|delta/i);
    await rejectsWith(collect(client.blend(session.id, { weights: [1, 0] })), 400, 'bad_request', /weight/);
  });

  test('a broken upload names its file; a missing path is refused before sending', async () => {
    const broken = { name: 'broken.obj', data: new TextEncoder().encode('v 0 0 0\nv 1 0 0\nf 1 2 7\n') };
    await rejectsWith(client.upload([broken]), 422, 'bad_input', /broken\.obj/);
    await rejectsWith(client.upload(['/nonexistent/pose.obj']), 0, 'bad_input', /\/nonexistent\/pose\.obj/);
  });

  test('work over the request budget is 413, and a job past the session\'s poses is refused', async () => {
    await rejectsWith(client.frames(session.id, { from: 0, to: 1, count: 100000, refine: 64, deltas: undefined }).next(), 413, 'too_large', /max-request-work|max-client-work/);
    // A job is checked against its session's pose count when it is submitted: 400, naming the pose.
    await rejectsWith(client.submitJob({ session: session.id, requests: [{ type: 'frames', from: 0, to: 7, count: 2 }] }), 400, 'bad_request', /to = 7/);
  });

  test('a failed extraction is session_failed, and its frames are 409', async () => {
    const failing = await startServer(['--extract-timeout', '1ms']);
    try {
      const c = new Client(failing.base);
      const s = await c.upload(poses);
      await rejectsWith(c.waitReady(s.id), 0, 'session_failed', /extract-timeout/);
      await rejectsWith(c.frames(s.id, { from: 0, to: 1, count: 2 }).next(), 409, 'not_ready');
    } finally {
      await failing.stop();
    }
  });

  test('a timeout and an unreachable server', async () => {
    await rejectsWith(client.rig(session.id, { keys: [0, 1, 2, 1, 0], frames: 60, timeoutMs: 1 }), 0, 'timeout');
    const gone = new Client('http://127.0.0.1:9');
    await rejectsWith(gone.sessions(), 0, 'network', /could not be reached/);
  });

  test('a token: 401 without it, and onUnauthorized supplies it once', async () => {
    const guarded = await startServer(['--token', 'sesame']);
    try {
      await rejectsWith(new Client(guarded.base).sessions(), 401, 'unauthorized');
      let asked = 0;
      const c = new Client(guarded.base, { token: 'wrong', onUnauthorized: async () => (asked++, 'sesame') });
      assert.deepEqual(await c.sessions(), []);
      assert.equal(asked, 1);
      assert.equal(c.token, 'sesame');
      await rejectsWith(new Client(guarded.base, { token: 'wrong', onUnauthorized: async () => 'still wrong' }).sessions(), 401, 'unauthorized');
    } finally {
      await guarded.stop();
    }
  });
});

after(() => {
  // Anything still holding the event loop once the tests are done is a leak.
  setTimeout(() => {
    const handles = process._getActiveHandles().map((h) => h.constructor.name);
    console.error(`still open after the tests: ${handles.join(', ')}`);
  }, 5000).unref();
});
