// The page's screens outside a trial: each replaces the whole of #app, and says which
// screen it is in `data-screen` (for people reading the page, and the tests). Every word
// comes from the catalogue (`t`, i18n.js); text that is not ours (the study's title,
// the researcher's consent and contact, codes, what the participant typed, a picture's
// labels) sits in an element marked `data-verbatim`, which the pseudo-locale's browser
// test skips.

import { DEG, angleDeg, drawComparison, drawMarker, grade, GOOD_DEG, CLOSE_DEG } from "./gauge.js";
import { instructionsText, partName } from "./text.js";
import { answerMatches } from "./answers.js";
import { t, tParts } from "./i18n.js";

export const app = typeof document !== "undefined" ? document.getElementById("app") : null;

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "on") for (const [ev, f] of Object.entries(v)) e.addEventListener(ev, f);
    else if (k === "text") e.textContent = v;
    else if (v !== false && v !== undefined && v !== null) e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) if (c !== null && c !== undefined && c !== "") e.append(c);
  return e;
}
/** An element holding text that is not from the catalogue. */
export function verbatim(tag, text, attrs = {}) { return el(tag, { ...attrs, "data-verbatim": true, text }); }
/** Message `id`'s parts as children: elements given as arguments (verbatim text, a
 * code) stand in their place. */
export function tNodes(id, args) { return tParts(id, args); }

// Keys bound for one screen are unbound when it goes; so is anything else the screen
// registered to undo (a resize listener).
let screenKeys = null;
let leaving = [];
export function screen(name, ...children) {
  if (screenKeys) { document.removeEventListener("keydown", screenKeys); screenKeys = null; }
  for (const f of leaving.splice(0)) f();
  app.replaceChildren(...children.filter((c) => c));
  app.dataset.screen = name;
  drawFooter();
  delete app.dataset.trial;
  delete app.dataset.part;
  delete app.dataset.painted;
  delete app.dataset.layout;
  window.scrollTo(0, 0);
}
export function keys(handler) {
  screenKeys = handler;
  document.addEventListener("keydown", handler);
}
/** `f` runs when the screen now shown is replaced. */
export function onLeave(f) { leaving.push(f); }

export function loading(text, ...above) {
  screen("loading", ...above, el("p", { class: "loading", id: "loading", role: "status" },
    el("span", { class: "spinner", "aria-hidden": "true" }), ` ${text}`));
}
export function message(title, ...paragraphs) {
  screen("message", el("h1", { text: title }), ...paragraphs.map((p) => el("p", { class: "message", text: p })));
}
/** A message that ends the session: no withdrawal link under it any more. */
export function ending(title, ...paragraphs) {
  footerOff();
  message(title, ...paragraphs);
}
export function disable(root) {
  for (const c of root.querySelectorAll("button, input, canvas")) {
    c.disabled = true;
    c.setAttribute("aria-disabled", "true");
  }
}
export function contactLine(contact) {
  return contact ? el("p", { class: "contact" }, el("strong", { text: t("contact-label") }), " ",
    verbatim("span", contact, { id: "contact" })) : null;
}

// ---- the footer: the way to withdraw, and the withdrawal code, under every screen ----
// Outside #app (which each screen replaces), under it: it never covers the picture or
// the controls. Shown from the moment the page has its language until the session ends
// (done, withdrawn, declined); hidden on the withdrawal screen itself.
const foot = { on: false, onWithdraw: null, code: null, node: null };
export function footerOn(onWithdraw) { foot.on = true; foot.onWithdraw = onWithdraw; drawFooter(); }
export function footerOff() { foot.on = false; drawFooter(); }
export function footerCode(code) { foot.code = code || null; drawFooter(); }
function drawFooter() {
  if (!app) return;
  if (!foot.node) {
    foot.node = el("footer", { id: "participant-footer", class: "participant-footer" });
    app.after(foot.node);
  }
  const shown = foot.on && app.dataset.screen !== "withdraw";
  foot.node.hidden = !shown;
  if (!shown) { foot.node.replaceChildren(); return; }
  const link = el("button", { id: "withdraw-link", type: "button", class: "link", text: t("withdraw-link") });
  link.addEventListener("click", () => foot.onWithdraw && foot.onWithdraw());
  foot.node.replaceChildren(link);
  if (foot.code) {
    foot.node.append(el("p", { id: "withdrawal-code", class: "hint" },
      ...tNodes("withdrawal-code-line", { code: verbatim("span", foot.code, { class: "code-inline" }) })));
  }
}

