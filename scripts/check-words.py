#!/usr/bin/env python3
"""Checks label word lists (generator/assets/words*.txt) against the rules that let a
typed answer identify exactly one label, with and without diacritics.

    scripts/check-words.py generator/assets/words.txt generator/assets/words-cs.txt

Rules (lengths in Unicode characters, not bytes):
  * format: UTF-8, no BOM, no CR, ends with a newline; lines starting with '#' are
    comments (generator/src/words.rs skips them); no blank lines, no outer whitespace;
  * every word lower case, 4 to 8 characters, in NFC, made of a-z and the Czech letters
    á č ď é ě í ň ó ř š ť ú ů ý ž only;
  * no duplicates, no word a prefix of another, no two words one letter apart (same
    length, exactly one position differs);
  * the same again after removing diacritics (NFD, combining marks dropped): stripped
    forms pairwise distinct, none a prefix of another, none two one letter apart;
  * for a Czech list (file name words-cs*.txt): at least 170 words, at least a third
    with diacritics, no q, w or x; for any other list at least 150 words.
  * if fontTools is importable, every character is in the label font
    (renderer/assets/fonts/DejaVuSans.ttf; --font PATH for another).

Prints each violation, one a line, and a summary per list; exits 1 if there was any.
No dependencies beyond the standard library (fontTools optional).
"""

import os
import sys
import unicodedata

CZECH = set("áčďéěíňóřšťúůýž")
ASCII = set("abcdefghijklmnopqrstuvwxyz")
ALLOWED = ASCII | CZECH
DEFAULT_FONT = os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "renderer", "assets", "fonts", "DejaVuSans.ttf"
)


def strip(word):
    """NFD, combining marks dropped."""
    return "".join(c for c in unicodedata.normalize("NFD", word) if not unicodedata.category(c).startswith("M"))


def one_letter_apart(a, b):
    return len(a) == len(b) and sum(x != y for x, y in zip(a, b)) == 1


def pair_rules(words, label, shown):
    """Duplicates, prefixes and one-letter neighbours among `words`; `shown[i]` is how
    word i is named in a message."""
    out = []
    seen = {}
    for i, w in enumerate(words):
        if w in seen:
            out.append(f"{label}duplicate: {shown[seen[w]]} / {shown[i]}")
        else:
            seen[w] = i
    for i, a in enumerate(words):
        for j in range(i + 1, len(words)):
            b = words[j]
            if a == b:
                continue
            if a.startswith(b) or b.startswith(a):
                out.append(f"{label}prefix: {shown[i]} / {shown[j]}")
            if one_letter_apart(a, b):
                out.append(f"{label}one letter apart: {shown[i]} / {shown[j]}")
    return out


def load_cmap(font):
    try:
        from fontTools.ttLib import TTFont
    except ImportError:
        return None, "fontTools is not importable: glyph coverage not checked"
    try:
        return TTFont(font).getBestCmap(), None
    except Exception as e:  # noqa: BLE001 -- report any failure to read the font
        return None, f"cannot read {font}: {e}"


def check(path, cmap):
    problems = []
    raw = open(path, "rb").read()
    if raw.startswith(b"\xef\xbb\xbf"):
        problems.append("format: the file starts with a byte order mark")
    if b"\r" in raw:
        problems.append("format: the file has carriage returns")
    if raw and not raw.endswith(b"\n"):
        problems.append("format: the file does not end with a newline")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        return [f"format: not UTF-8 ({e})"], []
    words = []
    for n, line in enumerate(text.split("\n"), 1):
        if line == "" and n == len(text.split("\n")):
            break
        if line.startswith("#"):
            continue
        if line.strip() == "":
            problems.append(f"line {n}: blank line")
            continue
        if line != line.strip():
            problems.append(f"line {n}: outer whitespace in {line!r}")
        w = line.strip()
        words.append(w)
        if unicodedata.normalize("NFC", w) != w:
            problems.append(f"line {n}: {w!r} is not in NFC")
        if w != w.lower():
            problems.append(f"line {n}: {w} is not lower case")
        if not 4 <= len(w) <= 8:
            problems.append(f"line {n}: {w} has {len(w)} characters, not 4 to 8")
        bad = sorted({c for c in w if c not in ALLOWED})
        if bad:
            problems.append(f"line {n}: {w} has characters outside a-z and Czech letters: "
                            + " ".join(f"U+{ord(c):04X}" for c in bad))
    czech = os.path.basename(path).startswith("words-cs")
    problems += pair_rules(words, "", words)
    stripped = [strip(w) for w in words]
    problems += pair_rules(stripped, "without diacritics, ",
                           [w if s == w else f"{w} ({s})" for w, s in zip(words, stripped)])
    with_marks = sum(s != w for w, s in zip(words, stripped))
    minimum = 170 if czech else 150
    if len(words) < minimum:
        problems.append(f"count: {len(words)} words, fewer than {minimum}")
    if czech:
        if 3 * with_marks < len(words):
            problems.append(f"diacritics: {with_marks} of {len(words)} words, less than a third")
        for w in words:
            if set(w) & set("qwx"):
                problems.append(f"{w}: q, w or x in a Czech list")
    if cmap is not None:
        missing = sorted({c for w in words for c in w if ord(c) not in cmap})
        for c in missing:
            problems.append(f"font: U+{ord(c):04X} {c} has no glyph in the label font")
    return problems, [len(words), with_marks]


def main(argv):
    args = list(argv[1:])
    font = DEFAULT_FONT
    if "--font" in args:
        i = args.index("--font")
        font = args[i + 1]
        del args[i:i + 2]
    if not args or any(a.startswith("-") for a in args):
        print(__doc__.strip(), file=sys.stderr)
        return 2
    cmap, note = load_cmap(font)
    if note:
        print(f"note: {note}")
    failed = False
    for path in args:
        problems, counts = check(path, cmap)
        for p in problems:
            print(f"{path}: {p}")
        if counts:
            n, marked = counts
            share = f"{100 * marked / n:.0f}%" if n else "-"
            chars = sorted({c for line in open(path, encoding="utf-8") if not line.startswith("#") for c in line.strip()})
            glyphs = "not checked" if cmap is None else (
                "all covered" if all(ord(c) in cmap for c in chars) else "some missing")
            print(f"{path}: {n} words, {marked} with diacritics ({share}), "
                  f"{len(chars)} distinct characters, glyphs {glyphs}: "
                  f"{len(problems)} violation{'s' if len(problems) != 1 else ''}")
        failed |= bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
