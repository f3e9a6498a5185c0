// The participant page's catalogues (locales/{en,cs}/participant.ftl) and i18n.js: both
// parse with the vendored @fluent/bundle, hold the same messages, Czech counts take
// their three forms, and the pseudo-locale (en-XA) leaves no plain ASCII letter in any
// message's text (what the browser test checks on the page itself).
import test from "node:test";
import assert from "node:assert/strict";
import { readFileSync } from "node:fs";
import { FluentBundle } from "../static/vendor/fluent/fluent-bundle.js";
import { FluentResource } from "../static/vendor/fluent/fluent-resource.js";
import { bundleOf, catalogueOf, pseudo, t, tParts, useBundle } from "../static/i18n.js";

const source = (lang) => readFileSync(new URL(`../../locales/${lang}/participant.ftl`, import.meta.url), "utf8");
const classes = { FluentBundle, FluentResource };
const resource = (lang) => new FluentResource(source(lang));

/** Every message: id → { attrs, patterns } (its value and attributes). */
function messages(lang) {
  const out = new Map();
  for (const m of resource(lang).body) {
    if (m.id.startsWith("-")) continue;
    out.set(m.id, { attrs: Object.keys(m.attributes).sort(), patterns: [m.value, ...Object.values(m.attributes)].filter((p) => p !== null) });
  }
  return out;
}
/** Every select expression and variable in `pattern`, nested ones too. */
function walk(pattern, found = { selects: [], vars: new Set() }) {
  if (typeof pattern === "string" || !pattern) return found;
  for (const e of pattern) {
    if (typeof e === "string") continue;
    visit(e, found);
  }
  return found;
}
function visit(e, found) {
  if (!e || typeof e !== "object") return;
  if (e.type === "var") found.vars.add(e.name);
  if (e.type === "select") {
    found.selects.push(e);
    visit(e.selector, found);
    for (const v of e.variants) walk(v.value, found);
  }
}
const PLURAL = { zero: 0, one: 1, two: 2, few: 3, many: 1.5, other: 5 };

test("both catalogues parse with zero errors", () => {
  for (const lang of ["en", "cs", "en-XA"]) {
    const { errors } = bundleOf(lang, source(catalogueOf(lang)), classes);
    assert.deepEqual(errors.map(String), [], lang);
  }
});

test("en and cs have the same messages, with the same attributes and variables", () => {
  const en = messages("en"), cs = messages("cs");
  assert.ok(en.size > 100);
  assert.deepEqual([...cs.keys()].sort(), [...en.keys()].sort());
  for (const [id, m] of en) {
    assert.deepEqual(cs.get(id).attrs, m.attrs, id);
    const vars = (x) => [...x.patterns.reduce((f, p) => walk(p, f), { selects: [], vars: new Set() }).vars].sort();
    assert.deepEqual(vars(cs.get(id)), vars(m), `${id}: the same variables`);
  }
});

test("a count takes Czech's plural forms wherever English has one and other", () => {
  const en = messages("en"), cs = messages("cs");
  let counted = 0;
  for (const [id, m] of en) {
    const keysOf = (patterns) => patterns.flatMap((p) => walk(p).selects).map((s) => s.variants.map((v) => v.key.value));
    const plural = keysOf(m.patterns).filter((keys) => keys.includes("one") && keys.includes("other"));
    if (plural.length === 0) continue;
    counted += 1;
    const czech = keysOf(cs.get(id).patterns).filter((keys) => keys.includes("one"));
    assert.equal(czech.length, plural.length, `${id}: as many counts in cs as in en`);
    for (const keys of czech) {
      for (const form of ["one", "few", "other"]) assert.ok(keys.includes(form), `${id}: cs has [${form}]`);
    }
  }
  assert.ok(counted >= 5, "the counts are selected, not glued");
  // And they differ where Czech does: 1, 2–4, 5+.
  const { bundle } = bundleOf("cs", source("cs"), classes);
  const say = (n) => bundle.formatPattern(bundle.getMessage("instructions-count").value, { count: n });
  assert.equal(say(1), "Jedna otázka.");
  assert.equal(say(3), "3 otázky.");
  assert.equal(say(5), "5 otázek.");
  assert.equal(say(22), "22 otázek.");
});

test("pseudo() accents every ASCII letter by the shared table, and nothing else", () => {
  assert.equal(pseudo("abcdefghijklmnopqrstuvwxyz"), "ȧƀƈḓḗƒɠħīĵķŀḿƞǿƥɋřşŧŭṽẇẋẏẑ");
  assert.equal(pseudo("ABCDEFGHIJKLMNOPQRSTUVWXYZ"), "ȦƁƇḒḖƑƓĦĪĴĶĿḾȠǾƤɊŘŞŦŬṼẆẊẎẐ");
  assert.equal(pseudo("Trial 3 of 20."), "Ŧřīȧŀ 3 ǿƒ 20.");
  assert.equal(pseudo("0123456789 .,;:!?()[]{}“”'\"-–—…°×·"), "0123456789 .,;:!?()[]{}“”'\"-–—…°×·");
  assert.equal(pseudo("čř ž"), "čř ž");
});

