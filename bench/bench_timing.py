"""Time parameterisation: toppra through collision-checked blends (the planner's) against the
old rest-to-rest trapezoid that stopped at every vertex (bench/trapezoid_baseline.py).

    source scripts/env.sh
    python bench/bench_timing.py                                 # all three parts, defaults
    python bench/bench_timing.py --tasks push_box lift_tray --episodes 2 --split train
    python bench/bench_timing.py --no-episodes                   # parts 1 and 2 only

One run, three parts, each old against new on the same input:

1. Paths: the stored solution paths of bench/data/planning_queries.json (bench_planning.py's
   52 queries, planned by this planner), each time-parameterised both ways in that query's
   collision world. Reported: trajectory duration, compute time (the new one includes its
   blend collision checks), median and median ratio, for all paths and for the paths with
   interior vertices; vertices blended or stopped at; the largest distance of the curve
   from the polyline and of the executed chords (linear interpolation between samples) from
   the curve; the largest joint velocity / acceleration over its limit, sampled at 1 kHz;
   whether every output sample is collision-free.
2. Suite paths: the queries of bench/data/planning_suite.json (every expert keypose from the
   state the expert reached it in, over the PerAct2 evaluation resets; bench_planning_suite.py)
   planned by the product planner; every path it time-parameterises is parameterised both
   ways in the planner's collision world of that query. Reported as in part 1.
3. Episodes: the expert's keyposes through the planner and simulator
   (bi3d.eval.closed_loop.run_episode, as ``bi3d_benchmark --agent expert``), each episode
   run twice, once with the trapezoid planner and once with the product planner, each in
   a fresh process (OMPL's random generator is process-wide). Reported per episode:
   success, steps, the planned trajectories' total duration (arm motion + gripper phases)
   and the simulated execution time (control frames executed x frame period, settling
   included), plus the wall time of the execute stage; median and ratio new/old. In the
   product planner's run every planned path is also parameterised with the trapezoid, so
   the episodes' own paths get a same-path duration comparison too.

Durations and simulated times are deterministic; compute and wall times are this machine's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from bench_planning import OPEN, _load, _objects  # beside this file (on sys.path as a script)
from bench_planning_suite import QUERIES as SUITE
from bench_planning_suite import _args as suite_args
from trapezoid_baseline import TrapezoidPlanner, parameterize_trapezoid

from bi3d import robot
from bi3d.eval.benchmark import BENCHMARKS, Split
from bi3d.planning import BimanualPlanner, PlannerConfig
from bi3d.planning.trajectory import TimedPath, TimeParameterisedPath
from bi3d.types import JointTrajectoryData

VARIANTS = ("trapezoid", "toppra")  # old, new
DENSE = 1e-3  # s between the samples the limits are checked at


@dataclass
class PathRow:
    """One path parameterised both ways."""

    source: str
    vertices: int
    old_s: float  # duration
    new_s: float
    old_ms: float  # compute time
    new_ms: float
    blended: int = 0
    stops: int = 0
    deviation: float = 0.0  # rad, curve from polyline (bound by construction)
    chord: float = 0.0  # rad, linear interpolation between samples from the curve
    over_limit: float = 0.0  # max(|qd| / vmax, |qdd| / amax) at 1 kHz
    collides: bool = False  # an output sample of the new trajectory collides
    old_collides: bool = False  # ... of the old one


@dataclass
class EpisodeRow:
    task: str
    variation: int
    seed: int
    variant: str
    success: bool
    steps: int
    planned_s: float  # sum of the executed trajectories' durations
    executed_s: float  # simulated time executing them (frames x frame_dt)
    execute_wall_s: float
    plan_wall_s: float  # the bench's own measuring left out
    outcome: str
    paths: list[PathRow] = field(default_factory=list)


def _measure(planner: BimanualPlanner, path: np.ndarray, source: str,
             check_samples: bool) -> PathRow:
    """``path`` (K, 14) both ways, in the planner's current collision world."""
    res, period = planner.config.checking_resolution, planner.config.sample_period
    t = time.perf_counter()
    old = parameterize_trapezoid(path, planner.vel_limit, planner.acc_limit)
    old_ms = (time.perf_counter() - t) * 1000
    t = time.perf_counter()
    new = BimanualPlanner.parameterise(planner, path, res)
    new_ms = (time.perf_counter() - t) * 1000
    assert isinstance(new, TimedPath)
    row = PathRow(source, len(path), old.duration, new.duration, old_ms, new_ms,
                  blended=int(np.sum(new.blend_tolerance > 0)), stops=len(new.stops),
                  deviation=new.deviation)
    if not check_samples:
        return row
    times, q, _, _ = new.sample(period)
    if len(times) > 1:
        mid_t = 0.5 * (times[:-1] + times[1:])
        chords = 0.5 * (q[:-1] + q[1:])
        curve = np.array([new.position_at(x) for x in mid_t])
        row.chord = float(np.max(np.linalg.norm(chords - curve, axis=1)))
    dense = [new.state_at(x) for x in np.arange(0.0, new.duration, DENSE)]
    if dense:
        qd = np.array([s[1] for s in dense])
        qdd = np.array([s[2] for s in dense])
        row.over_limit = max(float(np.max(np.abs(qd) / planner.vel_limit)),
                             float(np.max(np.abs(qdd) / planner.acc_limit)))
    row.collides = not all(planner.world.is_valid(p) for p in q)
    row.old_collides = not all(planner.world.is_valid(p) for p in old.sample(period)[1])
    return row


