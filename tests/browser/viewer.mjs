// Drives the web viewer in Debian's Chromium (playwright-core) against a running
// server, as a person would, and checks what the page shows against the API.
//
//   node viewer.mjs --url http://127.0.0.1:PORT --cat DIR/cat-poses --out DIR [--rig RIG.glb] [--bench]
//
// Prints one JSON object per check; exits non-zero with the reason when one fails.
// --bench adds the slider benchmark (input → frame drawn over 100 moves, then a fast
// drag) and prints its figures.

import { chromium } from 'playwright-core';
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';

const args = Object.fromEntries(
  process.argv.slice(2).reduce((acc, a, i, all) => {
    if (a.startsWith('--')) acc.push([a.slice(2), all[i + 1] && !all[i + 1].startsWith('--') ? all[i + 1] : true]);
    return acc;
  }, []),
);
const base = args.url.replace(/\/$/, '');
const out = args.out;
mkdirSync(out, { recursive: true });

function report(check, detail = {}) {
  console.log(JSON.stringify({ check, ...detail }));
}

function fail(message) {
  console.error(`FAILED: ${message}`);
  process.exit(1);
}

function expect(ok, message) {
  if (!ok) fail(message);
}

async function apiFrame(path, init) {
  const r = await fetch(`${base}/${path}`, init);
  expect(r.ok, `${path}: ${r.status} ${await r.clone().text()}`);
  const b = await r.arrayBuffer();
  const count = new DataView(b).getUint32(8, true);
  return new Float32Array(b.slice(12, 12 + count * 12));
}

