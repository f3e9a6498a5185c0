// Typed answers (web/static/answers.js) against the server's rule (study/src/scoring.rs):
// one table of cases, web/tests/answer-cases.json, in both settings.
import test from "node:test";
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { answerMatches, normaliseAnswer } from "../static/answers.js";

const cases = JSON.parse(readFileSync(new URL("./answer-cases.json", import.meta.url), "utf8"));

test("the table is the one the server reads", () => {
  assert.ok(cases.length >= 30, `${cases.length}`);
  for (const c of cases) {
    assert.deepEqual(Object.keys(c).sort(), ["forgiving", "label", "strict", "typed", "why"], JSON.stringify(c));
    assert.equal(typeof c.strict, "boolean");
    assert.equal(typeof c.forgiving, "boolean");
    // Forgiving only ever adds matches.
    assert.ok(!c.strict || c.forgiving, c.why);
  }
  // The decomposed cases are really decomposed.
  assert.ok(cases.some((c) => c.typed.normalize("NFC") !== c.typed));
  assert.ok(cases.some((c) => c.label.normalize("NFC") !== c.label));
});

test("every case matches as the table says, with diacritics strict", () => {
  for (const c of cases) {
    assert.equal(answerMatches(c.typed, c.label, false), c.strict, `${JSON.stringify(c.typed)} / ${JSON.stringify(c.label)}: ${c.why}`);
  }
});

test("every case matches as the table says, forgiving missing diacritics", () => {
  for (const c of cases) {
    assert.equal(answerMatches(c.typed, c.label, true), c.forgiving, `${JSON.stringify(c.typed)} / ${JSON.stringify(c.label)}: ${c.why}`);
  }
});

test("normalising is NFC, whitespace collapsed, lower case", () => {
  assert.equal(normaliseAnswer("  Z\u030cA\u0301BA \t\u00a0 Modrá "), "žába modrá");
  assert.equal(normaliseAnswer(""), "");
  assert.equal(normaliseAnswer(null), "");
  assert.equal(normaliseAnswer(undefined), "");
  assert.equal(normaliseAnswer("\u2003"), "");
  // Idempotent.
  for (const c of cases) assert.equal(normaliseAnswer(normaliseAnswer(c.typed)), normaliseAnswer(c.typed), c.why);
});
