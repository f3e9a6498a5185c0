// The participant's side of a Diaphane study: the welcome and consent screen, then (once
// the participant agrees, and only then, does the server create them) registration and
// the trials the server planned (shape with a gauge figure, depth, text), each posted
// through an outbox that is retried until the server acknowledges. The browser only
// reports what the participant did; the server scores it. Every wait ends in a screen a
// person can act on; nothing an exception reaches leaves the page without one. Every
// word comes from the study language's catalogue (i18n.js), loaded from the server's
// first answer on; the participant may withdraw from every screen (the footer's link).

import { GIVE_UP_FAILURES, GIVE_UP_MS, GaveUp, getJson, onConnection, post, problemOf, randomId, sleep } from "./net.js";
import { Kept, Outbox } from "./outbox.js";
import { DeviceMemory, deviceRecord, primaryPointer, screenBigEnough } from "./device.js";
import { GAUGE_COLOURS, drawBall, drawOnStimulus } from "./gauge.js";
import { partName } from "./text.js";
import { LANGUAGES, catalogueOf, languageLoaded, loadLanguage, t } from "./i18n.js";
import { describe, newReference, report } from "./problems.js";
import {
  app, consentScreen, declined, doneScreen, el, ending, feedbackScreen, footerCode, footerOff, footerOn, instructionsScreen,
  languageFailedScreen, loading, notice, problemScreen, registrationScreen, resumeCodeScreen, screen, slantDeg, tooSmall,
  withdrawScreen, withdrawnScreen,
} from "./screens.js";
import { depthTask, forgetPictures, partProgress, runTrial, shapeTask, stageOf, stimulusImage, textTask } from "./trials.js";

const banner = document.getElementById("banner");
const slug = app.dataset.slug;
let token = app.dataset.token;
const api = (path) => `/api/p/${token}${path}`;
let study = null;
// Once withdrawn (or the storage cleared for it), nothing more is posted.
let over = false;

// ---- storage refused: said once, and the study goes on in this tab ------------------
const storageOptions = { onUnkept: () => notice(t("storage-refused")) };

// ---- the outage banner ---------------------------------------------------------------
let bannerLost = false;
function drawBanner() {
  banner.hidden = !bannerLost;
  // Before the language is known there are no words to say it with; the banner waits
  // for them (drawn again once the catalogue is in).
  if (bannerLost) banner.textContent = languageLoaded() ? t("connection-lost") : "";
  if (bannerLost && !languageLoaded()) banner.hidden = true;
}
onConnection((lost) => { bannerLost = lost; drawBanner(); });

// ---- the language: loaded once, from the first answer that names it --------------------
/** Loads `lang` (or, failing that, English, which then says that the page's text did
 * not arrive); with neither, the page's one fallback screen until a retry works. */
async function language(lang) {
  if (languageLoaded()) return;
  for (;;) {
    try {
      await loadLanguage(lang);
      drawBanner();
      footerOn(() => withdrawFromStudy(null));
      return;
    } catch (e) {
      console.error(`diaphane: the ${lang} catalogue could not be loaded: ${describe(e)}`);
      // Another catalogue than English failed: English may still come, and say so.
      if (catalogueOf(lang) !== "en") {
        try {
          await loadLanguage("en");
          drawBanner();
          await stuck({ kind: "network", title: t("language-failed-title"), text: t("language-failed-text"),
            detail: `catalogue ${lang}: ${describe(e)}`, canWithdraw: false });
          continue;
        } catch { /* not even English: the fallback below */ }
      }
      const reference = newReference();
      report(slug, { reference, kind: "network", detail: `catalogue ${lang}: ${describe(e)}`, token });
      await languageFailedScreen();
      loading(t("loading"));
    }
  }
}
/** The language the server rendered the page in (its `lang`), while no answer named one:
 * a closed study's refusal says so in the study's language too. */
function pageLanguage() {
  const lang = document.documentElement.lang;
  return LANGUAGES.includes(lang) ? lang : "en";
}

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
      // A withdrawal that deletes the answers stops the sending between two of them.
      if (over || holdAnswers) break;
      const r = await post(api("/trials"), item);
      // Withdrawn while this post was in flight: the outbox is forgotten already, and
      // removing the item would write the rest back into storage.
      if (over || holdAnswers) break;
      if (!r.ok) {
        const { code, message } = await problemOf(r);
        console.error(`diaphane: answer to ${item.trial_key} refused (${r.status} ${code}): ${message}`);
        refused.push({ trial_key: item.trial_key, status: r.status, code });
      }
      box.remove(item.idempotency_key);
    }
  })().finally(() => { flushing = null; });
  return flushing;
}
window.addEventListener("online", () => { if (token && !over) flush(); });

