// The studio: one scene spec, edited by the controls, by dragging on the view, or as
// JSON, and drawn by the server (POST /admin/studio/frame) on the stimuli's own path.
// While the pointer drags or a slider moves, frames come at the interactive ratio; on
// release, the full-size still. The latest state wins: at most one frame is in flight,
// and a newer state replaces one still waiting. An invalid spec asks for no frame, and
// the last good frame stays up. A tab nobody touches asks for nothing.

import {
  CUES, FRAGMENT_LIMIT, KEY_LIGHT, MAX_LIGHTS, SHADING_PARAMS, THREE_POINT,
  defaultLightsOf, expressionOf, hexOf, rgbOf, structureOf,
} from "./studio-spec.js";
import { meshTable } from "./studio-meshes.js";
import { call, postJson } from "./studio-net.js";
import { statsRows } from "./studio-stats.js";
// The tests import the vocabulary from here too.
export { CUES, FRAGMENT_LIMIT, KEY_LIGHT, MAX_LIGHTS, THREE_POINT, defaultLightsOf, expressionOf, structureOf };

const root = typeof document !== "undefined" ? document.getElementById("studio") : null;
const $ = (id) => document.getElementById(id);

// ---- the state -------------------------------------------------------------------
const models = root ? root.dataset.models.split("|").filter(Boolean) : [];
let spec = {
  model: models.includes("models/bunny.obj") ? "models/bunny.obj" : models[0],
  size: [512, 512],
  camera: { projection: "orthographic", yaw_deg: 0, pitch_deg: 0, roll_deg: 0, zoom: 1 },
  background: [1, 1, 1],
  material: { opacity: 0.5 },
  opacity: "probsum(curvature(sP=0.25), fog(dP=5))",
};
// The structured editor's cues (what the expression is, where it is one of its forms).
let structure = structureOf(spec.opacity);

function fromFragment() {
  const h = location.hash.slice(1);
  if (h.startsWith("spec=")) {
    try { spec = JSON.parse(decodeURIComponent(h.slice(5))); } catch { /* keep the default */ }
  }
}

// ---- frames ----------------------------------------------------------------------
let inFlight = false;
let pending = null; // { still }
let lastGood = null;
let shownUrl = null;

function request(still) {
  // A still asked for stays asked for until it is sent (a boolean: the server
  // refuses anything else).
  pending = { still: Boolean(still || (pending && pending.still)) };
  if (!inFlight) send();
}

// The server takes at most 30 frames a second from a session (beyond: 429); the page
// paces itself to that rather than meeting the 429 and backing off.
const MIN_FRAME_MS = 34;
let lastSentAt = -Infinity;

