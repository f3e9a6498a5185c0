// The page's text rules (web/static/text.js) against the server's: one table of cases.
import test from "node:test";
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { instructionsText } from "../static/text.js";
import { bundleOf, useBundle } from "../static/i18n.js";
import { FluentBundle } from "../static/vendor/fluent/fluent-bundle.js";
import { FluentResource } from "../static/vendor/fluent/fluent-resource.js";

const catalogue = (lang) => readFileSync(new URL(`../../locales/${lang}/participant.ftl`, import.meta.url), "utf8");
const use = (lang) => useBundle(bundleOf(lang, catalogue(lang), { FluentBundle, FluentResource }).bundle);

test("touch instructions speak of touch, keyboard ones of keys", () => {
  use("en");
  for (const part of ["shape", "depth", "text"]) {
    const touch = instructionsText(part, true), desk = instructionsText(part, false);
    assert.doesNotMatch(touch, /mouse|Enter|arrow keys|press 1/i, part);
    assert.match(desk, part === "shape" ? /mouse|arrow keys/ : /Enter|press 1/, part);
  }
  assert.match(instructionsText("depth", true), /in front of the surface or behind it/);
});

test("the Czech instructions too", () => {
  use("cs");
  for (const part of ["shape", "depth", "text"]) {
    const touch = instructionsText(part, true), desk = instructionsText(part, false);
    assert.doesNotMatch(touch, /myš|Enter|šipk|stiskněte 1/i, part);
    assert.match(desk, part === "shape" ? /myší|šipky/ : /Enter|stiskněte 1/, part);
  }
  useBundle(null);
});
