"""Which hands hold which objects at the start of a plan, inferred from fingers and geometry.

The sim reports one holder per held body (``SceneObjectState.attached_to``, the primary) and
nothing for friction grasps. The planner needs every holder: a held object moves with its
primary holder's TCP and never collides with any holder's grasp links (``CollisionWorld``,
rule 3). ``infer_holders`` decides, at the start configuration:

- a closed gripper (a finger more than ``CLOSED_MARGIN`` inside the open width) whose two
  fingers are both within ``HOLD_DISTANCE`` of a free object holds it (friction grasps the
  sim does not report);
- a closed gripper with any grasp link within ``HOLD_DISTANCE`` of an object another hand
  holds holds it too (two-handed objects: tray, ball, a hand-over);
- of a multi-link object reported held (the sim marks every link of the body with one
  holder), only the links within ``HOLD_DISTANCE`` of the grasp links of the reported holder
  or of a closed hand are held, each by the hands touching it (the drawer, not the cabinet
  it slides in; each end of a rope by its own hand); when no link is that close, every
  reported link is held by the reported holder.

The geometry comes in through a ``NearQuery`` (``CollisionWorld.links_near`` is one), so the
rules are testable apart from PyBullet; ``set_scene`` is the planner's whole scene set-up.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from bi3d import robot
from bi3d.planning.collision_world import GRASP_LINKS, object_group, reported_holders
from bi3d.types import SceneObjectState

if TYPE_CHECKING:
    from bi3d.planning.collision_world import CollisionWorld

# A link within this distance (m) of an object touches it (the sim's own grasp test uses
# 6 mm), and a gripper whose finger is this far (m) inside its open width is closed.
HOLD_DISTANCE = 0.006
CLOSED_MARGIN = 0.002
FINGER_LINKS = robot.URDF_FINGER_JOINT_INDICES  # a finger's link index equals its joint's

Holders = dict[str, tuple[str, ...]]  # object name -> arms holding it, primary first


class NearQuery(Protocol):
    def __call__(
        self, arm: str, name: str, links: Sequence[int], distance: float
    ) -> list[bool]:
        """Per link of ``arm``: within ``distance`` (m) of object ``name``, at the start."""
        ...


def closed_grippers(fingers: np.ndarray) -> dict[str, bool]:
    """Per arm: closed (either finger ``CLOSED_MARGIN`` inside the open width)? fingers (4,)."""
    f = np.asarray(fingers, dtype=np.float64).reshape(len(robot.ARMS), robot.NUM_FINGER_JOINTS)
    return {
        arm: bool(f[i].min() < robot.FINGER_OPEN_WIDTH - CLOSED_MARGIN)
        for i, arm in enumerate(robot.ARMS)
    }


def infer_holders(
    objects: Sequence[SceneObjectState], fingers: np.ndarray, near: NearQuery
) -> Holders:
    """Holders per held object (module docstring rules), fingers (4,) at the start."""
    closed = closed_grippers(fingers)
    reported = {name: hs[0] for name, hs in reported_holders(objects).items()}

    def touches(arm: str, name: str, links: Sequence[int]) -> list[bool]:
        return near(arm, name, links, HOLD_DISTANCE)

    holders: dict[str, list[str]] = {}
    # Multi-link bodies reported held: keep the links a hand is touching (the reported
    # holder's, or a closed one's: each hand on its end of a rope), each with its hands.
    by_group: dict[str, list[str]] = {}
    for name in reported:
        by_group.setdefault(object_group(name), []).append(name)
    for names in by_group.values():
        touching: dict[str, list[str]] = {}
        for name in names if len(names) > 1 else ():
            first = reported[name]
            arms = (first, *(a for a in robot.ARMS if a != first and closed[a]))
            hs = [a for a in arms if any(touches(a, name, GRASP_LINKS))]
            if hs:
                touching[name] = hs
        holders.update(touching or {name: [reported[name]] for name in names})
    # Friction grasps the sim does not report: a closed gripper with both fingers on it.
    for obj in objects:
        if obj.name in holders or object_group(obj.name) in by_group:
            continue
        for arm in robot.ARMS:
            if closed[arm] and all(touches(arm, obj.name, FINGER_LINKS)):
                holders.setdefault(obj.name, []).append(arm)
    # Two-handed: the other closed hand touching a held object holds it too.
    for name, hs in holders.items():
        for arm in robot.ARMS:
            if arm not in hs and closed[arm] and any(touches(arm, name, GRASP_LINKS)):
                hs.append(arm)
    return {name: tuple(hs) for name, hs in holders.items()}


def set_scene(
    world: CollisionWorld,
    objects: Sequence[SceneObjectState],
    q14: np.ndarray,
    fingers: np.ndarray,
) -> Holders:
    """Mirror a scene in ``world`` as the planner sees it: fingers (4,), the objects with
    the arms at q14 (14,), and the holders inferred there. Returns the holders."""
    world.set_fingers(fingers)
    world.set_objects(objects, q14)  # as reported; the geometry the inference reads
    holders = infer_holders(objects, fingers, world.links_near)
    world.set_holders(holders)
    return holders
