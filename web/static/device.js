// The device and what the page did while a stimulus was shown: the record sent with the
// consent and with any trial at which it changed, whether a stimulus fits the window
// (and how), and the watch over a trial's clock (hidden, unfocused, outage, resized).

import { Kept } from "./outbox.js";

/** The primary pointer: `touch`, `mouse`, or `unknown` (headless browsers have none). */
export function primaryPointer() {
  if (matchMedia("(pointer: coarse)").matches) return "touch";
  if (matchMedia("(pointer: fine)").matches) return "mouse";
  return navigator.maxTouchPoints > 0 ? "touch" : "unknown";
}
/** Whether keyboard hints belong on the page: not on a touch-first device. */
export function keyboardLikely() { return primaryPointer() !== "touch"; }

// What the device is (CSS pixels): at consent, and again with any trial at which one of
// these values changed. The viewport is the layout viewport (clientWidth/Height), which
// a phone's URL bar sliding away and a pinch zoom do not change; a resize or a rotation
// does. Its width leaves out a scrollbar, whose room study.css keeps on every page
// (scrollbar-gutter), so a page growing long enough to scroll is no device change.
export function deviceRecord(stage) {
  const d = {
    screen_width: Math.max(1, Math.round(window.screen.width)),
    screen_height: Math.max(1, Math.round(window.screen.height)),
    viewport_width: Math.max(1, document.documentElement.clientWidth),
    viewport_height: Math.max(1, document.documentElement.clientHeight),
    device_pixel_ratio: window.devicePixelRatio || 1,
    user_agent: navigator.userAgent || "",
    pointer: primaryPointer(),
  };
  const img = stage && stage.querySelector("img");
  if (img) {
    const css = img.getBoundingClientRect().width;
    if (css > 0) {
      d.stimulus_css_px = Math.round(css * 100) / 100;
      d.stimulus_device_px = Math.round(css * d.device_pixel_ratio * 100) / 100;
    }
  }
  return d;
}

const DEVICE_FIELDS = ["screen_width", "screen_height", "viewport_width", "viewport_height", "device_pixel_ratio", "user_agent", "pointer"];
/** Whether `now` differs from `last` in any recorded value (the stimulus size counts
 * once a record has one). */
export function deviceChanged(last, now) {
  if (!last) return true;
  const fields = "stimulus_css_px" in last ? [...DEVICE_FIELDS, "stimulus_css_px"] : DEVICE_FIELDS;
  return fields.some((f) => last[f] !== now[f]);
}

/** The last device record the server has, kept across reloads where storage allows. */
export class DeviceMemory {
  constructor(key, options) { this.kept = new Kept(key, options); }
  remember(d) { this.kept.write(d); }
  /** `now` when anything changed since the last record sent, else null; `now` is then
   * the last one. */
  change(now) {
    const changed = deviceChanged(this.kept.read(null), now);
    this.remember(now);
    return changed ? now : null;
  }
}

/** Whether this screen can show the study: its sides, either orientation, at least the
 * study's minimum (CSS pixels). */
export function screenBigEnough([minW, minH], w = window.screen.width, h = window.screen.height) {
  const [small, large] = [Math.min(w, h), Math.max(w, h)];
  return small >= Math.min(minW, minH) && large >= Math.max(minW, minH);
}

// Room (CSS px) a trial's controls need: stacked, the height above and below the
// stimulus (progress, instruction, buttons); beside it, the column's width and the gap.
export const STACKED_CONTROLS_PX = 200;
export const SIDE_COLUMN_PX = 250;
export const GAP_PX = 16;
// The page's padding at the top and bottom of a trial beside its controls.
export const PAGE_PADDING_PX = 8;

/**
 * How a trial's stimulus of `size` (`[w, h]` image px) is shown in `width` CSS px of
 * the page's content and `height` px of viewport: at its own size where it fits, scaled
 * down only where it must, never up; the controls below it (`stack`) or, where that
 * leaves the stimulus larger (a phone held sideways), beside it (`side`). `small` when
 * neither leaves it `min` CSS px (at most its own width): the page then asks to turn the
 * phone or enlarge the window. `controls` is the measured height of the stacked
 * controls, when known.
 */
export function fit({ width, height, size, min, controls = STACKED_CONTROLS_PX }) {
  const [w, h] = size;
  const aspect = w / h;
  const stacked = Math.min(w, width, (height - controls) * aspect);
  const side = Math.min(w, width - SIDE_COLUMN_PX - GAP_PX, (height - 2 * PAGE_PADDING_PX) * aspect);
  const need = Math.min(min, w);
  const layout = side > stacked ? "side" : "stack";
  const px = Math.floor(Math.max(stacked, side, 0));
  return { layout: px < need ? "small" : layout, px, need, portrait: height > width };
}

/**
 * The watch over one trial's clock: how long the page was hidden or without focus and
 * how often; fullscreen exits; how long the outage banner was up; how often the
 * stimulus's displayed size changed; and the time the trial was paused (the window too
 * small to show it), which the trial's time leaves out. `now` is the clock.
 */
export class Watch {
  constructor(now = () => performance.now()) {
    this.now = now;
    this.active = false;
  }
  start(at = this.now(), { away = false, lost = false } = {}) {
    Object.assign(this, { active: true, awaySince: null, hidden: 0, losses: 0, exits: 0, outageSince: null,
      outage: 0, resizes: 0, pausedSince: null, paused: 0 });
    this.away(away, at);
    this.connection(lost, at);
  }
  /** The page hidden or unfocused (`true`), or back (`false`). */
  away(isAway, at = this.now()) {
    if (!this.active) return;
    if (isAway && this.awaySince === null) { this.awaySince = at; this.losses += 1; }
    else if (!isAway && this.awaySince !== null) { this.hidden += at - this.awaySince; this.awaySince = null; }
  }
  fullscreenLeft() { if (this.active) this.exits += 1; }
  /** The connection lost (`true`) or back (`false`). */
  connection(lost, at = this.now()) {
    if (!this.active) return;
    if (lost && this.outageSince === null) this.outageSince = at;
    else if (!lost && this.outageSince !== null) { this.outage += Math.max(at - this.outageSince, 0.001); this.outageSince = null; }
  }
  resized() { if (this.active) this.resizes += 1; }
  pause(at = this.now()) { if (this.active && this.pausedSince === null) this.pausedSince = at; }
  resume(at = this.now()) {
    if (this.active && this.pausedSince !== null) { this.paused += at - this.pausedSince; this.pausedSince = null; }
  }
  /** Ends the watch; the trial's signals, and the ms it was paused. */
  stop(at = this.now()) {
    this.away(false, at);
    this.connection(false, at);
    this.resume(at);
    this.active = false;
    return {
      signals: {
        hidden_ms: Math.round(this.hidden), focus_losses: this.losses, fullscreen_exits: this.exits,
        outage_ms: Math.round(this.outage * 1000) / 1000, resizes: this.resizes,
      },
      pausedMs: this.paused,
    };
  }
}
