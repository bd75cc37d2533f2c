#!/usr/bin/env bash
# The test suite on each available Python (default 3.10 3.11 3.12 3.13), each in its own virtual environment
# .venvs/py3.X (created on first use, kept). Extra arguments go to pytest.
#   bash scripts/test_pythons.sh                  every available interpreter
#   PYTHONS="3.10 3.12" bash scripts/test_pythons.sh -x tests/config
# An interpreter is python3.X on PATH, or a pyenv version 3.X.*. Torch (the export tests) is installed only
# where a local CPU wheel of the pinned torch==2.13.0 exists (torch==2.13.0+cpu: the package index has only
# CUDA builds, several GB, which this never pulls); elsewhere the tests that need torch skip, and say so.
# Unitree's C++ SDK peer (far-unitree-sdk) has no Python 3.13 wheel: its interop tests skip there.
set -uo pipefail
cd "$(dirname "$0")/.."
unset PYTHONPATH
PYTHONS=${PYTHONS:-"3.10 3.11 3.12 3.13"}
results=()
find_python() {
  local v=$1 exe
  if exe=$(command -v "python$v") && "$exe" -c "" >/dev/null 2>&1; then echo "$exe"; return 0; fi
  if command -v pyenv >/dev/null 2>&1; then
    for exe in "$(pyenv root)"/versions/"$v".*/bin/"python$v"; do
      [ -x "$exe" ] && { echo "$exe"; return 0; }
    done
  fi
  return 1
}
for v in $PYTHONS; do
  if ! exe=$(find_python "$v"); then
    results+=("python $v: not available, skipped")
    continue
  fi
  venv=.venvs/py$v
  echo "=== python $v ($exe) in $venv"
  [ -x "$venv/bin/python" ] || "$exe" -m venv "$venv" || { results+=("python $v: venv failed"); continue; }
  py=$venv/bin/python
  "$py" -m pip install -q --upgrade pip
  torch_note="torch 2.13.0 (CPU)"
  if ! "$py" -c "import torch" >/dev/null 2>&1 && ! "$py" -m pip install -q --only-binary=:all: "torch==2.13.0+cpu" \
      >/dev/null 2>&1; then
    torch_note="no CPU torch wheel for $v here: torch-dependent export tests skip"
  fi
  if ! "$py" -m pip install -q -e ".[dev]" "onnx>=1.16"; then
    results+=("python $v: install failed")
    continue
  fi
  echo "--- $torch_note"
  log=$venv/pytest.log
  "$py" -m pytest -p no:cacheprovider -rs "$@" 2>&1 | tee "$log"
  code=${PIPESTATUS[0]}
  results+=("python $v ($("$py" -c 'import platform; print(platform.python_version())')): exit $code, $(grep -E '[0-9]+ (passed|failed|errors?)' \
    "$log" | tail -1 | tr -d '=' | sed 's/^ *//') [$torch_note]")
done
echo
echo "=== summary"
status=0
for r in "${results[@]}"; do
  echo "$r"
  case "$r" in *"exit 0,"*|*"skipped"*) ;; *) status=1 ;; esac
done
exit $status
