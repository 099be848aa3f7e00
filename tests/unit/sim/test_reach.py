"""The reset's reach check: a placement is kept only when every expert keypose is a goal
the planner can take (IK within the joint limits and a collision-free pair of solutions)."""

from __future__ import annotations

from bi3d.eval.benchmark import Split
from bi3d.planning.ik import PandaIK
from bi3d.robot import JOINT_HOME
from bi3d.sim.placement_ranges import placement_rows
from bi3d.sim.tasks import make_task
from bi3d.sim.tasks.base import TABLE_Z, side_grasp, top_down, unreachable_keyposes
from bi3d.types import BimanualKeyposeData

LEFT = top_down((0.45, 0.2, TABLE_Z + 0.15))


def _kp(right) -> BimanualKeyposeData:
    return BimanualKeyposeData(poses=(LEFT, right), gripper_open=(True, True),
                               ignore_collision=(False, False), step=0, policy_name="test")


def test_a_keypose_over_the_workspace_is_reachable():
    assert unreachable_keyposes([_kp(top_down((0.45, -0.1, TABLE_Z + 0.1)))]) == []


def test_a_target_beyond_the_arm_is_out_of_reach():
    assert unreachable_keyposes([_kp(top_down((0.45, 0.9, TABLE_Z + 0.1)))]) == [(0, "right")]


def test_a_target_only_a_self_colliding_arm_reaches_is_rejected():
    # Beside the right arm's base, approached along +x: IK solves it within the joint
    # limits, but every solution folds the arm through itself (the fridge's near bottles).
    target = side_grasp((0.25, -0.35, TABLE_Z + 0.1), (1, 0, 0), (0, 1, 0))
    assert PandaIK("right").solve(target.position, target.orientation_xyzw, JOINT_HOME).ok
    assert unreachable_keyposes([_kp(target)]) == [(0, "collision")]


def test_push_box_keeps_only_placements_where_both_areas_are_reachable(scene):
    task = make_task("push_box")
    task.reset(scene, 0, seed=5)
    pushes = task.reach_keyposes(scene)
    assert len(pushes) == 2 * len(task.expert_keyposes(scene))
    assert unreachable_keyposes(pushes) == []
    assert task.draws >= 1


def test_placement_rows_measure_every_body_over_the_split():
    rows = placement_rows("push_box", Split.TRAIN, count=2)
    bodies = {r.split("|")[2].strip() for r in rows}
    assert bodies == {"box", "target", "distractor_area"}
    x_lo, x_hi = (float(v) for v in rows[0].split("|")[3].split(".."))
    assert 0.0 < x_lo <= x_hi < 1.0
    assert float(rows[0].split("|")[6]) >= 1.0
