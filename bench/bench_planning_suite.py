"""The planner on the benchmark's own queries: every keypose of the scripted expert, from
the state the expert reached it in, over the PerAct2 evaluation resets; nothing filtered.

    python bench/bench_planning_suite.py --generate      # queries -> bench/data/planning_suite.json
    python bench/bench_planning_suite.py --certify       # long-budget feasibility, into the file
    python bench/bench_planning_suite.py                 # plan vs prioritised; the report

Queries: for the first ``--episodes`` evaluation episodes of every task (its seeds and
variations, ``bi3d.eval.benchmark``), the expert runs its own Cartesian motion (what demos
record; it does not use the planner) and, at rest before each keypose, the planner's inputs
are taken as the closed loop would give them: arm and finger joints, the observation's
scene objects, the keypose with its ignore-collision flags. Every query is kept, whatever
any planner makes of it.

Feasibility is certified independently of the default run: each query is planned again in
fresh processes with a long budget (``--budget`` s of RRTConnect, 10x the IK restarts and
4x the goal solutions) and ``--seeds`` seeds; a query is feasible when any of them solves
it. Reported for BimanualPlanner.plan (14-D RRTConnect) and the prioritised baseline
(prioritized_baseline.py: one arm, then the other around it), default configuration:
solve rate over feasible queries, and median / p95 wall time of the whole ``plan`` call
(validation, IK, search, simplification, time parameterisation, checks).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from bench_planning import _obj_from_json, _obj_to_json  # beside this file
from prioritized_baseline import PrioritizedBaseline
from tqdm import tqdm

from bi3d import robot
from bi3d.eval.benchmark import PERACT2, Split
from bi3d.eval.parallel import ParallelConfig, run_parallel
from bi3d.planning import BimanualPlanner, PlannerConfig
from bi3d.types import BimanualKeyposeData, Pose

QUERIES = Path(__file__).resolve().parent / "data" / "planning_suite.json"


def _pose_json(p: Pose) -> dict:
    return {"position": p.position.tolist(), "orientation_xyzw": p.orientation_xyzw.tolist()}


def _episode_queries(task: str, variation: int, seed: int) -> list[dict]:
    """The planner queries of one expert episode (in a worker process)."""
    from bi3d.sim.config import CameraConfig, SceneConfig
    from bi3d.sim.env import BimanualSim

    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=64, names=("front",))))
    out: list[dict] = []

    def take(k: int, kp: BimanualKeyposeData) -> None:
        obs = sim.observation(f"{task}_{seed}", k)
        js = obs.joint_state
        out.append({
            "id": f"{task}_v{variation}_s{seed}_k{k:02d}", "task": task, "keypose": k,
            "start": js.position_of(robot.arm_joint_names()).tolist(),
            "fingers": js.position_of(robot.finger_joint_names()).tolist(),
            "left": _pose_json(kp.poses[0]), "right": _pose_json(kp.poses[1]),
            "gripper_open": list(kp.gripper_open),
            "ignore_collision": list(kp.ignore_collision),
            "objects": [_obj_to_json(o) for o in obs.objects],
        })

    try:
        sim.expert_demo(task, variation, seed, before_keypose=take)
    finally:
        sim.close()
    return out


def _args(q: dict):
    kp = BimanualKeyposeData(
        poses=(Pose(q["left"]["position"], q["left"]["orientation_xyzw"]),
               Pose(q["right"]["position"], q["right"]["orientation_xyzw"])),
        gripper_open=tuple(q["gripper_open"]), ignore_collision=tuple(q["ignore_collision"]))
    return (np.array(q["start"]), np.array(q["fingers"]), kp,
            [_obj_from_json(o) for o in q["objects"]])


def generate(episodes: int, workers: int) -> list[dict]:
    eps = PERACT2.episodes(Split.EVAL_SEEN, count=episodes)
    jobs = [(e.task, e.variation, e.seed) for e in eps]
    queries: list[dict] = []
    for qs in tqdm(run_parallel(_generate_one, jobs, ParallelConfig(workers)),
                   total=len(jobs), desc="episodes"):
        queries.extend(qs)
    queries.sort(key=lambda q: q["id"])
    return queries


def _generate_one(job: tuple[str, int, int]) -> list[dict]:
    return _episode_queries(*job)


@dataclass(frozen=True)
class CertifyJob:
    seed: int
    budget: float
    queries: tuple[tuple[int, dict], ...]  # (index, query)


def _certify_chunk(job: CertifyJob) -> list[tuple[int, bool, str]]:
    """(query index, solved, status) of long-budget plans, one process per seed (OMPL's
    seed is process-wide)."""
    base = PlannerConfig()
    planner = BimanualPlanner(PlannerConfig(
        seed=job.seed, time_budget=job.budget, ik_restarts=10 * base.ik_restarts,
        ik_solutions=4 * base.ik_solutions))
    out = []
    for i, q in job.queries:
        r = planner.plan(*_args(q))
        out.append((i, r.ok, r.status.name))
    planner.close()
    return out


def certify(queries: list[dict], seeds: int, budget: float, workers: int,
            chunk: int = 16) -> None:
    """Set ``feasible`` and the long-budget statuses on every query, in place: seed after
    seed, each query planned until one seed solves it."""
    statuses: dict[int, list[str]] = {i: [] for i in range(len(queries))}
    open_ = list(range(len(queries)))
    for seed in range(seeds):
        if not open_:
            break
        jobs = [CertifyJob(seed, budget, tuple((i, queries[i]) for i in open_[k:k + chunk]))
                for k in range(0, len(open_), chunk)]
        solved = set()
        for results in tqdm(run_parallel(_certify_chunk, jobs, ParallelConfig(workers),
                                         fresh_process=True),
                            total=len(jobs), desc=f"certify seed {seed}"):
            for i, ok, status in results:
                statuses[i].append(status)
                if ok:
                    solved.add(i)
        open_ = [i for i in open_ if i not in solved]
    for i, q in enumerate(queries):
        q["feasible"] = i not in open_
        q["certify"] = {"budget_s": budget, "statuses": statuses[i]}


def run(queries: list[dict], seed: int = 0) -> None:
    planner = BimanualPlanner(PlannerConfig(seed=seed))
    baseline = PrioritizedBaseline(planner)
    planners = {"plan": planner.plan,
                "prioritised": partial(planner.plan_with, baseline.motion)}
    planner.plan(*_args(queries[0]))  # warm-up: imports, first IK
    rows: dict[str, list[tuple[dict, bool, float, str, float]]] = {n: [] for n in planners}
    for q in tqdm(queries, desc="queries"):
        args = _args(q)
        for name, plan in planners.items():
            t = time.perf_counter()
            r = plan(*args)
            wall = time.perf_counter() - t
            rows[name].append((q, r.ok, wall, r.status.name, r.duration))
    feasible = [q for q in queries if q.get("feasible")]
    certified = all("feasible" in q for q in queries)
    print(f"{len(queries)} queries from {QUERIES.name} (the expert's keyposes over "
          f"{len({q['id'].rsplit('_k', 1)[0] for q in queries})} evaluation episodes); "
          f"feasible (certified): {len(feasible) if certified else 'not certified'}")
    print(f"PlannerConfig(seed={seed}) defaults: {planner.config}")
    print("planner       solved/feasible  all  wall: median     p95   (ms)  trajectory median"
          " / total s")
    medians = {}
    for name, rs in rows.items():
        walls = np.array([w for _, _, w, _, _ in rs]) * 1000
        ok_feasible = sum(ok for q, ok, *_ in rs if q.get("feasible"))
        solved = sum(ok for _, ok, *_ in rs)
        durations = [d for _, ok, _, _, d in rs if ok]
        medians[name] = float(np.median(walls))
        print(f"{name:12s} {ok_feasible:6d}/{len(feasible):<6d} {solved:6d} "
              f"{np.median(walls):12.1f} {np.percentile(walls, 95):8.1f}"
              f"          {np.median(durations) if durations else float('nan'):.2f}"
              f" / {sum(durations):.1f}")
        missed = [(q["id"], st) for q, ok, _, st, _ in rs if q.get("feasible") and not ok]
        if missed:
            print(f"    feasible but unsolved: {missed}")
        by_status: dict[str, int] = {}
        for _, ok, _, st, _ in rs:
            if not ok:
                by_status[st] = by_status.get(st, 0) + 1
        print(f"    failures by status: {by_status or 'none'}")
    print(f"ratio plan/prioritised: median wall {medians['plan'] / medians['prioritised']:.2f}x")
    planner.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--generate", action="store_true", help="write the query file")
    ap.add_argument("--certify", action="store_true", help="certify the file's queries")
    ap.add_argument("--episodes", type=int, default=2, help="evaluation episodes per task")
    ap.add_argument("--seeds", type=int, default=3, help="--certify: seeds per query")
    ap.add_argument("--budget", type=float, default=30.0, help="--certify: seconds per run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.generate:
        queries = generate(args.episodes, args.workers)
        QUERIES.parent.mkdir(parents=True, exist_ok=True)
        QUERIES.write_text(json.dumps({
            "generator": f"bench/bench_planning_suite.py --generate --episodes {args.episodes}",
            "queries": queries}))
        print(f"wrote {len(queries)} queries to {QUERIES}")
    elif args.certify:
        data = json.loads(QUERIES.read_text())
        certify(data["queries"], args.seeds, args.budget, args.workers)
        data["certifier"] = (f"bench/bench_planning_suite.py --certify --seeds {args.seeds} "
                             f"--budget {args.budget}")
        QUERIES.write_text(json.dumps(data))
        n = sum(q["feasible"] for q in data["queries"])
        print(f"certified {len(data['queries'])} queries: {n} feasible")
    else:
        run(json.loads(QUERIES.read_text())["queries"], args.seed)


if __name__ == "__main__":
    main()
