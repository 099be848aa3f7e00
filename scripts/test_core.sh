#!/usr/bin/env bash
# The ROS-free core on its own: install src/bi3d (with its policy, ray, test and view
# extras) into a bare virtual environment that holds no ROS wheel, check that no ROS package
# came with it, and run the core's unit tests (tests/unit) against that installed copy.
#   scripts/test_core.sh [pytest args...]
# The environment lives outside the work tree (BI3D_CORE_VENV, default
# ~/.cache/bi3d/core-venv) and is rebuilt when the core's metadata or the pins change.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${BI3D_CORE_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/bi3d/core-venv}"
PYTHON="${BI3D_PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null || PYTHON=python3
log() { printf '[test_core] %s\n' "$*" >&2; }

# Pins and metadata decide the environment; the core's sources are reinstalled every run
# (a plain, non-editable install: exactly what a user of `pip install src/bi3d` gets).
pins="$(cd "$ROOT" && cat src/bi3d/pyproject.toml constraints.txt requirements-nodeps.txt \
  | sha256sum | cut -d' ' -f1)"
if [[ ! -x "$VENV/bin/python" || "$(cat "$VENV/.bi3d-pins" 2>/dev/null)" != "$pins" ]]; then
  log "creating the bare environment $VENV (first run: about a minute)"
  rm -rf "$VENV"
  "$PYTHON" -m venv "$VENV"
  deps="$(mktemp -d)"
  cp -rL "$ROOT/src/bi3d" "$deps/bi3d"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
    "$deps/bi3d[policy,ray,test,view]" -c "$ROOT/constraints.txt"
  rm -rf "$deps"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    -r "$ROOT/requirements-nodeps.txt"
  echo "$pins" > "$VENV/.bi3d-pins"
fi
log "installing the core from src/bi3d"
# From a copy with links resolved (the shipped bi3d_msgs definitions link to msgs/), so the
# build leaves nothing in the work tree.
stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
cp -rL "$ROOT/src/bi3d" "$stage/bi3d"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
  --force-reinstall "$stage/bi3d"

ros_wheels="$("$VENV/bin/python" -m pip list --format=freeze 2>/dev/null \
  | grep -iE '^(ros-|rclpy|bi3d-ros|bi3d_ros)' || true)"
if [[ -n "$ros_wheels" ]]; then
  log "the core pulled in ROS wheels: $ros_wheels"; exit 1
fi
if "$VENV/bin/python" -c 'import rclpy' 2>/dev/null; then
  log "rclpy is importable in the bare environment"; exit 1
fi
cd "$ROOT"
# Run from a folder without src/ on the path: the tests must import the installed copy.
"$VENV/bin/python" -c 'import bi3d, sys; sys.exit(0 if "site-packages" in bi3d.__file__ else 1)' \
  || { log "bi3d does not import from the installed copy"; exit 1; }
env -u PYTHONPATH -u AMENT_PREFIX_PATH "$VENV/bin/python" -m pytest -q -p no:cacheprovider \
  tests/unit "$@"