def run_paths(seed: int) -> list[PathRow]:
    """Part 1: the committed planning queries' solution paths, old against new."""
    planner = BimanualPlanner(PlannerConfig(seed=seed))
    rows = []
    queries = _load()
    warm = np.array(queries[0]["solution"])
    _measure(planner, warm, "warm-up", False)
    for q in queries:
        start = np.array(q["start"])
        planner.world.set_objects(_objects(q), start)
        planner.world.set_fingers(OPEN)
        planner.world.set_ignore_collision(False, False)
        rows.append(_measure(planner, np.array(q["solution"]), q["id"], True))
    planner.close()
    return rows


class _RecordingPlanner(BimanualPlanner):
    """The product planner; each path it parameterises is also measured both ways."""

    def __init__(self, config: PlannerConfig) -> None:
        super().__init__(config)
        self.rows: list[PathRow] = []
        self.measure_s = 0.0  # wall time of the measuring, to leave out of the plan time

    def parameterise(self, path: np.ndarray, resolution: float) -> TimeParameterisedPath:
        t = time.perf_counter()
        self.rows.append(_measure(self, path, "episode", True))
        self.measure_s += time.perf_counter() - t
        return super().parameterise(path, resolution)


def run_suite(seed: int) -> tuple[list[PathRow], int, int]:
    """Part 2: the suite's queries planned by the product planner; (rows, solved, queries)."""
    queries = json.loads(SUITE.read_text())["queries"]
    planner = _RecordingPlanner(PlannerConfig(seed=seed))
    planner.plan(*suite_args(queries[0]))  # warm-up: imports, first IK
    planner.rows.clear()
    solved = sum(planner.plan(*suite_args(q)).ok for q in queries)
    planner.close()
    return planner.rows, solved, len(queries)


