"""``TorchPolicy``: what every torch policy of bi3d shares (Bi3D Diffuser Actor, PerAct² and
PerAct): the lazily loaded language encoder, the dataset and collation, the loss call,
checkpoints with their architecture check, and turning per-model-arm predictions into a
``BimanualKeyposeData``. A subclass says which network and config it has and what its
normalisation stats are; ``bi3d.policy.policy`` and ``bi3d.policy.peract`` are the two.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Iterable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import Tensor, nn

from bi3d.codes import PolicyErrorCode
from bi3d.policy.batching import collate, to_device
from bi3d.policy.dataset import KeyposeDataset, Sample
from bi3d.policy.interface import (
    CheckpointError,
    Policy,
    diff_dicts,
    load_checkpoint,
    save_checkpoint,
)
from bi3d.policy.language import LanguageEncoder, make_language_encoder
from bi3d.types import BimanualKeyposeData, ObservationData, Pose


class NonFiniteKeyposeError(ValueError):
    """The model's answer to an observation is not a finite pose."""


class TorchPolicy(Policy):
    """A ``Policy`` whose ``model`` is one ``nn.Module`` and whose ``cfg`` is a config
    dataclass; subclasses build both in ``__init__`` and set ``config_type``."""

    config_type: ClassVar[Any]  # the config dataclass: ``from_dict`` reads a checkpoint's
    # Inputs a later training stage may switch on over a base trained without them
    # (``grow_from``), as (config section, field): each adds parameters of its own and
    # changes the shape of none of the base's.
    growable_inputs: ClassVar[tuple[tuple[str, str], ...]] = ()

    def __init__(self, cfg: Any, device: str | torch.device = "cpu",
                 language_encoder: LanguageEncoder | None = None, seed: int = 0) -> None:
        self.cfg = cfg
        self.device = torch.device(device)
        self.seed = seed
        torch.manual_seed(seed)  # reproducible initial weights
        self.model = self.build_model(cfg).to(self.device)
        self._language = language_encoder

    @abstractmethod
    def build_model(self, cfg: Any) -> nn.Module:
        """The network ``cfg`` describes (weights initialised from the seed)."""

    @property
    def language(self) -> LanguageEncoder:
        if self._language is None:  # MiniLM takes seconds to load: only when first needed
            self._language = make_language_encoder(self.cfg.language)
        return self._language

    # ---- data -----------------------------------------------------------------------
    def make_dataset(self, samples: Iterable[Sample]) -> KeyposeDataset:
        return KeyposeDataset(samples, self.cfg)

    def collate(self, items: list[dict]) -> dict:
        return to_device(collate(items, self.language), self.device)

    def compute_loss(self, batch: dict) -> dict[str, Tensor]:
        self.model.train()
        return self.model(batch)

    @abstractmethod
    def predict_batch(self, observations: list[ObservationData]) -> list[BimanualKeyposeData]:
        """The next keypose answering each observation, in order."""

    def predict(self, observation: ObservationData) -> BimanualKeyposeData:
        return self.predict_batch([observation])[0]

    def keyposes(self, observations: list[ObservationData], pos: np.ndarray,
                 quat_xyzw: np.ndarray, opened: np.ndarray,
                 ignore: np.ndarray) -> list[BimanualKeyposeData]:
        """Keyposes from the model arms' predictions: ``pos`` (B, A, 3) world m,
        ``quat_xyzw`` (B, A, 4), ``opened`` and ``ignore`` (B, A) bool, A the model's arms
        (``cfg.arm_indices``). A single-arm policy leaves the other arm where it is.

        Raises ``NonFiniteKeyposeError`` rather than answer a NaN or inf pose, which a planner
        downstream could only refuse without saying why."""
        finite = np.isfinite(pos).all(axis=(1, 2)) & np.isfinite(quat_xyzw).all(axis=(1, 2))
        if not finite.all():
            b = int(np.flatnonzero(~finite)[0])
            raise NonFiniteKeyposeError(
                f"the model answered a non-finite keypose for episode "
                f"{observations[b].episode_id!r} step {observations[b].step} (positions "
                f"{pos[b].tolist()}); one known cause: an observation whose depth puts no "
                f"point inside the policy's scene bounds")
        results = []
        for b, obs in enumerate(observations):
            poses = [Pose(p.position.copy(), p.orientation_xyzw.copy()) for p in obs.ee_poses]
            grip = [bool(g) for g in obs.gripper_open]
            ign = [False, False]
            for i, arm in enumerate(self.cfg.arm_indices):
                poses[arm] = Pose(pos[b, i], quat_xyzw[b, i])
                grip[arm], ign[arm] = bool(opened[b, i]), bool(ignore[b, i])
            results.append(BimanualKeyposeData(
                poses=(poses[0], poses[1]), gripper_open=(grip[0], grip[1]),
                ignore_collision=(ign[0], ign[1]), episode_id=obs.episode_id, step=obs.step,
                policy_name=self.name, stamp=obs.stamp))
        return results

    # ---- checkpoints ----------------------------------------------------------------
    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
        return save_checkpoint(path, self.name, self.cfg.to_dict(), self.model.state_dict(), extra)

    @abstractmethod
    def stats_problem(self, state: dict[str, Tensor]) -> str | None:
        """Why ``state`` lacks this policy's normalisation stats (fit on the training set
        and saved with the weights), or None when it has them."""

    def load_weights(self, path: str | Path) -> dict[str, Any]:
        """Load weights saved from the same architecture; returns the checkpoint's extra."""
        ckpt = load_checkpoint(path, self.name)
        self._check_architecture(path, ckpt, growable=())
        missing = self._load_state(path, ckpt["state_dict"])
        if missing:
            raise CheckpointError(f"{path} does not match the model: missing {missing[:5]}",
                                  code=PolicyErrorCode.INVALID_CHECKPOINT)
        return ckpt["extra"]

    def grow_from(self, path: str | Path) -> tuple[dict[str, Any], list[str]]:
        """Load the weights of ``path`` into this policy, whose config may switch on inputs
        the base was trained without (``growable_inputs``; any other difference is
        refused, as by ``load_weights``): every base weight is kept and the parameters
        the new inputs add keep their fresh initialisation. Returns the checkpoint's extra
        and the names of those fresh parameters (none when the configs match)."""
        ckpt = load_checkpoint(path, self.name)
        self._check_architecture(path, ckpt, growable=self.growable_inputs)
        return ckpt["extra"], self._load_state(path, ckpt["state_dict"])

    def _check_architecture(self, path: str | Path, ckpt: dict[str, Any],
                            growable: tuple[tuple[str, str], ...]) -> None:
        """Refuse a checkpoint of another architecture; a ``growable`` (section, field)
        that the base has off (0) may be on here."""
        base = self.config_type.from_dict(ckpt["config"]).architecture_dict()
        current = self.cfg.architecture_dict()
        for section, key in growable:
            if not base[section][key]:
                base[section][key] = current[section][key]
        diffs = diff_dicts(base, current)
        if diffs:
            allowed = (f" (only {', '.join(f'{s}.{k}' for s, k in growable)} may be switched "
                       "on over a base without it)" if growable else "")
            raise CheckpointError(
                f"{path} was trained with another config; differences: " + "; ".join(diffs)
                + allowed + f". Build the policy with {type(self).__name__}.load(path) to "
                "use the checkpoint's config.", code=PolicyErrorCode.INVALID_CHECKPOINT)

    def _load_state(self, path: str | Path, state: dict[str, Tensor]) -> list[str]:
        """Load ``state`` (stats included); returns the model's parameters it lacks."""
        problem = self.stats_problem(state)
        if problem is not None:
            raise CheckpointError(
                f"{path} {problem}: it was saved before fit_stats() ran on the training set; "
                "retrain or call fit_stats and save again",
                code=PolicyErrorCode.INVALID_CHECKPOINT)
        try:
            missing, unexpected = self.model.load_state_dict(state, strict=False)
        except RuntimeError as err:  # a shape mismatch
            raise CheckpointError(f"{path} does not match the model: {err}",
                                  code=PolicyErrorCode.INVALID_CHECKPOINT) from None
        if unexpected:
            raise CheckpointError(
                f"{path} does not match the model: missing {missing[:5]}, "
                f"unexpected {unexpected[:5]}", code=PolicyErrorCode.INVALID_CHECKPOINT)
        return list(missing)