async function send() {
  if (!pending) return;
  inFlight = true;
  const wait = lastSentAt + MIN_FRAME_MS - performance.now();
  if (wait > 0) await new Promise((d) => setTimeout(d, wait));
  // The newest state, as it is after the wait.
  const { still } = pending;
  pending = null;
  lastSentAt = performance.now();
  const ratio = still ? 1 : Number($("ratio").value);
  const sent = structuredClone(spec);
  const seq = stateSeq;
  const asked = structuredClone(spec);
  asked.size = asked.size.map((s) => Math.max(16, Math.round(s * ratio)));
  const t0 = performance.now();
  $("frame-state").textContent = still ? "Drawing the still…" : "Drawing…";
  try {
    const r = await postJson("/admin/studio/frame", { spec: asked, still });
    root.dataset.lastStatus = String(r.status);
    if (r.ok) {
      const blob = await r.blob();
      // The frame's SHA-256, shown with it: a still's is its stimulus's, so the two can be
      // compared (crypto.subtle exists on https and on localhost).
      // Only a still's: an interactive frame is a preview, and hashing it costs a drag.
      let digest = "";
      if (still && globalThis.crypto && crypto.subtle) {
        const d = await crypto.subtle.digest("SHA-256", await blob.arrayBuffer());
        digest = Array.from(new Uint8Array(d), (x) => x.toString(16).padStart(2, "0")).join("");
      }
      const img = $("frame");
      if (shownUrl) URL.revokeObjectURL(shownUrl);
      shownUrl = URL.createObjectURL(blob);
      await new Promise((done) => { img.onload = done; img.onerror = done; img.src = shownUrl; });
      // An interactive frame is shown at the still's size (a preview, not a stimulus);
      // the still at its own pixels.
      img.width = spec.size[0];
      img.height = spec.size[1];
      lastGood = sent;
      // Painted: the frame is on screen once the next animation frame has run (what the
      // browser half of the benchmark times, from the input that made this state).
      const server = Number(r.headers.get("x-server-ms"));
      requestAnimationFrame(() => setTimeout(() => root.dispatchEvent(new CustomEvent("studio:painted", {
        detail: { seq, still, at: performance.now(), sent: t0, server },
      })), 0));
      const info = JSON.parse(r.headers.get("x-frame") || "{}");
      showStats({ still, size: asked.size, roundTrip: performance.now() - t0, server: Number(r.headers.get("x-server-ms")), info, digest, bytes: blob.size, type: blob.type });
      root.dataset.frames = String(Number(root.dataset.frames || 0) + 1);
      root.dataset.digest = digest;
      root.dataset.still = still ? "1" : "0";
      if (!still) root.dataset.interactive = String(Number(root.dataset.interactive || 0) + 1);
      $("frame-state").textContent = still ? "Still frame: exactly the stimulus of this spec." : "Interactive frame.";
    } else if (r.status === 422) {
      const e = await r.json();
      showError(e.path || "(the request)", e.error);
    } else if (r.status === 429) {
      pending = { still: Boolean(still || (pending && pending.still)) };
      await new Promise((d) => setTimeout(d, 100));
    } else if (r.status === 401) {
      $("frame-state").textContent = "Not drawn: your session has ended.";
    } else {
      const text = await r.text();
      $("frame-state").textContent = `The server could not draw this frame (${r.status}): ${text.slice(0, 200)}`;
    }
  } catch (e) {
    $("frame-state").textContent = `The server could not be reached: ${e.message}. The last good frame stays up.`;
  } finally {
    inFlight = false;
    if (pending) send();
  }
}

function showStats(frame) {
  const c = frame.info.compiled;
  if (c && !spec.lights && c.lights !== compiledLights) {
    compiledLights = c.lights;
    renderLights();
  }
  $("frame-stats").tBodies[0].replaceChildren(...statsRows(frame).map(([k, v]) => {
    const tr = document.createElement("tr");
    const a = document.createElement("th"); a.textContent = k;
    const b = document.createElement("td"); b.textContent = v;
    tr.append(a, b);
    return tr;
  }));
}

function showError(path, message) {
  const where = path && path.startsWith("opacity") ? "opacity-error" : "spec-error";
  for (const id of ["opacity-error", "spec-error"]) $(id).textContent = id === where ? `${path}: ${message}` : "";
  root.dataset.invalid = path || "spec";
  root.dataset.lastError = `${path}: ${message}`;
  $("frame-state").textContent = "The spec is not valid; the last good frame stays up.";
}
function clearErrors() {
  $("opacity-error").textContent = "";
  $("spec-error").textContent = "";
  delete root.dataset.invalid;
}

// ---- the controls ----------------------------------------------------------------
function renderCues() {
  const box = $("cues");
  box.replaceChildren();
  if (!structure) {
    const p = document.createElement("p");
    p.className = "muted";
    p.textContent = "This expression is edited as text (it is not one operator over cues).";
    box.append(p);
    return;
  }
  $("operator").value = structure.operator;
  for (const [name, params] of Object.entries(CUES)) {
    const used = structure.cues.find((c) => c.name === name);
    const row = document.createElement("div");
    row.className = "cue";
    const on = document.createElement("input");
    on.type = "checkbox";
    on.id = `cue-${name}`;
    on.checked = !!used;
    const label = document.createElement("label");
    label.htmlFor = on.id;
    label.textContent = name;
    row.append(on, label);
    on.addEventListener("change", () => {
      if (on.checked) structure.cues.push({ name, params: Object.fromEntries(params.map(([k, , , , d]) => [k, d])) });
      else structure.cues = structure.cues.filter((c) => c.name !== name);
      fromStructure(true);
      renderCues();
    });
    for (const [k, lo, hi, step, d] of params) {
      const slider = document.createElement("input");
      slider.type = "range";
      Object.assign(slider, { min: lo, max: hi, step, id: `cue-${name}-${k}` });
      slider.value = used && used.params[k] !== undefined ? used.params[k] : d;
      slider.disabled = !used;
      slider.setAttribute("aria-label", `${name} ${k}`);
      const out = document.createElement("output");
      out.textContent = `${k} ${slider.value}`;
      slider.addEventListener("input", () => {
        out.textContent = `${k} ${slider.value}`;
        const c = structure.cues.find((x) => x.name === name);
        if (c) c.params[k] = Number(slider.value);
        fromStructure(false);
      });
      slider.addEventListener("change", () => request(true));
      row.append(slider, out);
    }
    box.append(row);
  }
}

