// The participant's side of a Diaphane study: the welcome and consent screen, then (once
// the participant agrees, and only then, does the server create them) registration and
// the trials the server planned (shape with a gauge figure, depth, text), each posted
// through an outbox that is retried until the server acknowledges. The browser only
// reports what the participant did; the server scores it. Every wait ends in a screen a
// person can act on; nothing an exception reaches leaves the page without one.

import { GaveUp, errorOf, getJson, onConnection, post, randomId } from "./net.js";
import { Kept, Outbox } from "./outbox.js";
import { DeviceMemory, deviceRecord, primaryPointer, screenBigEnough } from "./device.js";
import { GAUGE_COLOURS, drawBall, drawOnStimulus } from "./gauge.js";
import { PART_NAMES, sentence } from "./text.js";
import { describe, newReference, report } from "./problems.js";
import {
  app, consentScreen, declined, resumeCodeScreen, doneScreen, el, feedbackScreen, instructionsScreen, loading, message, notice,
  problemScreen, registrationScreen, screen, slantDeg, tooSmall, withdrawnScreen,
} from "./screens.js";
import { depthTask, forgetPictures, partProgress, runTrial, shapeTask, stageOf, stimulusImage, textTask } from "./trials.js";

const banner = document.getElementById("banner");
const slug = app.dataset.slug;
let token = app.dataset.token;
const api = (path) => `/api/p/${token}${path}`;
let study = null;

// ---- storage refused: said once, and the study goes on in this tab ------------------
const KEEP_TAB_OPEN = "This browser does not let the page keep your answers if the tab is closed or reloaded. " +
  "Nothing is lost while this tab stays open: please keep it open until the end of the study.";
const storageOptions = { onUnkept: () => notice(KEEP_TAB_OPEN) };

// ---- the outage banner ---------------------------------------------------------------
onConnection((lost) => {
  banner.hidden = !lost;
  if (lost) {
    banner.textContent = "The connection to the study server is lost. Nothing you have done is lost: " +
      "this page keeps trying and carries on by itself once the server answers. Please keep it open.";
  }
});

// ---- the outbox: every answer kept until the server has it -----------------------------
let outbox = null;
const outboxOf = () => {
  if (!outbox || outbox.token !== token) {
    outbox = new Outbox(`diaphane-outbox-${token}`, storageOptions);
    outbox.token = token;
  }
  return outbox;
};
// Answers the server refused (a 4xx no retry can fix): shown to the participant, and
// their trials asked again where that makes sense.
const refused = [];
let flushing = null;
function flush() {
  if (flushing) return flushing;
  flushing = (async () => {
    const box = outboxOf();
    while (box.size > 0) {
      const item = box.first();
      // An answer leaves the outbox on a 2xx, or on a 4xx no retry can fix (shown to the
      // participant, and its trial asked again), never otherwise.
      const r = await post(api("/trials"), item);
      if (!r.ok) refused.push({ trial_key: item.trial_key, status: r.status, message: await errorOf(r) });
      box.remove(item.idempotency_key);
    }
  })().finally(() => { flushing = null; });
  return flushing;
}
window.addEventListener("online", () => { if (token) flush(); });

// A practice trial's feedback on screen, kept so that a reload shows it again.
const feedbackShown = () => new Kept(`diaphane-feedback-${token}`, storageOptions);
const deviceMemory = () => new DeviceMemory(`diaphane-device-${token}`, storageOptions);

// ---- the way out of any wait -----------------------------------------------------------
// Which run of the session is current: "Try again" after an error starts a new one, and
// anything an older one still awaits must not draw over it.
let generation = 0;

async function withdraw(reference) {
  if (!token) { declined(fromPanel()); return; }
  loading("One moment…");
  const r = await post(api("/withdraw"), { reference, from_panel: fromPanel() });
  let w = null;
  try { w = r.ok ? await r.json() : null; } catch { w = null; }
  withdrawnScreen(w || { how: fromPanel() ? "panel" : "code", contact: study && study.contact });
}

/** Shows the problem screen for `kind` and reports it; resolves when the participant
 * chose to try again (a withdrawal ends the session here). */
async function stuck({ kind, title, text, detail, trialKey = "" }) {
  const reference = newReference();
  console.error(`diaphane: ${kind} (reference ${reference}): ${detail}`);
  report(slug, { reference, kind, detail, trialKey, token });
  const choice = await problemScreen({ title, text, reference, contact: study && study.contact,
    pending: token ? outboxOf().size : 0 });
  if (choice === "withdraw") {
    generation += 1;
    await withdraw(reference);
    return new Promise(() => {});
  }
}

