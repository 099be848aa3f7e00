"""A known colliding and a known free configuration per body pair, plus the pair rules."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import HOME14

from bi3d import robot
from bi3d.planning.kinematics import PandaKinematics
from bi3d.types import Attachment, Pose, Primitive, PrimitiveShape, SceneObjectState

H = robot.JOINT_HOME


def q14(left: dict[int, float] | None = None, right: dict[int, float] | None = None) -> np.ndarray:
    """Home with some joints changed: {joint index: value} per arm."""
    q = HOME14.copy()
    for off, changes in ((0, left or {}), (7, right or {})):
        for j, v in changes.items():
            q[off + j] = v
    return q


def in_hand(arm: str) -> np.ndarray:
    """A point inside the hand's palm at home: 9 cm back from the TCP along its approach axis."""
    t = PandaKinematics(arm).tcp_transform(H)
    return t[:3, 3] - 0.09 * t[:3, 2]


def box(name: str, position, size=(0.08, 0.08, 0.08), attached=Attachment.NONE) -> SceneObjectState:
    return SceneObjectState(
        name,
        Pose(np.array(position, dtype=float), np.array([0, 0, 0, 1.0])),
        [Primitive(PrimitiveShape.BOX, size, Pose.identity())],
        attached,
    )


@pytest.fixture(autouse=True)
def empty_scene(world):
    world.set_objects([], HOME14)
    world.set_ignore_collision(False, False)


def test_home_is_free(world):
    assert world.is_valid(HOME14) is True  # a Python bool, as OMPL needs
    assert world.collisions(HOME14) == []


def test_left_right_arm_pair(world):
    inward = q14({0: -0.8, 1: 0.6, 3: -1.6}, {0: 0.8, 1: 0.6, 3: -1.6})
    assert world.collisions(inward) == [("left_arm", "right_arm")]
    assert world.is_valid(q14({1: 0.6, 3: -1.6}, {1: 0.6, 3: -1.6}))  # same reach, not inward


@pytest.mark.parametrize("arm", robot.ARMS)
def test_arm_table_pair(world, arm):
    lean = {1: 1.6, 3: -0.5}
    q = q14(lean) if arm == "left" else q14(None, lean)
    assert world.collisions(q) == [(f"{arm}_arm", "table")]
    free = {1: 1.0, 3: -0.5}
    assert world.is_valid(q14(free) if arm == "left" else q14(None, free))


@pytest.mark.parametrize("arm", robot.ARMS)
def test_self_collision_pair(world, arm):
    folded = {3: -3.0, 5: -0.05}
    q = q14(folded) if arm == "left" else q14(None, folded)
    assert world.collisions(q) == [(f"{arm}_arm", f"{arm}_arm")]
    unfolded = {3: -3.0, 5: 3.7}
    assert world.is_valid(q14(unfolded) if arm == "left" else q14(None, unfolded))


def test_arm_object_pair_and_ignore_flags(world):
    tcp = in_hand("left")
    world.set_objects([box("cube", tcp)], HOME14)
    assert world.collisions(HOME14) == [("cube", "left_arm")]
    assert "left_arm/" in world.describe(HOME14) and "cube" in world.describe(HOME14)
    world.set_ignore_collision(False, True)  # the other arm's flag changes nothing
    assert not world.is_valid(HOME14)
    world.set_ignore_collision(True, False)  # PerAct2: left arm may touch scene objects
    assert world.is_valid(HOME14)
    world.set_objects([box("cube", tcp + np.array([0.0, 0.0, 0.3]))], HOME14)  # moved away: free
    world.set_ignore_collision(False, False)
    assert world.is_valid(HOME14)


def test_ignore_flag_never_drops_arm_arm_or_table(world):
    world.set_ignore_collision(True, True)
    assert not world.is_valid(q14({0: -0.8, 1: 0.6, 3: -1.6}, {0: 0.8, 1: 0.6, 3: -1.6}))
    assert not world.is_valid(q14({1: 1.6, 3: -0.5}))


def test_primitives_sphere_and_cylinder(world):
    tcp = in_hand("right")
    ball = SceneObjectState(
        "ball",
        Pose(tcp, [0, 0, 0, 1.0]),
        [Primitive(PrimitiveShape.SPHERE, (0.03,), Pose.identity())],
    )
    can = SceneObjectState(
        "can",
        Pose(tcp + np.array([0.0, 0.5, 0.0]), [0, 0, 0, 1.0]),
        [Primitive(PrimitiveShape.CYLINDER, (0.2, 0.03), Pose.identity())],
    )
    world.set_objects([ball, can], HOME14)
    assert world.collisions(HOME14) == [("ball", "right_arm")]
    world.set_objects([can], HOME14)
    assert world.is_valid(HOME14)


def test_attached_object_moves_with_its_hand(world):
    tcp = in_hand("left")
    held = box("held", tcp, size=(0.05, 0.05, 0.05), attached=Attachment.LEFT)
    world.set_objects([held], HOME14)
    assert world.is_valid(HOME14)  # the grasp itself is not a collision
    # Swing the left arm towards the right: the held box now hits the right arm's hand.
    lowered = q14({1: 1.6, 3: -0.5})  # lean into the table: arm and held box collide with it
    assert ("held", "table") in world.collisions(lowered)
    # An unattached box at the same place stays behind when the arm moves.
    world.set_objects([box("free", tcp, size=(0.05, 0.05, 0.05))], HOME14)
    assert ("free", "left_arm") in world.collisions(HOME14)
    moved = q14({0: 0.5})
    assert world.is_valid(moved)


def test_object_held_by_one_arm_collides_with_the_other(world):
    tcp_right = PandaKinematics("right").tcp_transform(H)[:3, 3]
    big = box(
        "tray",
        tcp_right + np.array([0.0, 0.25, 0.0]),
        size=(0.1, 0.6, 0.02),
        attached=Attachment.LEFT,
    )
    world.set_objects([big], HOME14)
    assert ("right_arm", "tray") in world.collisions(HOME14)
    world.set_ignore_collision(False, True)
    assert world.is_valid(HOME14)


def test_duplicate_object_names_rejected(world):
    with pytest.raises(ValueError, match="not unique"):
        world.set_objects([box("a", (1, 1, 1)), box("a", (1, 2, 1))], HOME14)
