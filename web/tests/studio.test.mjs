// The studio's expression editor: the structured form and the text kept in step.
import test from "node:test";
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { CUES, expressionOf, structureOf, defaultLightsOf, KEY_LIGHT, THREE_POINT, MAX_LIGHTS } from "../static/studio.js";
import { statsRows } from "../static/studio-stats.js";

test("one operator over cues round-trips through the text", () => {
  const cues = [{ name: "curvature", params: { sP: 0.25, depth_gain: 10 } }, { name: "fog", params: { dP: 5 } }];
  const text = expressionOf("probsum", cues);
  assert.equal(text, "probsum(curvature(sP=0.25, depth_gain=10), fog(dP=5))");
  assert.deepEqual(structureOf(text), { operator: "probsum", cues });
});

test("a single cue, a bare cue, and no cue at all", () => {
  assert.equal(expressionOf("max", [{ name: "fog", params: { dP: 2 } }]), "fog(dP=2)");
  assert.equal(expressionOf("", []), "base");
  assert.deepEqual(structureOf("importance"), { operator: "", cues: [{ name: "importance", params: {} }] });
  assert.deepEqual(structureOf(" fog( dP = 3 ) "), { operator: "", cues: [{ name: "fog", params: { dP: 3 } }] });
});

test("weighted and Dubois-Prade carry their extra parameters", () => {
  const two = [{ name: "base", params: {} }, { name: "light", params: { sP: 1 } }];
  assert.equal(expressionOf("weighted", two), "weighted(base, light(sP=1), weights=[1, 1])");
  assert.equal(expressionOf("dubois_prade", two), "dubois_prade(base, light(sP=1), alpha=0.5)");
});

test("what the structured editor cannot hold is left to the text", () => {
  for (const t of ["max(probsum(fog, base), importance)", "weighted(base, fog, weights=[2, 1])", "fog(dP=x)",
    "fog(sP=1)", "nosuch", "probsum(fog, nosuch)", "", "probsum("]) {
    assert.equal(structureOf(t), null, t);
  }
});

test("every slider's default lies in its range", () => {
  for (const [name, params] of Object.entries(CUES)) {
    for (const [k, lo, hi, step, d] of params) {
      assert.ok(lo <= d && d <= hi && step > 0, `${name}.${k}`);
    }
  }
});

test("the lights shown as the default are the renderer's defaults", () => {
  // Read from the renderer's source, so the two cannot drift apart.
  const src = ["mod.rs", "material.rs"]
    .map((f) => readFileSync(new URL(`../../renderer/src/spec/${f}`, import.meta.url), "utf8")).join("\n");
  const key = /fn default_lights\(\)[\s\S]*?direction: \[([^\]]+)\]/.exec(src)[1].split(",").map(Number);
  assert.deepEqual(KEY_LIGHT.direction, key);
  const rig = [.../fn three_point_lights\(\)[\s\S]*?vec!\[([\s\S]*?)\]\n\}/.exec(src)[1].matchAll(/light\(\[([^\]]+)\], ([\d.]+)\)/g)]
    .map((m) => ({ direction: m[1].split(",").map(Number), intensity: Number(m[2]) }));
  assert.deepEqual(THREE_POINT.map(({ direction, intensity }) => ({ direction, intensity })), rig);
  assert.equal(MAX_LIGHTS, Number(/pub const MAX_LIGHTS: usize = (\d+);/.exec(src)[1]));
  // Which rig: three where NPR shading or the three_point cue needs them.
  assert.equal(defaultLightsOf({ shading: { model: "npr" } }).length, 3);
  assert.equal(defaultLightsOf({ opacity: "max(three_point(sP=1), fog(dP=2))" }).length, 3);
  assert.equal(defaultLightsOf({ opacity: "fog(dP=2)" }).length, 1);
  assert.equal(defaultLightsOf({}).length, 1);
  // A copy: editing it leaves the defaults alone.
  defaultLightsOf({})[0].direction[0] = 9;
  assert.equal(KEY_LIGHT.direction[0], -0.4);
});

test("a frame's stats say what it compiled, and show a dash rather than NaN", () => {
  const rows = statsRows({
    still: true, size: [512, 512], roundTrip: 12.34, server: 8, digest: "", bytes: 2048, type: "image/png",
    info: { compiled: { cues: [], shading: "phong", lights: 1, reads_neighbours: null }, layer_stats: { rendered: 4, budget: 8, complete: true } },
  });
  const by = Object.fromEntries(rows);
  assert.equal(by.frame, "still, 512 × 512");
  assert.equal(by["request → painted"], "12.3 ms");
  assert.equal(by.render, "—");
  assert.match(by.compiles, /^cues: none \(base opacity\); shading phong; no neighbour reads; no next-depth read; 1 light$/);
  assert.equal(by.layers, "4 of a budget of 8; complete");
  assert.equal(by.PNG, "2.0 KiB");
  assert.ok(rows.every(([, v]) => !v.includes("NaN")), JSON.stringify(rows));
});
