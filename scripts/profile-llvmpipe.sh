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
# Shares are counted from the samples themselves (`perf script`), not from perf's
# rounded percentages. Which mapping is which shader: the collect pass's fragment
# shader is the one that takes derivatives and ends in the per-lane stores; the
# composite sorts (vminps/vmaxps or compare-and-select networks) and shades (vdivps,
# exp/log polynomials).
# Output: target/profile-llvmpipe/ (perf.data, report.txt, jit-*.bin, jit-*.s).
set -euo pipefail
BIN=${1:-target/release/diaphane}
MODEL=${2:-models/bunny.obj}
SIZE=${3:-512}
SECONDS_TO_SAMPLE=${4:-3}
[ -x "$BIN" ] || { echo "no executable $BIN (cargo build --release first)" >&2; exit 1; }
BIN=$(realpath "$BIN")
cd "$(dirname "$0")/.."
command -v perf >/dev/null || { echo "needs perf (apt-get install linux-perf)" >&2; exit 1; }
command -v objdump >/dev/null || { echo "needs objdump (apt-get install binutils)" >&2; exit 1; }
out=target/profile-llvmpipe
rm -rf "$out" && mkdir -p "$out"

# Python starts the benchmark, so that it is the benchmark's parent and may read its
# memory where Yama's ptrace_scope is 1.
python3 - "$BIN" "$MODEL" "$SIZE" "$SECONDS_TO_SAMPLE" "$out" <<'EOF'
import collections, re, subprocess, sys, time
binary, model, size, seconds, out = sys.argv[1:]

bench = subprocess.Popen(
    [binary, "bench", "render", "--models", model, "--sizes", size, "--strategies", "fragment-list",
     "--repeat", "100000"],
    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
try:
    # The first seconds (start-up, shader compilation, the cold frame) are left out.
    time.sleep(4)
    if bench.poll() is not None:
        sys.exit(f"the benchmark exited early (status {bench.returncode})")
    maps = open(f"/proc/{bench.pid}/maps").read()
    record = subprocess.run(["perf", "record", "-q", "-e", "cpu-clock", "-F", "4000", "-p", str(bench.pid),
                             "-o", f"{out}/perf.data", "--", "sleep", seconds], capture_output=True, text=True)
    if record.returncode != 0:
        sys.exit(f"perf record failed (perf_event_paranoid?): {record.stderr.strip()}")
    # Every JIT mapping's code, copied while the process still holds it.
    jit = []
    for line in maps.splitlines():
        fields = line.split()
        lo, hi = (int(x, 16) for x in fields[0].split("-"))
        if "x" in fields[1] and len(fields) < 6:  # anonymous and executable
            jit.append((lo, hi))
    code = {}
    with open(f"/proc/{bench.pid}/mem", "rb") as mem:
        for lo, hi in jit:
            mem.seek(lo)
            code[lo] = mem.read(hi - lo)
finally:
    bench.kill()
    bench.wait()

script = subprocess.run(["perf", "script", "-i", f"{out}/perf.data", "-F", "ip,dso"],
                        capture_output=True, text=True, check=True).stdout
samples = [line.split(None, 1) for line in script.splitlines() if line.strip()]
total = len(samples)
def dso_name(dso):
    dso = re.sub(r"^\(|\)$", "", dso.strip())
    # perf names anonymous code after the symbol map it would read (/tmp/perf-PID.map).
    return "[JIT] shaders compiled by llvmpipe" if re.match(r"(/tmp/perf-\d+\.map|\[JIT\])", dso) else dso
by_dso = collections.Counter(dso_name(dso) for _, dso in samples)
ips = collections.Counter(int(ip, 16) for ip, _ in samples)
report = [f"{total} samples, {seconds} s of {model} at {size}² (`bench render`, fragment lists)", "",
          "By shared object:"]
for dso, n in by_dso.most_common(8):
    report.append(f"  {100 * n / total:5.1f} %  {dso}")
share = collections.Counter()
for ip, n in ips.items():
    for lo, hi in jit:
        if lo <= ip < hi:
            share[(lo, hi)] += n
report += ["", "JIT mappings:"]
for (lo, hi), n in share.most_common(8):
    report.append(f"  {100 * n / total:5.1f} %  {lo:x}-{hi:x} ({(hi - lo) // 1024} KiB)")
for (lo, hi), n in share.most_common(3):
    path = f"{out}/jit-{lo:x}.bin"
    open(path, "wb").write(code[lo])
    asm = subprocess.run(["objdump", "-D", "-b", "binary", "-m", "i386:x86-64", f"--adjust-vma={lo:#x}", path],
                         capture_output=True, text=True, check=True).stdout
    open(f"{out}/jit-{lo:x}.s", "w").write(asm)
    listing = collections.defaultdict(list)
    for line in asm.splitlines():
        m = re.match(r"\s*([0-9a-f]+):\s+(?:[0-9a-f]{2} )+\s*(\S.*)?$", line)
        if m and m.group(2):  # a wrapped instruction's continuation has no text
            listing[(int(m.group(1), 16) - lo) // 64].append(m.group(2).strip())
    blocks = collections.Counter()
    for ip, k in ips.items():
        if lo <= ip < hi:
            blocks[(ip - lo) // 64] += k
    report += ["", f"{lo:x} ({100 * n / total:.1f} % of all samples), its hottest 64-byte blocks:"]
    for b, k in blocks.most_common(6):
        report.append(f"  +{b * 64:#06x}: {100 * k / total:5.1f} %   " + " | ".join(listing[b][:8]))
open(f"{out}/report.txt", "w").write("\n".join(report) + "\n")
print("\n".join(report))
EOF
