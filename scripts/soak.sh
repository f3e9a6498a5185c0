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
cargo build --release --locked -p diaphane
BIN=$PWD/target/release/diaphane
out=$PWD/out/soak
mkdir -p "$out"
# The server and the client each hold a connection per participant.
ulimit -n "$(ulimit -Hn)"
# The demo's stimuli, rendered once and shared by both runs, so that the session
# measures trials rather than the first renders.
cache=$PWD/target/soak-stimuli
tmp=$(mktemp -d)
chmod 755 "$tmp"
cleanup() {
  [ -n "${server:-}" ] && kill "$server" 2>/dev/null && wait "$server" 2>/dev/null
  if [ -d "$tmp/pg/data" ]; then as_postgres "$pg_bin/pg_ctl" -D "$tmp/pg/data" -m immediate stop >/dev/null 2>&1 || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT
as_postgres() { if [ "$(id -u)" -eq 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi; }
pg_bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)

for backend in $BACKENDS; do
  case $backend in
    sqlite) db="sqlite://$tmp/soak.db" ;;
    postgres)
      [ -n "$pg_bin" ] || { echo "no PostgreSQL server binaries (apt-get install postgresql-15)"; exit 1; }
      mkdir -p "$tmp/pg"
      [ "$(id -u)" -eq 0 ] && chown postgres:postgres "$tmp/pg"
      pg_port=$((40000 + RANDOM % 20000))
      as_postgres "$pg_bin/initdb" -D "$tmp/pg/data" -A trust -U postgres -E UTF8 >/dev/null
      # Postgres's default of 100 connections is above the server's pool.
      as_postgres "$pg_bin/pg_ctl" -D "$tmp/pg/data" -l "$tmp/pg/log" -w \
        -o "-k $tmp/pg -p $pg_port -c listen_addresses=127.0.0.1" start >/dev/null
      db="postgres://postgres@127.0.0.1:$pg_port/postgres" ;;
    *) echo "unknown backend $backend (sqlite or postgres)"; exit 1 ;;
  esac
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
  if [ "$backend" = postgres ]; then
    as_postgres "$pg_bin/pg_ctl" -D "$tmp/pg/data" -m fast stop >/dev/null
    rm -rf "$tmp/pg"
  fi
done
