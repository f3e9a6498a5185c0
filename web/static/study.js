// The participant's side of a Diaphane study: consent, registration, then the trials
// the server planned (shape with a gauge figure, depth, text), each posted through an
// outbox in localStorage that is retried with backoff until the server acknowledges.
// The browser only reports what the participant did; the server scores it.

const app = document.getElementById("app");
const token = app.dataset.token;
const api = (path) => `/api/p/${token}${path}`;
const OUTBOX = `diaphane-outbox-${token}`;

// ---- retrying: one rule for every request that must get through ---------------------
const sleep = (ms) => new Promise((ok) => setTimeout(ok, ms));
// Calls `attempt` until it settles the matter: it returns `{ value }` to finish, or
// `{ retry: message, after: ms }` to try again. Waits double from `first` up to `max`
// (never less than `after`, a server's Retry-After); a network error counts as a retry;
// `say` hears each wait.
async function retrying(attempt, { first = 500, max = 30000, say = () => {} } = {}) {
  for (let wait = first; ; wait = Math.min(wait * 2, max)) {
    let outcome;
    try { outcome = await attempt(); } catch { outcome = { retry: "Connection lost; retrying…" }; }
    if (!("retry" in outcome)) return outcome.value;
    const pause = Math.max(wait, outcome.after || 0);
    say(outcome.retry, pause);
    await sleep(pause);
  }
}

// ---- outbox: every answer is kept until the server has it ------------------------
function outbox() {
  try { return JSON.parse(localStorage.getItem(OUTBOX) || "[]"); } catch { return []; }
}
function saveOutbox(items) { localStorage.setItem(OUTBOX, JSON.stringify(items)); }
let flushing = null;
function status(text) {
  const s = document.getElementById("status");
  if (s) s.textContent = text;
}
// Sends the outbox's answers in order; an answer leaves it on a 2xx, or on a 4xx that no
// retry can fix (logged in the console), never otherwise.
async function flush() {
  if (flushing) return flushing;
  flushing = (async () => {
    for (let items = outbox(); items.length > 0; items = outbox()) {
      const item = items[0];
      await retrying(async () => {
        const r = await fetch(api("/trials"), {
          method: "POST",
          headers: { "Content-Type": "application/json" },
          body: JSON.stringify(item),
        });
        if (r.ok || (r.status >= 400 && r.status < 500 && r.status !== 408 && r.status !== 429)) {
          if (!r.ok) console.error("trial refused", r.status, await r.text());
          return { value: r };
        }
        return { retry: "Saving your answers…" };
      }, { say: (text, ms) => status(`${text} (retrying in ${Math.round(ms / 1000)} s)`) });
      saveOutbox(outbox().filter((x) => x.idempotency_key !== item.idempotency_key));
    }
    status("");
  })().finally(() => { flushing = null; });
  return flushing;
}
window.addEventListener("online", () => flush());

// A post whose answer is not a server error (retried until it is not).
function post(path, body) {
  return retrying(async () => {
    const r = await fetch(api(path), {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
    return r.status < 500 ? { value: r } : { retry: "Saving…" };
  });
}

// ---- screens -----------------------------------------------------------------------
function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "on") for (const [ev, f] of Object.entries(v)) e.addEventListener(ev, f);
    else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}
function screen(...children) {
  app.replaceChildren(...children, el("p", { id: "status", class: "status" }));
  delete app.dataset.trial;
}
// Marks the screen as showing `trial` (for people reading the page's source, and tests).
function showing(trial) {
  app.dataset.trial = trial.key;
  app.dataset.part = trial.part;
}

function consentScreen(study) {
  return new Promise((done) => {
    screen(
      el("h1", { text: study.title }),
      el("p", { id: "consent-text", text: study.consent }),
      el("div", { class: "controls" },
        el("button", { id: "consent", class: "primary", text: "I agree to take part", on: { click: async () => {
          await post("/consent");
          done();
        } } })),
    );
  });
}

