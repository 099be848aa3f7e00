"""The whole stack on sim time (every node ``use_sim_time:=true``): two episodes run to their
step limit, and in their bags every stamp is a /clock tick, in causal order (observation ->
keypose -> trajectory -> next observation), on one clock that never restarts; the policy's
keypose markers and the planner's path markers are recorded with them."""

from __future__ import annotations

import itertools

import pytest

from bi3d.codes import EpisodeState
from bi3d.data.topics import CLOCK, ROBOT_DESCRIPTION, TF_STATIC, recorded
from bi3d_ros import topics

from .bag_frames import clock_ns, read_all, stamps_ns
from .stack import TASK, Stack

pytestmark = pytest.mark.slow  # four node processes, a trained policy, two episodes

SIM_TIME = ("-p", "use_sim_time:=true")


@pytest.fixture(scope="module")
def episodes(hold_still_checkpoint, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("simtime")
    stack = Stack(tmp, hold_still_checkpoint, step_limit=2, node_args=SIM_TIME)
    try:
        stack.client.wait_for_stack(timeout=90, require_recorder=True)
        results = [stack.client.run_episode(TASK, 0, seed, timeout=300)
                   for seed in (100_000, 100_001)]
    finally:
        codes = stack.stop()
    for r in results:
        # Reaching the limit means the sim accepted every trajectory: their stamps (the
        # planner's sim-time clock at the keypose's arrival) were not before the observation.
        assert r.state == EpisodeState.STEP_LIMIT and r.steps == 2, (r, stack.logs())
    assert codes == {"policy": 0, "planner": 0, "sim_bridge": 0, "recorder": 0}, stack.logs()
    bags = sorted(stack.bags.iterdir(), key=lambda p: p.stat().st_mtime)
    assert len(bags) == 2, bags
    return [read_all(b) for b in bags]


def _stamped(messages, topic: str) -> list[int]:
    return [stamps_ns(m)[0] for m in messages if m.topic == recorded(topic)]


def test_stamps_are_clock_ticks_in_causal_order(episodes):
    ticks = [clock_ns(messages) for messages in episodes]
    flat = list(itertools.chain(*ticks))
    assert all(b >= a for a, b in itertools.pairwise(flat)), "/clock went back"
    published = set(flat)
    # A node that reports its status before the sim bridge's first /clock tick stamps it 0
    # (ROS sim time before any /clock); the status is latched, so the first bag may hold
    # it. Whether that happens depends on which process comes up first.
    before_first_tick = {recorded(topics.POLICY_STATUS), recorded(topics.PLAN_STATUS)}
    for messages in episodes:
        for m in messages:
            if m.topic in (TF_STATIC, recorded(ROBOT_DESCRIPTION), CLOCK):
                continue
            for stamp in stamps_ns(m):
                if stamp == 0 and m.topic in before_first_tick:
                    continue
                assert stamp in published, (m.topic, stamp)
        obs = _stamped(messages, topics.OBSERVATION)
        keyposes = _stamped(messages, topics.KEYPOSE)
        trajectories = _stamped(messages, topics.JOINT_TRAJECTORY)
        assert len(obs) == len(keyposes) == len(trajectories) == 2
        # Sim time stands still while the policy and planner think, and moves with motion.
        for step in range(2):
            assert obs[step] <= keyposes[step] <= trajectories[step]
        assert trajectories[0] < obs[1]
    # The second episode goes on from the first: one clock, not a restart at 0.
    first, second = (_stamped(m, topics.OBSERVATION) for m in episodes)
    assert second[0] > first[-1] > 0


def test_markers_are_recorded_and_draw_the_keyposes_and_plans(episodes):
    import numpy as np

    from bi3d import robot
    from bi3d.planning.kinematics import tcp_paths
    from bi3d.view.markers import keypose_namespace, plan_namespace

    for messages in episodes:
        keyposes = [m.message for m in messages if m.topic == recorded(topics.KEYPOSE)]
        kp_markers = [m.message for m in messages if m.topic == recorded(topics.KEYPOSE_MARKERS)]
        trajectories = [m.message for m in messages
                        if m.topic == recorded(topics.JOINT_TRAJECTORY)]
        plan_markers = [m.message for m in messages if m.topic == recorded(topics.PLAN_MARKERS)]
        assert len(kp_markers) == len(keyposes) == 2
        assert len(plan_markers) == len(trajectories) == 2
        for kp, array in zip(keyposes, kp_markers, strict=True):
            arrows = {m.ns: m for m in array.markers if m.id == 0}
            assert set(arrows) == {keypose_namespace(a) for a in robot.ARMS}
            assert arrows[keypose_namespace("left")].pose == kp.left_pose
            assert arrows[keypose_namespace("right")].pose == kp.right_pose
            assert all(m.header.stamp == kp.header.stamp for m in array.markers)
        for traj, array in zip(trajectories, plan_markers, strict=True):
            paths = tcp_paths(list(traj.joint_names),
                              np.array([p.positions for p in traj.points]))
            lines = {m.ns: m for m in array.markers}
            for arm in robot.ARMS:
                got = np.array([[p.x, p.y, p.z] for p in lines[plan_namespace(arm)].points])
                np.testing.assert_allclose(got, paths[arm], atol=1e-9)
