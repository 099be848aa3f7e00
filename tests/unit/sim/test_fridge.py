import numpy as np
import pytest

from bi3d.sim.tasks import make_task

NAME = "put_bottle_in_fridge"


def test_reset_is_deterministic_and_unsolved(scene):
    task = make_task(NAME)
    instr = task.reset(scene, 2, seed=7)
    assert "red bottle" in instr
    assert abs(task.door_angle(scene)) < 0.01  # the door starts closed
    assert not task.bottle_inside(scene) and not task.success(scene)
    first = {o.name: (o.pose.position.copy(), o.pose.orientation_xyzw.copy())
             for o in task.scene_objects()}
    assert {"fridge", "fridge/door", "bottle_red"} <= set(first)
    assert instr == task.reset(scene, 2, seed=7)
    for o in task.scene_objects():
        assert np.array_equal(o.pose.position, first[o.name][0])
        assert np.array_equal(o.pose.orientation_xyzw, first[o.name][1])
    task.reset(scene, 2, seed=8)
    assert not np.array_equal(scene.body_pose("bottle_red").position, first["bottle_red"][0])


@pytest.mark.parametrize(("variation", "seed"), [(0, 0), (3, 13)])
def test_expert_opens_door_and_puts_bottle_in(expert, variation, seed):
    demo = expert.run(NAME, variation, seed)
    assert demo.success, demo.error
    task = expert.task
    assert task.door_angle(expert.scene) > np.radians(70)
    assert task.bottle_inside(expert.scene)
    # Gripper changes happen in keyposes of their own (arms at rest, planner-friendly).
    for prev, kp in zip(demo.keyposes, demo.keyposes[1:], strict=False):
        for a in range(2):
            if kp.gripper_open[a] != prev.gripper_open[a]:
                assert np.allclose(kp.poses[a].position, prev.poses[a].position)
