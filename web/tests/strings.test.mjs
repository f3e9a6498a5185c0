// No participant-facing English left in the page's modules: every word shown comes
// from the catalogue through t() (i18n.js). A pragmatic scan of the source; the real
// check is the browser test with the pseudo-locale (no plain ASCII letter outside
// [data-verbatim]). Studio and admin pages stay English and are not scanned.
import test from "node:test";
import assert from "node:assert/strict";
import { readdirSync, readFileSync } from "node:fs";

const dir = new URL("../static/", import.meta.url);
const modules = readdirSync(dir).filter((f) => f.endsWith(".js") && !["admin.js", "i18n.js"].includes(f) && !f.startsWith("studio"));

// Where English is allowed: the console and problem reports (for the researcher),
// errors, and the retry rule's own messages (net.js: for the report's detail).
const EXEMPT = /console\.|detail|new (GaveUp|Error)|super\(|retry: `|describe\(/;
// A string literal that reads as an English sentence or phrase.
const SENTENCE = /(["'`])([A-Z][a-z]+,? [a-z]+[^"'`]*)\1/;
// Text given to the DOM straight from a literal (not through t()).
const SHOWN = /(\btext:|textContent\s*=|"aria-label":|\balt:|\btitle:|\bplaceholder:|(message|loading|ending|notice)\()\s*(["'`])[^"'`]*[A-Za-z]{2}/;

test("participant modules show no English literal", () => {
  const found = [];
  assert.ok(modules.includes("screens.js") && modules.includes("main.js"));
  for (const m of modules) {
    const lines = readFileSync(new URL(m, dir), "utf8").split("\n");
    lines.forEach((line, i) => {
      // Comments out, and a template's placeholders (code, not words).
      const code = line.replace(/\/\/.*$/, "").replace(/^\s*\*.*$/, "").replace(/\$\{[^}]*\}/g, "");
      if (EXEMPT.test(code)) return;
      if (SENTENCE.test(code) || SHOWN.test(code)) found.push(`${m}:${i + 1}: ${line.trim()}`);
    });
  }
  assert.deepEqual(found, []);
});

test("the scan catches what it is for", () => {
  for (const bad of ['el("p", { text: "Thank you for taking part." })', 'loading("Loading the picture…")',
    'b.textContent = "Saving…";', 'el("img", { alt: "The picture" })']) {
    assert.ok(SENTENCE.test(bad) || SHOWN.test(bad), bad);
  }
  assert.ok(!SHOWN.test('el("p", { text: t("done-title") })'));
});

test("every id the participant modules ask t() for is in the catalogue", () => {
  const ids = new Set([...readFileSync(new URL("../../locales/en/participant.ftl", import.meta.url), "utf8")
    .matchAll(/^([a-z][a-z0-9-]*) =/gm)].map((m) => m[1]));
  const missing = [];
  for (const m of [...modules, "i18n.js"]) {
    const source = readFileSync(new URL(m, dir), "utf8");
    for (const [, id] of source.matchAll(/\bt(?:Parts|Nodes)?\("([a-z][a-z0-9-]*)"/g)) if (!ids.has(id)) missing.push(`${m}: ${id}`);
    // Ids built from a prefix: every expansion the page can ask for.
    for (const [, prefix] of source.matchAll(/\bt\(`([a-z-]+)-\$\{/g)) {
      if (![...ids].some((id) => id.startsWith(`${prefix}-`))) missing.push(`${m}: ${prefix}-…`);
    }
  }
  assert.deepEqual(missing, []);
  for (const part of ["shape", "depth", "text"]) {
    assert.ok(ids.has(`part-${part}`));
    for (const d of ["touch", "keys"]) assert.ok(ids.has(`instructions-${part}-${d}`));
  }
  for (const r of ["preparing", "unreachable", "damaged", "unavailable"]) assert.ok(ids.has(`picture-failed-${r}`));
  for (const s of ["left", "right"]) assert.ok(ids.has(`side-${s}`));
});