function maxDiff(a, b) {
  expect(a.length === b.length, `lengths differ: ${a.length} vs ${b.length}`);
  let m = 0;
  for (let i = 0; i < a.length; i++) if (!Number.isNaN(a[i])) m = Math.max(m, Math.abs(a[i] - b[i]));
  return m;
}

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--enable-unsafe-swiftshader', '--disable-gpu', '--disable-background-networking', '--disable-component-update', '--disable-sync'],
});
const timer = setTimeout(() => fail('the browser test ran over 5 minutes'), 300000);
try {
  const page = await browser.newPage({ viewport: { width: +(process.env.VW || 1280), height: +(process.env.VH || 800) } });
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  // The broken upload's 422 is logged by Chromium as a failed resource: expected.
  let expected422 = false;
  page.on('console', (m) => {
    if (m.type() !== 'error') return;
    if (expected422 && /status of 422/.test(m.text())) return;
    pageErrors.push(m.text());
  });
  page.on('crash', () => fail('the page crashed'));
  await page.goto(`${base}/`);
  const hook = (expr, arg) => page.evaluate(expr, arg);

  // A first visit opens the demo session.
  const { sessions } = await (await fetch(`${base}/v1/sessions`)).json();
  expect(sessions.length === 1, `expected the demo session only, got ${sessions.length}`);
  await page.waitForFunction((id) => window.__shapeshift?.session === id && window.__shapeshift.drawn(0), sessions[0].id, { timeout: 60000 });
  report('the demo session opens on the first visit', { session: sessions[0].id });

  // Upload three cat poses through the file picker; wait for ready.
  const cat = ['cat-reference.obj', 'cat-01.obj', 'cat-02.obj'].map((f) => join(args.cat, f));
  await page.setInputFiles('#files', cat);
  // The poses keep the order given (not sorted by name: cat-reference.obj stays pose 0),
  // the reference is marked, and ★ moves it (then back).
  const chosen = () => page.$$eval('#chosen li span', (spans) => spans.map((s) => s.textContent));
  const given = ['pose 0: cat-reference.obj (reference)', 'pose 1: cat-01.obj', 'pose 2: cat-02.obj'];
  expect(JSON.stringify(await chosen()) === JSON.stringify(given), `the chosen poses read ${JSON.stringify(await chosen())}`);
  await page.click('#chosen li:nth-child(2) button[title="Make this the reference pose"]');
  expect((await chosen())[1].endsWith('(reference)') && (await page.inputValue('#opt-reference')) === '1', 'the reference did not move to pose 1');
  await page.click('#chosen li:nth-child(1) button[title="Make this the reference pose"]');
  expect(JSON.stringify(await chosen()) === JSON.stringify(given), 'the reference did not move back');
  report('the poses keep the order given, the reference marked and movable', { chosen: given });
  await page.click('#upload');
  await page.waitForFunction((demo) => {
    const h = window.__shapeshift;
    return (h.session && h.session !== demo && h.drawn(0)) || h.error();
  }, sessions[0].id, { timeout: 120000 });
  const error = await hook(() => window.__shapeshift.error());
  expect(!error, `the upload failed: ${error}`);
  const id = await hook(() => window.__shapeshift.session);
  const uploaded = await (await fetch(`${base}/v1/sessions/${id}/mesh`)).json();
  expect(uploaded.reference === 0 && /cat-reference/.test(uploaded.poses[0]), `the session's poses are ${uploaded.poses}, reference ${uploaded.reference}`);
  report('three cat poses uploaded and extracted', { session: id, poses: uploaded.poses, reference: uploaded.reference });

  // The canvas shows the mesh.
  const coverage = await hook(() => window.__shapeshift.coverage());
  expect(coverage > 0.5, `the centre of the canvas is ${(100 * coverage).toFixed(0)} % mesh`);
  report('the canvas shows the mesh', { centre_coverage: coverage });

  // Parts are named by where they sit in the hierarchy and sorted (roots, then each
  // part's children in order); sessions by their inputs and a short id.
  const labels = await page.$$eval('#parts-tree span[data-part]', (spans) => spans.map((x) => x.textContent));
  const badLabel = labels.find((l) => !/^part \d+ · (root|child of \d+) · \d+ triangles$/.test(l));
  expect(labels.length > 1 && !badLabel, `a part is labelled "${badLabel}"`);
  const sorted = await page.$$eval('#parts-tree, #parts-tree ul', (lists) =>
    lists.every((ul) => {
      const parts = [...ul.children].map((li) => Number(li.querySelector(':scope > span').dataset.part));
      return parts.every((p, i) => i === 0 || parts[i - 1] < p);
    }));
  expect(sorted, 'the parts tree is not in order');
  const names = await page.$$eval('#sessions li .name', (spans) => spans.map((x) => x.textContent));
  expect(names.every((n, i) => / · [0-9a-f]{6}$/.test(n)) && new Set(names).size === names.length, `sessions are named ${names}`);
  report('parts named by the hierarchy and sorted; sessions by inputs and short id', { first_parts: labels.slice(0, 3), sessions: names });

  // δ = 0.5 by the slider: the vertex buffer holds the API's frame.
  const setDelta = (d) =>
    page.evaluate((d) => {
      const s = document.getElementById('delta');
      s.value = d;
      s.dispatchEvent(new Event('input', { bubbles: true }));
    }, d);
  const waitDrawn = (pred, arg) => page.waitForFunction(pred, arg, { timeout: 30000 });
  await setDelta('0.5');
  await waitDrawn(() => window.__shapeshift.drawn(0)?.delta === 0.5 && window.__shapeshift.drawn(0)?.method === 'mms');
  const mms = Float32Array.from(await hook(() => window.__shapeshift.positions(0)));
  const mmsApi = await apiFrame(`v1/sessions/${id}/frames?from=0&to=1&deltas=0.5&format=f32`);
  const dMms = maxDiff(mms, mmsApi);
  expect(dMms <= 1e-6, `the page's δ = 0.5 differs from the API's by ${dMms}`);
  report('δ = 0.5: the vertex buffer equals the API frame', { max_abs_diff: dMms });
  await page.waitForTimeout(300);
  await page.screenshot({ path: join(out, 'viewer-parts-mms-0.5.png') });

  // Linear: the positions change, to the API's linear frame.
  await page.selectOption('#method', 'linear');
  await waitDrawn(() => window.__shapeshift.drawn(0)?.method === 'linear');
  const linear = Float32Array.from(await hook(() => window.__shapeshift.positions(0)));
  const linearApi = await apiFrame(`v1/sessions/${id}/frames?from=0&to=1&deltas=0.5&method=linear&format=f32`);
  const dLin = maxDiff(linear, linearApi);
  const moved = maxDiff(linear, mms);
  expect(dLin <= 1e-6, `the page's linear frame differs from the API's by ${dLin}`);
  expect(moved > 1e-3, `switching to linear moved no vertex (${moved})`);
  report('linear: the positions change to the API linear frame', { max_abs_diff: dLin, moved_from_mms: moved });

  // Compare: shapeshift beside linear, with the edge measure.
  await page.selectOption('#method', 'mms');
  await page.check('#compare');
  await waitDrawn(() => window.__shapeshift.drawn(0)?.method === 'mms' && window.__shapeshift.drawn(1)?.method === 'linear');
  await page.waitForFunction(() => (document.getElementById('edge-stats').textContent.match(/%/g) || []).length === 2);
  const stats = await page.textContent('#edge-stats');
  await page.waitForTimeout(300);
  await page.screenshot({ path: join(out, 'viewer-compare-mms-linear-0.5.png') });
  report('compare view: shapeshift beside linear', { edge_stats: stats });
  await page.uncheck('#compare');

  // Refine: the API's refined frame, its edge lengths closer to the ends' than mms's.
  const percent = (text) => Number(text.match(/([0-9.]+) %/)[1]);
  const oneStat = () => (document.getElementById('edge-stats').textContent.match(/%/g) || []).length === 1;
  await page.waitForFunction(oneStat);
  const mmsChange = percent(await page.textContent('#edge-stats'));
  await page.check('#refine');
  await waitDrawn(() => window.__shapeshift.drawn(0)?.refine === 16 && window.__shapeshift.drawn(0)?.delta === 0.5);
  await page.waitForFunction(() => document.getElementById('edge-stats').textContent.includes('refined'));
  const refinedChange = percent(await page.textContent('#edge-stats'));
  const refined = Float32Array.from(await hook(() => window.__shapeshift.positions(0)));
  const refinedApi = await apiFrame(`v1/sessions/${id}/frames?from=0&to=1&deltas=0.5&refine=16&format=f32`);
  const dRef = maxDiff(refined, refinedApi);
  expect(dRef <= 1e-6, `the page's refined frame differs from the API's by ${dRef}`);
  expect(maxDiff(refined, mms) > 1e-4, 'refining moved no vertex');
  expect(refinedChange < mmsChange, `refined edge change ${refinedChange} % is not below mms's ${mmsChange} %`);
  report('refine: the API refined frame, edge lengths kept closer', { max_abs_diff: dRef, mms_pct: mmsChange, refined_pct: refinedChange });
  await page.uncheck('#refine');

  // Blend: equal weights on the three poses.
  await page.click('.tabs button[data-mode=blend]');
  await page.evaluate(() => {
    for (const s of document.querySelectorAll('#blend-sliders input')) {
      s.value = '1';
      s.dispatchEvent(new Event('input', { bubbles: true }));
    }
  });
  await waitDrawn(() => {
    const d = window.__shapeshift.drawn(0);
    return d?.kind === 'blend' && d.weights.every((w) => w === 1);
  });
  const blend = Float32Array.from(await hook(() => window.__shapeshift.positions(0)));
  const blendApi = await apiFrame(`v1/sessions/${id}/blend`, {
    method: 'POST',
    headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ weights: [1, 1, 1], format: 'f32' }),
  });
  const dBlend = maxDiff(blend, blendApi);
  expect(dBlend <= 1e-6, `the page's blend differs from the API's by ${dBlend}`);
  report('blend: the vertex buffer equals the API blend', { max_abs_diff: dBlend });
  await page.screenshot({ path: join(out, 'viewer-blend.png') });

  // Keyframes 0,1,2,0: frames stream in and play.
  await page.click('.tabs button[data-mode=keys]');
  await page.fill('#keys', '0,1,2,0');
  await page.fill('#keys-frames', '12');
  const seq0 = await hook(() => window.__shapeshift.drawn(0).seq);
  await page.click('#keys-play');
  await page.waitForFunction((s) => window.__shapeshift.drawn(0)?.kind === 'keys' && window.__shapeshift.drawn(0).seq >= s + 30, seq0, { timeout: 30000 });
  report('keyframes 0,1,2,0 stream and play', { frames_drawn: (await hook(() => window.__shapeshift.drawn(0).seq)) - seq0 });

  // The timeline: it loops (37 frames, more than 45 shown), a drag pauses on the frame
  // (the API's in-between: frame 18 is pose 1 → 2 at 6/12), the counter says which, and
  // without loop it plays once at the chosen speed.
  await page.waitForFunction((s) => window.__shapeshift.drawn(0).seq >= s + 45, seq0, { timeout: 30000 });
  const setRange = (sel, v) => page.evaluate(([sel, v]) => {
    const el = document.querySelector(sel);
    el.value = v;
    el.dispatchEvent(new Event('input', { bubbles: true }));
  }, [sel, v]);
  await setRange('#timeline', '18');
  await page.waitForFunction(() => window.__shapeshift.drawn(0)?.frame === 18, null, { timeout: 10000 });
  const at18 = Float32Array.from(await hook(() => window.__shapeshift.positions(0)));
  const api18 = await apiFrame(`v1/sessions/${id}/frames?from=1&to=2&deltas=0.5&format=f32`);
  const counter = await page.textContent('#frame-no');
  expect(maxDiff(at18, api18) <= 1e-6 && counter === 'frame 18 / 36' && (await page.textContent('#keys-play')) === 'Play keys', `timeline at 18: ${counter}, off by ${maxDiff(at18, api18)}`);
  await page.uncheck('#loop');
  const playOnce = async (speed) => {
    await page.selectOption('#speed', speed);
    await setRange('#timeline', '0');
    const t0 = Date.now();
    await page.click('#keys-play');
    await page.waitForFunction(() => window.__shapeshift.drawn(0)?.frame === 36 && document.getElementById('keys-play').textContent === 'Play keys', null, { timeout: 20000 });
    return (Date.now() - t0) / 1000;
  };
  const once1 = await playOnce('1');
  const once4 = await playOnce('4');
  expect(once1 > 1.3 && once4 < 0.6 * once1, `36 frames played in ${once1} s at 1× and ${once4} s at 4×`);
  await page.check('#loop');
  await page.selectOption('#speed', '1');
  report('the timeline loops, scrubs, counts and plays at speed', { frame_18_diff: maxDiff(at18, api18), counter, once_1x_s: once1, once_4x_s: once4 });

  // Wireframe on and off.
  await page.check('#wireframe');
  const wire = await hook(() => window.__shapeshift.wireframe());
  await page.screenshot({ path: join(out, 'viewer-wireframe.png') });
  await page.uncheck('#wireframe');
  expect(wire === true && (await hook(() => window.__shapeshift.wireframe())) === false, 'the wireframe toggle does nothing');
  report('wireframe toggles', {});

  // The rig of the same keys downloads as a skinned glb.
  const [rig] = await Promise.all([page.waitForEvent('download', { timeout: 60000 }), page.click('#dl-rig')]);
  const rigBytes = readFileSync(await rig.path());
  const rigJson = JSON.parse(rigBytes.subarray(20, 20 + rigBytes.readUInt32LE(12)).toString());
  expect(rigBytes.subarray(0, 4).toString() === 'glTF' && rigJson.skins?.[0]?.joints?.length > 0, 'the rig download is not a skinned glb');
  report('the rig of the keys downloads', { file: rig.suggestedFilename(), bytes: rigBytes.length, joints: rigJson.skins[0].joints.length });
  await page.click('.tabs button[data-mode=scrub]');

  // Keyboard only, upload → scrub → download: the file input is in the tab order, Enter
  // on the drop zone opens the chooser, Tab reaches Upload, Enter on a session in the list
  // opens it, arrows move between the tabs, δ steps 0.01 (arrows) and 0.1 (PageUp), and
  // Enter on a download button downloads.
  const focused = (sel) => page.evaluate((s) => !!document.activeElement?.matches(s), sel);
  const focusOn = async (sel) => {
    for (let i = 0; i < 120 && !(await focused(sel)); i++) await page.keyboard.press('Tab');
    expect(await focused(sel), `Tab never reached ${sel}`);
  };
  await page.evaluate(() => document.activeElement?.blur());
  await focusOn('#files');
  await page.evaluate(() => document.activeElement?.blur());
  await focusOn('#drop');
  // Chromium now and then drops a chooser opened by a key (seen in two CI runs, three
  // tries running): up to 4 tries, Enter and Space in turn. What the page does is asked
  // of it too: a key on the drop zone must click the file input. Where it did and
  // Chromium still showed no chooser, the files go in through the input itself.
  await page.evaluate(() => {
    const files = document.getElementById('files');
    const click = files.click.bind(files);
    window.__chooserAsked = 0;
    files.click = () => {
      window.__chooserAsked++;
      click();
    };
  });
  let chooser = null;
  for (let attempt = 0; attempt < 4 && !chooser; attempt++) {
    await page.focus('#drop');
    [chooser] = await Promise.all([
      page.waitForEvent('filechooser', { timeout: 6000 }).catch(() => null),
      page.keyboard.press(attempt % 2 ? 'Space' : 'Enter'),
    ]);
  }
  const asked = await page.evaluate(() => window.__chooserAsked);
  expect(asked > 0, 'Enter on the drop zone did not open the file chooser (the file input was never clicked)');
  if (chooser) await chooser.setFiles(cat);
  else await page.setInputFiles('#files', cat);
  report('a key on the drop zone opens the chooser', { chooser_shown: !!chooser, clicks: asked });
  await focusOn('#upload');
  await page.keyboard.press('Enter');
  await page.waitForFunction((old) => {
    const h = window.__shapeshift;
    return (h.session && h.session !== old && h.drawn(0)) || h.error();
  }, id, { timeout: 120000 });
  const typed = await hook(() => window.__shapeshift.session);
  expect(!(await hook(() => window.__shapeshift.error())), 'the keyboard upload failed');
  await focusOn(`#sessions li[data-id="${id}"]`);
  await page.keyboard.press('Enter');
  await page.waitForFunction((want) => window.__shapeshift.session === want && window.__shapeshift.drawn(0), id, { timeout: 60000 });
  await focusOn('.tabs button[aria-selected=true]');
  await page.keyboard.press('ArrowRight');
  const arrowed = await hook(() => window.__shapeshift.mode);
  await page.keyboard.press('ArrowLeft');
  expect(arrowed === 'blend' && (await hook(() => window.__shapeshift.mode)) === 'scrub', `arrows moved the tabs to ${arrowed}`);
  await setDelta('0.5');
  await focusOn('#delta');
  await page.keyboard.press('ArrowRight');
  await page.keyboard.press('PageUp');
  await page.waitForFunction(() => window.__shapeshift.drawn(0)?.delta === 0.61, null, { timeout: 30000 });
  await focusOn('#dl-frame');
  const [byKey] = await Promise.all([page.waitForEvent('download', { timeout: 60000 }), page.keyboard.press('Enter')]);
  expect(readFileSync(await byKey.path()).subarray(0, 4).toString() === 'glTF', 'the keyboard download is not a glb');
  report('keyboard only: upload, open a session, tabs, δ steps, download', { session: typed, delta: 0.61, file: byKey.suggestedFilename() });

  // The hash keeps the view: session, mode, pair, δ, method, refine; a reload restores it.
  await page.selectOption('#method', 'linear');
  await page.waitForFunction(() => window.__shapeshift.drawn(0)?.method === 'linear' && window.__shapeshift.drawn(0)?.delta === 0.61, null, { timeout: 30000 });
  await page.waitForFunction(() => /method=linear/.test(location.hash), null, { timeout: 5000 });
  const hash = new URLSearchParams((await page.evaluate(() => location.hash)).slice(1));
  const kept = { session: id, mode: 'scrub', from: '0', to: '1', delta: '0.61', method: 'linear', refine: '0' };
  for (const [k, v] of Object.entries(kept)) expect(hash.get(k) === v, `the hash has ${k}=${hash.get(k)}, not ${v}`);
  await page.reload();
  await page.waitForFunction((want) => {
    const h = window.__shapeshift;
    return h?.session === want && h.drawn(0)?.delta === 0.61 && h.drawn(0)?.method === 'linear';
  }, id, { timeout: 60000 });
  report('the URL hash keeps and restores the view', Object.fromEntries(hash));

  // The shown frame as OBJ: the uploaded vertices (as the view has them) and triangles.
  const [objFile] = await Promise.all([page.waitForEvent('download', { timeout: 60000 }), page.click('#dl-obj')]);
  const objText = readFileSync(await objFile.path(), 'utf8');
  const objV = Float32Array.from(objText.split('\n').filter((l) => l.startsWith('v ')).flatMap((l) => l.slice(2).split(' ').map(Number)));
  const objF = objText.split('\n').filter((l) => l.startsWith('f ')).length;
  const shownNow = Float32Array.from(await hook(() => window.__shapeshift.positions(0)));
  const objMesh = await (await fetch(`${base}/v1/sessions/${id}/mesh`)).json();
  expect(objF === objMesh.triangles.length && maxDiff(objV, shownNow) === 0, `the OBJ has ${objV.length / 3} vertices and ${objF} faces`);
  report('the shown frame downloads as OBJ', { file: objFile.suggestedFilename(), vertices: objV.length / 3, faces: objF });

  // The view turns by dragging and comes back with R (and the Reset button); the hint says how.
  const home = await hook(() => window.__shapeshift.camera());
  const box = await page.locator('#canvas').boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width / 2 + 120, box.y + box.height / 2 + 40, { steps: 8 });
  await page.mouse.up();
  const turned = await hook(() => window.__shapeshift.camera());
  await page.focus('#canvas');
  await page.keyboard.press('r');
  const back = await hook(() => window.__shapeshift.camera());
  const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
  expect(dist(home, turned) > 1e-3 && dist(home, back) < 1e-9, `the camera moved ${dist(home, turned)} and came back to ${dist(home, back)}`);
  expect(/Drag to turn/.test(await page.textContent('#view-hint')), 'no hint on how to move the view');
  report('the view turns by dragging and R resets it', { moved: dist(home, turned) });

  // Play in scrub mode honours the speed: δ after ~0.3 s of play at 1× and at 4×.
  const playFor = (speed) =>
    page.evaluate(async (speed) => {
      document.getElementById('speed').value = speed;
      const d = document.getElementById('delta');
      d.value = '0';
      d.dispatchEvent(new Event('input', { bubbles: true }));
      const play = document.getElementById('play');
      const t0 = performance.now();
      play.click();
      await new Promise((r) => setTimeout(r, 300)); // at 4×, δ bounces back only after 0.5 s
      const rate = Number(d.value) / ((performance.now() - t0) / 1000); // δ a second
      play.click();
      return rate;
    }, speed);
  const r1 = await playFor('1'); // 0.5 a second (0 → 1 → 0 in 4 s)
  const r4 = await playFor('4'); // 2 a second
  await page.selectOption('#speed', '1');
  expect(r1 > 0.05 && r1 < 0.6 && r4 > 2.5 * r1, `Play moved δ ${r1.toFixed(2)} a second at 1× and ${r4.toFixed(2)} at 4×`);
  report('Play in scrub mode honours the speed', { delta_per_s_1x: r1, delta_per_s_4x: r4 });
  await page.selectOption('#method', 'mms');

  // A broken file: the page says what is wrong.
  expected422 = true;
  await page.setInputFiles('#files', { name: 'broken.obj', mimeType: 'text/plain', buffer: Buffer.from('v 0 0 0\nv 1 0 0\nf 1 2 7\n') });
  await page.click('#upload');
  await page.waitForFunction(() => window.__shapeshift.error(), null, { timeout: 30000 });
  const shown = await hook(() => window.__shapeshift.error());
  expect(/broken\.obj/.test(shown), `the error shown does not name the file: ${shown}`);
  const told = await page.textContent('#status');
  expect(!/Uploading/.test(told), `the status still says "${told}" after the refusal`);
  const marked = await page.$$eval('#chosen li.refused span', (s) => s.map((x) => x.textContent));
  expect(marked.length === 1 && /broken\.obj/.test(marked[0]), `the refused file is not marked: ${marked}`);
  report('a broken upload shows its error, the status and the file say so', { message: shown, status: told, marked: marked[0] });
  await page.screenshot({ path: join(out, 'viewer-error.png') });
  await page.click('#error-close');

  if (args.bench) await bench(page, id);

  // The layout at 800×600, 1280×800 and 1920×1080, comparing: the header is one line,
  // panel, view and side column lie inside the window without overlapping, each half's
  // model is inside its half, and from 1280 wide the measures, parts and downloads are in
  // sight without scrolling.
  await page.click('.tabs button[data-mode=scrub]');
  await page.check('#compare');
  const layouts = [];
  for (const [w, h] of [[800, 600], [1280, 800], [1920, 1080]]) {
    await page.setViewportSize({ width: w, height: h });
    await page.waitForTimeout(400);
    const seqNow = await hook(() => window.__shapeshift.drawn(1)?.seq ?? 0);
    await setDelta(w === 800 ? '0.3' : w === 1280 ? '0.6' : '0.9');
    await page.waitForFunction((s) => (window.__shapeshift.drawn(1)?.seq ?? 0) > s, seqNow, { timeout: 30000 });
    const layout = await page.evaluate(() => {
      const box = (sel) => {
        const el = document.querySelector(sel);
        if (!el || el.closest('[hidden]') || !el.offsetParent) return null;
        const r = el.getBoundingClientRect();
        return { left: r.left, top: r.top, right: r.right, bottom: r.bottom, height: r.height };
      };
      return {
        header: box('header'),
        panel: box('#panel'),
        viewport: box('#viewport'),
        side: document.getElementById('side').parentElement.id === 'panel' ? null : box('#side'),
        stats: box('#edge-stats'),
        downloads: box('.downloads'),
        fits: window.__shapeshift.fits(),
        width: innerWidth,
        height: innerHeight,
      };
    });
    const inside = (b) => b.left >= -0.5 && b.top >= -0.5 && b.right <= layout.width + 0.5 && b.bottom <= layout.height + 0.5;
    const apart = (a, b) => a.right <= b.left + 0.5 || b.right <= a.left + 0.5 || a.bottom <= b.top + 0.5 || b.bottom <= a.top + 0.5;
    const boxes = [layout.panel, layout.viewport, layout.side].filter(Boolean);
    expect(layout.header.height < 48, `${w}×${h}: the header is ${layout.header.height} px high (wrapped)`);
    expect(boxes.every(inside), `${w}×${h}: a column is cut: ${JSON.stringify(boxes)}`);
    expect(boxes.every((a, i) => boxes.every((b, j) => i === j || apart(a, b))), `${w}×${h}: columns overlap`);
    expect(layout.fits.length === 2 && layout.fits.every(Boolean), `${w}×${h}: a model is cut at its view's edge: ${layout.fits}`);
    if (w >= 1280) {
      expect(layout.side && inside(layout.stats) && inside(layout.downloads), `${w}×${h}: the measures or downloads are out of sight`);
    }
    await page.screenshot({ path: join(out, `viewer-${w}x${h}.png`) });
    layouts.push(`${w}x${h}`);
  }
  await page.uncheck('#compare');
  report('the layout holds at three window sizes (screenshots)', { sizes: layouts });

  // A skinned glb: its clip listed with its span, the sample times the service's rule
  // gives (one a second over 0–2 s: 0, 1, 2) shown before upload, and the session has
  // those poses.
  if (args.rig) {
    await page.click('.tabs button[data-mode=scrub]');
    while ((await page.$$('#chosen li')).length) await page.click('#chosen li button[title="Leave out"]');
    await page.setInputFiles('#files', args.rig);
    await page.waitForFunction(() => !document.getElementById('anim-times-row').hidden, null, { timeout: 10000 });
    const clip = await page.$eval('#anim-clip', (s) => s.options[s.selectedIndex].textContent);
    const times = await page.inputValue('#anim-times');
    const preview = await page.textContent('#anim-preview');
    expect(/0\.00–2\.00 s/.test(clip) && times === '0,1,2' && /^3 poses/.test(preview), `clip "${clip}", times "${times}", preview "${preview}"`);
    await page.click('#upload');
    await page.waitForFunction((old) => {
      const h = window.__shapeshift;
      return (h.session && h.session !== old && h.drawn(0)) || h.error();
    }, id, { timeout: 120000 });
    const rigSession = await hook(() => window.__shapeshift.session);
    const rigMesh = await (await fetch(`${base}/v1/sessions/${rigSession}/mesh`)).json();
    expect(JSON.stringify(rigMesh.poses) === JSON.stringify(['rig.glb@t=0', 'rig.glb@t=1', 'rig.glb@t=2']), `the skinned session's poses: ${rigMesh.poses}`);
    report('a skinned glb: its clip, the sample times shown, the poses sampled', { clip, times, poses: rigMesh.poses });
  }

  // A textured asset (the demo's: UVs, a PNG texture, the poses as morph targets): with
  // part colours off the view shows it as it looks, its textures on, and back.
  if (args.textured) {
    while ((await page.$$('#chosen li')).length) await page.click('#chosen li button[title="Leave out"]');
    const before = await hook(() => window.__shapeshift.session);
    await page.setInputFiles('#files', args.textured);
    await page.click('#upload');
    await page.waitForFunction((old) => {
      const h = window.__shapeshift;
      return (h.session && h.session !== old && h.drawn(0)) || h.error();
    }, before, { timeout: 120000 });
    expect(!(await hook(() => window.__shapeshift.error())), 'the textured upload failed');
    await setDelta('0.5');
    await page.uncheck('#colours');
    await page.waitForFunction(() => window.__shapeshift.assetTextures() > 0, null, { timeout: 30000 });
    await page.waitForTimeout(300);
    const textures = await hook(() => window.__shapeshift.assetTextures());
    const shown = await hook(() => window.__shapeshift.coverage());
    await page.screenshot({ path: join(out, 'viewer-asset.png') });
    await page.check('#colours');
    expect(shown > 0.2 && (await hook(() => window.__shapeshift.assetTextures())) === null, `the asset covered ${shown} of the centre; after colours on: ${await hook(() => window.__shapeshift.assetTextures())}`);
    report('with part colours off, the asset as it looks (textures)', { textured_materials: textures, centre_coverage: shown });
  }

  expect(pageErrors.length === 0, `the page logged errors: ${pageErrors.join('; ')}`);
  const inflight = await hook(() => window.__shapeshift.inflight);
  expect(inflight === 0, `${inflight} requests still running at the end`);
  report('done');
} finally {
  clearTimeout(timer);
  await browser.close();
}

