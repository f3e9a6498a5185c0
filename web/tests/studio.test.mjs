// The studio's expression editor: the structured form and the text kept in step.
import test from "node:test";
import assert from "node:assert/strict";
import { CUES, expressionOf, structureOf } from "../static/studio.js";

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
