#!/usr/bin/env bash
# The main job: set-up if needed (the runtime only: no torch, no training or test tools), then the default
# sim2sim demo on embedded defaults. The first run fetches the default policy pair (~8.5 MB) into the
# per-user cache.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
exec bat-deploy --sim mujoco --summary runs/summary.json "$@"
