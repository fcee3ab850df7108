// One 3D view of a case's mode shapes (three.js): the undeformed model in grey (points, and lines for the
// drawing's edges), the mode drawn over it and coloured by displacement magnitude, the free surface of a
// liquid as points moved vertically by its heights, axes at the ERD point. Orbit, pan and zoom with the
// mouse (OrbitControls) or the keyboard: arrows pan, Shift + arrows orbit, + and - zoom.
//
// Large models stay smooth: the grids' positions are one Float32Array in one BufferGeometry, written in
// place each frame (the points and the lines share that buffer), from the mode's Float32Array view of the
// download; the colours change only with the mode.

import * as THREE from '../../vendor/three/three.module.js';
import { OrbitControls } from '../../vendor/three/addons/controls/OrbitControls.js';
import { paint } from './colormap.js';
import { bounds, deform, largest, lift, magnitudes } from './deform.js';

const BACKGROUND = 0xf7f9fb;
const REST = 0x9aa5b1;
const AMPLITUDE = 0.1;       // the largest displacement at scale 1, as a share of the model's diagonal
const FOV = 35;

/** Whether this browser can draw WebGL at all (asked before three.js, which would log an error). */
export function webglAvailable() {
  const canvas = document.createElement('canvas');
  const gl = canvas.getContext('webgl2') || canvas.getContext('webgl');
  gl?.getExtension('WEBGL_lose_context')?.loseContext();
  return Boolean(gl);
}

const working = new THREE.Color();
/** sRGB triple at a[i..i+2] to the renderer's linear working space, in place. */
function toLinear(a, i) {
  working.setRGB(a[i], a[i + 1], a[i + 2], THREE.SRGBColorSpace);
  a[i] = working.r;
  a[i + 1] = working.g;
  a[i + 2] = working.b;
}

function dynamic(array, size) {
  return new THREE.BufferAttribute(array, size).setUsage(THREE.DynamicDrawUsage);
}

/** The drawn objects of one case: rest and moving grids, edges, free surface. */
class Model {
  constructor(shapes, pixelRatio) {
    this.shapes = shapes;
    this.group = new THREE.Group();
    const n = shapes.nGrids;
    const ns = shapes.surface.n;
    const size = (n > 5000 ? 2.5 : 5) * pixelRatio;
    this.positions = dynamic(Float32Array.from(shapes.xyz), 3);
    this.colours = dynamic(new Float32Array(3 * n), 3);
    this.magnitude = new Float32Array(n);
    const moving = new THREE.BufferGeometry().setAttribute('position', this.positions).setAttribute('color', this.colours);
    const rest = new THREE.BufferGeometry().setAttribute('position', new THREE.BufferAttribute(shapes.xyz, 3));
    const restLook = { color: REST, transparent: true, opacity: 0.7 };
    this.group.add(new THREE.Points(rest, new THREE.PointsMaterial({ ...restLook, size: size * 0.6, sizeAttenuation: false })));
    this.group.add(new THREE.Points(moving, new THREE.PointsMaterial({ size, sizeAttenuation: false, vertexColors: true })));
    if (shapes.edges.length) {
      const index = new THREE.BufferAttribute(n > 65535 ? shapes.edges : Uint16Array.from(shapes.edges), 1);
      const restLines = new THREE.BufferGeometry().setAttribute('position', rest.getAttribute('position')).setIndex(index);
      const lines = new THREE.BufferGeometry().setAttribute('position', this.positions).setAttribute('color', this.colours).setIndex(index);
      this.group.add(new THREE.LineSegments(restLines, new THREE.LineBasicMaterial(restLook)));
      this.group.add(new THREE.LineSegments(lines, new THREE.LineBasicMaterial({ vertexColors: true })));
    }
    if (ns) {
      this.surfacePositions = dynamic(Float32Array.from(shapes.surface.xyz), 3);
      this.surfaceColours = dynamic(new Float32Array(3 * ns), 3);
      const level = new THREE.BufferGeometry().setAttribute('position', new THREE.BufferAttribute(shapes.surface.xyz, 3));
      const surface = new THREE.BufferGeometry().setAttribute('position', this.surfacePositions).setAttribute('color', this.surfaceColours);
      this.group.add(new THREE.Points(level, new THREE.PointsMaterial({ ...restLook, size: size * 0.6, sizeAttenuation: false })));
      this.group.add(new THREE.Points(surface, new THREE.PointsMaterial({ size: size * 1.2, sizeAttenuation: false, vertexColors: true })));
    }
    this.bounds = bounds(shapes.xyz, shapes.surface.xyz);
  }

  /** Colour by mode k's displacement magnitudes; the displacement per unit scale (model units). */
  setMode(k) {
    const s = this.shapes;
    this.values = s.mode(k);
    this.heights = s.heights(k);
    magnitudes(this.magnitude, this.values, s.nComponents, s.translation);
    const max = largest(this.magnitude, this.heights);
    paint(this.colours.array, this.magnitude, max, toLinear);
    this.colours.needsUpdate = true;
    if (this.surfaceColours) {
      paint(this.surfaceColours.array, this.heights, max, toLinear);
      this.surfaceColours.needsUpdate = true;
    }
    this.unit = (AMPLITUDE * 2 * this.bounds.radius) / max;
    this.max = max;
  }

  /** Positions at `scale` (1: the largest displacement is AMPLITUDE of the diagonal), in place. */
  move(scale) {
    const s = this.shapes;
    const factor = scale * this.unit;
    deform(this.positions.array, s.xyz, this.values, s.nComponents, s.translation, factor);
    this.positions.needsUpdate = true;
    if (this.surfacePositions) {
      lift(this.surfacePositions.array, s.surface.xyz, this.heights, factor);
      this.surfacePositions.needsUpdate = true;
    }
  }

