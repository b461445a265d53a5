// The timeline canvas: every curve over all frames (each scaled to its own range, named in
// the legend with its unit and its value at the cursor), strips marking the frames where a
// capsule penetrates, a time axis, and the cursor. Click or drag on it to scrub.
import * as COLORS from './colors.js';

const LEGEND_H = 20;
const AXIS_H = 16;
const STRIP_H = 5;
const MARGIN_X = 12;

function fmt(v) {
  if (!Number.isFinite(v)) return '—';
  const a = Math.abs(v);
  if (a >= 100) return v.toFixed(0);
  if (a >= 10) return v.toFixed(1);
  return v.toFixed(2);
}

export class Timeline {
  constructor(canvas, scene, onScrub) {
    this.canvas = canvas;
    this.scene = scene;
    this.onScrub = onScrub;
    this.frame = 0;
    this.layer = document.createElement('canvas');
    this.curves = scene.curves.map((c, i) => {
      let lo = Infinity;
      let hi = -Infinity;
      for (const v of c.values) {
        if (Number.isFinite(v)) {
          lo = Math.min(lo, v);
          hi = Math.max(hi, v);
        }
      }
      if (!Number.isFinite(lo)) {
        lo = 0;
        hi = 1;
      }
      const max = hi;
      lo = Math.min(lo, 0);
      if (!(hi > lo)) hi = lo + 1;
      return { ...c, lo, hi, max, color: COLORS.CURVES[i % COLORS.CURVES.length] };
    });
    // Frames where any capsule of skeleton s penetrates.
    const { N, C, depth, capsules } = scene;
    this.strips = scene.skeletons.map((sk, s) => {
      const mask = new Uint8Array(N);
      const mine = capsules.filter((c) => c.skeleton === s).map((c) => c.index);
      for (let f = 0; f < N; f++) {
        for (const c of mine) {
          if (depth[f * C + c] > COLORS.PENETRATION_THRESHOLD_M) {
            mask[f] = 1;
            break;
          }
        }
      }
      return { name: sk.name, mask, color: s === 0 ? COLORS.PENETRATING : '#ff8080' };
    });
    this.dragging = false;
    canvas.addEventListener('pointerdown', (e) => {
      this.dragging = true;
      canvas.setPointerCapture(e.pointerId);
      this.onScrub(this.frameAt(e), 'start');
    });
    canvas.addEventListener('pointermove', (e) => {
      if (this.dragging) this.onScrub(this.frameAt(e), 'move');
    });
    const end = (e) => {
      if (!this.dragging) return;
      this.dragging = false;
      this.onScrub(this.frameAt(e), 'end');
    };
    canvas.addEventListener('pointerup', end);
    canvas.addEventListener('pointercancel', end);
    this.resize();
  }

  get plotTop() {
    return LEGEND_H + 4;
  }
  get plotBottom() {
    return this.h - AXIS_H - this.strips.length * (STRIP_H + 2) - 2;
  }
  x(f) {
    const N = this.scene.N;
    const w = this.w - 2 * MARGIN_X;
    return MARGIN_X + (N > 1 ? (f / (N - 1)) * w : w / 2);
  }
  frameAt(e) {
    const r = this.canvas.getBoundingClientRect();
    const N = this.scene.N;
    const t = (e.clientX - r.left - MARGIN_X) / Math.max(1, r.width - 2 * MARGIN_X);
    return Math.max(0, Math.min(N - 1, Math.round(t * (N - 1))));
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    const r = this.canvas.getBoundingClientRect();
    this.w = Math.max(50, r.width);
    this.h = Math.max(40, r.height);
    this.dpr = dpr;
    for (const c of [this.canvas, this.layer]) {
      c.width = Math.round(this.w * dpr);
      c.height = Math.round(this.h * dpr);
    }
    this.drawLayer();
    this.draw();
  }