function registrationScreen() {
  return new Promise((done) => {
    const age = el("input", { id: "age", type: "number", min: "16", max: "120", required: "" });
    const genders = [["female", "Female"], ["male", "Male"], ["other", "Other"], ["prefer-not-to-say", "Prefer not to say"]];
    const error = el("p", { class: "status" });
    screen(
      el("h1", { text: "About you" }),
      el("p", {}, el("label", { for: "age", text: "Age " }), age),
      el("fieldset", {}, el("legend", { text: "Gender" }),
        ...genders.map(([v, t]) => el("label", {}, el("input", { type: "radio", name: "gender", value: v }), ` ${t}`))),
      error,
      el("div", { class: "controls" }, el("button", { id: "register", class: "primary", text: "Continue", on: { click: async () => {
        const g = document.querySelector("input[name=gender]:checked");
        const a = Number(age.value);
        if (!g || !Number.isInteger(a)) { error.textContent = "Please give your age and gender."; return; }
        const r = await post("/register", { age: a, gender: g.value });
        if (r.ok) done(); else error.textContent = (await r.json()).error;
      } } })),
    );
  });
}

const INSTRUCTIONS = {
  shape: ["Shape", "A small gauge — a disk with a needle — sits on the object's surface. Turn it by dragging (or with the arrow keys) until the disk lies flat on the surface and the needle sticks straight out of it. The enlarged gauge in the corner shows the same orientation. Press Confirm when it fits. First, one practice scene."],
  depth: ["Depth", "Two labels are placed in or near the object. Decide which of the two is closer to the object's surface. First, one practice scene."],
  text: ["Text", "Type the label you see in the picture, then press Confirm. First, one practice scene."],
};
function instructions(part) {
  return new Promise((done) => {
    const [title, text] = INSTRUCTIONS[part];
    screen(el("h1", { text: title }), el("p", { id: "instructions", text }),
      el("div", { class: "controls" }, el("button", { id: "begin", class: "primary", text: "Begin", on: { click: done } })));
  });
}

// The stimulus, fetched until the server has it (a render may be queued: 503 with
// Retry-After) and decoded, then shown; no trial starts on a broken image (one that does
// not decode is fetched again).
async function stage(trial) {
  const img = await retrying(async () => {
    const r = await fetch(trial.stimulus);
    if (!r.ok) {
      const after = Number(r.headers.get("Retry-After"));
      return {
        retry: r.status === 503 ? "Preparing the picture…" : `The picture could not be loaded (${r.status}); retrying…`,
        after: after > 0 ? after * 1000 : 0,
      };
    }
    const img = el("img", { src: URL.createObjectURL(await r.blob()), width: trial.size[0], height: trial.size[1], alt: "stimulus" });
    try { await img.decode(); } catch { return { retry: "The picture was damaged; loading it again…" }; }
    return { value: img };
  }, { first: 1000, say: (text) => status(text) });
  status("");
  return { box: el("div", { class: "stage" }, img), img };
}
function painted() {
  return new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(() => ok(performance.now()))));
}
function header(trial, index, total) {
  return el("p", { class: "progress" },
    trial.practice ? el("span", { class: "practice", text: "Practice " }) : "",
    `${index + 1} / ${total}`);
}

