// A trial: its stimulus fetched and decoded, then one lifecycle shared by the three
// tasks (shape with a gauge, depth, text): shown → painted (the clock runs, the controls
// work) → answered. While it is shown, the stimulus is fitted to the window at its own
// size or smaller, never larger; a window too small for the study's minimum pauses the
// clock behind a "turn your phone" or "make the window larger" screen.

import { GIVE_UP_FAILURES, GIVE_UP_MS, busy, connectionLost, onConnection, request, retrying } from "./net.js";
import { DRAG_RADIUS, GAUGE_COLOURS, DEG, aim, drawOnStimulus, fromSlantTilt, slantTilt, turn, unit } from "./gauge.js";
import { Watch, fit, keyboardLikely } from "./device.js";
import { depthQuestion, partName } from "./text.js";
import { t, tParts } from "./i18n.js";
import { app, disable, el, keys, onLeave, screen, verbatim } from "./screens.js";

// Keys by `event.code` (the key's place), not `event.key` (its character): on a Czech
// keyboard the key marked 1 types "+". Virtual keyboards often give no code for Enter:
// its `key` is "Enter" on every layout.
const isEnter = (e) => e.code === "Enter" || e.code === "NumpadEnter" || (!e.code && e.key === "Enter");
const isLeftKey = (e) => e.code === "Digit1" || e.code === "Numpad1" || e.code === "ArrowLeft";
const isRightKey = (e) => e.code === "Digit2" || e.code === "Numpad2" || e.code === "ArrowRight";
// An input method is composing (Safari ends a composition with an Enter whose
// isComposing is false but whose keyCode is 229): no key of it is an answer.
const composing = (e) => e.isComposing || e.keyCode === 229;
// The arrow keys by their code, or by their key where a keyboard sends no code.
const arrowOf = (e) => e.code || (e.key && e.key.startsWith("Arrow") ? e.key : "");

// Object URLs of the pictures shown, let go of once their trial is over.
const shownUrls = [];
export function forgetPictures() { while (shownUrls.length) URL.revokeObjectURL(shownUrls.pop()); }

/** A trial's stimulus, fetched until the server has it (a render may be queued: 503 with
 * Retry-After) and decoded; no trial starts on a broken image. Gives up (GaveUp) after
 * GIVE_UP_FAILURES failures that no wait explains, or GIVE_UP_MS. */
export function stimulusImage(trial, say = () => {}) {
  return retrying(async () => {
    const r = await request(trial.stimulus);
    if (r.status === 503) {
      const after = busy(r);
      // A render queued (or the server busy): it says when to come back.
      return after ? { retry: t("picture-preparing"), reason: "preparing", after, busy: true } : { down: true };
    }
    if (r.status >= 400 && r.status < 500) {
      // Not a connection problem: the server cannot give this picture (yet).
      return { retry: t("picture-unavailable-retry"), reason: "unavailable", after: 2000 };
    }
    if (!r.ok) return { down: true };
    const url = URL.createObjectURL(await r.blob());
    const img = el("img", { src: url, width: trial.size[0], height: trial.size[1],
      alt: t("picture-alt"), draggable: "false" });
    try { await img.decode(); } catch { URL.revokeObjectURL(url); return { retry: t("picture-damaged-retry"), reason: "damaged" }; }
    shownUrls.push(url);
    return { value: img };
  }, { first: 1000, say, giveUp: { failures: GIVE_UP_FAILURES, ms: GIVE_UP_MS } });
}

/** The stimulus in its box (with an attention check's instruction written on it). Sized
 * by the trial's fitting; elsewhere (instructions, feedback) by `maxHeight`. */
export function stageOf(trial, img, { maxHeight } = {}) {
  const box = el("div", { class: "stage", id: "stage", tabindex: "-1" }, img);
  // An attention check's instruction is the study's text (its package), not ours.
  if (trial.instruction) box.append(verbatim("p", trial.instruction, { class: "stimulus-note", id: "stimulus-note" }));
  const [w, h] = trial.size;
  if (maxHeight) box.style.width = `min(${w}px, 100%, calc(${maxHeight} * ${w / h}))`;
  else box.style.width = `${w}px`;
  return box;
}
export function painted() {
  return new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(() => ok(performance.now()))));
}