// A notice that stays above every screen until dismissed (said once: storage refused).
export function notice(text) {
  if (document.getElementById("notice")) return;
  const close = el("button", { id: "notice-close", type: "button", text: t("notice-ok") });
  const box = el("div", { id: "notice", class: "notice", role: "status" }, el("span", { text }), close);
  close.addEventListener("click", () => box.remove());
  app.before(box);
}

/**
 * The consent screen. `agree()` joins: null, a problem's text, `{ text, resume: true }`
 * (a problem the resume code solves: its form opens) or `{ again: true }` (the consent
 * changed: shown again). `resume(code)`, when given, continues a participation begun
 * elsewhere with its resume code (null or a problem's text). `changed`: the consent is
 * shown again because it changed since it was read. Resolves true once joined or
 * resumed, false when the participant declines, "again" for a changed consent.
 */
export function consentScreen(study, agree, resume = null, { changed = false } = {}) {
  return new Promise((done) => {
    const error = el("p", { class: "error", id: "consent-error", role: "alert" });
    const yes = el("button", { id: "consent", class: "primary", text: t("consent-agree") });
    const no = el("button", { id: "decline", text: t("consent-decline") });
    let elsewhere = null;
    if (resume) {
      // Someone who began on another browser or device continues with the code they
      // were shown there (a panel id alone does not let them in).
      const input = el("input", { id: "resume-code", type: "text", autocomplete: "off", autocapitalize: "characters",
        spellcheck: "false", maxlength: "16", placeholder: t("resume-placeholder"), "aria-label": t("resume-code-label") });
      const go = el("button", { id: "resume", type: "submit", text: t("continue") });
      const said = el("p", { class: "error", id: "resume-error", role: "alert" });
      const form = el("form", { class: "resume" }, el("label", { for: "resume-code", text: t("resume-code-label") }), " ", input, go, said);
      form.addEventListener("submit", async (e) => {
        e.preventDefault();
        go.disabled = true;
        const problem = await resume(input.value);
        go.disabled = false;
        if (problem) { said.textContent = problem; input.focus(); return; }
        done(true);
      });
      elsewhere = el("details", { id: "resume-elsewhere" },
        el("summary", { text: t("resume-elsewhere") }), form);
    }
    yes.addEventListener("click", async () => {
      yes.disabled = no.disabled = true;
      yes.textContent = t("one-moment");
      const problem = await agree();
      if (problem && problem.again) { done("again"); return; }
      if (problem) {
        error.textContent = typeof problem === "string" ? problem : problem.text;
        yes.disabled = no.disabled = false;
        yes.textContent = t("consent-agree");
        if (elsewhere && problem.resume) elsewhere.open = true;
        return;
      }
      done(true);
    });
    no.addEventListener("click", () => done(false));
    // Under the researcher's text, what the server states itself: how long the study
    // takes (estimated from its plan) and what it records (from its settings).
    const recorded = (study.recorded || []).map((line) => el("li", { text: line }));
    screen("consent",
      verbatim("h1", study.title),
      changed ? el("p", { id: "consent-changed", class: "notice-inline", role: "alert", text: t("consent-changed") }) : null,
      verbatim("div", study.consent, { id: "consent-text", class: "consent" }),
      study.duration ? el("p", { id: "consent-duration", text: study.duration }) : null,
      recorded.length ? el("section", { id: "consent-recorded", "aria-labelledby": "recorded-heading" },
        el("h2", { id: "recorded-heading", text: t("recorded-heading") }),
        el("ul", {}, ...recorded)) : null,
      contactLine(study.contact),
      error,
      el("div", { class: "controls" }, yes, no),
      elsewhere);
    yes.focus();
  });
}

