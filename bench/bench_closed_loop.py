"""Closed loop with the expert's keyposes: sim -> expert keypose -> BimanualPlanner -> sim.

    source scripts/env.sh
    python bench/bench_closed_loop.py --seeds 2                    # every task, seeds 0..1
    python bench/bench_closed_loop.py --seeds 5 --tasks lift_tray push_box --out /tmp/cl.md

The scripted expert's keyposes are sent through the planner (as the ROS stack does) instead
of the expert's own Cartesian IK motions, so this measures what the planner and simulator
allow: the upper bound of a learned policy. Reported per task: success, and of the failures
how many the planner caused (PlanStatus code) versus the rest: the simulator (trajectory
rejected, step limit, success predicate false after the last keypose) or the expert itself
(policy:INFERENCE_FAILED). Failures are classified by the result's failure value, never
its text. Every failure is listed with its step, code and text, so expert keyposes that
lack ignore-collision flags can be fixed.

``--emulate-flags`` shows what those flags would give: a keypose that fails with
GOAL_IN_COLLISION or START_IN_COLLISION against scene objects or the table only (no arm-arm
or self-collision) is planned again with the ignore-collision flag of the arms involved, and
every such (task, step, arm) is listed: the flags the expert's keyposes should carry.
``--no-flags`` clears the expert's flags first: what the planner's own contact rules
(held objects, start contacts, object-object pairs) handle without them.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from bi3d import robot
from bi3d.codes import EpisodeErrorCode, Stage
from bi3d.eval.closed_loop import EpisodeResult, ExpertKeyposes, run_episode
from bi3d.planning import BimanualPlanner, PlannerConfig, PlanResult, PlanStatusCode
from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.env import BimanualSim
from bi3d.sim.tasks import TASKS
from bi3d.types import BimanualKeyposeData, ObservationData, SceneObjectState

ARM_NAMES = {f"{a}_arm": a for a in robot.ARMS}


class FlagEmulatingPlanner:
    """Plans like ``planner``; a contact-only collision failure is retried with the ignore
    flags of the arms involved, and recorded in ``flagged`` as (task, step, arms)."""

    def __init__(self, planner: BimanualPlanner) -> None:
        self.planner = planner
        self.task = ""
        self.flagged: list[tuple[str, int, tuple[str, ...]]] = []

    def _arms_to_flag(self, r: PlanResult) -> set[str] | None:
        """Arms whose flag would drop every colliding pair; None for arm-arm/self pairs."""
        arms: set[str] = set()
        holders = self.planner.world.holders
        for a, b in r.colliding_bodies:
            if a in ARM_NAMES and b in ARM_NAMES:
                return None
            arm = ARM_NAMES.get(a) or ARM_NAMES.get(b)
            # a held object against the table or an object: its holders' flags
            arms |= {arm} if arm else set(holders.get(a, ())) | set(holders.get(b, ()))
        return arms or None

    def plan(
        self,
        q14: np.ndarray,
        fingers: np.ndarray,
        kp: BimanualKeyposeData,
        objects: list[SceneObjectState],
    ) -> PlanResult:
        r = self.planner.plan(q14, fingers, kp, objects)
        codes = (PlanStatusCode.GOAL_IN_COLLISION, PlanStatusCode.START_IN_COLLISION)
        for _ in range(2):
            arms = self._arms_to_flag(r) if r.status in codes else None
            if not arms:
                break
            flags = tuple(
                f or a in arms for f, a in zip(kp.ignore_collision, robot.ARMS, strict=True)
            )
            if flags == tuple(kp.ignore_collision):
                break
            kp = replace(kp, ignore_collision=flags)
            r = self.planner.plan(q14, fingers, kp, objects)
            self.flagged.append((self.task, kp.step, tuple(sorted(arms))))
        return r


def cause(r: EpisodeResult) -> str:
    """'ok', 'planner:<CODE>', 'sim:<what>' or 'policy:<CODE>' for one episode."""
    if r.success:
        return "ok"
    f = r.failure
    if f is None:  # ended without an error: the step limit (success predicate still false)
        return "sim:" + r.state.name.lower()
    if f.stage is Stage.SIM:
        rejected = f.code == EpisodeErrorCode.INVALID_TRAJECTORY
        return "sim:" + ("rejected" if rejected else f.code.name.lower())
    return f.label  # planner:IK_FAILED, policy:INFERENCE_FAILED, ...


def describe(r: EpisodeResult) -> str:
    """The outcome's enum names, then the text for people."""
    return f"{r.outcome}: {r.error}" if r.failure is not None else r.outcome


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=2, help="seeds 0..N-1 per task")
    ap.add_argument("--tasks", nargs="*", default=sorted(TASKS), help="task names (all)")
    ap.add_argument("--variation", type=int, default=0)
    ap.add_argument("--time-budget", type=float, default=2.0, help="RRTConnect seconds")
    ap.add_argument("--velocity-scaling", type=float, default=0.5)
    ap.add_argument("--out", type=Path, help="also write the Markdown report here")
    ap.add_argument(
        "--no-flags", action="store_true", help="clear the expert's ignore-collision flags"
    )
    ap.add_argument(
        "--emulate-flags",
        action="store_true",
        help="retry contact-only collisions with ignore flags; list the keyposes needing them",
    )
    args = ap.parse_args()
    unknown = sorted(set(args.tasks) - set(TASKS))
    if unknown:
        ap.error(f"unknown tasks {unknown}; choose from {sorted(TASKS)}")

    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=64, names=("front",))))
    planner = BimanualPlanner(
        PlannerConfig(time_budget=args.time_budget, velocity_scaling=args.velocity_scaling)
    )
    expert = ExpertKeyposes(sim)

    def without_flags(obs: ObservationData) -> BimanualKeyposeData:
        return replace(expert(obs), ignore_collision=(False, False))

    policy = without_flags if args.no_flags else expert
    flagger = FlagEmulatingPlanner(planner) if args.emulate_flags else None
    results: dict[str, list[EpisodeResult]] = {}
    t0 = time.perf_counter()
    for task in args.tasks:
        rs = results[task] = []
        if flagger is not None:
            flagger.task = task
        for seed in tqdm(range(args.seeds), desc=task, file=sys.stderr, leave=False):
            r = run_episode(
                sim, flagger or planner, policy, task, args.variation, seed, on_reset=expert.reset
            )
            rs.append(r)
            if not r.success:
                tqdm.write(f"{task} seed {seed}: {describe(r)}", file=sys.stderr)
        ok = sum(r.success for r in rs)
        tqdm.write(f"{task}: {ok}/{len(rs)}", file=sys.stderr)

    lines = [
        "Command: `python bench/bench_closed_loop.py --seeds "
        f"{args.seeds} --variation {args.variation} --time-budget {args.time_budget} "
        f"--velocity-scaling {args.velocity_scaling}"
        + (" --no-flags" if args.no_flags else "")
        + (" --emulate-flags" if args.emulate_flags else "")
        + (f" --tasks {' '.join(args.tasks)}" if args.tasks != sorted(TASKS) else "")
        + "`",
        "",
        "| task | success | planner failures | other failures |",
        "|---|---|---|---|",
    ]
    total, fails = Counter(), []
    for task, rs in results.items():
        causes = Counter(cause(r) for r in rs)
        planner_f = {c[8:]: n for c, n in causes.items() if c.startswith("planner:")}
        # sim causes without their prefix (as before); a policy's keeps it
        other_f = {c.removeprefix("sim:"): n for c, n in causes.items()
                   if c != "ok" and not c.startswith("planner:")}
        total.update(causes)
        lines.append(
            f"| {task} | {causes['ok']}/{len(rs)} | "
            f"{', '.join(f'{k} {v}' for k, v in sorted(planner_f.items())) or '-'} | "
            f"{', '.join(f'{k} {v}' for k, v in sorted(other_f.items())) or '-'} |"
        )
        fails += [r for r in rs if not r.success]
    n = sum(total.values())
    n_planner = sum(v for k, v in total.items() if k.startswith("planner:"))
    n_fail = n - total["ok"]
    share = f"{100 * n_planner / n_fail:.0f}%" if n_fail else "-"
    lines += [
        f"| **all** | {total['ok']}/{n} | {n_planner} | {n_fail - n_planner} |",
        "",
        f"Planner's share of failures: {n_planner}/{n_fail} ({share}); "
        f"wall {time.perf_counter() - t0:.0f} s.",
        "",
    ]
    if fails:
        lines.append("Failures (task, seed, step, code, text):")
        lines.append("")
        lines += [f"- {r.task} seed {r.seed} step {r.steps}: {describe(r)}" for r in fails]
    if flagger is not None and flagger.flagged:
        seen = Counter(flagger.flagged)
        lines += [
            "",
            "Keyposes planned only with emulated ignore flags (task, step, arms, episodes):",
        ]
        lines += ["", *(f"- {t} step {k}: {'+'.join(a)} ({n})" for (t, k, a), n in seen.items())]
    report = "\n".join(lines) + "\n"
    print(report)
    if args.out:
        args.out.write_text(report)


if __name__ == "__main__":
    main()
