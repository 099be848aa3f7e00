"""bi3d.policy.serving: what a policy server does with a checkpoint/device change and with
an observation of a task its checkpoint never saw (the node is glue around these)."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
import torch

from bi3d.codes import ParameterCheck, PolicyErrorCode
from bi3d.policy.interface import CheckpointError, Policy
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.serving import (
    LoadedPolicy,
    LoadFailure,
    ParameterRefusal,
    PolicySlot,
    PolicySource,
    Reload,
    check_task,
    checkpoint_refusal,
    device_refusal,
    try_load,
)

from .conftest import tiny_config


class FakePolicy(Policy):
    name = "fake"

    def __init__(self, checkpoint: str, device: str) -> None:
        self.checkpoint, self.device = checkpoint, device
        self.trained_tasks = ("lift_ball", "push_box")

    def reset(self) -> None:
        pass

    def predict(self, observation):
        raise NotImplementedError

    def compute_loss(self, batch):
        raise NotImplementedError


class FakeLoader:
    """Loads FakePolicy; files named bad* fail as a corrupt file would; ``gate`` (if
    set) holds every load until released, so a test can act while a load runs."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, str]] = []
        self.gate: threading.Event | None = None
        self.started = threading.Event()

    def __call__(self, checkpoint: str, device: str) -> Policy:
        self.calls.append((checkpoint, device))
        self.started.set()
        if self.gate is not None:
            assert self.gate.wait(30)
        if Path(checkpoint).name.startswith("bad"):
            raise CheckpointError(f"checkpoint {checkpoint} cannot be loaded safely: junk",
                                  code=PolicyErrorCode.INVALID_CHECKPOINT)
        return FakePolicy(checkpoint, device)


@pytest.fixture
def files(tmp_path):
    """Existing files (the loader decides whether they load): a.pt, b.pt, bad.pt."""
    paths = {}
    for name in ("a", "b", "bad"):
        paths[name] = tmp_path / f"{name}.pt"
        paths[name].write_bytes(b"x")
    return {k: str(v) for k, v in paths.items()}


def _slot_serving(files) -> tuple[PolicySlot, FakeLoader]:
    loader = FakeLoader()
    slot = PolicySlot(loader)
    loaded = slot.load(PolicySource(files["a"], "cpu"))
    assert isinstance(loaded, LoadedPolicy)
    return slot, loader


def _check(outcome) -> ParameterCheck:
    assert isinstance(outcome, ParameterRefusal), outcome
    assert outcome.reason.startswith(f"{outcome.check.name}: ")
    return outcome.check


# --- checks before loading -------------------------------------------------------------


def test_an_empty_path_or_no_file_is_refused_before_loading(tmp_path, files):
    assert _check(checkpoint_refusal("")) is ParameterCheck.MISSING_CHECKPOINT
    missing = checkpoint_refusal(str(tmp_path / "nope.pt"))
    assert _check(missing) is ParameterCheck.MISSING_CHECKPOINT
    assert str(tmp_path / "nope.pt") in missing.reason
    assert _check(checkpoint_refusal(str(tmp_path))) is ParameterCheck.MISSING_CHECKPOINT  # a dir
    assert checkpoint_refusal(files["a"]) is None


def test_devices_torch_cannot_parse_or_this_process_cannot_use_are_refused():
    assert device_refusal("cpu") is None
    assert _check(device_refusal("bogus")) is ParameterCheck.BAD_DEVICE
    assert _check(device_refusal("")) is ParameterCheck.BAD_DEVICE
    assert _check(device_refusal("meta")) is ParameterCheck.DEVICE_UNAVAILABLE
    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    beyond = device_refusal(f"cuda:{count}")
    assert _check(beyond) is ParameterCheck.DEVICE_UNAVAILABLE
    if count == 0:
        assert _check(device_refusal("cuda")) is ParameterCheck.DEVICE_UNAVAILABLE
    else:
        assert device_refusal("cuda") is None and device_refusal("cuda:0") is None


