"""``Bi3DPolicy``: the Bi3D Diffuser Actor behind the shared ``Policy`` interface."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from bi3d.codes import PolicyErrorCode
from bi3d.geometry import rotation_6d_to_quaternion
from bi3d.policy.augment import widened_bounds
from bi3d.policy.batching import collate, observation_tensors, to_device
from bi3d.policy.config import PolicyConfig
from bi3d.policy.dataset import KeyposeDataset, Sample
from bi3d.policy.interface import (
    CheckpointError,
    Policy,
    diff_dicts,
    load_checkpoint,
    recorded_tasks,
    save_checkpoint,
)
from bi3d.policy.language import LanguageEncoder, make_language_encoder
from bi3d.policy.model import Bi3DDiffuserActor
from bi3d.types import BimanualKeyposeData, ObservationData, Pose

POLICY_NAME = "bi3d_diffuser_actor"


class Bi3DPolicy(Policy):
    """Build: ``Bi3DPolicy(preset("cpu"))``; train: ``bi3d.policy.train.train``;
    ``save(path)`` / ``Bi3DPolicy.load(path)``; run: ``predict(observation)``."""

    name = POLICY_NAME

    def __init__(
        self,
        cfg: PolicyConfig | None = None,
        device: str | torch.device = "cpu",
        language_encoder: LanguageEncoder | None = None,
        seed: int = 0,
    ) -> None:
        self.cfg = cfg or PolicyConfig()
        self.device = torch.device(device)
        self.seed = seed
        torch.manual_seed(seed)  # reproducible initial weights
        self.model = Bi3DDiffuserActor(self.cfg).to(self.device)
        self._language = language_encoder
        self._generator = torch.Generator(device=self.device).manual_seed(seed)

    @property
    def language(self) -> LanguageEncoder:
        if self._language is None:  # MiniLM takes seconds to load: only when first needed
            self._language = make_language_encoder(self.cfg.language)
        return self._language

    # ---- data -----------------------------------------------------------------------
    def make_dataset(self, samples: Iterable[Sample]) -> KeyposeDataset:
        return KeyposeDataset(samples, self.cfg)

    def fit_stats(self, data: KeyposeDataset | Iterable[Sample]) -> Tensor:
        """Set the per-arm workspace bounds from the training set; returns them (A, 2, 3)."""
        ds = data if isinstance(data, KeyposeDataset) else self.make_dataset(data)
        bounds = ds.position_bounds(self.cfg.training.bound_margin)
        # SE(3) augmentation moves targets beyond the demos' box: normalise over its reach.
        bounds = widened_bounds(bounds, self.cfg.training.se3_range)
        self.model.set_stats(bounds.to(self.device))
        return bounds

    def collate(self, items: list[dict]) -> dict:
        return to_device(collate(items, self.language), self.device)

    # ---- Policy interface -----------------------------------------------------------
    def reset(self) -> None:
        self._generator.manual_seed(self.seed)

    def compute_loss(self, batch: dict) -> dict[str, Tensor]:
        self.model.train()
        return self.model(batch)

    @torch.no_grad()
    def predict_batch(
        self,
        observations: list[ObservationData],
        sampler: str | None = None,
        steps: int | None = None,
    ) -> list[BimanualKeyposeData]:
        self.model.eval()
        batch = self.collate([observation_tensors(o, self.cfg) for o in observations])
        out = self.model.sample(batch, sampler, steps, self._generator)
        pos = out["pos"].cpu().double().numpy()
        quat = rotation_6d_to_quaternion(out["rot6d"].cpu().double().numpy())
        opened = (out["open"] > 0.5).cpu().numpy()
        ignore = (out["ignore"] > 0.5).cpu().numpy()
        results = []
        for b, obs in enumerate(observations):
            # A single-arm policy leaves the other arm where it is.
            poses = [Pose(p.position.copy(), p.orientation_xyzw.copy()) for p in obs.ee_poses]
            grip = [bool(g) for g in obs.gripper_open]
            ign = [False, False]
            for i, arm in enumerate(self.cfg.arm_indices):
                poses[arm] = Pose(pos[b, i], quat[b, i])
                grip[arm], ign[arm] = bool(opened[b, i]), bool(ignore[b, i])
            results.append(
                BimanualKeyposeData(
                    poses=(poses[0], poses[1]),
                    gripper_open=(grip[0], grip[1]),
                    ignore_collision=(ign[0], ign[1]),
                    episode_id=obs.episode_id,
                    step=obs.step,
                    policy_name=self.name,
                    stamp=obs.stamp,
                )
            )
        return results

    def predict(self, observation: ObservationData) -> BimanualKeyposeData:
        return self.predict_batch([observation])[0]

    # ---- checkpoints ----------------------------------------------------------------
    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
        return save_checkpoint(path, self.name, self.cfg.to_dict(), self.model.state_dict(), extra)

    def load_weights(self, path: str | Path) -> dict[str, Any]:
        """Load weights saved from the same architecture; returns the checkpoint's extra."""
        ckpt = load_checkpoint(path, self.name)
        diffs = diff_dicts(
            PolicyConfig.from_dict(ckpt["config"]).architecture_dict(),
            self.cfg.architecture_dict(),
        )
        if diffs:
            raise CheckpointError(
                f"{path} was trained with another config; differences: "
                + "; ".join(diffs)
                + ". Build the policy with Bi3DPolicy.load(path) to use the checkpoint's config.",
                code=PolicyErrorCode.INVALID_CHECKPOINT,
            )
        state = ckpt["state_dict"]
        if (
            "pos_bounds" not in state
            or "stats_ready" not in state
            or not bool(state["stats_ready"])
        ):
            raise CheckpointError(
                f"{path} has no normalisation stats (pos_bounds): it was saved before "
                "fit_stats() ran on the training set; retrain or call fit_stats and save again",
                code=PolicyErrorCode.INVALID_CHECKPOINT,
            )
        missing, unexpected = self.model.load_state_dict(state, strict=False)
        if missing or unexpected:
            raise CheckpointError(
                f"{path} does not match the model: missing {missing[:5]}, "
                f"unexpected {unexpected[:5]}",
                code=PolicyErrorCode.INVALID_CHECKPOINT,
            )
        return ckpt["extra"]

    @classmethod
    def load(
        cls,
        path: str | Path,
        device: str | torch.device = "cpu",
        language_encoder: LanguageEncoder | None = None,
        cfg: PolicyConfig | None = None,
    ) -> Bi3DPolicy:
        """Build from the checkpoint's own config (or ``cfg``, which must match it)."""
        if cfg is None:
            cfg = PolicyConfig.from_dict(load_checkpoint(path, POLICY_NAME)["config"])
        policy = cls(cfg, device, language_encoder)
        policy.trained_tasks = recorded_tasks(policy.load_weights(path))
        return policy
