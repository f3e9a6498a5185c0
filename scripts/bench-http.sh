#!/usr/bin/env bash
# The cached stimulus GET against its ceiling: the same PNG served by nginx as a static
# file. A benchmark (docs/benchmarks.md), not a test. Needs wrk and nginx-light (installed
# here if missing, as root or with sudo). The load generator shares the machine's cores
# with the server it measures; both servers are measured the same way.
#
#   scripts/bench-http.sh [BIN] [SECONDS] [CONNECTIONS]
set -euo pipefail
BIN=${1:-target/release/diaphane}
SECONDS_=${2:-10}
CONNECTIONS=${3:-64}
cd "$(dirname "$0")/.."
for p in wrk nginx-light; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="${missing:-} $p"
done
if [ -n "${missing:-}" ]; then
  sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq $missing
fi
tmp=$(mktemp -d)
trap 'kill ${server:-} 2>/dev/null; [ -f "$tmp/nginx.pid" ] && kill "$(cat "$tmp/nginx.pid")" 2>/dev/null; rm -rf "$tmp"' EXIT
db="sqlite://$tmp/bench.db"
port=$((20000 + RANDOM % 20000)); static=$((port + 1))
"$BIN" study import studies/demo --database "$db" >/dev/null
"$BIN" study open demo --database "$db" >/dev/null
RUST_LOG=warn "$BIN" serve --addr "127.0.0.1:$port" --database "$db" --cache "$tmp/stimuli" &
server=$!
until curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null 2>&1; do sleep 0.2; done
# A participant's first test stimulus (a protein, not the practice bunny), rendered once
# into the cache.
token=$(curl -fsS "http://127.0.0.1:$port/s/demo?pid=bench" | grep -o 'data-token="[0-9a-f]*"' | cut -d'"' -f2)
hash=$(curl -fsS "http://127.0.0.1:$port/api/p/$token" | python3 -c 'import json,sys; print([t for t in json.load(sys.stdin)["trials"] if not t["practice"]][0]["stimulus"].split("/")[-1])')
until curl -fsS -o "$tmp/first.png" "http://127.0.0.1:$port/stimuli/$hash"; do sleep 1; done
size=$(stat -c %s "$tmp/first.png")
mkdir -p "$tmp/www" && cp "$tmp/first.png" "$tmp/www/$hash"
# nginx's workers run as another user: let them read the file.
chmod 755 "$tmp" "$tmp/www" && chmod 644 "$tmp/www/$hash"
cat > "$tmp/nginx.conf" <<CONF
worker_processes auto;
pid $tmp/nginx.pid;
error_log $tmp/nginx-error.log;
events { worker_connections 1024; }
http {
  access_log off;
  sendfile on;
  types { image/png png; }
  server { listen 127.0.0.1:$static; root $tmp/www; location / { default_type image/png; } }
}
CONF
nginx -c "$tmp/nginx.conf" -p "$tmp"
sleep 0.5
echo "stimulus: $size bytes; wrk -t2 -c$CONNECTIONS -d${SECONDS_}s; $(nproc) cores; server binary: $BIN"
for url in "http://127.0.0.1:$port/stimuli/$hash" "http://127.0.0.1:$static/$hash"; do
  echo "== $url"
  wrk -t2 -c"$CONNECTIONS" -d"${SECONDS_}s" --latency "$url" | grep -E "Requests/sec|Transfer/sec|50%|99%|Non-2xx|Socket errors"
done