let failing = false;
async function fatal(e) {
  if (failing) return;
  failing = true;
  generation += 1;
  try {
    await stuck({ kind: "error", title: "Something went wrong on this page",
      text: "The page ran into an error, through no fault of yours.", detail: describe(e) });
  } finally { failing = false; }
  run();
}
window.addEventListener("error", (e) => { fatal(e.error || e.message); });
window.addEventListener("unhandledrejection", (e) => { e.preventDefault(); fatal(e.reason); });

/** Why a picture never came, in words, from the last retry's message. */
function whyNoPicture(m) {
  if (m.includes("Preparing")) return "the study server took too long to prepare it.";
  if (m.includes("reached")) return "the study server could not be reached.";
  if (m.includes("damaged")) return "it kept arriving damaged.";
  return "the study server could not give it just now.";
}

/** A trial's stimulus, or the problem screen until it comes (try again, or withdraw). */
async function picture(trial, say) {
  for (;;) {
    try {
      return await stimulusImage(trial, say);
    } catch (e) {
      if (!(e instanceof GaveUp)) throw e;
      await stuck({ kind: e.message.includes("reached") ? "network" : "stimulus", trialKey: trial.key,
        title: "This picture could not be loaded",
        text: `The picture for the next question did not arrive: ${whyNoPicture(e.message)}`,
        detail: `${trial.stimulus}: ${e.message} after ${e.failures} failures, ${Math.round(e.ms)} ms` });
      loading("Loading the picture again…");
    }
  }
}

// ---- joining -----------------------------------------------------------------------
function linkIds() {
  const q = new URLSearchParams(location.search);
  const ids = {};
  for (const k of ["PROLIFIC_PID", "STUDY_ID", "SESSION_ID", "pid"]) if (q.get(k)) ids[k] = q.get(k);
  return ids;
}
const fromPanel = () => !!new URLSearchParams(location.search).get("PROLIFIC_PID") || !!(study && study.panel);
// This browser's key for its consent to this study, kept across reloads and tabs: a
// consent posted twice (a lost answer retried, a second tab) is one participant.
function joinKey() {
  const kept = new Kept(`diaphane-join-${slug}`, storageOptions);
  let key = kept.read(null);
  if (typeof key !== "string") { key = randomId(); kept.write(key); }
  return key;
}

// Someone without a participant yet (a fresh link): the welcome and consent. They
// exist from "I agree" on.
async function welcome() {
  const w = await getJson(`/api/s/${slug}`);
  if (w.error) {
    message("This study is not open", "This study is not taking participants at the moment. Thank you for your interest.");
    return false;
  }
  study = w;
  if (!screenBigEnough(w.min_screen)) { tooSmall(w.min_screen); return false; }
  let resumeCode = null;
  const agreed = await consentScreen(w, async () => {
    const device = deviceRecord(null);
    const r = await post(`/api/s/${slug}/join`, { ...linkIds(), join_key: joinKey(), device }, { tooMany: true });
    if (r.ok) {
      const ack = await r.json();
      token = ack.token;
      resumeCode = ack.resume_code || null;
      app.dataset.token = token;
      deviceMemory().remember(device);
      return null;
    }
    if (r.status === 404) return "This study is not taking participants at the moment.";
    if (r.status === 410) return "You have already taken part in this study; it can be taken only once.";
    if (r.status === 429) {
      const minutes = Math.max(1, Math.ceil(Number(r.headers.get("Retry-After") || 60) / 60));
      return `Many people have joined this study from your network in a short time. Please try again in about ${minutes} minute${minutes === 1 ? "" : "s"}.`;
    }
    if (r.status === 409) return sentence(await errorOf(r)) || "You could not be signed up.";
    return `${sentence(await errorOf(r)) || "You could not be signed up."} If this keeps happening, please contact the researcher.`;
  }, resumeElsewhere);
  if (!agreed) { declined(fromPanel()); return false; }
  if (resumeCode) await resumeCodeScreen(resumeCode);
  return true;
}

/** Continues, in this browser, a participation begun elsewhere: a problem's text, or null. */
async function resumeElsewhere(code) {
  if (!code.trim()) return "Please enter the resume code you were shown when you agreed.";
  const r = await post(`/api/s/${slug}/resume`, { code }, { tooMany: true });
  if (r.ok) {
    token = (await r.json()).token;
    app.dataset.token = token;
    return null;
  }
  if (r.status === 404) return sentence(await errorOf(r)) || "No participation has this resume code. Please check it.";
  if (r.status === 410) return "That participation has ended: you have already taken part in this study.";
  if (r.status === 429) {
    const minutes = Math.max(1, Math.ceil(Number(r.headers.get("Retry-After") || 60) / 60));
    return `Too many resume codes were tried from your network. Please try again in about ${minutes} minute${minutes === 1 ? "" : "s"}.`;
  }
  return `${sentence(await errorOf(r)) || "The code could not be checked."} If this keeps happening, please contact the researcher.`;
}

