import numpy as np
import pytest

from bi3d import robot
from bi3d.sim.bodies import box_body
from bi3d.sim.config import CameraConfig, SceneConfig
from bi3d.sim.scene import BimanualScene


def test_config_errors_say_how_to_fix():
    with pytest.raises(ValueError, match="128 or 256"):
        CameraConfig(image_size=100)
    with pytest.raises(ValueError, match="valid names"):
        CameraConfig(names=("top",))
    with pytest.raises(ValueError, match="twice"):
        CameraConfig(names=("front", "front"))
    with pytest.raises(ValueError, match="tiny"):
        CameraConfig(renderer="vulkan")
    with pytest.raises(ValueError, match="grasp_mode"):
        SceneConfig(grasp_mode="glue")


def test_layout_home_and_tcp(scene):
    scene.build()
    q = scene.joint_positions()
    assert q.shape == (14,)
    np.testing.assert_allclose(q, np.tile(robot.JOINT_HOME, 2), atol=1e-6)
    left, right = scene.tcp_poses()
    assert left.position[1] > 0.3 and right.position[1] < -0.3  # left arm at +y
    assert left.orientation_xyzw.shape == (4,)
    js = scene.joint_state()
    assert js.names == robot.all_joint_names() and js.positions.shape == (18,)


def test_position_control_tracks_and_grippers(scene):
    scene.build()
    target = np.tile(robot.JOINT_HOME, 2)
    target[0] += 0.3
    target[10] -= 0.2
    scene.set_arm_targets(target)
    for _ in range(90):
        scene.step_frame()
    np.testing.assert_allclose(scene.joint_positions(), target, atol=5e-3)
    scene.set_gripper(0, False)
    for _ in range(30):
        scene.step_frame()
    f = scene.finger_positions()
    assert f[0] < 0.005 and f[2] > 0.035  # left closed, right still open
    assert scene.gripper_open == (False, True)


def test_no_self_collision_at_home(scene):
    import pybullet as pb

    scene.build()
    scene.step(5)
    for rid in scene.arm_ids:
        assert pb.getContactPoints(rid, rid, physicsClientId=scene.client) == ()


def _rollout(seed: int) -> np.ndarray:
    with BimanualScene() as s:
        rng = np.random.default_rng(seed)
        s.add_body(box_body("cube", (0.05,) * 3, (0.5, 0.0, 0.66), (1, 0, 0, 1)))
        q = np.tile(robot.JOINT_HOME, 2) + rng.uniform(-0.2, 0.2, 14)
        s.set_arm_targets(q)
        for _ in range(30):
            s.step_frame()
        return np.concatenate([s.joint_positions(), s.body_pose("cube").position])


def test_deterministic_given_seed():
    a, b = _rollout(3), _rollout(3)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _rollout(4))


# --- grasps: held only when both fingers squeeze the body and the gripper is closed -------
# The left hand stays at home (top-down, fingers along world y); bodies are put between or
# under its fingers, so each case is the contact it names, without any IK.
_CUBE = 0.03


def _left_fingers(scene: BimanualScene) -> tuple[np.ndarray, float]:
    """The left TCP position and the z of the left fingers' lowest point, now."""
    import pybullet as pb

    low = min(pb.getAABB(scene.arm_ids[0], li, physicsClientId=scene.client)[0][2]
              for li in robot.URDF_FINGER_JOINT_INDICES)
    return scene.tcp_pose(0).position, float(low)


def _cube_in_left_hand(scene: BimanualScene, weld: bool, size_y: float = _CUBE) -> np.ndarray:
    """A loose box centred between the open left fingers, on a fixed pedestal just below
    the fingertips (so the lift test really lifts it off something). Returns its centre."""
    from bi3d.sim.bodies import BodySpec, Link, Prim

    scene.build()
    tcp, low = _left_fingers(scene)
    top = low - 0.003  # the pedestal clears the fingertips
    scene.add_body(BodySpec("pedestal", [Link("base", [Prim("box", (0.05, 0.05, 0.02),
                                                            rgba=(0.4, 0.4, 0.4, 1))])],
                            (tcp[0], tcp[1], top - 0.01), fixed_base=True, graspable=False))
    centre = (tcp[0], tcp[1], top + _CUBE / 2)
    scene.add_body(box_body("cube", (_CUBE, size_y, _CUBE), centre, (1, 0, 0, 1), mass=0.1,
                            attach_on_grasp=weld))
    return np.array(centre)


