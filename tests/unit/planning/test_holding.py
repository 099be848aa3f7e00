"""Holding inference apart from PyBullet (a scripted NearQuery), and the world taking holders."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from conftest import HOME14, OPEN_FINGERS

from bi3d import robot
from bi3d.geometry import matrix_to_pose
from bi3d.planning.collision_world import GRASP_LINKS
from bi3d.planning.holding import (
    CLOSED_MARGIN,
    FINGER_LINKS,
    HOLD_DISTANCE,
    closed_grippers,
    infer_holders,
)
from bi3d.planning.kinematics import PandaKinematics
from bi3d.types import Attachment, Pose, Primitive, PrimitiveShape, SceneObjectState

LEFT_CLOSED = np.array([0.01, 0.01, 0.04, 0.04])
BOTH_CLOSED = np.full(4, 0.01)


def obj(name: str, attached: Attachment = Attachment.NONE) -> SceneObjectState:
    return SceneObjectState(
        name,
        Pose(np.zeros(3), np.array([0, 0, 0, 1.0])),
        [Primitive(PrimitiveShape.BOX, (0.05, 0.05, 0.05), Pose.identity())],
        attached,
    )


def near_from(touching: dict[tuple[str, str], set[int]]):
    """A NearQuery: (arm, object) -> the links within HOLD_DISTANCE of it."""

    def near(arm: str, name: str, links: Sequence[int], distance: float) -> list[bool]:
        assert distance == HOLD_DISTANCE
        return [li in touching.get((arm, name), set()) for li in links]

    return near


def test_closed_grippers_threshold():
    open_w = robot.FINGER_OPEN_WIDTH
    f = np.array([open_w, open_w - CLOSED_MARGIN * 0.5, open_w, open_w - CLOSED_MARGIN * 1.5])
    assert closed_grippers(f) == {"left": False, "right": True}


def test_friction_grasp_needs_a_closed_gripper_and_both_fingers():
    both = {("left", "stick"): set(FINGER_LINKS)}
    one = {("left", "stick"): {FINGER_LINKS[0]}}
    assert infer_holders([obj("stick")], LEFT_CLOSED, near_from(both)) == {"stick": ("left",)}
    assert infer_holders([obj("stick")], OPEN_FINGERS, near_from(both)) == {}
    assert infer_holders([obj("stick")], LEFT_CLOSED, near_from(one)) == {}


def test_reported_holder_kept_and_other_closed_hand_joins():
    touching = {("right", "tray"): {GRASP_LINKS[0]}}
    tray = obj("tray", Attachment.LEFT)
    assert infer_holders([tray], BOTH_CLOSED, near_from(touching)) == {"tray": ("left", "right")}
    assert infer_holders([tray], LEFT_CLOSED, near_from(touching)) == {"tray": ("left",)}


def test_multi_link_body_keeps_only_the_touched_links():
    objects = [obj("cabinet", Attachment.LEFT), obj("cabinet/drawer", Attachment.LEFT)]
    touching = {("left", "cabinet/drawer"): set(FINGER_LINKS)}
    holders = infer_holders(objects, LEFT_CLOSED, near_from(touching))
    assert holders == {"cabinet/drawer": ("left",)}
    # No link touched: every reported link stays held by the reported holder.
    holders = infer_holders(objects, LEFT_CLOSED, near_from({}))
    assert holders == {"cabinet": ("left",), "cabinet/drawer": ("left",)}


def tcp_stick(arm: str = "left") -> SceneObjectState:
    pos, quat = matrix_to_pose(PandaKinematics(arm).tcp_transform(robot.JOINT_HOME))
    return SceneObjectState(
        "stick",
        Pose(np.asarray(pos), np.asarray(quat)),
        [Primitive(PrimitiveShape.BOX, (0.03, 0.02, 0.06), Pose.identity())],
    )


def test_world_takes_the_holders_it_is_given(world):
    """No inference inside the world: a stick between closed fingers is held only when said."""
    sideways = HOME14 + np.eye(14)[0] * 0.1  # the left hand moves ~4.5 cm along its fingers
    world.set_fingers(LEFT_CLOSED)
    try:
        world.set_objects([tcp_stick()], HOME14)  # nothing reported, nothing held
        assert world.holders == {}
        assert world.collisions(sideways) == [("left_arm", "stick")]
        world.set_holders({"stick": ("left",)})
        assert world.holders == {"stick": ("left",)}
        assert world.is_valid(HOME14) and world.is_valid(sideways)  # carried
        world.set_holders({})  # and free again
        assert world.collisions(sideways) == [("left_arm", "stick")]
    finally:
        world.set_fingers(OPEN_FINGERS)
        world.set_objects([], HOME14)


@pytest.mark.parametrize(
    "holders, match",
    [({"nothing": ("left",)}, "not a scene object"), ({"stick": ()}, "distinct arms"),
     ({"stick": ("left", "left")}, "distinct arms"), ({"stick": ("middle",)}, "distinct arms")],
)
def test_world_rejects_bad_holders(world, holders, match):
    world.set_objects([tcp_stick()], HOME14)
    with pytest.raises(ValueError, match=match):
        world.set_holders(holders)
    assert world.holders == {}  # refused as a whole
    world.set_objects([], HOME14)
