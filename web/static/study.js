// The participant's side of a Diaphane study: the welcome and consent screen, then (once
// the participant agrees, and only then, does the server create them) registration and
// the trials the server planned (shape with a gauge figure, depth, text), each posted
// through an outbox in localStorage that is retried until the server acknowledges.
// The browser only reports what the participant did; the server scores it.

const app = document.getElementById("app");
const banner = document.getElementById("banner");
const slug = app.dataset.slug;
let token = app.dataset.token;
const api = (path) => `/api/p/${token}${path}`;
const outboxKey = () => `diaphane-outbox-${token}`;

// ---- retrying: one rule for every request that must get through ---------------------
// Waits double from `first` up to RETRY_MAX_MS; a wait for an outage ends at once when
// the browser comes back online or the page becomes visible again, and when a probe
// (about once a second, only during an outage) finds the server answering again. A wait
// the server asked for (Retry-After: it is busy, not gone) is kept.
const RETRY_MAX_MS = 5000;
const PROBE_MS = 1000;
// No request may hang: a network that drops packets silently fails it after this.
const REQUEST_TIMEOUT_MS = 15000;
const sleepers = new Set();
function sleep(ms, wakeable = true) {
  return new Promise((ok) => {
    const done = () => { clearTimeout(timer); sleepers.delete(done); ok(); };
    const timer = setTimeout(done, ms);
    if (wakeable) sleepers.add(done);
  });
}
function wakeAll() { for (const done of [...sleepers]) done(); }
window.addEventListener("online", wakeAll);
document.addEventListener("visibilitychange", () => { if (!document.hidden) wakeAll(); });
function timeoutSignal() {
  if (AbortSignal.timeout) return AbortSignal.timeout(REQUEST_TIMEOUT_MS);
  const c = new AbortController();
  setTimeout(() => c.abort(), REQUEST_TIMEOUT_MS);
  return c.signal;
}
function request(url, options = {}) { return fetch(url, { ...options, signal: timeoutSignal() }); }

// The outage banner: up while any request (each `retrying` call is one) cannot reach
// the server, down once every one of them has got through.
const unreachable = new Set();
let probing = false;
function outage(source, on) {
  if (on) unreachable.add(source); else unreachable.delete(source);
  banner.hidden = unreachable.size === 0;
  if (unreachable.size > 0) {
    banner.textContent = "The connection to the study server is lost. Nothing you have done is lost: " +
      "this page keeps trying and carries on by itself once the server answers. Please keep it open.";
    probe();
  }
}
async function probe() {
  if (probing) return;
  probing = true;
  try {
    while (unreachable.size > 0) {
      await new Promise((ok) => setTimeout(ok, PROBE_MS));
      try {
        const r = await request("/static/study.css", { method: "HEAD", cache: "no-store" });
        if (r.ok) wakeAll();
      } catch { /* still down */ }
    }
  } finally { probing = false; }
}
// Whether an answer means "busy, come back after Retry-After" (our server's 429 and 503
// carry one) rather than "down" (a proxy's 502/504, or a 503 without it).
function busy(r) {
  const after = Number(r.headers.get("Retry-After"));
  return (r.status === 429 || r.status === 503) && after > 0 ? after * 1000 : 0;
}

// Calls `attempt` until it settles the matter: it returns `{ value }` to finish,
// `{ retry: message, after: ms }` to try again later while the server is busy or
// unable (no outage), or `{ down: true }` when the server did not answer (an outage).
// A network error or a timeout is an outage. `say` hears each retry's message.
let sources = 0;
async function retrying(attempt, { first = 500, say = () => {} } = {}) {
  const source = ++sources;
  try {
    for (let wait = first; ; wait = Math.min(wait * 2, RETRY_MAX_MS)) {
      let outcome;
      try { outcome = await attempt(); } catch { outcome = { down: true }; }
      if ("value" in outcome) return outcome.value;
      outage(source, !!outcome.down);
      say(outcome.retry || "");
      if (outcome.after) await sleep(Math.max(wait, outcome.after), false);
      else await sleep(wait);
    }
  } finally { outage(source, false); }
}

// ---- outbox: every answer is kept until the server has it ------------------------
function outbox() {
  try { return JSON.parse(localStorage.getItem(outboxKey()) || "[]"); } catch { return []; }
}
function saveOutbox(items) { localStorage.setItem(outboxKey(), JSON.stringify(items)); }
let flushing = null;
// Sends the outbox's answers in order; an answer leaves it on a 2xx, or on a 4xx that no
// retry can fix (logged in the console), never otherwise.
async function flush() {
  if (flushing) return flushing;
  flushing = (async () => {
    for (let items = outbox(); items.length > 0; items = outbox()) {
      const item = items[0];
      await retrying(async () => {
        const r = await request(api("/trials"), {
          method: "POST",
          headers: { "Content-Type": "application/json" },
          body: JSON.stringify(item),
        });
        if (r.ok || (r.status >= 400 && r.status < 500 && r.status !== 408 && r.status !== 429)) {
          if (!r.ok) console.error("trial refused", r.status, await r.text());
          return { value: r };
        }
        const after = busy(r);
        return after ? { retry: "busy", after } : { down: true };
      });
      saveOutbox(outbox().filter((x) => x.idempotency_key !== item.idempotency_key));
    }
  })().finally(() => { flushing = null; });
  return flushing;
}
window.addEventListener("online", () => { if (token) flush(); });

