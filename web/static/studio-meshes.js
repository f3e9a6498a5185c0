// The studio's mesh table: per mesh of the model, whether it is shown, its own colour,
// opacity and importance, written into the spec's `meshes` overrides (and the override
// removed again once it says nothing).

import { hexOf, rgbOf } from "./studio-spec.js";

/** The mesh table of a studio. `studio.spec()` is the spec now (the studio may replace
 * it), `studio.changed(still)` says it changed, `studio.request(true)` asks for a still,
 * and `studio.call` fetches as the studio does. */
export function meshTable(studio) {
  let shownFor = "";
  async function load() {
    const spec = studio.spec();
    if (shownFor === spec.model) return;
    shownFor = spec.model;
    const body = document.getElementById("meshes").tBodies[0];
    body.replaceChildren();
    const r = await studio.call(`/admin/studio/meshes?model=${encodeURIComponent(spec.model)}`);
    if (!r.ok) return;
    const { meshes } = await r.json();
    if (shownFor !== studio.spec().model) return;
    for (const m of meshes) body.append(meshRow(m));
  }
  function meshOverride(name) {
    const spec = studio.spec();
    spec.meshes = spec.meshes || {};
    spec.meshes[name] = spec.meshes[name] || {};
    return spec.meshes[name];
  }
  function tidyMesh(name) {
    const spec = studio.spec();
    if (spec.meshes && spec.meshes[name] && Object.keys(spec.meshes[name]).length === 0) delete spec.meshes[name];
    if (spec.meshes && Object.keys(spec.meshes).length === 0) delete spec.meshes;
  }
  function meshRow(m) {
    const spec = studio.spec();
    const o = (spec.meshes && spec.meshes[m.name]) || {};
    const tr = document.createElement("tr");
    tr.dataset.mesh = m.name;
    const cell = (...children) => { const td = document.createElement("td"); td.append(...children); return td; };
    const name = `${m.name} (${m.triangles} triangles)`;
    const visible = Object.assign(document.createElement("input"), { type: "checkbox", checked: o.visible !== false });
    visible.setAttribute("aria-label", `${m.name}: visible`);
    visible.addEventListener("change", () => {
      if (visible.checked) delete meshOverride(m.name).visible; else meshOverride(m.name).visible = false;
      tidyMesh(m.name); studio.changed(true);
    });
    const colour = Object.assign(document.createElement("input"), { type: "color", value: o.colour ? hexOf(o.colour) : "#b3b3b3" });
    colour.setAttribute("aria-label", `${m.name}: colour`);
    const useColour = Object.assign(document.createElement("input"), { type: "checkbox", checked: !!o.colour, title: "Use this colour (off: the palette's)" });
    useColour.setAttribute("aria-label", `${m.name}: own colour`);
    const setColour = (still) => {
      if (useColour.checked) meshOverride(m.name).colour = rgbOf(colour.value); else delete meshOverride(m.name).colour;
      tidyMesh(m.name); studio.changed(still);
    };
    colour.addEventListener("input", () => { useColour.checked = true; setColour(false); });
    colour.addEventListener("change", () => studio.request(true));
    useColour.addEventListener("change", () => setColour(true));
    const slider = (key, fallback) => {
      const s = Object.assign(document.createElement("input"), { type: "range", min: 0, max: 1, step: 0.01 });
      s.value = o[key] ?? fallback;
      s.setAttribute("aria-label", `${m.name}: ${key}`);
      const out = document.createElement("output");
      out.textContent = o[key] === undefined ? "—" : String(o[key]);
      s.addEventListener("input", () => { meshOverride(m.name)[key] = Number(s.value); out.textContent = s.value; studio.changed(false); });
      s.addEventListener("change", () => studio.request(true));
      return [s, out];
    };
    tr.append(cell(name), cell(visible), cell(useColour, colour), cell(...slider("opacity", (spec.material && spec.material.opacity) ?? 0.5)),
      cell(...slider("importance", (spec.material && spec.material.importance) ?? 0.5)));
    return tr;
  }
  return { load, forget() { shownFor = ""; } };
}
