"""How close real trajectories come to the sim's trajectory checks (bi3d.sim.execution):
the evidence behind START_TOLERANCE and LIMIT_TOLERANCE, and that neither refuses what the
stack sends.

    python bench/bench_trajectory_checks.py [--queries 60] [--tasks lift_ball ...]

* Planner: trajectories of every ``len/queries``-th query of bench/data/planning_suite.json,
  planned at the Panda's full limits (velocity_scaling 1, the worst case; the node uses
  0.5), times rounded to nanoseconds as a Duration carries them. Reports the largest
  segment velocity and difference-quotient acceleration as a fraction of the limits, and
  how many pass ``validate_trajectory`` from their start.
* Expert demos: each demo cut at its keyposes into trajectories (as
  tests/integration/test_sim_bridge_node.py replays them), replayed in a fresh sim:
  the largest gap between a segment's first point and where the sim stood, the largest
  velocity / acceleration fractions, and which segments the checks refuse. A demo records
  the physics, contacts included, so a refusal there is a recorded glitch, not a command
  the stack sends.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np
from bench_planning_suite import QUERIES, _args  # beside this file

from bi3d import robot
from bi3d.planning import BimanualPlanner, PlannerConfig
from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.env import BimanualSim
from bi3d.sim.execution import (
    TrajectoryError,
    demo_to_trajectory,
    execute_trajectory,
    validate_trajectory,
)
from bi3d.types import JointTrajectoryData

VEL = np.tile(robot.JOINT_VELOCITY_LIMIT, 2)
ACC = np.tile(robot.JOINT_ACCELERATION_LIMIT, 2)
DEFAULT_TASKS = ["lift_ball", "lift_tray", "handover_item", "put_item_in_drawer", "push_box",
                 "sweep_to_dustpan", "pick_plate"]


def ratios(traj: JointTrajectoryData) -> tuple[float, float]:
    """(max |segment velocity| / limit, max |acceleration| / limit) of the arm joints, the
    acceleration from rest to rest as the check computes it."""
    idx = [list(traj.joint_names).index(n) for n in robot.arm_joint_names()]
    q, t = np.asarray(traj.positions)[:, idx], np.asarray(traj.times)
    if len(t) < 2:
        return 0.0, 0.0
    dt = np.diff(t)
    v = np.diff(q, axis=0) / dt[:, None]
    vv = np.vstack([np.zeros(14), v, np.zeros(14)])
    half = np.concatenate([[0.0], dt / 2, [0.0]])
    a = np.diff(vv, axis=0) / (half[:-1] + half[1:])[:, None]
    return float(np.max(np.abs(v) / VEL)), float(np.max(np.abs(a) / ACC))


def planner_part(count: int) -> None:
    queries = json.loads(Path(QUERIES).read_text())["queries"]
    queries = queries[:: max(1, len(queries) // count)][:count]
    planner = BimanualPlanner(PlannerConfig(velocity_scaling=1.0))
    worst_v = worst_a = 0.0
    solved = passed = 0
    try:
        for q in queries:
            args = _args(q)
            result = planner.plan(*args)
            if not result.ok:
                continue
            solved += 1
            traj = result.trajectory
            traj.times = np.round(np.asarray(traj.times) * 1e9) / 1e9
            v, a = ratios(traj)
            worst_v, worst_a = max(worst_v, v), max(worst_a, a)
            try:
                validate_trajectory(traj, args[0])
                passed += 1
            except TrajectoryError as err:
                print(f"  refused {q['id']}: {err.code.name}: {err}")
    finally:
        planner.close()
    print(f"planner, {len(queries)} suite queries at full limits: {solved} solved, "
          f"{passed}/{solved} pass the checks; max velocity {worst_v:.7f}, "
          f"max acceleration {worst_a:.7f} of the limits")


def demo_part(tasks: list[str]) -> None:
    cfg = SceneConfig(cameras=CameraConfig(image_size=64, names=("front",)))
    for task in tasks:
        recorder = BimanualSim(cfg)
        try:
            demo = recorder.expert_demo(task, 0, 3)
        finally:
            recorder.close()
        dt = demo.times[1] - demo.times[0]
        bounds = [0, *demo.keypose_frames]
        segments = [demo_to_trajectory(demo.joint_positions[a:b + 1],
                                       demo.gripper_open[a:b + 1], dt)
                    for a, b in itertools.pairwise(bounds)]
        sim = BimanualSim(cfg)
        gap = worst_v = worst_a = 0.0
        refused = []
        try:
            sim.reset(task, 0, 3)
            for k, traj in enumerate(segments):
                gap = max(gap, float(np.max(np.abs(traj.positions[0, :14]
                                                   - sim.scene.joint_positions()))))
                v, a = ratios(traj)
                worst_v, worst_a = max(worst_v, v), max(worst_a, a)
                try:
                    execute_trajectory(sim.scene, traj)
                except TrajectoryError as err:
                    refused.append(f"segment {k}: {err.code.name}: {err}")
                    break
        finally:
            sim.close()
        print(f"{task:22s} {len(segments):2d} segments: start gap {gap:.4f} rad, velocity "
              f"{worst_v:.2f}, acceleration {worst_a:.2f} of the limits; "
              f"{refused[0] if refused else 'all pass'}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--queries", type=int, default=60)
    parser.add_argument("--tasks", nargs="+", default=DEFAULT_TASKS)
    args = parser.parse_args()
    planner_part(args.queries)
    demo_part(args.tasks)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