// A post whose answer is not a server error (retried until it is not).
function post(path, body) {
  return retrying(async () => {
    const r = await request(path, {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
    if (r.status < 500 && r.status !== 429 && r.status !== 408) return { value: r };
    const after = busy(r);
    return after ? { retry: "busy", after } : { down: true };
  });
}
async function errorOf(r) {
  try { return (await r.json()).error || ""; } catch { return ""; }
}
// A server message as a sentence for a participant: capitalised, with a full stop.
function sentence(m) {
  if (!m) return "";
  const s = m[0].toUpperCase() + m.slice(1);
  return /[.!?]$/.test(s) ? s : `${s}.`;
}

// ---- screens -----------------------------------------------------------------------
function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "on") for (const [ev, f] of Object.entries(v)) e.addEventListener(ev, f);
    else if (k === "text") e.textContent = v;
    else if (v !== false && v !== undefined) e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) if (c !== null && c !== undefined && c !== "") e.append(c);
  return e;
}
// Replaces the screen; `name` is for people reading the page (and the tests). Keys
// bound for one screen are unbound when it goes.
let screenKeys = null;
function screen(name, ...children) {
  if (screenKeys) { document.removeEventListener("keydown", screenKeys); screenKeys = null; }
  app.replaceChildren(...children.filter((c) => c));
  app.dataset.screen = name;
  delete app.dataset.trial;
  delete app.dataset.part;
  delete app.dataset.painted;
  window.scrollTo(0, 0);
}
function keys(handler) {
  screenKeys = handler;
  document.addEventListener("keydown", handler);
}
function loading(text, ...above) {
  screen("loading", ...above, el("p", { class: "loading", id: "loading", role: "status" },
    el("span", { class: "spinner", "aria-hidden": "true" }), ` ${text}`));
}
function message(title, ...paragraphs) {
  screen("message", el("h1", { text: title }), ...paragraphs.map((p) => el("p", { class: "message", text: p })));
}
// Marks the screen as showing `trial` (for people reading the page's source, and tests);
// `data-painted` follows once its stimulus has been painted and the clock runs.
function showing(trial) {
  app.dataset.screen = "trial";
  app.dataset.trial = trial.key;
  app.dataset.part = trial.part;
}
function disable(root) {
  for (const c of root.querySelectorAll("button, input, canvas")) {
    c.disabled = true;
    c.setAttribute("aria-disabled", "true");
  }
}

// The link's panel ids, posted back with the consent (the server decides what they mean).
function linkIds() {
  const q = new URLSearchParams(location.search);
  const ids = {};
  for (const k of ["PROLIFIC_PID", "STUDY_ID", "SESSION_ID", "pid"]) if (q.get(k)) ids[k] = q.get(k);
  return ids;
}
const fromPanel = () => !!new URLSearchParams(location.search).get("PROLIFIC_PID");
// This browser's key for its consent to this study, kept across reloads and tabs: a
// consent posted twice (a lost answer retried, a second tab) is one participant.
function joinKey() {
  const name = `diaphane-join-${slug}`;
  const fresh = () => (crypto.randomUUID ? crypto.randomUUID()
    : Array.from(crypto.getRandomValues(new Uint8Array(16)), (b) => b.toString(16).padStart(2, "0")).join(""));
  try {
    let key = localStorage.getItem(name);
    if (!key) { key = fresh(); localStorage.setItem(name, key); }
    return key;
  } catch { return fresh(); }
}

