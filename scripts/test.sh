#!/usr/bin/env bash
# Set up the environment (idempotent), lint, and run the whole test suite:
#   scripts/test.sh                 ruff + every test (pytest) + the core's unit tests in a
#                                   venv without any ROS wheel (scripts/test_core.sh)
#   scripts/test.sh [pytest args]   ruff + pytest with these arguments only
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
ruff check .
python -m pytest "$@"
if [[ $# -eq 0 ]]; then
  bash "$ROOT/scripts/test_core.sh"
fi
