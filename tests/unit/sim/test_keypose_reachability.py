"""Every expert keypose is reachable by the planner's IK, and the expert uses that same IK.

The expert once had its own IK (PyBullet's, 3 mm tolerance) and emitted keyposes the planner
rejected (straighten_rope seed 2: 1.3 mm outside the right arm's joint limits). Demos must
only hold keyposes the planner can reach, so the check here is the planner's own.
"""

from __future__ import annotations

import numpy as np
import pytest

from bi3d import robot
from bi3d.planning import PlannerConfig
from bi3d.planning.ik import ORIENTATION_TOLERANCE, POSITION_TOLERANCE, PandaIK
from bi3d.sim.motion import CartesianIKMotion, MotionError
from bi3d.sim.tasks import TASKS, make_task
from bi3d.types import BimanualKeyposeData, Pose

SEEDS = range(4)
# The keypose the old expert IK accepted and the planner did not (right arm, 1.3 mm off).
ROPE_SEED2_RIGHT = Pose(np.array([0.676, -0.006, 0.747]), np.array([0.844, 0.536, 0.0, 0.0]))
HOME14 = np.concatenate([robot.JOINT_HOME, robot.JOINT_HOME])


@pytest.fixture(scope="module")
def planner_ik() -> dict[str, PandaIK]:
    return {arm: PandaIK(arm) for arm in robot.ARMS}


def unreachable(
    ik: dict[str, PandaIK], keyposes: list[BimanualKeyposeData]
) -> list[tuple[int, str, str]]:
    """(keypose index, arm, IK message) of every pose the planner's IK cannot reach.

    Solved as BimanualPlanner._goal does (PlannerConfig defaults: restarts, per-arm seed),
    from home, the joints every episode starts from.
    """
    cfg = PlannerConfig()
    out = []
    for k, kp in enumerate(keyposes):
        for i, arm in enumerate(robot.ARMS):
            pose = kp.poses[i]
            r = ik[arm].solve(pose.position, pose.orientation_xyzw, robot.JOINT_HOME,
                              restarts=cfg.ik_restarts, seed=cfg.seed * 2 + i)
            if not r.ok:
                out.append((k, arm, r.message))
    return out


@pytest.mark.parametrize("name", sorted(TASKS))
def test_every_expert_keypose_is_reachable_by_the_planner_ik(scene, planner_ik, name):
    task = make_task(name)
    cases = [(seed % task.num_variations, seed) for seed in SEEDS]
    if name == "straighten_rope":
        cases.append((0, 2))  # the closed-loop benchmark's episode that found the mismatch
    for variation, seed in cases:
        task.reset(scene, variation, seed)
        bad = unreachable(planner_ik, task.keyposes(scene))
        assert not bad, f"{name} v{variation} seed {seed}: {bad}"


def test_the_check_rejects_the_old_straighten_rope_seed2_keypose(planner_ik):
    """The check above can fail: the keypose the old 3 mm IK accepted is rejected."""
    kp = BimanualKeyposeData(poses=(planner_ik["left"].fk(robot.JOINT_HOME), ROPE_SEED2_RIGHT),
                             gripper_open=(True, True), ignore_collision=(False, False))
    bad = unreachable(planner_ik, [kp])
    assert [(k, arm) for k, arm, _ in bad] == [(0, "right")]
    assert "right arm" in bad[0][2] and "mm" in bad[0][2]


def test_expert_motion_refuses_a_keypose_the_planner_rejects(planner_ik):
    motion = CartesianIKMotion(ik=planner_ik)
    kp = BimanualKeyposeData(poses=(planner_ik["left"].fk(robot.JOINT_HOME), ROPE_SEED2_RIGHT),
                             gripper_open=(True, True), ignore_collision=(False, False))
    with pytest.raises(MotionError, match="right arm"):
        motion.plan(HOME14, kp, 1 / 60)


def test_expert_motion_ends_on_the_keypose_to_the_planner_tolerance(planner_ik):
    """Guide waypoints may be off the line; the segment's last frame is the keypose."""
    motion = CartesianIKMotion(ik=planner_ik)
    down = np.array([1.0, 0.0, 0.0, 0.0])
    kp = BimanualKeyposeData(
        poses=(Pose(np.array([0.5, 0.25, 0.8]), down), Pose(np.array([0.45, -0.2, 0.9]), down)),
        gripper_open=(False, True), ignore_collision=(False, False),
    )
    seg = motion.plan(HOME14, kp, 1 / 60)
    assert seg.positions.shape == seg.velocities.shape and seg.positions.shape[1] == 14
    assert seg.gripper_open == (False, True)
    assert np.all(seg.velocities[-1] == 0.0)
    for i, arm in enumerate(robot.ARMS):
        q_end = seg.positions[-1, 7 * i : 7 * i + 7]
        pos_err, rot_err = planner_ik[arm].residual(
            q_end, kp.poses[i].position, kp.poses[i].orientation_xyzw)
        assert pos_err < POSITION_TOLERANCE and rot_err < ORIENTATION_TOLERANCE
        # Continuous: no frame-to-frame jump beyond the generator's branch-jump limit.
        steps = np.abs(np.diff(seg.positions[:, 7 * i : 7 * i + 7], axis=0))
        assert steps.max() <= motion.max_joint_step