function fromStructure(still) {
  spec.opacity = expressionOf(structure.operator, structure.cues);
  $("opacity-expr").value = spec.opacity;
  changed(still);
}

function fillControls() {
  $("model").value = spec.model;
  $("projection").value = (spec.camera && spec.camera.projection) || "orthographic";
  $("width").value = spec.size[0];
  $("height").value = spec.size[1];
  $("background").value = hexOf(spec.background || [1, 1, 1]);
  $("preset").value = spec.method || "";
  $("base-opacity").value = (spec.material && spec.material.opacity) ?? 0.5;
  $("base-opacity-value").textContent = $("base-opacity").value;
  $("opacity-expr").value = typeof spec.opacity === "string" ? spec.opacity : spec.opacity ? JSON.stringify(spec.opacity) : "";
  structure = typeof spec.opacity === "string" ? structureOf(spec.opacity) : spec.opacity ? null : { operator: "", cues: [] };
  $("shading").value = (spec.shading && spec.shading.model) || "";
  $("colour-mode").value = (spec.colour && spec.colour.mode) || "";
  $("edges").checked = !!spec.edges;
  $("edge-threshold").value = (spec.edges && spec.edges.threshold) ?? 0.5;
  $("selective").checked = !!spec.selective_transparency;
  $("layers").value = (spec.layers && spec.layers.max) ?? 16;
  $("layers-value").textContent = $("layers").value;
  $("strategy").value = (spec.layers && spec.layers.strategy) || "";
  renderShadingParams();
  renderCues();
  labelScale.clear();
  compiledLights = undefined;
  renderLights();
  renderLabels();
  fitStage();
  meshes.forget();
  meshes.load();
}

function renderShadingParams() {
  const box = $("shading-params");
  box.replaceChildren();
  const model = spec.shading && spec.shading.model;
  for (const [k, lo, hi, step, d] of SHADING_PARAMS[model] || []) {
    const label = document.createElement("label");
    label.textContent = `${k} `;
    const slider = document.createElement("input");
    Object.assign(slider, { type: "range", min: lo, max: hi, step, id: `shading-${k}` });
    slider.value = spec.shading[k] ?? d;
    const out = document.createElement("output");
    out.textContent = slider.value;
    slider.addEventListener("input", () => { out.textContent = slider.value; spec.shading[k] = Number(slider.value); changed(false); });
    slider.addEventListener("change", () => request(true));
    label.append(slider, out);
    box.append(label);
  }
}

let compiledLights; // of the last frame, for a spec without lights of its own

function renderLights() {
  const box = $("lights");
  box.replaceChildren();
  $("lights-state").textContent = spec.lights
    ? `${spec.lights.length} of at most ${MAX_LIGHTS} lights, in view space (+x right, +y up, +z towards you).`
    : "The renderer's default: " + (defaultLightsOf(spec, compiledLights).length === 3 ? "the three-point rig (this shading or cue needs three)." : "one key light from the upper left.");
  $("add-light").disabled = !!spec.lights && spec.lights.length >= MAX_LIGHTS;
  $("default-lights").disabled = !spec.lights;
  (spec.lights || []).forEach((l, i) => {
    const row = document.createElement("div");
    row.className = "light";
    row.dataset.light = String(i);
    const slider = (label, lo, hi, step, get, set) => {
      const wrap = document.createElement("label");
      wrap.textContent = `${label} `;
      const s = Object.assign(document.createElement("input"), { type: "range", min: lo, max: hi, step });
      s.value = get();
      s.setAttribute("aria-label", `light ${i + 1} ${label}`);
      const out = document.createElement("output");
      out.textContent = s.value;
      s.addEventListener("input", () => { set(Number(s.value)); out.textContent = s.value; changed(false); });
      s.addEventListener("change", () => request(true));
      wrap.append(s, out);
      return wrap;
    };
    for (const [k, axis] of [[0, "x"], [1, "y"], [2, "z"]]) {
      row.append(slider(axis, -1, 1, 0.05, () => l.direction[k], (v) => { l.direction[k] = v; }));
    }
    row.append(slider("intensity", 0, 2, 0.05, () => l.intensity ?? 1, (v) => { l.intensity = v; }));
    const colour = Object.assign(document.createElement("input"), { type: "color", value: hexOf(l.colour || [1, 1, 1]) });
    colour.setAttribute("aria-label", `light ${i + 1} colour`);
    colour.addEventListener("input", () => { l.colour = rgbOf(colour.value); changed(false); });
    colour.addEventListener("change", () => request(true));
    const remove = Object.assign(document.createElement("button"), { type: "button", textContent: "Remove" });
    remove.addEventListener("click", () => {
      spec.lights.splice(i, 1);
      if (spec.lights.length === 0) delete spec.lights;
      renderLights();
      changed(true);
    });
    row.append(colour, remove);
    box.append(row);
  });
}

