"""Two real node processes, started through scripts/run_node.sh, pass an Observation with
five 256x256 RGB-D views and a BimanualKeypose over DDS confined to loopback; the recorder
writes them to an MCAP bag and every field arrives intact."""

from __future__ import annotations

import os
import signal

from rclpy.serialization import deserialize_message

from bi3d.data.bags import bag_metadata, read_bag
from bi3d.samples import sample_keypose, sample_observation
from bi3d_msgs.msg import BimanualKeypose, Observation
from bi3d_ros.conversions import keypose_to_msg, observation_to_msg
from bi3d_ros.dds import fastdds_profile_path
from bi3d_ros.launch import NodeProcess, process_environment, wait_until

DDS_VARS = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE",
            "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION")
SEED, COUNT = 11, 3


def test_messages_cross_processes_intact_on_loopback(tmp_path):
    # Start from an environment without DDS settings: the entry script must supply them.
    env = {k: v for k, v in os.environ.items() if k not in DDS_VARS}
    bag = tmp_path / "transport_bag"
    recorder = NodeProcess(
        "recorder",
        ["-p", f"bag_path:={bag}", "-p", "topics:=[observation, keypose]",
         "-p", "metadata:=[check=transport]"],
        tmp_path / "recorder.log", env)
    publisher = None
    try:
        wait_until(lambda: "recording 2 topics" in recorder.log(), 30, "the recorder to start")
        node_env = process_environment(recorder.pid)
        assert node_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert os.path.samefile(node_env["FASTRTPS_DEFAULT_PROFILES_FILE"], fastdds_profile_path())
        publisher = NodeProcess(
            "sample_publisher",
            ["-p", f"seed:={SEED}", "-p", f"count:={COUNT}", "-p", "image_size:=256",
             "-p", "rate_hz:=5.0"],
            tmp_path / "publisher.log", env)
        assert publisher.wait(timeout=60) == 0, publisher.log()
    finally:
        if publisher is not None:
            publisher.stop()
        assert recorder.stop() == 0, recorder.log()

    assert bag_metadata(bag) == {"check": "transport"}
    messages = list(read_bag(bag))
    observations = [deserialize_message(m.cdr, Observation) for m in messages
                    if m.topic == "/bi3d/observation"]
    keyposes = [deserialize_message(m.cdr, BimanualKeypose) for m in messages
                if m.topic == "/bi3d/keypose"]
    assert [o.step for o in observations] == list(range(COUNT))
    assert [k.step for k in keyposes] == list(range(COUNT))
    for obs in observations:
        assert len(obs.cameras) == 5
        assert all((c.rgb.height, c.rgb.width) == (256, 256) for c in obs.cameras)
        assert obs == observation_to_msg(sample_observation(SEED, obs.step, 256))
    for kp in keyposes:
        assert kp == keypose_to_msg(sample_keypose(SEED, kp.step))


def test_recorder_finalises_its_bag_on_sigterm(tmp_path):
    bag = tmp_path / "sigterm_bag"
    recorder = NodeProcess("recorder", ["-p", f"bag_path:={bag}",
                                        "-p", "topics:=[observation, keypose]"],
                           tmp_path / "recorder.log")
    publisher = None
    try:
        wait_until(lambda: "recording 2 topics" in recorder.log(), 30, "the recorder to start")
        publisher = NodeProcess("sample_publisher", ["-p", "count:=2", "-p", "image_size:=32"],
                                tmp_path / "publisher.log")
        assert publisher.wait(timeout=60) == 0, publisher.log()
    finally:
        if publisher is not None:
            publisher.stop()
        assert recorder.stop(signal.SIGTERM) == 0, recorder.log()
    steps = sorted(m.message.step for m in read_bag(bag, ["/bi3d/keypose"]))
    assert steps == [0, 1]
