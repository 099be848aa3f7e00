#!/usr/bin/env bash
# Set up the environment (idempotent) and run the whole test suite plus the linter.
#   scripts/test.sh [pytest args...]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
ruff check .
python -m pytest "$@"
