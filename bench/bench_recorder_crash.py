"""What ``kill -9`` of the recorder loses, and what bounds its memory under a flood.

    python bench/bench_recorder_crash.py --trials 5
    python bench/bench_recorder_crash.py --trials 0 --flood 200 --image-size 256

Crash trials: a recorder process (one bag per episode, default ``flush_period``) records
one episode: an episode_status, an Observation (five cameras, ``--image-size``²) and a
BimanualKeypose every 0.1 s for ``--seconds`` s; it is killed with SIGKILL while the
messages still flow, at a point drawn per trial (seeded). The script shows what the kill
left, runs ``bi3d_bag_reindex`` on it (the CLI, as a user would), reads the result with
rosbags and prints, per topic, messages recovered / published and how old the oldest lost
message was at the kill (the loss window). Losses before the recovered tail (DDS dropping
a sample, not the crash) are counted apart.

Flood: ``--flood N`` observations of an episode no status ever announces are published
at a recorder with the default ``pending_bytes_limit`` and one with the cap raised to
16 GiB (no cap in effect), and each recorder's resident memory (VmRSS) and peak (VmHWM) are
printed before and after, with the drops the capped one reported on ``recorder_status``.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bi3d_ros.dds import apply_isolated_run_defaults
from bi3d_ros.launch import NodeProcess, wait_until


def reindex_command() -> list[str]:
    """``bi3d_bag_reindex`` where it is installed, else the same module through python."""
    exe = shutil.which("bi3d_bag_reindex")
    return [exe] if exe else [sys.executable, "-m", "bi3d.data.reindex"]


def memory_kib(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM (peak) of a process, KiB (Linux /proc)."""
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0])
    return out