// A practice trial's feedback on screen, kept so that a reload shows it again.
const feedbackShown = () => new Kept(`diaphane-feedback-${token}`, storageOptions);
const deviceMemory = () => new DeviceMemory(`diaphane-device-${token}`, storageOptions);
// The withdrawal code, given at joining: shown under every screen until the end. Kept
// in memory too, for a tab whose storage is refused.
let withdrawalCode = null;
const withdrawalKept = () => new Kept(`diaphane-withdrawal-${token}`, storageOptions);
function keepWithdrawalCode(code) {
  if (typeof code !== "string" || !code) return;
  withdrawalCode = code;
  withdrawalKept().write(code);
  footerCode(code);
}
function shownWithdrawalCode() {
  if (!withdrawalCode && token) {
    const kept = withdrawalKept().read(null);
    if (typeof kept === "string") withdrawalCode = kept;
  }
  footerCode(withdrawalCode);
}

/** Everything the page keeps for this participation and this study, gone (after a
 * withdrawal: nothing of it may be sent or shown again). */
function forgetEverything() {
  const keys = [`diaphane-join-${slug}`];
  if (token) {
    keys.push(`diaphane-outbox-${token}`, `diaphane-feedback-${token}`, `diaphane-device-${token}`,
      `diaphane-withdrawal-${token}`);
  }
  for (const key of keys) new Kept(key, storageOptions).clear();
  outbox = null;
  refused.length = 0;
  withdrawalCode = null;
  footerCode(null);
}

// ---- the way out of any wait -----------------------------------------------------------
// Which run of the session is current: "Try again" after an error starts a new one, and
// anything an older one still awaits must not draw over it.
let generation = 0;

// ---- withdrawing ----------------------------------------------------------------------
// Set by a withdrawal that deletes the answers: none more is sent.
let holdAnswers = false;
// How long a withdrawal that keeps the answers waits for the outbox to empty: the
// withdrawal itself must not wait on an outage for ever.
const FLUSH_BEFORE_WITHDRAWAL_MS = 15000;

/** The footer's link, and the problem screen's button (with its `reference`): the
 * choice between keeping and deleting the answers, or going back to the study. Before
 * consent there is nothing to withdraw: it ends as declining does. */
async function withdrawFromStudy(reference) {
  generation += 1;
  if (!token) { declined(fromPanel()); return; }
  const choice = await withdrawScreen();
  if (choice === "back") { run().catch(fatal); return; }
  await withdraw(reference, choice === "keep");
}

async function withdraw(reference, keep) {
  if (!keep) holdAnswers = true;
  // No second way into a withdrawal under way.
  footerOff();
  loading(t("one-moment"));
  // Answers to keep are sent first, as far as they go in a while; answers to delete
  // are not sent at all.
  if (keep && !over) await Promise.race([flush().catch(() => {}), sleep(FLUSH_BEFORE_WITHDRAWAL_MS, false)]);
  let w = null;
  for (;;) {
    let r;
    try {
      r = await post(api("/withdraw"), { reference, from_panel: fromPanel(), keep },
        { giveUp: { failures: GIVE_UP_FAILURES, ms: GIVE_UP_MS } });
    } catch (e) {
      if (!(e instanceof GaveUp)) throw e;
      r = null;
    }
    if (r && r.ok) {
      try { w = await r.json(); } catch { w = null; }
      break;
    }
    // Already withdrawn or finished (or no such participation any more): withdrawn all
    // the same.
    if (r && (r.status === 410 || r.status === 404)) break;
    // Never a dead end: the problem screen, with the researcher's contact, and again.
    const detail = r ? `withdraw answered ${r.status} ${(await problemOf(r)).code}` : "withdraw: the server could not be reached";
    await stuck({ kind: r ? "error" : "network", title: t("withdraw-failed-title"), text: t("withdraw-failed-text"),
      detail, canWithdraw: false });
    loading(t("one-moment"));
  }
  over = true;
  // A participant who kept their answers may still ask for their deletion later: the
  // withdrawal code is shown once more, before the page forgets it.
  const code = withdrawalCode;
  forgetEverything();
  withdrawnScreen({ how: fromPanel() ? "panel" : "code", contact: study && study.contact, ...(w || {}),
    withdrawal_code: keep ? code : null });
}

/** Shows the problem screen for `kind` and reports it; resolves when the participant
 * chose to try again (a withdrawal ends the session here). */
async function stuck({ kind, title, text, detail, trialKey = "", canWithdraw = true }) {
  const reference = newReference();
  console.error(`diaphane: ${kind} (reference ${reference}): ${detail}`);
  report(slug, { reference, kind, detail, trialKey, token });
  const choice = await problemScreen({ title, text, reference, contact: study && study.contact,
    pending: token && !over ? outboxOf().size : 0, canWithdraw });
  if (choice === "withdraw") {
    await withdrawFromStudy(reference);
    return new Promise(() => {});
  }
}

