#!/usr/bin/env bash
# Diaphane's renderer against VTK's depth peeling on the same meshes, views and sizes
# (scripts/bench-peer-vtk.py says what each side renders and times), case by case in
# one run; prints the ratio table that docs/benchmarks.md carries. A benchmark, not a
# test. VTK comes from PyPI into a venv under target/ and renders through OSMesa
# (Debian's libosmesa6, Mesa's llvmpipe: the CPU rasteriser of lavapipe's family), so
# nothing but that one Debian package is installed system-wide.
#
#   scripts/bench-peer-vtk.sh [BIN] [REPEAT] [MODELS...]   (MODELS: paths inside the repository)
# ROUNDS (environment, default 3): alternations of the two per case.
# Default models: bunny, adk and hiv-protease (models/); sizes 512² and 1024².
set -euo pipefail
command="${ROUNDS:+ROUNDS=$ROUNDS }scripts/bench-peer-vtk.sh${*:+ $*}"
BIN=${1:-target/release/diaphane}
REPEAT=${2:-5}
shift $(( $# > 2 ? 2 : $# ))
MODELS=("$@")
[ ${#MODELS[@]} -gt 0 ] || MODELS=(models/bunny.obj models/adk.obj models/hiv-protease.obj)
# BIN may be relative to the caller's directory; MODELS are relative to the repository
# (bench render's model root).
[ -x "$BIN" ] || { echo "no executable $BIN (cargo build --release first)" >&2; exit 1; }
BIN=$(realpath "$BIN")
cd "$(dirname "$0")/.."
if ! dpkg -s libosmesa6 >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get install -y -q libosmesa6 >/dev/null
  else
    echo "VTK renders through OSMesa here: sudo apt-get install libosmesa6" >&2
    exit 1
  fi
fi
venv=target/peer-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -c "import vtk" 2>/dev/null || "$venv/bin/pip" install -q vtk
mkdir -p target/bench-peer-vtk
load=$(cut -d' ' -f1 /proc/loadavg)
echo "machine: nproc $(nproc), $(uname -m), load average $load before the run" >&2
VTK_DEFAULT_OPENGL_WINDOW=vtkOSOpenGLRenderWindow "$venv/bin/python" scripts/bench-peer-vtk.py \
  --bin "$BIN" --models "${MODELS[@]}" --repeat "$REPEAT" --rounds "${ROUNDS:-3}" \
  --png-dir target/bench-peer-vtk --json target/bench-peer-vtk/cases.json \
  --command "$command"
