"""A page in headless Chromium, screenshot once it has settled: checks the web viewer.

``python -m bi3d.view.screenshot URL --out shot.png`` drives Debian's ``chromium`` through
``chromedriver`` with the plain W3C WebDriver protocol over HTTP (standard library only, so
no selenium to pin). Rerun's web viewer is a WebAssembly app that renders with WebGL
(software rasteriser here): Chromium's own ``--screenshot`` fires before the app has
compiled, so this waits until two screenshots in a row are identical (the data loaded and
drawn) or the timeout passes.

The browser stays on this machine: ``--host-resolver-rules`` resolves no host but
127.0.0.1 (the viewer's telemetry and any web font or update check fail locally), plus
the flags a root, display-less, GPU-less run needs. Install the browser with
``apt-get install -y chromium chromium-driver`` (Debian).
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-dev-shm-usage", "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1",
)


class BrowserMissingError(RuntimeError):
    """No chromium or chromedriver on PATH; the text says how to install them."""


def find_browser() -> tuple[str, str]:
    """Paths of chromium and chromedriver, or ``BrowserMissingError`` saying how to get them."""
    browser = next((p for p in map(shutil.which, BROWSERS) if p), None)
    driver = shutil.which("chromedriver")
    if browser is None or driver is None:
        missing = [n for n, p in (("chromium", browser), ("chromedriver", driver)) if p is None]
        raise BrowserMissingError(f"{' and '.join(missing)} not found: on Debian "
                             "`apt-get install -y chromium chromium-driver`")
    return browser, driver


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now (another process may take it before it is used)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for_port(port: int, timeout: float, host: str = "127.0.0.1",
                  alive: Any = None) -> bool:
    """True once ``host:port`` accepts a connection within ``timeout`` s; False if not, or
    as soon as ``alive()`` says the process that should open it is gone."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if alive is not None and not alive():
            return False
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex((host, port)) == 0:
                return True
        time.sleep(0.2)
    return False


class _WebDriver:
    """The few W3C WebDriver commands a screenshot needs."""

    def __init__(self, port: int) -> None:
        self.base = f"http://127.0.0.1:{port}"

    def call(self, method: str, path: str, body: dict[str, Any] | None = None,
             timeout: float = 120.0) -> Any:
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.base + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                return json.loads(r.read())["value"]
        except urllib.error.HTTPError as e:
            detail = json.loads(e.read() or b"{}").get("value", {})
            raise RuntimeError(f"webdriver {method} {path}: {detail.get('message', e)}") from e


@dataclass
class Shot:
    """A written screenshot: whether the page had settled, after how many seconds."""

    path: Path
    settled: bool
    seconds: float


def take_screenshot(url: str, out: Path | str, width: int = 1800, height: int = 1100,
                    timeout: float = 180.0, interval: float = 3.0, min_wait: float = 6.0
                    ) -> Shot:
    """Open ``url`` in headless Chromium at a ``width`` x ``height`` viewport and write a
    PNG of it to ``out`` once two screenshots ``interval`` s apart are identical (after at
    least ``min_wait`` s), or the last one at ``timeout`` (``settled`` False)."""
    browser, driver = find_browser()
    out = Path(out)
    port = free_port()
    profile = tempfile.mkdtemp(prefix="bi3d_chromium_")
    proc = subprocess.Popen([driver, f"--port={port}"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    wd = _WebDriver(port)
    session = None
    try:
        if not wait_for_port(port, 30.0, alive=lambda: proc.poll() is None):
            raise RuntimeError(f"{driver} did not start on port {port}")
        caps = {"goog:chromeOptions": {"binary": browser, "args": [
            *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}"]}}
        session = wd.call("POST", "/session", {"capabilities": {"alwaysMatch": caps}})["sessionId"]
        # The viewport itself at the asked size (the window's frame would take some).
        wd.call("POST", f"/session/{session}/goog/cdp/execute", {
            "cmd": "Emulation.setDeviceMetricsOverride",
            "params": {"width": width, "height": height, "deviceScaleFactor": 1,
                       "mobile": False}})
        wd.call("POST", f"/session/{session}/url", {"url": url})
        start, previous, png = time.monotonic(), b"", b""
        while True:
            time.sleep(interval)
            png = base64.b64decode(wd.call("GET", f"/session/{session}/screenshot"))
            elapsed = time.monotonic() - start
            settled = png == previous and elapsed >= min_wait
            if settled or elapsed >= timeout:
                break
            previous = png
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(png)
        return Shot(out, settled, elapsed)
    finally:
        if session is not None:
            with contextlib.suppress(RuntimeError, OSError):
                wd.call("DELETE", f"/session/{session}", timeout=30.0)
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        shutil.rmtree(profile, ignore_errors=True)


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.partition("x")
    return int(w), int(h)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bi3d.view.screenshot",
                                description="Screenshot a page in headless Chromium once it "
                                            "has settled (the Rerun web viewer, say).")
    p.add_argument("url")
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--size", type=_size, default=(1800, 1100), metavar="WxH",
                   help="viewport in CSS pixels (1800x1100)")
    p.add_argument("--timeout", type=float, default=180.0,
                   help="seconds to wait for the page to settle (180)")
    args = p.parse_args(argv)
    try:
        shot = take_screenshot(args.url, args.out, *args.size, timeout=args.timeout)
    except BrowserMissingError as e:
        print(f"screenshot: {e}", file=sys.stderr)
        return 3
    state = "settled" if shot.settled else "still changing at the timeout"
    print(f"{shot.path} ({state} after {shot.seconds:.0f} s)")
    return 0 if shot.settled else 4


if __name__ == "__main__":
    sys.exit(main())