/** Shows the resume code just issued (and the withdrawal code, a different one, when
 * there is one), until the participant has taken note of them. */
export function resumeCodeScreen(code, withdrawalCode = null) {
  return new Promise((done) => {
    const ok = el("button", { id: "noted", class: "primary", text: t("continue") });
    ok.addEventListener("click", () => done());
    screen("resume-code",
      el("h1", { text: t("resume-code-title") }),
      verbatim("p", code, { class: "resume-code", id: "shown-resume-code" }),
      el("p", { text: t("resume-code-text") }),
      el("p", { text: t("resume-code-here") }),
      withdrawalCode ? el("section", { id: "withdrawal-code-section" },
        el("h2", { text: t("withdrawal-code-title") }),
        verbatim("p", withdrawalCode, { class: "resume-code", id: "shown-withdrawal-code" }),
        el("p", { text: t("withdrawal-code-text") })) : null,
      el("div", { class: "controls" }, ok));
    ok.focus({ preventScroll: true });
  });
}

export function declined(fromPanel) {
  const lines = [t("declined-text")];
  if (fromPanel) lines.push(t("declined-panel"));
  ending(t("declined-title"), ...lines);
  app.dataset.screen = "declined";
}

export function tooSmall(min) {
  // Sizes as strings: pixel counts are not grouped ("1,280") like amounts.
  ending(t("too-small-title"), t("too-small-text", { minWidth: String(min[0]), minHeight: String(min[1]),
    width: String(window.screen.width), height: String(window.screen.height) }));
  app.dataset.screen = "too-small";
}

export function registrationScreen(submitAnswers) {
  return new Promise((done) => {
    const age = el("input", { id: "age", type: "number", inputmode: "numeric", min: "16", max: "120",
      required: true, "aria-describedby": "age-error" });
    const ageError = el("p", { class: "error", id: "age-error" });
    const genderError = el("p", { class: "error", id: "gender-error" });
    const formError = el("p", { class: "error", id: "register-error", role: "alert" });
    const genders = [["female", t("gender-female")], ["male", t("gender-male")], ["other", t("gender-other")],
      ["prefer-not-to-say", t("gender-none")]];
    const submit = el("button", { id: "register", class: "primary", type: "submit", text: t("continue") });
    const form = el("form", { novalidate: true },
      el("p", { class: "field" }, el("label", { for: "age", text: t("age-label") }), age, ageError),
      el("fieldset", { "aria-describedby": "gender-error" }, el("legend", { text: t("gender-legend") }),
        ...genders.map(([v, t]) => el("label", { class: "choice" },
          el("input", { type: "radio", name: "gender", value: v }), ` ${t}`)),
        genderError),
      formError,
      el("div", { class: "controls" }, submit));
    form.addEventListener("submit", async (e) => {
      e.preventDefault();
      const g = form.querySelector("input[name=gender]:checked");
      const a = Number(age.value);
      ageError.textContent = Number.isInteger(a) && a >= 16 && a <= 120 ? "" : t("age-error");
      genderError.textContent = g ? "" : t("gender-error");
      formError.textContent = "";
      if (ageError.textContent) { age.focus(); return; }
      if (genderError.textContent) { form.querySelector("input[name=gender]").focus(); return; }
      submit.disabled = true;
      submit.textContent = t("saving");
      const problem = await submitAnswers(a, g.value);
      if (!problem) { done(); return; }
      submit.disabled = false;
      submit.textContent = t("continue");
      formError.textContent = problem;
    });
    screen("register", el("h1", { text: t("register-title") }), form);
    age.focus();
  });
}

