// fingersynth viewer: reads the scene embedded in the page, shows it side by side (synthesized
// | captured) with a shared orbit camera, and plays it back with a curve timeline.
//
// URL query: frame=N (start frame), paused=1 (start paused).
// After the first complete render of the start frame: document.title ends with " [ready]" and
// window.fingersynthReady === true. On a bad scene: a readable error in the page,
// window.fingersynthError holds the message and document.title ends with " [error]".
import { Box3, PerspectiveCamera, Vector3, WebGLRenderer } from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import * as COLORS from './colors.js';
import { parseScene, SceneError } from './scene.js';
import { Timeline } from './timeline.js';
import { COLLIDER_MODES, SkeletonView, buildColliderGeometries } from './viewport.js';

const $ = (id) => document.getElementById(id);
const SPEEDS = [0.25, 0.5, 1, 2];

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function showError(heading, problems) {
  const list = Array.isArray(problems) ? problems : [String(problems)];
  const box = $('fs-error');
  box.replaceChildren(
    el('h2', { text: heading }),
    el('p', { text: 'The viewer cannot show this scene. What is wrong:' }),
    el('pre', { text: list.slice(0, 40).join('\n') + (list.length > 40 ? `\n… and ${list.length - 40} more` : '') }),
    el('p', { class: 'hint', text: 'The scene format is described in clients/viewer/README.md.' }),
  );
  box.hidden = false;
  document.body.classList.add('has-error');
  window.fingersynthError = `${heading}: ${list.join('; ')}`;
  document.title = 'fingersynth viewer: error [error]';
}

function showNoScene() {
  const box = $('fs-error');
  const input = el('input', { type: 'file', accept: '.json,application/json' });
  box.replaceChildren(
    el('h2', { text: 'No scene in this page' }),
    el('p', { text: 'This is the fingersynth viewer template: `fingersynth view DIR` writes a page with the scene inside. To look at a scene JSON file with it, drop the file here or choose it:' }),
    input,
  );
  box.hidden = false;
  document.body.classList.add('has-error');
  window.fingersynthError = 'no scene embedded in the page';
  document.title = 'fingersynth viewer: no scene [error]';
  const load = (file) => {
    file.text().then((text) => {
      box.hidden = true;
      document.body.classList.remove('has-error');
      delete window.fingersynthError;
      startFromText(text);
    });
  };
  input.addEventListener('change', () => input.files[0] && load(input.files[0]));
  window.addEventListener('dragover', (e) => e.preventDefault());
  window.addEventListener('drop', (e) => {
    e.preventDefault();
    if (e.dataTransfer.files[0]) load(e.dataTransfer.files[0]);
  });
}

function startFromText(text) {
  let raw;
  try {
    raw = JSON.parse(text);
  } catch (e) {
    showError('The embedded scene is not valid JSON', e.message);
    return;
  }
  let scene;
  try {
    scene = parseScene(raw);
  } catch (e) {
    if (e instanceof SceneError) showError('The embedded scene is invalid', e.problems);
    else showError('The embedded scene could not be read', e.stack || String(e));
    return;
  }
  try {
    new Viewer(scene);
  } catch (e) {
    showError('The viewer failed to start', e.stack || String(e));
  }
}

