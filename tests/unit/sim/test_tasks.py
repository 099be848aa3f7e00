import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from bi3d.robot import TABLE_TOP_HEIGHT
from bi3d.sim.bodies import link_pose
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks import TASKS, fridge, make_task
from bi3d.sim.tasks.rope import SEGMENTS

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


# --- success predicates: a state just past success and near misses just short of it ------
# The physics state is set directly (bodies teleported, joints reset, grasps attached) and
# never stepped, so each case reads exactly the state it names.

def _place(scene: BimanualScene, name: str, position, orientation_xyzw=(0.0, 0.0, 0.0, 1.0),
           ) -> None:
    pb.resetBasePositionAndOrientation(scene.bodies[name].body_id, [float(v) for v in position],
                                       [float(v) for v in orientation_xyzw],
                                       physicsClientId=scene.client)


def _set_joint(scene: BimanualScene, body: str, link: str, value: float) -> None:
    b = scene.bodies[body]
    pb.resetJointState(b.body_id, b.link_index[link], value, physicsClientId=scene.client)


def _tilted(degrees: float) -> np.ndarray:
    return Rotation.from_euler("x", degrees, degrees=True).as_quat()


def _free_hands(scene: BimanualScene) -> None:
    for arm in range(2):
        scene.release(arm)


LIFT_TASKS = ["lift_tray", "lift_ball", "pick_laptop", "pick_plate"]


@pytest.mark.parametrize("name", LIFT_TASKS)
def test_lift_success_needs_the_full_rise_and_a_level_object(scene, name):
    task = make_task(name)
    task.reset(scene, 0, seed=2)
    x, y, _ = scene.body_pose(task.obj).position
    z0 = task.start_z
    _place(scene, task.obj, (x, y, z0 + 0.12), _tilted(15))
    assert task.success(scene)  # 12 cm up, 15 degrees off level
    _place(scene, task.obj, (x, y, z0 + 0.08))
    assert not task.success(scene), "8 cm is short of the 10 cm rise"
    if name == "lift_ball":
        _place(scene, task.obj, (x, y, z0 + 0.12), _tilted(90))
        assert task.success(scene), "a ball has no level: any orientation counts"
    else:
        _place(scene, task.obj, (x, y, z0 + 0.12), _tilted(25))
        assert not task.success(scene), f"a {task.obj} tilted 25 degrees is not level"


@pytest.mark.parametrize("variation", [0, 1, 2])
def test_push_box_success_needs_the_box_in_its_own_area(scene, variation):
    task = make_task("push_box")
    task.reset(scene, variation, seed=3)
    z = scene.body_pose("box").position[2]
    tx, ty = task.target
    _place(scene, "box", (tx + 0.035, ty, z))
    assert task.success(scene)
    _place(scene, "box", (tx - 0.06, ty, z))
    assert not task.success(scene), "pushed 6 cm short of the area"
    other = task.targets[(variation + 1) % len(task.targets)][1]
    _place(scene, "box", (tx, ty - task.targets[variation][1] + other, z))
    assert not task.success(scene), "the box in another colour's area"


@pytest.mark.parametrize("variation", [0, 1, 2])
def test_push_buttons_success_needs_exactly_the_named_pair_pressed(scene, variation):
    task = make_task("push_buttons")
    task.reset(scene, variation, seed=4)
    want = [task.colours[i] for i in task.pairs[variation]]
    (other,) = set(task.colours) - set(want)

    def press(depths: dict[str, float]) -> bool:
        for c in task.colours:
            _set_joint(scene, "buttons", f"button_{c}", -depths.get(c, 0.0) * task.travel)
        return task.success(scene)

    assert press({want[0]: 0.7, want[1]: 0.7})
    assert not press({want[0]: 1.0, want[1]: 0.5}), "one button only half pressed"
    assert not press({want[0]: 1.0}), "one button left up"
    assert not press({want[0]: 1.0, other: 1.0}), "the wrong pair"
    assert not press(dict.fromkeys(task.colours, 1.0)), "all three buttons"


