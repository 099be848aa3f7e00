import numpy as np
import pytest

from bi3d.sim.tasks import TASKS, make_task

REQUIRED = {"lift_tray", "lift_ball", "push_box", "pick_laptop"}


def test_registry():
    assert len(TASKS) >= 10
    assert set(TASKS) >= REQUIRED
    with pytest.raises(ValueError, match=r"valid tasks.*lift_tray"):
        make_task("fold_laundry")


def test_bad_variation_names_range(scene):
    t = make_task("lift_tray")
    with pytest.raises(ValueError, match=r"variations 0\.\.4"):
        t.reset(scene, 99, 0)


@pytest.mark.parametrize("name", sorted(TASKS))
def test_reset_objects_keyposes(scene, name):
    task = make_task(name)
    instr = task.reset(scene, task.num_variations - 1, seed=1)
    assert instr in task.instruction_templates(task.num_variations - 1)
    objs = task.scene_objects()
    assert objs and all(o.primitives for o in objs)
    kps = task.expert_keyposes(scene)
    assert len(kps) >= 3
    for k in kps:
        assert len(k.poses) == 2 and len(k.gripper_open) == 2 and len(k.ignore_collision) == 2
    assert not task.success(scene)  # nothing is solved at reset
    first = {o.name: o.pose.position.copy() for o in objs}
    task.reset(scene, task.num_variations - 1, seed=1)  # same seed, same episode
    again = {o.name: o.pose.position for o in task.scene_objects()}
    assert all(np.array_equal(first[n], again[n]) for n in first)