def _episode(args: tuple[str, int, int, str, int]) -> EpisodeRow:
    """One expert episode with one variant, in this (fresh) process."""
    from bi3d.eval.closed_loop import ExpertKeyposes, run_episode
    from bi3d.sim.config import CameraConfig, SceneConfig
    from bi3d.sim.env import BimanualSim

    task, variation, seed, variant, step_limit = args

    class CountingSim(BimanualSim):
        """Adds up what it executes: trajectory durations and simulated frames."""

        planned = 0.0
        frames = 0

        def execute(self, trajectory: JointTrajectoryData) -> int:
            n = super().execute(trajectory)
            self.planned += float(trajectory.times[-1] - trajectory.times[0])
            self.frames += n
            return n

    sim = CountingSim(SceneConfig(cameras=CameraConfig(image_size=64, names=("front",))))
    planner = TrapezoidPlanner() if variant == "trapezoid" else _RecordingPlanner(PlannerConfig())
    expert = ExpertKeyposes(sim)
    r = run_episode(sim, planner, expert, task, variation, seed, step_limit,
                    on_reset=expert.reset)
    rows, measure_s = [], 0.0
    if isinstance(planner, _RecordingPlanner):
        rows, measure_s = planner.rows, planner.measure_s
    row = EpisodeRow(task, variation, seed, variant, r.success, r.steps, sim.planned,
                     sim.frames * sim.scene.config.frame_dt, r.times.execute,
                     r.times.plan - measure_s, r.outcome, rows)
    planner.close()
    sim.close()
    return row


def run_episodes(benchmark: str, split: str, tasks: list[str] | None,
                 episodes: int) -> list[EpisodeRow]:
    """Part 3: every episode with both variants, one fresh process per run."""
    protocol = BENCHMARKS[benchmark]
    specs = protocol.episodes(Split(split), tasks, episodes)
    jobs = [(e.task, e.variation, e.seed, v, protocol.keypose_limit)
            for e in specs for v in VARIANTS]
    with ProcessPoolExecutor(1, max_tasks_per_child=1) as pool:
        return list(pool.map(_episode, jobs))


def _ratio(new: list[float], old: list[float]) -> str:
    """Median (min, max) of new/old over the pairs that take time (no motion: no ratio)."""
    pairs = [(n, o) for n, o in zip(new, old, strict=True) if o > 0]
    r = np.array([n / o for n, o in pairs])
    text = f"median ratio new/old {np.median(r):.3f} (min {r.min():.3f}, max {r.max():.3f})"
    return text + (f", {len(new) - len(pairs)} without motion left out" if len(pairs) < len(new)
                   else "")


def report_paths(rows: list[PathRow], title: str) -> None:
    multi = [r for r in rows if r.vertices > 2]
    still = sum(r.old_s == 0 for r in rows)
    print(f"{title}: {len(rows)} paths ({still} without arm motion), {len(multi)} with "
          "interior vertices "
          f"(vertices per path: median {np.median([r.vertices for r in rows]):.0f}, "
          f"max {max(r.vertices for r in rows)})")
    for name, sel in (("all paths", rows), ("with interior vertices", multi),
                      ("straight (2 vertices)", [r for r in rows if r.vertices == 2])):
        if not sel:
            continue
        old, new = [r.old_s for r in sel], [r.new_s for r in sel]
        print(f"  {name:24s} duration median old {np.median(old):.3f} s, new "
              f"{np.median(new):.3f} s; {_ratio(new, old)}; sum old {sum(old):.2f} s, "
              f"new {sum(new):.2f} s")
        print(f"  {'':24s} compute median old {np.median([r.old_ms for r in sel]):.2f} ms, "
              f"new {np.median([r.new_ms for r in sel]):.2f} ms "
              f"(p95 new {np.percentile([r.new_ms for r in sel], 95):.2f} ms)")
    blended, stops = sum(r.blended for r in rows), sum(r.stops for r in rows)
    print(f"  interior vertices: {blended} blended, {stops} exact stops (blend collided "
          f"twice or the path doubles back)")
    print(f"  largest curve-polyline distance {max(r.deviation for r in rows):.4f} rad")
    if any(r.chord for r in rows):
        print(f"  largest chord-curve distance (samples linearly interpolated) "
              f"{max(r.chord for r in rows):.4f} rad")
        print(f"  largest |qd|/vmax or |qdd|/amax at 1 kHz: "
              f"{max(r.over_limit for r in rows):.4f}; "
              f"paths with a colliding output sample: new {sum(r.collides for r in rows)}, "
              f"old {sum(r.old_collides for r in rows)} (the planner plans such a path again "
              "at a quarter of the resolution)")


