"""DDS environment defaults: keep discovery and data on loopback unless the user opts out.

Must run before ``rclpy.init()``, because the RMW reads these variables when it creates the
participant. Values the user already set are never overwritten.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import MutableMapping
from importlib import resources
from pathlib import Path

DISCOVERY_RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
RMW_VAR = "RMW_IMPLEMENTATION"
# ROS domain ids a test run or benchmark may take: ROS documents 0..101 as safe on Linux
# (higher ids can collide with ephemeral ports); 0 is everyone's default, so runs keep off it.
DOMAIN_IDS = range(1, 102)
# Lock files of the ids claimed on this machine (one per id, held while the claimer lives).
DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / "bi3d-ros-domains"
_held: dict[Path, tuple[int, int]] = {}  # lock dir -> (domain id, open lock fd) of this process


def fastdds_profile_path() -> Path:
    """Path of the project's Fast DDS profile (shared memory + UDP on 127.0.0.1 only)."""
    return Path(str(resources.files("bi3d_ros") / "resources" / "fastdds_localhost.xml"))


def network_defaults() -> dict[str, str]:
    """The variables bi3d sets when they are unset, and their values."""
    return {
        DISCOVERY_RANGE_VAR: "LOCALHOST",
        PROFILE_VARS[0]: str(fastdds_profile_path()),
        RMW_VAR: "rmw_fastrtps_cpp",
    }


def apply_network_defaults(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Set the defaults in ``environ`` (``os.environ`` by default) where the user has not.

    A profile given through either Fast DDS variable counts as the user's choice; with a
    discovery range other than LOCALHOST the loopback-only profile is not applied.
    Returns the variables that were set by this call.
    """
    env = os.environ if environ is None else environ
    applied: dict[str, str] = {}
    for name, value in network_defaults().items():
        if name == PROFILE_VARS[0] and any(env.get(v) for v in PROFILE_VARS):
            continue
        if name == PROFILE_VARS[0] and env.get(DISCOVERY_RANGE_VAR, "LOCALHOST") != "LOCALHOST":
            continue  # the user opted into other machines: the loopback profile would block it
        if not env.get(name):
            env[name] = value
            applied[name] = value
    return applied


def claim_domain_id(lock_dir: Path = DOMAIN_LOCK_DIR, start: int | None = None) -> int:
    """A ROS domain id in ``DOMAIN_IDS`` that no other process on this machine has claimed.

    Each id has a lock file in ``lock_dir``; a claim is an exclusive ``flock`` on it, kept
    until this process exits (the kernel drops it even on SIGKILL, so a crashed run leaves
    no stale claim). Ids are tried from a per-process start (the pid, or ``start``) upwards,
    so concurrent runs spread out and skip each other's ids; a pid hash alone (the previous
    rule, 1 + pid % 100) gave two runs whose pids differ by 100 the same domain. One claim
    per process: a second call returns the first. Processes a run starts inherit
    ``ROS_DOMAIN_ID`` and do not claim again. RuntimeError when all are taken."""
    if lock_dir in _held:
        return _held[lock_dir][0]
    lock_dir.mkdir(parents=True, exist_ok=True)
    # Shared like /tmp, so other users' runs claim here too; a directory another user
    # created is theirs to chmod (and they did).
    with contextlib.suppress(PermissionError):
        lock_dir.chmod(0o1777)
    ids = list(DOMAIN_IDS)
    first = (os.getpid() if start is None else start) % len(ids)
    for domain in ids[first:] + ids[:first]:
        try:
            fd = os.open(lock_dir / f"{domain}.lock", os.O_RDONLY | os.O_CREAT, 0o644)
        except OSError:
            continue  # unreadable (another user's, not shared): count it as taken
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[lock_dir] = (domain, fd)
        return domain
    raise RuntimeError(f"every ROS domain id {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} is "
                       f"claimed by another run ({lock_dir}); set ROS_DOMAIN_ID yourself")


def release_domain_id(lock_dir: Path = DOMAIN_LOCK_DIR) -> None:
    """Give up this process's claim in ``lock_dir`` (tests; a claim otherwise ends with the
    process)."""
    held = _held.pop(lock_dir, None)
    if held is not None:
        os.close(held[1])


def apply_isolated_run_defaults(environ: MutableMapping[str, str] | None = None,
                                lock_dir: Path = DOMAIN_LOCK_DIR) -> dict[str, str]:
    """``apply_network_defaults`` plus a ROS domain of this process's own
    (``claim_domain_id``: 1..101, the range ROS documents as safe on Linux, not claimed by
    another run on this machine) unless ``ROS_DOMAIN_ID`` is set: for test runs and
    benchmarks, so concurrent runs on one machine never see each other. Returns what was
    set."""
    env = os.environ if environ is None else environ
    changed = apply_network_defaults(env)
    if "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = changed["ROS_DOMAIN_ID"] = str(claim_domain_id(lock_dir))
    return changed
