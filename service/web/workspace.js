// The machine's workspace: its sections at several heights (each row's chords as
// bars, in the plate frame) and the dexterous curve. Everything comes from the
// server's /workspace answer; this file only draws it.

import { prepare } from "./canvas.js";

export class WorkspaceView {
  constructor(canvas) {
    this.canvas = canvas;
    this.report = null;
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** report: the machine's /workspace answer (null: nothing to draw yet). */
  set(report) {
    this.report = report;
    this.canvas.dataset.drawn = "false";
    if (report) {
      const v = (report.volume_mm3 / 1e6).toFixed(2);
      const nul = report.dexterous_null_tilt_deg;
      this.canvas.setAttribute("aria-label", `The machinable volume: ${v} L at the home orientation`
        + (nul != null ? `; no point is reachable at every tilt beyond ${nul.toFixed(2)}°` : ""));
    }
    this.draw();
  }

  draw() {
    const drawn = prepare(this.canvas, "#f7fafc");
    const r = this.report;
    if (!drawn || !r) return;
    const { g, W, H } = drawn;
    const sections = r.sections;
    const curve = r.dexterous.length ? 1 : 0;
    const cols = sections.length + curve;
    const pad = 8, cw = (W - pad * (cols + 1)) / cols, ch = H - 2 * pad - 16;
    const [x0, x1] = r.bounds_mm.x, [y0, y1] = r.bounds_mm.y;
    const k = Math.min(cw / (x1 - x0), ch / (y1 - y0));
    const step = r.grid_mm || 1;
    g.font = "11px system-ui, sans-serif";
    sections.forEach((s, i) => {
      const left = pad + i * (cw + pad), mid = left + cw / 2, base = pad + 16 + ch / 2;
      const X = (x) => mid + (x - (x0 + x1) / 2) * k;
      const Y = (y) => base - (y - (y0 + y1) / 2) * k;
      g.fillStyle = "#2b6cb0";
      for (const row of s.rows) {
        for (let j = 0; j + 1 < row.x.length; j += 2) {
          g.fillRect(X(row.x[j]), Y(row.y + step / 2), (row.x[j + 1] - row.x[j]) * k, Math.max(step * k, 1));
        }
      }
      g.fillStyle = "#1a202c";
      g.fillText(`z ${s.z.toFixed(0)} mm`, left, pad + 10);
      g.strokeStyle = "#1a202c";
      g.beginPath(); g.moveTo(X(0) - 4, Y(0)); g.lineTo(X(0) + 4, Y(0));
      g.moveTo(X(0), Y(0) - 4); g.lineTo(X(0), Y(0) + 4); g.stroke();
    });
    if (curve) {
      const left = pad + sections.length * (cw + pad) + 24, w = cw - 28, top = pad + 16, h = ch - 16;
      const d = r.dexterous, tmax = d.at(-1).tilt_deg || 1, vmax = d[0].volume_mm3 || 1;
      g.strokeStyle = "#a0aec0";
      g.strokeRect(left, top, w, h);
      g.strokeStyle = "#2b6cb0";
      g.lineWidth = 2;
      g.beginPath();
      d.forEach((p, i) => {
        const x = left + (p.tilt_deg / tmax) * w, y = top + h - (p.volume_mm3 / vmax) * h;
        i ? g.lineTo(x, y) : g.moveTo(x, y);
      });
      g.stroke();
      g.lineWidth = 1;
      g.fillStyle = "#1a202c";
      g.fillText("volume at every tilt up to θ", left, pad + 10);
      g.fillText("0°", left, top + h + 12);
      g.fillText(`${tmax.toFixed(1)}° (null)`, left + w - 56, top + h + 12);
      g.fillText(`${(vmax / 1e6).toFixed(1)} L`, left - 22, top + 8);
    }
    this.canvas.dataset.drawn = "true";
  }
}
