"""Every task's success predicate (a positive beside near misses, physics state set directly),
its randomisation and its language. One file past 400 lines on purpose: the same pattern per
task, sharing one scene and the physics_state helpers."""

import numpy as np
import pytest
from physics_state import place as _place
from physics_state import set_joint as _set_joint
from scipy.spatial.transform import Rotation

from bi3d.eval.benchmark import PERACT2, Split
from bi3d.robot import TABLE_TOP_HEIGHT
from bi3d.sim.bodies import link_pose
from bi3d.sim.scene import BimanualScene
from bi3d.sim.tasks import TASKS, drawer, fridge, handover, make_task, reset_problem
from bi3d.sim.tasks.push import BUTTON_COLOURS
from bi3d.sim.tasks.rope import SEGMENTS
from bi3d.sim.workspace import WORKSPACE_X, WORKSPACE_Y

REQUIRED = {"lift_tray", "lift_ball", "push_box", "pick_laptop"}


def test_registry():
    assert len(TASKS) == 13  # PerAct2's bimanual tasks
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



def _tilted(degrees: float) -> np.ndarray:
    return Rotation.from_euler("x", degrees, degrees=True).as_quat()


def _free_hands(scene: BimanualScene) -> None:
    for arm in range(2):
        scene.release(arm)


LIFT_TASKS = ["lift_tray", "lift_ball", "pick_laptop", "pick_plate"]


def _hold_with(scene: BimanualScene, body: str, arms: tuple[int, ...]) -> None:
    """Weld ``body`` where it is to the hands of ``arms`` (and to no other)."""
    _free_hands(scene)
    for arm in arms:
        scene.attach(arm, body)


@pytest.mark.parametrize("name", LIFT_TASKS)
def test_lift_success_needs_both_hands_the_full_rise_and_a_level_object(scene, name):
    task = make_task(name)
    task.reset(scene, 0, seed=2)
    x, y, _ = scene.body_pose(task.obj).position
    z0 = task.start_z
    _place(scene, task.obj, (x, y, z0 + 0.12), _tilted(15))
    _hold_with(scene, task.obj, (0, 1))
    assert task.success(scene)  # 12 cm up, 15 degrees off level, in both hands
    _free_hands(scene)
    assert not task.success(scene), "12 cm up but held by no hand: knocked up, not lifted"
    for arm in (0, 1):
        _hold_with(scene, task.obj, (arm,))
        assert not task.success(scene), f"held by the {('left', 'right')[arm]} hand only"
    _place(scene, task.obj, (x, y, z0 + 0.08))
    _hold_with(scene, task.obj, (0, 1))
    assert not task.success(scene), "8 cm is short of the 10 cm rise"
    if name == "lift_ball":
        _place(scene, task.obj, (x, y, z0 + 0.12), _tilted(90))
        assert task.success(scene), "a ball has no level: any orientation counts"
    else:
        _place(scene, task.obj, (x, y, z0 + 0.12), _tilted(25))
        assert not task.success(scene), f"a {task.obj} tilted 25 degrees is not level"
    _free_hands(scene)


def test_lift_ball_success_needs_the_named_ball_not_the_distractor(scene):
    task = make_task("lift_ball")
    task.reset(scene, 3, seed=4)
    assert task.distractor != task.obj and task.distractor in scene.bodies
    x, y, z = scene.body_pose(task.distractor).position
    _place(scene, task.distractor, (x, y, z + 0.15))
    _hold_with(scene, task.distractor, (0, 1))
    assert not task.success(scene), "the other colour's ball was lifted"
    _free_hands(scene)


def test_lift_ball_language_alone_names_the_target(scene):
    """Two balls of one size, of different colours, in random order in the scene: only the
    instruction's colour tells them apart; held-out colours never appear in training."""
    task = make_task("lift_ball")
    unseen = {task.colours[v] for v in task.unseen_variations}
    assert unseen and len(unseen) < task.num_variations
    for v in range(task.num_variations):
        task.variation = v
        pool = task.distractor_colours()
        assert task.colours[v] not in pool and pool
        if v not in task.unseen_variations:
            assert not unseen & set(pool), f"v{v}: a held-out colour as distractor"
    first = []
    for seed in range(6):
        task.reset(scene, seed % 6, seed)
        target, other = task.obj, task.distractor
        colour = task.colours[seed % 6]
        assert colour in task.instruction and target == f"ball_{colour}"
        assert other.split("_")[1] not in task.instruction
        r_t = scene.bodies[target].spec.links[0].prims[0].dims
        assert r_t == scene.bodies[other].spec.links[0].prims[0].dims  # same size
        first.append(next(n for n in scene.bodies if n.startswith("ball_")) == target)
        # The distractor stands out of the hands' way in the target's turned frame.
        assert task._clear_of_hands(task.placement, scene.body_pose(other).position[:2])
    assert any(first) and not all(first), "the target must not always be added first"


