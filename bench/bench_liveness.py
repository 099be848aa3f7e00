"""How soon the stack notices a node killed mid-episode (``bi3d.eval.liveness``).

    python bench/bench_liveness.py --trials 3
    python bench/bench_liveness.py --graph-only --trials 5

One stack of node processes (recorder, sim bridge, planner, policy) and an evaluator
client (``StackClient``) in this process. Per trial and victim (policy, planner, recorder,
sim bridge): an episode runs; once its first keypose was executed and a random further
0-1 s (seeded) have passed, the victim's process group gets SIGKILL; the script records
when the ``episode_status`` naming it arrives (POLICY_LOST, PLANNER_LOST, RECORDER_LOST
from the sim bridge; SIM_BRIDGE_LOST from the planner) and when the evaluator's
``run_episode`` returns, then stops the stack and starts a fresh one for the next trial.
Prints, per victim, the median (min-max) seconds from the kill to each.

A fresh stack per trial, not a restarted victim: a restarted planner gets the latched
(transient local) observation and keypose of the step the dead one never answered and
plans it; that stale trajectory, reaching the sim after the next reset, ended the next
episode with INVALID_TRAJECTORY / STALE when this script restarted only the victim (see
docs/results/reliability.md, Liveness).

The sim bridge runs with ``recorder_node:=recorder`` (it does not watch the recorder by
default), a step limit no episode reaches and the default 120 s step timeout. The policy
is the tests' tiny hold-still policy (trained here, ~20-90 s) unless ``--checkpoint``;
any policy works whose keyposes the planner can reach.

``--graph-only``: what bounds it. A bare rclpy node process is killed with SIGKILL and the
script measures how long it stays in this process's view of the ROS graph, once with the
project's Fast DDS profile (participant lease 3 s) and once with the same profile without
its lease settings (Fast DDS's default, 20 s): the lease the killed participant announced
is what everyone waits out.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from bi3d.codes import EpisodeState

ROOT = Path(__file__).resolve().parents[1]
VICTIMS = ("policy", "planner", "recorder", "sim_bridge")
TASK = "lift_ball"


def node_args(name: str, bags: Path, checkpoint: Path, image_size: int) -> list[str]:
    return {
        "recorder": ["-p", f"output_dir:={bags}"],
        "sim_bridge": ["-p", f"image_size:={image_size}", "-p", "step_limit:=1000",
                       "-p", "recorder_node:=recorder"],
        "planner": [],
        "policy": ["-p", f"checkpoint:={checkpoint}"],
    }[name]


def wait_for(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {what} within {timeout} s")
        time.sleep(0.01)


class Listener:
    """episode_status (with arrival times) and observations, from ``node``'s subscriptions."""

    def __init__(self, node) -> None:
        from bi3d_msgs.msg import EpisodeStatus, Observation
        from bi3d_ros import qos, topics

        self.node = node
        self.lock = threading.Lock()
        self.statuses: list[tuple[float, EpisodeStatus]] = []
        self.observations: list[Observation] = []
        node.create_subscription(EpisodeStatus, topics.EPISODE_STATUS, self._on_status,
                                 qos.STATUS_RECORDER)
        node.create_subscription(Observation, topics.OBSERVATION, self._on_observation,
                                 qos.OBSERVATION)

    def _on_status(self, msg) -> None:
        with self.lock:
            self.statuses.append((time.monotonic(), msg))

    def _on_observation(self, msg) -> None:
        with self.lock:
            self.observations.append(msg)

    def under_way(self, episode_id: str) -> bool:
        """An observation of step >= 1: the episode's first keypose was executed."""
        with self.lock:
            return any(o.episode_id == episode_id and o.step >= 1 for o in self.observations)

    def ended_with(self, episode_id: str, code: int) -> list[float]:
        """Arrival times of ERROR statuses of ``episode_id`` with ``code``."""
        with self.lock:
            return [t for t, s in self.statuses
                    if s.episode_id == episode_id and s.state == EpisodeState.ERROR
                    and s.error_code == code]


def kill_once(client, listener: Listener, victim, code, seed: int, delay: float
              ) -> tuple[float, float, str]:
    """One episode, the victim killed ``delay`` s after its first executed keypose:
    (s to the status naming it, s to the evaluator's result, that result's label)."""
    client.last_episode_id = None  # set again once the reset is answered
    with ThreadPoolExecutor(1) as pool:
        episode = pool.submit(client.run_episode, TASK, 0, seed, 300)
        wait_for(lambda: client.last_episode_id is not None or episode.done(), 120,
                 "reset reply")
        episode_id = client.last_episode_id
        wait_for(lambda: listener.under_way(episode_id) or episode.done(), 120,
                 "executed keypose")
        if episode.done():
            raise RuntimeError(f"episode ended before the kill: {episode.result()}")
        time.sleep(delay)
        killed = time.monotonic()
        os.killpg(victim.pid, signal.SIGKILL)
        victim.wait(10)
        wait_for(lambda: bool(listener.ended_with(episode_id, code)), 120,
                 f"{code.name} status")
        status_at = listener.ended_with(episode_id, code)[0]
        result = episode.result()
        evaluated = time.monotonic()
    label = result.failure.label if result.failure else result.state.name
    return status_at - killed, evaluated - killed, label


VICTIM_NODE = r"""
import rclpy
from rclpy.node import Node
rclpy.init()
node = Node("liveness_victim", namespace="/bi3d")
print("up", flush=True)
rclpy.spin(node)
"""


