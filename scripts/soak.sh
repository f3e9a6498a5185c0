#!/usr/bin/env bash
# A long session at human pace: 1,000 simulated participants (a trial every 2–5 s each)
# for 10 minutes against the release server, on SQLite and then on Postgres (a throwaway
# cluster). Reports acknowledged and stored trials, p50/p99 latency, the 5xx count, the
# server's peak RSS and open file descriptors (`diaphane bench soak`). A benchmark for
# docs/benchmarks.md, not a test: client and server share this machine's cores.
#
#   scripts/soak.sh [PARTICIPANTS] [SECONDS] [BACKENDS]      (defaults: 1000 600 "sqlite postgres")
set -euo pipefail
PARTICIPANTS=${1:-1000}
SECONDS_=${2:-600}
BACKENDS=${3:-sqlite postgres}
cd "$(dirname "$0")/.."
. scripts/lib/backend.sh
release_run soak

for backend in $BACKENDS; do
  backend_database "$backend" "$tmp" soak
  "$BIN" study import studies/demo --database "$db" >/dev/null
  "$BIN" study open demo --prerender --database "$db" --cache "$cache" >/dev/null
  port=$((20000 + RANDOM % 20000))
  RUST_LOG=warn "$BIN" serve --addr "127.0.0.1:$port" --database "$db" --cache "$cache" 2>"$out/server-$backend.log" &
  server=$!
  until curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null 2>&1; do sleep 0.2; done
  echo "== $backend: $PARTICIPANTS participants for $SECONDS_ s; server pid $server"
  RUST_LOG=warn "$BIN" bench soak --url "http://127.0.0.1:$port" --study demo \
    --participants "$PARTICIPANTS" --seconds "$SECONDS_" --server-pid "$server" \
    --database "$db" --label "$backend" --json "$out/soak-$backend.json"
  kill "$server"; wait "$server" 2>/dev/null || true; server=""
  echo "server log at warn or above ($(wc -l <"$out/server-$backend.log") lines; the last 5):"
  tail -5 "$out/server-$backend.log"
  stop_backend "$tmp"
done
