#!/usr/bin/env bash
# The test suite (the README's test command): set-up if needed (everything: CPU torch, export and test
# tools, Unitree's C++ SDK peer), lint, then pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --all
. .venv/bin/activate
ruff check .
set +e
python -m pytest -p no:cacheprovider "$@"
code=$?
set -e
if [ "$code" -eq 5 ]; then
  echo "pytest collected no tests" >&2
  exit 0
fi
exit "$code"