/** Per part: its test trials in order (practice is marked, not counted). */
export function partProgress(trials, trial) {
  if (trial.practice) {
    return el("div", { class: "progress", id: "progress" },
      el("span", { class: "practice", text: t("practice-tag", { part: partName(trial.part) }) }),
      el("span", { class: "hint", text: ` ${t("practice-not-counted")}` }));
  }
  const mine = trials.filter((t) => t.part === trial.part && !t.practice);
  const at = mine.findIndex((t) => t.key === trial.key) + 1;
  return el("div", { class: "progress", id: "progress", "data-at": String(at), "data-of": String(mine.length) },
    el("span", { text: t("progress-count", { part: partName(trial.part), at, total: mine.length }) }),
    el("progress", { max: String(mine.length), value: String(at - 1), "aria-label": t("progress-label", { part: partName(trial.part) }) }));
}

/**
 * Runs one trial of `task` (shapeTask, depthTask, textTask). Resolves with the response,
 * when the stimulus was first painted and when it was answered, the trial's time (the
 * pauses left out) and its signals.
 */
export function runTrial(task, trial, img, head, { minStimulus = 300 } = {}) {
  return new Promise((resolve) => {
    const watch = new Watch();
    let shownAt = null;
    let answered = false;
    const box = stageOf(trial, img);
    const finish = (response) => {
      if (shownAt === null || answered) return;
      answered = true;
      disable(app);
      const answeredAt = performance.now();
      const { signals, pausedMs } = watch.stop(answeredAt);
      resolve({ response, shownAt, answeredAt, time_ms: Math.max(answeredAt - shownAt - pausedMs, 0), signals });
    };
    const live = () => shownAt !== null && !answered && !paused;
    // Not `t`: that is the catalogue's function, which this body calls too.
    const asked = task({ trial, box, answer: finish, live, since: () => shownAt });
    const side = el("div", { class: "side" },
      el("p", { class: "instruction", id: "question", text: asked.question }), ...(asked.below || []));
    const layout = el("div", { class: "trial" }, head, box, side);
    // Shown instead of the trial while the window cannot show the stimulus large enough.
    const small = el("div", { class: "small-window", id: "small-window", role: "alert", hidden: true });
    screen("trial", layout, small);
    app.dataset.screen = "trial";
    app.dataset.trial = trial.key;
    app.dataset.part = trial.part;

    let paused = false;
    let lastPx = null;
    let lastLayout = null;
    // The stacked controls' height, measured while they are stacked (beside the picture
    // they wrap differently).
    let stackedControls;
    const relayout = () => {
      if (answered) return;
      // The layout viewport: a phone's URL bar sliding away does not change it.
      const style = getComputedStyle(app);
      const width = app.clientWidth - parseFloat(style.paddingLeft) - parseFloat(style.paddingRight);
      const height = document.documentElement.clientHeight;
      if (app.dataset.layout === "stack" || stackedControls === undefined) {
        const measured = head.getBoundingClientRect().height + side.getBoundingClientRect().height + 40;
        if (!layout.hidden && measured > 40) stackedControls = measured;
      }
      const size = { size: trial.size, min: minStimulus, controls: stackedControls };
      const f = fit({ width, height, ...size });
      if (f.layout === "small") {
        // Whether turning the phone would do, or only a larger window.
        const vw = document.documentElement.clientWidth;
        const turned = fit({ width: width - vw + height, height: vw, ...size }).layout !== "small";
        small.replaceChildren(
          el("h2", { text: turned ? t("small-window-turn-title") : t("small-window-larger-title") }),
          el("p", { text: turned ? t("small-window-turn", { to: f.portrait ? "sideways" : "upright" }) : t("small-window-larger") }));
        small.hidden = false;
        layout.hidden = true;
        app.dataset.layout = "small";
        if (!paused) { paused = true; watch.pause(); }
        return;
      }
      app.dataset.layout = f.layout;
      box.style.width = `${f.px}px`;
      small.hidden = true;
      layout.hidden = false;
      // The picture moved or changed size while shown: not the stimulus as painted.
      if (shownAt !== null && lastPx !== null && (Math.abs(f.px - lastPx) > 1 || f.layout !== lastLayout)) watch.resized();
      lastPx = f.px;
      lastLayout = f.layout;
      if (paused) {
        // Shown again: the clock goes on from the next paint.
        watch.resized();
        painted().then((at) => { if (!answered) { paused = false; watch.resume(at); asked.resumed && asked.resumed(); } });
      }
    };
    relayout();
    window.addEventListener("resize", relayout);
    const away = () => watch.away(document.hidden || !document.hasFocus());
    document.addEventListener("visibilitychange", away);
    window.addEventListener("blur", away);
    window.addEventListener("focus", away);
    const exits = () => { if (!document.fullscreenElement) watch.fullscreenLeft(); };
    document.addEventListener("fullscreenchange", exits);
    const stopListening = onConnection((lost) => watch.connection(lost));
    onLeave(() => {
      window.removeEventListener("resize", relayout);
      document.removeEventListener("visibilitychange", away);
      window.removeEventListener("blur", away);
      window.removeEventListener("focus", away);
      document.removeEventListener("fullscreenchange", exits);
      stopListening();
    });
    if (asked.keys) {
      keys((e) => {
        // A key held down from the previous screen, or pressed before this picture was
        // painted, is not an answer to it.
        if (!live() || e.timeStamp < shownAt) return;
        asked.keys(e);
      });
    }
    if (asked.focus) asked.focus();
    painted().then((at) => {
      shownAt = at;
      watch.start(at, { away: document.hidden || !document.hasFocus(), lost: connectionLost() });
      app.dataset.painted = trial.key;
      asked.painted();
    });
  });
}

