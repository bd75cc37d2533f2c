#!/usr/bin/env bash
# One-time set-up on a fresh machine: a virtual environment in .venv with bat-deploy. Safe to re-run.
#   bash scripts/setup.sh            runtime only: what the demo and the robot need (numpy, onnxruntime,
#                                    mujoco, cyclonedds, eclipse-zenoh, pyyaml, mcap, rich, matplotlib,
#                                    foxglove-sdk);
#                                    no torch, no holosoma-inference (the default policy pair is fetched
#                                    into the per-user cache on first use: bat-deploy policies fetch)
#   bash scripts/setup.sh --all      everything: also the export extra (CPU torch, onnx) and the test tools
#                                    (pytest, hypothesis, ruff, far-unitree-sdk)
# PYTHON=python3.12 picks the interpreter of a new .venv (default python3.11, else python3).
set -euo pipefail
cd "$(dirname "$0")/.."
MODE=${1:---runtime}
case "$MODE" in --runtime|--all) ;; *) echo "usage: scripts/setup.sh [--runtime|--all]" >&2; exit 2 ;; esac
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
if [ "$MODE" = "--all" ]; then
  # torch first and pinned: an unpinned torch pulls a multi-GB CUDA build; 2.13.0 is a CPU wheel here.
  python -m pip install -q "torch==2.13.0"
  python -m pip install -q -e ".[export,dev]"
else
  python -m pip install -q -e .
fi