// ---- labels ----------------------------------------------------------------------
// A label is placed where the researcher clicks: the server casts the exact ray there
// (POST /admin/studio/pick) and answers the surface point in the model's coordinates.
let placing = null; // the index of the label to place, or spec.labels.length for a new one
const labelScale = new Map(); // label index → model units per pixel where it was placed

function armPlacing(index) {
  placing = index;
  $("stage").classList.add("placing");
  $("label-state").textContent = "Click on the model where the label goes (a drag still turns the view).";
}

async function placeAt(x, y) {
  // The label to place, by object (an index could name another after a removal).
  const target = spec.labels && placing < spec.labels.length ? spec.labels[placing] : null;
  const index = target ? placing : (spec.labels || []).length;
  placing = null;
  $("stage").classList.remove("placing");
  let r;
  // The session has one slot for frames and picks: wait for a frame in flight.
  for (let tries = 0; tries < 50; tries++) {
    r = await postJson("/admin/studio/pick", { spec, x, y });
    if (r.status !== 429) break;
    await new Promise((d) => setTimeout(d, 100));
  }
  if (r.status === 404) {
    armPlacing(index);
    $("label-state").textContent = "There is no model under that point: click on the model.";
    return;
  }
  if (!r.ok) { $("label-state").textContent = `Not placed: ${(await r.json().catch(() => ({}))).error || `HTTP ${r.status}`}`; return; }
  const hit = await r.json();
  const round = (v) => Math.round(v * 1e5) / 1e5;
  const position = hit.position.map(round);
  spec.labels = spec.labels || [];
  if (target && spec.labels.includes(target)) {
    target.position = position;
  } else {
    // 24 pixels tall on screen where it was placed.
    spec.labels.push({ text: String.fromCharCode(65 + (index % 26)), position, height: round(24 * hit.model_units_per_pixel) });
  }
  labelScale.set(target && spec.labels.includes(target) ? spec.labels.indexOf(target) : spec.labels.length - 1, hit.model_units_per_pixel);
  $("label-state").textContent = `Placed on ${hit.mesh} at (${position.join(", ")}).`;
  root.dataset.labels = String(spec.labels.length);
  renderLabels();
  changed(true);
}

function renderLabels() {
  const body = $("labels").tBodies[0];
  body.replaceChildren();
  $("labels-on-top").value = spec.labels_on_top === undefined ? "" : String(spec.labels_on_top);
  (spec.labels || []).forEach((l, i) => {
    const tr = document.createElement("tr");
    tr.dataset.label = String(i);
    const cell = (...c) => { const td = document.createElement("td"); td.append(...c); return td; };
    const text = Object.assign(document.createElement("input"), { type: "text", value: l.text, maxLength: 64, className: "short" });
    text.setAttribute("aria-label", `label ${i + 1} text`);
    text.addEventListener("input", () => { l.text = text.value; changed(false); });
    text.addEventListener("change", () => request(true));
    // The height in model units; the slider spans ¼× to 4× of where it started.
    const h0 = l.height > 0 ? l.height : 1;
    const height = Object.assign(document.createElement("input"), { type: "range", min: h0 / 4, max: h0 * 4, step: h0 / 100 });
    height.value = l.height;
    height.setAttribute("aria-label", `label ${i + 1} height`);
    const out = document.createElement("output");
    const px = () => labelScale.has(i) ? ` (≈ ${Math.round(l.height / labelScale.get(i))} px)` : "";
    out.textContent = `${Number(l.height).toPrecision(3)}${px()}`;
    height.addEventListener("input", () => { l.height = Number(Number(height.value).toPrecision(4)); out.textContent = `${l.height}${px()}`; changed(false); });
    height.addEventListener("change", () => request(true));
    const move = Object.assign(document.createElement("button"), { type: "button", textContent: "Place again" });
    move.addEventListener("click", () => armPlacing(i));
    const remove = Object.assign(document.createElement("button"), { type: "button", textContent: "Remove" });
    remove.addEventListener("click", () => {
      spec.labels.splice(i, 1);
      labelScale.clear();
      if (spec.labels.length === 0) delete spec.labels;
      renderLabels();
      changed(true);
    });
    tr.append(cell(text), cell(height, out), cell(move, remove));
    body.append(tr);
  });
}

