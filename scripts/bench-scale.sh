#!/usr/bin/env bash
# Prerendering a study of ≥ 500 stimuli in the web process and through the render jobs,
# with 1 and with 2 `diaphane worker` processes, on a throwaway PostgreSQL cluster with
# the study database's stimulus store. Prints stimuli per second for each and the
# queue's overhead per job (jobs with 1 worker against rendering in-process). A
# benchmark (docs/benchmarks.md), not a test.
#
# The study is generated from a recipe of 3 views × 4 models at 512² (the demo's size)
# with 10 label pairs per view, scenes that cannot be made fair skipped (kept in
# target/bench-scale/ and reused). ENGINE is "gpu" (the
# default adapter: a GPU, or lavapipe without one) or "reference" (the CPU ray caster).
#
#   scripts/bench-scale.sh [BIN] [ENGINE]
set -euo pipefail
BIN=${1:-target/release/diaphane}
ENGINE=${2:-gpu}
cd "$(dirname "$0")/.."
[ -x "$BIN" ] || { echo "no executable $BIN (cargo build --release first)" >&2; exit 1; }
engine=(); [ "$ENGINE" = reference ] && engine=(--reference)
. scripts/lib/throwaway-postgres.sh
db=postgres://postgres@127.0.0.1:$port/postgres
export RUST_LOG=warn
pkg=target/bench-scale/study
if [ ! -s "$pkg/study.json" ]; then
  mkdir -p target/bench-scale
  cat > target/bench-scale/recipe.json <<'JSON'
{
  "slug": "scale",
  "title": "Diaphane scale benchmark",
  "models": ["models/gramicidin.obj", "models/adr1.obj", "models/adk.obj", "models/hiv-protease.obj"],
  "views": 3,
  "gauges": 4,
  "label_pairs": 10,
  "seed": 2018,
  "size": [512, 512],
  "methods": ["labels-over", "classic", "ghosting", "opaque"],
  "zoom": 1.0,
  "practice_model": "models/bunny.obj",
  "attention_checks": 1,
  "text_task": "thesis"
}
JSON
  "$BIN" generate --recipe target/bench-scale/recipe.json --out "$pkg" --force --skip-unfair >/dev/null
fi
"$BIN" study import "$pkg" --database "$db" >/dev/null
psql=("$pg_bin/psql" -h 127.0.0.1 -p "$port" -U postgres -d postgres -qAt)
clear_store() { "${psql[@]}" -c "DELETE FROM stored_stimuli; DELETE FROM render_jobs;"; }
now() { date +%s.%N; }
echo "machine: nproc $(nproc), $(uname -m), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1 /proc/loadavg); engine $ENGINE"

# In the process: `study prerender` with the database's store (the strategy
# measurement first, kept in the database for the workers too).
"$BIN" study prerender scale --database "$db" --cache "$tmp/calibrate" "${engine[@]}" >/dev/null
clear_store
t0=$(now)
out=$("$BIN" study prerender scale --database "$db" --cache "$tmp/local" --stimulus-store postgres "${engine[@]}")
t_local=$(echo "$(now) - $t0" | bc)
n=$(echo "$out" | tail -1 | cut -d' ' -f1)
echo "in-process: $n stimuli in $t_local s"
[ "$n" -ge 500 ] || { echo "the study has $n stimuli, fewer than 500" >&2; exit 1; }

declare -A took
for workers in 1 2; do
  clear_store
  pids=()
  for i in $(seq 1 "$workers"); do
    "$BIN" worker --database "$db" --stimulus-store postgres --cache "$tmp/w$workers-$i" "${engine[@]}" \
      --id "w$i" 2>"$tmp/w$workers-$i.log" &
    pids+=($!)
  done
  sleep 2 # the workers' engines start before the clock does
  t0=$(now)
  "$BIN" study prerender scale --through-jobs --database "$db" --stimulus-store postgres >/dev/null
  took[$workers]=$(echo "$(now) - $t0" | bc)
  kill "${pids[@]}"; wait "${pids[@]}" 2>/dev/null || true
  per=$("${psql[@]}" -c "SELECT worker, COUNT(*) FROM render_jobs GROUP BY worker ORDER BY worker" | tr '\n' ' ')
  renders=$("${psql[@]}" -c "SELECT SUM(renders) FROM render_jobs")
  echo "$workers worker(s): $n stimuli in ${took[$workers]} s; jobs per worker: $per; renders $renders"
done

rate() { echo "scale=1; $n / $1" | bc; }
echo
echo "| how | stimuli | s | stimuli/s |"
echo "|---|---:|---:|---:|"
secs() { printf '%.1f' "$1"; }
echo "| in the process (study prerender) | $n | $(secs "$t_local") | $(rate "$t_local") |"
echo "| 1 worker (render jobs) | $n | $(secs "${took[1]}") | $(rate "${took[1]}") |"
echo "| 2 workers (render jobs) | $n | $(secs "${took[2]}") | $(rate "${took[2]}") |"
echo
echo "queue overhead per job (1 worker against in-process): $(echo "scale=1; (${took[1]} - $t_local) * 1000 / $n" | bc) ms"
echo "2 workers against 1: $(echo "scale=2; ${took[1]} / ${took[2]}" | bc)×"
