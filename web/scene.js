// The three.js view: the mesh with its parts in colour, frames written into the vertex
// buffer in place, an optional second mesh beside it (compare), orbit controls, part
// highlight.

import * as THREE from 'three';
import { OrbitControls } from './vendor/three/OrbitControls.js';
import { GLTFLoader } from './vendor/three/loaders/GLTFLoader.js';

const BACKGROUND = 0x1d2127;
// While frames follow each other closely (a drag, playback, orbiting) they are drawn at
// most this many pixels, and the last one again at full resolution once they stop: a
// browser without a GPU rasterizes in software, where pixels are most of a frame's cost.
const INTERACTIVE_PIXELS = 250000;
const SETTLE_MS = 200;
const PLAIN = new THREE.Color(0xb8bcc4);

export function partColour(part) {
  // Golden-ratio hues: neighbouring part numbers get distinct colours.
  return new THREE.Color().setHSL((part * 0.618034) % 1, 0.55, 0.58);
}

/// One drawn copy of the mesh: the uploaded vertices first (so the first vertices of
/// the buffer are the frame as given), then a copy of each vertex for every further part
/// its triangles belong to, so that each part has its own colour.
class Copy {
  constructor(layout) {
    this.geometry = new THREE.BufferGeometry();
    const n = layout.source.length * 3;
    this.position = new THREE.BufferAttribute(new Float32Array(n), 3);
    this.normal = new THREE.BufferAttribute(new Float32Array(n), 3);
    this.colour = new THREE.BufferAttribute(new Float32Array(n), 3);
    for (const a of [this.position, this.normal]) a.setUsage(THREE.DynamicDrawUsage);
    this.geometry.setIndex(new THREE.BufferAttribute(layout.index, 1));
    this.geometry.setAttribute('position', this.position);
    this.geometry.setAttribute('normal', this.normal);
    this.geometry.setAttribute('color', this.colour);
    const material = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.FrontSide });
    this.mesh = new THREE.Mesh(this.geometry, material);
  }
}

/// The drawn vertices: for each, its uploaded vertex and its part; and the index buffer.
function drawnLayout(vertexCount, triangles, parts) {
  const source = Array.from({ length: vertexCount }, (_, v) => v);
  const partOf = new Array(vertexCount).fill(undefined);
  const copies = new Map();
  const index = new Uint32Array(triangles.length);
  for (let t = 0; t < parts.length; t++) {
    for (let k = 0; k < 3; k++) {
      const v = triangles[3 * t + k];
      const part = parts[t];
      if (partOf[v] === undefined) partOf[v] = part;
      let d = v;
      if (partOf[v] !== part) {
        const key = `${v}:${part}`;
        d = copies.get(key);
        if (d === undefined) {
          d = source.length;
          source.push(v);
          partOf.push(part);
          copies.set(key, d);
        }
      }
      index[3 * t + k] = d;
    }
  }
  return { source: Uint32Array.from(source), part: partOf.map((p) => (p === undefined ? -1 : p)), index };
}

