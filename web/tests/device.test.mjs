// Fitting a stimulus to the window (web/static/device.js), and the watch over a trial's
// clock: never scaled up, controls beside it when held sideways, "small" below the
// study's minimum, and the reasons a time does not count.
import test from "node:test";
import assert from "node:assert/strict";
import { SIDE_COLUMN_PX, Watch, deviceChanged, fit, screenBigEnough } from "../static/device.js";

const size = [512, 512];

test("a stimulus is shown at its own size where it fits, never larger", () => {
  assert.deepEqual(fit({ width: 868, height: 800, size, min: 300, controls: 200 }), { layout: "stack", px: 512, need: 300, portrait: false });
  const huge = fit({ width: 3000, height: 3000, size, min: 300 });
  assert.equal(huge.px, 512);
  // A small stimulus is never enlarged to the minimum: its own width is enough.
  assert.equal(fit({ width: 1000, height: 1000, size: [200, 200], min: 300 }).layout, "stack");
});

test("a phone upright stacks the controls; held sideways they go beside it", () => {
  const portrait = fit({ width: 374, height: 844, size, min: 300, controls: 220 });
  assert.deepEqual([portrait.layout, portrait.px], ["stack", 374]);
  const landscape = fit({ width: 828, height: 390, size, min: 300, controls: 220 });
  assert.equal(landscape.layout, "side");
  assert.ok(landscape.px >= 300 && landscape.px <= 390, `${landscape.px}`);
  assert.ok(landscape.px + SIDE_COLUMN_PX <= 828);
});

test("below the minimum the page asks to turn or enlarge instead", () => {
  const f = fit({ width: 552, height: 300, size, min: 300, controls: 220 });
  assert.equal(f.layout, "small");
  assert.ok(f.px < 300);
  assert.equal(fit({ width: 0, height: 0, size, min: 300 }).px, 0, "no negative size");
  // A minimum of 0 shows any window something.
  assert.notEqual(fit({ width: 100, height: 100, size, min: 0 }).layout, "small");
  // Non-square stimuli keep their aspect in the height they are given.
  assert.equal(fit({ width: 2000, height: 216, size: [600, 300], min: 0, controls: 200 }).px, 400);
});

test("the screen check works in either orientation", () => {
  assert.ok(screenBigEnough([360, 640], 390, 844));
  assert.ok(screenBigEnough([360, 640], 844, 390));
  assert.ok(!screenBigEnough([1024, 700], 390, 844));
});

test("a device change is any recorded value, the stimulus size once recorded", () => {
  const d = { screen_width: 390, screen_height: 844, viewport_width: 390, viewport_height: 700, device_pixel_ratio: 3, user_agent: "x", pointer: "touch" };
  assert.ok(deviceChanged(null, d));
  assert.ok(!deviceChanged(d, { ...d }));
  assert.ok(deviceChanged(d, { ...d, viewport_width: 844 }));
  assert.ok(!deviceChanged(d, { ...d, stimulus_css_px: 374 }), "a first size is no change");
  assert.ok(deviceChanged({ ...d, stimulus_css_px: 374 }, { ...d, stimulus_css_px: 300 }));
});

test("the watch: hidden time, outages, resizes, and pauses left out of the time", () => {
  let t = 0;
  const w = new Watch(() => t);
  w.start(0);
  t = 100; w.away(true);
  t = 400; w.away(false);
  t = 500; w.connection(true);
  t = 6500; w.connection(false);
  t = 7000; w.pause();
  w.resized();
  t = 9000; w.resume();
  const { signals, pausedMs } = w.stop(10000);
  assert.deepEqual(signals, { hidden_ms: 300, focus_losses: 1, fullscreen_exits: 0, outage_ms: 6000, resizes: 1 });
  assert.equal(pausedMs, 2000);
  // An outage already on when the stimulus is painted counts, and is closed at the end.
  const w2 = new Watch(() => 0);
  w2.start(0, { lost: true });
  assert.ok(w2.stop(0).signals.outage_ms > 0, "even an instant's outage marks the trial");
  // A calm trial reports zeros.
  const w3 = new Watch(() => 0);
  w3.start(0);
  assert.deepEqual(w3.stop(50).signals, { hidden_ms: 0, focus_losses: 0, fullscreen_exits: 0, outage_ms: 0, resizes: 0 });
});
