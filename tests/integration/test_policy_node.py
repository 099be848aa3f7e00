"""bi3d_policy_node at topic level: an Observation in, a valid BimanualKeypose out; bad
observations and missing checkpoints are reported on policy_status and the node lives on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from bi3d.policy.config import (
    DenoiserConfig,
    DiffusionConfig,
    LanguageConfig,
    PolicyConfig,
    VisionConfig,
)
from bi3d.policy.loading import load_policy
from bi3d.policy.peract import PerActPolicy
from bi3d.policy.peract_config import InputConfig, PerActConfig, PerceiverConfig, VoxelConfig
from bi3d.policy.policy import Bi3DPolicy
from bi3d.policy.synthetic import make_samples
from bi3d_msgs.msg import BimanualKeypose, Observation, PolicyStatus
from bi3d_ros import conversions as conv
from bi3d_ros import qos, topics
from bi3d_ros.launch import NodeProcess, wait_until

from .probe import TopicProbe

CAMERAS = ("front", "left_shoulder", "right_shoulder")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A small untrained Bi3D policy with stats fitted on synthetic samples."""
    cfg = PolicyConfig(
        vision=VisionConfig(cameras=CAMERAS, image_size=64, backbone_channels=16,
                            context_tokens=64),
        language=LanguageConfig(backend="hash"),
        denoiser=DenoiserConfig(width=48, heads=2, layers=1, context_layers=1),
        diffusion=DiffusionConfig(),
    )
    policy = Bi3DPolicy(cfg)
    policy.fit_stats(make_samples(4, seed=0, image_size=64, cameras=CAMERAS))
    return policy.save(tmp_path_factory.mktemp("ckpt") / "tiny.pt")


def _probe() -> TopicProbe:
    probe = TopicProbe()
    probe.subscribe(BimanualKeypose, topics.KEYPOSE, qos.COMMAND)
    probe.subscribe(PolicyStatus, topics.POLICY_STATUS, qos.STATUS)
    probe.publisher(Observation, topics.OBSERVATION, qos.OBSERVATION)
    return probe


def _observation(seed: int, step: int, nan_depth: bool = False) -> Observation:
    obs, _ = make_samples(1, seed=seed, image_size=64)[0]  # all five cameras
    obs.episode_id, obs.step = "policy-test", step
    if nan_depth:
        obs.cameras[0].depth[10, 20] = np.nan
    return conv.observation_to_msg(obs)


def _status_for(probe: TopicProbe, step: int, timeout: float = 60.0) -> PolicyStatus:
    def answered() -> list[PolicyStatus]:
        return [s for s in probe.messages(topics.POLICY_STATUS)
                if s.episode_id == "policy-test" and s.step == step]
    wait_until(lambda: bool(answered()), timeout, f"policy_status for step {step}")
    return answered()[-1]


def _assert_unit_quaternions(msg: BimanualKeypose) -> None:
    """On the wire, before the decoder normalises them."""
    for pose in (msg.left_pose, msg.right_pose):
        q = pose.orientation
        assert abs(np.linalg.norm([q.x, q.y, q.z, q.w]) - 1.0) < 1e-6, q


def _assert_is_the_policys_answer(msg: BimanualKeypose, observation: Observation,
                                  checkpoint: Path, name: str = "bi3d_diffuser_actor",
                                  candidates: int | None = None) -> None:
    """The keypose is the one the checkpoint's policy gives for ``observation`` as this
    process decodes it: the policy seeds its sampler on reset, so a fresh load reproduces
    the node's first answer (up to float rounding)."""
    assert (msg.episode_id, msg.step) == (observation.episode_id, observation.step)
    assert msg.policy_name == name
    _assert_unit_quaternions(msg)
    torch.set_num_threads(1)  # as the node runs it
    reference = load_policy(checkpoint, candidates=candidates)
    reference.reset()
    want = reference.predict(conv.observation_from_msg(observation))
    got = conv.keypose_from_msg(msg)
    for arm, (g, w) in enumerate(zip(got.poses, want.poses, strict=True)):
        np.testing.assert_allclose(g.position, w.position, rtol=0, atol=1e-4,
                                   err_msg=f"arm {arm} position")
        # q and -q are the same rotation.
        dot = abs(float(np.dot(g.orientation_xyzw, w.orientation_xyzw)))
        assert dot > 1 - 1e-6, f"arm {arm} orientation {g.orientation_xyzw} != {w}"
    assert (got.gripper_open, got.ignore_collision) == (want.gripper_open, want.ignore_collision)


def _first_answer(probe: TopicProbe):
    """Publish the first observation once the node listens; -> (its publisher, the
    observation, the NONE status answering it, the keypose answering it)."""
    probe.wait_for_subscribers(topics.OBSERVATION)
    pub = probe.publisher(Observation, topics.OBSERVATION, qos.OBSERVATION)
    first = _observation(seed=1, step=0)
    pub.publish(first)
    status = _status_for(probe, 0)
    assert status.error_code == PolicyStatus.NONE, status.error_msg
    return pub, first, status, probe.wait_for_messages(topics.KEYPOSE, 1)[0]


