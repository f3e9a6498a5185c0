// The page's screens outside a trial: each replaces the whole of #app, and says which
// screen it is in `data-screen` (for people reading the page, and the tests).

import { DEG, angleDeg, drawComparison, drawMarker, grade, GOOD_DEG, CLOSE_DEG } from "./gauge.js";
import { PART_NAMES, instructionsText, normalised } from "./text.js";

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

// Keys bound for one screen are unbound when it goes; so is anything else the screen
// registered to undo (a resize listener).
let screenKeys = null;
let leaving = [];
export function screen(name, ...children) {
  if (screenKeys) { document.removeEventListener("keydown", screenKeys); screenKeys = null; }
  for (const f of leaving.splice(0)) f();
  app.replaceChildren(...children.filter((c) => c));
  app.dataset.screen = name;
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
export function disable(root) {
  for (const c of root.querySelectorAll("button, input, canvas")) {
    c.disabled = true;
    c.setAttribute("aria-disabled", "true");
  }
}
export function contactLine(contact) {
  return contact ? el("p", { class: "contact" }, el("strong", { text: "Questions? " }),
    el("span", { id: "contact", text: contact })) : null;
}

// A notice that stays above every screen until dismissed (said once: storage refused).
export function notice(text) {
  if (document.getElementById("notice")) return;
  const close = el("button", { id: "notice-close", type: "button", text: "OK" });
  const box = el("div", { id: "notice", class: "notice", role: "status" }, el("span", { text }), close);
  close.addEventListener("click", () => box.remove());
  app.before(box);
}

/**
 * The consent screen. `agree()` joins (a problem's text, or null); `resume(code)`, when
 * given, continues a participation begun elsewhere with its resume code (the same).
 * Resolves true once joined or resumed, false when the participant declines.
 */
export function consentScreen(study, agree, resume = null) {
  return new Promise((done) => {
    const error = el("p", { class: "error", id: "consent-error", role: "alert" });
    const yes = el("button", { id: "consent", class: "primary", text: "I agree to take part" });
    const no = el("button", { id: "decline", text: "I do not agree" });
    let elsewhere = null;
    if (resume) {
      // Someone who began on another browser or device continues with the code they
      // were shown there (a panel id alone does not let them in).
      const input = el("input", { id: "resume-code", type: "text", autocomplete: "off", autocapitalize: "characters",
        spellcheck: "false", maxlength: "16", placeholder: "ABCDE-FGHJK", "aria-label": "Resume code" });
      const go = el("button", { id: "resume", type: "submit", text: "Continue" });
      const said = el("p", { class: "error", id: "resume-error", role: "alert" });
      const form = el("form", { class: "resume" }, el("label", { for: "resume-code", text: "Resume code " }), input, go, said);
      form.addEventListener("submit", async (e) => {
        e.preventDefault();
        go.disabled = true;
        const problem = await resume(input.value);
        go.disabled = false;
        if (problem) { said.textContent = problem; input.focus(); return; }
        done(true);
      });
      elsewhere = el("details", { id: "resume-elsewhere" },
        el("summary", { text: "Started on another device or browser? Continue with your resume code" }), form);
    }
    yes.addEventListener("click", async () => {
      yes.disabled = no.disabled = true;
      yes.textContent = "One moment…";
      const problem = await agree();
      if (problem) {
        error.textContent = problem;
        yes.disabled = no.disabled = false;
        yes.textContent = "I agree to take part";
        if (elsewhere && problem.includes("resume code")) elsewhere.open = true;
        return;
      }
      done(true);
    });
    no.addEventListener("click", () => done(false));
    // Under the researcher's text, what the server states itself: how long the study
    // takes (estimated from its plan) and what it records (from its settings).
    const recorded = (study.recorded || []).map((line) => el("li", { text: line }));
    screen("consent",
      el("h1", { text: study.title }),
      el("div", { id: "consent-text", class: "consent", text: study.consent }),
      study.duration ? el("p", { id: "consent-duration", text: study.duration }) : null,
      recorded.length ? el("section", { id: "consent-recorded", "aria-labelledby": "recorded-heading" },
        el("h2", { id: "recorded-heading", text: "What this study records" }),
        el("ul", {}, ...recorded)) : null,
      contactLine(study.contact),
      error,
      el("div", { class: "controls" }, yes, no),
      elsewhere);
    yes.focus();
  });
}

/** Shows the resume code just issued, until the participant has taken note of it. */
export function resumeCodeScreen(code) {
  return new Promise((done) => {
    const ok = el("button", { id: "noted", class: "primary", text: "Continue" });
    ok.addEventListener("click", () => done());
    screen("resume-code",
      el("h1", { text: "Your resume code" }),
      el("p", { class: "resume-code", id: "shown-resume-code", text: code }),
      el("p", { text: "If you need to continue on another device or browser, open the study link there and enter this code. Please write it down: it is shown only now." }),
      el("p", { text: "On this device you do not need it: the study remembers you." }),
      el("div", { class: "controls" }, ok));
    ok.focus({ preventScroll: true });
  });
}

export function declined(fromPanel) {
  const lines = ["You chose not to take part, and nothing about you was stored. You can close this page."];
  if (fromPanel) lines.push("If you came from Prolific, please return the study there, so that your place goes to someone else.");
  message("Thank you for your time", ...lines);
  app.dataset.screen = "declined";
}

export function tooSmall(min) {
  message("This study needs a larger screen",
    `Its pictures need a screen of at least ${min[0]} × ${min[1]} pixels, and this one is ` +
    `${window.screen.width} × ${window.screen.height}. Please open the link on a larger device ` +
    "(a computer or a tablet). Nothing was stored.");
  app.dataset.screen = "too-small";
}

export function registrationScreen(submitAnswers) {
  return new Promise((done) => {
    const age = el("input", { id: "age", type: "number", inputmode: "numeric", min: "16", max: "120",
      required: true, "aria-describedby": "age-error" });
    const ageError = el("p", { class: "error", id: "age-error" });
    const genderError = el("p", { class: "error", id: "gender-error" });
    const formError = el("p", { class: "error", id: "register-error", role: "alert" });
    const genders = [["female", "Female"], ["male", "Male"], ["other", "Other"], ["prefer-not-to-say", "Prefer not to say"]];
    const submit = el("button", { id: "register", class: "primary", type: "submit", text: "Continue" });
    const form = el("form", { novalidate: true },
      el("p", { class: "field" }, el("label", { for: "age", text: "Your age in years" }), age, ageError),
      el("fieldset", { "aria-describedby": "gender-error" }, el("legend", { text: "Gender" }),
        ...genders.map(([v, t]) => el("label", { class: "choice" },
          el("input", { type: "radio", name: "gender", value: v }), ` ${t}`)),
        genderError),
      formError,
      el("div", { class: "controls" }, submit));
    form.addEventListener("submit", async (e) => {
      e.preventDefault();
      const g = form.querySelector("input[name=gender]:checked");
      const a = Number(age.value);
      ageError.textContent = Number.isInteger(a) && a >= 16 && a <= 120 ? "" : "Please enter your age in whole years (16 to 120).";
      genderError.textContent = g ? "" : "Please choose one (or “Prefer not to say”).";
      formError.textContent = "";
      if (ageError.textContent) { age.focus(); return; }
      if (genderError.textContent) { form.querySelector("input[name=gender]").focus(); return; }
      submit.disabled = true;
      submit.textContent = "Saving…";
      const problem = await submitAnswers(a, g.value);
      if (!problem) { done(); return; }
      submit.disabled = false;
      submit.textContent = "Continue";
      formError.textContent = problem;
    });
    screen("register", el("h1", { text: "About you" }), form);
    age.focus();
  });
}

/** A one-line picture of what "closer to the surface" means: the scene seen from the
 * side, the viewer on the left, the surface, and two labels at different distances
 * from it along the line of sight. Drawn at twice its CSS size (sharp on phones). */
function depthPicture() {
  const c = el("canvas", { width: 640, height: 150, class: "depth-picture", role: "img",
    "aria-label": "Seen from the side: label A just in front of the surface, label B far in front of it. A is closer to the surface." });
  const ctx = c.getContext("2d");
  ctx.lineCap = "round";
  // The viewer, looking right.
  ctx.fillStyle = "#334"; ctx.font = "600 22px system-ui, sans-serif"; ctx.textBaseline = "middle";
  ctx.fillText("you", 8, 75);
  ctx.strokeStyle = "#889"; ctx.lineWidth = 2; ctx.setLineDash([]);
  ctx.beginPath(); ctx.moveTo(56, 75); ctx.lineTo(120, 75); ctx.lineTo(110, 68); ctx.moveTo(120, 75); ctx.lineTo(110, 82); ctx.stroke();
  // The surface, edge-on.
  ctx.strokeStyle = "#556"; ctx.lineWidth = 4;
  ctx.beginPath(); ctx.moveTo(520, 6); ctx.bezierCurveTo(470, 50, 560, 100, 500, 144); ctx.stroke();
  ctx.fillStyle = "#556"; ctx.font = "20px system-ui, sans-serif"; ctx.fillText("surface", 545, 20);
  const label = (x, y, text, to) => {
    ctx.strokeStyle = "#2d4f8a"; ctx.lineWidth = 2; ctx.setLineDash([6, 6]);
    ctx.beginPath(); ctx.moveTo(x + 22, y); ctx.lineTo(to, y); ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = "#2d4f8a"; ctx.fillRect(x - 22, y - 16, 44, 32);
    ctx.fillStyle = "#fff"; ctx.font = "700 22px system-ui, sans-serif"; ctx.textAlign = "center";
    ctx.fillText(text, x, y + 1);
    ctx.textAlign = "start";
  };
  label(470, 42, "A", 500);
  label(210, 112, "B", 505);
  return el("figure", { class: "depth-figure" }, c,
    el("figcaption", { class: "hint", text: "Seen from the side: A is closer to the surface than B. Behind the surface, it is the same." }));
}

/** A part's instructions, illustrated with its own practice stimulus (`figure`, made by
 * the caller), with its action button in view at 390 × 844 and 1280 × 720. */
export function instructionsScreen({ part, count, practice, touch, figure, onBegin }) {
  const begin = el("button", { id: "begin", class: "primary", text: practice ? "Begin the practice" : "Begin" });
  return new Promise((done) => {
    begin.addEventListener("click", () => { onBegin(); done(); });
    screen("instructions", el("h1", { text: PART_NAMES[part] }),
      el("p", { id: "instructions", text: instructionsText(part, touch) }),
      part === "depth" ? depthPicture() : null,
      el("p", { class: "hint", text: practice
        ? `First ${practice === 1 ? "one practice question, with its answer" : `${practice} practice questions, each with its answer`} shown after it; then ${count} questions.`
        : `${count} questions.` }),
      el("div", { class: "controls" }, begin),
      figure);
    app.dataset.part = part;
    begin.focus({ preventScroll: true });
  });
}

/** The words of a practice trial's feedback. */
export function feedbackWords(trial, response) {
  const f = trial.feedback || {};
  if (trial.part === "shape" && f.normal && response.normal) {
    const off = Math.round(angleDeg(response.normal, f.normal));
    const g = grade(off);
    const verdict = g === "good" ? "A good setting." : g === "close" ? "Close." : "Not quite: look again at how the surface turns there.";
    return { grade: g, off,
      text: `${verdict} Your gauge is ${off}° away from the surface's true orientation. ` +
        `Under ${GOOD_DEG}° is good; under ${CLOSE_DEG}° is close.` };
  }
  if (trial.part === "depth" && f.closer) {
    const [left, right] = trial.labels || ["left", "right"];
    const which = `“${f.closer === "left" ? left : right}” (${f.closer}) is the label closer to the surface.`;
    return { text: `${response.choice === f.closer ? "Correct." : "Not quite."} ${which}` };
  }
  if (trial.part === "text" && f.text) {
    const reads = `This label reads “${f.text}”.`;
    if (response.unreadable) return { text: `You could not read it. ${reads}` };
    return { text: `${normalised(response.text) === normalised(f.text) ? "Correct." : `You typed “${response.text}”.`} ${reads}` };
  }
  return { text: "" };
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
        "aria-label": `Your gauge beside the surface's true orientation, ${words.off}° apart` });
      drawComparison(canvas, response.normal, f.normal, ["Your setting", "The surface"]);
      comparison = el("figure", { class: "comparison" }, canvas,
        el("figcaption", { class: "hint", text: "Green disk, red needle: your setting. Orange disk, blue needle: the surface's true orientation at the gauge, circled in red in the picture." }));
      const marker = el("canvas", { width: trial.size[0], height: trial.size[1] });
      drawMarker(marker, trial.gauge);
      box.append(marker);
    }
    const next = el("button", { id: "continue", class: "primary", text: last ? "Start the questions" : "Next practice question" });
    next.addEventListener("click", done);
    screen("feedback", el("div", { class: "progress" }, el("span", { class: "practice", text: `Practice · ${PART_NAMES[trial.part]}` })),
      el("h2", { text: "How you did" }),
      el("p", { id: "feedback", "data-grade": words.grade, text: words.text }),
      el("div", { class: "controls" }, next),
      last ? el("p", { class: "hint", text: "The questions that follow are counted, and give no feedback." }) : null,
      comparison, box);
    app.dataset.part = trial.part;
    next.focus({ preventScroll: true });
  });
}

