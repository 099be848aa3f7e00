"""Demo bags: one MCAP bag per expert episode, and the training samples read from them.

A demo bag holds, on the stack's own topics:
  /bi3d/observation   the Observation before every expert keypose (step k)
  /bi3d/keypose       the expert's BimanualKeypose answering observation k
  /bi3d/joint_states  dense joint states of the whole episode (control rate)
and in its metadata: task, variation, seed, instruction, success, episode_id, source.
Recorded closed-loop episodes have the same topics, so replay and offline evaluation read
both kinds.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from bi3d.types import BimanualKeyposeData, JointStateData, ObservationData
from bi3d_ros import conversions as conv
from bi3d_ros import topics
from bi3d_ros.bag import BagWriter, bag_metadata, read_bag

OBSERVATION_TOPIC = f"{topics.NAMESPACE}/{topics.OBSERVATION}"
KEYPOSE_TOPIC = f"{topics.NAMESPACE}/{topics.KEYPOSE}"
JOINT_STATES_TOPIC = f"{topics.NAMESPACE}/{topics.JOINT_STATES}"

Sample = tuple[ObservationData, BimanualKeyposeData]


@dataclass
class DemoRecording:
    """What one demo bag holds, as numpy types."""

    task: str
    variation: int
    seed: int
    instruction: str
    episode_id: str
    success: bool
    observations: list[ObservationData] = field(default_factory=list)
    keyposes: list[BimanualKeyposeData] = field(default_factory=list)
    joint_states: list[tuple[float, JointStateData]] = field(default_factory=list)


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


def write_demo_bag(path: Path | str, demo: DemoRecording) -> Path:
    """Write ``demo`` as a bag directory at ``path`` (which must not exist)."""
    meta = {"task": demo.task, "variation": str(demo.variation), "seed": str(demo.seed),
            "instruction": demo.instruction, "episode_id": demo.episode_id,
            "success": str(demo.success).lower(), "source": "expert"}
    with BagWriter(path, meta) as bag:
        for stamp, state in demo.joint_states:
            bag.write_message(JOINT_STATES_TOPIC, _ns(stamp), conv.joint_state_to_msg(state, stamp))
        for obs in demo.observations:
            bag.write_message(OBSERVATION_TOPIC, _ns(obs.stamp), conv.observation_to_msg(obs))
        for kp, obs in zip(demo.keyposes, demo.observations, strict=False):
            # Stamped just after the observation it answers, as a live policy would.
            bag.write_message(KEYPOSE_TOPIC, _ns(obs.stamp) + 1, conv.keypose_to_msg(kp))
    return Path(path)


def read_episode_samples(path: Path | str) -> list[Sample]:
    """(observation k, keypose k) pairs of one bag, in step order.

    Keyposes are matched to observations by (episode_id, step), so a recorded closed-loop
    bag (policy keyposes) reads the same way as a demo bag (expert keyposes).
    """
    observations: dict[tuple[str, int], ObservationData] = {}
    keyposes: dict[tuple[str, int], BimanualKeyposeData] = {}
    for m in read_bag(path, [OBSERVATION_TOPIC, KEYPOSE_TOPIC]):
        if m.topic == OBSERVATION_TOPIC:
            obs = conv.observation_from_msg(m.message)
            observations[(obs.episode_id, obs.step)] = obs
        else:
            kp = conv.keypose_from_msg(m.message)
            keyposes.setdefault((kp.episode_id, kp.step), kp)
    keys = sorted(set(observations) & set(keyposes))  # by episode, then step
    return [(observations[k], keyposes[k]) for k in keys]


def find_bags(paths: list[Path | str]) -> list[Path]:
    """Bag directories in ``paths`` (each a bag, or a folder of bags), sorted."""
    out: list[Path] = []
    for p in map(Path, paths):
        if (p / "metadata.yaml").is_file():
            out.append(p)
        elif p.is_dir():
            out.extend(sorted(d for d in p.iterdir() if (d / "metadata.yaml").is_file()))
        else:
            raise FileNotFoundError(f"{p} is neither a bag nor a folder of bags")
    if not out:
        raise FileNotFoundError(f"no bags found in {[str(p) for p in paths]}")
    return out


def load_demo_samples(paths: list[Path | str], successful_only: bool = True,
                      tasks: list[str] | None = None) -> tuple[list[Sample], dict[str, int]]:
    """Training samples of every demo bag under ``paths``; returns (samples, bags per task).

    Failed demos (metadata success=false) are skipped unless ``successful_only`` is off.
    """
    samples: list[Sample] = []
    per_task: dict[str, int] = defaultdict(int)
    for bag in find_bags(paths):
        meta = bag_metadata(bag)
        if successful_only and meta.get("success") == "false":
            continue
        if tasks is not None and meta.get("task") not in tasks:
            continue
        samples.extend(read_episode_samples(bag))
        per_task[meta.get("task", "?")] += 1
    return samples, dict(per_task)
