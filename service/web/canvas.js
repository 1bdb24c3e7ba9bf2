// A canvas sized to its box at the screen's pixel ratio, cleared to a background.

/** {g, W, H} in CSS pixels, or null while the canvas has no size (hidden). */
export function prepare(canvas, background) {
  const dpr = window.devicePixelRatio || 1;
  const W = canvas.clientWidth, H = canvas.clientHeight;
  if (!W || !H) return null;
  if (canvas.width !== Math.round(W * dpr)) canvas.width = Math.round(W * dpr);
  if (canvas.height !== Math.round(H * dpr)) canvas.height = Math.round(H * dpr);
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.fillStyle = background;
  g.fillRect(0, 0, W, H);
  return { g, W, H };
}