// ---- per mesh --------------------------------------------------------------------
const meshes = meshTable({ spec: () => spec, changed, request, call });

function fitStage() {
  const stage = $("stage");
  stage.style.width = `${spec.size[0]}px`;
  stage.style.height = `${spec.size[1]}px`;
}

// The spec the accuracy shown was measured for: once the view changes, it says so.
let measuredFor = null;

/** The spec changed: its JSON is shown, and a frame asked for (unless invalid). */
// Each edit makes a new state; a frame says which it drew.
let stateSeq = 0;

function changed(still) {
  stateSeq += 1;
  root.dataset.seq = String(stateSeq);
  clearErrors();
  if (measuredFor && measuredFor !== JSON.stringify(spec)) {
    measuredFor = null;
    $("measure-chart").classList.add("stale");
    $("measure-table").classList.add("stale");
    $("measure-state").textContent = "The view has changed since this was measured: measure again for the view as it is.";
  }
  $("spec-json").value = JSON.stringify(spec, null, 2);
  if (spec.opacity === "") delete spec.opacity;
  // The address keeps a short state in its fragment (a long one has "Copy a link").
  if (JSON.stringify(spec).length < FRAGMENT_LIMIT) {
    history.replaceState(null, "", `#spec=${encodeURIComponent(JSON.stringify(spec))}`);
  } else if (location.hash.startsWith("#spec=")) {
    history.replaceState(null, "", location.pathname);
  }
  request(still);
}