def _frames(scene: BimanualScene, n: int) -> None:
    for _ in range(n):
        scene.step_frame()


def test_friction_grasp_with_both_fingers_holds_and_lifts_a_cube(scene):
    start = _cube_in_left_hand(scene, weld=False)
    scene.set_gripper(0, False)
    _frames(scene, 20)
    assert scene.touching(0, "cube") == (True, True) and scene.squeezing(0, "cube")
    assert scene.holding(0, "cube") and not scene.holding(1, "cube")
    q = np.tile(robot.JOINT_HOME, 2)
    q[3] += 0.3  # the left elbow raises the hand about 15 cm
    scene.set_arm_targets(q)
    _frames(scene, 120)
    cube = scene.body_pose("cube").position
    assert cube[2] - start[2] > 0.1, "the cube did not rise with the hand"
    assert np.linalg.norm(cube - scene.tcp_pose(0).position) < 0.01, "it slipped in the hand"
    assert scene.holding(0, "cube") and scene.attached(0) == [], "held by friction, no weld"


@pytest.mark.parametrize("under", ["one finger", "both fingers"])
def test_touch_without_squeeze_neither_holds_nor_welds(scene, under):
    """A weld-fallback block under the fingertips: one finger (or both) rests on its top
    while the gripper closes. Touching is not holding: no finger pair squeezes it."""
    scene.build()
    tcp, low = _left_fingers(scene)
    # Hand y is world -y here: the left arm's finger 1 is at smaller world y. The block
    # spans under finger 1 only (stopping 12 mm short of the closed gripper's centre, about
    # 12 mm from finger 2), or under both. Its top is 2 mm above the fingers' AABB
    # bottom, which has a few mm of collision margin: the finger rests 2 mm above it.
    y_hi = tcp[1] - 0.012 if under == "one finger" else tcp[1] + 0.12
    y_lo = tcp[1] - 0.12
    scene.add_body(box_body("block", (0.06, y_hi - y_lo, 0.02),
                            (tcp[0], (y_lo + y_hi) / 2, low + 0.002 - 0.01), (0, 0, 1, 1),
                            fixed_base=True, attach_on_grasp=True))
    scene.set_gripper(0, False)
    _frames(scene, 40)
    want = (True, False) if under == "one finger" else (True, True)
    assert scene.touching(0, "block") == want  # the old rule welded on any touch
    assert not scene.squeezing(0, "block")
    assert scene.attached(0) == [] and not scene.holding(0, "block")


def test_weld_fallback_attaches_when_both_fingers_squeeze_and_releases_on_open(scene):
    _cube_in_left_hand(scene, weld=True)
    scene.set_gripper(0, False)
    _frames(scene, 4)
    assert scene.squeezing(0, "cube") and scene.attached(0) == [], "weld before settling"
    assert scene.holding(0, "cube")  # held by friction meanwhile
    _frames(scene, 20)
    assert scene.attached(0) == ["cube"] and scene.holding(0, "cube")
    scene.set_gripper(0, True)
    assert scene.attached(0) == [] and not scene.holding(0, "cube")


def test_open_gripper_never_holds(scene):
    # A box as wide as the open fingers' gap, so both fingers touch it while open.
    import pybullet as pb

    rid = scene.arm_ids[0]
    scene.build()
    y = [pb.getAABB(rid, li, physicsClientId=scene.client) for li in
         robot.URDF_FINGER_JOINT_INDICES]
    gap = y[1][0][1] - y[0][1][1]  # inner faces of the pads along world y
    _cube_in_left_hand(scene, weld=True, size_y=gap - 0.004)
    _frames(scene, 40)
    assert scene.squeezing(0, "cube"), "both fingers on either side of it"
    assert not scene.holding(0, "cube") and scene.attached(0) == []
    scene.attach(0, "cube")  # an explicit weld closes the hand: still never open and held
    assert scene.gripper_open[0] is False and scene.holding(0, "cube")
    scene.set_gripper(0, True)
    assert not scene.holding(0, "cube") and scene.attached(0) == []
