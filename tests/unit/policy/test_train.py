import json
import subprocess
import sys
from typing import Any

import pytest
import torch

from bi3d.policy.config import PolicyConfig
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.train import main, train

from .conftest import tiny_config


def _assert_same_state(a: Any, b: Any, path: str) -> None:
    """Nested dicts / lists of tensors and plain values, equal bit for bit."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype, path
        assert torch.equal(a, b), f"{path} differs"
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {set(a) ^ set(b)}"
        for k in a:
            _assert_same_state(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same_state(x, y, f"{path}[{i}]")
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def _differing_weights(a: Bi3DPolicy, b: Bi3DPolicy) -> list[str]:
    sa, sb = a.model.state_dict(), b.model.state_dict()
    return [k for k in sa if not torch.equal(sa[k], sb[k])]


def test_train_checkpoints_curve_and_resume(tiny_samples, tmp_path):
    cfg = tiny_config()
    cfg.training.checkpoint_every = cfg.training.log_every = 4
    # The reference: 8 iterations without a break.
    straight = Bi3DPolicy(cfg)
    straight_hist = train(straight, tiny_samples, tmp_path / "straight", iterations=8,
                          progress=False)
    straight_ckpt = torch.load(tmp_path / "straight" / "checkpoint_last.pt", weights_only=True)

    run = tmp_path / "run"
    policy = Bi3DPolicy(cfg)
    hist = train(policy, tiny_samples, run, iterations=4, progress=False)
    assert hist["iteration"] == [4] and (run / "loss_curve.png").stat().st_size > 0
    ckpt = torch.load(run / "checkpoint_last.pt", weights_only=True)
    assert ckpt["extra"]["iteration"] == 4 and "optimizer" in ckpt["extra"]
    assert _differing_weights(policy, straight), "4 and 8 iterations gave the same weights"
    # A reset optimizer on resume must show in the weights (Adam's moments steer every
    # step), so the equality below would catch one; resume from a copy without its state.
    reset = {**ckpt, "extra": {**ckpt["extra"], "optimizer": {
        "state": {}, "param_groups": ckpt["extra"]["optimizer"]["param_groups"]}}}
    torch.save(reset, tmp_path / "reset_optimizer.pt")

    resumed = Bi3DPolicy(cfg)
    hist = train(resumed, tiny_samples, run, iterations=8, progress=False,
                 resume=run / "checkpoint_last.pt")
    assert hist["iteration"] == [4, 8]
    # Weights, optimizer state, random streams and the loss curve continue exactly as in
    # the uninterrupted run: nothing was reset or re-drawn on resume.
    assert not _differing_weights(resumed, straight), _differing_weights(resumed, straight)
    assert hist == straight_hist
    last = torch.load(run / "checkpoint_last.pt", weights_only=True)
    assert last["extra"]["iteration"] == 8
    # The budget adds up over the resume; the dataset size converts iterations to epochs.
    assert last["extra"]["train_seconds"] > ckpt["extra"]["train_seconds"] > 0
    assert last["extra"]["samples"] == len(tiny_samples)
    for key in ("optimizer", "rng_batches", "rng_torch"):
        _assert_same_state(last["extra"][key], straight_ckpt["extra"][key], key)

    without_moments = Bi3DPolicy(cfg)
    train(without_moments, tiny_samples, tmp_path / "reset", iterations=8, progress=False,
          resume=tmp_path / "reset_optimizer.pt")
    assert _differing_weights(without_moments, straight), \
        "resuming with a reset optimizer gave the uninterrupted run's weights"


def test_init_from_starts_a_second_stage_from_the_first(tiny_samples, tmp_path):
    cfg = tiny_config()
    first = Bi3DPolicy(cfg)
    train(first, tiny_samples, tmp_path / "first", iterations=4, progress=False)
    base = torch.load(tmp_path / "first" / "checkpoint_last.pt", weights_only=True)

    # Stage two trains on a subset, whose own stats would differ: the base's are kept.
    subset = tiny_samples[:2]
    refit = Bi3DPolicy(cfg)
    refit.fit_stats(refit.make_dataset(subset))
    assert not torch.equal(refit.model.pos_bounds, first.model.pos_bounds)
    second = Bi3DPolicy(cfg)
    hist = train(second, subset, tmp_path / "second", iterations=5, progress=False,
                 init_from=tmp_path / "first" / "checkpoint_last.pt")
    assert torch.equal(second.model.pos_bounds, first.model.pos_bounds)
    assert hist["iteration"] == [5]  # its own iterations, from 0
    fresh = Bi3DPolicy(cfg)
    train(fresh, subset, None, iterations=5, progress=False)
    assert _differing_weights(second, fresh), "init_from gave a fresh run's weights"
    ckpt = torch.load(tmp_path / "second" / "checkpoint_last.pt", weights_only=True)
    assert ckpt["extra"]["iteration"] == 5
    lineage = ckpt["extra"]["init_from"]
    assert lineage["checkpoint"] == "checkpoint_last.pt" and lineage["iteration"] == 4
    assert lineage["train_seconds"] == base["extra"]["train_seconds"] > 0

    # A resumed second stage keeps its lineage and does not reload the base.
    resumed = Bi3DPolicy(cfg)
    train(resumed, subset, tmp_path / "second", iterations=6, progress=False,
          resume=tmp_path / "second" / "checkpoint_last.pt", init_from=tmp_path / "gone.pt")
    last = torch.load(tmp_path / "second" / "checkpoint_last.pt", weights_only=True)
    assert last["extra"]["iteration"] == 6 and last["extra"]["init_from"] == lineage

    from bi3d.policy.export import export

    exported = torch.load(export(tmp_path / "second" / "checkpoint_last.pt",
                                 tmp_path / "shipped.pt"), weights_only=True)
    assert exported["extra"]["init_from"] == lineage


def test_init_from_may_switch_on_the_proprioception_history(tiny_samples, tmp_path):
    """A second stage can add the history to a base trained without it: every base weight
    is kept, only the history's own embedding starts fresh, and the lineage names it."""
    from bi3d.policy.interface import CheckpointError

    first = Bi3DPolicy(tiny_config())
    train(first, tiny_samples, tmp_path / "first", iterations=2, progress=False)
    base_path = tmp_path / "first" / "checkpoint_last.pt"
    cfg = tiny_config()
    cfg.denoiser.proprio_history = 2
    grown = Bi3DPolicy(cfg)
    _, fresh = grown.grow_from(base_path)
    assert fresh == ["history_embed.weight"]
    base_state, grown_state = first.model.state_dict(), grown.model.state_dict()
    assert all(torch.equal(base_state[k], grown_state[k]) for k in base_state)
    with pytest.raises(CheckpointError, match="proprio_history"):
        Bi3DPolicy(cfg).load_weights(base_path)  # a plain load still wants the same config

    second = Bi3DPolicy(cfg)
    train(second, tiny_samples, tmp_path / "second", iterations=2, progress=False,
          init_from=base_path)
    lineage = torch.load(tmp_path / "second" / "checkpoint_last.pt",
                         weights_only=True)["extra"]["init_from"]
    assert lineage["fresh_parameters"] == ["history_embed.weight"]

    # Only switching on is allowed: a base with a history of 2 does not grow to 3, and
    # a difference outside the growable inputs is refused as before.
    longer = tiny_config()
    longer.denoiser.proprio_history = 3
    with pytest.raises(CheckpointError, match=r"proprio_history.*may be switched on"):
        Bi3DPolicy(longer).grow_from(tmp_path / "second" / "checkpoint_last.pt")
    wider = tiny_config()
    wider.denoiser.proprio_history, wider.denoiser.width = 2, 72
    with pytest.raises(CheckpointError, match="width"):
        Bi3DPolicy(wider).grow_from(base_path)


