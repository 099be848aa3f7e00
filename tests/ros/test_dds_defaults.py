"""The DDS defaults are applied by Python entry points and by scripts/env.sh, and never
override what the user set."""

from __future__ import annotations

import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

from bi3d_ros.dds import (
    DOMAIN_IDS,
    apply_isolated_run_defaults,
    apply_network_defaults,
    claim_domain_id,
    fastdds_profile_path,
    release_domain_id,
)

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


def test_isolated_runs_get_a_safe_private_domain_unless_one_is_set(tmp_path):
    env: dict[str, str] = {}
    applied = apply_isolated_run_defaults(env, lock_dir=tmp_path)
    assert 1 <= int(env["ROS_DOMAIN_ID"]) <= 101  # ROS: 0..101 are safe on Linux; 0 is default
    assert applied["ROS_DOMAIN_ID"] == env["ROS_DOMAIN_ID"]
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env = {"ROS_DOMAIN_ID": "7"}
    assert "ROS_DOMAIN_ID" not in apply_isolated_run_defaults(env) and env["ROS_DOMAIN_ID"] == "7"
    release_domain_id(tmp_path)


def _claim_in_child(lock_dir: Path, start: int, hold: bool = False) -> subprocess.Popen:
    """A separate process claiming from ``start``; prints its id (and, with ``hold``,
    keeps the claim until its stdin closes)."""
    code = ("import sys; from pathlib import Path; from bi3d_ros.dds import claim_domain_id; "
            f"print(claim_domain_id(Path({str(lock_dir)!r}), start={start}), flush=True)"
            + ("; sys.stdin.read()" if hold else ""))
    return subprocess.Popen(["python", "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)


def test_concurrent_runs_never_share_a_domain(tmp_path):
    """Runs whose pids would have hashed to one id (same start) each get their own, in
    1..101, and an id comes free when its holder exits, even by SIGKILL."""
    start = 100  # the last id, 101: the next claims wrap around to 1, 2
    mine = claim_domain_id(tmp_path, start=start)
    assert claim_domain_id(tmp_path, start=5) == mine  # one claim per process
    holders = [_claim_in_child(tmp_path, start, hold=True) for _ in range(2)]
    try:
        ids = [int(p.stdout.readline()) for p in holders]
        assert mine == 101 and sorted(ids) == [1, 2]
        assert all(i in DOMAIN_IDS for i in ids)
        holders[0].kill()
        holders[0].wait(10)
        freed = _claim_in_child(tmp_path, 0)
        assert int(freed.communicate(timeout=30)[0]) == ids[0]
    finally:
        for p in holders:
            p.kill()
            p.wait(10)
        release_domain_id(tmp_path)
    again = _claim_in_child(tmp_path, start)
    assert int(again.communicate(timeout=30)[0]) == 101  # released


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


def test_profile_lease_lets_a_killed_node_leave_the_graph_within_seconds():
    # A SIGKILLed participant stays in the ROS graph until its lease expires (Fast DDS:
    # 20 s by default); the liveness checks (bi3d.eval.liveness) see no sooner than that.
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    discovery = ET.parse(fastdds_profile_path()).getroot().find(
        ".//f:participant/f:rtps/f:builtin/f:discovery_config", ns)

    def seconds(tag: str) -> float:
        node = discovery.find(f"f:{tag}", ns)
        return (int(node.findtext("f:sec", namespaces=ns))
                + int(node.findtext("f:nanosec", namespaces=ns)) * 1e-9)

    lease, announce = seconds("leaseDuration"), seconds("leaseAnnouncement")
    assert 1.0 <= lease <= 5.0
    assert announce <= lease / 2  # a lost announcement or two must not expire a live node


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