// ---- gauge figure ----------------------------------------------------------------
const NEEDLE = 24; // px; the disk's radius is 3/4 of the needle's length (thesis 2.6.2)
function fromSlantTilt(s, t) { return [Math.sin(s) * Math.cos(t), Math.sin(s) * Math.sin(t), Math.cos(s)]; }
function slantTilt(n) { return [Math.acos(Math.max(-1, Math.min(1, n[2]))), Math.atan2(n[1], n[0])]; }
function unit(n) { const l = Math.hypot(...n); return n.map((v) => v / l); }
// Orthographic projection of the disk (an ellipse) and the needle, view space +y up.
function drawGauge(ctx, cx, cy, n, needle) {
  const r = 0.75 * needle;
  const len = Math.hypot(n[0], n[1]);
  const angle = len > 1e-9 ? Math.atan2(-n[1], n[0]) : 0;
  ctx.save();
  ctx.beginPath();
  ctx.ellipse(cx, cy, Math.max(r * Math.abs(n[2]), 0.5), r, angle, 0, 2 * Math.PI);
  ctx.fillStyle = "rgba(40, 200, 90, 0.55)";
  ctx.strokeStyle = "rgb(10, 90, 30)";
  ctx.lineWidth = 1.5;
  ctx.fill();
  ctx.stroke();
  ctx.beginPath();
  ctx.moveTo(cx, cy);
  ctx.lineTo(cx + needle * n[0], cy - needle * n[1]);
  ctx.strokeStyle = "rgb(200, 30, 30)";
  ctx.lineWidth = 3;
  ctx.stroke();
  ctx.restore();
}
// Each trial resolves with the participant's response and the time its stimulus was
// first painted; its controls only work from that moment on.
async function shapeTrial(trial, index, total) {
  const { box } = await stage(trial);
  return new Promise((resolve) => {
    let shownAt = null;
    const done = (response) => { if (shownAt !== null) resolve({ response, shownAt }); };
    const [w, h] = trial.size;
    const canvas = el("canvas", { id: "gauge", width: w, height: h, tabindex: "0" });
    box.append(canvas);
    const ctx = canvas.getContext("2d");
    const cx = trial.gauge[0] + 0.5, cy = trial.gauge[1] + 0.5;
    // Slant and tilt are the state (the normal follows from them), so the arrow keys keep
    // the tilt even while the needle points at the viewer.
    let slant = 0, tilt = 0;
    let n = [0, 0, 1];
    const draw = () => {
      ctx.clearRect(0, 0, w, h);
      ctx.fillStyle = "rgba(255, 255, 255, 0.85)";
      ctx.beginPath(); ctx.arc(54, 54, 50, 0, 2 * Math.PI); ctx.fill();
      drawGauge(ctx, 54, 54, n, 3 * NEEDLE / 2);
      drawGauge(ctx, cx, cy, n, NEEDLE);
      canvas.dataset.normal = JSON.stringify(n);
    };
    // Dragging points the needle: the pointer's offset from the gauge, on a sphere of
    // radius 3 needle lengths; the needle never points away from the viewer.
    const R = 3 * NEEDLE;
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
      draw();
    };
    let dragging = false;
    canvas.addEventListener("pointerdown", (e) => { dragging = true; canvas.setPointerCapture(e.pointerId); aim(e); });
    canvas.addEventListener("pointermove", (e) => { if (dragging) aim(e); });
    canvas.addEventListener("pointerup", () => { dragging = false; });
    canvas.addEventListener("pointercancel", () => { dragging = false; });
    canvas.addEventListener("keydown", (e) => {
      const step = Math.PI / 60;
      if (e.key === "ArrowLeft") tilt += 2 * step;
      else if (e.key === "ArrowRight") tilt -= 2 * step;
      else if (e.key === "ArrowUp") slant = Math.min(Math.PI / 2, slant + step);
      else if (e.key === "ArrowDown") slant = Math.max(0, slant - step);
      else return;
      e.preventDefault();
      n = unit(fromSlantTilt(slant, tilt));
      draw();
    });
    draw();
    screen(header(trial, index, total), box,
      el("div", { class: "controls" }, el("button", { id: "confirm", class: "primary", text: "Confirm", on: { click: () => done({ normal: n }) } })));
    showing(trial);
    canvas.focus();
    painted().then((t) => { shownAt = t; });
  });
}