def _grasp(task, scene: BimanualScene):
    """(left, right) grasp poses: the keypose where both grippers close."""
    kp = next(k for k in task.expert_keyposes(scene) if not any(k.gripper_open))
    return kp.poses


@pytest.mark.parametrize("name", LIFT_TASKS)
def test_lift_placement_covers_the_workspace_with_the_published_yaw(scene, name):
    task = make_task(name)
    bound = {"lift_tray": 22.5, "lift_ball": 22.5, "pick_laptop": 180.0, "pick_plate": 0.0}
    assert np.degrees(task.yaw_bound) == pytest.approx(bound[name])
    xs, ys, yaws = [], [], []
    for seed in range(8):
        task.reset(scene, seed % task.num_variations, seed)
        pl = task.placement
        assert WORKSPACE_X[0] < pl.x < WORKSPACE_X[1] and WORKSPACE_Y[0] < pl.y < WORKSPACE_Y[1]
        assert abs(pl.yaw) <= task.yaw_bound + 1e-9
        xs.append(pl.x)
        ys.append(pl.y)
        yaws.append(pl.yaw)
        pose = scene.body_pose(task.obj)
        assert np.allclose(pose.position[:2], pl.xy, atol=0.01)  # settled where placed
        if name in ("lift_tray", "pick_laptop"):  # the body turned by the placement's yaw
            body_yaw = Rotation.from_quat(pose.orientation_xyzw).as_euler("ZYX")[0]
            assert abs(np.angle(np.exp(1j * (body_yaw - pl.yaw)))) < np.radians(2)
        left, right = _grasp(task, scene)
        # The grasps sit either side of the object, the left hand on the left arm's side.
        mid = 0.5 * (left.position[:2] + right.position[:2])
        assert np.allclose(mid, pose.position[:2], atol=0.01)
        assert left.position[1] > right.position[1]
    assert np.ptp(ys) > 0.05, "placements must spread over the workspace"
    if name in ("lift_ball", "pick_plate"):
        assert np.ptp(xs) > 0.05
    if task.yaw_bound > 0:
        assert np.ptp(yaws) > task.yaw_bound, "yaw must spread over its range"


@pytest.mark.parametrize("yaw_deg", [0, 40, 50, 90, 135, 180, -100, -170])
def test_pick_laptop_hands_take_the_sides_facing_their_arms(scene, yaw_deg):
    """Turned by any yaw, each hand grasps the side whose normal points most towards its
    own arm (within 45 degrees of +y for the left), approaching across it."""
    task = make_task("pick_laptop")
    task.reset(scene, 0, seed=1)
    x, y, z = scene.body_pose("laptop").position
    _place(scene, "laptop", (x, y, z), Rotation.from_euler("z", yaw_deg, degrees=True).as_quat())
    left, right = _grasp(task, scene)
    for pose, side in ((left, 1.0), (right, -1.0)):
        approach = Rotation.from_quat(pose.orientation_xyzw).as_matrix()[:, 2]
        assert abs(approach[2]) < 1e-6  # horizontal
        assert -side * approach[1] >= np.cos(np.radians(45)) - 1e-6
        # The grasp point lies on the laptop's edge, grip_depth inside it.
        local = Rotation.from_euler("z", -yaw_deg, degrees=True).apply(
            pose.position - np.array([x, y, z]))
        on_y_edge = abs(abs(local[1]) - (task.edge_y - task.grip_depth)) < 1e-6
        on_x_edge = abs(abs(local[0]) - (task.edge_x - task.grip_depth)) < 1e-6
        assert on_y_edge != on_x_edge


