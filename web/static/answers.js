// Typed answers against labels, by the one rule the server also applies
// (study/src/scoring.rs); both are tested against web/tests/answer-cases.json.

// Unicode White_Space, which is what Rust's `char::is_whitespace` (and so `trim` and
// `split_whitespace`) means. Not `\s` nor `String.prototype.trim`: those also take
// U+FEFF, which Rust does not.
const WHITESPACE = /\p{White_Space}+/u;
const MARK = /\p{M}/u;

/** A typed answer or a label as compared: NFC, outer whitespace gone, inner runs of any
 * Unicode whitespace one space, then lower case. */
export function normaliseAnswer(s) {
  return String(s ?? "")
    .normalize("NFC")
    .split(WHITESPACE)
    .filter(Boolean)
    .join(" ")
    .toLowerCase();
}

/** The decomposed (NFD) text as letters, each with the combining marks after it (marks
 * before any letter go with an empty one). */
function letters(s) {
  const out = [];
  for (const c of s.normalize("NFD")) {
    if (MARK.test(c)) {
      if (out.length === 0) out.push({ base: "", marks: "" });
      out[out.length - 1].marks += c;
    } else {
      out.push({ base: c, marks: "" });
    }
  }
  return out;
}

/** Whether a typed answer names the label: equal once both are normalised or, where the
 * study forgives missing diacritics, equal letter by letter with each typed letter's
 * marks either none or exactly the label's (marks may be omitted, never wrong or added). */
export function answerMatches(typed, label, forgiving) {
  const t = normaliseAnswer(typed);
  const l = normaliseAnswer(label);
  if (t === l) return true;
  if (!forgiving) return false;
  const a = letters(t);
  const b = letters(l);
  return a.length === b.length && a.every((x, i) => x.base === b[i].base && (x.marks === "" || x.marks === b[i].marks));
}