class Viewer {
  constructor(scene) {
    this.s = scene;
    const q = new URLSearchParams(location.search);
    const reqFrame = parseInt(q.get('frame') || '0', 10);
    this.frame = Math.max(0, Math.min(scene.N - 1, Number.isFinite(reqFrame) ? reqFrame : 0));
    this.playing = !['1', 'true', 'yes'].includes((q.get('paused') || '').toLowerCase());
    this.speed = 1;
    this.time = this.frame / scene.fps;
    this.dirty = true;
    this.ready = false;
    this.renders = 0;
    this.scrubbing = false;

    document.title = `${scene.title} — fingersynth`;
    $('fs-title').textContent = scene.title;

    const container = $('fs-views');
    this.container = container;
    const canvas = $('fs-gl');
    try {
      this.renderer = new WebGLRenderer({ canvas, antialias: true, powerPreference: 'high-performance' });
    } catch (e) {
      throw new Error(`WebGL is not available in this browser (${e.message}).`);
    }
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setClearColor(COLORS.BACKGROUND, 1);
    this.renderer.setScissorTest(true);

    const up = new Vector3(...scene.up);
    const ground = this.groundLevel(up);
    const geoms = buildColliderGeometries(scene.colliders);
    this.views = scene.skeletons.map((_, i) => new SkeletonView(scene, i, geoms, ground));

    this.camera = new PerspectiveCamera(40, 1, 0.01, 200);
    this.camera.up.copy(up);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = true;
    this.controls.dampingFactor = 0.2;
    this.controls.screenSpacePanning = true;
    this.controls.addEventListener('change', () => (this.dirty = true));
    this.frameCamera();

    // Viewport labels.
    this.labels = this.views.map((v, i) => {
      const swatch = el('span', { class: 'swatch' });
      swatch.style.background = COLORS.HAND[i] || COLORS.HAND[0];
      const pen = el('div', { class: 'pen' });
      const label = el('div', { class: 'vp-label' }, el('div', { class: 'vp-name' }, swatch, scene.skeletons[i].name), pen);
      container.append(label);
      return { label, pen };
    });
    if (this.views.length > 1) container.append((this.divider = el('div', { class: 'vp-divider' })));

    this.timeline = new Timeline($('fs-curves'), scene, (f, phase) => this.scrub(f, phase));
    this.setupControls();
    new ResizeObserver(() => this.resize()).observe(container);
    new ResizeObserver(() => this.timeline.resize()).observe($('fs-curves'));
    this.resize();
    this.setFrame(this.frame);
    this.last = 0;
    window.fingersynthViewer = this;
    requestAnimationFrame((t) => this.tick(t));
  }

  groundLevel(up) {
    let lo = Infinity;
    for (const sk of this.s.skeletons) {
      const P = sk.positions;
      for (let i = 0; i < P.length; i += 3) {
        const h = P[i] * up.x + P[i + 1] * up.y + P[i + 2] * up.z;
        if (h < lo) lo = h;
      }
    }
    return Number.isFinite(lo) ? Math.min(0, lo) : 0;
  }

  // Frames the camera on the hand joints over the whole take.
  frameCamera() {
    const box = new Box3();
    const p = new Vector3();
    const { N } = this.s;
    const root = new Vector3();
    let roots = 0;
    for (const sk of this.s.skeletons) {
      const joints = sk.handJoints.length ? sk.handJoints : sk.jointNames.map((_, j) => j);
      const r = sk.parents.indexOf(-1);
      for (let f = 0; f < N; f++) {
        for (const j of joints) {
          const o = (f * sk.J + j) * 3;
          p.set(sk.positions[o], sk.positions[o + 1], sk.positions[o + 2]);
          if (Number.isFinite(p.x + p.y + p.z)) box.expandByPoint(p);
        }
        if (r >= 0) {
          const o = (f * sk.J + r) * 3;
          p.set(sk.positions[o], sk.positions[o + 1], sk.positions[o + 2]);
          if (Number.isFinite(p.x + p.y + p.z)) {
            root.add(p);
            roots++;
          }
        }
      }
    }
    if (box.isEmpty()) box.set(new Vector3(-0.5, 0, -0.5), new Vector3(0.5, 1, 0.5));
    // At least 12 cm across, so a still hand is not filled edge to edge.
    box.expandByVector(new Vector3().subVectors(new Vector3(0.12, 0.12, 0.12), box.getSize(new Vector3())).max(new Vector3()).multiplyScalar(0.5));
    const center = box.getCenter(new Vector3());
    const up = this.camera.up.clone();
    // Horizontal direction from the body root towards the hands; look from the front-side.
    let dir = roots ? center.clone().sub(root.multiplyScalar(1 / roots)) : new Vector3();
    dir.addScaledVector(up, -dir.dot(up));
    if (dir.length() < 1e-3) {
      dir = Math.abs(up.z) < 0.9 ? new Vector3(0, 0, 1) : new Vector3(1, 0, 0);
      dir.addScaledVector(up, -dir.dot(up));
    }
    dir.normalize().applyAxisAngle(up, (35 * Math.PI) / 180);
    const elev = (25 * Math.PI) / 180;
    const view = dir.multiplyScalar(Math.cos(elev)).addScaledVector(up, Math.sin(elev)).normalize();
    // The nearest distance at which every corner of the box is inside the view, with a margin.
    const n = this.views.length;
    const aspect = Math.max(1, this.container.clientWidth) / n / Math.max(1, this.container.clientHeight);
    const tanV = Math.tan((this.camera.fov * Math.PI) / 360) / 1.06;
    const tanH = tanV * aspect;
    const right = new Vector3().crossVectors(up, view).normalize();
    const camUp = new Vector3().crossVectors(view, right);
    let dist = 0;
    const c = new Vector3();
    for (let k = 0; k < 8; k++) {
      c.set(k & 1 ? box.max.x : box.min.x, k & 2 ? box.max.y : box.min.y, k & 4 ? box.max.z : box.min.z).sub(center);
      const z = c.dot(view);
      dist = Math.max(dist, z + Math.abs(c.dot(right)) / tanH, z + Math.abs(c.dot(camUp)) / tanV);
    }
    this.camera.position.copy(center).addScaledVector(view, dist);
    this.camera.near = Math.max(0.001, dist / 200);
    this.camera.far = Math.max(50, dist * 100);
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(center);
    this.controls.update();
    this.dirty = true;
  }