function bind() {
  const on = (id, ev, f) => $(id).addEventListener(ev, f);
  on("model", "change", () => { spec.model = $("model").value; delete spec.meshes; meshes.load(); changed(true); });
  on("projection", "change", () => { spec.camera.projection = $("projection").value; changed(true); });
  for (const [id, i] of [["width", 0], ["height", 1]]) {
    on(id, "change", () => {
      const v = Math.round(Number($(id).value));
      if (!Number.isFinite(v) || v < 16 || v > 2048) { showError("size", "each side must be 16–2048 pixels in the studio"); return; }
      spec.size[i] = v; fitStage(); changed(true);
    });
  }
  on("background", "input", () => { spec.background = rgbOf($("background").value); changed(false); });
  on("background", "change", () => request(true));
  on("preset", "change", () => {
    if ($("preset").value) spec.method = $("preset").value; else delete spec.method;
    changed(true);
  });
  on("base-opacity", "input", () => {
    spec.material = { ...(spec.material || {}), opacity: Number($("base-opacity").value) };
    $("base-opacity-value").textContent = $("base-opacity").value;
    changed(false);
  });
  on("base-opacity", "change", () => request(true));
  on("operator", "change", () => { if (structure) { structure.operator = $("operator").value; fromStructure(true); } });
  on("opacity-expr", "input", () => {
    const text = $("opacity-expr").value.trim();
    if (text) spec.opacity = text; else delete spec.opacity;
    structure = text ? structureOf(text) : { operator: "", cues: [] };
    renderCues();
    changed(true);
  });
  on("shading", "change", () => {
    const m = $("shading").value;
    if (m) spec.shading = { model: m }; else delete spec.shading;
    renderShadingParams();
    renderLights();
    changed(true);
  });
  on("colour-mode", "change", () => {
    const m = $("colour-mode").value;
    if (m) spec.colour = { mode: m }; else delete spec.colour;
    changed(true);
  });
  on("edges", "change", () => {
    if ($("edges").checked) spec.edges = { threshold: Number($("edge-threshold").value) }; else delete spec.edges;
    changed(true);
  });
  on("edge-threshold", "input", () => { if (spec.edges) { spec.edges.threshold = Number($("edge-threshold").value); changed(false); } });
  on("edge-threshold", "change", () => request(true));
  on("selective", "change", () => { spec.selective_transparency = $("selective").checked; changed(true); });
  on("layers", "input", () => {
    spec.layers = { ...(spec.layers || {}), max: Number($("layers").value) };
    $("layers-value").textContent = $("layers").value;
    changed(false);
  });
  on("layers", "change", () => request(true));
  on("strategy", "change", () => {
    spec.layers = { ...(spec.layers || {}) };
    if ($("strategy").value) spec.layers.strategy = $("strategy").value; else delete spec.layers.strategy;
    changed(true);
  });
  on("spec-json", "input", () => {
    try {
      const next = JSON.parse($("spec-json").value);
      if (!next || typeof next !== "object" || Array.isArray(next)) throw new Error("the spec is a JSON object");
      spec = next;
      spec.camera = spec.camera || {};
      spec.size = spec.size || [512, 512];
      const text = $("spec-json").value;
      fillControls();
      $("spec-json").value = text;
      clearErrors();
      request(true);
    } catch (e) {
      showError("(JSON)", e.message);
    }
  });
  on("copy-spec", "click", () => navigator.clipboard && navigator.clipboard.writeText(JSON.stringify(spec, null, 2)));
  on("download-spec", "click", () => {
    const a = document.createElement("a");
    a.href = URL.createObjectURL(new Blob([JSON.stringify(spec, null, 2)], { type: "application/json" }));
    a.download = "scene.json";
    a.click();
  });
  on("save-method", "click", saveMethod);
  on("add-light", "click", () => {
    spec.lights = spec.lights || defaultLightsOf(spec, compiledLights);
    spec.lights.push({ direction: [0.5, 0.5, 1], colour: [1, 1, 1], intensity: 0.5 });
    renderLights();
    changed(true);
  });
  on("default-lights", "click", () => { delete spec.lights; renderLights(); changed(true); });
  on("add-label", "click", () => armPlacing((spec.labels || []).length));
  on("labels-on-top", "change", () => {
    const v = $("labels-on-top").value;
    if (v) spec.labels_on_top = v === "true"; else delete spec.labels_on_top;
    changed(true);
  });
  on("export-view", "click", exportView);
  on("copy-link", "click", copyLink);
  for (const b of document.querySelectorAll("#saved-methods button.share")) {
    b.addEventListener("click", () => share(b.closest("li"), b.closest("li").querySelector("select.share-study").value, "share"));
  }
  for (const b of document.querySelectorAll("#saved-methods button.unshare")) {
    b.addEventListener("click", () => share(b.closest("li"), b.dataset.study, "unshare"));
  }
  on("measure", "click", measure);

  // Orbit, zoom and roll on the view.
  const stage = $("stage");
  let drag = null;
  // Two fingers on the view pinch to zoom; one drags.
  const touches = new Map();
  let pinch = null;
  const spread = () => { const [a, b] = [...touches.values()]; return Math.hypot(a.x - b.x, a.y - b.y); };
  stage.addEventListener("pointerdown", (e) => {
    try { stage.setPointerCapture(e.pointerId); } catch { /* a synthetic pointer has none */ }
    touches.set(e.pointerId, { x: e.clientX, y: e.clientY });
    if (touches.size === 2) { drag = null; pinch = { d: spread() || 1, zoom: spec.camera.zoom || 1 }; return; }
    drag = { x0: e.clientX, y0: e.clientY, moved: false, x: e.clientX, y: e.clientY, yaw: spec.camera.yaw_deg || 0, pitch: spec.camera.pitch_deg || 0, roll: spec.camera.roll_deg || 0, roll_mode: e.shiftKey };
  });
  stage.addEventListener("pointermove", (e) => {
    if (touches.has(e.pointerId)) touches.set(e.pointerId, { x: e.clientX, y: e.clientY });
    if (pinch && touches.size === 2) {
      const z = pinch.zoom * (spread() / pinch.d);
      spec.camera.zoom = Math.round(Math.max(0.1, Math.min(20, z)) * 1000) / 1000;
      changed(false);
      return;
    }
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    // A click that wanders a pixel or two is still a click (it places a label).
    if (!drag.moved && Math.hypot(e.clientX - drag.x0, e.clientY - drag.y0) < 4) return;
    drag.moved = true;
    if (drag.roll_mode) {
      spec.camera.roll_deg = Math.round((drag.roll + dx * 0.5) * 10) / 10;
    } else {
      spec.camera.yaw_deg = Math.round((((drag.yaw - dx * 0.5) % 360 + 540) % 360 - 180) * 10) / 10;
      spec.camera.pitch_deg = Math.round(Math.max(-89, Math.min(89, drag.pitch + dy * 0.5)) * 10) / 10;
    }
    changed(false);
  });
  const release = () => { if (drag) { const moved = drag.moved; drag = null; if (moved) request(true); } };
  const lift = (e) => {
    touches.delete(e.pointerId);
    if (pinch && touches.size < 2) { pinch = null; request(true); return true; }
    return false;
  };
  stage.addEventListener("pointerup", (e) => {
    if (lift(e)) return;
    if (drag && !drag.moved && placing !== null) {
      // The click's place in the image's own pixels (it is shown at the still's size).
      const box = $("frame").getBoundingClientRect();
      const x = ((e.clientX - box.left) / box.width) * spec.size[0];
      const y = ((e.clientY - box.top) / box.height) * spec.size[1];
      drag = null;
      if (x >= 0 && y >= 0 && x <= spec.size[0] && y <= spec.size[1]) placeAt(x, y);
      return;
    }
    release();
  });
  stage.addEventListener("pointercancel", (e) => { if (!lift(e)) release(); });
  let wheelTimer = null;
  stage.addEventListener("wheel", (e) => {
    e.preventDefault();
    const z = (spec.camera.zoom || 1) * Math.exp(-e.deltaY * 0.001);
    spec.camera.zoom = Math.round(Math.max(0.1, Math.min(20, z)) * 1000) / 1000;
    changed(false);
    clearTimeout(wheelTimer);
    wheelTimer = setTimeout(() => request(true), 200);
  }, { passive: false });
}

