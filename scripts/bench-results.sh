#!/usr/bin/env bash
# The dashboard's results page for a study of TRIALS trials, on SQLite (a file in a temp
# dir, WAL, synchronous = FULL) and on a throwaway PostgreSQL cluster with its default
# durability: `diaphane bench results` fills each through the trial path, then times
# the gather from the store, the statistics and the whole page (GET, logged in),
# REPEAT times each. A benchmark (docs/benchmarks.md), not a test. JSON of each run in
# out/bench-results/.
#
#   [BACKENDS="sqlite postgres"] [SQLITE_TRIALS=N] scripts/bench-results.sh [BIN] [TRIALS] [REPEAT]
set -euo pipefail
BIN=${1:-target/release/diaphane}
TRIALS=${2:-1000000}
REPEAT=${3:-3}
cd "$(dirname "$0")/.."
[ -x "$BIN" ] || { echo "no executable $BIN (cargo build --release first)" >&2; exit 1; }
. scripts/lib/throwaway-postgres.sh
mkdir -p "$tmp/sqlite" out/bench-results && chmod 777 "$tmp/sqlite"
# The gather's statement is slow on purpose here: sqlx's warnings about it are not news.
export RUST_LOG=warn,sqlx=error
# BACKENDS: which to run (default both); SQLITE_TRIALS: another size for SQLite.
for backend in ${BACKENDS:-sqlite postgres}; do
  case $backend in
    sqlite) db=sqlite://"$tmp"/sqlite/results.db; n=${SQLITE_TRIALS:-$TRIALS} ;;
    postgres) db=postgres://postgres@127.0.0.1:"$port"/postgres; n=$TRIALS ;;
    *) echo "unknown backend $backend" >&2; exit 1 ;;
  esac
  "$BIN" bench results --database "$db" --trials "$n" --repeat "$REPEAT" \
    --json "out/bench-results/$backend.json"
done