// ---- data quality: the device, and whether the page was watched ----------------------
// What the device is (CSS pixels): at consent, and again with any trial at which one of
// these values changed. The viewport is the layout viewport (clientWidth/Height), which
// a phone's URL bar sliding away and a pinch zoom do not change; a resize or a rotation
// does. Its width leaves out a scrollbar, whose room study.css keeps on every page
// (scrollbar-gutter), so a page growing long enough to scroll is no device change.
function primaryPointer() {
  if (matchMedia("(pointer: coarse)").matches) return "touch";
  if (matchMedia("(pointer: fine)").matches) return "mouse";
  return navigator.maxTouchPoints > 0 ? "touch" : "unknown";
}
function deviceRecord(stage) {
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
const deviceKey = () => `diaphane-device-${token}`;
// The last device record sent, in memory too: where localStorage refuses (a private
// mode, a full quota) the page still compares against it instead of recording every
// trial as a change.
let lastDeviceSent = null;
function rememberDevice(d) {
  lastDeviceSent = d;
  try { localStorage.setItem(deviceKey(), JSON.stringify(d)); } catch { /* kept in memory */ }
}
// The device record of this trial when anything changed since the last one the server
// has (kept in localStorage, so a reload does not record the same device twice); the
// stimulus size counts once a trial has shown one.
function deviceChange(now) {
  let last = lastDeviceSent;
  try { last = JSON.parse(localStorage.getItem(deviceKey()) || "null") || last; } catch { /* in memory */ }
  const fields = ["screen_width", "screen_height", "viewport_width", "viewport_height", "device_pixel_ratio", "user_agent", "pointer"];
  if (last && "stimulus_css_px" in last) fields.push("stimulus_css_px");
  const changed = !last || fields.some((f) => last[f] !== now[f]);
  rememberDevice(now);
  return changed ? now : null;
}
// While a stimulus is shown: how long the page was hidden or without focus, how often,
// and how often fullscreen was left.
const watch = { active: false, since: null, hidden: 0, losses: 0, exits: 0 };
function away() { return document.hidden || !document.hasFocus(); }
function watchUpdate() {
  if (!watch.active) return;
  const now = performance.now();
  if (away()) {
    if (watch.since === null) { watch.since = now; watch.losses += 1; }
  } else if (watch.since !== null) {
    watch.hidden += now - watch.since;
    watch.since = null;
  }
}
document.addEventListener("visibilitychange", watchUpdate);
window.addEventListener("blur", watchUpdate);
window.addEventListener("focus", watchUpdate);
document.addEventListener("fullscreenchange", () => {
  if (watch.active && !document.fullscreenElement) watch.exits += 1;
});
function watchStart() {
  Object.assign(watch, { active: true, since: null, hidden: 0, losses: 0, exits: 0 });
  watchUpdate();
}
function watchStop() {
  watchUpdate();
  if (watch.since !== null) watch.hidden += performance.now() - watch.since;
  watch.active = false;
  return { hidden_ms: Math.round(watch.hidden), focus_losses: watch.losses, fullscreen_exits: watch.exits };
}
// Asks for fullscreen (studies that want it), from the click that starts a part.
function askFullscreen(study) {
  if (!study || !study.fullscreen || document.fullscreenElement || !document.documentElement.requestFullscreen) return;
  // A refusal is not held against anyone: the part goes on in the window. (Exits are
  // counted only from fullscreen, during a stimulus, so a refusal counts none.)
  document.documentElement.requestFullscreen().catch(() => {});
}

// Whether this screen can show the study: its sides, either orientation, at least the
// study's minimum (CSS pixels).
function screenBigEnough([minW, minH]) {
  const w = window.screen.width, h = window.screen.height;
  const [small, large] = [Math.min(w, h), Math.max(w, h)];
  return small >= Math.min(minW, minH) && large >= Math.max(minW, minH);
}

function consentScreen(study, agree) {
  return new Promise((done) => {
    const error = el("p", { class: "error", id: "consent-error", role: "alert" });
    const yes = el("button", { id: "consent", class: "primary", text: "I agree to take part" });
    const no = el("button", { id: "decline", text: "I do not agree" });
    yes.addEventListener("click", async () => {
      yes.disabled = no.disabled = true;
      yes.textContent = "One moment…";
      const problem = await agree();
      if (problem) {
        error.textContent = problem;
        yes.disabled = no.disabled = false;
        yes.textContent = "I agree to take part";
        return;
      }
      done(true);
    });
    no.addEventListener("click", () => done(false));
    screen("consent",
      el("h1", { text: study.title }),
      el("div", { id: "consent-text", class: "consent", text: study.consent }),
      study.contact ? el("p", { class: "contact" }, el("strong", { text: "Questions? " }),
        el("span", { id: "contact", text: study.contact })) : null,
      error,
      el("div", { class: "controls" }, yes, no));
    yes.focus();
  });
}

function declined() {
  const lines = ["You chose not to take part, and nothing about you was stored. You can close this page."];
  if (fromPanel()) lines.push("If you came from Prolific, please return the study there, so that your place goes to someone else.");
  message("Thank you for your time", ...lines);
  app.dataset.screen = "declined";
}

function tooSmall(min) {
  message("This study needs a larger screen",
    `Its pictures need a screen of at least ${min[0]} × ${min[1]} pixels, and this one is ` +
    `${window.screen.width} × ${window.screen.height}. Please open the link on a larger device ` +
    "(a computer or a tablet). Nothing was stored.");
  app.dataset.screen = "too-small";
}

function registrationScreen() {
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
      const r = await post(api("/register"), { age: a, gender: g.value });
      if (r.ok) { done(); return; }
      submit.disabled = false;
      submit.textContent = "Continue";
      formError.textContent = r.status === 409 ? sentence(await errorOf(r))
        : r.status === 410 ? "This participation has ended. Thank you."
        : "Your answers could not be saved. Please check them and try again.";
    });
    screen("register", el("h1", { text: "About you" }), form);
    age.focus();
  });
}

