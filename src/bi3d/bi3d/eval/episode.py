"""Episode bookkeeping shared by the sim bridge and the in-process evaluation."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class EpisodeState(IntEnum):
    """Values equal bi3d_msgs/EpisodeStatus STATE_* constants."""

    IDLE = 0
    RUNNING = 1
    SUCCESS = 2
    STEP_LIMIT = 3
    ERROR = 4


@dataclass
class Episode:
    """One episode: identity, keypose steps taken, and how it stands.

    An episode ends on success, at ``step_limit`` executed keyposes, or on an error
    (planner or policy failure); once ended it accepts no more steps.
    """

    task: str = ""
    variation: int = 0
    seed: int = 0
    episode_id: str = ""
    instruction: str = ""
    step_limit: int = 25
    step: int = 0
    state: EpisodeState = EpisodeState.IDLE
    error: str = ""

    def __post_init__(self) -> None:
        if not 1 <= self.step_limit <= 1000:
            raise ValueError(f"step_limit={self.step_limit}: give 1..1000 keyposes (PerAct2: 25)")

    @property
    def running(self) -> bool:
        return self.state == EpisodeState.RUNNING

    def start(self, task: str, variation: int, seed: int, instruction: str,
              index: int) -> None:
        """Begin a new episode; ``index`` makes the id unique within a process."""
        self.task, self.variation, self.seed, self.instruction = task, variation, seed, instruction
        self.episode_id = f"{task}-v{variation}-s{seed}-{index}"
        self.step, self.state, self.error = 0, EpisodeState.RUNNING, ""

    def advance(self, success: bool) -> EpisodeState:
        """Count one executed keypose and decide whether the episode goes on."""
        if not self.running:
            raise RuntimeError(f"episode {self.episode_id} has ended ({self.state.name})")
        self.step += 1
        if success:
            self.state = EpisodeState.SUCCESS
        elif self.step >= self.step_limit:
            self.state = EpisodeState.STEP_LIMIT
        return self.state

    def fail(self, error: str) -> None:
        if self.running:
            self.state, self.error = EpisodeState.ERROR, error