def test_lift_tray_grasps_turn_with_the_tray(scene):
    task = make_task("lift_tray")
    task.reset(scene, 0, seed=1)
    x, y, z = scene.body_pose("tray").position
    yaw = np.radians(20)
    _place(scene, "tray", (x, y, z), Rotation.from_euler("z", yaw).as_quat())
    left, right = _grasp(task, scene)
    n = np.array([-np.sin(yaw), np.cos(yaw)])  # the turned tray's +y wall normal
    assert np.allclose(left.position[:2], (x, y) + task.half_y * n, atol=1e-6)
    assert np.allclose(right.position[:2], (x, y) - task.half_y * n, atol=1e-6)
    # Fingers close across the wall: the TCP's y axis along the wall's normal.
    fingers = Rotation.from_quat(left.orientation_xyzw).as_matrix()[:2, 1]
    assert abs(abs(fingers @ n) - 1) < 1e-6


def _box_frame(task) -> tuple[np.ndarray, np.ndarray]:
    """The box's push axis and its left side at reset (unit vectors in world x, y)."""
    yaw = task.placement.yaw
    axis = np.array([np.cos(yaw), np.sin(yaw)])
    return axis, np.array([-axis[1], axis[0]])


@pytest.mark.parametrize("variation", [0, 1, 2])
def test_push_box_success_needs_the_box_in_its_area(scene, variation):
    task = make_task("push_box")
    task.reset(scene, variation, seed=3)
    z = scene.body_pose("box").position[2]
    target = np.asarray(task.target)
    axis, side = _box_frame(task)
    _place(scene, "box", (*(target + 0.035 * axis), z))
    assert task.success(scene)
    _place(scene, "box", (*(target - 0.06 * axis), z))
    assert not task.success(scene), "pushed 6 cm short of the area"
    _place(scene, "box", (*(target + 0.06 * side), z))
    assert not task.success(scene), "pushed 6 cm beside the area"
    _place(scene, "box", (*task.placement.xy, z))
    assert not task.success(scene), "not pushed at all"
    _place(scene, "box", (*np.asarray(task.distractor), z))
    assert not task.success(scene), "pushed into the other colour's area"


def test_push_box_is_placed_over_the_workspace_turned_and_both_areas_ahead_of_it(scene):
    task = make_task("push_box")
    xs, ys, yaws, far_flags = [], [], [], []
    for seed in range(10):
        task.reset(scene, seed % task.num_variations, seed)
        pl = task.placement
        assert WORKSPACE_X[0] <= pl.x <= WORKSPACE_X[1]
        assert WORKSPACE_Y[0] <= pl.y <= WORKSPACE_Y[1]
        assert abs(pl.yaw) <= np.deg2rad(10.0)
        # The box stands turned by the placement's yaw, its two areas ahead of it along the
        # box's own axis, turned with it: the named colour's near or far, the other not.
        for body in ("box", "target", "distractor_area"):
            yaw = Rotation.from_quat(scene.body_pose(body).orientation_xyzw).as_euler("ZYX")[0]
            assert abs(yaw - pl.yaw) < np.deg2rad(1.0), body
        axis, _ = _box_frame(task)
        near, far = (pl.xy + d * axis for d in task.push_distances)
        want = (far, near) if task.target_is_far else (near, far)
        assert np.allclose(task.target, want[0]) and np.allclose(task.distractor, want[1])
        assert np.allclose(scene.body_pose("target").position[:2], task.target)
        assert np.allclose(scene.body_pose("distractor_area").position[:2], task.distractor)
        assert task.distractor_colour != task.targets[task.variation]
        far_flags.append(task.target_is_far)
        xs.append(pl.x)
        ys.append(pl.y)
        yaws.append(pl.yaw)
    # The spread is the workspace's, not a few centimetres around one spot.
    assert np.ptp(xs) > 0.15 and np.ptp(ys) > 0.2
    assert min(yaws) < np.deg2rad(-3.0) and max(yaws) > np.deg2rad(3.0)
    # Near and far targets both occur: the distance is the instruction's to tell.
    assert any(far_flags) and not all(far_flags)