def test_candidates_parameter_answers_the_medoid_of_that_many_draws(tmp_path, checkpoint):
    node = NodeProcess("policy", ["-p", f"checkpoint:={checkpoint}", "-p", "candidates:=6"],
                       tmp_path / "policy.log")
    probe = _probe()
    try:
        _, first, _, keypose = _first_answer(probe)
        _assert_is_the_policys_answer(keypose, first, checkpoint, candidates=6)
    finally:
        probe.close()
        assert node.stop() == 0, node.log()


def test_observation_gives_keypose_and_bad_observations_give_errors(tmp_path, checkpoint):
    node = NodeProcess("policy", ["-p", f"checkpoint:={checkpoint}"], tmp_path / "policy.log")
    probe = _probe()
    try:
        pub, first, status, keypose = _first_answer(probe)
        assert status.state == PolicyStatus.STATE_READY
        assert status.policy_name == "bi3d_diffuser_actor"
        _assert_is_the_policys_answer(keypose, first, checkpoint)

        pub.publish(_observation(seed=2, step=1, nan_depth=True))
        status = _status_for(probe, 1)
        assert status.error_code == PolicyStatus.BAD_OBSERVATION
        assert "non-finite" in status.error_msg

        no_front = _observation(seed=3, step=2)
        no_front.cameras = [c for c in no_front.cameras if c.name != "front"]
        pub.publish(no_front)
        status = _status_for(probe, 2)
        assert status.error_code == PolicyStatus.BAD_OBSERVATION
        assert "['front'] missing" in status.error_msg

        pub.publish(_observation(seed=4, step=3))  # still serving
        assert _status_for(probe, 3).error_code == PolicyStatus.NONE
        keyposes = probe.wait_for_messages(topics.KEYPOSE, 2)
        assert len(keyposes) == 2  # none for the refused observations
        assert (keyposes[1].episode_id, keyposes[1].step) == ("policy-test", 3)
        _assert_unit_quaternions(keyposes[1])
    finally:
        probe.close()
        assert node.stop() == 0, node.log()


@pytest.mark.parametrize("kind", ["missing", "corrupt", "corrupt_in_misleading_folder"])
def test_bad_checkpoint_is_reported_and_the_node_keeps_running(tmp_path, kind):
    # A folder named like the missing-file message: a code read from the text would say
    # MISSING_CHECKPOINT for a file that is there but corrupt.
    folder = tmp_path / "does not exist" if kind == "corrupt_in_misleading_folder" else tmp_path
    folder.mkdir(exist_ok=True)
    path = folder / "policy.pt"
    if kind != "missing":
        path.write_bytes(b"not a torch checkpoint")
    expected = (PolicyStatus.MISSING_CHECKPOINT if kind == "missing"
                else PolicyStatus.INVALID_CHECKPOINT)
    node = NodeProcess("policy", ["-p", f"checkpoint:={path}"], tmp_path / "policy.log")
    probe = _probe()
    try:
        probe.wait_for_subscribers(topics.OBSERVATION)
        pub = probe.publisher(Observation, topics.OBSERVATION, qos.OBSERVATION)
        pub.publish(_observation(seed=1, step=0))
        status = _status_for(probe, 0)
        assert status.error_code == expected, status.error_msg
        assert status.state == PolicyStatus.STATE_ERROR
        assert str(path) in status.error_msg
        assert probe.messages(topics.KEYPOSE) == []
        assert node.process.poll() is None
    finally:
        probe.close()
        assert node.stop() == 0, node.log()


def test_peract2_checkpoint_is_served_unchanged(tmp_path):
    """The node loads whatever policy the checkpoint names: a PerAct² one answers too."""
    cfg = PerActConfig(vision=InputConfig(cameras=CAMERAS, image_size=64),
                       language=LanguageConfig(backend="hash"),
                       voxel=VoxelConfig(grid_size=20, patch_size=5),
                       perceiver=PerceiverConfig(voxel_channels=8, num_latents=16, latent_dim=32,
                                                 layers=1, final_dim=8))
    policy = PerActPolicy(cfg)
    policy.fit_stats(make_samples(2, seed=0, image_size=64, cameras=CAMERAS))
    checkpoint = policy.save(tmp_path / "peract2.pt")
    node = NodeProcess("policy", ["-p", f"checkpoint:={checkpoint}"], tmp_path / "policy.log")
    probe = _probe()
    try:
        _, first, status, keypose = _first_answer(probe)
        assert status.policy_name == "peract2"
        _assert_is_the_policys_answer(keypose, first, checkpoint, "peract2")
    finally:
        probe.close()
        assert node.stop() == 0, node.log()
