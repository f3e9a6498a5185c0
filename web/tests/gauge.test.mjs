// The gauge's maths (web/static/gauge.js): slant/tilt ↔ normal, drag → normal, the
// arrow keys with the tilt's wrap-around, the angle between two settings, the guide.
import test from "node:test";
import assert from "node:assert/strict";
import {
  BALL_GAUGES, CLOSE_DEG, DEG, DRAG_RADIUS, ballNormal, GOOD_DEG, SLANT_STEP, TILT_STEP, aim, angleDeg, fromSlantTilt, grade, slantTilt, turn,
  unit, wrap,
} from "../static/gauge.js";

const close = (a, b, eps = 1e-9) => assert.ok(Math.abs(a - b) <= eps, `${a} vs ${b}`);
// A seeded generator: the same cases on every run.
function rng(seed) { return () => { seed = (seed * 1103515245 + 12345) % 2147483648; return seed / 2147483648; }; }

test("slant and tilt round-trip through the normal", () => {
  const r = rng(7);
  for (let i = 0; i < 2000; i++) {
    const s = r() * Math.PI, t = -Math.PI + 2 * Math.PI * r();
    const n = fromSlantTilt(s, t);
    close(Math.hypot(...n), 1);
    const [s2, t2] = slantTilt(n);
    close(s2, s, 1e-7);
    // The tilt is undefined at the poles (0 there) and otherwise comes back.
    if (Math.sin(s) > 1e-6) close(Math.cos(t2 - t), 1, 1e-9);
  }
  // At the pole the tilt is 0, never NaN.
  assert.deepEqual(slantTilt([0, 0, 1]), [0, 0]);
  const [s, t] = slantTilt([0, 0, -1]);
  close(s, Math.PI);
  assert.equal(t, 0);
  // A normal a hair out of the unit sphere still gives a slant (acos clamped).
  assert.ok(Number.isFinite(slantTilt([0, 0, 1 + 1e-12])[0]));
});

test("a drag points the needle toward the pointer, clamped to the rim, never away", () => {
  aim(0, 0).forEach((v, i) => close(v, [0, 0, 1][i]));
  const right = aim(DRAG_RADIUS / 2, 0);
  assert.ok(right[0] > 0 && Math.abs(right[1]) < 1e-12 && right[2] > 0);
  // Screen y points down; the needle's y up.
  assert.ok(aim(0, -10)[1] > 0);
  // Beyond the ring: on the rim (edge-on), still a unit vector, z never negative.
  const far = aim(10 * DRAG_RADIUS, 0);
  close(far[0], 1);
  close(far[2], 0);
  const r = rng(11);
  for (let i = 0; i < 2000; i++) {
    const n = aim((r() - 0.5) * 6 * DRAG_RADIUS, (r() - 0.5) * 6 * DRAG_RADIUS);
    close(Math.hypot(...n), 1, 1e-12);
    assert.ok(n[2] >= 0, `${n}`);
  }
  assert.deepEqual(unit([0, 0, 0]), [0, 0, 1], "a zero vector is no NaN");
});

test("the arrow keys turn the gauge; the tilt wraps, the slant stops at 0 and 90°", () => {
  let st = [10 * DEG, 170 * DEG];
  st = turn(st, "ArrowLeft");
  close(st[1], wrap(170 * DEG + TILT_STEP));
  assert.ok(st[1] >= -Math.PI && st[1] < Math.PI, "wrapped into [−π, π)");
  // A full turn by keys comes back to the start.
  let t = [40 * DEG, 0];
  for (let i = 0; i < Math.round((2 * Math.PI) / TILT_STEP); i++) t = turn(t, "ArrowRight");
  close(Math.cos(t[1]), 1, 1e-9);
  let s = [0, 0];
  s = turn(s, "ArrowDown");
  assert.equal(s[0], 0);
  for (let i = 0; i < 100; i++) s = turn(s, "ArrowUp");
  close(s[0], Math.PI / 2);
  close(turn([0, 0], "ArrowUp")[0], SLANT_STEP);
  assert.equal(turn([0, 0], "a"), null);
  close(wrap(Math.PI), -Math.PI);
  close(wrap(-3 * Math.PI), -Math.PI);
  close(wrap(7), 7 - 2 * Math.PI);
});

test("the angle between settings, and the guide", () => {
  close(angleDeg([0, 0, 1], [0, 0, 1]), 0);
  close(angleDeg([0, 0, 1], [0, 0, -1]), 180);
  close(angleDeg([1, 0, 0], [0, 1, 0]), 90);
  // Rounding that pushes the dot past 1 gives 0, never NaN.
  const n = unit([0.3, 0.4, 0.866]);
  assert.ok(Number.isFinite(angleDeg(n, n.map((v) => v * (1 + 1e-15)))));
  assert.equal(grade(0), "good");
  assert.equal(grade(GOOD_DEG - 0.01), "good");
  assert.equal(grade(GOOD_DEG), "close");
  assert.equal(grade(CLOSE_DEG), "off");
  assert.equal(grade(180), "off");
});

test("the instructions' ball shows gauges from head-on to steeply slanted", () => {
  const slants = BALL_GAUGES.map(([x, y]) => Math.acos(ballNormal(x, y)[2]) / DEG);
  assert.equal(Math.min(...slants), 0);
  assert.ok(Math.max(...slants) > 55, `${slants}`);
  for (const [x, y] of BALL_GAUGES) close(Math.hypot(...ballNormal(x, y)), 1, 1e-12);
  assert.equal(ballNormal(0.8, 0.8), null, "off the ball");
  // Screen y down, normal y up.
  assert.ok(ballNormal(0, -0.5)[1] > 0);
});