  setupControls() {
    const s = this.s;
    const slider = $('fs-slider');
    slider.max = String(s.N - 1);
    slider.addEventListener('input', () => this.goto(parseInt(slider.value, 10)));
    $('fs-play').addEventListener('click', () => this.togglePlay());
    $('fs-prev').addEventListener('click', () => this.step(-1));
    $('fs-next').addEventListener('click', () => this.step(1));
    $('fs-first').addEventListener('click', () => this.goto(0));
    $('fs-last').addEventListener('click', () => this.goto(s.N - 1));
    $('fs-reset').addEventListener('click', () => this.frameCamera());
    const speed = $('fs-speed');
    speed.replaceChildren(...SPEEDS.map((v) => el('option', { value: String(v), text: `${v}×` })));
    speed.value = '1';
    speed.addEventListener('change', () => {
      this.speed = parseFloat(speed.value);
      speed.blur();
    });
    const mode = $('fs-colliders');
    mode.replaceChildren(...COLLIDER_MODES.map((m) => el('option', { value: m, text: `colliders: ${m}` })));
    mode.addEventListener('change', () => {
      this.setColliderMode(mode.value);
      mode.blur();
    });
    if (s.colliders.length === 0) mode.disabled = true;
    // Buttons should not keep the focus: space is the play key, not "click the focused button".
    for (const b of document.querySelectorAll('#fs-controls button')) b.addEventListener('mouseup', () => b.blur());

    window.addEventListener('keydown', (e) => {
      if (e.target && e.target.tagName === 'SELECT') return;
      if (e.ctrlKey || e.metaKey || e.altKey) return;
      const k = e.key;
      let handled = true;
      if (k === ' ' || k === 'Spacebar') {
        if (!e.repeat) this.togglePlay();
      } else if (k === 'ArrowLeft') this.step(e.shiftKey ? -10 : -1);
      else if (k === 'ArrowRight') this.step(e.shiftKey ? 10 : 1);
      else if (k === 'Home') this.goto(0);
      else if (k === 'End') this.goto(s.N - 1);
      else if (k === 'f' || k === 'F') this.frameCamera();
      else if (k === 'c' || k === 'C') {
        if (s.colliders.length) {
          const next = COLLIDER_MODES[(COLLIDER_MODES.indexOf(mode.value) + 1) % COLLIDER_MODES.length];
          mode.value = next;
          this.setColliderMode(next);
        }
      } else handled = false;
      if (handled) e.preventDefault();
    });
    window.addEventListener('keyup', (e) => {
      if (e.key === ' ' && e.target && e.target.tagName !== 'SELECT') e.preventDefault();
    });
    this.updatePlayButton();
  }

  setColliderMode(m) {
    for (const v of this.views) v.setColliderMode(m);
    this.dirty = true;
  }

  togglePlay() {
    this.playing = !this.playing;
    if (this.playing && this.frame >= this.s.N - 1) this.goto(0);
    this.time = this.frame / this.s.fps;
    this.updatePlayButton();
  }

  updatePlayButton() {
    const b = $('fs-play');
    b.classList.toggle('playing', this.playing);
    b.title = this.playing ? 'Pause (space)' : 'Play (space)';
  }

