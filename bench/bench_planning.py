"""Benchmark of the bimanual planner against planning each arm alone, on a committed query set.

    # regenerate the committed query set (seeded; each query stores a validity-checked path)
    python bench/bench_planning.py --generate
    # run both planners on it and print the report (--queries N: the first N of each kind)
    python bench/bench_planning.py

Queries: pre-grasps above objects, hand-overs (hands facing each other), crossed arms (each
hand on the other's side, one high one low), reaching over a wall. Reported: solve rate and
median / p95 of IK + solve + simplify + parameterise for BimanualPlanner.plan (14-D
RRTConnect), plan_decoupled, the baseline of decoupled_baseline.py (each arm alone in
7-D, then the pair checked together), and plan_prioritised (prioritized_baseline.py: one
arm, then the other around it). The benchmark suite's own queries, unfiltered, are in
bench_planning_suite.py.
"""

from __future__ import annotations

import argparse
import json
import time
from functools import partial
from pathlib import Path

import numpy as np
from decoupled_baseline import DecoupledBaseline  # beside this file (on sys.path as a script)
from prioritized_baseline import PrioritizedBaseline

from bi3d import robot
from bi3d.geometry import matrix_to_quaternion, quaternion_angle
from bi3d.planning import BimanualPlanner, PlannerConfig
from bi3d.planning.ik import PandaIK
from bi3d.planning.rrt import first_invalid_point
from bi3d.types import (
    Attachment,
    BimanualKeyposeData,
    Pose,
    Primitive,
    PrimitiveShape,
    SceneObjectState,
)

QUERIES = Path(__file__).resolve().parent / "data" / "planning_queries.json"
HOME14 = np.concatenate([robot.JOINT_HOME, robot.JOINT_HOME])
OPEN = np.full(4, robot.FINGER_OPEN_WIDTH)
TOP = robot.TABLE_TOP_HEIGHT


def _rot(axis_z: np.ndarray, yaw: float) -> np.ndarray:
    """xyzw of a TCP frame whose approach axis (z) is ``axis_z``, turned by yaw about it."""
    z = axis_z / np.linalg.norm(axis_z)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = c * x + s * y, -s * x + c * y
    return matrix_to_quaternion(np.stack([x, y, z], axis=1))


def _box(name: str, center, size) -> SceneObjectState:
    return SceneObjectState(
        name,
        Pose(np.asarray(center, float), np.array([0, 0, 0, 1.0])),
        [Primitive(PrimitiveShape.BOX, tuple(float(v) for v in size), Pose.identity())],
    )


def _sample(kind: str, rng: np.random.Generator):
    """(left pose, right pose, objects) of one query of ``kind``."""
    down = np.array([0.0, 0.0, -1.0])
    u = rng.uniform
    if kind == "pregrasp":
        cubes, poses = [], []
        for i, sign in enumerate((1, -1)):
            c = np.array([u(0.4, 0.65), sign * u(0.08, 0.35), TOP + 0.025])
            cubes.append(_box(f"cube_{i}", c, (0.05, 0.05, 0.05)))
            poses.append((c + np.array([0.0, 0.0, u(0.08, 0.15)]), _rot(down, u(-0.8, 0.8))))
        return poses[0], poses[1], cubes
    if kind == "handover":
        x, z, gap = u(0.4, 0.6), u(0.85, 1.1), u(0.1, 0.16)
        left = (np.array([x, gap, z]), _rot(np.array([0.0, -1.0, 0.0]), u(-0.5, 0.5)))
        right = (
            np.array([x, -gap, z + u(-0.03, 0.03)]),
            _rot(np.array([0.0, 1.0, 0.0]), u(-0.5, 0.5)),
        )
        return left, right, []
    if kind == "crossed":
        hi, lo = u(0.95, 1.05), u(0.75, 0.85)
        zl, zr = (hi, lo) if rng.uniform() < 0.5 else (lo, hi)
        left = (np.array([u(0.4, 0.55), -u(0.02, 0.15), zl]), _rot(down, u(-0.6, 0.6)))
        right = (np.array([u(0.4, 0.55), u(0.02, 0.15), zr]), _rot(down, u(-0.6, 0.6)))
        return left, right, []
    if kind == "obstacle":
        # A wall in front of one arm's home hand; that hand reaches behind it.
        sign = 1 if rng.uniform() < 0.5 else -1
        wy = sign * u(0.2, 0.28)
        wall = _box("wall", (u(0.55, 0.65), wy, TOP + 0.125), (0.8, 0.02, u(0.2, 0.3)))
        reach = (
            np.array([u(0.45, 0.6), sign * u(0.0, 0.08), u(0.72, 0.8)]),
            _rot(down, u(-0.5, 0.5)),
        )
        other = (np.array([u(0.35, 0.55), -sign * u(0.35, 0.5), u(0.85, 1.05)]), _rot(down, 0.0))
        return (reach, other, [wall]) if sign > 0 else (other, reach, [wall])
    raise ValueError(kind)