def test_init_from_may_change_the_anchor_radius_but_not_the_anchors(tiny_samples, tmp_path):
    """The anchor radius adds no weights: a second stage (and a plain load) may read the
    anchor out within another radius; switching the anchors themselves off is refused."""
    from bi3d.policy.interface import CheckpointError

    def anchored(radius: float) -> PolicyConfig:
        cfg = tiny_config()
        cfg.training.heatmap_loss_weight = 1.0
        cfg.denoiser.heatmap_anchors = True
        cfg.denoiser.heatmap_anchor_radius = radius
        return cfg

    first = Bi3DPolicy(anchored(0.0))
    train(first, tiny_samples, tmp_path / "first", iterations=1, progress=False)
    base_path = tmp_path / "first" / "checkpoint_last.pt"
    second = Bi3DPolicy(anchored(0.05))
    train(second, tiny_samples, tmp_path / "second", iterations=1, progress=False,
          init_from=base_path)
    assert second.cfg.denoiser.heatmap_anchor_radius == 0.05
    Bi3DPolicy(anchored(0.1)).load_weights(base_path)
    unanchored = anchored(0.0)
    unanchored.denoiser.heatmap_anchors = False
    with pytest.raises(CheckpointError, match="heatmap_anchors"):
        Bi3DPolicy(unanchored).load_weights(base_path)