/** A one-line picture of what "closer to the surface" means: the scene seen from the
 * side, the viewer on the left, the surface, and two labels at different distances
 * from it along the line of sight. Drawn at twice its CSS size (sharp on phones). */
function depthPicture() {
  const c = el("canvas", { width: 640, height: 150, class: "depth-picture", role: "img",
    "aria-label": t("depth-picture-label") });
  const ctx = c.getContext("2d");
  ctx.lineCap = "round";
  // The viewer, looking right.
  ctx.fillStyle = "#334"; ctx.font = "600 22px system-ui, sans-serif"; ctx.textBaseline = "middle";
  ctx.fillText(t("depth-picture-you"), 8, 75);
  ctx.strokeStyle = "#889"; ctx.lineWidth = 2; ctx.setLineDash([]);
  ctx.beginPath(); ctx.moveTo(56, 75); ctx.lineTo(120, 75); ctx.lineTo(110, 68); ctx.moveTo(120, 75); ctx.lineTo(110, 82); ctx.stroke();
  // The surface, edge-on.
  ctx.strokeStyle = "#556"; ctx.lineWidth = 4;
  ctx.beginPath(); ctx.moveTo(520, 6); ctx.bezierCurveTo(470, 50, 560, 100, 500, 144); ctx.stroke();
  ctx.fillStyle = "#556"; ctx.font = "20px system-ui, sans-serif"; ctx.fillText(t("depth-picture-surface"), 545, 20);
  const label = (x, y, text, to) => {
    ctx.strokeStyle = "#2d4f8a"; ctx.lineWidth = 2; ctx.setLineDash([6, 6]);
    ctx.beginPath(); ctx.moveTo(x + 22, y); ctx.lineTo(to, y); ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = "#2d4f8a"; ctx.fillRect(x - 22, y - 16, 44, 32);
    ctx.fillStyle = "#fff"; ctx.font = "700 22px system-ui, sans-serif"; ctx.textAlign = "center";
    ctx.fillText(text, x, y + 1);
    ctx.textAlign = "start";
  };
  // The labels' names are the catalogue's, so that the picture, its caption and its
  // description name them alike.
  label(470, 42, t("depth-picture-a"), 500);
  label(210, 112, t("depth-picture-b"), 505);
  return el("figure", { class: "depth-figure" }, c,
    el("figcaption", { class: "hint", text: t("depth-picture-caption") }));
}

/** A part's instructions, illustrated with its own practice stimulus (`figure`, made by
 * the caller), with its action button in view at 390 × 844 and 1280 × 720. */
export function instructionsScreen({ part, count, practice, touch, figure, onBegin }) {
  const begin = el("button", { id: "begin", class: "primary", text: practice ? t("begin-practice") : t("begin") });
  return new Promise((done) => {
    begin.addEventListener("click", () => { onBegin(); done(); });
    screen("instructions", el("h1", { text: partName(part) }),
      el("p", { id: "instructions", text: instructionsText(part, touch) }),
      part === "depth" ? depthPicture() : null,
      el("p", { class: "hint", text: practice ? t("instructions-practice", { practice, count }) : t("instructions-count", { count }) }),
      el("div", { class: "controls" }, begin),
      figure);
    app.dataset.part = part;
    begin.focus({ preventScroll: true });
  });
}

/** The words of a practice trial's feedback: `parts`, children for its paragraph (the
 * labels and the typed text in their own verbatim spans). */
