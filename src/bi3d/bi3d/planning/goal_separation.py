"""Moving two hands' targets apart where only the arms collide at a keypose: the geometry
and wording of ``BimanualPlanner``'s goal separation (``PlannerConfig.goal_separation``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bi3d.planning.collision_world import ARM_BODY
from bi3d.planning.validation import Target

GOAL_SEPARATION_STEP = 0.005  # m between the separations tried


def between_arms_only(pairs: Sequence[tuple[str, str]]) -> bool:
    """Whether every colliding body pair is the two arms (nothing else touches)."""
    arms = set(ARM_BODY.values())
    return bool(pairs) and all({a, b} == arms for a, b in pairs)


def separated(targets: list[Target], distance: float) -> list[Target]:
    """The two TCP targets moved ``distance`` (m) further apart, each by half along the
    line between them; orientations kept."""
    (left, lq), (right, rq) = targets
    gap = right - left
    unit = gap / max(float(np.linalg.norm(gap)), 1e-9)
    return [(left - unit * distance / 2, lq), (right + unit * distance / 2, rq)]


def separation_steps(farthest: float) -> list[float]:
    """The separations (m) tried, nearest first: every ``GOAL_SEPARATION_STEP`` up to
    ``farthest``, and ``farthest`` itself."""
    count = int(farthest / GOAL_SEPARATION_STEP + 1e-9)
    steps = [round(k * GOAL_SEPARATION_STEP, 6) for k in range(1, count + 1)]
    if farthest > 0 and (not steps or steps[-1] < farthest - 1e-9):
        steps.append(float(farthest))
    return steps


def separation_note(collided: float, out_of_reach: float | None = None) -> str:
    """What the separations met, appended to the goal's failure message: the farthest
    that still collided (m, 0 for none) and the one that left the reach, if any."""
    parts = []
    if collided:
        parts.append(f"the hands' targets up to {100 * collided:.1f} cm further apart "
                     "collided too")
    if out_of_reach is not None:
        parts.append(f"{100 * out_of_reach:.1f} cm further apart they were out of reach")
    return "; " + ", and ".join(parts)
