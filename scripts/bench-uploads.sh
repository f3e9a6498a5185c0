#!/usr/bin/env bash
# Models of one's own: what reading an upload costs. `diaphane models add` (the same
# inspect-and-store as the dashboard's upload) on the shipped models and on synthetic
# files at the upload limits, each into a fresh SQLite database and model root, timed
# end to end (process start, parse, hash, write, record); and how soon the server
# answers 413 to a 200 MB upload (refused as it passes 64 MiB, not after reading it).
# A benchmark for docs/benchmarks.md, not a test.
#
#   scripts/bench-uploads.sh [PROFILE]   (default: release)
set -euo pipefail
PROFILE=${1:-release}
cd "$(dirname "$0")/.."
cargo build --locked -p diaphane --profile "$PROFILE"
dir=$([ "$PROFILE" = dev ] && echo debug || echo "$PROFILE")
BIN=$PWD/target/$dir/diaphane
make -s models >/dev/null
tmp=$(mktemp -d)
server=""
cleanup() {
  # `|| true`: under set -e a failed kill or wait would skip the rm (as in
  # scripts/lib/backend.sh's release_run_cleanup).
  if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT
db="sqlite://$tmp/bench.db"
echo "bench passphrase of some length" | "$BIN" admin create --email admin@example.org --password-stdin --database "$db" >/dev/null
mkdir -p "$tmp/root/models"
# A grid of n×n vertices, 2(n−1)² triangles: 1415² ≈ 2 M vertices, 4 M triangles, ~110 MB
# is past the byte limit; 1000² (1 M vertices, 2 M triangles, ~56 MB) is under it.
grid() {
  awk -v n="$1" 'BEGIN {
    for (j = 0; j < n; j++) for (i = 0; i < n; i++) printf "v %d %d %.4f\n", i, j, sin(i / 9) * cos(j / 7);
    for (j = 0; j < n - 1; j++) for (i = 1; i < n; i++) {
      a = j * n + i; printf "f %d %d %d\nf %d %d %d\n", a, a + 1, a + n, a + 1, a + n + 1, a + n;
    }
  }'
}
grid 1000 > "$tmp/grid-1000.obj"
printf "%-22s %10s %12s %10s\n" model bytes triangles seconds
for f in models/bunny.obj models/adk.obj models/hiv-protease.obj "$tmp/grid-1000.obj"; do
  name=$(basename "$f" .obj)
  start=$(date +%s.%N)
  out=$("$BIN" models add "$f" --name "$name" --model-root "$tmp/root" --database "$db")
  end=$(date +%s.%N)
  tris=$(echo "$out" | sed -n 's/.* \([0-9]*\) triangles.*/\1/p')
  printf "%-22s %10d %12s %10.2f\n" "$name" "$(stat -c %s "$f")" "$tris" "$(echo "$end - $start" | bc)"
done
# 200 MB of faces against the running server's upload route.
port=$((20000 + RANDOM % 20000))
"$BIN" serve --database "$db" --model-root "$tmp/root" --cache "$tmp/stimuli" --reference --addr "127.0.0.1:$port" >"$tmp/serve.log" 2>&1 &
server=$!
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
jar="$tmp/jar"
login=$(curl -s -c "$jar" "http://127.0.0.1:$port/admin/login")
token=$(echo "$login" | sed -n 's/.*name="csrf" value="\([^"]*\)".*/\1/p' | head -1)
curl -s -b "$jar" -c "$jar" -o /dev/null --data-urlencode "csrf=$token" \
  --data-urlencode "email=admin@example.org" --data-urlencode "password=bench passphrase of some length" \
  "http://127.0.0.1:$port/admin/login"
page=$(curl -s -b "$jar" "http://127.0.0.1:$port/admin/models")
csrf=$(echo "$page" | sed -n 's/.*name="csrf" value="\([^"]*\)".*/\1/p' | head -1)
{ printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\n'; yes 'f 1 2 3' | head -c 209715200 || true; } > "$tmp/200mb.obj"
result=$(curl -s -b "$jar" -o "$tmp/answer" -w "%{http_code} %{time_total} %{size_upload}" \
  -F "csrf=$csrf" -F "name=huge" -F "model=@$tmp/200mb.obj" "http://127.0.0.1:$port/admin/models" || true)
read -r code secs sent <<<"$result"
printf "200 MB upload: HTTP %s after %.2f s, %d MB sent of %d MB\n" "$code" "$secs" "$((sent / 1000000))" "$(( $(stat -c %s "$tmp/200mb.obj") / 1000000 ))"