/** The shape task: turn the gauge until it lies on the surface. */
export function shapeTask({ trial, box, answer, live, since }) {
  const [w, h] = trial.size;
  const canvas = el("canvas", { width: w, height: h, id: "gauge", tabindex: "0", role: "slider",
    "aria-label": keyboardLikely() ? t("gauge-label-keys") : t("gauge-label-touch") });
  const [gx, gy] = trial.gauge;
  const cx = gx + 0.5, cy = gy + 0.5;
  // Touch drags start only on the gauge's handle (the ring), which alone does not
  // scroll: a swipe anywhere else on the picture scrolls the page.
  const handle = el("div", { class: "gauge-handle", id: "gauge-handle", "aria-hidden": "true" });
  Object.assign(handle.style, {
    left: `${((cx - DRAG_RADIUS) / w) * 100}%`, top: `${((cy - DRAG_RADIUS) / h) * 100}%`,
    width: `${((2 * DRAG_RADIUS) / w) * 100}%`, height: `${((2 * DRAG_RADIUS) / h) * 100}%`,
  });
  box.append(canvas, handle);
  // Slant and tilt are the state (the normal follows from them), so the arrow keys keep
  // the tilt even while the needle points at the viewer. The start is the server's
  // seeded orientation for this participant and trial.
  const [s0, t0] = trial.gauge_start_deg || [40, 0];
  let st = [s0 * DEG, t0 * DEG];
  let n = unit(fromSlantTilt(...st));
  let moved = false;
  const confirm = el("button", { id: "confirm", class: "primary", text: t("confirm"), disabled: true });
  // Confirm works once the gauge has been turned: an answer is never just the start.
  const ready = () => { confirm.disabled = !live() || !moved; };
  const draw = () => {
    drawOnStimulus(canvas, trial.gauge, n, GAUGE_COLOURS.set, DRAG_RADIUS);
    canvas.dataset.normal = JSON.stringify(n);
  };
  const aimAt = (e) => {
    const b = canvas.getBoundingClientRect();
    n = aim((e.clientX - b.left) * (w / b.width) - cx, (e.clientY - b.top) * (h / b.height) - cy);
    st = slantTilt(n);
    moved = true;
    draw();
    ready();
  };
  let dragging = null;
  box.addEventListener("pointerdown", (e) => {
    if (!live()) return;
    if (e.pointerType !== "mouse" && e.target !== handle) return;
    dragging = e.pointerId;
    e.target.setPointerCapture(e.pointerId);
    e.preventDefault();
    canvas.focus({ preventScroll: true });
    aimAt(e);
  });
  box.addEventListener("pointermove", (e) => { if (dragging === e.pointerId) aimAt(e); });
  const stop = (e) => { if (dragging === e.pointerId) dragging = null; };
  box.addEventListener("pointerup", stop);
  box.addEventListener("pointercancel", stop);
  const submit = () => { if (live() && !confirm.disabled) answer({ normal: n }); };
  confirm.addEventListener("click", submit);
  canvas.addEventListener("keydown", (e) => {
    // A key held down from the previous screen, or pressed before this picture was
    // painted, is not an answer to it.
    if (!live() || e.timeStamp < since()) return;
    if (composing(e)) return;
    if (isEnter(e)) { e.preventDefault(); if (!e.repeat) submit(); return; }
    // The arrow keys' codes are their names (what gauge.js's turn reads).
    const next = turn(st, arrowOf(e));
    if (!next) return;
    e.preventDefault();
    st = next;
    n = unit(fromSlantTilt(...st));
    moved = true;
    draw();
    ready();
  });
  draw();
  return {
    question: t("shape-question"),
    below: [el("div", { class: "controls" }, confirm)],
    focus: () => canvas.focus({ preventScroll: true }),
    painted: ready,
    resumed: ready,
  };
}