export function feedbackWords(trial, response) {
  const f = trial.feedback || {};
  if (trial.part === "shape" && f.normal && response.normal) {
    const off = Math.round(angleDeg(response.normal, f.normal));
    const g = grade(off);
    return { grade: g, off, parts: tNodes("feedback-shape", { grade: g, off, good: GOOD_DEG, close: CLOSE_DEG }) };
  }
  if (trial.part === "depth" && f.closer) {
    const [left, right] = trial.labels || [null, null];
    const label = f.closer === "left" ? left : right;
    return { parts: tNodes("feedback-depth", { correct: response.choice === f.closer ? "yes" : "no",
      label: label === null ? t(`side-${f.closer}`) : verbatim("span", label), side: f.closer }) };
  }
  if (trial.part === "text" && f.text) {
    const text = verbatim("span", f.text);
    if (response.unreadable) return { parts: tNodes("feedback-text-unreadable", { text }) };
    // The practice's verdict, as the server scores it (one rule: web/tests/answer-cases.json).
    const correct = answerMatches(response.text || "", f.text, trial.forgive_diacritics !== false) ? "yes" : "no";
    return { parts: tNodes("feedback-text", { correct, typed: verbatim("span", response.text || ""), text }) };
  }
  return { parts: [] };
}

/** Practice feedback: the words, and for a gauge the two settings side by side. `box` is
 * the trial's stimulus (made by the caller). */
export function feedbackScreen({ trial, response, box, last }) {
  return new Promise((done) => {
    const f = trial.feedback || {};
    const words = feedbackWords(trial, response);
    let comparison = null;
    if (trial.part === "shape" && f.normal && response.normal) {
      // Drawn at twice its CSS size: sharp on a phone's screen.
      const canvas = el("canvas", { id: "comparison", width: 640, height: 340, role: "img",
        "aria-label": t("comparison-label", { off: words.off }) });
      drawComparison(canvas, response.normal, f.normal, [t("comparison-yours"), t("comparison-truth")]);
      comparison = el("figure", { class: "comparison" }, canvas,
        el("figcaption", { class: "hint", text: t("comparison-caption") }));
      const marker = el("canvas", { width: trial.size[0], height: trial.size[1] });
      drawMarker(marker, trial.gauge);
      box.append(marker);
    }
    const next = el("button", { id: "continue", class: "primary", text: last ? t("feedback-last") : t("feedback-next") });
    next.addEventListener("click", done);
    screen("feedback", el("div", { class: "progress" }, el("span", { class: "practice", text: t("practice-tag", { part: partName(trial.part) }) })),
      el("h2", { text: t("feedback-title") }),
      el("p", { id: "feedback", "data-grade": words.grade }, ...words.parts),
      el("div", { class: "controls" }, next),
      last ? el("p", { class: "hint", text: t("feedback-counted") }) : null,
      comparison, box);
    app.dataset.part = trial.part;
    next.focus({ preventScroll: true });
  });
}

export function doneScreen(done) {
  footerOff();
  const code = verbatim("strong", done.completion_code, { id: "completion-code", class: "code" });
  const copied = el("span", { class: "hint", id: "copied", role: "status" });
  const copy = el("button", { id: "copy", text: t("copy-code") });
  copy.addEventListener("click", async () => {
    try { await navigator.clipboard.writeText(done.completion_code); }
    catch {
      const range = document.createRange();
      range.selectNodeContents(code);
      getSelection().removeAllRanges();
      getSelection().addRange(range);
      document.execCommand("copy");
    }
    copied.textContent = ` ${t("copied")}`;
  });
  const parts = [el("h1", { text: t("done-title") }), el("p", { text: t("done-text") }),
    el("p", { class: "code-line" }, code, " ", copy, copied)];
  if (done.redirect_url) {
    parts.push(el("p", {}, `${t("done-redirect")} `, el("a", { href: done.redirect_url, id: "redirect", text: t("done-redirect-now") })));
    setTimeout(() => { location.href = done.redirect_url; }, 2500);
  }
  screen("done", ...parts);
  copy.focus({ preventScroll: true });
}

/**
 * The screen of a wait that did not end by itself (a picture that keeps failing, an
 * error in the page): what happened, the reference the researcher can look up, their
 * contact, and two ways on: try again, or withdraw. Resolves `"retry"` or `"withdraw"`.
 */