/** Every layer budget of the current view against its exact stack, charted and tabled,
 * with the spec's own budget marked. */
async function measure() {
  const said = $("measure-state");
  said.textContent = "Measuring every layer budget…";
  $("measure").disabled = true;
  try {
    const r = await postJson("/admin/studio/accuracy", { spec });
    const body = await r.json().catch(() => ({ error: `HTTP ${r.status}` }));
    if (!r.ok) {
      if (r.status === 422 && body.path) showError(body.path, body.error);
      said.textContent = `Not measured: ${body.error}`;
      return;
    }
    const current = (spec.layers && spec.layers.max) || 16;
    const svg = new DOMParser().parseFromString(body.chart, "image/svg+xml").documentElement;
    $("measure-chart").replaceChildren(document.importNode(svg, true));
    $("measure-table").tBodies[0].replaceChildren(...body.cases.map((c) => {
      const tr = document.createElement("tr");
      if (c.budget === Math.min(current, body.summary.depth_complexity)) tr.className = "current";
      for (const v of [c.budget + (c.budget === current ? " (this view's)" : ""), c.time_ms.toFixed(2), (c.mean_abs * 255).toFixed(3),
        (c.max_abs * 255).toFixed(0), c.psnr_db === null || c.psnr_db === undefined ? "∞" : c.psnr_db.toFixed(1), c.pixels_off_pct.toFixed(2)]) {
        const td = document.createElement("td");
        td.textContent = String(v);
        tr.append(td);
      }
      return tr;
    }));
    const s = body.summary;
    said.textContent = `Depth complexity ${s.depth_complexity}; exact ${s.exact_ms.toFixed(2)} ms; budget ${s.smallest_budget} is within 1/255 at ${(100 * s.relative_cost).toFixed(0)} % of the exact time (${s.timing}, ${s.strategy}). This view's budget: ${current}.`;
    root.dataset.measured = String(body.cases.length);
    measuredFor = JSON.stringify(spec);
    $("measure-chart").classList.remove("stale");
    $("measure-table").classList.remove("stale");
  } catch (e) {
    said.textContent = `Not measured: ${e.message}`;
  } finally {
    $("measure").disabled = false;
  }
}

async function saveMethod() {
  const name = $("method-name").value.trim();
  const description = $("method-description").value.trim();
  const r = await postJson("/admin/studio/methods", { name, description, spec });
  const said = $("save-state");
  if (r.status === 201) {
    const { id } = await r.json();
    said.textContent = `Saved as ${name}.`;
    const li = document.createElement("li");
    li.dataset.id = id;
    const a = document.createElement("a");
    a.href = `#method=${id}`;
    a.textContent = name;
    li.append(a);
    if (description) li.append(` — ${description}`);
    $("saved-methods").prepend(li);
  } else if (r.status === 422 && (await r.clone().json()).path) {
    const e = await r.json();
    showError(e.path, e.error);
    said.textContent = "Not saved: the spec is not valid.";
  } else {
    let m = "";
    try { m = (await r.json()).error; } catch { m = `HTTP ${r.status}`; }
    said.textContent = `Not saved: ${m}`;
  }
}

