import json

import numpy as np
import pytest

from bi3d.eval.offline import markdown_scores, score_keypose, summarize_scores, voxel_edges
from bi3d.sim.workspace import ACTION_VOLUME
from bi3d.types import BimanualKeyposeData, Pose

Z90 = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
ID = np.array([0.0, 0.0, 0.0, 1.0])


def _kp(left, right, q_left=ID, opened=(True, True)):
    return BimanualKeyposeData((Pose(left, q_left), Pose(right, ID)), opened, (False, False))


def test_errors_per_arm_and_threshold_success():
    target = _kp([0.5, 0.2, 1.0], [0.5, -0.2, 1.0])
    pred = _kp([0.53, 0.2, 1.04], [0.5, -0.2, 1.0], q_left=Z90, opened=(True, False))
    s = score_keypose("lift_tray", pred, target)
    np.testing.assert_allclose(s.position_error, [0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(s.rotation_error_deg, [90.0, 0.0], atol=1e-6)
    assert s.gripper_correct.tolist() == [True, False]
    far = score_keypose("push_box", _kp([0.7, 0.2, 1.0], [0.5, -0.2, 1.0]), target)
    summary = summarize_scores([s, far], threshold=0.051)
    assert summary["overall"]["within_threshold"] == pytest.approx(0.75)
    assert summary["overall"]["both_arms_within_threshold"] == pytest.approx(0.5)
    assert summary["tasks"]["push_box"]["gripper_accuracy"] == 1.0
    assert "| **overall** | 2 | 75% | 50% |" in markdown_scores(summary, "t")


def test_single_arm_scores_only_that_arm():
    target = _kp([0.5, 0.2, 1.0], [0.5, -0.2, 1.0])
    pred = _kp([0.5, 0.2, 1.0], [9.0, 9.0, 9.0])
    assert score_keypose("t", pred, target, arms=(0,)).position_error.tolist() == [0.0]


def test_empty_scores_are_an_error():
    with pytest.raises(ValueError, match="no keyposes"):
        summarize_scores([])


def test_voxel_threshold_counts_in_voxels_of_the_volume():
    target = _kp([0.5, 0.2, 1.0], [0.5, -0.2, 1.0])
    pred = _kp([0.55, 0.2, 1.0], [0.5, -0.2, 1.055])  # 5.0 cm and 5.5 cm off
    cube = voxel_edges(ACTION_VOLUME, 100)  # the 1 m cube: 1 cm voxels
    np.testing.assert_allclose(cube, [0.01, 0.01, 0.01])
    s = score_keypose("t", pred, target, voxel_size=cube)
    np.testing.assert_allclose(s.voxel_error, [5.0, 5.5], atol=1e-9)
    summary = summarize_scores([s], threshold=0.05, voxel_threshold=5.2)
    assert summary["overall"]["within_voxels"] == pytest.approx(0.5)
    assert summary["overall"]["both_arms_within_voxels"] == 0.0
    assert summary["voxel_threshold"] == 5.2
    text = markdown_scores(summary, "t")
    overall_row = next(line for line in text.splitlines() if "**overall**" in line)
    assert "within 5.2 voxels" in text and overall_row.endswith("| 100% | 50% | 0% |")
    # A volume twice as tall has voxels twice as tall: 5.5 cm in z are 2.75 voxels.
    tall = voxel_edges((0.0, 0.0, 0.0, 1.0, 1.0, 2.0), 100)
    assert score_keypose("t", pred, target, voxel_size=tall).voxel_error[1] == pytest.approx(2.75)
    with pytest.raises(ValueError, match="voxel_size"):
        summarize_scores([score_keypose("t", pred, target)], voxel_threshold=5.2)
    with pytest.raises(ValueError, match="min < max"):
        voxel_edges((0.0, 0.0, 0.0, 1.0, -1.0, 1.0))


def test_offline_eval_runs_a_peract2_checkpoint_with_both_metrics(tmp_path):
    from view.conftest import CAMERAS, IMAGE_SIZE, write_synthetic_bag  # tests/unit/view

    from bi3d.data.bags import BagWriter
    from bi3d.data.demos import read_episode_samples
    from bi3d.eval.offline_cli import main
    from bi3d.policy.config import LanguageConfig
    from bi3d.policy.peract import PerActPolicy
    from bi3d.policy.peract_config import InputConfig, PerActConfig, PerceiverConfig, VoxelConfig
    from bi3d.policy.synthetic import make_samples

    bag = write_synthetic_bag(tmp_path / "demos" / "syn-3")
    with BagWriter(tmp_path / "demos" / "other", {"task": "lift_ball", "seed": "1"}):
        pass  # another task's bag in the same folder: --tasks leaves it out
    cfg = PerActConfig(vision=InputConfig(cameras=CAMERAS, image_size=IMAGE_SIZE),
                       language=LanguageConfig(backend="hash"),
                       voxel=VoxelConfig(grid_size=10, patch_size=5),
                       perceiver=PerceiverConfig(voxel_channels=8, num_latents=8, latent_dim=16,
                                                 layers=1, final_dim=8))
    policy = PerActPolicy(cfg)
    policy.fit_stats(make_samples(2, image_size=IMAGE_SIZE, cameras=CAMERAS))
    ckpt = policy.save(tmp_path / "peract2.pt", {"tasks": ["synthetic_boxes"]})
    # The policy's errors by hand (it is deterministic); a threshold between the second
    # and the third of its four arm errors must count exactly half of them right.
    errors = sorted(np.linalg.norm(policy.predict(obs).poses[a].position - kp.poses[a].position)
                    for obs, kp in read_episode_samples(bag.path) for a in range(2))
    delta = 100 * (errors[1] + errors[2]) / 2  # in voxels of 1 cm
    out = tmp_path / "eval"
    main(["--checkpoint", str(ckpt), "--bags", str(tmp_path / "demos"), "--out", str(out),
          "--pictures", "1", "--voxel-threshold", f"{delta:.6f}", "--tasks", "synthetic_boxes"])
    summary = json.loads((out / "offline.json").read_text())["summary"]
    assert summary["overall"]["keyposes"] == 2
    assert summary["voxel_size_m"] == pytest.approx([0.01, 0.01, 0.01])
    assert summary["overall"]["within_voxels"] == 0.5
    assert summary["overall"]["both_arms_within_voxels"] <= 0.5
    assert "on 1 bags" in (out / "offline.md").read_text()
    assert "both arms within" in (out / "offline.md").read_text().split("voxels |")[1]
    assert len(list(out.glob("prediction_synthetic_boxes_*.png"))) == 1  # with its Q-volume


def test_scores_that_know_their_step_are_also_summarised_per_step():
    target = _kp([0.5, 0.2, 1.0], [0.5, -0.2, 1.0])
    # Step 0 misses by 30 cm (the wrong object), step 1 is on the target.
    first = score_keypose("lift_ball", _kp([0.5, 0.5, 1.0], [0.5, 0.1, 1.0]), target, step=0)
    second = score_keypose("lift_ball", target, target, step=1)
    summary = summarize_scores([first, second])
    steps = summary["steps"]["lift_ball"]
    assert steps["0"]["within_threshold"] == 0.0 and steps["1"]["within_threshold"] == 1.0
    assert steps["0"]["position_error_median_m"] == pytest.approx(0.3)
    text = markdown_scores(summary, "t")
    # The step's median over both arms hides which hand missed; the per-arm columns say it.
    assert steps["0"]["position_error_median_m_by_arm"] == pytest.approx(
        {"left": 0.3, "right": 0.3})
    assert "| lift_ball | 0 | 1 | 0% | 0% | 30.0 | 30.0 | 30.0 |" in text
    assert "| lift_ball | 1 | 1 | 100% | 100% | 0.0 | 0.0 | 0.0 |" in text
    # Only the left hand misses: its column has the error, the right's is on target.
    left_miss = score_keypose("t", _kp([0.5, 0.6, 1.0], [0.5, -0.2, 1.0]), target, step=0)
    by_arm = summarize_scores([left_miss])["steps"]["t"]["0"]["position_error_median_m_by_arm"]
    assert by_arm == pytest.approx({"left": 0.4, "right": 0.0})
    # A left-only policy has no right-arm figure, and the table says so with a dash.
    left_only = score_keypose("t", _kp([0.5, 0.6, 1.0], [0.5, -0.2, 1.0]), target,
                              arms=(0,), step=0)
    one_arm = summarize_scores([left_only])
    assert one_arm["steps"]["t"]["0"]["position_error_median_m_by_arm"]["right"] is None
    assert "| t | 0 | 1 | 0% | 0% | 40.0 | 40.0 | - |" in markdown_scores(one_arm, "t")
    # Scores without a step (older callers) add no per-step table.
    assert "steps" not in summarize_scores([score_keypose("t", target, target)])


def test_offline_eval_refuses_tasks_without_bags_before_loading_a_checkpoint(tmp_path, capsys):
    """A task named in --tasks with no bag is a clear error, said before a checkpoint is
    loaded (this one does not exist)."""
    from view.conftest import write_synthetic_bag  # tests/unit/view

    from bi3d.eval.offline_cli import main

    write_synthetic_bag(tmp_path / "demos" / "syn-3")
    code = main(["--checkpoint", str(tmp_path / "none.pt"), "--bags", str(tmp_path / "demos"),
                 "--tasks", "lift_ball", "--out", str(tmp_path / "eval")])
    assert code == 2
    assert "no bags of tasks ['lift_ball']" in capsys.readouterr().err
    assert not (tmp_path / "eval").exists()
