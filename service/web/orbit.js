// A view that turns about a centre: drag or arrow keys set azimuth and elevation, and
// project() maps a point (mm) to the canvas in perspective. Shared by the 3D views.

export class Orbit {
  constructor(canvas, redraw, az = -0.6, el = 0.45, fill = 0.55) {
    this.fill = fill; // the share of the canvas's half-size the view's sphere takes
    this.az = az;
    this.el = el;
    this.center = [0, 0, 0];
    this.radius = 1;
    let drag = null;
    canvas.addEventListener("pointerdown", (e) => {
      drag = { x: e.clientX, y: e.clientY, az: this.az, el: this.el };
      canvas.setPointerCapture(e.pointerId);
    });
    canvas.addEventListener("pointermove", (e) => {
      if (!drag) return;
      this.az = drag.az - (e.clientX - drag.x) * 0.01;
      this.el = Math.max(-1.4, Math.min(1.4, drag.el + (e.clientY - drag.y) * 0.01));
      redraw();
    });
    canvas.addEventListener("pointerup", () => { drag = null; });
    canvas.addEventListener("keydown", (e) => {
      const step = { ArrowLeft: [0.1, 0], ArrowRight: [-0.1, 0], ArrowUp: [0, 0.1], ArrowDown: [0, -0.1] }[e.key];
      if (!step) return;
      e.preventDefault();
      this.az += step[0];
      this.el = Math.max(-1.4, Math.min(1.4, this.el + step[1]));
      redraw();
    });
  }

  /** Centre (of their bounding box) and radius from the points (each [x, y, z]) the view
   * must hold. */
  fit(points) {
    this.center = [0, 1, 2].map((j) => {
      let lo = Infinity, hi = -Infinity;
      for (const p of points) { lo = Math.min(lo, p[j]); hi = Math.max(hi, p[j]); }
      return points.length ? (lo + hi) / 2 : 0;
    });
    this.radius = Math.max(1e-9, ...points.map((p) => Math.hypot(p[0] - this.center[0],
      p[1] - this.center[1], p[2] - this.center[2])));
  }

  /** The projection for a canvas W × H (CSS pixels): point → [x, y]. */
  projection(W, H) {
    const [cx, cy, cz] = this.center;
    const ca = Math.cos(this.az), sa = Math.sin(this.az), ce = Math.cos(this.el), se = Math.sin(this.el);
    const D = 3.5 * this.radius;
    const f = this.fill * Math.min(W, H) * (D - this.radius) / this.radius;
    return (p) => {
      const x = p[0] - cx, y = p[1] - cy, z = p[2] - cz;
      const x1 = x * ca + y * sa, y1 = -x * sa + y * ca;
      const y2 = y1 * ce - z * se, z2 = y1 * se + z * ce;
      const k = f / (D + y2);
      return [W / 2 + x1 * k, H / 2 - z2 * k];
    };
  }
}
