#!/usr/bin/env bash
# Recomputes study/tests/data/analysis-*.csv and analysis-vectors.json with scipy and
# statsmodels from PyPI, in a venv under target/ (nothing is installed system-wide).
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/peer-venv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install -q numpy pandas scipy statsmodels
"$venv/bin/python" scripts/reference/analysis-vectors.py