  // The static part: grid, curves, penetration strips, time axis.
  drawLayer() {
    const g = this.layer.getContext('2d');
    const { w, h, dpr } = this;
    const { N, fps } = this.scene;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.fillStyle = '#1c1c1c';
    g.fillRect(0, 0, w, h);
    const top = this.plotTop;
    const bottom = this.plotBottom;
    g.fillStyle = '#232323';
    g.fillRect(MARGIN_X, top, w - 2 * MARGIN_X, bottom - top);

    // Time axis: ticks at round seconds (or fractions when the take is short).
    const dur = N / fps;
    const steps = [0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 30, 60, 120, 300];
    const pxPerSec = (w - 2 * MARGIN_X) / Math.max(dur, 1e-6);
    const step = steps.find((s) => s * pxPerSec >= 70) || 600;
    g.font = '11px sans-serif';
    g.textBaseline = 'top';
    g.textAlign = 'center';
    for (let t = 0; t <= dur + 1e-9; t += step) {
      const f = t * fps;
      if (f > N - 1 + 1e-6) break;
      const x = this.x(f);
      g.strokeStyle = '#333';
      g.beginPath();
      g.moveTo(x + 0.5, top);
      g.lineTo(x + 0.5, bottom);
      g.stroke();
      g.fillStyle = '#8a8a8a';
      g.fillText(`${+t.toFixed(2)} s`, Math.min(Math.max(x, MARGIN_X + 12), w - MARGIN_X - 12), h - AXIS_H + 2);
    }

    // Curves.
    const ph = bottom - top - 6;
    for (const c of this.curves) {
      const y = (v) => bottom - 3 - ((v - c.lo) / (c.hi - c.lo)) * ph;
      if (c.lo < 0) {
        g.strokeStyle = '#3a3a3a';
        g.beginPath();
        g.moveTo(MARGIN_X, y(0));
        g.lineTo(w - MARGIN_X, y(0));
        g.stroke();
      }
      g.strokeStyle = c.color;
      g.lineWidth = 1.5;
      g.beginPath();
      let pen = false;
      for (let f = 0; f < N; f++) {
        const v = c.values[f];
        if (!Number.isFinite(v)) {
          pen = false;
          continue;
        }
        if (pen) g.lineTo(this.x(f), y(v));
        else g.moveTo(this.x(f), y(v));
        pen = true;
        if (N === 1) g.lineTo(this.x(f) + 1, y(v));
      }
      g.stroke();
      g.lineWidth = 1;
    }

    // Penetration strips, one per skeleton.
    const fw = Math.max(1, (w - 2 * MARGIN_X) / Math.max(1, N - 1));
    this.strips.forEach((s, i) => {
      const sy = bottom + 2 + i * (STRIP_H + 2);
      g.fillStyle = '#262626';
      g.fillRect(MARGIN_X, sy, w - 2 * MARGIN_X, STRIP_H);
      g.fillStyle = s.color;
      for (let f = 0; f < N; f++) if (s.mask[f]) g.fillRect(this.x(f) - fw / 2, sy, fw, STRIP_H);
    });
  }

  setFrame(f) {
    this.frame = f;
    this.draw();
  }

  draw() {
    const g = this.canvas.getContext('2d');
    const { w, h, dpr } = this;
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.drawImage(this.layer, 0, 0);
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    const f = this.frame;

    // Legend: swatch, name, value at the cursor with unit, max over the take.
    g.font = '12px sans-serif';
    g.textBaseline = 'middle';
    g.textAlign = 'left';
    let x = MARGIN_X;
    const ly = LEGEND_H / 2 + 2;
    for (const c of this.curves) {
      const v = c.values[f];
      const text = `${c.name}: ${fmt(v)} ${c.unit}`.trimEnd();
      const extra = `  (max ${fmt(c.max)})`;
      g.fillStyle = c.color;
      g.fillRect(x, ly - 4, 14, 8);
      x += 19;
      g.fillStyle = '#e6e6e6';
      g.fillText(text, x, ly);
      x += g.measureText(text).width;
      g.fillStyle = '#8a8a8a';
      g.fillText(extra, x, ly);
      x += g.measureText(extra).width + 18;
    }
    if (this.curves.length === 0) {
      g.fillStyle = '#8a8a8a';
      g.fillText('no curves in this scene', x, ly);
      x += g.measureText('no curves in this scene').width + 18;
    }
    // Strip legend, right-aligned, where the curves' legend leaves room for it.
    g.textAlign = 'right';
    let rx = w - MARGIN_X;
    let need = 0;
    for (const s of this.strips) need += g.measureText(`penetrating (${s.name})`).width + 29;
    for (let i = rx - need >= x ? this.strips.length - 1 : -1; i >= 0; i--) {
      const s = this.strips[i];
      const t = `penetrating (${s.name})`;
      g.fillStyle = '#8a8a8a';
      g.fillText(t, rx, ly);
      rx -= g.measureText(t).width + 5;
      g.fillStyle = s.color;
      g.fillRect(rx - 10, ly - 3, 10, 6);
      rx -= 24;
    }

    // Cursor.
    const cx = Math.round(this.x(f)) + 0.5;
    g.strokeStyle = '#ffffff';
    g.lineWidth = 1;
    g.beginPath();
    g.moveTo(cx, this.plotTop - 2);
    g.lineTo(cx, h - AXIS_H);
    g.stroke();
    g.fillStyle = '#ffffff';
    g.beginPath();
    g.moveTo(cx - 5, this.plotTop - 4);
    g.lineTo(cx + 5, this.plotTop - 4);
    g.lineTo(cx, this.plotTop + 3);
    g.closePath();
    g.fill();
    // Curve values at the cursor as dots.
    const ph = this.plotBottom - this.plotTop - 6;
    for (const c of this.curves) {
      const v = c.values[f];
      if (!Number.isFinite(v)) continue;
      const y = this.plotBottom - 3 - ((v - c.lo) / (c.hi - c.lo)) * ph;
      g.fillStyle = c.color;
      g.beginPath();
      g.arc(cx, y, 3, 0, 2 * Math.PI);
      g.fill();
    }
  }
}
