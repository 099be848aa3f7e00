"""Rerun's web viewer as a child process on loopback, which never outlives its parent.

``bi3d_view --web`` and ``bi3d_view_live --web`` serve their recordings through the Rerun
CLI (a separate binary). A child process survives its parent by default: a viewer stopped
with ``kill -9`` (or by a test harness giving up on it) would leave the server holding its
two ports. On Linux the child asks the kernel for SIGTERM when the thread that started it
dies (``prctl(PR_SET_PDEATHSIG)``), so nothing is left behind however the parent ends.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import urllib.parse
from collections.abc import Callable, Sequence
from pathlib import Path

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def rerun_binary() -> Path:
    """The Rerun viewer binary shipped in the rerun-sdk wheel (``RERUN_CLI_PATH`` wins, as
    for the wheel's own ``rerun`` command)."""
    if os.environ.get("RERUN_CLI_PATH"):
        return Path(os.environ["RERUN_CLI_PATH"])
    import rerun_cli  # in the rerun-sdk wheel

    return Path(rerun_cli.__file__).parent / "rerun"


def web_url(web_port: int, grpc_port: int, host: str = "127.0.0.1") -> str:
    """The address that opens the served recordings in a browser."""
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={urllib.parse.quote(proxy, safe='')}"


def web_command(rrd_files: Sequence[Path], web_port: int, grpc_port: int) -> list[str]:
    """The Rerun CLI serving ``rrd_files`` to its web viewer on loopback only: the SDK's
    ``serve_grpc`` / ``serve_web_viewer`` bind every interface (0.0.0.0) and take no
    address, the CLI takes ``--bind``."""
    return [str(rerun_binary()), "--serve-web", "--bind", "127.0.0.1",
            "--web-viewer-port", str(web_port), "--port", str(grpc_port),
            *map(str, rrd_files)]


def _parent_death_signal() -> Callable[[], None] | None:
    """What the child runs between fork and exec to get SIGTERM when its parent thread dies
    (Linux only). libc is looked up here, in the parent: the child then only makes the
    system call, which is safe after a fork even where other threads were running."""
    if not sys.platform.startswith("linux"):
        return None
    prctl = ctypes.CDLL(None, use_errno=True).prctl

    def die_with_parent() -> None:
        if prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    return die_with_parent


def start_web_server(rrd_files: Sequence[Path], web_port: int, grpc_port: int
                     ) -> subprocess.Popen[bytes]:
    """Start the Rerun CLI serving ``rrd_files`` (none: it waits for a gRPC stream).

    Call it from the thread that stays alive while the server should run (the main
    thread): the kernel's parent-death signal follows the thread that forked the child.
    """
    return subprocess.Popen(web_command(rrd_files, web_port, grpc_port),
                            preexec_fn=_parent_death_signal())


def stop_web_server(proc: subprocess.Popen[bytes], timeout: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``timeout`` seconds if it is still running."""
    if proc.poll() is not None:
        return
    proc.terminate()
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=timeout)
    if proc.poll() is None:
        proc.kill()
        proc.wait()
