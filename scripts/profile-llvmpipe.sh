#!/usr/bin/env bash
# Where a steady `bench render` frame spends its CPU time on lavapipe (llvmpipe).
#
#   scripts/profile-llvmpipe.sh [BIN] [MODEL] [SIZE] [SECONDS]
#   (defaults: target/release/diaphane models/bunny.obj 512 3)
#
# llvmpipe compiles shaders to machine code at run time, so perf sees them only as
# anonymous executable mappings ("[JIT]"), with no symbols. This script runs the
# benchmark long enough to reach steady frames, samples it with perf's software clock
# (the VM has no hardware counters), copies each hot JIT mapping out of the live
# process (/proc/PID/mem) and prints:
# - the share of samples per shared object, and per JIT mapping;
# - for the hottest mappings, the share per 64-byte block of code, each block's
#   instructions disassembled, so that a hot loop can be read (a storage access's loop
#   over the lanes, an atomic, a spill) and told apart from the rest.
# Which mapping is which shader: the fragment shader of the collect pass is the one
# whose code takes derivatives and ends in the per-lane stores; the compute shaders
# sort (vminps/vmaxps networks) and shade (vdivps, exp/log polynomials).
# Output: target/profile-llvmpipe/ (perf.data, report.txt, jit-*.bin, jit-*.s).
set -euo pipefail
BIN=${1:-target/release/diaphane}
MODEL=${2:-models/bunny.obj}
SIZE=${3:-512}
SECONDS_TO_SAMPLE=${4:-3}
cd "$(dirname "$0")/.."
command -v perf >/dev/null || { echo "needs perf (apt-get install linux-perf)" >&2; exit 1; }
command -v objdump >/dev/null || { echo "needs objdump (apt-get install binutils)" >&2; exit 1; }
[ -x "$BIN" ] || { echo "no executable $BIN (cargo build --release first)" >&2; exit 1; }
out=target/profile-llvmpipe
rm -rf "$out" && mkdir -p "$out"

# Enough frames to outlast the sampling window; the first seconds (start-up, shader
# compilation, the cold frame) are left out by attaching late.
"$BIN" bench render --models "$MODEL" --sizes "$SIZE" --strategies fragment-list --repeat 100000 \
  >/dev/null 2>&1 &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
sleep 4
kill -0 $pid 2>/dev/null || { echo "the benchmark exited early" >&2; exit 1; }
cp "/proc/$pid/maps" "$out/maps.txt"
perf record -q -e cpu-clock -F 4000 -p $pid -o "$out/perf.data" -- sleep "$SECONDS_TO_SAMPLE" 2>/dev/null
perf report -i "$out/perf.data" --no-children --sort sym -g none --stdio 2>/dev/null >"$out/symbols.txt"
perf report -i "$out/perf.data" --no-children --sort dso -g none --stdio 2>/dev/null |
  grep '%' >"$out/report.txt"

python3 - "$pid" "$out" >>"$out/report.txt" <<'EOF'
import re, subprocess, sys
pid, out = sys.argv[1], sys.argv[2]
hot = {}
for line in open(f"{out}/symbols.txt"):
    m = re.match(r"\s+([\d.]+)%\s+\[\.\]\s+0x([0-9a-f]+)", line)
    if m:
        hot[int(m.group(2), 16)] = hot.get(int(m.group(2), 16), 0) + float(m.group(1))
maps = []
for line in open(f"{out}/maps.txt"):
    fields = line.split()
    lo, hi = (int(x, 16) for x in fields[0].split("-"))
    if "x" in fields[1] and len(fields) < 6:  # anonymous and executable: JIT code
        maps.append((lo, hi))
share = {}
for addr, pct in hot.items():
    for lo, hi in maps:
        if lo <= addr < hi:
            share[(lo, hi)] = share.get((lo, hi), 0) + pct
ranked = sorted(share.items(), key=lambda kv: -kv[1])
print("\nJIT mappings by share of all samples:")
for (lo, hi), pct in ranked[:8]:
    print(f"  {lo:x}-{hi:x} ({(hi - lo) // 1024} KiB): {pct:5.2f} %")
mem = open(f"/proc/{pid}/mem", "rb")
for (lo, hi), pct in ranked[:3]:
    mem.seek(lo)
    code = mem.read(hi - lo)
    binary = f"{out}/jit-{lo:x}.bin"
    open(binary, "wb").write(code)
    asm = subprocess.run(["objdump", "-D", "-b", "binary", "-m", "i386:x86-64", f"--adjust-vma={lo:#x}", binary],
                         capture_output=True, text=True).stdout
    open(f"{out}/jit-{lo:x}.s", "w").write(asm)
    lines = {}
    for l in asm.splitlines():
        m = re.match(r"\s*([0-9a-f]+):\s+(?:[0-9a-f]{2} )+\s*(.*)", l)
        if m:
            lines.setdefault((int(m.group(1), 16) - lo) // 64, []).append(m.group(2).strip())
    blocks = {}
    for addr, p in hot.items():
        if lo <= addr < hi:
            blocks[(addr - lo) // 64] = blocks.get((addr - lo) // 64, 0) + p
    print(f"\n{lo:x} ({pct:.2f} % of all samples), its hottest 64-byte blocks:")
    for b, p in sorted(blocks.items(), key=lambda kv: -kv[1])[:6]:
        print(f"  +{b * 64:#06x}: {p:5.2f} %   " + " | ".join(lines.get(b, [])[:8]))
EOF
cat "$out/report.txt"
