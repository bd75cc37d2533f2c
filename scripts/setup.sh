#!/usr/bin/env bash
# One-time set-up on a fresh machine: a virtual environment in .venv with bat-deploy, the default policy
# pair (holosoma-inference), the export extra (CPU torch) and the test tools. Safe to re-run.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
# torch first and pinned: an unpinned torch pulls a multi-GB CUDA build; 2.13.0 is a CPU wheel here.
python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[policies,export,dev]"
