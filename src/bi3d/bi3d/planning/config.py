"""Typed planner configuration; every field is validated with a message that says how to fix it."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of one ``BimanualPlanner`` (planner_node exposes the first four as parameters).

    time_budget: seconds RRTConnect may search before NO_PATH.
    checking_resolution: joint-space step (rad, Euclidean over 14-D) between collision
        checks along every motion; FIELD-NOTES: OMPL's default ~0.19 rad misses thin contacts.
    velocity_scaling, acceleration_scaling: fractions (0, 1] of the Panda's limits.
    seed: seeds IK restarts and shortcutting (per call) and OMPL's RNG for RRTConnect.
        OMPL's RNG is process-wide and takes a seed only before its first sample, so the
        seed is the process's: the first planner sets it, and a later planner of the same
        process asking for another seed raises ValueError (rrt.seed_ompl). A fresh process
        that repeats the same calls repeats the same plans.
    ik_restarts: random restarts per arm after the attempt from the current joints.
    ik_solutions: collision-free-goal attempts: how many IK solutions per arm to try when
        the first goal configuration collides.
    simplify_shortcuts: random shortcut attempts after greedy vertex reduction.
    sample_period: seconds between trajectory points (plus every segment end).
    gripper_duration: seconds for the fingers to open or close after arrival.
    blend_tolerance: farthest (rad, Euclidean over 14-D) the time-parameterised motion may
        pass from a path vertex instead of stopping on it (trajectory.parameterize; every
        blend is collision-checked, one that collides is shrunk, then a stop). 0 stops at
        every vertex.
    contact_tolerance: penetration (m) tolerated as touching (sim contacts rest ~1 mm deep).
    start_contact_depth: deepest penetration (m) of a contact the robot already has at the
        start with an object or the table that is allowed along the motion, no deeper than
        at the start (CollisionWorld.allow_start_contacts); deeper ones are
        START_IN_COLLISION. 0 turns the allowance off.
    goal_separation: farthest (m) the two hands' targets may be moved apart, each by half
        along the line between them in 5 mm steps, when every IK solution pair of a goal
        puts the arms into each other and into nothing else (BimanualPlanner's
        _separated_goal; the result says how far in ``goal_separation``). 0 plans every
        keypose as given.
    """

    time_budget: float = 1.0
    checking_resolution: float = 0.04
    velocity_scaling: float = 1.0
    seed: int = 0
    ik_restarts: int = 20
    ik_solutions: int = 4
    acceleration_scaling: float = 1.0
    simplify_shortcuts: int = 30
    sample_period: float = 0.02
    gripper_duration: float = 0.5
    blend_tolerance: float = 0.1
    contact_tolerance: float = 1e-3
    start_contact_depth: float = 0.01
    # Measured on training seeds (docs/results/bi3d_peract2/README.md): 5 cm freed more
    # handovers than 3 cm.
    goal_separation: float = 0.05

    def __post_init__(self) -> None:
        errors = []

        def check(ok: bool, text: str) -> None:
            if not ok:
                errors.append(text)

        def finite(name: str) -> bool:
            v = getattr(self, name)
            return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

        check(
            finite("time_budget") and 0 < self.time_budget <= 600,
            f"time_budget={self.time_budget!r}: give the RRTConnect search time in seconds, "
            "0 < t <= 600 (e.g. 1.0)",
        )
        check(
            finite("checking_resolution") and 1e-3 <= self.checking_resolution <= 0.2,
            f"checking_resolution={self.checking_resolution!r}: give the joint step between "
            "collision checks in rad, 0.001..0.2 (0.04 recommended; larger misses contacts)",
        )
        for name in ("velocity_scaling", "acceleration_scaling"):
            v = getattr(self, name)
            check(
                finite(name) and 0 < v <= 1,
                f"{name}={v!r}: give a fraction of the Panda's limits, 0 < s <= 1 (e.g. 0.5)",
            )
        check(
            isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0,
            f"seed={self.seed!r}: give a non-negative integer",
        )
        for name, lo in (("ik_restarts", 0), ("ik_solutions", 1), ("simplify_shortcuts", 0)):
            v = getattr(self, name)
            check(
                isinstance(v, int) and not isinstance(v, bool) and v >= lo,
                f"{name}={v!r}: give an integer >= {lo}",
            )
        check(
            finite("sample_period") and 1e-3 <= self.sample_period <= 0.5,
            f"sample_period={self.sample_period!r}: give seconds between points, 0.001..0.5",
        )
        check(
            finite("gripper_duration") and 0 < self.gripper_duration <= 10,
            f"gripper_duration={self.gripper_duration!r}: give seconds, 0 < t <= 10",
        )
        check(
            finite("blend_tolerance") and 0 <= self.blend_tolerance <= 0.5,
            f"blend_tolerance={self.blend_tolerance!r}: give rad, 0..0.5 (0.1 recommended; "
            "0 stops at every path vertex)",
        )
        check(
            finite("contact_tolerance") and 0 <= self.contact_tolerance <= 0.01,
            f"contact_tolerance={self.contact_tolerance!r}: give metres, 0..0.01",
        )
        check(
            finite("start_contact_depth") and 0 <= self.start_contact_depth <= 0.05,
            f"start_contact_depth={self.start_contact_depth!r}: give metres, 0..0.05 "
            "(0.01 recommended)",
        )
        check(
            finite("goal_separation") and 0 <= self.goal_separation <= 0.1,
            f"goal_separation={self.goal_separation!r}: give metres, 0..0.1 (0 plans every "
            "keypose as given)",
        )
        if errors:
            raise ValueError("invalid PlannerConfig: " + "; ".join(errors))

    def to_dict(self) -> dict:
        return asdict(self)