  step(d) {
    if (this.playing) {
      this.playing = false;
      this.updatePlayButton();
    }
    this.goto(Math.max(0, Math.min(this.s.N - 1, this.frame + d)));
  }

  goto(f) {
    this.time = f / this.s.fps;
    this.setFrame(f);
  }

  scrub(f, phase) {
    if (phase === 'start') {
      this.scrubbing = true;
    } else if (phase === 'end') {
      this.scrubbing = false;
    }
    this.goto(f);
  }

  setFrame(f) {
    const s = this.s;
    this.frame = f;
    this.views.forEach((v, i) => {
      const pen = v.update(f);
      const box = this.labels[i].pen;
      if (pen.length === 0) {
        box.textContent = '';
      } else {
        const names = pen.slice(0, 4).map((p) => `${p.name} ${(p.depth * 1000).toFixed(1)} mm`);
        box.textContent = `penetrating: ${names.join(', ')}${pen.length > 4 ? `, +${pen.length - 4} more` : ''}`;
      }
    });
    this.timeline.setFrame(f);
    $('fs-slider').value = String(f);
    const take = s.firstFrame !== 0 || s.frameStride !== 1 ? ` (take frame ${s.firstFrame + f * s.frameStride})` : '';
    $('fs-counter').textContent = `frame ${f} / ${s.N}${take}, ${(f / s.fps).toFixed(2)} s`;
    this.dirty = true;
  }

  resize() {
    const w = Math.max(1, this.container.clientWidth);
    const h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    const n = this.views.length;
    this.labels.forEach((l, i) => {
      l.label.style.left = `${(i * w) / n + 10}px`;
      l.label.style.maxWidth = `${w / n - 20}px`;
    });
    if (this.divider) this.divider.style.left = `${w / 2 - 1}px`;
    this.dirty = true;
  }

  // Viewport rectangles in CSS pixels of the page (for the screenshot check).
  layout() {
    const r = this.container.getBoundingClientRect();
    const n = this.views.length;
    // The labels are text over the view: the colour check leaves them out.
    const exclude = this.labels.map(({ label }) => {
      const b = label.getBoundingClientRect();
      return [b.left - 2, b.top - 2, b.width + 4, b.height + 4];
    });
    return this.views.map((v, i) => ({ skeleton: i, name: this.s.skeletons[i].name, x: r.left + (i * r.width) / n, y: r.top, w: r.width / n, h: r.height, exclude }));
  }

  render() {
    const w = this.container.clientWidth;
    const h = this.container.clientHeight;
    const n = this.views.length;
    const vw = w / n;
    this.camera.aspect = vw / Math.max(1, h);
    this.camera.updateProjectionMatrix();
    this.views.forEach((v, i) => {
      this.renderer.setViewport(i * vw, 0, vw, h);
      this.renderer.setScissor(i * vw, 0, vw, h);
      v.updateLights(this.camera, this.controls.target);
      this.renderer.render(v.scene, this.camera);
    });
  }

  tick(now) {
    requestAnimationFrame((t) => this.tick(t));
    const dt = this.last ? Math.min(0.25, (now - this.last) / 1000) : 0;
    this.last = now;
    const s = this.s;
    if (this.playing && !this.scrubbing && s.N > 1) {
      this.time += dt * this.speed;
      const dur = s.N / s.fps;
      if (this.time >= dur) this.time %= dur;
      const f = Math.min(s.N - 1, Math.floor(this.time * s.fps + 1e-6));
      if (f !== this.frame) this.setFrame(f);
    }
    if (this.controls.update()) this.dirty = true;
    if (this.dirty) {
      this.dirty = false;
      this.render();
      this.renders++;
    }
    // Ready one animation frame after the first complete render, so it has been presented.
    if (!this.ready && this.renders > 0) {
      if (this.readyArmed) {
        this.ready = true;
        window.fingersynthReady = true;
        document.title = `${document.title} [ready]`;
      } else this.readyArmed = true;
    }
  }
}

function boot() {
  window.addEventListener('error', (e) => {
    if (!window.fingersynthReady) showError('The viewer hit an error', e.error ? e.error.stack || String(e.error) : e.message);
  });
  const node = $('fingersynth-scene');
  const text = node ? node.textContent.trim() : '';
  if (!text.startsWith('{')) showNoScene();
  else startFromText(text);
}

boot();
