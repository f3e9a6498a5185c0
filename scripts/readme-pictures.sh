#!/usr/bin/env bash
# The README's pictures, made again from what the repository renders and tests:
#   docs/screens/methods.png   the four methods on the nested protein (adk), side by side:
#                              `diaphane gallery` writes it as out/gallery/methods.png;
#   docs/screens/results.png   the top of the results page, from the browser test's
#                              full-page screenshot (out/screens/desktop-results.png);
#   docs/screens/phone-trial-shape.png is kept as committed (a phone trial of an earlier
#   browser test run, out/screens/phone-05-trial-shape.png today).
# usage: scripts/readme-pictures.sh [path/to/diaphane]   (after `cargo test -p
# diaphane-server --test browser`, which writes out/screens/)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-target/release/diaphane}
"$bin" models build
"$bin" gallery --out out/readme-gallery --models adk --size 256 --scenes /nonexistent
cp out/readme-gallery/methods.png docs/screens/methods.png
python3 scripts/pngcrop.py out/screens/desktop-results.png docs/screens/results.png 1300
ls -l docs/screens/methods.png docs/screens/results.png docs/screens/phone-trial-shape.png
