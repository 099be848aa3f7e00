"""The task suite (PerAct2's bimanual tasks, simplified geometry) and its registry."""

from __future__ import annotations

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


__all__ = ["TASKS", "Task", "make_task"]
