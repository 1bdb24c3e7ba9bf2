// The platform in 3D on a plain canvas: base, plate, six legs coloured by their margin
// to the stroke ends, and the fixed tool. Positions come from the server in the base
// frame (mm); this file only projects them, it knows no kinematics.

import { prepare } from "./canvas.js";
import { Orbit } from "./orbit.js";

/** A leg's colour from its margin to the nearer stroke end (mm) and the stroke. */
export function marginColour(margin, stroke) {
  if (margin < 0) return "#9b2c2c";
  const f = margin / stroke;
  if (f < 0.05) return "#e53e3e";
  if (f < 0.15) return "#dd6b20";
  return "#38a169";
}

export class PlatformView {
  constructor(canvas) {
    this.canvas = canvas;
    this.geometry = null;
    this.frame = null;
    this.orbit = new Orbit(canvas, () => this.draw());
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  /** geometry: the machine's /geometry answer. */
  setGeometry(geometry) {
    this.geometry = geometry;
    this.orbit.fit([...geometry.base_joints, ...geometry.home_plate_joints, geometry.tool_tip]);
    const lengths = geometry.home_lengths;
    this.show({
      plate: geometry.home_plate_joints,
      margin: lengths.map((l) => Math.min(l - geometry.length_min, geometry.length_max - l)),
    });
  }

  /** frame: {plate: 6 × [x, y, z] in the base frame, margin: 6 mm}. */
  show(frame) {
    this.frame = frame;
    const g = this.geometry;
    if (g) {
      const words = frame.margin.map((m, i) => `leg ${i + 1} ${m.toFixed(1)} mm`).join(", ");
      this.canvas.setAttribute("aria-label", `The hexapod; margins to the stroke ends: ${words}`);
    }
    this.draw();
  }

  draw() {
    const drawn = prepare(this.canvas, "#f7fafc");
    if (!drawn) return;
    const { g, W, H } = drawn;
    const geo = this.geometry, fr = this.frame;
    if (!geo || !fr) return;
    const P = this.orbit.projection(W, H);
    const radius = this.orbit.radius;
    const polygon = (pts, fill, stroke) => {
      g.beginPath();
      pts.forEach((p, i) => (i ? g.lineTo(...P(p)) : g.moveTo(...P(p))));
      g.closePath();
      g.fillStyle = fill;
      g.fill();
      g.strokeStyle = stroke;
      g.lineWidth = 1.5;
      g.stroke();
    };
    // base frame axes at the origin
    const axis = radius * 0.35;
    [["#e53e3e", [axis, 0, 0], "x"], ["#38a169", [0, axis, 0], "y"], ["#3182ce", [0, 0, axis], "z"]]
      .forEach(([col, tip, name]) => {
        g.strokeStyle = col;
        g.lineWidth = 1.5;
        g.beginPath(); g.moveTo(...P([0, 0, 0])); g.lineTo(...P(tip)); g.stroke();
        g.fillStyle = col;
        g.font = "11px system-ui, sans-serif";
        g.fillText(name, ...P(tip));
      });
    polygon(geo.base_joints, "rgba(113,128,150,.35)", "#4a5568");
    fr.plate.forEach((top, i) => {
      g.strokeStyle = marginColour(fr.margin[i], geo.stroke_mm);
      g.lineWidth = 4;
      g.lineCap = "round";
      g.beginPath(); g.moveTo(...P(geo.base_joints[i])); g.lineTo(...P(top)); g.stroke();
      g.fillStyle = "#1a202c";
      g.font = "11px system-ui, sans-serif";
      const [bx, by] = P(geo.base_joints[i]);
      g.fillText(String(i + 1), bx + 4, by + 12);
    });
    polygon(fr.plate, "rgba(43,108,176,.35)", "#2b6cb0");
    // the fixed tool: a spindle coming down to its tip
    const tip = geo.tool_tip;
    const top = [tip[0], tip[1], tip[2] + radius * 0.5];
    g.strokeStyle = "#2d3748";
    g.lineWidth = 6;
    g.beginPath(); g.moveTo(...P(top)); g.lineTo(...P(tip)); g.stroke();
    g.fillStyle = "#e53e3e";
    g.beginPath(); g.arc(...P(tip), 3.5, 0, 2 * Math.PI); g.fill();
  }
}