def test_push_box_expert_pushes_along_the_box_axis(scene):
    task = make_task("push_box")
    task.reset(scene, 0, seed=0)  # a placement turned by -9 degrees
    assert abs(task.placement.yaw) > np.deg2rad(5.0)
    axis, side = _box_frame(task)
    kps = task.expert_keyposes(scene)
    for arm in range(2):
        start, end = kps[1].poses[arm].position[:2], kps[2].poses[arm].position[:2]
        stroke = end - start
        # Along the box's axis as it stands after settling (within 0.1 degree of placed).
        assert abs(stroke @ side) < 2e-3 * np.linalg.norm(stroke) and stroke @ axis > 0.15
    # The hands sit on the box's back face, one each side of its midline.
    rel = [kps[1].poses[a].position[:2] - task.placement.xy for a in range(2)]
    assert rel[0] @ side > 0.05 > -0.05 > rel[1] @ side
    assert all(r @ axis < -task.size[0] / 2 for r in rel)


def _press(scene, task, depths: dict[str, float]) -> bool:
    """Set every button's cap to ``depths[colour]`` x its travel (0: up) and ask success."""
    for c in task.colours_of(task.variation):
        _set_joint(scene, f"button_{c}", "cap", -depths.get(c, 0.0) * task.travel)
    return task.success(scene)


@pytest.mark.parametrize("variation", [0, 1, 2, 29])
def test_push_buttons_success_needs_exactly_the_named_pair_pressed(scene, variation):
    task = make_task("push_buttons")
    task.reset(scene, variation, seed=4)
    want = task.named(variation)
    (other,) = set(task.colours_of(variation)) - set(want)
    assert _press(scene, task, {want[0]: 0.7, want[1]: 0.7})
    assert not _press(scene, task, {want[0]: 1.0, want[1]: 0.5}), "one only half pressed"
    assert not _press(scene, task, {want[0]: 1.0}), "one named button left up"
    assert not _press(scene, task, {want[0]: 1.0, other: 1.0}), "the distractor instead"
    assert not _press(scene, task, dict.fromkeys(task.colours_of(variation), 1.0)), \
        "the distractor pressed as well"


def test_push_buttons_language_alone_decides_which_two(scene):
    """The three variations of a colour combination show the same buttons and name
    different pairs: only the instruction tells which button is the distractor."""
    task = make_task("push_buttons")
    for t in range(0, task.num_variations, 3):
        vs = range(t, t + 3)
        assert len({task.colours_of(v) for v in vs}) == 1
        pairs = {frozenset(task.named(v)) for v in vs}
        assert len(pairs) == 3
    for v in (0, 1, 2, 25):
        instr = task.reset(scene, v, seed=9)
        names = {n.removeprefix("button_") for n in scene.bodies}
        assert names == set(task.colours_of(v))  # the distractor is in the scene
        (other,) = names - set(task.named(v))
        words = instr.split()
        assert all(c in words for c in task.named(v)) and other not in words


def test_push_buttons_are_placed_apart_inside_the_workspace(scene):
    task = make_task("push_buttons")
    seen = []
    half = np.hypot(*task.base_size[:2]) / 2
    for seed in range(8):
        task.reset(scene, seed, seed)
        xy = [scene.body_pose(f"button_{c}").position[:2] for c in task.colours_of(seed)]
        for i, p in enumerate(xy):
            assert WORKSPACE_X[0] + half <= p[0] <= WORKSPACE_X[1] - half
            assert WORKSPACE_Y[0] + half <= p[1] <= WORKSPACE_Y[1] - half
            assert all(np.linalg.norm(p - q) >= task.min_distance for q in xy[:i])
        seen.extend(xy)
    seen = np.array(seen)
    assert np.ptp(seen[:, 0]) > 0.2 and np.ptp(seen[:, 1]) > 0.35


def test_push_buttons_holds_out_colour_combinations_for_the_unseen_split():
    task = make_task("push_buttons")
    assert task.num_variations == 3 * len(task.triples)
    unseen = set(PERACT2.variations("push_buttons", Split.EVAL_UNSEEN))
    assert unseen == set(task.unseen_variations) and unseen
    train = PERACT2.variations("push_buttons", Split.TRAIN)
    assert not unseen & set(train)
    train_triples = {frozenset(task.colours_of(v)) for v in train}
    unseen_triples = {frozenset(task.colours_of(v)) for v in unseen}
    assert not train_triples & unseen_triples  # combinations never shown in training
    # ... of colours that training shows: all 18 of them.
    assert set().union(*train_triples) == set(BUTTON_COLOURS) and len(BUTTON_COLOURS) == 18
    assert len(set(task.triples)) == len(task.triples)
    assert all(len(set(t)) == 3 for t in task.triples)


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