// ---- instructions and feedback -----------------------------------------------------
// The example a part's instructions show: its practice stimulus. For the shape part,
// with a correctly set gauge: of the practice gauges not asked first (the first is still
// a question the participant has not seen answered), the most oblique, which shows how a
// disk lies on a slanted surface (one facing the viewer would be a plain circle).
function example(part, trials) {
  const practice = trials.filter((t) => t.part === part && t.practice);
  if (practice.length === 0) return null;
  if (part !== "shape") return { trial: practice[0], caption: "The practice question is about this picture; its answer is shown after it." };
  const pool = practice.length > 1 ? practice.slice(1) : practice;
  const shown = pool.reduce((a, b) => (slantDeg(b.feedback.normal) > slantDeg(a.feedback.normal) ? b : a));
  return { trial: shown, answered: true,
    caption: "Example: a gauge set correctly (orange disk, blue needle): the disk lies flat on the surface, the needle points straight out of it." };
}
async function instructions(part, trials) {
  const count = trials.filter((t) => t.part === part && !t.practice).length;
  const practice = trials.filter((t) => t.part === part && t.practice).length;
  const shown = example(part, trials);
  loading("Loading the instructions…", el("h1", { text: PART_NAMES[part] }));
  let figure = null;
  if (shown) {
    const img = await picture(shown.trial, () => {});
    const box = stageOf(shown.trial, img, { maxHeight: "38dvh" });
    box.removeAttribute("id");
    if (shown.answered && shown.trial.feedback && shown.trial.feedback.normal) {
      const canvas = el("canvas", { width: shown.trial.size[0], height: shown.trial.size[1] });
      drawOnStimulus(canvas, shown.trial.gauge, shown.trial.feedback.normal, GAUGE_COLOURS.truth);
      box.append(canvas);
    }
    figure = el("figure", { class: "example" }, el("figcaption", { text: shown.caption }), box);
  }
  if (part === "shape") {
    // On a ball, where the surface's turn is plain to see: a disk facing the viewer is a
    // circle, one on a slanted surface a narrow ellipse.
    const ball = el("canvas", { width: 220, height: 220, class: "ball", role: "img",
      "aria-label": "A ball with five gauges set correctly: each disk lies flat on the ball where it sits" });
    drawBall(ball);
    figure = el("div", { class: "examples" },
      el("figure", { class: "example" }, el("figcaption", { text: "On a ball, gauges set correctly: each disk lies flat on the surface where it sits, and looks narrower where the surface turns away." }), ball),
      figure);
  }
  await instructionsScreen({ part, count, practice, touch: primaryPointer() === "touch", figure,
    onBegin: () => askFullscreen() });
}
function askFullscreen() {
  if (!study || !study.fullscreen || document.fullscreenElement || !document.documentElement.requestFullscreen) return;
  // A refusal is not held against anyone: the part goes on in the window. (Exits are
  // counted only from fullscreen, during a stimulus, so a refusal counts none.)
  document.documentElement.requestFullscreen().catch(() => {});
}
async function feedback(trial, img, response, trials) {
  const kept = feedbackShown();
  kept.write({ trial_key: trial.key, response });
  const i = trials.findIndex((t) => t.key === trial.key);
  const next = trials[i + 1];
  const box = stageOf(trial, img, { maxHeight: "40dvh" });
  box.removeAttribute("id");
  await feedbackScreen({ trial, response, box, last: !(next && next.practice && next.part === trial.part) });
  kept.clear();
}

// ---- refusals ------------------------------------------------------------------------
/** Shows each refused answer's message; `true` when the session must end here. */
async function showRefusals(answered) {
  while (refused.length > 0) {
    const r = refused.shift();
    if (r.status === 404 || r.status === 410) {
      message("This participation has ended", `${sentence(r.message) || "Your answer could not be stored."} Thank you for taking part.`);
      return true;
    }
    answered.delete(r.trial_key);
    await new Promise((done) => {
      const again = el("button", { id: "again", class: "primary", text: "Answer it again" });
      again.addEventListener("click", done);
      screen("refused", el("h1", { text: "An answer was not accepted" }),
        el("p", { id: "refusal", text: `The study server did not accept your answer to a question: ${sentence(r.message) || "it gave no reason."}` }),
        el("p", { text: "That question is asked again now." }),
        el("div", { class: "controls" }, again));
      again.focus({ preventScroll: true });
    });
  }
  return false;
}

