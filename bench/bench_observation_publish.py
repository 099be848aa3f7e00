"""Observation rate of the sim bridge path: render five cameras, convert to messages and
publish to a subscriber in another process (the recorder), at 128² and 256² in one run.

    python bench/bench_observation_publish.py --repeats 10

Prints seconds per observation for render alone and for render + convert + publish,
per image size, and the 256²/128² ratio of the full path.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.env import BimanualSim
from bi3d_ros.dds import apply_isolated_run_defaults
from bi3d_ros.launch import NodeProcess, wait_until


def measure(size: int, repeats: int, publisher, node) -> tuple[float, float]:
    from bi3d_ros.conversions import observation_to_msg

    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=size)))
    try:
        sim.reset("lift_tray", 0, 0)
        sim.observation("bench", 0)  # warm-up
        t = time.perf_counter()
        for _ in range(repeats):
            sim.observation("bench", 0)
        render = (time.perf_counter() - t) / repeats
        t = time.perf_counter()
        for i in range(repeats):
            publisher.publish(observation_to_msg(sim.observation("bench", i)))
        full = (time.perf_counter() - t) / repeats
    finally:
        sim.close()
    return render, full


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    apply_isolated_run_defaults()
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node

    from bi3d_msgs.msg import Observation
    from bi3d_ros import qos, topics

    tmp = Path(tempfile.mkdtemp(prefix="bench_obs_"))
    recorder = NodeProcess("recorder", ["-p", f"bag_path:={tmp / 'bag'}",
                                        "-p", "topics:=[observation]"], tmp / "recorder.log")
    rclpy.init()
    node = Node("bench_publisher", namespace=topics.NAMESPACE)
    pub = node.create_publisher(Observation, topics.OBSERVATION, qos.OBSERVATION)
    try:
        wait_until(lambda: pub.get_subscription_count() > 0, 30, "the recorder")
        results = {size: measure(size, args.repeats, pub, node) for size in (128, 256)}
        pub.wait_for_all_acked(Duration(seconds=30))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        recorder.stop()
    for size, (render, full) in results.items():
        print(f"{size}x{size}: render {1000 * render:.0f} ms, render+convert+publish "
              f"{1000 * full:.0f} ms per observation ({1 / full:.2f} Hz)")
    print(f"ratio 256/128 (render+convert+publish): {results[256][1] / results[128][1]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
