#!/usr/bin/env bash
# The picture docs/results/view/rerun.png: an episode bag served by `bi3d_view --web` (on
# 127.0.0.1 only) and screenshot in headless Chromium once the viewer has drawn it.
#
#   scripts/screenshot_view.sh [--bag BAG] [--out PNG] [--size WxH]
#
# Without --bag it records one first: scripts/run_stack.sh --episodes 1 --tasks lift_tray
# (under a minute; that also sets up .venv). With --bag it needs the venv already set up
# (scripts/setup.sh). Needs Debian's chromium and chromium-driver:
#   apt-get install -y chromium chromium-driver
# The viewer runs with a private Rerun config whose analytics are off, and the browser
# resolves no host but 127.0.0.1, so nothing leaves the machine.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BAG=""
OUT="$ROOT/docs/results/view/rerun.png"
SIZE=1800x1100
while [[ $# -gt 0 ]]; do
  case "$1" in
    --bag) BAG="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --size) SIZE="$2"; shift 2 ;;
    -h|--help) sed -n 2,12p "$0"; exit 0 ;;
    *) echo "unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
log() { printf '[screenshot_view] %s\n' "$*" >&2; }
for tool in chromium chromedriver; do
  command -v "$tool" >/dev/null || {
    log "$tool not found: apt-get install -y chromium chromium-driver"; exit 3; }
done

work="$(mktemp -d)"
viewer=""
cleanup() {
  if [[ -n "$viewer" ]]; then
    kill -TERM "$viewer" 2>/dev/null || true
    wait "$viewer" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT

if [[ -z "$BAG" ]]; then
  log "recording an episode (scripts/run_stack.sh --episodes 1 --tasks lift_tray)"
  bash "$ROOT/scripts/run_stack.sh" --episodes 1 --tasks lift_tray --out "$work/run" >&2
  BAG="$(find "$work/run/bags" -mindepth 1 -maxdepth 1 -type d | sort | head -n1)"
fi
source "$ROOT/scripts/env.sh"
export PYTHONPATH="$ROOT/src/bi3d${PYTHONPATH:+:$PYTHONPATH}"

ports="$(python - <<'EOF'
from bi3d.view.screenshot import free_port
print(free_port(), free_port())
EOF
)"
read -r web_port grpc_port <<<"$ports"
# Rerun's analytics off for this run only (its own config folder), not for the user.
export XDG_CONFIG_HOME="$work/config" XDG_DATA_HOME="$work/data"
python -m rerun_cli analytics disable >/dev/null 2>&1
python -m bi3d.view.rerun_bag "$BAG" --web --web-port "$web_port" --grpc-port "$grpc_port" \
  >"$work/viewer.log" 2>&1 &
viewer=$!
python - "$web_port" "$grpc_port" "$viewer" <<'EOF' || { cat "$work/viewer.log" >&2; exit 1; }
import os, sys
from bi3d.view.screenshot import wait_for_port
web, grpc, pid = map(int, sys.argv[1:])
def alive():
    try:
        os.kill(pid, 0)
        return True
    except OSError:
        return False
ok = wait_for_port(web, 120, alive=alive) and wait_for_port(grpc, 30, alive=alive)
sys.exit(0 if ok else 1)
EOF
url="$(python -c "from bi3d.view.web_server import web_url; print(web_url($web_port, $grpc_port))")"
log "bag $BAG -> $url"
python -m bi3d.view.screenshot "$url" --out "$OUT" --size "$SIZE"
log "wrote $OUT"
