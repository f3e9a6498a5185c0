#!/usr/bin/env bash
# Where Postgres ingestion spends its time: one `diaphane bench ingest` run on a
# throwaway PostgreSQL cluster at its default durability, with Postgres logging every
# statement slower than 20 ms (and its checkpoints and autovacuum runs) and `top`
# sampling CPU per command each second. Then a summary: CPU per command while wrk ran
# (closed loop) or over the run (open loop), the WAL files before and after, and the
# slow statements per second. A benchmark aid (docs/benchmarks.md), not a test.
#
#   scripts/bench-ingest-postgres-trace.sh [BIN] closed [CONCURRENCY] [SECONDS] ["SETTING = VALUE"]
#   scripts/bench-ingest-postgres-trace.sh [BIN] open   [PARTICIPANTS] [SECONDS] ["SETTING = VALUE"]
#
# The optional setting is applied with ALTER SYSTEM first (e.g. "plan_cache_mode =
# force_generic_plan"), to measure what it changes.
set -euo pipefail
BIN=${1:-target/release/diaphane}
MODE=${2:-open}
CONCURRENCY=${3:-$([ "$MODE" = open ] && echo 1000 || echo 100)}
SECONDS_=${4:-$([ "$MODE" = open ] && echo 20 || echo 8)}
SETTING=${5:-}
cd "$(dirname "$0")/.."
[ -x "$BIN" ] || { echo "no executable $BIN (cargo build --release first)" >&2; exit 1; }
command -v wrk >/dev/null || [ "$MODE" = open ] || { echo "wrk is missing (scripts/bench-ingest.sh installs it)" >&2; exit 1; }
ulimit -n 8192 2>/dev/null || true
. scripts/lib/throwaway-postgres.sh
psql() { as_pg "$pg_bin/psql" -h 127.0.0.1 -p "$port" -U postgres -qAt "$@"; }
settings=("log_min_duration_statement = 20" "log_checkpoints = on" "log_autovacuum_min_duration = 0")
[ -n "$SETTING" ] && settings+=("$SETTING")
for s in "${settings[@]}"; do psql -c "ALTER SYSTEM SET $s"; done
psql -c "SELECT pg_reload_conf()" >/dev/null
export RUST_LOG=warn,sqlx=error
wal_before=$(psql -c "SELECT count(*) FROM pg_ls_waldir()")
top -b -d 1 -w 200 > "$tmp/top.log" &
top_pid=$!
trap 'kill $top_pid 2>/dev/null || true; stop_postgres' EXIT
url=postgres://postgres@127.0.0.1:$port/postgres
if [ "$MODE" = open ]; then
  "$BIN" bench ingest --database "$url" --seconds "$SECONDS_" --concurrency "$CONCURRENCY" --open-loop 2 | grep '^|'
else
  "$BIN" bench ingest --database "$url" --seconds "$SECONDS_" --concurrency "$CONCURRENCY" --repeat 1 | grep '^|'
fi
kill $top_pid 2>/dev/null || true
echo "WAL files: $wal_before before, $(psql -c "SELECT count(*) FROM pg_ls_waldir()") after"
echo "settings: ${settings[*]}"
python3 - "$tmp/top.log" "$tmp/pg.log" "$MODE" <<'PY'
import collections, re, sys
top, log, mode = sys.argv[1:]
samples = []
for block in open(top).read().split("top - ")[1:]:
    lines = block.split("\n")
    head = next((i for i, l in enumerate(lines) if "PID USER" in l), None)
    idle = re.search(r"([\d.]+) id,", block)
    if head is None or idle is None:
        continue
    cpu = collections.Counter()
    for l in lines[head + 1:]:
        f = l.split()
        if len(f) >= 12:
            cpu[f[11]] += float(f[8])
    cpu["(idle, of both cores)"] = float(idle.group(1))
    samples.append(cpu)
# Closed loop: the seconds wrk was busy sending (its first seconds load the request file);
# open loop: the seconds Postgres worked.
if mode == "closed":
    busy = [c for c in samples if 0 < c.get("wrk", 0) < 50]
else:
    busy = [c for c in samples if c.get("postgres", 0) > 5]
print(f"CPU % of one core per command, over {len(busy)} one-second samples (min–max, median):")
for name in ["postgres", "diaphane", "wrk", "(idle, of both cores)"]:
    v = sorted(c.get(name, 0.0) for c in busy)
    if v and v[-1] > 0:
        print(f"  {name}: {v[0]:.0f}–{v[-1]:.0f}, median {v[len(v) // 2]:.0f}")
text = open(log).read()
for what in ["checkpoint starting", "automatic vacuum", "automatic analyze"]:
    print(f"{what}: {text.count(what)}")
slow = re.findall(r"^\S+ (\d\d:\d\d:\d\d)\.\d+ UTC \[\d+\] LOG:  duration: ([\d.]+) ms  (\w+)", text, re.M)
print(f"statements over 20 ms: {len(slow)}")
per_second = collections.defaultdict(list)
for second, ms, kind in slow:
    per_second[second].append(float(ms))
for second in sorted(per_second):
    v = per_second[second]
    print(f"  {second}: {len(v)}, {min(v):.0f}–{max(v):.0f} ms")
PY
