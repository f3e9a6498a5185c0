#!/usr/bin/env bash
# Trial ingestion against each database's own insert ceiling: `diaphane bench ingest` on
# SQLite (a file in a temp dir) and on a throwaway PostgreSQL 15 cluster with its default
# durability (fsync on, synchronous_commit on; unlike the tests' cluster, which runs with
# fsync off). A benchmark (docs/benchmarks.md), not a test. Needs wrk (installed here if
# missing, as root or with sudo). The load generator shares the machine's cores with the
# server it measures.
#
# Then, on each database, an open-loop run: 1,000 participants each posting one trial
# every 2 s for OPEN_SECONDS (latency counted from when each post was due).
#
#   scripts/bench-ingest.sh [BIN] [SECONDS] [CONCURRENCY] [REPEAT] [OPEN_SECONDS]
set -euo pipefail
BIN=${1:-target/release/diaphane}
SECONDS_=${2:-10}
CONCURRENCY=${3:-1,100,1000}
REPEAT=${4:-3}
OPEN_SECONDS=${5:-20}
cd "$(dirname "$0")/.."
if ! dpkg-query -W -f='${Status}' wrk 2>/dev/null | grep -q "install ok installed"; then
  sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq wrk
fi
# 1000 connections need as many file descriptors, twice (wrk's and the server's).
ulimit -n 8192 2>/dev/null || true
. scripts/lib/throwaway-postgres.sh
mkdir -p "$tmp/sqlite" && chmod 777 "$tmp/sqlite"
# sqlx's slow-statement warnings are the ceiling's own queueing, not news.
export RUST_LOG=warn,sqlx=error
"$pg_bin/createdb" -h 127.0.0.1 -p "$port" -U postgres open_loop
# Each run imports the study, so each gets a database of its own.
for db in sqlite://"$tmp"/sqlite/{closed,open}.db postgres://postgres@127.0.0.1:"$port"/{postgres,open_loop}; do
  case $db in
    */open.db | */open_loop) "$BIN" bench ingest --database "$db" --seconds "$OPEN_SECONDS" --concurrency 1000 --open-loop 2 ;;
    *) "$BIN" bench ingest --database "$db" --seconds "$SECONDS_" --concurrency "$CONCURRENCY" --repeat "$REPEAT" ;;
  esac
done