/** The depth task: which of the two labels is closer to the surface. */
export function depthTask({ trial, answer }) {
  // The buttons name their label, so the question never depends on reading the
  // stimulus's layout as "left" and "right".
  // The labels are the picture's own (verbatim); a picture without names is asked by side.
  const [left, right] = trial.labels || [null, null];
  const hints = keyboardLikely();
  const named = (label, side) => (label === null || label === undefined ? t(`side-${side}`) : verbatim("span", label));
  const choice = (side, label, key) => el("button", { id: side, class: "choice-button", disabled: true,
    on: { click: () => answer({ choice: side }) } },
  hints ? el("kbd", { text: key }) : null, " ", ...tParts("depth-choice", { label: named(label, side), side }));
  const buttons = [choice("left", left, "1"), choice("right", right, "2")];
  return {
    question: depthQuestion(),
    below: [el("div", { class: "controls" }, ...buttons)],
    keys: (e) => {
      if (e.repeat || composing(e)) return;
      if (isLeftKey(e)) { e.preventDefault(); answer({ choice: "left" }); }
      else if (isRightKey(e)) { e.preventDefault(); answer({ choice: "right" }); }
    },
    painted: () => {
      for (const b of buttons) b.disabled = false;
      // The focus on the picture, not on a choice: a stray Enter or Space chooses nothing.
      document.getElementById("stage").focus({ preventScroll: true });
    },
  };
}

/** The text task: type the word on the object, or say it cannot be read. */
export function textTask({ trial, answer, live }) {
  const input = el("input", { id: "typed", type: "text", autocomplete: "off", autocapitalize: "none",
    spellcheck: "false", maxlength: "256", "aria-describedby": "typed-hint" });
  const hint = el("p", { class: "hint", id: "typed-hint", text: t("text-hint") });
  const confirm = el("button", { id: "confirm", class: "primary", text: t("confirm"), disabled: true });
  const cannot = el("button", { id: "unreadable", text: t("text-unreadable"), disabled: true });
  const typed = () => input.value.trim().length > 0;
  const submit = () => {
    if (!live()) return;
    if (!typed()) { hint.textContent = t("text-hint-empty"); hint.classList.add("error"); input.focus(); return; }
    answer({ text: input.value });
  };
  input.addEventListener("input", () => { confirm.disabled = !live() || !typed(); });
  input.addEventListener("keydown", (e) => {
    // Enter while an input method composes (a Czech or Japanese IME) ends the
    // composition, not the answer.
    if (composing(e) || !isEnter(e)) return;
    e.preventDefault();
    if (live() && !e.repeat) submit();
  });
  confirm.addEventListener("click", submit);
  cannot.addEventListener("click", () => answer({ unreadable: true }));
  // A depth scene's label (the thesis's text task) is asked for by its side.
  const which = t("text-question", { side: (trial && trial.text_side) || "object" });
  return {
    question: which,
    below: [el("p", { class: "field" }, el("label", { for: "typed", class: "visually-hidden", text: t("text-label") }), input, hint),
      el("div", { class: "controls" }, confirm, cannot)],
    painted: () => {
      cannot.disabled = false;
      confirm.disabled = !typed();
      input.focus({ preventScroll: true });
    },
  };
}