export class View {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.camera = new THREE.PerspectiveCamera(35, 1, 0.01, 1000);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.addEventListener('change', () => this.redraw());
    this.scenes = [new THREE.Scene(), new THREE.Scene()];
    for (const s of this.scenes) {
      s.background = new THREE.Color(BACKGROUND);
      s.add(new THREE.HemisphereLight(0xffffff, 0x444a55, 1.6));
    }
    // A key light that follows the camera.
    this.light = new THREE.DirectionalLight(0xffffff, 1.8);
    this.light.position.set(0.5, 1, 1);
    this.camera.add(this.light);
    this.cameraHolders = this.scenes.map((s) => {
      const holder = new THREE.Group();
      s.add(holder);
      return holder;
    });
    this.split = false;
    this.copies = [];
    this.highlighted = null;
    this.coloured = true;
    this.pending = false;
    this.renders = 0;
    this.settles = 0; // of the renders, those at full resolution after movement stops
    this.onDrawn = [];
    this.raycaster = new THREE.Raycaster();
    new ResizeObserver(() => this.resize()).observe(canvas.parentElement);
    this.resize();
  }

  resize() {
    const home = this.atHome();
    const box = this.canvas.parentElement.getBoundingClientRect();
    this.renderer.setSize(Math.max(1, box.width), Math.max(1, box.height), false);
    if (home) this.placeHome();
    this.redraw();
  }

  /// A new mesh: `mesh` as from /mesh, its `triangles` flattened, `reference` positions.
  setMesh(mesh, triangles, reference) {
    this.showAsset(null);
    for (const c of this.copies) {
      c.mesh.removeFromParent();
      c.geometry.dispose();
      c.mesh.material.dispose();
    }
    this.vertexCount = mesh.vertices;
    this.triangles = triangles;
    this.parts = mesh.parts.map((p) => (p === null ? -1 : p));
    this.layout = drawnLayout(this.vertexCount, this.triangles, this.parts);
    this.normals = new Float32Array(this.vertexCount * 3);
    this.copies = [new Copy(this.layout), new Copy(this.layout)];
    for (const c of this.copies) c.mesh.material.wireframe = !!this.wireframe;
    this.copies.forEach((c, i) => this.scenes[i].add(c.mesh));
    this.highlighted = null;
    this.paint();
    for (let i = 0; i < 2; i++) this.setFrame(i, reference);
    this.frame(reference);
  }

  /// Back to the first view (for the present layout).
  reset() {
    if (this.fit) this.placeHome();
  }

  /// Camera on the bounding box of `positions`.
  frame(positions) {
    const box = new THREE.Box3();
    const v = new THREE.Vector3();
    for (let i = 0; i < positions.length; i += 3) box.expandByPoint(v.set(positions[i], positions[i + 1], positions[i + 2]));
    this.fit = {
      box,
      centre: box.getCenter(new THREE.Vector3()),
      radius: Math.max(box.getSize(new THREE.Vector3()).length() / 2, 1e-6),
    };
    this.placeHome();
  }

  /// The width-to-height ratio of one view (half the canvas when split).
  viewAspect() {
    const size = this.renderer.getSize(new THREE.Vector2());
    return size.x / (this.split ? 2 : 1) / Math.max(size.y, 1);
  }

  /// The first view: the model's bounding sphere inside the narrower of the two fields
  /// of view, so a tall window or a split view does not cut it.
  placeHome() {
    const { centre, radius } = this.fit;
    const half = THREE.MathUtils.degToRad(this.camera.fov / 2);
    const across = Math.atan(Math.tan(half) * this.viewAspect());
    const distance = (radius / Math.sin(Math.min(half, across))) * 1.05;
    this.camera.near = distance / 100;
    this.camera.far = distance * 100;
    this.camera.position.copy(centre).add(new THREE.Vector3(0.35, 0.25, 1).normalize().multiplyScalar(distance));
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(centre);
    this.controls.update();
    this.home = { position: this.camera.position.clone(), target: centre.clone() };
    this.redraw();
  }

  /// Whether the camera is where `placeHome` put it (not moved by the person).
  atHome() {
    return !!this.home && this.camera.position.distanceTo(this.home.position) < 1e-9 && this.controls.target.distanceTo(this.home.target) < 1e-9;
  }

  /// Whether each view's model (its drawn frame's bounding box) is inside its view (the
  /// test hook: nothing cut at a window size or by the split).
  fitsViews() {
    const cam = this.camera.clone();
    cam.aspect = this.viewAspect();
    cam.updateProjectionMatrix();
    const p = new THREE.Vector3();
    return this.copies.slice(0, this.split ? 2 : 1).map((_, i) => {
      const box = new THREE.Box3();
      const a = this.positions(i);
      for (let k = 0; k < a.length; k += 3) box.expandByPoint(p.set(a[k], a[k + 1], a[k + 2]));
      for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y]) for (const z of [box.min.z, box.max.z]) {
        p.set(x, y, z).project(cam);
        if (Math.abs(p.x) > 1 || Math.abs(p.y) > 1) return false;
      }
      return true;
    });
  }

  /// Writes `positions` (uploaded vertex order, x y z) into copy `which` with smooth
  /// area-weighted normals.
  setFrame(which, positions) {
    const copy = this.copies[which];
    if (!copy) return;
    const n = this.normals.fill(0);
    const t = this.triangles;
    for (let i = 0; i < t.length; i += 3) {
      const a = t[i] * 3, b = t[i + 1] * 3, c = t[i + 2] * 3;
      const ux = positions[b] - positions[a], uy = positions[b + 1] - positions[a + 1], uz = positions[b + 2] - positions[a + 2];
      const vx = positions[c] - positions[a], vy = positions[c + 1] - positions[a + 1], vz = positions[c + 2] - positions[a + 2];
      const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      n[a] += nx; n[a + 1] += ny; n[a + 2] += nz;
      n[b] += nx; n[b + 1] += ny; n[b + 2] += nz;
      n[c] += nx; n[c + 1] += ny; n[c + 2] += nz;
    }
    const p = copy.position.array;
    const q = copy.normal.array;
    p.set(positions);
    const source = this.layout.source;
    for (let d = this.vertexCount; d < source.length; d++) {
      const v = source[d] * 3;
      p[3 * d] = positions[v]; p[3 * d + 1] = positions[v + 1]; p[3 * d + 2] = positions[v + 2];
    }
    for (let d = 0; d < source.length; d++) {
      const v = source[d] * 3;
      const len = Math.hypot(n[v], n[v + 1], n[v + 2]) || 1;
      q[3 * d] = n[v] / len; q[3 * d + 1] = n[v + 1] / len; q[3 * d + 2] = n[v + 2] / len;
    }
    copy.position.needsUpdate = true;
    copy.normal.needsUpdate = true;
    copy.geometry.computeBoundingSphere();
    this.redraw();
  }

  /// The uploaded vertices' positions in copy `which`'s vertex buffer (its first
  /// vertices): what the test hook reads.
  positions(which) {
    return this.copies[which].position.array.slice(0, this.vertexCount * 3);
  }

  /// The asset as it looks (a glb of the shown frame: its materials and textures) in
  /// place of the coloured copy in the main view; `null` goes back to the copy.
  async showAsset(glb) {
    const old = this.asset;
    this.asset = null;
    if (old) {
      old.removeFromParent();
      old.traverse((o) => {
        o.geometry?.dispose();
        for (const m of [o.material].flat().filter(Boolean)) {
          m.map?.dispose();
          m.dispose();
        }
      });
    }
    if (glb) {
      const gltf = await new GLTFLoader().parseAsync(glb.buffer.slice(glb.byteOffset, glb.byteOffset + glb.byteLength), '');
      this.asset = gltf.scene;
      this.asset.traverse((o) => {
        if (o.isMesh) for (const m of [o.material].flat()) m.wireframe = !!this.wireframe;
      });
      this.scenes[0].add(this.asset);
    }
    if (this.copies[0]) this.copies[0].mesh.visible = !this.asset;
    this.redraw();
  }

  /// The shown asset's textured materials (the test hook), or null without one.
  assetTextures() {
    if (!this.asset) return null;
    let n = 0;
    this.asset.traverse((o) => {
      if (o.isMesh) for (const m of [o.material].flat()) n += m.map ? 1 : 0;
    });
    return n;
  }

  setWireframe(on) {
    this.wireframe = on;
    for (const c of this.copies) c.mesh.material.wireframe = on;
    this.asset?.traverse((o) => {
      if (o.isMesh) for (const m of [o.material].flat()) m.wireframe = on;
    });
    this.redraw();
  }

  setColoured(on) {
    this.coloured = on;
    this.paint();
  }

  /// Highlights `part` (null: none): the others are dimmed.
  highlight(part) {
    if (part === this.highlighted) return;
    this.highlighted = part;
    this.paint();
  }

  paint() {
    const palette = new Map();
    const colourOf = (part) => {
      if (!palette.has(part)) {
        let c = part < 0 || !this.coloured ? PLAIN.clone() : partColour(part);
        if (this.highlighted !== null) {
          c = part === this.highlighted ? c.clone().lerp(new THREE.Color(0xffffff), 0.35) : c.clone().multiplyScalar(0.3);
        }
        palette.set(part, c);
      }
      return palette.get(part);
    };
    for (const copy of this.copies) {
      const a = copy.colour.array;
      this.layout.part.forEach((part, d) => {
        const c = colourOf(part);
        a[3 * d] = c.r; a[3 * d + 1] = c.g; a[3 * d + 2] = c.b;
      });
      copy.colour.needsUpdate = true;
    }
    this.redraw();
  }

  /// The part under the pointer at client coordinates, or null.
  partAt(x, y) {
    if (!this.copies.length) return null;
    const box = this.canvas.getBoundingClientRect();
    const width = this.split ? box.width / 2 : box.width;
    const left = this.split && x - box.left > width ? box.left + width : box.left;
    const ndc = new THREE.Vector2(((x - left) / width) * 2 - 1, -((y - box.top) / box.height) * 2 + 1);
    const which = left === box.left ? 0 : 1;
    this.updateCamera(width / box.height);
    this.raycaster.setFromCamera(ndc, this.camera);
    const hit = this.raycaster.intersectObject(this.copies[which].mesh)[0];
    if (!hit) return null;
    const part = this.parts[hit.faceIndex];
    return part >= 0 ? part : null;
  }

  setSplit(on) {
    // Every slider input lands here: redrawing the old frame would hold the renderer
    // busy when the new frame arrives.
    if (this.split === on) return;
    const home = this.atHome();
    this.split = on;
    if (home) this.placeHome();
    this.redraw();
  }

  /// Schedules one render; `onDrawn` callbacks run right after it.
  redraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => this.render());
  }

  interactiveScale() {
    const size = this.renderer.getSize(new THREE.Vector2());
    const dpr = window.devicePixelRatio || 1;
    return Math.min(1, Math.sqrt(INTERACTIVE_PIXELS / Math.max(1, size.x * size.y * dpr * dpr)));
  }

  setScale(scale) {
    const ratio = (window.devicePixelRatio || 1) * scale;
    if (Math.abs(ratio - this.renderer.getPixelRatio()) > 1e-6) this.renderer.setPixelRatio(ratio);
  }

  updateCamera(aspect) {
    this.camera.aspect = aspect;
    this.camera.updateProjectionMatrix();
  }

  render() {
    const started = performance.now();
    this.pending = false;
    this.renders++;
    const moving = started - (this.lastRender ?? -Infinity) < SETTLE_MS;
    this.lastRender = started;
    this.setScale(moving ? this.interactiveScale() : 1);
    if (moving) {
      clearTimeout(this.settle);
      this.settle = setTimeout(() => {
        this.settles++;
        this.redraw();
      }, SETTLE_MS);
    }
    const size = this.renderer.getSize(new THREE.Vector2());
    const halves = this.split ? 2 : 1;
    const w = size.x / halves;
    this.updateCamera(w / Math.max(size.y, 1));
    this.renderer.setScissorTest(this.split);
    for (let i = 0; i < halves; i++) {
      const holder = this.cameraHolders[i];
      holder.add(this.camera); // the light rides with the camera in either scene
      this.renderer.setViewport(i * w, 0, w, size.y);
      this.renderer.setScissor(i * w, 0, w, size.y);
      this.renderer.render(this.scenes[i], this.camera);
    }
    const drawn = performance.now();
    this.renderMs = drawn - started;
    const callbacks = this.onDrawn;
    this.onDrawn = [];
    for (const f of callbacks) f(drawn);
  }

  /// Share of the pixels in the centre square (a tenth of the height) that are not the
  /// background, read right after a render.
  centreCoverage() {
    this.render();
    const gl = this.renderer.getContext();
    const side = Math.max(4, Math.floor(gl.drawingBufferHeight / 10));
    const x = Math.floor(gl.drawingBufferWidth / (this.split ? 4 : 2) - side / 2);
    const y = Math.floor(gl.drawingBufferHeight / 2 - side / 2);
    const px = new Uint8Array(side * side * 4);
    gl.readPixels(x, y, side, side, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const bg = new THREE.Color(BACKGROUND);
    const [r, g, b] = [bg.r, bg.g, bg.b].map((c) => Math.round(c * 255));
    let other = 0;
    for (let i = 0; i < px.length; i += 4) {
      if (Math.abs(px[i] - r) + Math.abs(px[i + 1] - g) + Math.abs(px[i + 2] - b) > 24) other++;
    }
    return other / (side * side);
  }
}