class Publisher:
    """Episode statuses, observations and keyposes from this process, on a private
    context; also collects the recorder's reports."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from bi3d_msgs.msg import BimanualKeypose, EpisodeStatus, Observation
        from bi3d_ros import conversions, qos, topics

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("bench_crash", namespace=topics.NAMESPACE, context=self.context)
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.status = self.node.create_publisher(EpisodeStatus, topics.EPISODE_STATUS,
                                                 qos.STATUS_RECORDER)
        self.observation = self.node.create_publisher(Observation, topics.OBSERVATION, deep)
        self.keypose = self.node.create_publisher(BimanualKeypose, topics.KEYPOSE, deep)
        self.reports = []
        self.node.create_subscription(
            DiagnosticStatus, topics.RECORDER_STATUS,
            lambda m: self.reports.append(conversions.recorder_report_from_msg(m)),
            qos.STATUS_RECORDER)
        self.conv = conversions

        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def matched(self) -> bool:
        return all(p.get_subscription_count() > 0
                   for p in (self.status, self.observation, self.keypose))

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def crash_trial(tmp: Path, trial: int, seconds: float, image_size: int, seed: int) -> dict:
    from rosbags.rosbag2 import Reader

    from bi3d.codes import EpisodeErrorCode, EpisodeState, RecorderEvent
    from bi3d.data.bags import read_bag
    from bi3d.samples import sample_keypose, sample_observation
    from bi3d.types import CAMERA_NAMES

    rng = random.Random(seed * 1000 + trial)
    kill_after = seconds * rng.uniform(0.6, 1.0)  # s after the first message
    bags = tmp / f"trial{trial}"
    recorder = NodeProcess("recorder", ["-p", f"output_dir:={bags}",
                                        "-p", "topics:=[episode_status, observation, keypose]"],
                           tmp / f"recorder{trial}.log")
    pub = Publisher()
    episode = f"crash-{trial}"
    # Messages are made before the clock starts, so making them does not pace the stream.
    steps = int(seconds / 0.1) + 1
    observations, keyposes = [], []
    for step in range(steps):
        obs = pub.conv.observation_to_msg(sample_observation(seed, step, image_size))
        obs.episode_id, obs.step = episode, step
        kp = pub.conv.keypose_to_msg(sample_keypose(seed, step))
        kp.episode_id, kp.step = episode, step
        observations.append(obs)
        keyposes.append(kp)
    sent: dict[str, list[float]] = {"/bi3d/observation": [], "/bi3d/keypose": []}
    try:
        wait_until(lambda: "recording 3 topics" in recorder.log(), 60, "the recorder")
        wait_until(lambda: pub.matched(), 30, "the recorder's match")
        pub.status.publish(pub.conv.episode_status_to_msg(
            episode, "lift_ball", 0, seed, 0, 25, EpisodeState.RUNNING,
            EpisodeErrorCode.NONE, "", 0.0))
        wait_until(lambda: any(r is not None and r.event == RecorderEvent.STATUS_RECORDED
                               for r in pub.reports), 30, "the recorder's report")
        start = time.monotonic()
        for step in range(steps):
            due = start + 0.1 * step
            if due - start > kill_after:
                break
            time.sleep(max(0.0, due - time.monotonic()))
            pub.observation.publish(observations[step])
            sent["/bi3d/observation"].append(time.monotonic())
            pub.keypose.publish(keyposes[step])
            sent["/bi3d/keypose"].append(time.monotonic())
        time.sleep(max(0.0, start + kill_after - time.monotonic()))
        killed_at = time.monotonic()
        os.killpg(recorder.pid, 9)
        recorder.wait(timeout=15)
    finally:
        pub.close()
        recorder.stop()
    bag = bags / episode
    left = sorted(p.name for p in bag.iterdir())
    try:
        Reader(bag).open()
        readable = "opens"
    except Exception as err:  # what rosbags says is the point here
        readable = f"refuses: {type(err).__name__}"
    done = subprocess.run([*reindex_command(), str(bag)], capture_output=True, text=True,
                          timeout=300)
    recovered: dict[str, list[int]] = {topic: [] for topic in sent}
    if done.returncode == 0:
        for m in read_bag(bag, list(sent)):
            recovered[m.topic].append(m.message.step)
    per_topic = {}
    for topic, times in sent.items():
        got = set(recovered[topic])
        last = max(got, default=-1)
        tail = [s for s in range(len(times)) if s > last]
        per_topic[topic] = {
            "published": len(times), "recovered": len(got),
            "lost_mid": sum(1 for s in range(last) if s not in got),
            "lost_tail": len(tail),
            "window_s": killed_at - times[tail[0]] if tail else 0.0,
        }
    return {"trial": trial, "kill_after_s": kill_after, "left": left, "rosbags": readable,
            "reindex": (done.stdout + done.stderr).strip(), "topics": per_topic,
            "cameras": len(CAMERA_NAMES)}


def flood(tmp: Path, count: int, image_size: int, limit: int | None) -> dict:
    from bi3d.codes import RecorderEvent
    from bi3d.samples import sample_observation

    args = ["-p", f"output_dir:={tmp / 'flood'}", "-p", "topics:=[observation]"]
    if limit is not None:
        args += ["-p", f"pending_bytes_limit:={limit}"]
    recorder = NodeProcess("recorder", args, tmp / f"flood{limit}.log")
    pub = Publisher()
    msg = pub.conv.observation_to_msg(sample_observation(0, 0, image_size))
    msg.episode_id = "never-announced"
    try:
        wait_until(lambda: "recording 1 topics" in recorder.log(), 60, "the recorder")
        wait_until(lambda: pub.observation.get_subscription_count() > 0, 30, "its match")
        time.sleep(1.0)  # settle after start-up
        before = memory_kib(recorder.pid)
        for step in range(count):
            msg.step = step
            pub.observation.publish(msg)
            time.sleep(0.02)
        from rclpy.duration import Duration

        pub.observation.wait_for_all_acked(Duration(seconds=120))
        time.sleep(2.0)  # the reports' way back
        after = memory_kib(recorder.pid)
    finally:
        pub.close()
        recorder.stop()
    dropped = [r for r in pub.reports if r is not None
               and r.event == RecorderEvent.PENDING_DROPPED]
    return {"limit": limit, "before": before, "after": after,
            "dropped": max((r.pending_dropped for r in dropped), default=0)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=5, help="kill -9 trials")
    parser.add_argument("--seconds", type=float, default=4.0, help="episode length per trial")
    parser.add_argument("--image-size", type=int, default=64, help="camera image side, px")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--flood", type=int, default=0,
                        help="observations of an unannounced episode (0: no flood run)")
    args = parser.parse_args()
    apply_isolated_run_defaults()
    tmp = Path(tempfile.mkdtemp(prefix="bench_crash_"))
    print(f"work dir {tmp}; ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}")
    totals = {"published": 0, "recovered": 0, "lost_mid": 0, "lost_tail": 0}
    windows = []
    for trial in range(args.trials):
        r = crash_trial(tmp, trial, args.seconds, args.image_size, args.seed)
        print(f"trial {trial}: killed {r['kill_after_s']:.2f} s in; left {r['left']}; "
              f"rosbags {r['rosbags']}")
        print(f"  {r['reindex']}")
        for topic, t in r["topics"].items():
            print(f"  {topic}: recovered {t['recovered']}/{t['published']}, lost at the tail "
                  f"{t['lost_tail']} (oldest {t['window_s']:.2f} s before the kill), "
                  f"lost mid-stream {t['lost_mid']}")
            for key in totals:
                totals[key] += t[key]
            windows.append(t["window_s"])
    if args.trials:
        print(f"all trials ({args.image_size}² images): recovered {totals['recovered']}/"
              f"{totals['published']} messages; lost at the tail {totals['lost_tail']}, "
              f"mid-stream {totals['lost_mid']}; loss window max {max(windows):.2f} s, "
              f"mean {sum(windows) / len(windows):.2f} s")
    if args.flood:
        from bi3d_ros.episode_bags import DEFAULT_PENDING_BYTES

        for limit in (None, 2**34):
            f = flood(tmp, args.flood, args.image_size, limit)
            cap = f"{(limit or DEFAULT_PENDING_BYTES) / 2**20:.0f} MiB"
            print(f"flood of {args.flood} observations ({args.image_size}²), "
                  f"pending_bytes_limit {cap}: VmRSS {f['before']['VmRSS'] / 1024:.0f} -> "
                  f"{f['after']['VmRSS'] / 1024:.0f} MiB, peak {f['after']['VmHWM'] / 1024:.0f}"
                  f" MiB; dropped at the cap (reported): {f['dropped']}")
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
