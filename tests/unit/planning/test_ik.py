"""IK accuracy (sub-mm, sub-degree, within limits) checked by PyBullet's FK; clear failures."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pybullet_data
import pytest

from bi3d import robot
from bi3d.geometry import matrix_to_quaternion, quaternion_angle
from bi3d.planning.ik import IKFailure, IKSolution, PandaIK
from bi3d.planning.kinematics import PANDA_URDF, PandaKinematics


@pytest.fixture(scope="module")
def bullet_arms():
    """PyBullet's own FK as the reference: one Panda per arm at its base pose."""
    cid = pb.connect(pb.DIRECT)
    pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    ids = {
        arm: pb.loadURDF(
            PANDA_URDF, robot.ARM_BASE_POSITIONS[arm], useFixedBase=True, physicsClientId=cid
        )
        for arm in robot.ARMS
    }
    yield cid, ids
    pb.disconnect(cid)


def bullet_tcp(cid: int, body: int, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    for j in range(7):
        pb.resetJointState(body, j, q[j], physicsClientId=cid)
    s = pb.getLinkState(
        body, robot.URDF_TCP_LINK, computeForwardKinematics=True, physicsClientId=cid
    )
    return np.array(s[4]), np.array(s[5])


@pytest.mark.parametrize("arm", robot.ARMS)
def test_numpy_fk_matches_pybullet(bullet_arms, arm):
    cid, ids = bullet_arms
    kin = PandaKinematics(arm)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(robot.JOINT_LOWER, robot.JOINT_UPPER)
        pos, quat = bullet_tcp(cid, ids[arm], q)
        t = kin.tcp_transform(q)
        assert np.linalg.norm(t[:3, 3] - pos) < 1e-6
        assert quaternion_angle(matrix_to_quaternion(t[:3, :3]), quat) < 1e-6


@pytest.mark.parametrize("arm", robot.ARMS)
def test_ik_reachable_targets_sub_mm_sub_degree(bullet_arms, arm):
    """Targets = FK of random joint configurations, so each is reachable within limits."""
    cid, ids = bullet_arms
    ik = PandaIK(arm)
    rng = np.random.default_rng(2)
    for k in range(25):
        q_true = rng.uniform(robot.JOINT_LOWER, robot.JOINT_UPPER)
        t = ik.kin.tcp_transform(q_true)
        target_pos, target_quat = t[:3, 3], matrix_to_quaternion(t[:3, :3])
        res = ik.solve(target_pos, target_quat, robot.JOINT_HOME, restarts=20, seed=k)
        assert isinstance(res, IKSolution), res
        assert np.all(res.q >= robot.JOINT_LOWER) and np.all(res.q <= robot.JOINT_UPPER)
        pos, quat = bullet_tcp(cid, ids[arm], res.q)  # independent check by PyBullet
        assert np.linalg.norm(pos - target_pos) < 1e-3
        assert np.degrees(quaternion_angle(quat, target_quat)) < 1.0


def test_ik_from_current_joints_stays_near_them():
    ik = PandaIK("left")
    q_now = robot.JOINT_HOME + np.array([0.1, 0.1, -0.1, 0.1, 0.1, -0.1, 0.1])
    t = ik.kin.tcp_transform(q_now)
    res = ik.solve(t[:3, 3], matrix_to_quaternion(t[:3, :3]), robot.JOINT_HOME, seed=0)
    assert res.ok and res.attempts == 1  # converged from the seed, no restart
    # The redundant joint may differ, but the answer is no farther from the seed than q_now.
    assert np.linalg.norm(res.q - robot.JOINT_HOME) <= np.linalg.norm(q_now - robot.JOINT_HOME)


def test_ik_unreachable_far_target_fails_with_arm_and_residual():
    res = PandaIK("right").solve(
        np.array([2.0, -0.45, 1.0]), np.array([0, 0, 0, 1.0]), robot.JOINT_HOME
    )
    assert isinstance(res, IKFailure) and not res.ok
    assert res.arm == "right" and res.position_error > 0.5
    assert "right arm" in res.message and "reach" in res.message


def test_ik_unreachable_orientation_fails_after_restarts():
    """Within the reach sphere but beyond it for this orientation: every restart fails."""
    ik = PandaIK("left")
    res = ik.solve(
        np.array([0.9, 0.45, 0.7]),
        np.array([0.0, 1.0, 0.0, 0.0]),
        robot.JOINT_HOME,
        restarts=3,
        seed=0,
    )
    assert isinstance(res, IKFailure)
    assert res.attempts == 4 and res.position_error > 1e-3
    assert "left arm" in res.message and "mm" in res.message


@pytest.mark.parametrize("arm", robot.ARMS)
def test_fk_pose_matches_pybullet(bullet_arms, arm):
    cid, ids = bullet_arms
    q = robot.JOINT_HOME + 0.2
    pose = PandaIK(arm).fk(q)
    pos, quat = bullet_tcp(cid, ids[arm], q)
    assert np.linalg.norm(pose.position - pos) < 1e-6
    assert quaternion_angle(pose.orientation_xyzw, quat) < 1e-6


def test_track_follows_a_line_continuously_and_reports_residuals():
    """Best effort from the previous answer: small joint steps, residuals by FK."""
    ik = PandaIK("left")
    start = ik.fk(robot.JOINT_HOME)
    q = robot.JOINT_HOME
    for k in range(1, 21):
        target = start.position + np.array([0.0, 0.0, -0.005 * k])  # 10 cm down in 5 mm steps
        q_next, pos_err, rot_err = ik.track(target, start.orientation_xyzw, q)
        assert pos_err < 1e-3 and rot_err < 1e-2
        assert (pos_err, rot_err) == pytest.approx(
            ik.residual(q_next, target, start.orientation_xyzw), abs=1e-12)
        assert np.max(np.abs(q_next - q)) < 0.1
        q = q_next


def test_track_out_of_reach_returns_best_effort_not_failure():
    ik = PandaIK("right")
    target = np.array([1.6, -0.45, 1.0])  # beyond reach: no restarts, just the residual
    q, pos_err, _ = ik.track(target, np.array([0, 0, 0, 1.0]), robot.JOINT_HOME)
    assert np.all(q >= robot.JOINT_LOWER) and np.all(q <= robot.JOINT_UPPER)
    assert pos_err > 0.3
    assert pos_err == pytest.approx(ik.residual(q, target, np.array([0, 0, 0, 1.0]))[0])
