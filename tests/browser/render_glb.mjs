// node render_glb.mjs --out DIR FILE.glb…
//
// Renders each glb in Chromium with three.js's GLTFLoader (the file's own materials and
// textures, a hemisphere and a key light, framed on its bounding box) and prints one JSON
// line per file: the share of pixels that are red-dominant and blue-dominant (the test
// fixture's checker texture) and of non-background pixels; a screenshot goes to DIR.
// Exits 1 when a file does not load or the page reports an error.

import { readFileSync } from 'node:fs';
import { basename, dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = dirname(fileURLToPath(import.meta.url));
const three = join(here, 'node_modules/three');
const args = process.argv.slice(2);
const outAt = args.indexOf('--out');
const out = outAt >= 0 ? args.splice(outAt, 2)[1] : '.';
const files = args;

const page = `<!doctype html><html><body style="margin:0;background:#fff">
<canvas id="c" width="640" height="480"></canvas>
<script type="importmap">{"imports": {"three": "/three/build/three.module.js", "three/addons/": "/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
window.render = async (url) => {
  const renderer = new THREE.WebGLRenderer({ canvas: document.getElementById('c'), preserveDrawingBuffer: true });
  renderer.setSize(640, 480, false);
  const gltf = await new GLTFLoader().loadAsync(url);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xffffff);
  scene.add(gltf.scene);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 2.5));
  const key = new THREE.DirectionalLight(0xffffff, 2.0);
  key.position.set(1, 2, 3);
  scene.add(key);
  const box = new THREE.Box3().setFromObject(gltf.scene);
  const centre = box.getCenter(new THREE.Vector3());
  const radius = box.getSize(new THREE.Vector3()).length() / 2;
  const camera = new THREE.PerspectiveCamera(40, 640 / 480, radius / 100, radius * 100);
  camera.position.copy(centre).add(new THREE.Vector3(0, 0, radius * 2.6));
  camera.lookAt(centre);
  renderer.render(scene, camera);
  const gl = renderer.getContext();
  const px = new Uint8Array(640 * 480 * 4);
  gl.readPixels(0, 0, 640, 480, gl.RGBA, gl.UNSIGNED_BYTE, px);
  let red = 0, blue = 0, drawn = 0;
  for (let i = 0; i < px.length; i += 4) {
    const [r, g, b] = [px[i], px[i + 1], px[i + 2]];
    if (r < 245 || g < 245 || b < 245) drawn++;
    if (r > 1.6 * g && r > 1.6 * b && r > 60) red++;
    if (b > 1.6 * r && b > 1.3 * g && b > 60) blue++;
  }
  const n = 640 * 480;
  return { red: red / n, blue: blue / n, drawn: drawn / n, meshes: gltf.scene.children.length };
};
window.ready = true;
</script></body></html>`;

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--enable-unsafe-swiftshader', '--disable-gpu', '--disable-background-networking', '--disable-component-update', '--disable-sync'],
});
let failed = false;
const timer = setTimeout(() => {
  console.log(JSON.stringify({ error: 'rendering ran over 2 minutes' }));
  process.exit(1);
}, 120000);
try {
  for (const [k, file] of files.entries()) {
    const tab = await browser.newPage({ viewport: { width: 640, height: 480 } });
    const errors = [];
    tab.on('pageerror', (e) => errors.push(String(e)));
    tab.on('console', (m) => m.type() === 'error' && errors.push(m.text()));
    await tab.route('http://render.test/**', (route) => {
      const path = new URL(route.request().url()).pathname;
      if (path === '/') return route.fulfill({ contentType: 'text/html', body: page });
      if (path.startsWith('/three/')) {
        return route.fulfill({ contentType: 'text/javascript', body: readFileSync(join(three, path.slice('/three/'.length))) });
      }
      if (path === '/model.glb') return route.fulfill({ contentType: 'model/gltf-binary', body: readFileSync(file) });
      return route.fulfill({ status: 404, body: '' });
    });
    await tab.goto('http://render.test/');
    await tab.waitForFunction(() => window.ready === true);
    let result;
    try {
      result = await tab.evaluate(() => window.render('/model.glb'));
    } catch (e) {
      result = { error: String(e) };
    }
    await tab.screenshot({ path: join(out, `render-${k}-${basename(file, '.glb')}.png`) });
    if (errors.length) result.errors = errors;
    failed ||= Boolean(result.error || errors.length);
    console.log(JSON.stringify({ file, ...result }));
    await tab.close();
  }
} finally {
  clearTimeout(timer);
  await browser.close();
}
process.exit(failed ? 1 : 0);
