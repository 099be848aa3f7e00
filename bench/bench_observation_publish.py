"""Observation rate of the sim bridge path: render the cameras, convert to messages and
publish to a subscriber in another process (the recorder), at 128² and 256² in one run.

    python bench/bench_observation_publish.py --repeats 10
    python bench/bench_observation_publish.py --repeats 10 --overhead

Prints seconds per observation for render alone and for render + convert + publish,
per image size, and the 256²/128² ratio of the full path. ``--overhead`` also measures
the six PerAct2 views (the five plus the optional overhead camera), alternating five and
six in ``--rounds`` rounds so load on a shared machine hits both alike, and prints the
six/five ratio per size.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.env import BimanualSim
from bi3d.types import CAMERA_NAMES
from bi3d_ros.dds import apply_isolated_run_defaults
from bi3d_ros.launch import NodeProcess, wait_until

SIX = (*CAMERA_NAMES, "overhead")


def measure(size: int, repeats: int, publisher, node,
            cameras: tuple[str, ...] = CAMERA_NAMES) -> tuple[float, float]:
    from bi3d_ros.conversions import observation_to_msg

    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=size, names=cameras)))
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
    parser.add_argument("--overhead", action="store_true",
                        help="also measure six cameras (with the overhead view)")
    parser.add_argument("--rounds", type=int, default=2,
                        help="with --overhead: alternating five/six rounds per size")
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
        configs = [CAMERA_NAMES, SIX] if args.overhead else [CAMERA_NAMES]
        runs: dict[tuple[int, tuple[str, ...]], list[tuple[float, float]]] = {}
        for r in range(args.rounds if args.overhead else 1):
            for size in (128, 256):
                for cams in configs if r % 2 == 0 else configs[::-1]:
                    runs.setdefault((size, cams), []).append(
                        measure(size, args.repeats, pub, node, cams))
        mean = {k: (sum(x[0] for x in v) / len(v), sum(x[1] for x in v) / len(v))
                for k, v in runs.items()}
        results = {size: m for (size, cams), m in mean.items() if cams == CAMERA_NAMES}
        six = {size: m for (size, cams), m in mean.items() if cams == SIX}
        pub.wait_for_all_acked(Duration(seconds=30))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        recorder.stop()
    for label, res in (("5 cameras", results), ("6 cameras", six)):
        for size, (render, full) in res.items():
            print(f"{label} {size}x{size}: render {1000 * render:.0f} ms, "
                  f"render+convert+publish {1000 * full:.0f} ms per observation "
                  f"({1 / full:.2f} Hz)")
    print(f"ratio 256/128 (render+convert+publish): {results[256][1] / results[128][1]:.2f}")
    for size in six:
        print(f"ratio 6/5 cameras at {size}x{size} (render+convert+publish): "
              f"{six[size][1] / results[size][1]:.2f}, render only "
              f"{six[size][0] / results[size][0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
