"""Fixtures the core's tests share (no ROS)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from bi3d.planning import BimanualPlanner, PlannerConfig


@pytest.fixture(scope="module")
def planner() -> Iterator[BimanualPlanner]:
    """A bimanual planner with the default seed, as every planner of the test process:
    OMPL's seed is process-wide, and a planner asking for another is refused."""
    p = BimanualPlanner(PlannerConfig(time_budget=2.0))
    yield p
    p.close()
