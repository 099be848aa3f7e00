"""Overhead of the ROS stack: the same closed-loop episodes through the stack's node
processes over DDS, and in one process without ROS, measured in the same run.

    python bench/bench_stack.py --checkpoint checkpoints/bi3d_cpu.pt --tasks lift_ball \
        --episodes 3 --step-limit 6

Prints episodes per minute for both and their ratio (stack time / in-process time;
target <= 1.15). Both sides render 128² views (or the checkpoint's size), run the same
policy with 1 torch thread, and plan with the same planner settings.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import threading
import time
from pathlib import Path

import torch

from bi3d.eval.closed_loop import run_episode
from bi3d.planning import BimanualPlanner, PlannerConfig
from bi3d.policy.interface import load_checkpoint
from bi3d.policy.loading import load_policy
from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.env import BimanualSim
from bi3d_ros.dds import apply_isolated_run_defaults

ROOT = Path(__file__).resolve().parents[1]

SEED_START = 100_000


def in_process(args, image_size: int) -> tuple[float, list]:
    torch.set_num_threads(1)
    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=image_size)))
    planner = BimanualPlanner(PlannerConfig(time_budget=2.0, velocity_scaling=0.5))
    policy = load_policy(args.checkpoint)
    results = []
    start = time.perf_counter()
    for task in args.tasks:
        for i in range(args.episodes):
            policy.reset()
            results.append(run_episode(sim, planner, policy.predict, task, 0, SEED_START + i,
                                       args.step_limit))
    elapsed = time.perf_counter() - start
    sim.close()
    planner.close()
    return elapsed, results


def over_ros(args, image_size: int, workdir: Path) -> tuple[float, list]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from bi3d_ros.evaluation import StackClient
    from bi3d_ros.launch import NodeProcess

    nodes = [
        NodeProcess("sim_bridge", ["-p", f"image_size:={image_size}",
                                   "-p", f"step_limit:={args.step_limit}"],
                    workdir / "sim_bridge.log"),
        NodeProcess("planner", ["-p", "time_budget:=2.0", "-p", "velocity_scaling:=0.5"],
                    workdir / "planner.log"),
        NodeProcess("policy", ["-p", f"checkpoint:={args.checkpoint}"], workdir / "policy.log"),
    ]
    rclpy.init()
    client = StackClient()
    executor = SingleThreadedExecutor()
    executor.add_node(client)
    threading.Thread(target=executor.spin, daemon=True).start()
    try:
        client.wait_for_stack(timeout=120)
        results = []
        start = time.perf_counter()
        for task in args.tasks:
            for i in range(args.episodes):
                results.append(client.run_episode(task, 0, SEED_START + i, timeout=900))
        elapsed = time.perf_counter() - start
    finally:
        executor.shutdown()
        client.destroy_node()
        rclpy.try_shutdown()
        for node in nodes:
            node.stop()
    return elapsed, results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, default=ROOT / "checkpoints/bi3d_cpu.pt")
    parser.add_argument("--tasks", nargs="+", default=["lift_ball"])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--step-limit", type=int, default=6)
    args = parser.parse_args()
    apply_isolated_run_defaults()
    image_size = int(load_checkpoint(args.checkpoint)["config"]["vision"]["image_size"])
    workdir = Path(tempfile.mkdtemp(prefix="bench_stack_"))
    try:
        t_local, local = in_process(args, image_size)
        t_ros, ros = over_ros(args, image_size, workdir)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    n = len(local)
    same = sum(a.steps == b.steps and a.success == b.success for a, b in
               zip(local, ros, strict=True))
    print(f"episodes: {n} ({', '.join(args.tasks)}), step limit {args.step_limit}")
    print(f"in-process: {t_local:.1f} s, {60 * n / t_local:.2f} episodes/min, "
          f"steps {[r.steps for r in local]}")
    print(f"ROS stack:  {t_ros:.1f} s, {60 * n / t_ros:.2f} episodes/min, "
          f"steps {[r.steps for r in ros]}")
    print(f"same outcome (steps and success) in {same}/{n} episodes")
    print(f"overhead ratio (stack / in-process time): {t_ros / t_local:.3f} (target <= 1.15)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