# --- one change at a time, never during an inference ------------------------------------


def test_a_change_is_refused_while_an_inference_runs_and_accepted_after(files):
    slot, loader = _slot_serving(files)
    current = PolicySource(files["a"], "cpu")
    with slot.serving("ep", 3) as loaded:
        assert loaded is not None and loaded.source == current
        busy = slot.request(current, PolicySource(files["b"], "cpu"))
        assert _check(busy) is ParameterCheck.BUSY_INFERRING
        assert "'ep' step 3" in busy.reason
    assert isinstance(slot.request(current, PolicySource(files["b"], "cpu")), Reload)
    assert loader.calls == [(files["a"], "cpu")]  # nothing loaded by the request itself


def test_bad_values_are_refused_and_claim_nothing(tmp_path, files):
    slot, _ = _slot_serving(files)
    current = PolicySource(files["a"], "cpu")
    assert _check(slot.request(current, PolicySource(str(tmp_path / "x.pt"), "cpu"))) \
        is ParameterCheck.MISSING_CHECKPOINT
    assert _check(slot.request(current, PolicySource(files["a"], "nonsense"))) \
        is ParameterCheck.BAD_DEVICE
    assert slot.loading is None
    assert isinstance(slot.request(current, PolicySource(files["b"], "cpu")), Reload)


def test_one_load_at_a_time_and_asking_again_for_the_same_is_no_second_load(files):
    slot, _ = _slot_serving(files)
    current = PolicySource(files["a"], "cpu")
    wanted = PolicySource(files["b"], "cpu")
    reload = slot.request(current, wanted)
    assert isinstance(reload, Reload) and reload.previous == current
    assert slot.loading == wanted
    # The second parameter of a file setting both: the same target, accepted, nothing more.
    assert slot.request(PolicySource(files["b"], "cpu"), wanted) is None
    assert _check(slot.request(current, PolicySource(files["a"], "cpu"))) \
        is ParameterCheck.BUSY_LOADING
    assert slot.take_unstarted() is reload
    assert slot.take_unstarted() is None  # one thread per reload


def test_a_load_swaps_the_policy_only_once_it_has_loaded_and_never_mid_inference(files):
    slot, loader = _slot_serving(files)
    old = slot.current
    reload = slot.request(old.source, PolicySource(files["b"], "cpu"))
    loader.gate = threading.Event()
    thread = threading.Thread(target=lambda: results.append(slot.run(reload)))
    results = []
    thread.start()
    assert loader.started.wait(30)
    with slot.serving("ep", 0) as during:  # the old one answers while the new one loads
        assert during is old
        loader.gate.set()
        thread.join(30)
        assert during.policy.checkpoint == files["a"]  # this answer stays the old policy's
    result = results[0]
    assert result.code is PolicyErrorCode.NONE and result.loaded.source.checkpoint == files["b"]
    assert result.text.startswith("loaded fake from ") and "lift_ball, push_box" in result.text
    with slot.serving("ep", 1) as after:
        assert after is result.loaded
    assert slot.loading is None
    assert isinstance(slot.request(after.source, PolicySource(files["a"], "cpu")), Reload)


def test_a_failed_load_keeps_the_old_policy_and_lets_only_the_way_back_through(files):
    slot, _ = _slot_serving(files)
    old = slot.current
    reload = slot.request(old.source, PolicySource(files["bad"], "cpu"))
    result = slot.run(reload)
    assert result.loaded is None and result.serving is old and slot.current is old
    assert result.code is PolicyErrorCode.INVALID_CHECKPOINT
    assert files["bad"] in result.text and f"still serving fake from {old.source}" in result.text
    # The node now sets the parameters back: that change passes, any other waits.
    now = PolicySource(files["bad"], "cpu")
    assert _check(slot.request(now, PolicySource(files["b"], "cpu"))) \
        is ParameterCheck.BUSY_LOADING
    assert slot.request(now, reload.previous) is None
    slot.release(reload)
    assert slot.loading is None
    assert isinstance(slot.request(old.source, PolicySource(files["b"], "cpu")), Reload)


