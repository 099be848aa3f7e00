import json
import subprocess
import sys

import torch

from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.train import main, train

from .conftest import tiny_config


def test_train_checkpoints_curve_and_resume(tiny_samples, tmp_path):
    cfg = tiny_config()
    cfg.training.checkpoint_every = cfg.training.log_every = 4
    policy = Bi3DPolicy(cfg)
    hist = train(policy, tiny_samples, tmp_path, iterations=4, progress=False)
    assert hist["iteration"] == [4] and (tmp_path / "loss_curve.png").stat().st_size > 0
    ckpt = torch.load(tmp_path / "checkpoint_last.pt", weights_only=True)
    assert ckpt["extra"]["iteration"] == 4 and "optimizer" in ckpt["extra"]
    resumed = Bi3DPolicy(cfg)
    hist = train(
        resumed,
        tiny_samples,
        tmp_path,
        iterations=8,
        progress=False,
        resume=tmp_path / "checkpoint_last.pt",
    )
    assert hist["iteration"] == [4, 8]
    assert torch.load(tmp_path / "checkpoint_last.pt", weights_only=True)["extra"]["iteration"] == 8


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