async function depthTrial(trial, index, total) {
  const { box } = await stage(trial);
  return new Promise((resolve) => {
    let shownAt = null;
    const done = (response) => { if (shownAt !== null) resolve({ response, shownAt }); };
    // The buttons name their label, so the question never depends on reading the
    // stimulus's layout as "left" and "right".
    const [left, right] = trial.labels || ["left", "right"];
    screen(header(trial, index, total), box, el("p", { text: "Which label is closer to the surface?" }),
      el("div", { class: "controls" },
        el("button", { id: "left", text: `“${left}” (left) is closer`, on: { click: () => done({ choice: "left" }) } }),
        el("button", { id: "right", text: `“${right}” (right) is closer`, on: { click: () => done({ choice: "right" }) } })));
    showing(trial);
    painted().then((t) => { shownAt = t; });
  });
}

async function textTrial(trial, index, total) {
  const { box } = await stage(trial);
  return new Promise((resolve) => {
    let shownAt = null;
    const done = (response) => { if (shownAt !== null) resolve({ response, shownAt }); };
    const input = el("input", { id: "typed", type: "text", autocomplete: "off", maxlength: "256" });
    const submit = () => done({ text: input.value });
    input.addEventListener("keydown", (e) => { if (e.key === "Enter") submit(); });
    screen(header(trial, index, total), box, el("p", {}, el("label", { for: "typed", text: "The label reads: " }), input),
      el("div", { class: "controls" }, el("button", { id: "confirm", class: "primary", text: "Confirm", on: { click: submit } })));
    showing(trial);
    input.focus();
    painted().then((t) => { shownAt = t; });
  });
}

function doneScreen(done) {
  if (done.redirect_url) { location.href = done.redirect_url; return; }
  screen(el("h1", { text: "Thank you!" }), el("p", { text: "You have finished the study. Your completion code:" }),
    el("p", {}, el("strong", { id: "completion-code", text: done.completion_code })));
}

// ---- the session -------------------------------------------------------------------
async function run() {
  const progress = await retrying(async () => {
    const r = await fetch(api(""));
    if (r.ok) return { value: await r.json() };
    if (r.status < 500) return { value: { error: (await r.json()).error } };
    return { retry: "Connecting…" };
  });
  if (progress.error) { screen(el("p", { text: progress.error })); return; }
  flush();
  if (progress.done) { doneScreen(progress.done); return; }
  if (progress.state !== "started") {
    screen(el("p", { text: "This participation has ended. Thank you." }));
    return;
  }
  if (!progress.consented) await consentScreen(progress.study);
  if (!progress.registered) await registrationScreen();
  const answered = new Set([...progress.answered, ...outbox().map((x) => x.trial_key)]);
  const trials = progress.trials;
  for (let i = 0; i < trials.length; i++) {
    const trial = trials[i];
    if (answered.has(trial.key)) continue;
    if (trial.practice && (i === 0 || trials[i - 1].part !== trial.part)) await instructions(trial.part);
    const run = { shape: shapeTrial, depth: depthTrial, text: textTrial }[trial.part];
    const { response, shownAt } = await run(trial, i, trials.length);
    const answeredAt = performance.now();
    const item = {
      idempotency_key: crypto.randomUUID ? crypto.randomUUID() : `${Date.now()}-${Math.random()}`.padEnd(16, "0"),
      trial_key: trial.key,
      // At least 1 ms: the server refuses 0 (times are averaged on the log scale).
      time_ms: Math.max(1, answeredAt - shownAt),
      response: { ...response, shown_at: shownAt, answered_at: answeredAt },
    };
    saveOutbox([...outbox(), item]);
    flush();
  }
  screen(el("p", { text: "Saving your answers…" }));
  await flush();
  const r = await post("/finish");
  if (r.ok) { doneScreen(await r.json()); return; }
  // 409: a trial is missing (an answer was refused): start over from the server's view,
  // which shows the missing trials again.
  if (r.status === 409) { setTimeout(run, 1000); return; }
  screen(el("p", { text: (await r.json()).error }));
}
run();
