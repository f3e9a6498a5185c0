#!/usr/bin/env bash
# The studio's figures (docs/benchmarks.md, "The studio"), a benchmark, not a test:
#
#  1. on the server: frames a second and request → encoded frame through the render
#     worker (`diaphane bench studio`): bunny and adk, classic (one-pass) and ghosting
#     (per layer), the interactive 256² JPEG and the 512² still PNG, the first frame
#     (which compiles the shaders) apart;
#  2. in headless Chromium: a 60 Hz drag's input → painted frame (p50, p95), frames
#     painted a second, and release → painted still, on the real page;
#  3. plain HTTP per frame against a WebSocket, with the same frame bytes.
#
#   scripts/bench-studio.sh [FRAMES] [DRAG_SECONDS]
#
# Steps 2 and 3 are ignored tests in server/tests/browser/experimenter.rs, run here in release; they
# assert no timing. Needs chromium and chromium-driver (make test installs them).
set -euo pipefail
cd "$(dirname "$0")/.."
frames=${1:-30}
seconds=${2:-4}
cargo build --release --locked -p diaphane
echo "## On the server"
target/release/diaphane bench studio --frames "$frames"
echo
echo "## In Chromium"
STUDIO_BENCH_SECONDS=$seconds cargo test --release --locked -p diaphane-server --test browser -- \
  --ignored --nocapture --test-threads 1 studio_input_to_painted_benchmark studio_transport_benchmark 2>&1 |
  grep -E '^\||^Headless'
