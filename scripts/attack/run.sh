#!/usr/bin/env bash
# The reproductions of issue 16's findings (docs/study-server.md, Limits and Security):
# uploads around 2 MiB and invalid packages, NUL in every kind of text, smaller
# findings, stalled clients, and a package of many methods, against a fresh release
# server with the demo study. Python's standard library only. A check to run by hand,
# not CI: the stall step holds over a thousand sockets for a minute.
#
#   scripts/attack/run.sh [sqlite|postgres]
set -euo pipefail
BACKEND=${1:-sqlite}
cd "$(dirname "$0")/../.."
BIN=$PWD/target/release/diaphane
[ -x "$BIN" ] || cargo build --release --locked -p diaphane
ulimit -n "$(ulimit -Hn)"
tmp=$(mktemp -d); chmod 755 "$tmp"
. scripts/lib/backend.sh
# The server, the cluster and $tmp go on exit, as after a release run.
trap release_run_cleanup EXIT
backend_database "$BACKEND" "$tmp" attack
"$BIN" study import studies/demo --database "$db" >/dev/null
"$BIN" study open demo --database "$db" >/dev/null
printf '%s\n' 'r16 password 123456' | "$BIN" admin create --email a@x.org --password-stdin --database "$db" >/dev/null
export DIAPHANE_PORT=$((20000 + RANDOM % 20000))
RUST_LOG=warn "$BIN" serve --addr "127.0.0.1:$DIAPHANE_PORT" --database "$db" --cache "$tmp/stimuli" 2>"$tmp/server.log" &
server=$!
until curl -fsS "http://127.0.0.1:$DIAPHANE_PORT/healthz" >/dev/null 2>&1; do sleep 0.2; done
py=/usr/bin/python3
echo "== $BACKEND: uploads and packages";   $py scripts/attack/upload.py
echo "== $BACKEND: NUL and smaller findings"; $py scripts/attack/nul.py "$DIAPHANE_PORT"
echo "== $BACKEND: many methods";           $py scripts/attack/methods.py 1000
echo "== $BACKEND: 1030 stalled bodies, 100 unfinished headers, 100 idle connections"
$py scripts/attack/stall.py "$DIAPHANE_PORT" 1030 100 100 40
