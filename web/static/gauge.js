// The gauge figure (thesis 2.6.2): its maths, pure and tested under node, and its
// drawing on a 2D canvas context. View space: +x right, +y up, +z toward the viewer.

export const NEEDLE = 24; // image px; the disk's radius is 3/4 of the needle's length
export const DEG = Math.PI / 180;
// Dragging points the needle: the pointer's offset from the gauge, on a sphere of this
// radius (image px), which is also the touch handle's ring.
export const DRAG_RADIUS = 3 * NEEDLE;
// The arrow keys' step: slant by 3°, tilt by 6°.
export const SLANT_STEP = Math.PI / 60;
export const TILT_STEP = 2 * SLANT_STEP;
// Practice feedback's guide: an angle under GOOD_DEG is a good setting, under CLOSE_DEG
// close (most settings in the thesis's study erred by 20–35°).
export const GOOD_DEG = 15;
export const CLOSE_DEG = 30;

export function unit(n) {
  const l = Math.hypot(...n);
  return l > 0 ? n.map((v) => v / l) : [0, 0, 1];
}
export function fromSlantTilt(s, t) { return [Math.sin(s) * Math.cos(t), Math.sin(s) * Math.sin(t), Math.cos(s)]; }
/** `[slant, tilt]` of a unit normal: slant in [0, π], tilt in (−π, π] (0 when the
 * normal points at the viewer, where the tilt is undefined). */
export function slantTilt(n) {
  const slant = Math.acos(Math.max(-1, Math.min(1, n[2])));
  return [slant, Math.hypot(n[0], n[1]) < 1e-9 ? 0 : Math.atan2(n[1], n[0])];
}
/** An angle in [−π, π): the tilt after any number of turns. */
export function wrap(a) {
  const t = (a + Math.PI) % (2 * Math.PI);
  return (t < 0 ? t + 2 * Math.PI : t) - Math.PI;
}

/** The normal a drag to `(dx, dy)` image px from the gauge's centre points (+dy down, as
 * on screen): on a sphere of radius `R`, clamped to its rim, never away from the viewer. */
export function aim(dx, dy, R = DRAG_RADIUS) {
  const d = Math.hypot(dx, dy);
  const k = d > R ? R / d : 1;
  const x = (dx * k) / R, y = (-dy * k) / R;
  return unit([x, y, Math.sqrt(Math.max(0, 1 - x * x - y * y))]);
}

/** `[slant, tilt]` after an arrow key (`null` for any other key): up and down change the
 * slant within [0, π/2], left and right the tilt, wrapped. */
export function turn([slant, tilt], key) {
  if (key === "ArrowLeft") return [slant, wrap(tilt + TILT_STEP)];
  if (key === "ArrowRight") return [slant, wrap(tilt - TILT_STEP)];
  if (key === "ArrowUp") return [Math.min(Math.PI / 2, slant + SLANT_STEP), tilt];
  if (key === "ArrowDown") return [Math.max(0, slant - SLANT_STEP), tilt];
  return null;
}

/** The angle between two normals, degrees, in [0, 180] (NaN never: the dot is clamped). */
export function angleDeg(a, b) {
  const [ua, ub] = [unit(a), unit(b)];
  const dot = ua[0] * ub[0] + ua[1] * ub[1] + ua[2] * ub[2];
  return Math.acos(Math.max(-1, Math.min(1, dot))) / DEG;
}

/** How a practice setting did, by the guide: `good`, `close` or `off`. */
export function grade(deg) {
  if (deg < GOOD_DEG) return "good";
  if (deg < CLOSE_DEG) return "close";
  return "off";
}

export const GAUGE_COLOURS = {
  set: { fill: "rgba(40, 200, 90, 0.55)", line: "rgb(10, 90, 30)", needle: "rgb(200, 30, 30)" },
  truth: { fill: "rgba(255, 170, 20, 0.45)", line: "rgb(150, 80, 0)", needle: "rgb(40, 60, 200)" },
};

/** Orthographic projection of the disk (an ellipse) and the needle, view space +y up. */
export function drawGauge(ctx, cx, cy, n, needle, colours = GAUGE_COLOURS.set) {
  const r = 0.75 * needle;
  const len = Math.hypot(n[0], n[1]);
  const angle = len > 1e-9 ? Math.atan2(-n[1], n[0]) : 0;
  ctx.save();
  ctx.beginPath();
  ctx.ellipse(cx, cy, Math.max(r * Math.abs(n[2]), 0.5), r, angle, 0, 2 * Math.PI);
  ctx.fillStyle = colours.fill;
  ctx.strokeStyle = colours.line;
  ctx.lineWidth = 1.5;
  ctx.fill();
  ctx.stroke();
  ctx.beginPath();
  ctx.moveTo(cx, cy);
  ctx.lineTo(cx + needle * n[0], cy - needle * n[1]);
  ctx.strokeStyle = colours.needle;
  ctx.lineWidth = 3;
  ctx.stroke();
  ctx.restore();
}

