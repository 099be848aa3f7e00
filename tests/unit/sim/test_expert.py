import numpy as np
import pytest

from bi3d import robot
from bi3d.sim.execution import (
    TrajectoryError,
    TrajectoryErrorCode,
    demo_to_trajectory,
    execute_trajectory,
)
from bi3d.sim.expert import STOP_VELOCITY
from bi3d.sim.tasks import make_task
from bi3d.types import JointTrajectoryData

# Fast representatives: both-arm lift, both-arm push, hand-over, articulation (buttons side
# by side, pressed at once; and one behind the other, pressed in turn), and a laptop turned
# by 120 degrees (the hands take the sides facing their arms).
CASES = [("lift_tray", 0, 0), ("push_box", 1, 2), ("handover_item_easy", 2, 1),
         ("push_buttons", 0, 3), ("push_buttons", 24, 24), ("pick_laptop", 4, 9)]


@pytest.mark.parametrize(("name", "variation", "seed"), CASES)
def test_expert_solves_and_keyposes_match(expert, name, variation, seed):
    demo = expert.run(name, variation, seed)
    assert demo.success, demo.error
    t = demo.num_frames
    assert demo.joint_positions.shape == (t, 14) and demo.finger_positions.shape == (t, 4)
    assert demo.gripper_open.shape == (t, 2) and demo.tcp_poses.shape == (t, 2, 7)
    assert len(demo.keypose_frames) == len(demo.keyposes)
    frames = demo.keypose_frames
    assert frames == sorted(frames) and len(set(frames)) == len(frames) and frames[-1] < t
    # Each keypose frame is where both arms have stopped, or the first frame of a new
    # gripper command (the arrival rule execute_segment records).
    for f in frames:
        stopped = np.max(np.abs(demo.joint_velocities[f])) < STOP_VELOCITY
        gripper_changed = f > 0 and bool(np.any(demo.gripper_open[f] != demo.gripper_open[f - 1]))
        assert stopped or gripper_changed, f
    # The arms really reach every keypose (TCP within 1 cm at its frame).
    for k, f in zip(demo.keyposes, demo.keypose_frames, strict=True):
        for a in range(2):
            assert np.linalg.norm(demo.tcp_poses[f, a, :3] - k.poses[a].position) < 0.01


@pytest.mark.parametrize(("name", "variation", "seed"), [("pick_plate", 1, 11),
                                                       ("pick_laptop", 2, 7)])
def test_side_grasp_lift_stays_off_the_joint_limits(expert, name, variation, seed):
    """pick_plate v1 seed 11: the right side grasp once drove joints 2 and 7 to their limits,
    where the planner-accurate IK found the grasp only on another branch (a 5 rad wrist
    swing that knocked the plate off its stand). pick_laptop v2 seed 7: turned 156 deg."""
    demo = expert.run(name, variation, seed)
    assert demo.success, demo.error
    q = demo.joint_positions[demo.keypose_frames]
    margin = np.minimum(q - np.tile(robot.JOINT_LOWER, 2), np.tile(robot.JOINT_UPPER, 2) - q)
    assert margin.min() > 0.05


def test_expert_is_reproducible(expert):
    a = expert.run("lift_ball", 1, 5)
    b = expert.run("lift_ball", 1, 5)
    assert np.array_equal(a.joint_positions, b.joint_positions)
    assert a.instruction == b.instruction


def test_replaying_demo_as_trajectory_succeeds(expert):
    demo = expert.run("lift_tray", 2, 4)
    scene = expert.scene
    task = make_task("lift_tray")
    task.reset(scene, 2, 4)
    traj = demo_to_trajectory(demo.joint_positions, demo.gripper_open, scene.config.frame_dt)
    execute_trajectory(scene, traj)
    assert task.success(scene)


def _traj(**over) -> JointTrajectoryData:
    q = np.tile(robot.JOINT_HOME, (3, 2))
    kw = dict(joint_names=robot.arm_joint_names(), times=np.array([0.0, 0.5, 1.0]), positions=q)
    kw.update(over)
    return JointTrajectoryData(**kw)


@pytest.mark.parametrize(("traj", "code"), [
    (_traj(joint_names=["a"] * 14), TrajectoryErrorCode.BAD_JOINT_NAMES),
    (_traj(positions=np.zeros((3, 13))), TrajectoryErrorCode.BAD_SHAPE),
    (_traj(positions=np.full((3, 14), np.nan)), TrajectoryErrorCode.NOT_FINITE),
    (_traj(positions=np.full((3, 14), 3.5)), TrajectoryErrorCode.BEYOND_LIMITS),
    (_traj(times=np.array([0.0, 0.5, 0.5])), TrajectoryErrorCode.BAD_TIMES),
])
def test_bad_trajectories_rejected_scene_untouched(scene, traj, code):
    scene.build()
    before = scene.joint_positions()
    with pytest.raises(TrajectoryError) as err:
        execute_trajectory(scene, traj)
    assert err.value.code == code
    assert np.array_equal(scene.joint_positions(), before)
