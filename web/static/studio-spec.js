// The studio's spec-side vocabulary, with no page behind it (the tests import it
// under Node): the cues and the expression forms the structured editor writes, the
// shading models' parameters, the renderer's default lights, and the colour forms.

// The cues of the spec's expression language, with the ranges the sliders cover
// (docs/effects.md: the thesis's GUI ranges, in Diaphane's units).
export const CUES = {
  base: [],
  importance: [],
  curvature: [["sP", 0, 4, 0.01, 0.25], ["depth_gain", 0, 50, 0.5, 10]],
  light: [["sP", 0, 8, 0.05, 1]],
  three_point: [["sP", 0, 8, 0.05, 1]],
  distance: [["dP", 0, 50, 0.1, 1]],
  fog: [["dP", 0, 50, 0.1, 5]],
  bruckner: [["dP", 0, 20, 0.1, 2], ["sP", 0, 10, 0.05, 2.5]],
};

/** The expression text of one operator over cues, as the spec's syntax writes it. */
export function expressionOf(operator, cues) {
  const terms = cues.map(({ name, params }) => {
    const kv = Object.entries(params).map(([k, v]) => `${k}=${v}`);
    return kv.length ? `${name}(${kv.join(", ")})` : name;
  });
  if (terms.length === 0) return "base";
  if (!operator || terms.length === 1) return terms[0];
  const extra = operator === "weighted" ? [`weights=[${cues.map(() => 1).join(", ")}]`]
    : operator === "dubois_prade" ? ["alpha=0.5"] : [];
  return `${operator}(${[...terms, ...extra].join(", ")})`;
}

/**
 * The structured form of an expression, where it has one: a cue, or one operator over
 * cues with literal parameters. Anything else (a nested tree, weights) is null: the
 * structured editor then says the expression is edited as text.
 */
export function structureOf(text) {
  const cue = /^\s*([a-z_]+)\s*(?:\(([^()]*)\))?\s*$/;
  const parseCue = (t) => {
    const m = cue.exec(t);
    if (!m || !(m[1] in CUES)) return null;
    const params = {};
    if (m[2] && m[2].trim()) {
      for (const kv of m[2].split(",")) {
        const [k, v] = kv.split("=").map((s) => s.trim());
        if (!CUES[m[1]].some(([p]) => p === k) || !Number.isFinite(Number(v))) return null;
        params[k] = Number(v);
      }
    }
    return { name: m[1], params };
  };
  const one = parseCue(text);
  if (one) return { operator: "", cues: [one] };
  const op = /^\s*(probsum|max|min|einstein|bounded)\s*\((.*)\)\s*$/.exec(text);
  if (!op) return null;
  // Split the arguments at top-level commas.
  const args = [];
  let depth = 0, start = 0;
  for (let i = 0; i < op[2].length; i++) {
    const c = op[2][i];
    if (c === "(") depth++;
    else if (c === ")") depth--;
    else if (c === "," && depth === 0) { args.push(op[2].slice(start, i)); start = i + 1; }
  }
  args.push(op[2].slice(start));
  const cues = args.map(parseCue);
  return cues.every(Boolean) ? { operator: op[1], cues } : null;
}

export const hexOf = (rgb) => "#" + rgb.slice(0, 3).map((v) => Math.round(v * 255).toString(16).padStart(2, "0")).join("");
export const rgbOf = (hex) => [1, 3, 5].map((i) => Math.round((parseInt(hex.slice(i, i + 2), 16) / 255) * 1000) / 1000);
export const SHADING_PARAMS = {
  phong: [["ambient", 0, 1, 0.01, 0.25], ["diffuse", 0, 1, 0.01, 0.75], ["specular", 0, 1, 0.01, 0.2], ["shininess", 1, 256, 1, 32]],
  lambert: [["ambient", 0, 1, 0.01, 0.25], ["diffuse", 0, 1, 0.01, 0.75]],
  gooch: [["alpha", 0, 1, 0.01, 0.25], ["beta", 0, 1, 0.01, 0.5], ["blue", 0, 1, 0.01, 0.4], ["yellow", 0, 1, 0.01, 0.4]],
  npr: [["ambient", 0, 1, 0.01, 0.3], ["specular_power", 1, 256, 1, 32]],
  unlit: [],
};
// ---- lights ----------------------------------------------------------------------
// The renderer's defaults where the spec has no lights (renderer/src/spec/material.rs): one key
// light from the upper left, or the three-point rig where the shading or a cue needs it.
export const KEY_LIGHT = { direction: [-0.4, 0.6, 1.0], colour: [1, 1, 1], intensity: 1 };
export const THREE_POINT = [KEY_LIGHT,
  { direction: [0.7, -0.2, 0.6], colour: [1, 1, 1], intensity: 0.5 },
  { direction: [0.0, 0.4, -1.0], colour: [1, 1, 1], intensity: 0.6 }];
export const MAX_LIGHTS = 8;

/** The lights a spec without its own is drawn with. */
export function defaultLightsOf(s, compiledLights) {
  // The last frame says how many lights its scene compiled (a preset's shading, e.g.
  // ghosting's NPR, included); before any frame, the spec's own fields.
  const three = compiledLights === 3 || (compiledLights === undefined &&
    ((s.shading && s.shading.model === "npr") || (typeof s.opacity === "string" && s.opacity.includes("three_point"))));
  return structuredClone(three ? THREE_POINT : [KEY_LIGHT]);
}

/** The fragment of a link to this state: the spec itself while it is short, else a
 * state kept on the server (`#state={id}`). */
export const FRAGMENT_LIMIT = 1500;