// ---- the session -------------------------------------------------------------------
async function run() {
  const gen = ++generation;
  const stale = () => gen !== generation;
  if (!token && !(await welcome())) return;
  if (stale()) return;
  loading("Loading…");
  const progress = await getJson(api(""));
  if (stale()) return;
  if (progress.error) {
    message("This participation has ended", progress.error === 410 ? "Thank you for taking part." :
      "This study link is no longer valid. Please open the study again from the link you were given.");
    return;
  }
  study = progress.study;
  if (progress.pilot && !document.getElementById("pilot-banner")) {
    // Outside #app, so that it stays on every screen.
    document.body.prepend(el("p", { id: "pilot-banner", role: "note",
      text: "Pilot run: this session is kept apart from the data, and the study's statistics and default exports leave it out." }));
  }
  flush();
  if (progress.done) { doneScreen(progress.done); return; }
  if (progress.state !== "started") { message("Thank you", "This participation has ended. Thank you."); return; }
  if (!progress.consented) {
    const agreed = await consentScreen(progress.study, async () => {
      const r = await post(api("/consent"));
      return r.ok ? null : "Your consent could not be saved; please try again.";
    });
    if (!agreed) { declined(fromPanel()); return; }
  }
  if (!progress.registered) {
    await registrationScreen(async (age, gender) => {
      const r = await post(api("/register"), { age, gender });
      if (r.ok) return null;
      return r.status === 409 ? sentence(await errorOf(r))
        : r.status === 410 ? "This participation has ended. Thank you."
        : "Your answers could not be saved. Please check them and try again.";
    });
  }
  if (stale()) return;
  const trials = progress.trials;
  const answered = new Set([...progress.answered, ...outboxOf().all().map((x) => x.trial_key)]);
  const devices = deviceMemory();
  const instructed = new Set();
  // A feedback screen a reload interrupted is shown again first.
  const pending = feedbackShown().read(null);
  if (pending && answered.has(pending.trial_key)) {
    const trial = trials.find((t) => t.key === pending.trial_key);
    if (trial && trial.practice) {
      loading("Loading…");
      const img = await picture(trial, () => {});
      if (stale()) return;
      await feedback(trial, img, pending.response, trials);
    }
  }
  for (;;) {
    for (;;) {
      if (await showRefusals(answered)) return;
      const trial = trials.find((t) => !answered.has(t.key));
      if (!trial) break;
      const i = trials.indexOf(trial);
      if ((i === 0 || trials[i - 1].part !== trial.part) && !instructed.has(trial.part)) {
        await instructions(trial.part, trials);
        if (stale()) return;
      }
      instructed.add(trial.part);
      forgetPictures();
      // The previous trial is gone before the next one loads: nobody answers a stale picture.
      const head = partProgress(trials, trial);
      loading("Loading the next picture…", head);
      const say = (text) => { const l = document.getElementById("loading"); if (l && text) l.lastChild.textContent = ` ${text}`; };
      const img = await picture(trial, say);
      if (stale()) return;
      const task = { shape: shapeTask, depth: depthTask, text: textTask }[trial.part];
      const done = await runTrial(task, trial, img, head, { minStimulus: study.min_stimulus_px });
      if (stale()) return;
      const signals = { ...done.signals };
      const now = deviceRecord(document.getElementById("stage"));
      if (now.stimulus_css_px) { signals.stimulus_css_px = now.stimulus_css_px; signals.stimulus_device_px = now.stimulus_device_px; }
      const changed = devices.change(now);
      const item = {
        idempotency_key: randomId(),
        trial_key: trial.key,
        // At least 1 ms: the server refuses 0 (times are averaged on the log scale).
        time_ms: Math.max(1, done.time_ms),
        response: { ...done.response, shown_at: done.shownAt, answered_at: done.answeredAt },
        signals,
      };
      if (changed) item.device = changed;
      outboxOf().add(item);
      answered.add(trial.key);
      flush();
      if (trial.practice) await feedback(trial, img, done.response, trials);
      if (stale()) return;
    }
    loading("Saving your answers…");
    await flush();
    if (stale()) return;
    if (refused.length === 0) break;
  }
  const r = await post(api("/finish"));
  if (stale()) return;
  if (r.ok) {
    let done = null;
    try { done = await r.json(); } catch { done = null; }
    if (done) { doneScreen(done); return; }
  }
  // 409: a trial is missing (an answer was refused): start over from the server's view,
  // which shows the missing trials again.
  if (r.status === 409) { setTimeout(run, 1000); return; }
  if (r.status === 410) { message("This participation has ended", "Thank you for taking part."); return; }
  await stuck({ kind: "error", title: "Your answers could not be completed",
    text: "Every answer is stored, but the study could not be closed just now.", detail: `finish answered ${r.status}` });
  run();
}
run().catch(fatal);
