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
