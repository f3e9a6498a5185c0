#!/usr/bin/env bash
# A restart under load: PARTICIPANTS simulated participants at human pace
# (`diaphane bench soak`) against the release server on the demo study; at KILL_AT s the
# server is killed with SIGKILL and a new one started at once on the same port and
# database. Reports, per backend:
#   - warm:    the new process's start to /healthz answering 200 (plans computed);
#   - resumed: /healthz's 200 to the first trial acknowledged by the new process;
#   - gap:     the longest time without an acknowledged trial around the restart;
#   - RSS:     the old process's RSS just before the kill, and the new one's peak;
#   - acknowledged against stored trials (every acknowledged trial stored once).
# A benchmark for docs/benchmarks.md (issue 33's targets: warm within 5 s, resumed
# within 2 s, peak RSS within 1.5x of warm), not a test: client and server share this
# machine's cores.
#
#   scripts/bench-restart.sh [PARTICIPANTS] [KILL_AT] [SECONDS] [BACKENDS]
#                            (defaults: 200 15 45 "sqlite postgres")
set -euo pipefail
PARTICIPANTS=${1:-200}
KILL_AT=${2:-15}
SECONDS_=${3:-45}
BACKENDS=${4:-sqlite postgres}
cd "$(dirname "$0")/.."
. scripts/lib/backend.sh
# An aborted run kills its server outright, as the run itself does.
STOP_SIGNAL=KILL
release_run restart
now() { date +%s.%N; }
rss_kib() { awk -v k="$2" '$1 == k {print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }

for backend in $BACKENDS; do
  backend_database "$backend" "$tmp" restart
  "$BIN" study import studies/demo --database "$db" >/dev/null
  "$BIN" study open demo --prerender --database "$db" --cache "$cache" >/dev/null
  port=$((20000 + RANDOM % 20000))
  start_server() {
    RUST_LOG=warn "$BIN" serve --addr "127.0.0.1:$port" --database "$db" --cache "$cache" 2>>"$out/server-$backend.log" &
    server=$!
  }
  : >"$out/server-$backend.log"
  start_server
  until curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null 2>&1; do sleep 0.1; done
  acks="$out/acks-$backend.txt"
  echo "== $backend: $PARTICIPANTS participants for $SECONDS_ s, SIGKILL at $KILL_AT s"
  RUST_LOG=error "$BIN" bench soak --url "http://127.0.0.1:$port" --study demo \
    --participants "$PARTICIPANTS" --seconds "$SECONDS_" --database "$db" --label "$backend" \
    --ack-log "$acks" --json "$out/soak-$backend.json" >"$out/soak-$backend.md" &
  soak=$!
  sleep "$KILL_AT"
  warm_rss=$(rss_kib "$server" VmRSS:)
  t_kill=$(now)
  kill -9 "$server"; wait "$server" 2>/dev/null || true
  start_server
  t_start=$(now)
  # The new process's peak RSS, sampled while the soak runs (VmHWM is the kernel's).
  ( while kill -0 "$server" 2>/dev/null; do rss_kib "$server" VmHWM: >"$out/peak-$backend.txt"; sleep 0.5; done ) &
  sampler=$!
  until [ "$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$port/healthz")" = 200 ]; do sleep 0.05; done
  t_healthy=$(now)
  wait "$soak"
  kill "$sampler" 2>/dev/null || true
  peak_rss=$(cat "$out/peak-$backend.txt" 2>/dev/null || echo 0)
  kill "$server"; wait "$server" 2>/dev/null || true; server=""
  python3 - "$acks" "$t_kill" "$t_start" "$t_healthy" "$warm_rss" "$peak_rss" "$out/soak-$backend.json" "$backend" <<'EOF'
import json, sys
acks_file, t_kill, t_start, t_healthy, warm, peak, report, backend = sys.argv[1:]
t_kill, t_start, t_healthy = float(t_kill), float(t_start), float(t_healthy)
acks = sorted(float(l) for l in open(acks_file) if l.strip())
after = [a for a in acks if a > t_start]
first = after[0] if after else float("nan")
around = [a for a in acks if t_kill - 10 <= a <= (first if after else t_kill) + 10]
gap = max((b - a for a, b in zip(around, around[1:])), default=float("nan"))
r = json.load(open(report))
warm, peak = int(warm) / 1024, int(peak) / 1024
print(f"| {backend} | {r['participants_at_once']} | {t_healthy - t_start:.2f} | {first - t_healthy:+.2f} | "
      f"{first - t_kill:.2f} | {gap:.2f} | {warm:.0f} | {peak:.0f} ({peak / warm:.2f}x) | "
      f"{r['trials_acknowledged']} / {r['trials_stored']} |")
EOF
  echo "(columns: backend | participants | warm s (start → healthz 200) | resumed s (healthz 200 → first ack) |"
  echo " kill → first ack s | longest gap between acks s | RSS before kill MiB | new peak RSS MiB | acked / stored)"
  echo "server log at warn or above: $(wc -l <"$out/server-$backend.log") lines; the last 3:"
  tail -3 "$out/server-$backend.log"
  stop_backend "$tmp"
done