// ---- the stimulus ------------------------------------------------------------------
// Fetched until the server has it (a render may be queued: 503 with Retry-After) and
// decoded; no trial starts on a broken image (one that does not decode is fetched again).
// The image keeps its pixel size as its aspect and shrinks to the screen's width.
async function stimulusImage(trial, say) {
  const img = await retrying(async () => {
    const r = await request(trial.stimulus);
    if (r.status === 503) {
      // A render queued (or the server busy): it says when to come back.
      return { retry: "Preparing the picture…", after: busy(r) || 1000 };
    }
    if (r.status >= 400 && r.status < 500) {
      // Not a connection problem: the server cannot give this picture (yet).
      return { retry: "This picture cannot be loaded at the moment; trying again…", after: 5000 };
    }
    if (!r.ok) return { down: true };
    const url = URL.createObjectURL(await r.blob());
    const img = el("img", { src: url, width: trial.size[0], height: trial.size[1],
      alt: "The picture for this question", draggable: "false" });
    try { await img.decode(); } catch { URL.revokeObjectURL(url); return { retry: "The picture was damaged; loading it again…" }; }
    shownUrls.push(url);
    return { value: img };
  }, { first: 1000, say });
  return img;
}
// Object URLs of the pictures shown, let go of once their trial is over.
const shownUrls = [];
function forgetPictures() { while (shownUrls.length) URL.revokeObjectURL(shownUrls.pop()); }
// The stage is as wide as the picture, the screen, and the height the screen leaves
// beside the trial's controls (about 15rem) allow, whichever is least: no scrolling
// while the clock runs.
function stageOf(trial, img) {
  const box = el("div", { class: "stage", id: "stage", tabindex: "-1" }, img);
  // An attention check's instruction is written on the picture itself.
  if (trial.instruction) box.append(el("p", { class: "stimulus-note", id: "stimulus-note", text: trial.instruction }));
  const [w, h] = trial.size;
  box.style.width = `min(${w}px, 100%, calc((100vh - 15rem) * ${w / h}))`;
  box.style.width = `min(${w}px, 100%, calc((100dvh - 15rem) * ${w / h}))`;
  return box;
}
function painted() {
  return new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(() => ok(performance.now()))));
}

// Per part: its test trials in order (practice is marked, not counted).
function partProgress(trials, trial) {
  if (trial.practice) {
    return el("div", { class: "progress", id: "progress" },
      el("span", { class: "practice", text: `Practice · ${PART_NAMES[trial.part]}` }),
      el("span", { class: "hint", text: " This one is not counted." }));
  }
  const mine = trials.filter((t) => t.part === trial.part && !t.practice);
  const at = mine.findIndex((t) => t.key === trial.key) + 1;
  return el("div", { class: "progress", id: "progress", "data-at": String(at), "data-of": String(mine.length) },
    el("span", { text: `${PART_NAMES[trial.part]} · ${at} of ${mine.length}` }),
    el("progress", { max: String(mine.length), value: String(at - 1), "aria-label": `${PART_NAMES[trial.part]} progress` }));
}

