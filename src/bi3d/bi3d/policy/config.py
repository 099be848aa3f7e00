"""Typed configuration of Bi3D Diffuser Actor, with presets and plain-dict serialisation.

Every value is validated in ``__post_init__`` with a message that says how to fix it.
``PolicyConfig.to_dict()`` / ``PolicyConfig.from_dict()`` round-trip through plain
Python types only (no eval, no pickled classes), which is what checkpoints store.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from bi3d.types import CAMERA_NAMES

if TYPE_CHECKING:  # augment needs torch; the config is read without it
    from bi3d.policy.augment import SE3Range


class ConfigError(ValueError):
    """A configuration value is invalid; the message says which and how to fix it."""


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


@dataclass
class VisionConfig:
    """Per-camera RGB-D → 3D feature tokens."""

    cameras: tuple[str, ...] = CAMERA_NAMES
    image_size: int = 128  # square model input; observations are resized to it
    backbone: str = "small_cnn"  # "small_cnn" (trained) or "mobilenet_v2" (ImageNet, frozen)
    backbone_channels: int = 64  # small_cnn output channels
    context_tokens: int = 256  # farthest-point-sampled context set size
    depth_pooling: str = "center"  # "center" pixel or "average" of each 1/8 patch
    # Points outside this world box (x, y, z min / max, m) never enter the context set.
    scene_bounds: tuple[float, ...] = (-0.3, -1.0, 0.55, 1.5, 1.0, 1.8)
    # bf16 autocast for the convolutions where the hardware computes in bf16 (CUDA, AMX or
    # AVX512-BF16 CPUs: 1.6-2.5x); float32 elsewhere, where bf16 is emulated (precision.py).
    bf16_backbone: bool = True
    cache_frozen_features: bool = True  # mobilenet_v2 only: features cached per sample
    # FiLM the visual features by the instruction, so the pixels of the object it names can
    # stand out before any attention: every small_cnn stage (RT-1's FiLM-EfficientNet), or,
    # for a frozen backbone whose features are cached, the per-pixel projection of those
    # features to tokens (FiLM between its two layers; the cache stays instruction-free).
    # The CNN's grounds lift_ball's colour; the projection's did not (docs/results/ablation).
    language_film: bool = False

    def __post_init__(self) -> None:
        self.cameras = tuple(self.cameras)
        self.scene_bounds = tuple(float(v) for v in self.scene_bounds)
        _check(len(self.cameras) >= 1, "vision.cameras is empty: list at least one camera name")
        _check(
            len(set(self.cameras)) == len(self.cameras),
            f"vision.cameras has duplicates {self.cameras}: list each camera once",
        )
        _check(
            self.image_size >= 16 and self.image_size % 8 == 0,
            f"vision.image_size={self.image_size}: use a multiple of 8 that is >= 16 (e.g. 128)",
        )
        _check(
            self.backbone in ("small_cnn", "mobilenet_v2"),
            f"vision.backbone={self.backbone!r}: choose 'small_cnn' or 'mobilenet_v2'",
        )
        _check(self.backbone_channels >= 8, "vision.backbone_channels must be >= 8")
        n_feat = len(self.cameras) * (self.image_size // 8) ** 2
        _check(
            1 <= self.context_tokens <= n_feat,
            f"vision.context_tokens={self.context_tokens}: must be in [1, {n_feat}] "
            f"(cameras x (image_size/8)^2 feature pixels)",
        )
        _check(
            self.depth_pooling in ("center", "average"),
            f"vision.depth_pooling={self.depth_pooling!r}: choose 'center' or 'average'",
        )
        b = self.scene_bounds
        _check(
            len(b) == 6 and all(b[i] < b[i + 3] for i in range(3)),
            f"vision.scene_bounds={b}: give (xmin, ymin, zmin, xmax, ymax, zmax) with min < max",
        )


@dataclass
class LanguageConfig:
    backend: str = "minilm"  # "minilm" (offline all-MiniLM-L6-v2) or "hash" (tests, no weights)
    embed_dim: int = 384  # per-token width of the backend
    max_tokens: int = 32

    def __post_init__(self) -> None:
        _check(
            self.backend in ("minilm", "hash"),
            f"language.backend={self.backend!r}: choose 'minilm' or 'hash'",
        )
        _check(
            self.backend != "minilm" or self.embed_dim == 384,
            f"language.embed_dim={self.embed_dim}: MiniLM token embeddings are 384 wide",
        )
        _check(self.max_tokens >= 2, "language.max_tokens must be >= 2")


MAX_PROPRIO_HISTORY = 10  # observations; a keypose episode is 25 at most
MAX_CANDIDATES = 64  # keypose pairs per observation at inference
# Diffusion settings that only inference reads: a checkpoint loads whatever they are.
INFERENCE_ONLY_DIFFUSION = ("sampler", "sampler_steps", "candidates")
# Denoiser settings that add no weights and change only how the anchor is read out: a
# checkpoint loads (and a second stage starts, ``--init-from``) whatever they are.
WEIGHTLESS_DENOISER = ("heatmap_anchor_radius",)


@dataclass
class DenoiserConfig:
    width: int = 120
    heads: int = 4
    layers: int = 4
    context_layers: int = 1  # language-conditioned self-attention over the scene tokens
    ffn_mult: int = 2
    dropout: float = 0.0
    # 3D RoPE wavelengths (m): shortest resolves centimetres, longest spans the workspace.
    rope_min_wavelength: float = 0.02
    rope_max_wavelength: float = 4.0
    # Proprioception history (3D Diffuser Actor uses 3): each arm's end-effector pose and
    # gripper at the last N observations of the episode, as context tokens beside the
    # current one. They tell a policy where in a task it is (a hand that came down and
    # closed is lifting next). 0: the current pose only.
    proprio_history: int = 0
    # Scene tokens in the loop (3D Diffuser Actor): the first N context tokens (farthest-
    # point order, so a spread-out subset) join the arm tokens at every denoising step and
    # self-attend with them, so the scene is read again against the current noisy keypose
    # rather than only cross-attended as a frozen context. 0: arms alone. Each step then
    # costs attention and FFN over A + N tokens instead of A (bench/bench_policy.py).
    scene_tokens_in_loop: int = 0
    # Scene tokens also carry an embedding of their own world position (normalised to the
    # scene box). RoPE only shapes the attention weights, so the values an arm token reads
    # say *what* it attends to, not *where* that is. At the first keypose, with the hands
    # still at home, the target's position has to come from the scene itself.
    scene_position_embedding: bool = False
    # Heatmap anchors (needs training.heatmap_loss_weight > 0): each arm's heatmap over the
    # context tokens, soft-argmaxed to a point, becomes one more context token per arm at
    # that point, embedded like the proprioception. The denoiser then refines a position
    # the scene classification proposes (as it refines from the hands' own poses at later
    # keyposes) instead of regressing it from the attention pattern alone.
    heatmap_anchors: bool = False
    # The anchor's soft-argmax only over the tokens within this distance (m) of the
    # heatmap's peak: where the heatmap is split between two objects, the anchor sits on
    # the likelier one instead of between them. 0: over every token.
    heatmap_anchor_radius: float = 0.0
    # The position head answers the clean keypose as an offset from its arm's anchor (as
    # Act3D refines from its classified point), so where the heatmap points is where the
    # keypose goes unless the denoiser learns otherwise. Needs heatmap_anchors and
    # diffusion.prediction "sample" (an offset of noise or of a velocity means nothing).
    anchor_residual: bool = False

    def __post_init__(self) -> None:
        _check(
            self.width % self.heads == 0,
            f"denoiser.width={self.width} is not divisible by heads={self.heads}",
        )
        head_dim = self.width // self.heads
        _check(
            head_dim % 6 == 0,
            f"denoiser head dim width/heads={head_dim} must be a multiple of 6 for 3D RoPE "
            f"(x, y, z rotation pairs); e.g. width=120 heads=4, or width=192 heads=8",
        )
        _check(self.layers >= 1, "denoiser.layers must be >= 1")
        _check(self.context_layers >= 0, "denoiser.context_layers must be >= 0")
        _check(self.ffn_mult >= 1, "denoiser.ffn_mult must be >= 1")
        _check(self.scene_tokens_in_loop >= 0, "denoiser.scene_tokens_in_loop must be >= 0")
        _check(0 <= self.proprio_history <= MAX_PROPRIO_HISTORY,
               f"denoiser.proprio_history must be in [0, {MAX_PROPRIO_HISTORY}]")
        _check(0.0 <= self.dropout < 1.0, "denoiser.dropout must be in [0, 1)")
        _check(0.0 <= self.heatmap_anchor_radius <= 1.0,
               f"denoiser.heatmap_anchor_radius={self.heatmap_anchor_radius}: use metres in "
               f"[0, 1] (0: the soft-argmax over every token)")
        _check(self.heatmap_anchor_radius == 0 or self.heatmap_anchors,
               "denoiser.heatmap_anchor_radius restricts the heatmap's anchor: set "
               "denoiser.heatmap_anchors")
        _check(
            0 < self.rope_min_wavelength < self.rope_max_wavelength,
            "denoiser.rope_min_wavelength must be > 0 and < rope_max_wavelength",
        )


@dataclass
class DiffusionConfig:
    objective: str = "ddpm"  # "ddpm" (noise prediction, paper) or "flow" (flow matching)
    # What the network predicts: "epsilon" (the paper's noise / flow velocity) or "sample"
    # (the clean pose; converges faster on tiny data sets).
    prediction: str = "epsilon"
    train_timesteps: int = 100
    position_schedule: str = "scaled_linear"
    rotation_schedule: str = "squaredcos_cap_v2"
    beta_start: float = 1e-4
    beta_end: float = 0.02
    sampler: str = "ddim"  # default for predict(): "ddpm", "ddim" (ddpm objective) or "flow"
    sampler_steps: int = 10  # ddim / flow steps (ddpm always uses train_timesteps)
    clip_sample: bool = True  # clip predicted clean poses to [-1, 1] (normalised space)
    # Keypose pairs drawn per observation at inference; above 1 the medoid of their
    # positions is answered (an inference choice: weights do not depend on it).
    candidates: int = 1

    def __post_init__(self) -> None:
        _check(
            self.objective in ("ddpm", "flow"),
            f"diffusion.objective={self.objective!r}: choose 'ddpm' or 'flow'",
        )
        _check(
            self.prediction in ("epsilon", "sample"),
            f"diffusion.prediction={self.prediction!r}: choose 'epsilon' or 'sample'",
        )
        schedules = ("scaled_linear", "linear", "squaredcos_cap_v2")
        for name in ("position_schedule", "rotation_schedule"):
            _check(
                getattr(self, name) in schedules,
                f"diffusion.{name}={getattr(self, name)!r}: choose one of {schedules}",
            )
        _check(self.train_timesteps >= 2, "diffusion.train_timesteps must be >= 2")
        _check(0 < self.beta_start < self.beta_end < 1, "need 0 < beta_start < beta_end < 1")
        _check(
            self.sampler in ("ddpm", "ddim", "flow"),
            f"diffusion.sampler={self.sampler!r}: choose 'ddpm', 'ddim' or 'flow'",
        )
        _check(
            (self.sampler == "flow") == (self.objective == "flow"),
            f"diffusion.sampler={self.sampler!r} does not fit objective={self.objective!r}: "
            "use sampler 'ddpm'/'ddim' with objective 'ddpm', and 'flow' with 'flow'",
        )
        _check(
            1 <= self.sampler_steps <= self.train_timesteps,
            f"diffusion.sampler_steps={self.sampler_steps}: must be in "
            f"[1, train_timesteps={self.train_timesteps}]",
        )
        _check(1 <= self.candidates <= MAX_CANDIDATES,
               f"diffusion.candidates={self.candidates}: must be in [1, {MAX_CANDIDATES}]")


@dataclass
class TrainingConfig:
    batch_size: int = 16
    lr: float = 1e-4
    lr_schedule: str = "constant"  # "constant" (paper) or "cosine" decay to 0 at `iterations`
    # Linear warm-up of the learning rate over the first N iterations (0: none; PerAct 3000).
    warmup_iterations: int = 0
    weight_decay: float = 5e-3
    iterations: int = 10000
    position_loss_weight: float = 30.0
    rotation_loss_weight: float = 10.0
    open_loss_weight: float = 1.0
    ignore_collision_loss_weight: float = 1.0
    # Keypose heatmap (Bi3D only; 0: off): an auxiliary cross-entropy that makes each arm
    # score the context tokens, after their language-conditioned layers, by how near each
    # lies to that arm's target keypose (a Gaussian of heatmap_sigma m, normalised over the
    # tokens). Act3D and PerAct classify positions over the scene; this makes the scene
    # tokens themselves say which object the instruction names, which the regression loss
    # alone does not teach at a CPU budget.
    heatmap_loss_weight: float = 0.0
    heatmap_sigma: float = 0.05
    # Anchor teacher forcing (needs denoiser.heatmap_anchors): for this fraction of each
    # batch the anchor token is the target keypose's position plus Gaussian noise of
    # anchor_teacher_noise m per axis instead of the heatmap's point, so the denoiser
    # learns that an anchor says where to go (early in training the heatmap's anchor says
    # nothing, and a denoiser that learns to ignore it keeps ignoring it). 0: off. On the
    # lift_ball proxy it helps with the anchor radius alone, and adds nothing measured to
    # denoiser.anchor_residual (docs/results/ablation).
    anchor_teacher_forcing: float = 0.0
    anchor_teacher_noise: float = 0.03
    augment_scale: tuple[float, float] = (0.75, 1.25)  # image + point-cloud rescale range
    augment_prob: float = 0.5
    grad_clip: float = 1.0
    checkpoint_every: int = 1000
    # Every keep_every iterations also a weights-only checkpoint_<iteration>.pt (0: none),
    # for learning curves; checkpoint_last.pt is overwritten each checkpoint_every.
    keep_every: int = 0
    log_every: int = 50
    seed: int = 0
    bound_margin: float = 0.05  # m added around the training set's keypose bounds
    # SE(3) augmentation (bi3d.policy.augment): scene, proprio and targets moved together
    # by a translation in [-t, t] m per axis and a yaw in [-se3_yaw_deg, se3_yaw_deg] about
    # a vertical axis through se3_center (world x, y m). PerAct: (0.125,) * 3 and 45. Off
    # (zeros) by default.
    se3_translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    se3_yaw_deg: float = 0.0
    se3_center: tuple[float, float] = (0.475, 0.0)  # the benchmark workspace's centre
    # "uniform": every sample alike (a task with more keyposes per demo weighs more);
    # "task_balanced": a task uniformly, then one of its samples (multi-task training).
    sampling: str = "uniform"
    # Also train on what the demos of a distractor task imply (Task.instruction_
    # counterfactuals): the observation before the keypose that goes to the named object
    # again under the instruction naming another one, with the expert's keypose moved onto
    # it. The instruction alone then says which object, where the placement told it before
    # (for lift_ball). Off by default; counterfactual_tasks says for which tasks (the
    # default is the shipped checkpoint's: put_item_in_drawer's drawers came later).
    counterfactual_instructions: bool = False
    counterfactual_tasks: tuple[str, ...] = ("lift_ball", "handover_item")

    @property
    def se3_range(self) -> SE3Range:
        from bi3d.policy.augment import SE3Range

        return SE3Range(self.se3_translation, math.radians(self.se3_yaw_deg), self.se3_center)

    def __post_init__(self) -> None:
        self.augment_scale = tuple(float(v) for v in self.augment_scale)
        self.se3_translation = tuple(float(v) for v in self.se3_translation)
        self.se3_center = tuple(float(v) for v in self.se3_center)
        self.counterfactual_tasks = tuple(str(t) for t in self.counterfactual_tasks)
        _check(len(self.counterfactual_tasks) > 0,
               "training.counterfactual_tasks: name at least one task")
        _check(len(self.se3_translation) == 3
               and all(0 <= t <= 0.5 for t in self.se3_translation),
               f"training.se3_translation={self.se3_translation}: give 3 ranges in m, "
               "0..0.5 each (PerAct: 0.125)")
        _check(0 <= self.se3_yaw_deg <= 180,
               f"training.se3_yaw_deg={self.se3_yaw_deg}: give 0..180 (PerAct: 45)")
        _check(len(self.se3_center) == 2, "training.se3_center: give (x, y) in m")
        _check(self.sampling in ("uniform", "task_balanced"),
               f"training.sampling={self.sampling!r}: choose 'uniform' or 'task_balanced'")
        _check(self.heatmap_loss_weight >= 0,
               f"training.heatmap_loss_weight={self.heatmap_loss_weight}: give >= 0 (0: off)")
        _check(0.0 <= self.anchor_teacher_forcing <= 1.0,
               f"training.anchor_teacher_forcing={self.anchor_teacher_forcing}: give the "
               f"fraction of a batch in [0, 1] (0: off)")
        _check(self.anchor_teacher_noise >= 0,
               f"training.anchor_teacher_noise={self.anchor_teacher_noise}: give >= 0 m")
        _check(self.heatmap_sigma > 0,
               f"training.heatmap_sigma={self.heatmap_sigma}: give a width > 0 m")
        _check(self.batch_size >= 1, "training.batch_size must be >= 1")
        _check(self.lr > 0, "training.lr must be > 0 (paper: 1e-4)")
        _check(
            self.lr_schedule in ("constant", "cosine"),
            f"training.lr_schedule={self.lr_schedule!r}: choose 'constant' or 'cosine'",
        )
        _check(self.iterations >= 1, "training.iterations must be >= 1")
        _check(self.warmup_iterations >= 0, "training.warmup_iterations must be >= 0")
        lo, hi = self.augment_scale
        _check(
            0 < lo <= 1 <= hi,
            f"training.augment_scale={self.augment_scale}: need 0 < low <= 1 <= high",
        )
        _check(0 <= self.augment_prob <= 1, "training.augment_prob must be in [0, 1]")
        _check(self.checkpoint_every >= 1 and self.log_every >= 1, "intervals must be >= 1")
        _check(self.keep_every >= 0, "training.keep_every must be >= 0 (0: keep none)")
        _check(self.bound_margin >= 0, "training.bound_margin must be >= 0 m")


@dataclass
class PolicyConfig:
    """The whole policy. ``num_arms`` 2 = Bi3D, 1 = single-arm 3D Diffuser Actor."""

    num_arms: int = 2
    single_arm: str = "right"  # which arm a 1-arm policy drives; the other holds its pose
    vision: VisionConfig = field(default_factory=VisionConfig)
    language: LanguageConfig = field(default_factory=LanguageConfig)
    denoiser: DenoiserConfig = field(default_factory=DenoiserConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)

    def __post_init__(self) -> None:
        _check(self.num_arms in (1, 2), f"num_arms={self.num_arms}: use 2 (Bi3D) or 1 (3DDA)")
        _check(
            self.single_arm in ("left", "right"),
            f"single_arm={self.single_arm!r}: choose 'left' or 'right'",
        )
        _check(not self.denoiser.heatmap_anchors or self.training.heatmap_loss_weight > 0,
               "denoiser.heatmap_anchors needs the heatmap it reads: set "
               "training.heatmap_loss_weight > 0")
        _check(not self.denoiser.anchor_residual
               or (self.denoiser.heatmap_anchors and self.diffusion.prediction == "sample"),
               "denoiser.anchor_residual offsets the clean keypose from the heatmap's "
               "anchor: set denoiser.heatmap_anchors and diffusion.prediction='sample'")
        _check(self.training.anchor_teacher_forcing == 0 or self.denoiser.heatmap_anchors,
               "training.anchor_teacher_forcing replaces the heatmap's anchor: set "
               "denoiser.heatmap_anchors too")
        _check(
            self.denoiser.scene_tokens_in_loop <= self.vision.context_tokens,
            f"denoiser.scene_tokens_in_loop={self.denoiser.scene_tokens_in_loop} exceeds "
            f"vision.context_tokens={self.vision.context_tokens}: the loop's tokens are "
            "taken from the context",
        )

    @property
    def arm_indices(self) -> tuple[int, ...]:
        """Indices into (left, right) of the arms the model predicts."""
        if self.num_arms == 2:
            return (0, 1)
        return (0,) if self.single_arm == "left" else (1,)

    def to_dict(self) -> dict[str, Any]:
        return _to_plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PolicyConfig:
        """Build from a plain dict; unknown keys raise ``ConfigError`` naming them."""
        sections = {
            "vision": VisionConfig,
            "language": LanguageConfig,
            "denoiser": DenoiserConfig,
            "diffusion": DiffusionConfig,
            "training": TrainingConfig,
        }
        return from_sections(cls, data, sections)

    def architecture_dict(self) -> dict[str, Any]:
        """The part that must match for weights to be loadable (training knobs, inference
        settings and weightless denoiser settings excluded, but for whether the keypose
        heatmap's head exists: a loss weight above 0 adds it)."""
        d = self.to_dict()
        d["heatmap_head"] = d.pop("training")["heatmap_loss_weight"] > 0
        d["diffusion"] = {
            k: v for k, v in d["diffusion"].items() if k not in INFERENCE_ONLY_DIFFUSION
        }
        d["vision"] = {
            k: v
            for k, v in d["vision"].items()
            if k not in ("bf16_backbone", "cache_frozen_features")
        }
        d["denoiser"] = {
            k: v for k, v in d["denoiser"].items() if k not in WEIGHTLESS_DENOISER
        }
        return d



def from_sections(cls: type, data: dict[str, Any], sections: dict[str, type]) -> Any:
    """``cls`` built from a plain dict whose ``sections`` keys hold the dicts of those
    section dataclasses (the other keys are plain values); an unknown key, at the top or
    in a section, raises ``ConfigError`` naming it. Every policy config loads this way."""
    top = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - top
    _check(not unknown, f"unknown config keys {sorted(unknown)}; known: {sorted(top)}")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in sections:
            known = {f.name for f in dataclasses.fields(sections[key])}
            bad = set(value) - known
            _check(not bad, f"unknown keys {sorted(bad)} in config section '{key}'")
            kwargs[key] = sections[key](**value)
        else:
            kwargs[key] = value
    return cls(**kwargs)

def _to_plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_plain(v) for v in obj]
    return obj


def cpu_preset() -> PolicyConfig:
    """Default: 128² images, 256 context tokens, width 120, 4 layers (2-core CPU)."""
    return PolicyConfig()


def paper_preset() -> PolicyConfig:
    """Paper scale: 256² images, ≈1024 context tokens, width 192, 6 layers."""
    return PolicyConfig(
        vision=VisionConfig(image_size=256, context_tokens=1024, backbone_channels=96),
        denoiser=DenoiserConfig(width=192, heads=8, layers=6, context_layers=2),
        diffusion=DiffusionConfig(sampler="ddpm", sampler_steps=100),
        training=TrainingConfig(batch_size=8),
    )


PRESETS = {"cpu": cpu_preset, "paper": paper_preset}


def preset(name: str) -> PolicyConfig:
    _check(name in PRESETS, f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name]()
