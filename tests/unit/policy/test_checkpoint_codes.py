"""CheckpointError carries the PolicyStatus code a policy server reports: MISSING_CHECKPOINT
only when there is no file, INVALID_CHECKPOINT for every unusable file, whatever the text."""

from __future__ import annotations

import pytest
import torch

from bi3d.codes import PolicyErrorCode
from bi3d.policy.interface import CheckpointError, load_checkpoint, save_checkpoint
from bi3d.policy.loading import load_policy
from bi3d.policy.policy import Bi3DPolicy

from .conftest import tiny_config

MISSING, INVALID = PolicyErrorCode.MISSING_CHECKPOINT, PolicyErrorCode.INVALID_CHECKPOINT


def _code(load, path) -> PolicyErrorCode:
    with pytest.raises(CheckpointError) as info:
        load(path)
    assert str(path) in str(info.value)  # the text still says which file, for people
    return info.value.code


def test_no_file_is_missing(tmp_path):
    assert _code(load_checkpoint, tmp_path / "nope.pt") is MISSING
    assert _code(load_policy, tmp_path / "nope.pt") is MISSING


def test_unusable_files_are_invalid_even_where_the_text_would_mislead(tmp_path):
    # A directory named like the missing-file message: a code read from text would say MISSING.
    folder = tmp_path / "does not exist"
    folder.mkdir()
    corrupt = folder / "policy.pt"
    corrupt.write_bytes(b"not a torch checkpoint")
    assert _code(load_checkpoint, corrupt) is INVALID
    assert _code(load_policy, corrupt) is INVALID

    not_ours = tmp_path / "plain.pt"
    torch.save({"weights": torch.zeros(1)}, not_ours)
    assert _code(load_checkpoint, not_ours) is INVALID

    unknown = save_checkpoint(tmp_path / "unknown.pt", "some_other_policy", {}, {})
    assert _code(load_policy, unknown) is INVALID
    assert _code(lambda p: load_checkpoint(p, "bi3d_diffuser_actor"), unknown) is INVALID


def test_checkpoints_the_model_cannot_use_are_invalid(tmp_path):
    no_stats = Bi3DPolicy(tiny_config()).save(tmp_path / "nostats.pt")  # fit_stats never ran
    assert _code(Bi3DPolicy.load, no_stats) is INVALID
    other = tiny_config()
    other.denoiser.layers = 3
    assert _code(Bi3DPolicy(other).load_weights, no_stats) is INVALID


def test_the_code_is_required():
    with pytest.raises(TypeError):
        CheckpointError("no code given")  # type: ignore[call-arg]