export function doneScreen(done) {
  const code = el("strong", { id: "completion-code", class: "code", text: done.completion_code });
  const copied = el("span", { class: "hint", id: "copied", role: "status" });
  const copy = el("button", { id: "copy", text: "Copy the code" });
  copy.addEventListener("click", async () => {
    try { await navigator.clipboard.writeText(done.completion_code); }
    catch {
      const range = document.createRange();
      range.selectNodeContents(code);
      getSelection().removeAllRanges();
      getSelection().addRange(range);
      document.execCommand("copy");
    }
    copied.textContent = " Copied.";
  });
  const parts = [el("h1", { text: "Thank you!" }), el("p", { text: "You have finished the study. Your completion code:" }),
    el("p", { class: "code-line" }, code, " ", copy, copied)];
  if (done.redirect_url) {
    parts.push(el("p", {}, "Taking you back to the panel… ", el("a", { href: done.redirect_url, id: "redirect", text: "Continue now" })));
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
    const retry = el("button", { id: "retry", class: "primary", text: "Try again" });
    const leave = el("button", { id: "withdraw", text: "Withdraw from the study" });
    retry.addEventListener("click", () => done("retry"));
    leave.addEventListener("click", () => done("withdraw"));
    screen("problem",
      el("h1", { text: title }),
      el("p", { id: "problem", text }),
      el("p", { text: pending > 0
        ? `Your answers so far are kept in this tab (${pending} still to be sent): please keep it open.`
        : "Nothing you have answered is lost." }),
      el("p", {}, "If it keeps happening, please tell the researcher, quoting this reference: ",
        el("strong", { id: "reference", class: "code", text: reference })),
      contactLine(contact),
      el("div", { class: "controls" }, retry, canWithdraw ? leave : null));
    retry.focus({ preventScroll: true });
  });
}

/** After a withdrawal: the way out the study offers (the panel's return, or its code). */
export function withdrawnScreen(w) {
  const lines = [];
  if (w && w.how === "panel") {
    lines.push("You have withdrawn from the study; nothing more will be recorded.",
      "Please return the study on Prolific (“Return submission”), so that you are not marked as having abandoned it and your place goes to someone else.");
  } else {
    lines.push("You have withdrawn from the study; nothing more will be recorded.");
    if (w && w.completion_code) lines.push(`If you were asked for a code to show that you took part, it is ${w.completion_code}.`);
  }
  message("You have withdrawn", ...lines);
  if (w && w.contact) app.append(contactLine(w.contact));
  app.dataset.screen = "withdrawn";
}

/** The angle of a normal from the viewer, degrees (how much an example shows). */
export function slantDeg(n) { return Math.acos(Math.max(-1, Math.min(1, n[2]))) / DEG; }