def test_handover_item_has_five_separated_items_and_distractors_of_seen_colours(scene):
    task = make_task("handover_item")
    unseen = {task.colours[v] for v in task.unseen_variations}
    assert unseen and not unseen & set(handover.SEEN)
    for variation in (0, task.unseen_variations[0]):
        task.reset(scene, variation, seed=9)
        items = [n for n in scene.bodies if n.startswith("item_")]
        assert len(items) == 5 and task.item in items
        assert task.colours[variation] in task.instruction
        distractors = {n.removeprefix("item_") for n in items if n != task.item}
        assert not distractors & unseen, "a held-out colour leaked into a scene as distractor"
        half = np.array(handover.STICK[:2]) / 2
        xy = [scene.body_pose(n).position[:2] for n in items]
        for i in range(5):
            assert WORKSPACE_X[0] - 1e-3 <= xy[i][0] - half[0]
            assert xy[i][0] + half[0] <= WORKSPACE_X[1] + 1e-3
            for j in range(i):
                assert handover.footprint_gap(xy[i], xy[j], half) >= handover.MIN_GAP - 2e-3


def test_unseen_handover_colours_never_reach_training_demos():
    from bi3d.eval.benchmark import PERACT2, Split
    for name in ("handover_item", "handover_item_easy"):
        held_out = set(make_task(name).unseen_variations)
        train = {e.variation for e in PERACT2.episodes(Split.TRAIN, tasks=[name])}
        assert held_out and not train & held_out
        unseen = {e.variation for e in PERACT2.episodes(Split.EVAL_UNSEEN, tasks=[name])}
        assert unseen == held_out


def test_handover_easy_stick_is_placed_over_the_workspace_and_turned(scene):
    task = make_task("handover_item_easy")
    xy, yaws = [], []
    for seed in range(8):
        task.reset(scene, 0, seed)
        p = scene.body_pose(task.item)
        xy.append(p.position[:2])
        yaws.append(Rotation.from_quat(p.orientation_xyzw).as_euler("xyz")[2])
    xy = np.array(xy)
    assert np.ptp(xy[:, 0]) > 0.1 and np.ptp(xy[:, 1]) > 0.1
    assert max(np.abs(yaws)) <= np.radians(22.5) + 0.02 and np.ptp(yaws) > np.radians(15)


def _in_link(scene: BimanualScene, body: str, link: str, local) -> np.ndarray:
    """A point given in a link's frame, in world coordinates."""
    lp = link_pose(scene.client, scene.bodies[body], link)
    return lp.position + Rotation.from_quat(lp.orientation_xyzw).apply(local)


@pytest.mark.parametrize("variation", [0, 1, 2])
def test_drawer_success_needs_the_item_in_the_named_open_drawer(scene, variation):
    task = make_task("put_item_in_drawer")
    task.reset(scene, variation, seed=6)
    assert task.drawer_of(variation) in task.instruction  # only the language names it
    named = task.drawer
    other = next(f"drawer_{n}" for n in drawer.DRAWERS if f"drawer_{n}" != named)
    dd, _, _ = task.drawer_dims
    drop = (-dd / 2 + 0.09, 0.0, 0.03)  # where the expert drops it: the part that comes out
    _set_joint(scene, "cabinet", named, task.open_distance)
    _place(scene, task.item, _in_link(scene, "cabinet", named, drop))
    assert task.success(scene)
    scene.attach(1, task.item)
    assert not task.success(scene), "still in the right hand"
    _free_hands(scene)
    _place(scene, task.item, _in_link(scene, "cabinet", named, (-dd / 2 - 0.01, 0.0, 0.03)))
    assert not task.success(scene), "just in front of the drawer"
    _place(scene, task.item, _in_link(scene, "cabinet", named, (drop[0], 0.0, 0.08)))
    assert not task.success(scene), "above the drawer, not in it"
    _set_joint(scene, "cabinet", named, 0.05)
    _place(scene, task.item, _in_link(scene, "cabinet", named, (dd / 2 - 0.05, 0.0, 0.03)))
    assert task.item_in(scene, named)
    assert not task.success(scene), "in the drawer, but the drawer is pulled out 5 cm only"
    _set_joint(scene, "cabinet", named, 0.0)
    _set_joint(scene, "cabinet", other, task.open_distance)
    _place(scene, task.item, _in_link(scene, "cabinet", other, drop))
    assert task.item_in(scene, other)
    assert not task.success(scene), "in another drawer than the named one"
    top = task.placement.to_world((0.0, 0.0))
    _place(scene, task.item, (*top, TABLE_TOP_HEIGHT + task.height + drawer.CUBE / 2 + 0.002))
    assert not task.success(scene), "left on top of the cabinet"


