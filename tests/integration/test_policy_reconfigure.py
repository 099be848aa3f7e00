"""bi3d_policy_node at service and topic level: a change of ``checkpoint`` or ``device``
takes effect (policy_status says what loaded, the next keypose is the new policy's) or is
refused with its reason; a load that fails keeps the old policy and puts the parameters
back; an untrained task gets a warning naming the known ones, or with ``strict_tasks`` a
refusal; the parameter services answer while an inference runs."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from bi3d.policy.config import (
    DenoiserConfig,
    DiffusionConfig,
    LanguageConfig,
    PolicyConfig,
    VisionConfig,
)
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.synthetic import make_samples
from bi3d_msgs.msg import BimanualKeypose, Observation, PolicyStatus
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.launch import NodeProcess, wait_until

from .probe import ParameterClient, TopicProbe, answer
from .test_policy_node import CAMERAS, _assert_is_the_policys_answer

EPISODE = "reconfigure-test"
SYNTHETIC_TASK = "synthetic_boxes"  # the task make_samples' observations carry


def _save(path: Path, seed: int, tasks: list[str], **diffusion) -> Path:
    cfg = PolicyConfig(
        vision=VisionConfig(cameras=CAMERAS, image_size=64, backbone_channels=16,
                            context_tokens=64),
        language=LanguageConfig(backend="hash"),
        denoiser=DenoiserConfig(width=48, heads=2, layers=1, context_layers=1),
        diffusion=DiffusionConfig(**diffusion),
    )
    policy = Bi3DPolicy(cfg, seed=seed)
    policy.fit_stats(make_samples(4, seed=seed, image_size=64, cameras=CAMERAS))
    return policy.save(path, extra={"tasks": tasks})


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory) -> dict[str, Path]:
    """Two small untrained policies with other weights (a, b), one that knows other tasks
    (other_tasks), one whose inference takes seconds (slow: 6000 DDPM steps), and a
    corrupt file."""
    folder = tmp_path_factory.mktemp("ckpts")
    corrupt = folder / "corrupt.pt"
    corrupt.write_bytes(b"not a torch checkpoint")
    return {
        "a": _save(folder / "a.pt", 0, [SYNTHETIC_TASK]),
        "b": _save(folder / "b.pt", 1, [SYNTHETIC_TASK]),
        "other_tasks": _save(folder / "other.pt", 0, ["lift_ball", "push_box"]),
        "slow": _save(folder / "slow.pt", 0, [SYNTHETIC_TASK], sampler="ddpm",
                      train_timesteps=6000),
        "corrupt": corrupt,
    }


class Policy:
    """The node process, a probe on its topics and a client of its parameters."""

    def __init__(self, tmp_path: Path, checkpoint: Path) -> None:
        self.node = NodeProcess("policy", ["-p", f"checkpoint:={checkpoint}"],
                                tmp_path / "policy.log")
        self.probe = TopicProbe()
        self.probe.subscribe(BimanualKeypose, topics.KEYPOSE, qos.COMMAND)
        self.probe.subscribe(PolicyStatus, topics.POLICY_STATUS, qos.STATUS_RECORDER)
        self.pub = self.probe.publisher(Observation, topics.OBSERVATION, qos.OBSERVATION)
        self.params = self.probe.parameters("policy")
        self.probe.wait_for_subscribers(topics.OBSERVATION)
        self.wait_status(lambda s: s.state == PolicyStatus.STATE_READY, "READY")

    def statuses(self) -> list[PolicyStatus]:
        return self.probe.messages(topics.POLICY_STATUS)

    def keyposes(self) -> list[BimanualKeypose]:
        return self.probe.messages(topics.KEYPOSE)

    def wait_status(self, predicate, what: str, timeout: float = 90.0,
                    since: int = 0) -> PolicyStatus:
        """The latest status from the ``since``-th on that ``predicate`` accepts."""
        wait_until(lambda: any(map(predicate, self.statuses()[since:])), timeout, what)
        return [s for s in self.statuses()[since:] if predicate(s)][-1]

    def observe(self, step: int, task: str = SYNTHETIC_TASK, seed: int = 1) -> Observation:
        obs, _ = make_samples(1, seed=seed, image_size=64)[0]
        obs.episode_id, obs.step, obs.task = EPISODE, step, task
        msg = conv.observation_to_msg(obs)
        self.pub.publish(msg)
        return msg

    def answer_to(self, step: int, timeout: float = 90.0) -> PolicyStatus:
        return self.wait_status(lambda s: s.episode_id == EPISODE and s.step == step,
                                f"policy_status for step {step}", timeout)

    def close(self) -> int:
        self.probe.close()
        return self.node.stop()


@pytest.fixture
def policy_of(tmp_path):
    started: list[Policy] = []

    def start(checkpoint: Path) -> Policy:
        started.append(Policy(tmp_path, checkpoint))
        return started[-1]
    yield start
    for p in started:
        assert p.close() == 0, p.node.log()


def _refused(result, check: str) -> str:
    assert not result.successful, "expected a refusal"
    assert result.reason.startswith(f"{check}: "), result.reason
    return result.reason


def test_checkpoint_and_device_changes_take_effect_or_are_refused(policy_of, checkpoints,
                                                                   tmp_path):
    a, b = str(checkpoints["a"]), str(checkpoints["b"])
    policy = policy_of(checkpoints["a"])
    params = policy.params

    # Refused at once, with the reason; nothing changes.
    missing = str(tmp_path / "nope.pt")
    assert missing in _refused(params.set(checkpoint=missing), "MISSING_CHECKPOINT")
    _refused(params.set(checkpoint=""), "MISSING_CHECKPOINT")
    _refused(params.set(device="bogus"), "BAD_DEVICE")
    cuda_count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    _refused(params.set(device=f"cuda:{cuda_count}"), "DEVICE_UNAVAILABLE")
    assert not params.set(threads=2).successful  # read-only: rclpy's own refusal
    assert params.get("checkpoint", "device") == {"checkpoint": a, "device": "cpu"}

    # Accepted: loaded off the executor, reported, and the next answer is the new policy's.
    assert params.set(checkpoint=b).successful
    loaded = policy.wait_status(lambda s: s.checkpoint == b and s.error_msg.startswith(
        "loaded "), "a status saying b loaded")
    assert loaded.error_code == PolicyStatus.NONE and loaded.state == PolicyStatus.STATE_READY
    assert f"from {b} on cpu" in loaded.error_msg and SYNTHETIC_TASK in loaded.error_msg
    assert params.get("checkpoint") == {"checkpoint": b}
    first = policy.observe(step=0)
    status = policy.answer_to(0)
    assert (status.error_code, status.checkpoint) == (PolicyStatus.NONE, b), status.error_msg
    _assert_is_the_policys_answer(policy.probe.wait_for_messages(topics.KEYPOSE, 1)[0], first,
                                  checkpoints["b"])

    # A file that is there but does not load: accepted, then reported; b keeps serving and
    # the parameter is put back to it.
    corrupt = str(checkpoints["corrupt"])
    assert params.set(checkpoint=corrupt).successful
    failed = policy.wait_status(lambda s: s.error_code == PolicyStatus.INVALID_CHECKPOINT,
                                "the failed load's status")
    assert corrupt in failed.error_msg and f"still serving bi3d_diffuser_actor from {b}" \
        in failed.error_msg
    assert failed.state == PolicyStatus.STATE_READY and failed.checkpoint == b
    wait_until(lambda: params.get("checkpoint") == {"checkpoint": b}, 30,
               "checkpoint parameter put back to b")
    policy.observe(step=1, seed=2)
    status = policy.answer_to(1)
    assert (status.error_code, status.checkpoint) == (PolicyStatus.NONE, b), status.error_msg
    assert len(policy.probe.wait_for_messages(topics.KEYPOSE, 2)) == 2

    # A device change reloads the checkpoint there (cpu is all this machine has for sure).
    before = len(policy.statuses())
    assert params.set(device="cpu").successful
    policy.wait_status(lambda s: s.error_msg.startswith(f"loaded bi3d_diffuser_actor from {b} "
                                                        "on cpu"),
                       "a status saying b loaded on cpu again", since=before)
    assert policy.node.process.poll() is None


def test_a_node_started_without_a_loadable_checkpoint_recovers_on_a_parameter_change(
        tmp_path, checkpoints):
    node = NodeProcess("policy", ["-p", f"checkpoint:={checkpoints['corrupt']}"],
                       tmp_path / "policy.log")
    probe = TopicProbe()
    probe.subscribe(PolicyStatus, topics.POLICY_STATUS, qos.STATUS_RECORDER)
    try:
        params = probe.parameters("policy")
        wait_until(lambda: any(s.state == PolicyStatus.STATE_ERROR
                               for s in probe.messages(topics.POLICY_STATUS)), 60,
                   "the ERROR status of the bad checkpoint")
        assert params.set(checkpoint=str(checkpoints["a"])).successful
        wait_until(lambda: any(s.state == PolicyStatus.STATE_READY
                               and s.checkpoint == str(checkpoints["a"])
                               for s in probe.messages(topics.POLICY_STATUS)), 90,
                   "READY with checkpoint a")
    finally:
        probe.close()
        assert node.stop() == 0, node.log()


def test_an_untrained_task_gets_a_warning_or_with_strict_tasks_a_refusal(policy_of,
                                                                          checkpoints):
    policy = policy_of(checkpoints["other_tasks"])
    policy.observe(step=0)  # task synthetic_boxes: not one it was trained on
    warning = policy.answer_to(0)
    assert warning.error_code == PolicyStatus.NONE  # a warning: the step is not failed
    assert warning.error_msg.startswith(f"UNTRAINED_TASK: task '{SYNTHETIC_TASK}'")
    assert "(2: lift_ball, push_box)" in warning.error_msg
    assert len(policy.probe.wait_for_messages(topics.KEYPOSE, 1)) == 1  # still answered

    assert policy.params.set(strict_tasks=True).successful
    policy.observe(step=1)
    refusal = policy.answer_to(1)
    assert refusal.error_code == PolicyStatus.BAD_OBSERVATION
    assert refusal.error_msg.startswith("UNTRAINED_TASK: ")
    assert "lift_ball, push_box" in refusal.error_msg and "strict_tasks is true" \
        in refusal.error_msg

    policy.observe(step=2, task="lift_ball")  # a trained task is served as before
    ok = policy.answer_to(2)
    assert (ok.error_code, ok.error_msg) == (PolicyStatus.NONE, "ok")
    keyposes = policy.probe.wait_for_messages(topics.KEYPOSE, 2)
    assert [k.step for k in keyposes] == [0, 2]  # none for the refused step


def test_parameter_services_answer_while_an_inference_runs(policy_of, checkpoints, tmp_path):
    policy = policy_of(checkpoints["slow"])
    params: ParameterClient = policy.params
    missing = str(tmp_path / "nope.pt")
    policy.observe(step=0)
    # Until the node takes the observation, a change to a missing file is refused as missing;
    # while it infers, as busy. Every request is answered either way.
    reasons = []

    def busy() -> bool:
        reasons.append(params.set(checkpoint=missing).reason)
        return reasons[-1].startswith("BUSY_INFERRING: ")
    wait_until(busy, 60, "a BUSY_INFERRING refusal", interval=0.05)
    keyposes_at_busy = len(policy.keyposes())
    got = params.get("checkpoint", "strict_tasks")
    keyposes_at_get = len(policy.keyposes())
    set_strict = answer(params.set_async(strict_tasks=False), "set_parameters", 60).results[0]
    keyposes_at_set = len(policy.keyposes())
    assert set(reasons[:-1]) <= {f"MISSING_CHECKPOINT: no file at {missing}"}, reasons
    assert got == {"checkpoint": str(checkpoints["slow"]), "strict_tasks": False}
    assert set_strict.successful  # a parameter that changes no policy is set mid-inference
    # All three were answered before the inference's keypose came out.
    assert (keyposes_at_busy, keyposes_at_get, keyposes_at_set) == (0, 0, 0)
    status = policy.answer_to(0, timeout=300)
    assert status.error_code == PolicyStatus.NONE, status.error_msg
    assert len(policy.probe.wait_for_messages(topics.KEYPOSE, 1)) == 1
    # Once it has answered, the same request is judged on its merits again.
    _refused(params.set(checkpoint=missing), "MISSING_CHECKPOINT")