export function problemScreen({ title, text, reference, contact, pending, canWithdraw = true }) {
  return new Promise((done) => {
    const retry = el("button", { id: "retry", class: "primary", text: t("retry") });
    const leave = el("button", { id: "withdraw", text: t("withdraw-link") });
    retry.addEventListener("click", () => done("retry"));
    leave.addEventListener("click", () => done("withdraw"));
    screen("problem",
      el("h1", { text: title }),
      el("p", { id: "problem", text }),
      el("p", { text: pending > 0 ? t("problem-pending", { pending }) : t("problem-nothing-lost") }),
      el("p", {}, ...tNodes("problem-reference",
        { reference: verbatim("strong", reference, { id: "reference", class: "code" }) })),
      contactLine(contact),
      el("div", { class: "controls" }, retry, canWithdraw ? leave : null));
    retry.focus({ preventScroll: true });
  });
}

/**
 * The choice a withdrawal asks for: keep the answers given, or delete them, or go back
 * to the study. Resolves "keep", "delete" or "back".
 */
export function withdrawScreen() {
  return new Promise((done) => {
    const keep = el("button", { id: "withdraw-keep", text: t("withdraw-keep") });
    const erase = el("button", { id: "withdraw-delete", text: t("withdraw-delete") });
    const back = el("button", { id: "withdraw-back", class: "primary", text: t("withdraw-back") });
    keep.addEventListener("click", () => done("keep"));
    erase.addEventListener("click", () => done("delete"));
    back.addEventListener("click", () => done("back"));
    screen("withdraw",
      el("h1", { text: t("withdraw-title") }),
      el("p", { text: t("withdraw-text") }),
      el("p", { text: t("withdraw-choice") }),
      el("div", { class: "controls withdraw-choices" }, keep, erase),
      el("div", { class: "controls" }, back));
    // The focus on the way back: a stray Enter withdraws nobody.
    back.focus({ preventScroll: true });
  });
}

/** After a withdrawal: what became of the answers (with the withdrawal code, when they
 * were kept), and the way out the study offers (the panel's own return, or its code). */
export function withdrawnScreen(w) {
  footerOff();
  const lines = [el("p", { class: "message", text: t("withdrawn-text") })];
  if (w && typeof w.erased === "boolean") lines.push(el("p", { class: "message", id: "withdrawn-answers", text: t(w.erased ? "withdrawn-erased" : "withdrawn-kept") }));
  if (w && w.withdrawal_code) {
    lines.push(el("p", { class: "message", id: "withdrawn-withdrawal-code" }, ...tNodes("withdrawal-code-line",
      { code: verbatim("strong", w.withdrawal_code, { class: "code" }) })));
  }
  if (w && w.how === "panel") {
    lines.push(el("p", { class: "message", text: t("withdrawn-panel") }));
  } else if (w && w.completion_code) {
    lines.push(el("p", { class: "message" }, ...tNodes("withdrawn-code",
      { code: verbatim("strong", w.completion_code, { id: "withdrawn-completion-code", class: "code" }) })));
  }
  screen("withdrawn", el("h1", { text: t("withdrawn-title") }), ...lines, w && w.contact ? contactLine(w.contact) : null);
}

/** The screen when not even the English catalogue could be loaded: its words are the
 * only ones the page holds itself (i18n.js's fallback). Resolves when the participant
 * asks to try again. */
export function languageFailedScreen() {
  return new Promise((done) => {
    const retry = el("button", { id: "retry", class: "primary", text: t("retry") });
    retry.addEventListener("click", () => done());
    screen("problem", el("h1", { text: t("language-failed-title") }), el("p", { id: "problem", text: t("language-failed-text") }),
      el("div", { class: "controls" }, retry));
    retry.focus({ preventScroll: true });
  });
}

/** The angle of a normal from the viewer, degrees (how much an example shows). */
export function slantDeg(n) { return Math.acos(Math.max(-1, Math.min(1, n[2]))) / DEG; }
