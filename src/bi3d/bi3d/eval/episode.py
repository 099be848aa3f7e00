"""Episode bookkeeping shared by the sim bridge and the in-process evaluation."""

from __future__ import annotations

from dataclasses import dataclass

from bi3d.codes import EpisodeErrorCode, EpisodeState, Failure, FailureCode, Stage

__all__ = ["Episode", "EpisodeState"]


@dataclass
class Episode:
    """One episode: identity, keypose steps taken, and how it stands.

    An episode ends on success, at ``step_limit`` executed keyposes, or on a failure
    (policy, planner or sim); once ended it accepts no more steps.
    """

    task: str = ""
    variation: int = 0
    seed: int = 0
    episode_id: str = ""
    instruction: str = ""
    step_limit: int = 25
    step: int = 0
    state: EpisodeState = EpisodeState.IDLE
    failure: Failure | None = None

    def __post_init__(self) -> None:
        if not 1 <= self.step_limit <= 1000:
            raise ValueError(f"step_limit={self.step_limit}: give 1..1000 keyposes (PerAct2: 25)")

    @property
    def running(self) -> bool:
        return self.state == EpisodeState.RUNNING

    @property
    def error(self) -> str:
        """The failure's text for people; empty while none."""
        return self.failure.text if self.failure is not None else ""

    @property
    def error_code(self) -> EpisodeErrorCode:
        """The code EpisodeStatus reports: the sim's own, or UPSTREAM_FAILURE when the policy
        or planner failed the step (their status topics carry their codes)."""
        if self.failure is None:
            return EpisodeErrorCode.NONE
        if self.failure.stage is Stage.SIM:
            return EpisodeErrorCode(self.failure.code)
        return EpisodeErrorCode.UPSTREAM_FAILURE

    def start(self, task: str, variation: int, seed: int, instruction: str,
              index: int) -> None:
        """Begin a new episode; ``index`` makes the id unique within a process."""
        self.task, self.variation, self.seed, self.instruction = task, variation, seed, instruction
        self.episode_id = f"{task}-v{variation}-s{seed}-{index}"
        self.step, self.state, self.failure = 0, EpisodeState.RUNNING, None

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

    def fail(self, code: FailureCode, text: str) -> None:
        """End a running episode with ``code`` (its enum names the failing stage); an
        episode that is not running keeps how it ended."""
        failure = Failure.of(code, text)
        if failure.stage is Stage.EVALUATOR:
            raise ValueError(f"{code!r}: the evaluator's codes do not end a sim episode")
        if self.running:
            self.state, self.failure = EpisodeState.ERROR, failure