  dispose() {
    this.group.traverse((o) => { o.geometry?.dispose(); o.material?.dispose(); });
  }
}

export class ModeView {
  /** holder: the element the canvas fills; label: its accessible name; erdPoint: where the axes go;
   * onCamera(view): the user moved this view's camera. */
  constructor(holder, { label, erdPoint, onCamera }) {
    this.holder = holder;
    this.onCamera = onCamera;
    this.canvas = document.createElement('canvas');
    this.canvas.className = 'mode-canvas';
    this.canvas.tabIndex = 0;
    this.canvas.setAttribute('role', 'img');
    this.setLabel(label);
    holder.append(this.canvas);
    // preserveDrawingBuffer: the picture can be read back (a saved image, the tests)
    this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setClearColor(BACKGROUND, 1);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(FOV, 1, 0.01, 100);
    this.erdPoint = erdPoint || [0, 0, 0];
    this.model = null;
    this.scale = 0;
    this.visible = true;
    this.canvas.addEventListener('keydown', (e) => this.keyZoom(e));
    this.resizer = new ResizeObserver(() => this.resize());
    this.resizer.observe(holder);
    this.watcher = new IntersectionObserver(([entry]) => {
      this.visible = entry.isIntersecting;
      if (this.visible) this.draw(this.scale);
    });
    this.watcher.observe(holder);
  }

  setLabel(label) {
    this.canvas.setAttribute('aria-label', `${label}. Drag to orbit, right-drag to pan, wheel to zoom; `
      + 'with the keyboard: arrows pan, Shift + arrows orbit, + and - zoom.');
  }

  /** Orbit controls about the model, with `up` as the vertical (made anew when `up` changes: the
   * controls keep the up direction they were made with). */
  makeControls(up) {
    if (this.controls && this.camera.up.equals(up)) return;
    this.controls?.dispose();
    this.camera.up.copy(up);
    this.controls = new OrbitControls(this.camera, this.canvas);
    this.controls.keyRotateSpeed = 20;
    this.controls.listenToKeyEvents(this.canvas);
    this.controls.addEventListener('change', () => {
      this.render();
      if (!this.syncing) this.onCamera?.(this);
    });
  }

  /** Draw this case (a ModeShapes); the camera is fitted when the model's extent changed. */
  setShapes(shapes) {
    const before = this.model?.bounds;
    if (this.model) {
      this.scene.remove(this.model.group);
      this.model.dispose();
    }
    this.model = new Model(shapes, this.renderer.getPixelRatio());
    this.scene.add(this.model.group);
    const b = this.model.bounds;
    if (!before || before.radius !== b.radius || before.center.some((v, k) => v !== b.center[k])) this.fit();
  }

  /** Colour by mode k (draw() then moves it). */
  setMode(k) {
    this.model.setMode(k);
  }

  /** The view along a diagonal (z up); a model flat in z (a planar beam, say) from above, y up. */
  fit() {
    const { center, radius, extent } = this.model.bounds;
    const flat = extent[2] < 1e-6 * radius;
    const up = flat ? new THREE.Vector3(0, 1, 0) : new THREE.Vector3(0, 0, 1);
    const dir = (flat ? new THREE.Vector3(0.15, -0.3, 1) : new THREE.Vector3(1, -1.35, 0.85)).normalize();
    if (this.axes) this.scene.remove(this.axes);
    this.axes = new THREE.AxesHelper(radius * 0.25);
    this.axes.position.set(...this.erdPoint);
    this.scene.add(this.axes);
    this.makeControls(up);
    const distance = (1.0 * radius) / Math.sin(THREE.MathUtils.degToRad(FOV / 2));
    this.camera.near = distance / 100;
    this.camera.far = distance * 100;
    this.camera.updateProjectionMatrix();
    this.controls.target.set(...center);
    this.camera.position.set(...center).addScaledVector(dir, distance);
    this.syncing = true;
    this.controls.update();
    this.syncing = false;
    this.render();
  }

  /** The same camera as `other` (views side by side show the same model from the same side). */
  follow(other) {
    if (!other.controls || !this.controls) return;
    this.syncing = true;
    this.camera.position.copy(other.camera.position);
    this.camera.up.copy(other.camera.up);
    this.controls.target.copy(other.controls.target);
    this.controls.update();
    this.syncing = false;
  }

  keyZoom(e) {
    const step = { '+': 0.85, '=': 0.85, '-': 1 / 0.85, _: 1 / 0.85 }[e.key];
    if (!step || !this.controls) return;
    e.preventDefault();
    const target = this.controls.target;
    this.camera.position.sub(target).multiplyScalar(step).add(target);
    this.controls.update();
  }

  /** Draw the mode at `scale` (the scale slider times the animation's phase); a frame of the animation
   * (`animating`) is skipped while the view is scrolled out of sight. */
  draw(scale, animating = false) {
    this.scale = scale;
    if (!this.model?.values || (animating && !this.visible)) return;
    this.model.move(scale);
    this.render();
  }

  render() {
    if (this.model) this.renderer.render(this.scene, this.camera);
  }

  resize() {
    const w = this.holder.clientWidth;
    const h = this.holder.clientHeight;
    if (!w || !h) return;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.render();
  }

  dispose() {
    this.resizer.disconnect();
    this.watcher.disconnect();
    this.controls?.dispose();
    this.model?.dispose();
    this.renderer.dispose();
    this.renderer.forceContextLoss();
    this.canvas.remove();
  }
}