def graph_departures(trials: int, profile: Path) -> list[float]:
    """Seconds a SIGKILLed node whose participant uses ``profile`` stays in the graph."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from bi3d_ros.liveness import graph_nodes

    context = Context()
    rclpy.init(context=context)
    observer = Node("liveness_observer", namespace="/bi3d", context=context)
    env = {**os.environ, "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)}
    out = []
    try:
        for _ in range(trials):
            child = subprocess.Popen([sys.executable, "-c", VICTIM_NODE], env=env,
                                     stdout=subprocess.PIPE, start_new_session=True)
            try:
                child.stdout.readline()
                wait_for(lambda: "/bi3d/liveness_victim" in graph_nodes(observer), 60,
                         "the victim in the graph")
            finally:
                os.killpg(child.pid, signal.SIGKILL)
                child.wait(10)
            killed = time.monotonic()
            wait_for(lambda: "/bi3d/liveness_victim" not in graph_nodes(observer), 120,
                     "the victim to leave the graph")
            out.append(time.monotonic() - killed)
    finally:
        observer.destroy_node()
        rclpy.try_shutdown(context=context)
    return out


def graph_only(trials: int) -> int:
    from bi3d_ros.dds import fastdds_profile_path

    project = fastdds_profile_path()
    default_lease = Path(tempfile.mkdtemp(prefix="bench_liveness_")) / "no_lease.xml"
    default_lease.write_text(re.sub(r"\s*<builtin>.*?</builtin>", "", project.read_text(),
                                    flags=re.S))
    print(f"a SIGKILLed node's time in the ROS graph, {trials} trial(s) (median, min-max)")
    print("| victim's Fast DDS profile | seconds in the graph after the kill |")
    print("|---|---:|")
    for label, profile in (("bi3d (lease 3 s)", project),
                           ("bi3d without its lease (Fast DDS default)", default_lease)):
        times = graph_departures(trials, profile)
        print(f"| {label} | {statistics.median(times):.2f} ({min(times):.2f}-"
              f"{max(times):.2f}) |", flush=True)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=3, help="kills per victim")
    parser.add_argument("--victims", nargs="+", default=list(VICTIMS), choices=VICTIMS)
    parser.add_argument("--checkpoint", type=Path,
                        help="policy checkpoint (default: train the tests' hold-still policy)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the kill delays")
    parser.add_argument("--graph-only", action="store_true",
                        help="only how long a killed bare node stays in the ROS graph, with "
                        "and without the project profile's lease")
    args = parser.parse_args()

    from bi3d_ros.dds import apply_isolated_run_defaults

    apply_isolated_run_defaults()
    if args.graph_only:
        return graph_only(args.trials)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from bi3d.eval.liveness import EPISODE_CODES, Peer
    from bi3d.policy.interface import load_checkpoint
    from bi3d_ros import topics
    from bi3d_ros.evaluation import StackClient
    from bi3d_ros.launch import NodeProcess

    workdir = Path(tempfile.mkdtemp(prefix="bench_liveness_"))
    checkpoint = args.checkpoint
    if checkpoint is None:
        sys.path.insert(0, str(ROOT))
        from tests.integration.stack import train_hold_still_policy

        print("training the hold-still policy ...", flush=True)
        checkpoint = train_hold_still_policy(workdir / "hold.pt")
    image_size = int(load_checkpoint(checkpoint)["config"]["vision"]["image_size"])
    bags = workdir / "bags"

    def start_stack(n: int) -> dict[str, NodeProcess]:
        return {name: NodeProcess(name, node_args(name, bags, checkpoint, image_size),
                                  workdir / f"{name}-{n}.log") for name in VICTIMS}

    rclpy.init()
    client = StackClient()
    listener = Listener(Node("liveness_bench", namespace=topics.NAMESPACE))
    executor = SingleThreadedExecutor()
    executor.add_node(client)
    executor.add_node(listener.node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    rng = random.Random(args.seed)
    rows: dict[str, list[tuple[float, float, str]]] = {v: [] for v in args.victims}
    stacks = 0
    nodes: dict[str, NodeProcess] = {}
    try:
        for trial in range(args.trials):
            for victim in args.victims:
                code = EPISODE_CODES[Peer(victim)]
                nodes = start_stack(stacks)
                client.wait_for_stack(timeout=180, require_recorder=True)
                row = kill_once(client, listener, nodes[victim], code, 100_000 + stacks,
                                rng.uniform(0.0, 1.0))
                rows[victim].append(row)
                print(f"trial {trial} {victim:>10}: {code.name} after {row[0]:.2f} s, "
                      f"evaluator {row[2]} after {row[1]:.2f} s", flush=True)
                stacks += 1
                for node in nodes.values():
                    node.stop()
    finally:
        executor.shutdown()
        spinner.join(timeout=5)
        client.destroy_node()
        listener.node.destroy_node()
        rclpy.try_shutdown()
        for node in nodes.values():
            node.stop()

    print(f"\nkill -9 mid-episode, {args.trials} trial(s) per node; seconds from the kill "
          "(median, min-max)")
    print("| node killed | status (code) | status after | evaluator result | result after |")
    print("|---|---|---:|---|---:|")
    for victim, trials in rows.items():
        if not trials:
            continue
        status = [t[0] for t in trials]
        evaluated = [t[1] for t in trials]
        labels = sorted({t[2] for t in trials})
        print(f"| {victim} | {EPISODE_CODES[Peer(victim)].name} | "
              f"{statistics.median(status):.2f} ({min(status):.2f}-{max(status):.2f}) | "
              f"{', '.join(labels)} | {statistics.median(evaluated):.2f} "
              f"({min(evaluated):.2f}-{max(evaluated):.2f}) |")
    print(f"logs: {workdir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
