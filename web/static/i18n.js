// The participant's page speaks the study's language: every string it shows comes from
// a Fluent catalogue (locales/{en,cs}/participant.ftl, served as
// /static/participant.{en,cs}.ftl), through `t()`. The server names the language in
// its first answer (the welcome or the progress view); until then the page shows only
// the loading text the server rendered. `en-XA` is a pseudo-locale for the tests: the
// English catalogue with every ASCII letter accented, so that any text that did not
// come through `t()` stands out as plain ASCII.
//
// No DOM at import (node imports this module in web/tests/): `document` is touched only
// when a language is loaded.

import { getText } from "./net.js";

/** The pseudo-locale's letters, the same table as the server's (a browser test compares
 * the page's text against both). */
const PSEUDO_FROM = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ";
const PSEUDO_TO = [..."ȧƀƈḓḗƒɠħīĵķŀḿƞǿƥɋřşŧŭṽẇẋẏẑȦƁƇḒḖƑƓĦĪĴĶĿḾȠǾƤɊŘŞŦŬṼẆẊẎẐ"];
const PSEUDO = new Map([...PSEUDO_FROM].map((c, i) => [c, PSEUDO_TO[i]]));

/** `text` with every ASCII letter replaced by its accented look-alike; anything else
 * (digits, punctuation, other scripts) as it is. */
export function pseudo(text) {
  let out = "";
  for (const c of text) out += PSEUDO.get(c) || c;
  return out;
}

export const LANGUAGES = ["en", "cs", "en-XA"];
/** The catalogue a language reads: the pseudo-locale is English, transformed. */
export function catalogueOf(lang) { return lang === "cs" ? "cs" : "en"; }

/**
 * A bundle for `lang` from the catalogue's text, with the Fluent classes given
 * (`{ FluentBundle, FluentResource }`: the vendored ones, which the browser loads from
 * /static/ and node from web/static/vendor/fluent/). No FSI/PDI isolation marks: the
 * page is left-to-right throughout, and they would show up in copied text and tests.
 * Returns `{ bundle, errors }`.
 */
export function bundleOf(lang, source, { FluentBundle, FluentResource }) {
  const bundle = new FluentBundle(lang === "en-XA" ? "en" : lang, {
    useIsolating: false,
    transform: lang === "en-XA" ? pseudo : (v) => v,
  });
  const errors = bundle.addResource(new FluentResource(source));
  return { bundle, errors };
}

let current = null;
/** Makes `bundle` the one `t()` formats with (loadLanguage does; the tests too). */
export function useBundle(bundle) { current = bundle; }

/** Message `id` (or its attribute, `id.attr`) formatted with `args`. A missing id is a
 * bug in the page: said on the console, and the id shown rather than nothing. */
export function t(id, args) {
  if (!current) return FALLBACK[id] || id;
  const [name, attr] = id.split(".");
  const m = current.getMessage(name);
  const pattern = m && (attr ? m.attributes && m.attributes[attr] : m.value);
  if (!pattern) {
    console.error(`diaphane: no message ${id} in the catalogue`);
    return id;
  }
  const errors = [];
  const text = current.formatPattern(pattern, args, errors);
  for (const e of errors) console.error(`diaphane: message ${id}: ${e}`);
  return text;
}

// Marks for the arguments that are not strings or numbers (an element, or a `verbatim`
// text): private-use characters, which neither Fluent nor the pseudo transform touch.
const MARK_OPEN = "\uE000";
const MARK_CLOSE = "\uE001";
/**
 * Message `id` as parts: strings (the catalogue's text) and, in their place, the
 * arguments that were objects (elements the caller made, e.g. a code in its own
 * `data-verbatim` span), so that text that is not ours sits in an element of its own.
 */
export function tParts(id, args = {}) {
  const objects = [];
  const plain = {};
  for (const [k, v] of Object.entries(args)) {
    if (v !== null && typeof v === "object") { plain[k] = `${MARK_OPEN}${objects.length}${MARK_CLOSE}`; objects.push(v); }
    else plain[k] = v;
  }
  const text = t(id, plain);
  const parts = [];
  for (const [i, piece] of text.split(MARK_OPEN).entries()) {
    if (i === 0) { if (piece) parts.push(piece); continue; }
    const end = piece.indexOf(MARK_CLOSE);
    parts.push(objects[Number(piece.slice(0, end))]);
    if (piece.slice(end + 1)) parts.push(piece.slice(end + 1));
  }
  return parts;
}

// The vendored @fluent/bundle, imported only when a language is loaded: the server
// serves it flat, as /static/fluent-*.js (its `{file}` segment is one name), which is
// not where it lies in the repository (web/static/vendor/fluent/), so a static import
// would not resolve under node, where the tests import this module.
async function fluent() {
  const [{ FluentBundle }, { FluentResource }] = await Promise.all([
    import("./fluent-bundle.js"), import("./fluent-resource.js")]);
  return { FluentBundle, FluentResource };
}

/**
 * Loads `lang`'s catalogue (retried as the page's other requests are: GaveUp when it
 * keeps failing) and makes it the one `t()` uses; sets the page's `lang`. A language
 * the page does not know reads English.
 */
export async function loadLanguage(lang) {
  if (!LANGUAGES.includes(lang)) {
    console.error(`diaphane: unknown language ${JSON.stringify(lang)}; English instead`);
    lang = "en";
  }
  const [source, classes] = await Promise.all([getText(`/static/participant.${catalogueOf(lang)}.ftl`), fluent()]);
  const { bundle, errors } = bundleOf(lang, source, classes);
  for (const e of errors) console.error(`diaphane: catalogue ${lang}: ${e}`);
  useBundle(bundle);
  if (typeof document !== "undefined") document.documentElement.lang = lang;
  return lang;
}
export function languageLoaded() { return current !== null; }

// The one place with English outside the catalogue, on purpose: the words of the
// screen shown when no catalogue could be loaded at all (not even English, after the
// retries), which cannot come from a catalogue. `t()` answers from here only while no
// bundle is loaded; the ids are the catalogue's own.
const FALLBACK = {
  "language-failed-title": "The study could not be loaded",
  "language-failed-text": "The page's text did not arrive from the study server. Please check your connection and reload this page in a minute; if it keeps happening, contact the researcher.",
  "retry": "Try again",
  "contact-label": "Questions?",
  "loading": "Loading…",
};
