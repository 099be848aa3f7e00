"""take_tray_out_of_oven and sweep_to_dustpan: randomisation, success predicates with near
misses (state set directly, never stepped, as in test_tasks.py) and one expert run each."""

import numpy as np
import pytest
from physics_state import place as _place
from physics_state import set_joint as _set_joint
from scipy.spatial.transform import Rotation

from bi3d.robot import TABLE_TOP_HEIGHT
from bi3d.sim.tasks import TASKS, make_task
from bi3d.sim.tasks import oven as oven_mod
from bi3d.sim.workspace import WORKSPACE_X, WORKSPACE_Y

OVEN, SWEEP = "take_tray_out_of_oven", "sweep_to_dustpan"




def _yawed(yaw: float, tilt_deg: float = 0.0) -> np.ndarray:
    return (Rotation.from_euler("z", yaw) * Rotation.from_euler("y", tilt_deg, degrees=True)
            ).as_quat()


def test_both_tasks_are_registered():
    assert {OVEN, SWEEP} <= set(TASKS)


# --------------------------------------------------------------------- take_tray_out_of_oven

def test_oven_base_spans_the_published_yaw_and_the_workspace(scene):
    task = make_task(OVEN)
    yaws, ys = [], []
    for seed in range(12):
        task.reset(scene, 0, seed)
        b = task.base
        assert abs(b.yaw) <= oven_mod.YAW_BOUND
        assert WORKSPACE_X[0] <= b.x <= WORKSPACE_X[1] and WORKSPACE_Y[0] <= b.y <= WORKSPACE_Y[1]
        yaws.append(b.yaw)
        ys.append(b.y)
        # The tray starts on the rack inside, turned with the oven, the door closed.
        assert abs(task.door_angle(scene)) < 0.01
        assert not task.tray_out(scene) and not task.success(scene)
    assert max(yaws) - min(yaws) > np.radians(40), "yaw spread far short of +-45 degrees"
    assert max(ys) - min(ys) > 0.05


def test_oven_success_needs_the_tray_fully_out_level_and_held_up(scene):
    task = make_task(OVEN)
    task.reset(scene, 0, seed=3)
    yaw = task.base.yaw
    front = -task.depth / 2 - oven_mod.WALL  # the door's outer face, oven frame
    z_up = task.tray_z0 + 0.08

    def tray_at(local_x: float, z: float, tilt: float = 0.0) -> bool:
        _place(scene, "tray", (*task.base.to_world((local_x, task.tray_off_y)), z),
               _yawed(yaw, tilt))
        return task.success(scene)

    _set_joint(scene, "oven", "door", -np.radians(95))
    out_x = front - task.tray_x / 2 - 0.01  # rear edge 1 cm in front of the opening
    assert tray_at(out_x, z_up)
    assert tray_at(out_x, z_up, tilt=20), "20 degrees off level still counts as held"
    assert not tray_at(task.tray_local_x, task.tray_z0), "door open, tray untouched inside"
    assert not tray_at(front - task.tray_x / 2 + 0.02, z_up), "rear edge still in the oven"
    assert not tray_at(out_x, task.tray_z0 + 0.02), "out, but only 2 cm above rack height"
    assert not tray_at(out_x, TABLE_TOP_HEIGHT + task.tray_t / 2), "dropped on the table"
    assert not tray_at(out_x, z_up, tilt=35), "out and up but tipped 35 degrees"


def test_oven_expert_opens_the_door_and_takes_the_tray_out(expert):
    demo = expert.run(OVEN, 0, 1)
    assert demo.success, demo.error
    task = expert.task
    assert task.door_angle(expert.scene) > np.radians(80)
    assert expert.scene.holding(1, "tray")
    # Gripper changes happen in keyposes of their own (arms at rest, planner-friendly).
    for prev, kp in zip(demo.keyposes, demo.keyposes[1:], strict=False):
        for a in range(2):
            if kp.gripper_open[a] != prev.gripper_open[a]:
                assert np.allclose(kp.poses[a].position, prev.poses[a].position)


# -------------------------------------------------------------------------- sweep_to_dustpan

def test_sweep_dirt_is_sampled_inside_its_boundary_and_the_layout_moves(scene):
    task = make_task(SWEEP)
    centres = []
    for seed in range(8):
        task.reset(scene, 0, seed)
        (hx, hy), c = task.dirt_half, task.centre
        pts = np.array([scene.body_pose(n).position[:2] for n in task.dirt])
        assert len(pts) == 5
        assert np.all(np.abs(pts - c) <= np.array([hx, hy]) + 0.005)  # settled in place
        gaps = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(5)
        assert gaps.min() > 0.02
        assert task.dirt_in_pan(scene) == 0 and not task.success(scene)
        centres.append(c)
    spread = np.ptp(np.array(centres), axis=0)
    assert spread[0] > 0.05 and spread[1] > 0.08


def test_sweep_success_needs_all_dirt_in_the_pan_on_the_table(scene):
    task = make_task(SWEEP)
    task.reset(scene, 0, seed=4)
    o = scene.body_pose("dustpan").position
    dp, w = task.pan_depth, task.pan_width
    z = TABLE_TOP_HEIGHT + 0.007
    inside = [(o[0] + dx, o[1] - dp / 2 + dy, z) for dx, dy in
              ((-0.06, 0.02), (-0.03, -0.02), (0.0, 0.0), (0.03, 0.02), (0.06, -0.02))]

    def dirt_at(points) -> bool:
        for name, p in zip(task.dirt, points, strict=True):
            _place(scene, name, p)
        return task.success(scene)

    assert dirt_at(inside)
    assert task.dirt_in_pan(scene) == 5
    next_to = [(x, o[1] + 0.01, z) for x, _, _ in inside[:1]] + inside[1:]
    assert not dirt_at(next_to), "one piece just outside the pan's opening"
    assert task.dirt_in_pan(scene) == 4
    beside = [(o[0] + w / 2 + 0.01, o[1] - dp / 2, z), *inside[1:]]
    assert not dirt_at(beside), "one piece beside the pan's side wall"
    above = [(x, y, TABLE_TOP_HEIGHT + 0.05) for x, y, _ in inside[:1]] + inside[1:]
    assert not dirt_at(above), "one piece above the pan, not in it"
    # All five in the pan's footprint, but the pan lifted off the table / tipped.
    assert dirt_at(inside)
    _place(scene, "dustpan", o + np.array([0.0, 0.0, 0.05]))
    moved = [(x, y, zz + 0.05) for x, y, zz in inside]
    assert not dirt_at(moved), "the pan is held up off the table"
    _place(scene, "dustpan", o, Rotation.from_euler("y", 20, degrees=True).as_quat())
    assert not dirt_at(inside), "the pan is tipped"


def test_sweep_expert_sweeps_all_dirt_into_the_pan(expert):
    demo = expert.run(SWEEP, 0, 2)
    assert demo.success, demo.error
    task = expert.task
    assert task.dirt_in_pan(expert.scene) == 5
    assert expert.scene.holding(1, "dustpan") and expert.scene.holding(0, "broom")


@pytest.mark.parametrize("name", [OVEN, SWEEP])
def test_reset_is_reproducible(scene, name):
    task = make_task(name)
    instr = task.reset(scene, 0, seed=11)
    first = {o.name: o.pose.position.copy() for o in task.scene_objects()}
    assert instr == task.reset(scene, 0, seed=11)
    assert all(np.array_equal(first[o.name], o.pose.position) for o in task.scene_objects())
    task.reset(scene, 0, seed=12)
    assert any(not np.array_equal(first[o.name], o.pose.position) for o in task.scene_objects())