/// 100 slider moves one after the other, each waiting for its frame: the times and
/// their order statistics.
async function timedMoves(page) {
  const timed = await page.evaluate(async () => {
    const h = window.__shapeshift;
    const s = document.getElementById('delta');
    const times = [];
    const renders0 = h.renders - h.settles;
    for (let i = 0; i < 100; i++) {
      const d = ((i * 37) % 100) / 100 + 0.005;
      const text = d.toFixed(3);
      const seq = h.drawn(0)?.seq ?? 0;
      s.value = text;
      s.dispatchEvent(new Event('input', { bubbles: true }));
      const t0 = h.input().at;
      await new Promise((resolve) => {
        const check = () => {
          const dr = h.drawn(0);
          if (dr && dr.seq > seq && dr.delta === Number(text)) resolve();
          else requestAnimationFrame(check);
        };
        check();
      });
      const dr = h.drawn(0);
      times.push({ total: dr.at - t0, fetch: dr.fetchMs, draw: dr.drawMs });
    }
    return { times, renders: h.renders - h.settles - renders0 };
  });
  // One render per move: a render of the old frame while the new one is on its way
  // holds the software renderer busy when it arrives. (A move whose frame takes over
  // 200 ms also gets the full-resolution render of a still view; those are not counted.)
  expect(timed.renders <= 102, `100 slider moves rendered ${timed.renders} times`);
  const moves = timed.times;
  const medianOf = (k) => moves.map((m) => m[k]).sort((a, b) => a - b)[49];
  const sorted = moves.map((m) => m.total).sort((a, b) => a - b);
  return { timed, moves, medianOf, sorted, median: sorted[49], p95: sorted[94] };
}