/** The 2.5D export of the view: a zip of what `diaphane render` writes. */
async function exportView() {
  const said = $("keep-state");
  said.textContent = "Rendering every layer for the export…";
  $("export-view").disabled = true;
  try {
    const r = await postJson("/admin/studio/export", { spec });
    if (!r.ok) {
      const e = await r.json().catch(() => ({ error: `HTTP ${r.status}` }));
      if (r.status === 422 && e.path) showError(e.path, e.error);
      said.textContent = `Not exported: ${e.error}`;
      return;
    }
    const blob = await r.blob();
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "studio-view.zip";
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    said.textContent = `Exported: studio-view.zip, ${(blob.size / 1024).toFixed(0)} KiB (composite.png, normals.png, layers/, manifest.json, scene.json).`;
    root.dataset.exported = String(blob.size);
  } catch (e) {
    said.textContent = `Not exported: ${e.message}`;
  } finally {
    $("export-view").disabled = false;
  }
}

async function copyLink() {
  const said = $("keep-state");
  const text = JSON.stringify(spec);
  let fragment;
  if (text.length < FRAGMENT_LIMIT) {
    fragment = `#spec=${encodeURIComponent(text)}`;
  } else {
    const r = await postJson("/admin/studio/states", { spec });
    const body = await r.json().catch(() => ({ error: `HTTP ${r.status}` }));
    if (r.status !== 201) { said.textContent = `No link: ${body.error}`; return; }
    fragment = `#state=${body.id}`;
    history.replaceState(null, "", fragment);
  }
  const link = `${location.origin}/admin/studio${fragment}`;
  root.dataset.link = link;
  try { await navigator.clipboard.writeText(link); said.textContent = `Link copied: ${link}`; } catch { said.textContent = `The link: ${link}`; }
}

/** Shares a saved method with a study (or stops), and shows its shares. */
async function share(li, study, what) {
  const r = await postJson(`/admin/studio/methods/${encodeURIComponent(li.dataset.id)}/${what}`, { study });
  const body = await r.json().catch(() => ({ error: `HTTP ${r.status}` }));
  const said = $("share-state");
  if (!r.ok) { said.textContent = `Not ${what === "share" ? "shared" : "changed"}: ${body.error}`; return; }
  const box = li.querySelector(".shares");
  box.replaceChildren(...body.shares.map((x) => {
    const span = Object.assign(document.createElement("span"), { className: "share", textContent: `shared with ${x.study_slug} ` });
    span.dataset.study = x.study_slug;
    const stop = Object.assign(document.createElement("button"), { type: "button", className: "unshare link", textContent: "stop" });
    stop.dataset.study = x.study_slug;
    stop.addEventListener("click", () => share(li, x.study_slug, "unshare"));
    span.append(stop);
    return span;
  }));
  said.textContent = what === "share" ? `Shared with ${study}: its members find it in their studio.` : `No longer shared with ${study}.`;
}

async function openState(id) {
  const r = await call(`/admin/studio/states/${encodeURIComponent(id)}`);
  if (!r.ok) { $("frame-state").textContent = "That studio state does not exist (or the link is cut short)."; return; }
  spec = (await r.json()).spec;
  fillControls();
  changed(true);
}

async function openSaved(id) {
  const r = await call(`/admin/studio/methods/${encodeURIComponent(id)}`);
  if (!r.ok) { $("frame-state").textContent = "That saved method is not yours or shared with you, or does not exist."; return; }
  const m = await r.json();
  spec = JSON.parse(m.spec);
  fillControls();
  changed(true);
}

function openFragment() {
  if (location.hash.startsWith("#method=")) openSaved(location.hash.slice(8));
  else if (location.hash.startsWith("#state=")) openState(location.hash.slice(7));
}

function start() {
  const elsewhere = location.hash.startsWith("#method=") || location.hash.startsWith("#state=");
  if (!elsewhere) fromFragment();
  fillControls();
  bind();
  window.addEventListener("hashchange", openFragment);
  if (elsewhere) openFragment(); else changed(true);
}

if (root) start();