@pytest.mark.parametrize("name", ["handover_item_easy", "handover_item"])
def test_handover_success_needs_the_item_in_the_left_hand_only_and_lifted(scene, name):
    task = make_task(name)
    task.reset(scene, 1, seed=5)
    up = (0.6, 0.0, TABLE_TOP_HEIGHT + 0.2)  # clear of both hands at home
    _place(scene, task.item, up)
    assert not any(scene.touching(0, task.item)) and not any(scene.touching(1, task.item))
    scene.attach(0, task.item)
    assert task.success(scene)
    _free_hands(scene)
    scene.attach(1, task.item)
    assert not task.success(scene), "the item is still in the right hand"
    _free_hands(scene)
    scene.attach(0, task.item)
    _place(scene, task.item, (0.6, 0.0, TABLE_TOP_HEIGHT + 0.08))
    assert not task.success(scene), "handed over but not lifted 10 cm off the table"
    # The right hand still closed on the item while the left holds it too (attached after
    # reset_arms, whose opening of the left gripper releases its grasps).
    _place(scene, task.item, scene.tcp_pose(1).position)
    scene.reset_arms(scene.joint_positions(), gripper_open=(True, False))
    scene.attach(0, task.item)
    assert scene.holding(0, task.item) and any(scene.touching(1, task.item))
    assert not task.success(scene), "the right hand has not let go"
    scene.reset_arms(scene.joint_positions())
    _free_hands(scene)
    if name == "handover_item":  # a distractor handed over instead of the named item
        distractor = next(n for n in scene.bodies if n.startswith("item_") and n != task.item)
        _place(scene, distractor, up)
        _place(scene, task.item, (0.45, -0.2, TABLE_TOP_HEIGHT + 0.2))
        scene.attach(0, distractor)
        assert not task.success(scene), "the left hand holds the wrong item"
        _free_hands(scene)


def test_drawer_success_needs_the_item_dropped_inside_the_open_drawer(scene):
    task = make_task("put_item_in_drawer")
    task.reset(scene, 2, seed=6)
    body = scene.bodies["cabinet"]
    closed = link_pose(scene.client, body, "drawer").position
    dd, _, _ = task.drawer_dims
    # Where the expert drops the item: the middle of the part of the drawer that comes out.
    drop = closed + np.array([-task.open_distance - dd / 2 + 0.09, 0.0, 0.03])
    _set_joint(scene, "cabinet", "drawer", task.open_distance)
    _place(scene, task.item, drop)
    assert task.success(scene)
    scene.attach(1, task.item)
    assert not task.success(scene), "still in the right hand"
    _free_hands(scene)
    _set_joint(scene, "cabinet", "drawer", 0.03)
    assert not task.success(scene), "the drawer was not pulled out far enough"
    _set_joint(scene, "cabinet", "drawer", task.open_distance)
    front = link_pose(scene.client, body, "drawer").position - np.array([dd / 2 + 0.01, 0, 0])
    _place(scene, task.item, front + np.array([0.0, 0.0, 0.03]))
    assert not task.success(scene), "just in front of the drawer"
    _place(scene, task.item, drop + np.array([0.0, 0.0, 0.05]))
    assert not task.success(scene), "above the drawer, not in it"


def test_fridge_success_needs_the_bottle_upright_inside_and_released(scene):
    task = make_task("put_bottle_in_fridge")
    task.reset(scene, 1, seed=7)
    fx, fy = task.fridge_xy
    z = TABLE_TOP_HEIGHT + 0.001 + fridge.WALL + fridge.BOTTLE_H / 2
    inside = (fx, fy - 0.01, z)
    _place(scene, task.bottle, inside, _tilted(20))
    assert task.success(scene)
    scene.attach(1, task.bottle)
    assert not task.success(scene), "still in the right hand"
    _free_hands(scene)
    _place(scene, task.bottle, inside, _tilted(40))
    assert not task.success(scene), "inside but tipped over"
    _place(scene, task.bottle, (fx - task.depth / 2 - 0.01, fy - 0.01, z))
    assert not task.success(scene), "just in front of the opening"


def test_rope_success_needs_it_nearly_straight(scene):
    task = make_task("straighten_rope")
    task.reset(scene, 0, seed=8)
    assert task.end_distance(scene) < 0.85 * task.span  # bent at reset

    def bend(angle: float) -> bool:
        for i in range(1, SEGMENTS):
            _set_joint(scene, "rope", f"seg{i}", angle)
        return task.success(scene)

    assert bend(0.0)
    assert bend(0.12) and task.end_distance(scene) > 0.95 * task.span
    assert not bend(0.15), "bent a little too much"
    assert 0.9 * task.span < task.end_distance(scene) < 0.93 * task.span  # a near miss