let failing = false;
async function fatal(e) {
  if (failing) return;
  failing = true;
  generation += 1;
  try {
    if (languageLoaded()) {
      await stuck({ kind: "error", title: t("problem-error-title"), text: t("problem-error-text"), detail: describe(e) });
    } else {
      // No words yet for the problem screen: the fallback's.
      console.error(`diaphane: error before the language was known: ${describe(e)}`);
      report(slug, { reference: newReference(), kind: "error", detail: describe(e), token });
      await languageFailedScreen();
    }
  } finally { failing = false; }
  run();
}
window.addEventListener("error", (e) => { fatal(e.error || e.message); });
window.addEventListener("unhandledrejection", (e) => { e.preventDefault(); fatal(e.reason); });

/** Why a picture never came, in words, from the last retry's reason. */
function whyNoPicture(reason) {
  const known = ["preparing", "unreachable", "damaged"];
  return t(`picture-failed-${known.includes(reason) ? reason : "unavailable"}`);
}

/** A trial's stimulus, or the problem screen until it comes (try again, or withdraw). */
async function picture(trial, say) {
  for (;;) {
    try {
      return await stimulusImage(trial, say);
    } catch (e) {
      if (!(e instanceof GaveUp)) throw e;
      await stuck({ kind: e.reason === "unreachable" ? "network" : "stimulus", trialKey: trial.key,
        title: t("picture-failed-title"), text: whyNoPicture(e.reason),
        detail: `${trial.stimulus}: ${e.reason || "failed"} (${e.message}) after ${e.failures} failures, ${Math.round(e.ms)} ms` });
      loading(t("loading-picture-again"));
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
/** Minutes to wait, from a 429's Retry-After (at least one). */
const retryMinutes = (r) => Math.max(1, Math.ceil(Number(r.headers.get("Retry-After") || 60) / 60));

// Someone without a participant yet (a fresh link): the welcome and consent. They
// exist from "I agree" on. A consent that changed while it was read (409
// stale-consent at joining) is fetched and shown again, saying so.
async function welcome() {
  let changed = false;
  for (;;) {
    const w = await getJson(`/api/s/${slug}`);
    await language(w.language || pageLanguage());
    if (w.error) {
      console.error(`diaphane: welcome answered ${w.error} ${w.code}: ${w.message}`);
      ending(t("closed-title"), t("closed-text"));
      return false;
    }
    study = w;
    if (!screenBigEnough(w.min_screen)) { tooSmall(w.min_screen); return false; }
    let codes = null;
    const agreed = await consentScreen(w, async () => {
      const device = deviceRecord(null);
      const r = await post(`/api/s/${slug}/join`,
        { ...linkIds(), join_key: joinKey(), device, consent_version: w.consent_version ?? null }, { tooMany: true });
      if (r.ok) {
        const ack = await r.json();
        token = ack.token;
        codes = { resume: ack.resume_code || null, withdrawal: ack.withdrawal_code || null };
        app.dataset.token = token;
        deviceMemory().remember(device);
        keepWithdrawalCode(codes.withdrawal);
        return null;
      }
      if (r.status === 429) return t("join-too-many", { minutes: retryMinutes(r) });
      const { code, message } = await problemOf(r);
      console.error(`diaphane: join answered ${r.status} ${code}: ${message}`);
      if (r.status === 409 && code === "stale-consent") return { again: true };
      if (r.status === 409 && code === "full") return t("join-full");
      if (r.status === 409 && code === "conflict") return { text: t("join-conflict"), resume: true };
      if (r.status === 404) return t("join-closed");
      if (r.status === 410) return t("join-already");
      return t("join-failed");
    }, resumeElsewhere, { changed });
    if (agreed === "again") { changed = true; loading(t("loading")); continue; }
    if (!agreed) { declined(fromPanel()); return false; }
    if (codes && codes.resume) await resumeCodeScreen(codes.resume, codes.withdrawal);
    return true;
  }
}

/** Continues, in this browser, a participation begun elsewhere: a problem's text, or null. */
async function resumeElsewhere(code) {
  if (!code.trim()) return t("resume-empty");
  const r = await post(`/api/s/${slug}/resume`, { code }, { tooMany: true });
  if (r.ok) {
    const ack = await r.json();
    token = ack.token;
    app.dataset.token = token;
    keepWithdrawalCode(ack.withdrawal_code);
    return null;
  }
  if (r.status === 429) return t("resume-too-many", { minutes: retryMinutes(r) });
  const { code: why, message } = await problemOf(r);
  console.error(`diaphane: resume answered ${r.status} ${why}: ${message}`);
  if (r.status === 404) return t("resume-not-found");
  if (r.status === 410) return t("resume-ended");
  return t("resume-failed");
}

// ---- instructions and feedback -----------------------------------------------------
// The example a part's instructions show: its practice stimulus. For the shape part,
// with a correctly set gauge: of the practice gauges not asked first (the first is still
// a question the participant has not seen answered), the most oblique, which shows how a
// disk lies on a slanted surface (one facing the viewer would be a plain circle).
function example(part, trials) {
  const practice = trials.filter((t) => t.part === part && t.practice);
  if (practice.length === 0) return null;
  if (part !== "shape") return { trial: practice[0], caption: t("example-caption-practice") };
  const pool = practice.length > 1 ? practice.slice(1) : practice;
  const shown = pool.reduce((a, b) => (slantDeg(b.feedback.normal) > slantDeg(a.feedback.normal) ? b : a));
  return { trial: shown, answered: true,
    caption: t("example-caption-shape") };
}
async function instructions(part, trials) {
  const count = trials.filter((t) => t.part === part && !t.practice).length;
  const practice = trials.filter((t) => t.part === part && t.practice).length;
  const shown = example(part, trials);
  loading(t("loading-instructions"), el("h1", { text: partName(part) }));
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
      "aria-label": t("ball-label") });
    drawBall(ball);
    figure = el("div", { class: "examples" },
      el("figure", { class: "example" }, el("figcaption", { text: t("ball-caption") }), ball),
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
      if (r.code === "withdrawn") { over = true; forgetEverything(); withdrawnScreen({ contact: study && study.contact }); return true; }
      ending(t("ended-title"), t("refused-ended"));
      return true;
    }
    answered.delete(r.trial_key);
    await new Promise((done) => {
      const again = el("button", { id: "again", class: "primary", text: t("refused-button") });
      again.addEventListener("click", done);
      screen("refused", el("h1", { text: t("refused-title") }),
        el("p", { id: "refusal", text: t("refused-text") }),
        el("p", { text: t("refused-again") }),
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
  if (over) return;
  if (!token && !(await welcome())) return;
  if (stale()) return;
  if (languageLoaded()) loading(t("loading"));
  const progress = await getJson(api(""));
  if (stale()) return;
  // The first answer that names the language (a reload, a link with its token): the
  // catalogue before any screen.
  await language(progress.language || pageLanguage());
  if (stale()) return;
  if (progress.error) {
    console.error(`diaphane: progress answered ${progress.error} ${progress.code}: ${progress.message}`);
    if (progress.code === "withdrawn") {
      over = true;
      forgetEverything();
      withdrawnScreen({});
    } else {
      ending(t("ended-title"), progress.error === 410 ? t("ended-thanks") : t("link-invalid"));
    }
    return;
  }
  study = progress.study;
  shownWithdrawalCode();
  if (progress.pilot && !document.getElementById("pilot-banner")) {
    // Outside #app, so that it stays on every screen.
    document.body.prepend(el("p", { id: "pilot-banner", role: "note", text: t("pilot-banner") }));
  }
  flush();
  if (progress.done) { doneScreen(progress.done); return; }
  if (progress.state !== "started") { ending(t("thanks-title"), t("ended-text")); return; }
  if (!progress.consented) {
    const agreed = await consentScreen(progress.study, async () => {
      const r = await post(api("/consent"), { consent_version: progress.study.consent_version });
      if (r.ok) return null;
      const { code } = await problemOf(r);
      // The text changed since this page showed it: the current one, read again.
      if (code === "stale-consent") { run().catch(fatal); return t("consent-changed"); }
      return t("consent-failed");
    });
    if (!agreed) { declined(fromPanel()); return; }
  }
  if (stale()) return;
  if (!progress.registered) {
    await registrationScreen(async (age, gender) => {
      const r = await post(api("/register"), { age, gender });
      if (r.ok) return null;
      const { code, message } = await problemOf(r);
      console.error(`diaphane: register answered ${r.status} ${code}: ${message}`);
      return r.status === 409 ? t("register-conflict") : r.status === 410 ? t("ended-text") : t("register-failed");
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
      loading(t("loading"));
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
      loading(t("loading-picture"), head);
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
    loading(t("saving-answers"));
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
  if (r.status === 409) { setTimeout(() => run().catch(fatal), 1000); return; }
  if (r.status === 410) {
    const { code } = await problemOf(r);
    if (code === "withdrawn") { over = true; forgetEverything(); withdrawnScreen({ contact: study && study.contact }); return; }
    ending(t("ended-title"), t("ended-thanks"));
    return;
  }
  await stuck({ kind: "error", title: t("finish-failed-title"), text: t("finish-failed-text"),
    detail: `finish answered ${r.status}` });
  run();
}
run().catch(fatal);