def test_drawer_cabinet_spreads_over_the_workspace_and_turns(scene):
    task = make_task("put_item_in_drawer")
    fronts, yaws = [], []
    for seed in range(8):
        task.reset(scene, seed % task.num_variations, seed)
        fronts.append(task.placement.to_world((-task.depth / 2, 0.0)))
        yaws.append(task.placement.yaw)
    fronts = np.array(fronts)
    lo, hi = np.array([WORKSPACE_X[0], WORKSPACE_Y[0]]), np.array([WORKSPACE_X[1], WORKSPACE_Y[1]])
    assert np.all((fronts >= lo - 1e-9) & (fronts <= hi + 1e-9))
    assert np.ptp(fronts[:, 0]) > 0.1 and np.ptp(fronts[:, 1]) > 0.15
    assert max(np.abs(yaws)) <= np.radians(22.5) and np.ptp(yaws) > np.radians(15)


def test_fridge_success_needs_the_bottle_upright_inside_released_and_the_door_open(scene):
    task = make_task("put_bottle_in_fridge")
    task.reset(scene, 1, seed=7)
    fx, fy = task.fridge_xy
    z = TABLE_TOP_HEIGHT + 0.001 + fridge.WALL + fridge.BOTTLE_H / 2
    inside = (fx, fy - 0.01, z)
    _set_joint(scene, "fridge", "door", -np.radians(80))
    _place(scene, task.bottle, inside, _tilted(20))
    assert task.success(scene)
    scene.attach(1, task.bottle)
    assert not task.success(scene), "still in the right hand"
    _free_hands(scene)
    _place(scene, task.bottle, inside, _tilted(40))
    assert not task.success(scene), "inside but tipped over"
    _place(scene, task.bottle, (fx - task.depth / 2 - 0.01, fy - 0.01, z))
    assert not task.success(scene), "just in front of the opening"
    _place(scene, task.bottle, inside)
    _set_joint(scene, "fridge", "door", -np.radians(40))
    assert task.bottle_inside(scene)
    assert not task.success(scene), "inside, but the door swung back to 40 degrees"


def test_fridge_layout_is_randomised_with_the_bottle_on_its_right(scene):
    task = make_task("put_bottle_in_fridge")
    fridges, yaws = [], []
    for seed in range(8):
        task.reset(scene, 0, seed)
        fy = task.fridge_xy[1]
        bp = scene.body_pose(task.bottle)
        assert bp.position[1] <= fy - task.width / 2 - fridge.BOTTLE_CLEARANCE + 1e-3
        fridges.append(task.fridge_xy)
        yaws.append(Rotation.from_quat(bp.orientation_xyzw).as_euler("xyz")[2])
    fridges = np.array(fridges)
    assert np.ptp(fridges[:, 0]) > 0.04 and np.ptp(fridges[:, 1]) > 0.08
    assert np.ptp(yaws) > np.pi / 2  # the bottle turns over the full circle


def test_rope_is_placed_over_the_workspace_at_any_heading(scene):
    task = make_task("straighten_rope")
    xy, yaws = [], []
    for seed in range(8):
        task.reset(scene, 0, seed)
        xy.append(task.placement.xy)
        yaws.append(task.placement.yaw)
    xy = np.array(xy)
    assert np.ptp(xy[:, 0]) > 0.1 and np.ptp(xy[:, 1]) > 0.15
    assert np.ptp(yaws) > np.pi  # more than half the full turn is seen in eight resets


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


def test_a_reset_request_is_judged_before_the_scene_is_touched():
    served = ["lift_ball", "push_box"]
    assert reset_problem("lift_ball", 0, served) is None
    assert "this bridge serves ['lift_ball', 'push_box']" in reset_problem("fly", 0, served)
    assert "unknown task 'pick_plate'" in reset_problem("pick_plate", 0, served)  # not served
    last = TASKS["lift_ball"].num_variations - 1
    assert reset_problem("lift_ball", last, served) is None
    assert f"variations 0..{last}, got {last + 1}" in reset_problem("lift_ball", last + 1, served)
