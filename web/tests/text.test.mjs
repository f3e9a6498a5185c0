// The page's text rules (web/static/text.js) against the server's: one table of cases.
import test from "node:test";
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { instructionsText, normalised, sentence } from "../static/text.js";

test("sentence follows the server's rule on the shared table", () => {
  const cases = JSON.parse(readFileSync(new URL("./sentence-cases.json", import.meta.url)));
  assert.ok(cases.length >= 5);
  for (const [input, expected] of cases) assert.equal(sentence(input), expected, JSON.stringify(input));
  assert.equal(sentence(undefined), "");
});

test("typed text is compared as the server does", () => {
  assert.equal(normalised("  Guitar \t  case "), "guitar case");
  assert.equal(normalised(""), "");
  assert.equal(normalised(null), "");
});

test("touch instructions speak of touch, keyboard ones of keys", () => {
  for (const part of ["shape", "depth", "text"]) {
    const touch = instructionsText(part, true), desk = instructionsText(part, false);
    assert.doesNotMatch(touch, /mouse|Enter|arrow keys|press 1/i, part);
    assert.match(desk, part === "shape" ? /mouse|arrow keys/ : /Enter|press 1/, part);
  }
  assert.match(instructionsText("depth", true), /in front of the surface or behind it/);
});
