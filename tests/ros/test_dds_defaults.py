"""The DDS defaults are applied by Python entry points and by scripts/env.sh, and never
override what the user set."""

from __future__ import annotations

import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

from bi3d_ros.dds import apply_isolated_run_defaults, apply_network_defaults, fastdds_profile_path

ROOT = Path(__file__).resolve().parents[2]
DDS_VARS = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE",
            "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION")


def test_defaults_fill_an_empty_environment():
    env: dict[str, str] = {}
    applied = apply_network_defaults(env)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]) == fastdds_profile_path()
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert applied == env


def test_isolated_runs_get_a_safe_private_domain_unless_one_is_set():
    env: dict[str, str] = {}
    applied = apply_isolated_run_defaults(env)
    assert 1 <= int(env["ROS_DOMAIN_ID"]) <= 100  # ROS: 0..101 are safe on Linux
    assert applied["ROS_DOMAIN_ID"] == env["ROS_DOMAIN_ID"]
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env = {"ROS_DOMAIN_ID": "7"}
    assert "ROS_DOMAIN_ID" not in apply_isolated_run_defaults(env) and env["ROS_DOMAIN_ID"] == "7"


def test_user_choices_are_kept():
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"}
    applied = apply_network_defaults(env)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in env
    assert set(applied) == {"RMW_IMPLEMENTATION"}


def test_profile_confines_udp_to_loopback_and_enlarges_shared_memory():
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(fastdds_profile_path()).getroot()
    udp = [t for t in root.iterfind(".//f:transport_descriptor", ns)
           if t.findtext("f:type", namespaces=ns) == "UDPv4"]
    assert [a.text for a in udp[0].iterfind(".//f:address", ns)] == ["127.0.0.1"]
    shm = [t for t in root.iterfind(".//f:transport_descriptor", ns)
           if t.findtext("f:type", namespaces=ns) == "SHM"]
    assert int(shm[0].findtext("f:segment_size", namespaces=ns)) >= 8 * 2**20
    participant = root.find(".//f:participant", ns)
    assert participant.get("is_default_profile") == "true"
    assert participant.findtext(".//f:useBuiltinTransports", namespaces=ns) == "false"


def _env_seen_by(command: str, extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in DDS_VARS} | extra
    out = subprocess.run(["bash", "-c", command], env=env, capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    return dict(line.split("=", 1) for line in out.splitlines() if "=" in line)


def test_env_script_applies_defaults_and_keeps_user_values():
    seen = _env_seen_by("source scripts/env.sh && env", {})
    assert seen["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    profile = Path(seen["FASTRTPS_DEFAULT_PROFILES_FILE"])
    assert profile.resolve() == fastdds_profile_path().resolve()
    seen = _env_seen_by("source scripts/env.sh && env", {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert seen["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_subnet_opt_in_drops_the_loopback_profile():
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    apply_network_defaults(env)
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in env
    seen = _env_seen_by("source scripts/env.sh && env", {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in seen