def _keypose(left, right) -> BimanualKeyposeData:
    return BimanualKeyposeData(
        poses=(Pose(*left), Pose(*right)),
        gripper_open=(True, True),
        ignore_collision=(False, False),
    )


def _obj_to_json(o: SceneObjectState) -> dict:
    return {
        "name": o.name,
        "position": o.pose.position.tolist(),
        "orientation_xyzw": o.pose.orientation_xyzw.tolist(),
        "attached_to": int(o.attached_to),
        "primitives": [
            {
                "shape": int(p.shape),
                "dimensions": list(p.dimensions),
                "position": p.pose.position.tolist(),
                "orientation_xyzw": p.pose.orientation_xyzw.tolist(),
            }
            for p in o.primitives
        ],
    }


def _obj_from_json(d: dict) -> SceneObjectState:
    return SceneObjectState(
        d["name"],
        Pose(d["position"], d["orientation_xyzw"]),
        [
            Primitive(
                PrimitiveShape(p["shape"]),
                tuple(p["dimensions"]),
                Pose(p["position"], p["orientation_xyzw"]),
            )
            for p in d["primitives"]
        ],
        Attachment(d["attached_to"]),
    )


def generate_queries(seed: int = 0, per_kind: int = 13) -> list[dict]:
    """Seeded queries; each kept only with a solution path re-checked at fine resolution."""
    rng = np.random.default_rng(seed)
    solver = BimanualPlanner(PlannerConfig(seed=seed, time_budget=1.0))
    queries = []
    for kind in ("pregrasp", "handover", "crossed", "obstacle"):
        made = tries = 0
        while made < per_kind:
            tries += 1
            left, right, objects = _sample(kind, rng)
            start = np.clip(
                HOME14 + rng.normal(0.0, 0.05, 14),
                robot.JOINT_LOWER.tolist() * 2,
                robot.JOINT_UPPER.tolist() * 2,
            )
            r = solver.plan(start, OPEN, _keypose(left, right), objects)
            if not r.ok:
                continue
            solver.world.set_objects(objects, start)
            solver.world.set_ignore_collision(False, False)
            if first_invalid_point(r.path, solver.world.is_valid, 0.02) is not None:
                continue  # keep only solutions that also pass a check twice as fine
            queries.append(
                {
                    "id": f"{kind}_{made:02d}",
                    "kind": kind,
                    "start": start.tolist(),
                    "fingers": OPEN.tolist(),
                    "left": {"position": left[0].tolist(), "orientation_xyzw": left[1].tolist()},
                    "right": {"position": right[0].tolist(), "orientation_xyzw": right[1].tolist()},
                    "objects": [_obj_to_json(o) for o in objects],
                    "solution": r.path.tolist(),  # (K, 14), valid at 0.02 rad resolution
                }
            )
            made += 1
        print(f"{kind}: kept {made} of {tries} sampled queries", flush=True)
    solver.close()
    return queries


def _load(per_kind: int | None = None) -> list[dict]:
    """The committed queries; with ``per_kind``, only the first that many of each kind."""
    queries = json.loads(QUERIES.read_text())["queries"]
    if per_kind is None:
        return queries
    seen: dict[str, int] = {}
    kept = []
    for q in queries:
        seen[q["kind"]] = seen.get(q["kind"], 0) + 1
        if seen[q["kind"]] <= per_kind:
            kept.append(q)
    return kept


