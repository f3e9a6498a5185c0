#!/usr/bin/env bash
# The renderer on a real GPU: one short, prepared run for a device machine (no network,
# no Rust toolchain needed there). Two steps:
#
#   scripts/bench-gpu.sh prepare      # here: release build, stripped, into target/bench-gpu/
#   scripts/bench-gpu.sh run [OUT]    # there: writes OUT/ (default target/bench-gpu/out)
#
# `run` records the card (nvidia-smi) and wgpu's adapters, builds the 1.2M-triangle
# benchmark model from models/src (diaphane models build, no download), then renders
# every catalogue model and that one at 1024² in both paths: depth peeling (per layer:
# 1 + 2L geometry passes) and fragment lists (one-pass for bench render's classic
# scene: one geometry pass and one compute pass), and the 1.2M-triangle model again at
# a budget of 8 layers. Everything lands in OUT/bench-gpu.json and .md, and
# OUT/summary.txt says the one-pass GPU time (timestamp queries: collect + composite)
# of the 1M-triangle, 8-layer 1024² case against the 2 ms target, and the studio's
# frames a second at 512² for every shipped model (`bench studio`) against 60.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-run}
dir=target/bench-gpu
case "$mode" in
prepare)
  cargo build --release --locked -p diaphane
  mkdir -p "$dir"
  # Without debug info the executable fits what a device run carries (64 MiB).
  strip --strip-debug -o "$dir/diaphane" target/release/diaphane
  ls -la "$dir/diaphane"
  echo "now: run with carry [\"$dir\"]: scripts/bench-gpu.sh run \"\$OUT\""
  ;;
run)
  OUT=${2:-${OUT:-$dir/out}}
  BIN=$dir/diaphane
  [ -x "$BIN" ] || BIN=target/release/diaphane
  [ -x "$BIN" ] || { echo "no executable: scripts/bench-gpu.sh prepare first" >&2; exit 1; }
  mkdir -p "$OUT"
  { nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>/dev/null || echo "no nvidia-smi"; } > "$OUT/gpu.txt"
  "$BIN" adapters > "$OUT/adapters.txt" 2>&1 || true
  cat "$OUT/gpu.txt" "$OUT/adapters.txt"
  # The generated models (the HIV protease is not committed) and the 1.2M-triangle one.
  "$BIN" models build > "$OUT/models.txt" 2>&1
  "$BIN" models build --catalogue models/bench-catalogue.json --all >> "$OUT/models.txt" 2>&1
  models=$(ls models/*.obj | paste -sd, -)
  "$BIN" bench render --models "$models" --sizes 1024 --repeat 10 \
    --strategies depth-peeling,fragment-list --json "$OUT/bench-gpu.json" > "$OUT/bench-gpu.md" 2> "$OUT/bench-gpu.log"
  "$BIN" bench render --models models/hiv-protease-1m.obj --sizes 1024 --repeat 20 --max-layers 8 \
    --strategies depth-peeling,fragment-list --json "$OUT/bench-gpu-1m-8.json" > "$OUT/bench-gpu-1m-8.md" 2>> "$OUT/bench-gpu.log"
  # The studio: frames a second through the server's render worker (one in flight, a
  # new yaw each), at 512² for every shipped model in classic (the one-pass path) and
  # ghosting (per layer); the target is >= 60 frames/s at 512² in classic.
  shipped=$(ls models/*.obj | grep -v -- '-1m\.obj$' | paste -sd, -)
  "$BIN" bench studio --models "$shipped" --methods classic,ghosting --sizes 512 --frames 120 \
    --json "$OUT/bench-studio.json" > "$OUT/bench-studio.md" 2>> "$OUT/bench-gpu.log"
  python3 - "$OUT" <<'PY' | tee -a "$OUT/summary.txt"
import json, sys
out = sys.argv[1]
for c in json.load(open(f"{out}/bench-studio.json")):
    verdict = "" if c["method"] != "classic" else (" (target >= 60: met)" if c["frames_per_s"] >= 60 else " (target >= 60: NOT met)")
    print(f"studio {c['model']} {c['side']}^2 {c['method']}: {c['frames_per_s']:.0f} frames/s, p50 {c['p50_ms']:.1f} ms{verdict}")
PY
  python3 - "$OUT" <<'PY' | tee -a "$OUT/summary.txt"
import json, sys
out = sys.argv[1]
gpu = open(f"{out}/gpu.txt").read().strip()
for c in json.load(open(f"{out}/bench-gpu-1m-8.json")):
    if c.get("gpu_one_pass_ms") is None and c.get("gpu_peel_ms") is None:
        print(f"{gpu}: {c['model']} {c['strategy']}: no GPU timestamps on this adapter, wall {c['total_ms']:.2f} ms")
        continue
    g = sum(v or 0 for k, v in c.items() if k.startswith("gpu_"))
    verdict = "" if c["path"] != "one-pass" else (" (target <= 2 ms: met)" if g <= 2 else " (target <= 2 ms: NOT met)")
    print(f"{gpu}: {c['model']} {c['size']}^2 {c['strategy']} {c['path']}, {c['layers']} layers: "
          f"GPU {g:.2f} ms, wall {c['total_ms']:.2f} ms{verdict}")
PY
  ;;
*)
  echo "usage: scripts/bench-gpu.sh prepare | run [OUT]" >&2
  exit 2
  ;;
esac