// ---- gauge figure ----------------------------------------------------------------
const NEEDLE = 24; // image px; the disk's radius is 3/4 of the needle's length (thesis 2.6.2)
const DEG = Math.PI / 180;
function fromSlantTilt(s, t) { return [Math.sin(s) * Math.cos(t), Math.sin(s) * Math.sin(t), Math.cos(s)]; }
function slantTilt(n) { return [Math.acos(Math.max(-1, Math.min(1, n[2]))), Math.atan2(n[1], n[0])]; }
function unit(n) { const l = Math.hypot(...n); return n.map((v) => v / l); }
const GAUGE_COLOURS = {
  set: { fill: "rgba(40, 200, 90, 0.55)", line: "rgb(10, 90, 30)", needle: "rgb(200, 30, 30)" },
  truth: { fill: "rgba(255, 170, 20, 0.45)", line: "rgb(150, 80, 0)", needle: "rgb(40, 60, 200)" },
};
// Orthographic projection of the disk (an ellipse) and the needle, view space +y up.
function drawGauge(ctx, cx, cy, n, needle, colours = GAUGE_COLOURS.set) {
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
function gaugeCanvas(trial) {
  const [w, h] = trial.size;
  return el("canvas", { width: w, height: h });
}
// Draws gauges (`[normal, colours]`) on a trial's canvas, with the enlarged copy of the
// first in the corner.
function drawGauges(canvas, trial, gauges, ring) {
  const ctx = canvas.getContext("2d");
  const cx = trial.gauge[0] + 0.5, cy = trial.gauge[1] + 0.5;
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
  for (const [n, colours] of gauges) drawGauge(ctx, 54, 54, n, 3 * NEEDLE / 2, colours);
  for (const [n, colours] of gauges) drawGauge(ctx, cx, cy, n, NEEDLE, colours);
}

// Each trial resolves with the participant's response and the time its stimulus was
// first painted; its controls only work from that moment on.
function shapeTrial(trial, img, head) {
  return new Promise((resolve) => {
    let shownAt = null;
    const [w, h] = trial.size;
    const box = stageOf(trial, img);
    const canvas = gaugeCanvas(trial);
    canvas.id = "gauge";
    canvas.tabIndex = 0;
    canvas.setAttribute("role", "slider");
    canvas.setAttribute("aria-label", "Gauge: drag it, or turn it with the arrow keys; Enter confirms");
    const cx = trial.gauge[0] + 0.5, cy = trial.gauge[1] + 0.5;
    // Dragging points the needle: the pointer's offset from the gauge, on a sphere of
    // radius 3 needle lengths; the needle never points away from the viewer.
    const R = 3 * NEEDLE;
    // Touch drags start only on the gauge's handle (the ring of radius R), which alone
    // does not scroll: a swipe anywhere else on the picture scrolls the page.
    const handle = el("div", { class: "gauge-handle", id: "gauge-handle", "aria-hidden": "true" });
    Object.assign(handle.style, {
      left: `${((cx - R) / w) * 100}%`, top: `${((cy - R) / h) * 100}%`,
      width: `${((2 * R) / w) * 100}%`, height: `${((2 * R) / h) * 100}%`,
    });
    box.append(canvas, handle);
    // Slant and tilt are the state (the normal follows from them), so the arrow keys keep
    // the tilt even while the needle points at the viewer. The start is the server's
    // seeded orientation for this participant and trial.
    const [s0, t0] = trial.gauge_start_deg || [40, 0];
    let slant = s0 * DEG, tilt = t0 * DEG;
    let n = unit(fromSlantTilt(slant, tilt));
    const draw = () => {
      drawGauges(canvas, trial, [[n, GAUGE_COLOURS.set]], R);
      canvas.dataset.normal = JSON.stringify(n);
    };
    const aim = (e) => {
      const b = canvas.getBoundingClientRect();
      const dx = (e.clientX - b.left) * (w / b.width) - cx;
      const dy = (e.clientY - b.top) * (h / b.height) - cy;
      const d = Math.hypot(dx, dy);
      const k = d > R ? R / d : 1;
      const x = (dx * k) / R, y = (-dy * k) / R;
      n = unit([x, y, Math.sqrt(Math.max(0, 1 - x * x - y * y))]);
      [slant, tilt] = slantTilt(n);
      if (Math.hypot(n[0], n[1]) < 1e-9) tilt = 0;
      moved = true;
      draw();
      ready();
    };
    const confirm = el("button", { id: "confirm", class: "primary", text: "Confirm", disabled: true });
    // Confirm works once the gauge has been turned: an answer is never just the start.
    let moved = false;
    const ready = () => { confirm.disabled = shownAt === null || !moved; };
    let dragging = null;
    box.addEventListener("pointerdown", (e) => {
      if (shownAt === null || answered) return;
      if (e.pointerType !== "mouse" && e.target !== handle) return;
      dragging = e.pointerId;
      e.target.setPointerCapture(e.pointerId);
      e.preventDefault();
      canvas.focus({ preventScroll: true });
      aim(e);
    });
    box.addEventListener("pointermove", (e) => { if (dragging === e.pointerId) aim(e); });
    const stop = (e) => { if (dragging === e.pointerId) dragging = null; };
    box.addEventListener("pointerup", stop);
    box.addEventListener("pointercancel", stop);
    let answered = false;
    const answer = () => {
      if (shownAt === null || confirm.disabled || answered) return;
      answered = true;
      disable(app);
      resolve({ response: { normal: n }, shownAt });
    };
    confirm.addEventListener("click", answer);
    canvas.addEventListener("keydown", (e) => {
      const step = Math.PI / 60;
      // A key held down from the previous screen, or pressed before this picture was
      // painted, is not an answer to it.
      if (shownAt === null || answered || e.timeStamp < shownAt) return;
      if (e.key === "Enter") { e.preventDefault(); if (!e.repeat) answer(); return; }
      if (e.key === "ArrowLeft") tilt += 2 * step;
      else if (e.key === "ArrowRight") tilt -= 2 * step;
      else if (e.key === "ArrowUp") slant = Math.min(Math.PI / 2, slant + step);
      else if (e.key === "ArrowDown") slant = Math.max(0, slant - step);
      else return;
      e.preventDefault();
      n = unit(fromSlantTilt(slant, tilt));
      moved = true;
      draw();
      ready();
    });
    draw();
    screen("trial", head, box,
      el("p", { class: "instruction", text: "Turn the gauge until its disk lies flat on the surface, then confirm." }),
      el("div", { class: "controls" }, confirm));
    showing(trial);
    canvas.focus({ preventScroll: true });
    painted().then((t) => { shownAt = t; watchStart(); app.dataset.painted = trial.key; ready(); });
  });
}

function depthTrial(trial, img, head) {
  return new Promise((resolve) => {
    let shownAt = null;
    // The buttons name their label, so the question never depends on reading the
    // stimulus's layout as "left" and "right".
    const [left, right] = trial.labels || ["left", "right"];
    const answer = (choice) => {
      if (shownAt === null) return;
      // The first answer only.
      const t = shownAt;
      shownAt = null;
      disable(app);
      resolve({ response: { choice }, shownAt: t });
    };
    const buttons = [
      el("button", { id: "left", class: "choice-button", disabled: true, on: { click: () => answer("left") } },
        el("kbd", { text: "1" }), ` “${left}” (left) is closer`),
      el("button", { id: "right", class: "choice-button", disabled: true, on: { click: () => answer("right") } },
        el("kbd", { text: "2" }), ` “${right}” (right) is closer`),
    ];
    screen("trial", head, stageOf(trial, img),
      el("p", { class: "instruction", text: "Which label is closer to the object's surface?" }),
      el("div", { class: "controls" }, ...buttons));
    showing(trial);
    keys((e) => {
      if (shownAt === null || e.repeat || e.timeStamp < shownAt) return;
      if (e.key === "1" || e.key === "ArrowLeft") { e.preventDefault(); answer("left"); }
      else if (e.key === "2" || e.key === "ArrowRight") { e.preventDefault(); answer("right"); }
    });
    painted().then((t) => {
      shownAt = t;
      watchStart();
      app.dataset.painted = trial.key;
      for (const b of buttons) b.disabled = false;
      // The focus on the picture, not on a choice: a stray Enter or Space chooses nothing.
      document.getElementById("stage").focus({ preventScroll: true });
    });
  });
}

function textTrial(trial, img, head) {
  return new Promise((resolve) => {
    let shownAt = null;
    const input = el("input", { id: "typed", type: "text", autocomplete: "off", autocapitalize: "none",
      spellcheck: "false", maxlength: "256", "aria-describedby": "typed-hint" });
    const hint = el("p", { class: "hint", id: "typed-hint", text: "Type what you read, or choose “I can't read it”." });
    const confirm = el("button", { id: "confirm", class: "primary", text: "Confirm", disabled: true });
    const cannot = el("button", { id: "unreadable", text: "I can't read it", disabled: true });
    const answer = (response) => {
      if (shownAt === null) return;
      const t = shownAt;
      shownAt = null;
      disable(app);
      resolve({ response, shownAt: t });
    };
    const typed = () => input.value.trim().length > 0;
    const submit = () => {
      if (!typed()) { hint.textContent = "Please type the label, or choose “I can't read it”."; hint.classList.add("error"); input.focus(); return; }
      answer({ text: input.value });
    };
    input.addEventListener("input", () => { confirm.disabled = shownAt === null || !typed(); });
    input.addEventListener("keydown", (e) => {
      if (e.key !== "Enter") return;
      e.preventDefault();
      if (shownAt !== null && !e.repeat && e.timeStamp >= shownAt) submit();
    });
    confirm.addEventListener("click", submit);
    cannot.addEventListener("click", () => answer({ unreadable: true }));
    screen("trial", head, stageOf(trial, img),
      el("p", { class: "field" }, el("label", { for: "typed", text: "The label reads:" }), input, hint),
      el("div", { class: "controls" }, confirm, cannot));
    showing(trial);
    painted().then((t) => {
      shownAt = t;
      watchStart();
      app.dataset.painted = trial.key;
      cannot.disabled = false;
      confirm.disabled = !typed();
      input.focus({ preventScroll: true });
    });
  });
}

// ---- instructions and practice feedback ---------------------------------------------
const PART_NAMES = { shape: "Shape", depth: "Depth", text: "Text" };
const INSTRUCTIONS = {
  shape: ["A small gauge (a disk with a needle) sits on the object's surface. Turn it until the disk lies flat on the " +
    "surface and the needle sticks straight out of it, like a pin pushed into the surface. Drag on the gauge (with " +
    "the mouse, or with your finger inside the dashed ring), or use the arrow keys; the enlarged gauge in the " +
    "corner shows the same orientation. Press Confirm (or Enter) when it fits."],
  depth: ["Two labels are placed in or near the object. Decide which of the two is closer to the object's surface, " +
    "with its button (or the keys 1 and 2)."],
  text: ["A word is written on the object. Type it and press Confirm (or Enter). If you cannot read it, choose " +
    "“I can't read it”."],
};
// As the server compares typed text (scoring::normalise_text): outer whitespace gone,
// inner runs one space, lower case.
function normalised(t) { return (t || "").split(/\s+/).filter(Boolean).join(" ").toLowerCase(); }
function feedbackCaption(trial) {
  const f = trial.feedback || {};
  if (trial.part === "depth" && f.closer) {
    const [left, right] = trial.labels || ["left", "right"];
    return `“${f.closer === "left" ? left : right}” (${f.closer}) is the label closer to the surface.`;
  }
  if (trial.part === "text" && f.text) return `This label reads “${f.text}”.`;
  return "";
}
// The example a part's instructions show: its practice stimulus. For the shape part,
// with a correctly set gauge: the part's last practice gauge when it has more than one
// (the first practice gauge is then still a question the participant has not seen
// answered). Depth and text show the picture without its answer, which comes after
// the practice trial.
function example(part, trials) {
  const practice = trials.filter((t) => t.part === part && t.practice);
  if (practice.length === 0) return null;
  const shown = part === "shape" ? practice[practice.length - 1] : practice[0];
  const caption = part === "shape"
    ? (practice.length > 1 ? "Example: a gauge set correctly (orange disk, blue needle), at a point of the first practice picture."
      : "Example: a gauge set correctly (orange disk, blue needle).")
    : "The practice question is about this picture; its answer is shown after it.";
  return { trial: shown, caption, answered: part === "shape" };
}
function illustrated(trial, img, answered) {
  const box = stageOf(trial, img);
  box.removeAttribute("id");
  if (answered && trial.feedback && trial.feedback.normal) {
    const canvas = gaugeCanvas(trial);
    drawGauges(canvas, trial, [[trial.feedback.normal, GAUGE_COLOURS.truth]]);
    box.append(canvas);
  }
  return box;
}
// A part's instructions, illustrated with its own practice stimulus.
async function instructions(part, trials, study) {
  const [text] = INSTRUCTIONS[part];
  const count = trials.filter((t) => t.part === part && !t.practice).length;
  const practice = trials.filter((t) => t.part === part && t.practice).length;
  const shown = example(part, trials);
  const title = () => el("h1", { text: PART_NAMES[part] });
  loading("Loading the instructions…", title());
  const img = shown ? await stimulusImage(shown.trial, () => {}) : null;
  const begin = el("button", { id: "begin", class: "primary", text: practice ? "Begin the practice" : "Begin" });
  await new Promise((done) => {
    begin.addEventListener("click", () => { askFullscreen(study); done(); });
    screen("instructions", title(),
      el("p", { id: "instructions", text }),
      img ? el("figure", { class: "example" },
        el("figcaption", { text: shown.caption }), illustrated(shown.trial, img, shown.answered)) : null,
      el("p", { class: "hint", text: practice
        ? `First ${practice === 1 ? "one practice question, with its answer" : `${practice} practice questions, each with its answer`} shown after it; then ${count} questions.`
        : `${count} questions.` }),
      el("div", { class: "controls" }, begin));
    app.dataset.part = part;
    begin.focus({ preventScroll: true });
  });
}
function practiceFeedback(trial, img, response, last) {
  return new Promise((done) => {
    const f = trial.feedback || {};
    const box = stageOf(trial, img);
    let verdict = "";
    if (trial.part === "shape" && f.normal && response.normal) {
      const canvas = gaugeCanvas(trial);
      drawGauges(canvas, trial, [[response.normal, GAUGE_COLOURS.set], [f.normal, GAUGE_COLOURS.truth]]);
      box.append(canvas);
      const dot = f.normal.reduce((s, v, i) => s + v * response.normal[i], 0);
      const off = Math.round(Math.acos(Math.max(-1, Math.min(1, dot))) / DEG);
      verdict = `Your setting is green; the surface's true orientation is orange with a blue needle. They are ${off}° apart.`;
    } else if (trial.part === "depth") {
      verdict = `${response.choice === f.closer ? "Correct." : "Not quite."} ${feedbackCaption(trial)}`;
    } else if (trial.part === "text") {
      verdict = response.unreadable ? `You could not read it. ${feedbackCaption(trial)}`
        : `${normalised(response.text) === normalised(f.text) ? "Correct." : `You typed “${response.text}”.`} ${feedbackCaption(trial)}`;
    }
    const next = el("button", { id: "continue", class: "primary", text: last ? "Start the questions" : "Next practice question" });
    next.addEventListener("click", done);
    screen("feedback", el("div", { class: "progress" }, el("span", { class: "practice", text: `Practice · ${PART_NAMES[trial.part]}` })),
      el("h2", { text: "How you did" }), el("p", { id: "feedback", text: verdict }), box,
      last ? el("p", { class: "hint", text: "The questions that follow are counted, and give no feedback." }) : null,
      el("div", { class: "controls" }, next));
    app.dataset.part = trial.part;
    next.focus({ preventScroll: true });
  });
}

// ---- the end -------------------------------------------------------------------------
function doneScreen(done) {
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

// ---- the session -------------------------------------------------------------------
// Someone without a participant yet (a fresh link): the welcome and consent. They
// exist from "I agree" on.
async function welcome() {
  const study = await retrying(async () => {
    const r = await request(`/api/s/${slug}`);
    if (r.ok) return { value: await r.json() };
    if (r.status < 500) return { value: { error: r.status } };
    return { down: true };
  });
  if (study.error) {
    message("This study is not open", "This study is not taking participants at the moment. Thank you for your interest.");
    return false;
  }
  if (!screenBigEnough(study.min_screen)) { tooSmall(study.min_screen); return false; }
  const agreed = await consentScreen(study, async () => {
    const device = deviceRecord(null);
    const r = await post(`/api/s/${slug}/join`, { ...linkIds(), join_key: joinKey(), device });
    if (r.ok) {
      token = (await r.json()).token;
      app.dataset.token = token;
      rememberDevice(device);
      return null;
    }
    if (r.status === 404) return "This study is not taking participants at the moment.";
    if (r.status === 410) return "You have already taken part in this study; it can be taken only once.";
    return `${sentence(await errorOf(r)) || "You could not be signed up."} If this keeps happening, please contact the researcher.`;
  });
  if (!agreed) { declined(); return false; }
  return true;
}

async function run() {
  if (!token && !(await welcome())) return;
  loading("Loading…");
  const progress = await retrying(async () => {
    const r = await request(api(""));
    if (r.ok) return { value: await r.json() };
    if (r.status < 500) return { value: { error: r.status } };
    return { down: true };
  });
  if (progress.error) {
    message("This participation has ended", progress.error === 410 ? "Thank you for taking part." :
      "This study link is no longer valid. Please open the study again from the link you were given.");
    return;
  }
  flush();
  if (progress.done) { doneScreen(progress.done); return; }
  if (progress.state !== "started") { message("Thank you", "This participation has ended. Thank you."); return; }
  if (!progress.consented) {
    const agreed = await consentScreen(progress.study, async () => {
      const r = await post(api("/consent"));
      return r.ok ? null : "Your consent could not be saved; please try again.";
    });
    if (!agreed) { declined(); return; }
  }
  if (!progress.registered) await registrationScreen();
  const answered = new Set([...progress.answered, ...outbox().map((x) => x.trial_key)]);
  const trials = progress.trials;
  for (let i = 0; i < trials.length; i++) {
    const trial = trials[i];
    if (answered.has(trial.key)) continue;
    const firstOfPart = i === 0 || trials[i - 1].part !== trial.part;
    if (firstOfPart) await instructions(trial.part, trials, progress.study);
    forgetPictures();
    // The previous trial is gone before the next one loads: nobody answers a stale picture.
    const head = partProgress(trials, trial);
    loading("Loading the next picture…", head);
    const say = (text) => { const l = document.getElementById("loading"); if (l && text) l.lastChild.textContent = ` ${text}`; };
    const img = await stimulusImage(trial, say);
    const run = { shape: shapeTrial, depth: depthTrial, text: textTrial }[trial.part];
    const { response, shownAt } = await run(trial, img, head);
    const answeredAt = performance.now();
    const signals = watchStop();
    const now = deviceRecord(document.getElementById("stage"));
    if (now.stimulus_css_px) { signals.stimulus_css_px = now.stimulus_css_px; signals.stimulus_device_px = now.stimulus_device_px; }
    const changed = deviceChange(now);
    const item = {
      idempotency_key: crypto.randomUUID ? crypto.randomUUID() : `${Date.now()}-${Math.random()}`.padEnd(16, "0"),
      trial_key: trial.key,
      // At least 1 ms: the server refuses 0 (times are averaged on the log scale).
      time_ms: Math.max(1, answeredAt - shownAt),
      response: { ...response, shown_at: shownAt, answered_at: answeredAt },
      signals,
    };
    if (changed) item.device = changed;
    saveOutbox([...outbox(), item]);
    flush();
    if (trial.practice) {
      const next = trials[i + 1];
      await practiceFeedback(trial, img, response, !(next && next.practice && next.part === trial.part));
    }
  }
  loading("Saving your answers…");
  await flush();
  const r = await post(api("/finish"));
  if (r.ok) { doneScreen(await r.json()); return; }
  // 409: a trial is missing (an answer was refused): start over from the server's view,
  // which shows the missing trials again.
  if (r.status === 409) { setTimeout(run, 1000); return; }
  message("Something went wrong", "Your answers could not be completed. Please contact the researcher, and quote the study's link.");
}
run();