def _ik_report(seed: int = 0, n: int = 100) -> str:
    """IK success rate and error on targets = FK of random in-limit configurations."""
    rng = np.random.default_rng(seed)
    ok, pos_err, rot_err, times = 0, [], [], []
    for arm in robot.ARMS:
        ik = PandaIK(arm)
        for k in range(n // 2):
            t = ik.kin.tcp_transform(rng.uniform(robot.JOINT_LOWER, robot.JOINT_UPPER))
            quat = matrix_to_quaternion(t[:3, :3])
            t0 = time.perf_counter()
            r = ik.solve(t[:3, 3], quat, robot.JOINT_HOME, restarts=20, seed=k)
            times.append(time.perf_counter() - t0)
            if r.ok:
                ok += 1
                tcp = ik.kin.tcp_transform(r.q)
                pos_err.append(np.linalg.norm(tcp[:3, 3] - t[:3, 3]))
                rot_err.append(float(quaternion_angle(matrix_to_quaternion(tcp[:3, :3]), quat)))
    ms = np.array(times) * 1000
    return (
        f"IK (targets = FK of {n} random in-limit configurations, seeded from home): "
        f"success {ok}/{n}; position error max {max(pos_err) * 1000:.3f} mm, "
        f"orientation error max {np.degrees(max(rot_err)):.4f} deg; "
        f"time median {np.median(ms):.1f} ms, p95 {np.percentile(ms, 95):.1f} ms"
    )


def run(seed: int = 0, per_kind: int | None = None) -> None:
    queries = _load(per_kind)
    planner = BimanualPlanner(PlannerConfig(seed=seed))
    baseline = DecoupledBaseline(planner)
    prioritized = PrioritizedBaseline(planner)
    planners = {"plan": planner.plan,
                "plan_decoupled": partial(planner.plan_with, baseline.motion),
                "plan_prioritised": partial(planner.plan_with, prioritized.motion)}
    stats: dict[str, dict] = {name: {} for name in planners}
    bad_points: dict[str, list[str]] = {name: [] for name in planners}
    warm = queries[0]
    planner.plan(np.array(warm["start"]), OPEN, _keypose(*_poses(warm)), _objects(warm))
    for q in queries:
        start, fingers = np.array(q["start"]), np.array(q["fingers"])
        kp, objects = _keypose(*_poses(q)), _objects(q)
        for name, plan in planners.items():
            r = plan(start, fingers, kp, objects)
            if r.ok:  # every point of the returned trajectory is collision-free
                planner.world.set_objects(objects, start)
                planner.world.set_ignore_collision(False, False)
                pts = r.trajectory.positions[:, :14]
                if not all(planner.world.is_valid(p) for p in pts):
                    bad_points[name].append(q["id"])
            stats[name][q["id"]] = (q["kind"], r.ok, r.timing, r.direct, r.status.name)
    print(f"{len(queries)} queries from {QUERIES.name}; PlannerConfig(seed={seed}) defaults:")
    print(f"  {planner.config}")
    print("planner          solved  total: median    p95 |  ik / solve / simplify / param / check")
    medians = {}
    for name, rows in stats.items():
        solved = [v for v in rows.values() if v[1]]
        t = (
            np.array(
                [
                    [v[2].ik, v[2].solve, v[2].simplify, v[2].parameterise, v[2].check]
                    for v in solved
                ]
            )
            * 1000
        )
        total = t.sum(axis=1)
        medians[name] = np.median(total)
        p95 = np.percentile(total, 95)
        stages = " /".join(f" {np.median(t[:, k]):.1f}" for k in range(5))
        print(
            f"{name:16s} {len(solved):3d}/{len(rows):<3d} {np.median(total):9.1f} ms {p95:6.1f} ms"
            f" |{stages} (median ms)"
        )
        by_kind: dict[str, list[bool]] = {}
        for kind, ok, *_ in rows.values():
            by_kind.setdefault(kind, []).append(ok)
        print(
            "    solved by kind: " + ", ".join(f"{k} {sum(v)}/{len(v)}" for k, v in by_kind.items())
        )
        if name == "plan":
            direct = sum(1 for v in solved if v[3])
            print(f"    straight line sufficed in {direct}/{len(solved)}; the rest ran RRTConnect")
        print(f"    trajectories with a colliding point (re-checked): {bad_points[name] or 'none'}")
        failures = [(qid, v[4]) for qid, v in rows.items() if not v[1]]
        if failures:
            print(f"    failures: {failures}")
    n = len(queries)
    rate = {k: sum(v[1] for v in rows.values()) / n for k, rows in stats.items()}
    print(
        f"plan/prioritised: solve rate {rate['plan']:.2f}/{rate['plan_prioritised']:.2f}; "
        f"median time {medians['plan'] / medians['plan_prioritised']:.2f}x"
    )
    print(
        f"ratio plan/decoupled: solve rate {rate['plan']:.2f}/{rate['plan_decoupled']:.2f}; "
        f"median time {medians['plan'] / medians['plan_decoupled']:.2f}x"
    )
    print(_ik_report(seed))
    planner.close()


def _poses(q: dict):
    return (
        (np.array(q["left"]["position"]), np.array(q["left"]["orientation_xyzw"])),
        (np.array(q["right"]["position"]), np.array(q["right"]["orientation_xyzw"])),
    )


def _objects(q: dict) -> list[SceneObjectState]:
    return [_obj_from_json(o) for o in q["objects"]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--generate", action="store_true", help="regenerate the committed query set")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--queries", type=int, default=None, metavar="N",
                    help="run only the first N queries of each kind (a quick check)")
    args = ap.parse_args()
    if args.generate:
        queries = generate_queries(args.seed)
        QUERIES.parent.mkdir(parents=True, exist_ok=True)
        QUERIES.write_text(
            json.dumps(
                {
                    "generator": "bench/bench_planning.py --generate",
                    "seed": args.seed,
                    "queries": queries,
                },
                indent=None,
            )
        )
        print(f"wrote {len(queries)} queries to {QUERIES}")
    else:
        run(args.seed, args.queries)


if __name__ == "__main__":
    main()