/** The gauge `n` at `at` on a trial's canvas, with its enlarged copy in the corner, and
 * the dashed drag ring of radius `ring` when given. */
export function drawOnStimulus(canvas, at, n, colours, ring) {
  const ctx = canvas.getContext("2d");
  const cx = at[0] + 0.5, cy = at[1] + 0.5;
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (ring) {
    ctx.save();
    ctx.setLineDash([4, 4]);
    ctx.strokeStyle = "rgba(30, 60, 120, 0.35)";
    ctx.beginPath(); ctx.arc(cx, cy, ring, 0, 2 * Math.PI); ctx.stroke();
    ctx.restore();
  }
  ctx.fillStyle = "rgba(255, 255, 255, 0.85)";
  ctx.beginPath(); ctx.arc(54, 54, 50, 0, 2 * Math.PI); ctx.fill();
  drawGauge(ctx, 54, 54, n, 3 * NEEDLE / 2, colours);
  drawGauge(ctx, cx, cy, n, NEEDLE, colours);
}

/** Practice feedback: the participant's setting and the surface's true orientation side
 * by side, each enlarged on its own white disk with its name under it, so that neither
 * hides the other. `labels` are the two names. */
export function drawComparison(canvas, yours, truth, labels) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  const r = Math.min(w / 4, (h * 0.83) / 2) - 4;
  const needle = r / 1.2;
  [[yours, GAUGE_COLOURS.set, labels[0]], [truth, GAUGE_COLOURS.truth, labels[1]]].forEach(([n, colours, label], i) => {
    const cx = (w / 4) * (1 + 2 * i), cy = r + 4;
    ctx.fillStyle = "#fff";
    ctx.strokeStyle = "#99a";
    ctx.lineWidth = 1;
    ctx.beginPath(); ctx.arc(cx, cy, r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    drawGauge(ctx, cx, cy, n, needle, colours);
    ctx.fillStyle = "#222";
    ctx.font = `600 ${Math.round(h / 11)}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    ctx.fillText(label, cx, 2 * r + h / 17);
  });
}

/** The points of the instructions' ball where gauges are shown set correctly: image
 * offsets from its centre in units of its radius (the surface's normal there is
 * `[x, -y, sqrt(1 − x² − y²)]`), from head-on to steeply slanted. */
export const BALL_GAUGES = [[0, 0], [-0.55, -0.35], [0.62, -0.3], [-0.3, 0.62], [0.72, 0.45]];

/** The normal of a ball's surface at image offset `(x, y)` (units of its radius, +y
 * down), or null off the ball. */
export function ballNormal(x, y) {
  const z2 = 1 - x * x - y * y;
  return z2 < 0 ? null : [x, -y, Math.sqrt(z2)];
}

/** A shaded ball with gauges set correctly at BALL_GAUGES: how a disk lies on a surface
 * that turns away (a flat circle where it faces the viewer, a narrow ellipse where it
 * slants). */
export function drawBall(canvas) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height;
  const r = Math.min(w, h) / 2 - 6, cx = w / 2, cy = h / 2;
  ctx.clearRect(0, 0, w, h);
  const shade = ctx.createRadialGradient(cx - r / 3, cy - r / 3, r / 10, cx, cy, r);
  shade.addColorStop(0, "#f4f4f4");
  shade.addColorStop(1, "#8a8a8a");
  ctx.fillStyle = shade;
  ctx.beginPath(); ctx.arc(cx, cy, r, 0, 2 * Math.PI); ctx.fill();
  for (const [x, y] of BALL_GAUGES) {
    drawGauge(ctx, cx + x * r, cy + y * r, ballNormal(x, y), r / 4, GAUGE_COLOURS.truth);
  }
}

/** A ring around the gauge's point on a stimulus's canvas: where the feedback's gauges
 * stood, without hiding the surface there. */
export function drawMarker(canvas, at) {
  const ctx = canvas.getContext("2d");
  const cx = at[0] + 0.5, cy = at[1] + 0.5;
  ctx.save();
  for (const [colour, width] of [["rgba(255, 255, 255, 0.9)", 5], ["rgb(200, 30, 30)", 2.5]]) {
    ctx.strokeStyle = colour;
    ctx.lineWidth = width;
    ctx.beginPath(); ctx.arc(cx, cy, NEEDLE * 1.1, 0, 2 * Math.PI); ctx.stroke();
  }
  ctx.restore();
}