def test_cli_init_from_refuses_another_architecture(tiny_samples, tmp_path):
    cfg = tiny_config()
    train(Bi3DPolicy(cfg), tiny_samples, tmp_path / "first", iterations=1, progress=False)
    wider = tiny_config()
    wider.denoiser.width = 72
    (tmp_path / "cfg.json").write_text(json.dumps(wider.to_dict()))
    with pytest.raises(SystemExit, match=r"--init-from: .*another config.*width"):
        main(["--synthetic", "2", "--config", str(tmp_path / "cfg.json"), "--out",
              str(tmp_path / "run"), "--iterations", "1",
              "--init-from", str(tmp_path / "first" / "checkpoint_last.pt")])
    with pytest.raises(SystemExit, match=r"--init-from: .*does not exist"):
        main(["--synthetic", "2", "--config", str(tmp_path / "cfg.json"), "--out",
              str(tmp_path / "run"), "--iterations", "1",
              "--init-from", str(tmp_path / "missing.pt")])


def test_cli_trains_from_a_config_file(tiny_samples, tmp_path):
    cfg = tiny_config()
    (tmp_path / "cfg.json").write_text(json.dumps(cfg.to_dict()))
    main(
        [
            "--synthetic",
            "2",
            "--config",
            str(tmp_path / "cfg.json"),
            "--out",
            str(tmp_path / "run"),
            "--iterations",
            "2",
            "--objective",
            "flow",
        ]
    )
    policy = Bi3DPolicy.load(tmp_path / "run" / "checkpoint_last.pt")
    assert policy.cfg.diffusion.objective == "flow"
    assert policy.predict(tiny_samples[0][0]).policy_name == policy.name


