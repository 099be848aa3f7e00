"""DDS environment defaults: keep discovery and data on loopback unless the user opts out.

Must run before ``rclpy.init()``, because the RMW reads these variables when it creates the
participant. Values the user already set are never overwritten.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from importlib import resources
from pathlib import Path

DISCOVERY_RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
RMW_VAR = "RMW_IMPLEMENTATION"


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


def apply_isolated_run_defaults(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """``apply_network_defaults`` plus a ROS domain of this process's own (1..100, inside
    the 0..101 ROS documents as safe on Linux) unless ``ROS_DOMAIN_ID`` is set: for test
    runs and benchmarks, so concurrent runs on one machine never see each other. Returns
    what was set."""
    env = os.environ if environ is None else environ
    changed = apply_network_defaults(env)
    if "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = changed["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
    return changed