def test_a_failed_load_with_nothing_loaded_says_so(files):
    slot = PolicySlot(FakeLoader())
    reload = slot.request(PolicySource("", "cpu"), PolicySource(files["bad"], "cpu"))
    result = slot.run(reload)
    assert result.serving is None and "no policy is loaded" in result.text


def test_configure_reuses_a_policy_a_change_loaded_before(files):
    slot, loader = _slot_serving(files)
    assert slot.load(PolicySource(files["a"], "cpu")) is slot.current
    assert loader.calls == [(files["a"], "cpu")]
    failed = slot.load(PolicySource(files["bad"], "cpu"))
    assert isinstance(failed, LoadFailure) and slot.current.source.checkpoint == files["a"]
    slot.clear()
    assert slot.current is None


def test_one_inference_at_a_time():
    slot = PolicySlot(FakeLoader())
    with slot.serving("ep", 0), pytest.raises(RuntimeError), slot.serving("ep", 1):
        pass


def test_the_real_loader_reads_the_trained_tasks_and_reports_a_bad_file(tmp_path, tiny_samples):
    policy = Bi3DPolicy(tiny_config())
    policy.fit_stats(tiny_samples)
    with_tasks = policy.save(tmp_path / "tasks.pt", extra={"tasks": ["lift_ball", "pick_plate"]})
    without = policy.save(tmp_path / "none.pt")
    from bi3d.policy.loading import load_policy

    loaded = try_load(load_policy, PolicySource(str(with_tasks), "cpu"))
    assert isinstance(loaded, LoadedPolicy) and loaded.tasks == ("lift_ball", "pick_plate")
    assert try_load(load_policy, PolicySource(str(without), "cpu")).tasks is None
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"junk")
    failed = try_load(load_policy, PolicySource(str(corrupt), "cpu"))
    assert isinstance(failed, LoadFailure) and failed.code is PolicyErrorCode.INVALID_CHECKPOINT
    # A device that passes the parse but fails inside the loader is a failure, not a crash.
    odd = try_load(load_policy, PolicySource(str(with_tasks), "meta"))
    assert isinstance(odd, LoadFailure) and "meta" in odd.text


# --- tasks ------------------------------------------------------------------------------


TRAINED = ("lift_ball", "push_box")


def test_a_trained_task_passes_and_an_untrained_one_is_a_warning_naming_the_known_ones():
    assert check_task("lift_ball", TRAINED, strict=False) is None
    assert check_task("lift_ball", TRAINED, strict=True) is None
    warning = check_task("pick_laptop", TRAINED, strict=False, checkpoint="ck.pt")
    assert warning.code is PolicyErrorCode.NONE and not warning.refused
    assert warning.message.startswith("UNTRAINED_TASK: task 'pick_laptop'")
    assert "ck.pt was trained on (2: lift_ball, push_box)" in warning.message
    assert "answered anyway" in warning.message


def test_strict_refuses_an_untrained_task_as_a_bad_observation():
    refusal = check_task("pick_laptop", TRAINED, strict=True)
    assert refusal.refused and refusal.code is PolicyErrorCode.BAD_OBSERVATION
    assert "lift_ball, push_box" in refusal.message and "strict_tasks is true" in refusal.message


def test_no_task_named_is_untrained():
    assert "names no task" in check_task("", TRAINED, strict=False).message
    assert check_task("", TRAINED, strict=True).refused


def test_a_checkpoint_without_recorded_tasks_is_silent_unless_strict():
    assert check_task("lift_ball", None, strict=False) is None
    refusal = check_task("lift_ball", None, strict=True, checkpoint="old.pt")
    assert refusal.refused and "old.pt records no training tasks" in refusal.message
