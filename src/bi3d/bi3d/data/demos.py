"""Training samples from episode bags, ROS-free (rosbags + the shipped bi3d_msgs definitions).

A demo bag (``bi3d_generate_demos``) holds, on the stack's own topics:
  /bi3d/observation   the Observation before every expert keypose (step k)
  /bi3d/keypose       the expert's BimanualKeypose answering observation k
  /bi3d/joint_states  dense joint states of the whole episode (control rate)
and in its metadata: task, variation, seed, instruction, success, episode_id, source.
Recorded closed-loop episodes have the same topics, so training, replay and offline
evaluation read both kinds the same way.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from bi3d.data import decode, topics
from bi3d.data.bags import bag_metadata, find_bags, read_bag
from bi3d.types import BimanualKeyposeData, ObservationData

OBSERVATION_TOPIC = topics.recorded(topics.OBSERVATION)
KEYPOSE_TOPIC = topics.recorded(topics.KEYPOSE)
JOINT_STATES_TOPIC = topics.recorded(topics.JOINT_STATES)

Sample = tuple[ObservationData, BimanualKeyposeData]


def read_episode_samples(path: Path | str) -> list[Sample]:
    """(observation k, keypose k) pairs of one bag, in step order.

    Keyposes are matched to observations by (episode_id, step), so a recorded closed-loop
    bag (policy keyposes) reads the same way as a demo bag (expert keyposes).
    """
    observations: dict[tuple[str, int], ObservationData] = {}
    keyposes: dict[tuple[str, int], BimanualKeyposeData] = {}
    for m in read_bag(path, [OBSERVATION_TOPIC, KEYPOSE_TOPIC]):
        if m.topic == OBSERVATION_TOPIC:
            obs = decode.observation_from_msg(m.message)
            observations[(obs.episode_id, obs.step)] = obs
        else:
            kp = decode.keypose_from_msg(m.message)
            keyposes.setdefault((kp.episode_id, kp.step), kp)
    keys = sorted(set(observations) & set(keyposes))  # by episode, then step
    return [(observations[k], keyposes[k]) for k in keys]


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
