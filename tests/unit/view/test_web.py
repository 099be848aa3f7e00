"""``bi3d_view --web`` serves the viewer on loopback only, and (where Debian's chromium and
chromedriver are installed) the served page draws the episode in a real browser."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from bi3d.view.rerun_bag import web_url
from bi3d.view.screenshot import BrowserMissingError, find_browser, free_port, wait_for_port

from .conftest import SyntheticBag


def _listening(port: int) -> list[str]:
    """Local addresses (hex, as /proc/net/tcp{,6} writes them) listening on ``port``."""
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        with open(table) as f:
            next(f)
            for line in f:
                local, state = line.split()[1], line.split()[3]
                address, hex_port = local.rsplit(":", 1)
                if state == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                    out.append(address)
    return out


def _start_viewer(bag: Path, home: Path) -> tuple[subprocess.Popen, int, int, Path]:
    """``bi3d_view BAG --web`` with a private Rerun config (analytics off), serving once
    both its ports accept connections: (process, web port, gRPC port, its log)."""
    web, grpc = free_port(), free_port()
    env = {**os.environ, "XDG_CONFIG_HOME": str(home / "config"),
           "XDG_DATA_HOME": str(home / "data")}
    subprocess.run([sys.executable, "-m", "rerun_cli", "analytics", "disable"], env=env,
                   capture_output=True, check=False)
    log = home / "viewer.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "bi3d.view.rerun_bag", str(bag),
                                 "--web", "--web-port", str(web), "--grpc-port", str(grpc)],
                                env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    up = (wait_for_port(web, 120, alive=lambda: proc.poll() is None)
          and wait_for_port(grpc, 30, alive=lambda: proc.poll() is None))
    if not up:
        _stop(proc)
        pytest.fail(f"the viewer did not serve: {log.read_text()}")
    return proc, web, grpc, log


def _stop(proc: subprocess.Popen) -> None:
    """Ctrl-C as a terminal sends it, then SIGKILL to the whole group (the harness's own
    cleanup: nothing of the viewer may outlive the test)."""
    with contextlib.suppress(ProcessLookupError):
        os.kill(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def served(synthetic_bag: SyntheticBag, tmp_path_factory: pytest.TempPathFactory
           ) -> Iterator[tuple[int, int]]:
    """``bi3d_view BAG --web`` running."""
    proc, web, grpc, _ = _start_viewer(synthetic_bag.path, tmp_path_factory.mktemp("rerun"))
    try:
        yield web, grpc
    finally:
        _stop(proc)


def test_web_viewer_on_loopback_only(served):
    web, grpc = served
    with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=30) as r:
        assert r.status == 200
        assert b"rerun" in r.read().lower()
    for port in (web, grpc):
        addresses = _listening(port)
        assert addresses, f"nothing listens on {port}"
        # 0100007F is 127.0.0.1; 00000000 (0.0.0.0) or :: would be every interface.
        assert set(addresses) == {"0100007F"}, (port, addresses)


def test_killed_viewer_takes_its_web_server_with_it(synthetic_bag, tmp_path):
    """``kill -9`` of ``bi3d_view --web`` leaves no Rerun server holding its ports: the
    server is a child process, which the kernel stops when its parent dies."""
    proc, web, grpc, log = _start_viewer(synthetic_bag.path, tmp_path)
    try:
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 30
        while (_listening(web) or _listening(grpc)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _listening(web) and not _listening(grpc), log.read_text()
    finally:
        _stop(proc)


def _browser_or_skip() -> None:
    try:
        find_browser()
    except BrowserMissingError as e:
        pytest.skip(f"no headless browser ({e}); the README's viewer section says how")


@pytest.mark.slow
def test_served_episode_draws_in_headless_chromium(served, tmp_path):
    """The page a user opens shows the recording: the red box of the synthetic scene,
    present in its camera images and point cloud, covers many pixels, which the viewer's
    loading screen and an empty viewer never do."""
    _browser_or_skip()
    from PIL import Image

    from bi3d.view.screenshot import take_screenshot

    shot = take_screenshot(web_url(*served), tmp_path / "shot.png", 1400, 900, timeout=240)
    rgb = np.asarray(Image.open(shot.path).convert("RGB")).astype(int)
    assert rgb.shape == (900, 1400, 3)
    red = (rgb[..., 0] > 100) & (rgb[..., 0] > 3 * rgb[..., 1]) & (rgb[..., 0] > 3 * rgb[..., 2])
    assert shot.settled and red.sum() > 500, (shot, int(red.sum()))
