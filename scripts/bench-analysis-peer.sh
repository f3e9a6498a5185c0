#!/usr/bin/env bash
# `diaphane analyze` against its peer: the same statistics computed by pandas, scipy and
# statsmodels (scripts/bench-analysis-peer.py) from the same seeded trials.csv, run
# alternately, each REPEAT times; then a markdown table of the timings and peak RSS, and
# a row-by-row check that both tools computed the same numbers. A benchmark
# (docs/benchmarks.md), not a test. The peer's Python packages come from PyPI into a
# venv under target/ (nothing is installed system-wide).
#
# TRIALS trials from TRIALS / 200 participants (at least 8), four methods between
# subjects, four models, the three parts; 2 % practice rows that both tools drop. The
# CSV is kept in target/bench-analysis/ and reused by later runs of the same size. It is
# measured twice: rows in export order (interleaved, as `export trials` writes them;
# first) and sorted by participant; then both JSON reports must be identical.
#
#   scripts/bench-analysis-peer.sh [BIN] [TRIALS] [REPEAT]
set -euo pipefail
BIN=${1:-target/release/diaphane}
TRIALS=${2:-1000000}
REPEAT=${3:-3}
SEED=2018
cd "$(dirname "$0")/.."
[ -x "$BIN" ] || { echo "no executable $BIN (cargo build --release first)" >&2; exit 1; }
venv=target/peer-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
# Install only when an import fails, so that a warm venv costs nothing.
"$venv/bin/python" -c "import numpy, pandas, scipy, statsmodels" 2>/dev/null ||
  "$venv/bin/pip" install -q numpy pandas scipy statsmodels
peer=scripts/bench-analysis-peer.py
load=$(cut -d' ' -f1 /proc/loadavg)
echo "machine: nproc $(nproc), $(uname -m), load average $load before the run"
# Export order first (what `export trials` writes: arrival order, participants
# interleaved), then the same rows sorted by participant, the friendly order.
for order in export sorted; do
  # The name carries everything the content depends on; bump v1 when the generator changes.
  csv=target/bench-analysis/trials-$TRIALS-seed$SEED-$order-v1.csv
  if [ -s "$csv" ]; then
    echo "reusing $csv ($(du -m "$csv" | cut -f1) MiB)"
  else
    echo "generating $csv"
    "$venv/bin/python" "$peer" generate --trials "$TRIALS" --seed "$SEED" --order "$order" --out "$csv"
  fi
  echo
  echo "## rows in $order order"
  "$venv/bin/python" "$peer" bench --bin "$BIN" --csv "$csv" --repeat "$REPEAT" \
    --command "scripts/bench-analysis-peer.sh $BIN $TRIALS $REPEAT"
done
# The order must not change a number: the two files hold the same rows.
for order in export sorted; do
  "$BIN" analyze --format json "target/bench-analysis/trials-$TRIALS-seed$SEED-$order-v1.csv" \
    >"target/bench-analysis/analyze-$TRIALS-$order.json"
done
if cmp -s "target/bench-analysis/analyze-$TRIALS-export.json" "target/bench-analysis/analyze-$TRIALS-sorted.json"; then
  echo "the JSON of both orders is identical, byte for byte"
else
  echo "the JSON differs between the orders:" >&2
  diff "target/bench-analysis/analyze-$TRIALS-export.json" "target/bench-analysis/analyze-$TRIALS-sorted.json" | head -20 >&2
  exit 1
fi