def report_episodes(rows: list[EpisodeRow]) -> None:
    by = {(r.task, r.variation, r.seed): {} for r in rows}
    for r in rows:
        by[(r.task, r.variation, r.seed)][r.variant] = r
    print(f"episodes: {len(by)}, each with both variants (fresh process per run)")
    print("task          var seed | success old new | steps old new | planned s old  new "
          "| executed s old  new  ratio | execute wall s old new")
    for (task, var, seed), v in by.items():
        o, n = v["trapezoid"], v["toppra"]
        print(f"{task:13s} {var:3d} {seed:4d} | {o.success!s:5} {n.success!s:5}   | "
              f"{o.steps:3d} {n.steps:3d}     | {o.planned_s:7.2f} {n.planned_s:6.2f} | "
              f"{o.executed_s:7.2f} {n.executed_s:6.2f} {n.executed_s / o.executed_s:6.3f} | "
              f"{o.execute_wall_s:6.2f} {n.execute_wall_s:5.2f}"
              + ("" if o.success and n.success else f"  ({o.outcome} / {n.outcome})"))
    for variant in VARIANTS:
        sel = [v[variant] for v in by.values()]
        print(f"  {variant:9s}: success {sum(r.success for r in sel)}/{len(sel)}; per episode "
              f"median planned {np.median([r.planned_s for r in sel]):.2f} s, executed "
              f"{np.median([r.executed_s for r in sel]):.2f} s (simulated), execute wall "
              f"{np.median([r.execute_wall_s for r in sel]):.2f} s, plan wall "
              f"{np.median([r.plan_wall_s for r in sel]):.3f} s (measuring left out)")
    old = [v["trapezoid"].executed_s for v in by.values()]
    new = [v["toppra"].executed_s for v in by.values()]
    print(f"  executed (simulated) s per episode: {_ratio(new, old)}; "
          f"total old {sum(old):.2f} s, new {sum(new):.2f} s")
    old = [v["trapezoid"].planned_s for v in by.values()]
    new = [v["toppra"].planned_s for v in by.values()]
    print(f"  planned trajectory s per episode: {_ratio(new, old)}")
    paths = [p for v in by.values() for p in v["toppra"].paths]
    if paths:
        report_paths(paths, "the product planner's paths in these episodes, same path both ways")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seed", type=int, default=0, help="planner seed for parts 1 and 2")
    ap.add_argument("--benchmark", default="peract2", choices=sorted(BENCHMARKS))
    ap.add_argument("--split", default=Split.TRAIN.value, choices=[s.value for s in Split])
    ap.add_argument("--tasks", nargs="+", default=["push_box", "lift_tray", "pick_laptop"])
    ap.add_argument("--episodes", type=int, default=3, help="episodes per task")
    ap.add_argument("--no-episodes", action="store_true", help="parts 1 and 2 only")
    args = ap.parse_args()
    print("command: python bench/bench_timing.py " + " ".join(sys.argv[1:]))
    print(f"limits: bi3d.robot velocity {robot.JOINT_VELOCITY_LIMIT.tolist()} rad/s, "
          f"acceleration {robot.JOINT_ACCELERATION_LIMIT.tolist()} rad/s^2; "
          f"{PlannerConfig()}")
    report_paths(run_paths(args.seed), "part 1, bench/data/planning_queries.json solutions")
    rows, solved, n = run_suite(args.seed)
    report_paths(rows, f"part 2, {SUITE.name}: {solved}/{n} queries planned, every path "
                 "the planner parameterised")
    if not args.no_episodes:
        print(f"part 3, expert episodes: {args.benchmark} {args.split}, tasks {args.tasks}, "
              f"{args.episodes} per task")
        report_episodes(run_episodes(args.benchmark, args.split, args.tasks, args.episodes))


if __name__ == "__main__":
    main()
