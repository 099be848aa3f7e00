"""Load any bi3d policy from its checkpoint: the checkpoint names which policy it holds."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from bi3d.codes import PolicyErrorCode
from bi3d.policy.interface import CheckpointError, Policy, load_checkpoint


def _load_bi3d(path: Path, device: str, candidates: int | None) -> Policy:
    from bi3d.policy.config import PolicyConfig
    from bi3d.policy.policy import POLICY_NAME, Bi3DPolicy

    if candidates is None:
        return Bi3DPolicy.load(path, device)
    cfg = PolicyConfig.from_dict(load_checkpoint(path, POLICY_NAME)["config"])
    cfg = dataclasses.replace(cfg, diffusion=dataclasses.replace(cfg.diffusion,
                                                                 candidates=candidates))
    return Bi3DPolicy.load(path, device, cfg=cfg)


def _load_peract(path: Path, device: str, candidates: int | None) -> Policy:
    from bi3d.policy.peract import PerActPolicy

    if candidates not in (None, 1):
        raise CheckpointError(
            f"{path} holds a PerAct policy, whose Q-heads answer one keypose: candidates "
            f"({candidates}) is for diffusion policies", code=PolicyErrorCode.INVALID_CHECKPOINT)
    return PerActPolicy.load(path, device)


# Policy name stored in the checkpoint -> loader(path, device, candidates).
LOADERS: dict[str, Callable[[Path, str, int | None], Policy]] = {
    "bi3d_diffuser_actor": _load_bi3d,
    "peract2": _load_peract,  # PerAct² (bimanual)
    "peract": _load_peract,  # single-arm PerAct
}


def load_policy(path: str | Path, device: str = "cpu", candidates: int | None = None) -> Policy:
    """The policy saved at ``path``; CheckpointError says what is wrong otherwise.
    ``candidates`` overrides a diffusion policy's keypose pairs drawn per observation
    (``DiffusionConfig.candidates``; None keeps the checkpoint's)."""
    path = Path(path)
    name = load_checkpoint(path)["policy"]
    loader = LOADERS.get(name)
    if loader is None:
        raise CheckpointError(
            f"{path} holds a {name!r} policy; this build can load {sorted(LOADERS)}",
            code=PolicyErrorCode.INVALID_CHECKPOINT,
        )
    return loader(path, device, candidates)


def policy_inputs(policy: Policy) -> tuple[tuple[str, ...], int]:
    """(camera names, square input size in px) the policy reads from an observation."""
    vision = policy.cfg.vision  # every bi3d policy config has a vision section
    return tuple(vision.cameras), int(vision.image_size)
