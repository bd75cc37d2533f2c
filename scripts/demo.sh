#!/usr/bin/env bash
# The main job: set-up if needed, then the default sim2sim demo on embedded defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
exec bat-deploy --sim mujoco --summary runs/summary.json "$@"
