// The leg plot: six extensions against time from a server-side min/max envelope,
// the stroke band, violation spans, a time cursor; zoom and pan reload the envelope
// for the visible window only, so a long job never sends its samples here.

import { prepare } from "./canvas.js";

export const LEG_COLOURS = ["#2b6cb0", "#dd6b20", "#38a169", "#805ad5", "#d53f8c", "#319795"];
const PAD = { left: 52, right: 12, top: 12, bottom: 30 };

/** Tick values covering [a, b] at a 1-2-5 step giving about `count` ticks. */
export function ticks(a, b, count) {
  const span = b - a;
  if (!(span > 0)) return [a];
  const raw = span / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((k) => k * mag).find((s) => s >= raw);
  const out = [];
  for (let v = Math.ceil(a / step) * step; v <= b + step * 1e-9; v += step) out.push(+v.toPrecision(12));
  return out;
}

export class LegPlot {
  constructor(canvas, load, onTime) {
    this.canvas = canvas;
    this.load = load; // (t0, t1, points) => Promise<envelope>
    this.onTime = onTime;
    this.env = null;
    this.full = null;
    this.spans = [];
    this.selected = null;
    this.cursor = null;
    this.view = [0, 1];
    this.duration = 1;
    this.request = 0;
    this.bind();
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  async reset(duration, spans) {
    this.duration = Math.max(duration, 1e-6);
    this.view = [0, this.duration];
    this.spans = spans;
    this.selected = null;
    this.full = await this.load(null, null, this.points());
    this.env = this.full;
    this.draw();
  }

  points() {
    return Math.max(50, Math.min(5000, Math.round(this.canvas.clientWidth || 600)));
  }

  /** Show [t0, t1] and fetch its envelope (coalesced: only the latest request is drawn). */
  setView(t0, t1) {
    const span = Math.max(t1 - t0, Math.min(this.duration, 0.02));
    t0 = Math.max(0, Math.min(t0, this.duration - span));
    this.view = [t0, Math.min(this.duration, t0 + span)];
    this.draw();
    clearTimeout(this.timer);
    const id = ++this.request;
    this.timer = setTimeout(async () => {
      const whole = this.view[0] <= 0 && this.view[1] >= this.duration;
      const env = whole ? this.full : await this.load(this.view[0], this.view[1], this.points());
      if (id === this.request) {
        this.env = env;
        this.draw();
      }
    }, 120);
  }

  zoom(factor, at) {
    const [a, b] = this.view;
    const c = at ?? (a + b) / 2;
    this.setView(c - (c - a) * factor, c + (b - c) * factor);
  }

  pan(fraction) {
    const [a, b] = this.view;
    const d = (b - a) * fraction;
    this.setView(a + d, b + d);
  }

  highlight(span) {
    this.selected = span;
    if (span) {
      const width = Math.max(span.t_end - span.t_start, this.duration / 200);
      const mid = (span.t_start + span.t_end) / 2;
      this.setView(mid - width * 2, mid + width * 2);
      this.setCursor(span.t_start);
    }
    this.draw();
  }

  setCursor(t) {
    this.cursor = t;
    this.draw();
  }

  timeAt(clientX) {
    const r = this.canvas.getBoundingClientRect();
    const w = r.width - PAD.left - PAD.right;
    const f = (clientX - r.left - PAD.left) / w;
    return this.view[0] + Math.max(0, Math.min(1, f)) * (this.view[1] - this.view[0]);
  }

  bind() {
    const c = this.canvas;
    let drag = null;
    c.addEventListener("wheel", (e) => {
      e.preventDefault();
      this.zoom(e.deltaY > 0 ? 1.25 : 0.8, this.timeAt(e.clientX));
    }, { passive: false });
    c.addEventListener("pointerdown", (e) => {
      drag = { x: e.clientX, view: [...this.view], moved: false };
      c.setPointerCapture(e.pointerId);
    });
    c.addEventListener("pointermove", (e) => {
      if (!drag) return;
      const dx = e.clientX - drag.x;
      if (Math.abs(dx) > 3) drag.moved = true;
      if (!drag.moved) return;
      const w = c.clientWidth - PAD.left - PAD.right;
      const dt = (-dx / w) * (drag.view[1] - drag.view[0]);
      this.setView(drag.view[0] + dt, drag.view[1] + dt);
    });
    c.addEventListener("pointerup", (e) => {
      if (drag && !drag.moved) this.onTime(this.timeAt(e.clientX));
      drag = null;
    });
    c.addEventListener("dblclick", () => this.setView(0, this.duration));
    c.addEventListener("keydown", (e) => {
      const keys = {
        "+": () => this.zoom(0.8), "=": () => this.zoom(0.8), "-": () => this.zoom(1.25),
        ArrowLeft: () => this.pan(-0.2), ArrowRight: () => this.pan(0.2),
        0: () => this.setView(0, this.duration),
      };
      if (keys[e.key]) {
        e.preventDefault();
        keys[e.key]();
      }
    });
  }

  draw() {
    const drawn = prepare(this.canvas, "#fff");
    if (!drawn) return;
    const { g, W, H } = drawn;
    const env = this.env;
    if (!env) return;
    const [t0, t1] = this.view;
    const pw = W - PAD.left - PAD.right, ph = H - PAD.top - PAD.bottom;
    let lo = Infinity, hi = -Infinity;
    for (let k = 0; k < env.min.length; k++) {
      if (env.t_end[k] < t0 || env.t_start[k] > t1) continue;
      for (let i = 0; i < 6; i++) {
        lo = Math.min(lo, env.min[k][i]);
        hi = Math.max(hi, env.max[k][i]);
      }
    }
    if (!isFinite(lo)) { lo = 0; hi = env.stroke_mm; }
    const pad = Math.max((hi - lo) * 0.08, 0.5);
    lo -= pad; hi += pad;
    const X = (t) => PAD.left + ((t - t0) / (t1 - t0)) * pw;
    const Y = (v) => PAD.top + (1 - (v - lo) / (hi - lo)) * ph;
    const clampY = (v) => Math.max(PAD.top, Math.min(PAD.top + ph, Y(v)));
    // outside the stroke: red; the stroke itself: green
    g.fillStyle = "#fff0f0";
    g.fillRect(PAD.left, PAD.top, pw, ph);
    g.fillStyle = "#eefaf1";
    g.fillRect(PAD.left, clampY(env.stroke_mm), pw, clampY(0) - clampY(env.stroke_mm));
    // violation spans, the selected one outlined
    for (const s of this.spans) {
      if (s.t_end < t0 || s.t_start > t1) continue;
      const x0 = X(Math.max(s.t_start, t0)), x1 = X(Math.min(s.t_end, t1));
      g.fillStyle = s === this.selected ? "rgba(197,48,48,.45)" : "rgba(197,48,48,.2)";
      g.fillRect(x0, PAD.top, Math.max(x1 - x0, 2), ph);
      if (s === this.selected) {
        g.strokeStyle = "#c53030";
        g.lineWidth = 2;
        g.strokeRect(x0, PAD.top, Math.max(x1 - x0, 2), ph);
      }
    }
    // grid and axes
    g.strokeStyle = "#e2e8f0";
    g.fillStyle = "#4a5568";
    g.lineWidth = 1;
    g.font = "11px system-ui, sans-serif";
    g.textAlign = "right";
    g.textBaseline = "middle";
    for (const v of ticks(lo, hi, Math.max(3, ph / 40))) {
      g.beginPath(); g.moveTo(PAD.left, Y(v)); g.lineTo(PAD.left + pw, Y(v)); g.stroke();
      g.fillText(String(v), PAD.left - 4, Y(v));
    }
    g.textAlign = "center";
    g.textBaseline = "top";
    for (const t of ticks(t0, t1, Math.max(3, pw / 90))) {
      g.beginPath(); g.moveTo(X(t), PAD.top); g.lineTo(X(t), PAD.top + ph); g.stroke();
      g.fillText(String(t), X(t), PAD.top + ph + 4);
    }
    // the legs: a band from min to max per bucket, its outline in the leg's colour
    g.save();
    g.beginPath();
    g.rect(PAD.left, PAD.top, pw, ph);
    g.clip();
    const n = env.min.length;
    for (let i = 0; i < 6; i++) {
      g.beginPath();
      for (let k = 0; k < n; k++) g.lineTo(X((env.t_start[k] + env.t_end[k]) / 2), Y(env.max[k][i]));
      for (let k = n - 1; k >= 0; k--) g.lineTo(X((env.t_start[k] + env.t_end[k]) / 2), Y(env.min[k][i]));
      g.closePath();
      g.strokeStyle = LEG_COLOURS[i];
      g.fillStyle = LEG_COLOURS[i] + "55";
      g.lineWidth = 1.2;
      g.fill();
      g.stroke();
    }
    g.restore();
    if (this.cursor != null && this.cursor >= t0 && this.cursor <= t1) {
      g.strokeStyle = "#1a202c";
      g.lineWidth = 1.5;
      g.beginPath(); g.moveTo(X(this.cursor), PAD.top); g.lineTo(X(this.cursor), PAD.top + ph); g.stroke();
    }
    g.strokeStyle = "#718096";
    g.strokeRect(PAD.left, PAD.top, pw, ph);
  }
}