/// Slider input → frame drawn: 100 moves one after the other (each waits for its
/// frame), then a drag of 100 moves 8 ms apart that does not wait; then the 100
/// moves again with Refine on.
async function bench(page, id) {
  await page.click('.tabs button[data-mode=scrub]');
  await page.selectOption('#method', 'mms');
  const { timed, moves, medianOf, sorted, median, p95 } = await timedMoves(page);
  const drag = await page.evaluate(async () => {
    const h = window.__shapeshift;
    const s = document.getElementById('delta');
    const sent0 = h.sent;
    let maxInflight = 0;
    for (let i = 0; i <= 100; i++) {
      s.value = (i / 100).toFixed(3);
      s.dispatchEvent(new Event('input', { bubbles: true }));
      maxInflight = Math.max(maxInflight, h.inflight);
      await new Promise((r) => setTimeout(r, 8));
    }
    const stop = performance.now();
    // A range input keeps "1.000" as "1".
    while (h.inflight > 0 || h.drawn(0).delta !== 1) await new Promise((r) => requestAnimationFrame(r));
    return { requests: h.sent - sent0, maxInflight, settle_ms: performance.now() - stop };
  });
  report('benchmark: slider input to frame drawn (cat, 3 poses, mms)', {
    moves: 100,
    renders: timed.renders,
    median_ms: median,
    p95_ms: p95,
    max_ms: sorted[99],
    median_fetch_ms: medianOf('fetch'),
    median_draw_ms: medianOf('draw'),
    drag_inputs: 101,
    drag_requests: drag.requests,
    drag_max_inflight: drag.maxInflight,
    drag_settle_ms: drag.settle_ms,
  });
  expect(drag.maxInflight <= 2, `a drag piled up ${drag.maxInflight} requests`);
  // The same moves refined: the first move into each grid cell builds its nodes.
  await page.check('#refine');
  const refined = await timedMoves(page);
  await page.uncheck('#refine');
  await page.waitForFunction(() => window.__shapeshift.drawn(0)?.refine === 0 && window.__shapeshift.inflight === 0);
  report('benchmark: slider input to frame drawn, Refine on (16 iterations)', {
    moves: 100,
    renders: refined.timed.renders,
    median_ms: refined.median,
    p95_ms: refined.p95,
    max_ms: refined.sorted[99],
    median_fetch_ms: refined.medianOf('fetch'),
  });
  const summary = { session: id, moves, median, p95, drag, refined: { moves: refined.moves, median: refined.median, p95: refined.p95 } };
  writeFileSync(join(out, 'viewer-bench.json'), JSON.stringify(summary, null, 1));
}