test("every message formats in every language, and en-XA has no plain ASCII letter", () => {
  const bundles = Object.fromEntries(["en", "cs", "en-XA"].map((l) => [l, bundleOf(l, source(catalogueOf(l)), classes).bundle]));
  for (const [id, m] of messages("en")) {
    const found = m.patterns.reduce((f, p) => walk(p, f), { selects: [], vars: new Set() });
    // Dummy arguments: every variable a number (no letters), then each selector through
    // each of its variants.
    const base = Object.fromEntries([...found.vars].map((v) => [v, 3]));
    const argSets = [base];
    for (const s of found.selects) {
      if (s.selector.type !== "var") continue;
      for (const v of s.variants) {
        const key = v.key.type === "num" ? Number(v.key.value) : v.key.value in PLURAL ? PLURAL[v.key.value] : v.key.value;
        argSets.push({ ...base, [s.selector.name]: key });
      }
    }
    for (const [lang, bundle] of Object.entries(bundles)) {
      const msg = bundle.getMessage(id);
      for (const pattern of [msg.value, ...Object.values(msg.attributes)].filter(Boolean)) {
        for (const args of argSets) {
          const errors = [];
          let text = bundle.formatPattern(pattern, args, errors);
          assert.deepEqual(errors.map(String), [], `${lang} ${id}`);
          assert.ok(text.length > 0 && !text.includes("{"), `${lang} ${id}: ${text}`);
          if (lang !== "en-XA") continue;
          // Arguments that are words (a selector's key) are not the catalogue's text.
          for (const a of Object.values(args)) if (typeof a === "string") text = text.split(a).join("");
          assert.doesNotMatch(text, /[A-Za-z]/, `en-XA ${id}: ${text}`);
        }
      }
    }
  }
});

test("t() formats with the bundle in use; a missing id is said and shown as itself", () => {
  useBundle(bundleOf("en", source("en"), classes).bundle);
  assert.equal(t("progress-count", { part: "Shape", at: 3, total: 20 }), "Shape · 3 of 20");
  const said = [];
  const error = console.error;
  console.error = (m) => said.push(m);
  try { assert.equal(t("no-such-message"), "no-such-message"); } finally { console.error = error; }
  assert.equal(said.length, 1);
  useBundle(bundleOf("en-XA", source("en"), classes).bundle);
  assert.equal(t("confirm"), "Ƈǿƞƒīřḿ");
  // No isolation marks around arguments.
  assert.equal(t("progress-count", { part: "X", at: 1, total: 2 }), "X · 1 ǿƒ 2");
  useBundle(null);
});

test("tParts keeps elements given as arguments in their place", () => {
  useBundle(bundleOf("en", source("en"), classes).bundle);
  const code = { code: "W-7KQ2-M9XD" };
  const parts = tParts("withdrawal-code-line", { code });
  assert.equal(parts[0], "Withdrawal code: ");
  assert.equal(parts[1], code);
  assert.match(parts[2], /^ — with it/);
  const reference = { ref: 1 };
  assert.equal(tParts("problem-reference", { reference }).at(-1), reference);
  useBundle(null);
});

test("i18n.js loads where there is no DOM, and the page's catalogues are served", () => {
  // The table's entries as rustfmt writes them, on one line or several: `("name"`.
  const table = readFileSync(new URL("../../server/src/http/static_files.rs", import.meta.url), "utf8")
    .replace(/\(\s+"/g, '("');
  for (const lang of ["en", "cs"]) assert.ok(table.includes(`"participant.${lang}.ftl"`), lang);
  // Every vendored module the bundle imports is served under its flat name.
  const vendor = new URL("../static/vendor/fluent/", import.meta.url);
  for (const f of ["bundle", "resource", "resolver", "scope", "types", "builtins", "memoizer"]) {
    const text = readFileSync(new URL(`fluent-${f}.js`, vendor), "utf8");
    assert.ok(table.includes(`("fluent-${f}.js"`), f);
    for (const [, name] of text.matchAll(/from "\.\/([^"]+)"/g)) assert.ok(table.includes(`("${name}"`), `${f} imports ${name}`);
  }
  const i18n = readFileSync(new URL("../static/i18n.js", import.meta.url), "utf8");
  for (const [, name] of i18n.matchAll(/import\("\.\/([^"]+)"\)/g)) assert.ok(table.includes(`("${name}"`), name);
});