def test_cli_help():
    out = subprocess.run(
        [sys.executable, "-m", "bi3d.policy.train", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "--bags" in out.stdout and "torchrun" in out.stdout


def test_se3_augmentation_trains_over_widened_bounds(tiny_samples, tmp_path):
    plain = Bi3DPolicy(tiny_config())
    train(plain, tiny_samples, None, iterations=2, progress=False)
    cfg = tiny_config()
    cfg.training.se3_translation, cfg.training.se3_yaw_deg = (0.125, 0.125, 0.125), 45.0
    augmented = Bi3DPolicy(cfg)
    hist = train(augmented, tiny_samples, None, iterations=2, progress=False)
    assert all(torch.isfinite(torch.tensor(hist["loss"])))
    lo, hi = plain.model.pos_bounds[:, 0], plain.model.pos_bounds[:, 1]
    lo2, hi2 = augmented.model.pos_bounds[:, 0], augmented.model.pos_bounds[:, 1]
    assert bool((lo2 <= lo - 0.125 + 1e-6).all() and (hi2 >= hi + 0.125 - 1e-6).all())
    args = ["--synthetic", "2", "--out", str(tmp_path / "cli"), "--iterations", "1",
            "--se3-translation", "0.1", "0.1", "0.05", "--se3-yaw", "30"]
    main(args)
    loaded = Bi3DPolicy.load(tmp_path / "cli" / "checkpoint_last.pt")
    assert loaded.cfg.training.se3_translation == (0.1, 0.1, 0.05)
    assert loaded.cfg.training.se3_yaw_deg == 30.0


def test_task_balanced_sampling_draws_each_task_alike():
    from collections import Counter

    from bi3d.policy.train import draw_indices

    class _Tasks:  # a stand-in for KeyposeDataset: only its per-sample task list is read
        tasks = ["lift_ball"] * 90 + ["push_box"] * 10

        def __len__(self) -> int:
            return len(self.tasks)

    ds = _Tasks()
    gen = torch.Generator().manual_seed(0)
    balanced = Counter(ds.tasks[i] for i in draw_indices(ds, 4000, "task_balanced", gen))
    uniform = Counter(ds.tasks[i] for i in draw_indices(ds, 4000, "uniform", gen))
    assert abs(balanced["push_box"] / 4000 - 0.5) < 0.05
    assert abs(uniform["push_box"] / 4000 - 0.1) < 0.03
    picked = set(draw_indices(ds, 4000, "task_balanced", gen))
    assert picked == set(range(100))  # every sample of every task can be drawn


def test_keep_every_leaves_weights_only_checkpoints_for_curves(tiny_samples, tmp_path):
    cfg = tiny_config()
    cfg.training.checkpoint_every, cfg.training.keep_every = 2, 2
    train(Bi3DPolicy(cfg), tiny_samples, tmp_path, iterations=4, progress=False)
    kept = sorted(p.name for p in tmp_path.glob("checkpoint_0*.pt"))
    assert kept == ["checkpoint_000002.pt", "checkpoint_000004.pt"]
    early = torch.load(tmp_path / "checkpoint_000002.pt", weights_only=True)
    assert early["extra"]["iteration"] == 2 and "optimizer" not in early["extra"]
    assert Bi3DPolicy.load(tmp_path / "checkpoint_000002.pt").cfg.training.keep_every == 2


def test_cli_scene_bounds_and_context_tokens_reach_the_config():
    from bi3d.policy.train_args import config_from_args, parse_args

    args = parse_args(["--synthetic", "1", "--out", "x", "--scene-bounds", "0.1", "-0.45", "0.6",
                   "0.85", "0.45", "1.3", "--context-tokens", "128"])
    cfg = config_from_args(args)
    assert cfg.vision.scene_bounds == (0.1, -0.45, 0.6, 0.85, 0.45, 1.3)
    assert cfg.vision.context_tokens == 128
    bad = parse_args(["--synthetic", "1", "--out", "x", "--scene-bounds", "1", "0", "0", "0", "1",
                  "1"])
    with pytest.raises(ValueError, match="scene_bounds"):
        config_from_args(bad)


def test_cli_cameras_and_sampler_steps_reach_the_config():
    from bi3d.policy.train_args import config_from_args, parse_args

    args = parse_args(["--synthetic", "1", "--out", "x", "--cameras", "front", "left_wrist",
                   "--objective", "flow", "--sampler-steps", "5"])
    cfg = config_from_args(args)
    assert cfg.vision.cameras == ("front", "left_wrist")
    assert (cfg.diffusion.sampler, cfg.diffusion.sampler_steps) == ("flow", 5)
    peract = parse_args(["--synthetic", "1", "--out", "x", "--policy", "peract2",
                     "--cameras", "front", "--sampler-steps", "5"])
    with pytest.raises(SystemExit, match="--sampler-steps apply to --policy bi3d only"):
        config_from_args(peract)


def test_cli_voxel_bounds_reach_a_voxel_policy_only():
    from bi3d.policy.train_args import config_from_args, parse_args

    box = ["-0.025", "-0.7", "0.6", "0.975", "0.3", "1.6"]
    args = parse_args(["--synthetic", "1", "--out", "x", "--policy", "peract",
                   "--voxel-bounds", *box])
    assert config_from_args(args).voxel.bounds == tuple(float(v) for v in box)
    bi3d = parse_args(["--synthetic", "1", "--out", "x", "--voxel-bounds", *box])
    with pytest.raises(SystemExit, match="--voxel-bounds apply to --policy peract"):
        config_from_args(bi3d)


def test_flags_out_of_range_exit_with_the_reason(tmp_path):
    from bi3d.policy.train import main

    base = ["--synthetic", "2", "--out", str(tmp_path / "run"), "--language", "hash"]
    with pytest.raises(SystemExit, match="proprio_history must be in"):
        main([*base, "--proprio-history", "11"])
    with pytest.raises(SystemExit, match="--demos-per-task must be >= 1"):
        main([*base, "--demos-per-task", "0"])


def test_counterfactual_instructions_reach_the_config_and_need_samples(tiny_samples):
    from bi3d.policy.dataset import KeyposeDataset
    from bi3d.policy.train import with_counterfactuals
    from bi3d.policy.train_args import config_from_args, parse_args

    for policy in ("bi3d", "peract2"):
        args = parse_args(["--synthetic", "1", "--out", "x", "--policy", policy,
                       "--counterfactual-instructions"])
        assert config_from_args(args).training.counterfactual_instructions
    assert not config_from_args(parse_args(["--synthetic", "1", "--out", "x"])
                                 ).training.counterfactual_instructions
    # --counterfactual-tasks names the tasks and turns the option on; the default is the
    # shipped checkpoint's pair, which a config saved before the field existed also gets.
    training = config_from_args(parse_args(
        ["--synthetic", "1", "--out", "x", "--counterfactual-tasks", "put_item_in_drawer"]
    )).training
    assert training.counterfactual_instructions
    assert training.counterfactual_tasks == ("put_item_in_drawer",)
    old = tiny_config().to_dict()
    del old["training"]["counterfactual_tasks"]
    assert PolicyConfig.from_dict(old).training.counterfactual_tasks == (
        "lift_ball", "handover_item")
    # Synthetic samples belong to no task with a distractor: nothing is added.
    assert with_counterfactuals(iter(tiny_samples), ("lift_ball",)) == list(tiny_samples)
    with pytest.raises(ValueError, match=r"needs the .* samples"):
        with_counterfactuals(KeyposeDataset(tiny_samples, tiny_config()), ("lift_ball",))
    with pytest.raises(ValueError, match=r"no counterfactual instructions for \['lift_tray'\]"):
        with_counterfactuals(iter(tiny_samples), ("lift_tray",))


def test_training_with_counterfactuals_adds_the_other_balls_samples(tmp_path):
    """Real lift_ball first observations (PyBullet, the tiny config's cameras): training with
    counterfactual_instructions learns from each and from it under the other ball's
    instruction; a later keypose adds nothing."""
    import dataclasses

    from bi3d.policy.interface import load_checkpoint
    from bi3d.sim.config import CameraConfig, SceneConfig
    from bi3d.sim.env import BimanualSim

    from .conftest import TINY_CAMERAS

    sim = BimanualSim(SceneConfig(cameras=CameraConfig(image_size=64, names=TINY_CAMERAS)))
    samples = []
    try:
        for seed in (1, 2):
            sim.reset("lift_ball", 0, seed)
            keyposes = sim.expert_keyposes()
            samples += [(sim.observation(f"e{seed}", 0), keyposes[0]),
                        (sim.observation(f"e{seed}", 1), keyposes[1])]  # not a first one
    finally:
        sim.scene.close()
    cfg = tiny_config()
    cfg = dataclasses.replace(cfg, training=dataclasses.replace(
        cfg.training, counterfactual_instructions=True, iterations=1, batch_size=2))
    train(Bi3DPolicy(cfg), samples, tmp_path, progress=False)
    assert load_checkpoint(tmp_path / "checkpoint_last.pt")["extra"]["samples"] == 4 + 2
