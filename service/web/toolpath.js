// The job's path in the part frame (its machine coordinates), in 3D: coloured by the
// least leg margin, red where the program breaks a limit, the selected violation lit,
// the replay's current point on it, and the machinable volume's sections around it.
// Everything comes from the server (/toolpath, /workspace); this file only draws it.

import { prepare } from "./canvas.js";
import { Orbit } from "./orbit.js";
import { marginColour } from "./view3d.js";

export class ToolpathView {
  constructor(canvas) {
    this.canvas = canvas;
    this.path = null;
    this.spans = [];
    this.selected = null;
    this.time = null;
    this.envelope = null;
    this.stroke = 1;
    this.orbit = new Orbit(canvas, () => this.draw(), -0.6, 0.5, 0.9);
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** path: the job's /toolpath answer; spans: its violations; stroke: the legs' (mm). */
  set(path, spans, stroke) {
    this.path = path;
    this.spans = spans;
    this.stroke = stroke;
    this.selected = null;
    this.envelope = null;
    this.orbit.fit(path.position.length ? path.position : [[0, 0, 0]]);
    this.draw();
  }

  /** The workspace's /workspace answer at the program's tilt: its sections, drawn around
   * the path (the view then holds both). */
  setEnvelope(report) {
    this.envelope = report;
    const b = report.bounds_mm;
    const corners = [];
    for (const x of b.x) for (const y of b.y) for (const z of b.z) corners.push([x, y, z]);
    this.orbit.fit([...this.path.position, ...corners]);
    this.draw();
  }

  select(span) { this.selected = span; this.draw(); }

  setTime(t) { this.time = t; this.draw(); }

  /** Whether sample i lies in span s (by time, the way the checks reported it). */
  static within(path, i, s) { return path.t[i] >= s.t_start && path.t[i] <= s.t_end; }

  draw() {
    const drawn = prepare(this.canvas, "#f7fafc");
    const p = this.path;
    if (!drawn || !p) return;
    const { g, W, H } = drawn;
    const P = this.orbit.projection(W, H);
    if (this.envelope) {
      // each section's outline: the rows' first ends going up, their last ends coming
      // down; the ends of inner chords (a section with a hole) as dots
      g.strokeStyle = g.fillStyle = "rgba(113,128,150,.7)";
      g.lineWidth = 1;
      for (const s of this.envelope.sections) {
        if (!s.rows.length) continue;
        const ring = [...s.rows.map((r) => [r.x[0], r.y, s.z]),
          ...s.rows.slice().reverse().map((r) => [r.x.at(-1), r.y, s.z])];
        g.beginPath();
        ring.forEach((q, i) => (i ? g.lineTo(...P(q)) : g.moveTo(...P(q))));
        g.closePath();
        g.stroke();
        for (const row of s.rows) {
          for (const x of row.x.slice(1, -1)) {
            const [u, v] = P([x, row.y, s.z]);
            g.fillRect(u - 1, v - 1, 2, 2);
          }
        }
      }
    }
    const pos = p.position;
    let lit = 0;
    for (let i = 1; i < pos.length; i++) {
      const bad = this.spans.some((s) => ToolpathView.within(p, i, s));
      const on = this.selected && ToolpathView.within(p, i, this.selected);
      g.strokeStyle = on ? "#d53f8c" : bad ? "#c53030" : marginColour(p.margin_mm[i], this.stroke);
      g.lineWidth = on ? 5 : bad ? 3 : 1.5;
      g.beginPath(); g.moveTo(...P(pos[i - 1])); g.lineTo(...P(pos[i])); g.stroke();
      if (on) lit++;
    }
    this.canvas.dataset.lit = String(lit);
    if (this.time != null && pos.length) {
      let k = 0;
      while (k + 1 < p.t.length && p.t[k + 1] <= this.time) k++;
      const [u, v] = P(pos[k]);
      g.fillStyle = "#1a202c";
      g.beginPath(); g.arc(u, v, 4.5, 0, 2 * Math.PI); g.fill();
      this.canvas.dataset.point = pos[k].map((c) => c.toFixed(3)).join(",");
    }
    this.canvas.dataset.drawn = "true";
  }
}
