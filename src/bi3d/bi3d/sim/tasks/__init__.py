"""The task suite (PerAct2's bimanual tasks, simplified geometry) and its registry."""

from __future__ import annotations

from collections.abc import Sequence

from bi3d.sim.tasks.base import Task
from bi3d.sim.tasks.drawer import PutItemInDrawer
from bi3d.sim.tasks.fridge import PutBottleInFridge
from bi3d.sim.tasks.handover import HandoverItem, HandoverItemEasy
from bi3d.sim.tasks.lift import LiftBall, LiftTray, PickLaptop, PickPlate
from bi3d.sim.tasks.oven import TakeTrayOutOfOven
from bi3d.sim.tasks.push import PushBox, PushButtons
from bi3d.sim.tasks.rope import StraightenRope
from bi3d.sim.tasks.sweep import SweepToDustpan

TASKS: dict[str, type[Task]] = {t.name: t for t in (
    PushBox, LiftBall, PushButtons, PickPlate, PickLaptop, LiftTray, HandoverItem,
    HandoverItemEasy, PutItemInDrawer, StraightenRope, PutBottleInFridge, TakeTrayOutOfOven,
    SweepToDustpan)}


def make_task(name: str) -> Task:
    """A fresh task instance; ``ValueError`` lists the valid names."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid tasks: {sorted(TASKS)}")
    return TASKS[name]()


def reset_problem(name: str, variation: int, served: Sequence[str]) -> str | None:
    """Why a reset to (``name``, ``variation``) must be refused, or None, judged before the
    scene is touched: a refused reset must not stop the episode that is running."""
    if name not in served:
        return f"unknown task {name!r}; this bridge serves {list(served)}"
    count = TASKS[name].num_variations
    if not 0 <= variation < count:
        return f"task {name!r} has variations 0..{count - 1}, got {variation}"
    return None


__all__ = ["TASKS", "Task", "make_task", "reset_problem"]
