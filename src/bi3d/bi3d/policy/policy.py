"""``Bi3DPolicy``: the Bi3D Diffuser Actor behind the shared ``Policy`` interface."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable
from pathlib import Path

import torch
from torch import Tensor

from bi3d.geometry import rotation_6d_to_quaternion
from bi3d.policy.augment import widened_bounds
from bi3d.policy.batching import ProprioState, observation_tensors, padded_history
from bi3d.policy.config import PolicyConfig
from bi3d.policy.dataset import KeyposeDataset, Sample
from bi3d.policy.interface import load_checkpoint, recorded_tasks
from bi3d.policy.language import LanguageEncoder
from bi3d.policy.model import Bi3DDiffuserActor
from bi3d.policy.torch_policy import TorchPolicy
from bi3d.types import BimanualKeyposeData, ObservationData

POLICY_NAME = "bi3d_diffuser_actor"
HISTORY_EPISODES = 16  # episodes whose proprioception one policy remembers at once


class Bi3DPolicy(TorchPolicy):
    """Build: ``Bi3DPolicy(preset("cpu"))``; train: ``bi3d.policy.train.train``;
    ``save(path)`` / ``Bi3DPolicy.load(path)``; run: ``predict(observation)``."""

    name = POLICY_NAME
    config_type = PolicyConfig
    # The proprioception history adds its own embedding (``history_embed``) and tokens.
    growable_inputs = (("denoiser", "proprio_history"),)

    def __init__(
        self,
        cfg: PolicyConfig | None = None,
        device: str | torch.device = "cpu",
        language_encoder: LanguageEncoder | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__(cfg or PolicyConfig(), device, language_encoder, seed)
        self._generator = torch.Generator(device=self.device).manual_seed(seed)
        # Proprioception of the observations answered so far, per episode (most recently
        # served last), for denoiser.proprio_history.
        self._seen: OrderedDict[str, dict[int, ProprioState]] = OrderedDict()

    def build_model(self, cfg: PolicyConfig) -> Bi3DDiffuserActor:
        return Bi3DDiffuserActor(cfg)

    # ---- data -----------------------------------------------------------------------
    def fit_stats(self, data: KeyposeDataset | Iterable[Sample]) -> Tensor:
        """Set the per-arm workspace bounds from the training set; returns them (A, 2, 3)."""
        ds = data if isinstance(data, KeyposeDataset) else self.make_dataset(data)
        bounds = ds.position_bounds(self.cfg.training.bound_margin)
        # SE(3) augmentation moves targets beyond the demos' box: normalise over its reach.
        bounds = widened_bounds(bounds, self.cfg.training.se3_range)
        self.model.set_stats(bounds.to(self.device))
        return bounds

    # ---- Policy interface -----------------------------------------------------------
    def reset(self) -> None:
        """A new episode: the sampler's noise starts from the seed again and no earlier
        episode's proprioception is remembered."""
        self._generator.manual_seed(self.seed)
        self._seen.clear()

    @torch.no_grad()
    def predict_batch(
        self,
        observations: list[ObservationData],
        sampler: str | None = None,
        steps: int | None = None,
    ) -> list[BimanualKeyposeData]:
        self.model.eval()
        batch = self.collate([observation_tensors(o, self.cfg, self._history(o))
                              for o in observations])
        out = self.model.sample(batch, sampler, steps, self._generator)
        pos = out["pos"].cpu().double().numpy()
        quat = rotation_6d_to_quaternion(out["rot6d"].cpu().double().numpy())
        opened = (out["open"] > 0.5).cpu().numpy()
        ignore = (out["ignore"] > 0.5).cpu().numpy()
        return self.keyposes(observations, pos, quat, opened, ignore)

    def _history(self, obs: ObservationData) -> list[ProprioState] | None:
        """The proprioception history of ``obs`` from the observations of its episode this
        policy answered since its last ``reset()`` (None when the config reads none);
        remembers ``obs``. Step 0 starts the episode's history afresh; the last
        ``HISTORY_EPISODES`` are kept, so episodes batched through one policy without a
        reset between them each keep their own."""
        length = self.cfg.denoiser.proprio_history
        if not length:
            return None
        if obs.step == 0:
            self._seen.pop(obs.episode_id, None)
        earlier = self._seen.setdefault(obs.episode_id, {})
        self._seen.move_to_end(obs.episode_id)
        history = padded_history(obs, earlier, length)
        earlier[int(obs.step)] = ProprioState.of(obs)
        for step in [k for k in earlier if k < obs.step - length]:
            del earlier[step]
        while len(self._seen) > HISTORY_EPISODES:
            self._seen.popitem(last=False)
        return history

    def stats_problem(self, state: dict[str, Tensor]) -> str | None:
        if "pos_bounds" not in state or not bool(state.get("stats_ready", False)):
            return "has no normalisation stats (pos_bounds)"
        return None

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
