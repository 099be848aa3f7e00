"""A policy server's rules, ROS-free: which policy answers, what a change of its checkpoint
or device does, and what an observation of a task the checkpoint never saw gets.

The policy node (``bi3d_policy_node``) is glue around these, so the rules have plain tests:

- ``PolicySlot`` holds the policy that answers observations. A change of ``checkpoint`` or
  ``device`` is judged at once by ``request``: refused while an inference runs or another
  load is under way, for an empty path or a missing file, for a device name torch does not
  parse or this process cannot use. An accepted change is loaded by ``run``, which the node
  calls from a worker thread so that its executor keeps serving. The new policy replaces
  the old one only once it has loaded whole. If loading fails (a corrupt file, another
  architecture), the old one keeps serving and the node puts the parameters back to what
  they were, so they always name the policy that answers (``Reload.previous``).
- ``check_task`` compares an observation's task with the tasks the checkpoint records.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch

from bi3d.codes import InputCheck, ParameterCheck, PolicyErrorCode
from bi3d.policy.interface import CheckpointError, Policy
from bi3d.policy.loading import load_policy

Loader = Callable[[str, str], Policy]


@dataclass(frozen=True)
class PolicySource:
    """Where a policy comes from: the checkpoint file and the torch device it runs on."""

    checkpoint: str
    device: str

    def __str__(self) -> str:
        return f"{self.checkpoint} on {self.device}"


@dataclass(frozen=True)
class LoadedPolicy:
    """A policy that has loaded whole, and from where."""

    policy: Policy
    source: PolicySource

    @property
    def tasks(self) -> tuple[str, ...] | None:
        return self.policy.trained_tasks

    def describe(self) -> str:
        """For status texts and logs: name, file, device and training tasks."""
        tasks = ", ".join(self.tasks) if self.tasks else "none recorded"
        return f"{self.policy.name} from {self.source} (trained tasks: {tasks})"


@dataclass(frozen=True)
class LoadFailure:
    """Why a policy did not load: the PolicyStatus code and a text for people."""

    code: PolicyErrorCode
    text: str


@dataclass(frozen=True)
class ParameterRefusal:
    """A parameter change refused: ``reason`` is what SetParametersResult carries."""

    check: ParameterCheck
    text: str

    @property
    def reason(self) -> str:
        """The check's name first, as a status text leads with its check (``Rejection``)."""
        return f"{self.check.name}: {self.text}"


def checkpoint_refusal(path: str) -> ParameterRefusal | None:
    """Why ``path`` cannot be a checkpoint without opening it, or None. What only a full load
    finds (corrupt file, another architecture) is left to ``PolicySlot.run``."""
    if not path:
        return ParameterRefusal(ParameterCheck.MISSING_CHECKPOINT,
                                "the path is empty: give the path of a policy checkpoint (.pt)")
    if not Path(path).is_file():
        return ParameterRefusal(ParameterCheck.MISSING_CHECKPOINT, f"no file at {path}")
    return None


def device_refusal(device: str) -> ParameterRefusal | None:
    """Why this process cannot run a policy on ``device``, or None. Checked before loading,
    so a typo or a CUDA device on a CPU-only machine is refused at once, with the reason."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError, ValueError) as err:
        return ParameterRefusal(ParameterCheck.BAD_DEVICE,
                                f"{device!r} is not a torch device ({err}); give e.g. cpu or "
                                "cuda:0")
    if dev.type == "cpu":
        return None
    if dev.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            return ParameterRefusal(
                ParameterCheck.DEVICE_UNAVAILABLE,
                f"{device!r}: this process sees no CUDA device (torch {torch.__version__}, "
                f"CUDA build {torch.version.cuda or 'none'})")
        if dev.index is not None and dev.index >= count:
            return ParameterRefusal(ParameterCheck.DEVICE_UNAVAILABLE,
                                    f"{device!r}: this process sees {count} CUDA device(s), "
                                    f"cuda:0..cuda:{count - 1}")
        return None
    if dev.type == "mps":
        if torch.backends.mps.is_available():
            return None
        return ParameterRefusal(ParameterCheck.DEVICE_UNAVAILABLE,
                                f"{device!r}: MPS is not available in this process")
    return ParameterRefusal(ParameterCheck.DEVICE_UNAVAILABLE,
                            f"{device!r}: device type {dev.type!r} is not served here; use "
                            "cpu, cuda[:N] or mps")


def try_load(loader: Loader, source: PolicySource) -> LoadedPolicy | LoadFailure:
    """Load ``source``; a failure becomes its code and text instead of an exception, since a
    server reports it on its status and keeps running."""
    try:
        policy = loader(source.checkpoint, source.device)
    except CheckpointError as err:  # the loader knows a missing file from an invalid one
        return LoadFailure(err.code, str(err))
    except Exception as err:  # e.g. out of device memory, a device that vanished
        return LoadFailure(PolicyErrorCode.INVALID_CHECKPOINT,
                           f"cannot load {source}: {type(err).__name__}: {err}")
    return LoadedPolicy(policy, source)


@dataclass(frozen=True)
class Reload:
    """An accepted change: what to load, and the parameters it replaced (what a failed load
    puts back)."""

    requested: PolicySource
    previous: PolicySource


@dataclass(frozen=True)
class ReloadResult:
    """What ``PolicySlot.run`` did: ``loaded`` (now serving) or ``failure``; ``serving`` is
    the policy that answers from now on (the new one, the old one, or none)."""

    reload: Reload
    loaded: LoadedPolicy | None
    failure: LoadFailure | None
    serving: LoadedPolicy | None

    @property
    def code(self) -> PolicyErrorCode:
        return PolicyErrorCode.NONE if self.failure is None else self.failure.code

    @property
    def text(self) -> str:
        """The status text: what loaded, or why not and what still serves."""
        if self.loaded is not None:
            return f"loaded {self.loaded.describe()}"
        assert self.failure is not None
        still = (f"still serving {self.serving.describe()}" if self.serving is not None
                 else "no policy is loaded")
        return (f"{self.failure.text}; kept the parameters at {self.reload.previous}, "
                f"{still}")


class PolicySlot:
    """The policy that answers observations, the change being loaded, and the inference in
    progress, behind one lock: the executor's threads (inference, parameter services) and the
    loading thread all go through it.

    At most one change is loaded at a time. While it loads, the old policy keeps answering;
    the new one answers from the first inference that starts after it has loaded.
    """

    def __init__(self, loader: Loader = load_policy) -> None:
        self._loader = loader
        self._lock = threading.Lock()
        self._current: LoadedPolicy | None = None
        self._reload: Reload | None = None
        self._started = False  # the claimed reload has been handed to a loading thread
        self._reverting = False  # it failed; the parameters are being put back
        self._inference: tuple[str, int] | None = None

    @property
    def current(self) -> LoadedPolicy | None:
        with self._lock:
            return self._current

    @property
    def loading(self) -> PolicySource | None:
        """The source being loaded, None when no change is under way."""
        with self._lock:
            return None if self._reload is None else self._reload.requested

    def load(self, source: PolicySource) -> LoadedPolicy | LoadFailure:
        """Load synchronously (the lifecycle's configure); on success it serves. Reuses the
        current policy when it already comes from ``source`` (a change loaded it before
        the node was configured)."""
        with self._lock:
            if self._current is not None and self._current.source == source:
                return self._current
        outcome = try_load(self._loader, source)
        if isinstance(outcome, LoadedPolicy):
            with self._lock:
                self._current = outcome
        return outcome

    def clear(self) -> None:
        """Drop the policy (the lifecycle's cleanup)."""
        with self._lock:
            self._current = None

    def request(self, previous: PolicySource,
                requested: PolicySource) -> Reload | ParameterRefusal | None:
        """Judge a change from ``previous`` (the parameters now) to ``requested``: a
        ``Reload`` to hand to ``run`` (claimed: other changes wait for it), a refusal, or
        None when it is accepted with nothing to load (it asks for what is being loaded, or
        it is the way back from a failed load)."""
        with self._lock:
            if self._reload is not None:
                if requested == self._reload.requested and not self._reverting:
                    return None  # e.g. the second parameter of a file loading both
                if requested == self._reload.previous and self._reverting:
                    return None  # the failed load's own way back
                return ParameterRefusal(
                    ParameterCheck.BUSY_LOADING,
                    f"still loading {self._reload.requested}; set it again once "
                    "policy_status reports the outcome")
            if self._inference is not None:
                episode, step = self._inference
                return ParameterRefusal(
                    ParameterCheck.BUSY_INFERRING,
                    f"an inference for episode {episode!r} step {step} is running; set it "
                    "again after it answers")
            refusal = (checkpoint_refusal(requested.checkpoint)
                       or device_refusal(requested.device))
            if refusal is not None:
                return refusal
            self._reload, self._started, self._reverting = Reload(requested, previous), False, False
            return self._reload

    def take_unstarted(self) -> Reload | None:
        """The claimed reload if no thread runs it yet, marked as started: the node calls
        this once the new parameter values are stored, and starts a thread for it."""
        with self._lock:
            if self._reload is None or self._started:
                return None
            self._started = True
            return self._reload

    def run(self, reload: Reload) -> ReloadResult:
        """Load ``reload.requested`` in the caller's thread. On success the new policy
        serves and the claim is released. On failure the old policy keeps serving and the
        claim stays until ``release``: the node first sets the parameters back to
        ``reload.previous``, which ``request`` lets through, and no other change can slip in
        between."""
        outcome = try_load(self._loader, reload.requested)
        with self._lock:
            if isinstance(outcome, LoadedPolicy):
                self._current = outcome
                self._reload, self._started, self._reverting = None, False, False
                return ReloadResult(reload, outcome, None, outcome)
            self._reverting = True
            return ReloadResult(reload, None, outcome, self._current)

    def release(self, reload: Reload) -> None:
        """End a failed reload's claim (after the parameters were put back)."""
        with self._lock:
            if self._reload is reload:
                self._reload, self._started, self._reverting = None, False, False

    @contextmanager
    def serving(self, episode_id: str, step: int) -> Iterator[LoadedPolicy | None]:
        """Hold the current policy for one observation's answer: changes asked for meanwhile
        are refused (BUSY_INFERRING), and a reload that finishes meanwhile takes effect at
        the next observation, so one answer never mixes two policies."""
        with self._lock:
            if self._inference is not None:
                raise RuntimeError(f"an inference for {self._inference} is already running")
            self._inference = (episode_id, step)
            loaded = self._current
        try:
            yield loaded
        finally:
            with self._lock:
                self._inference = None


@dataclass(frozen=True)
class TaskVerdict:
    """An observation of a task the checkpoint was not trained on: ``code`` NONE is a
    warning (the keypose still goes out), BAD_OBSERVATION a refusal (``strict_tasks``)."""

    code: PolicyErrorCode
    text: str

    @property
    def refused(self) -> bool:
        return self.code != PolicyErrorCode.NONE

    @property
    def message(self) -> str:
        """The status text, led by the check's name as every input check's is."""
        return f"{InputCheck.UNTRAINED_TASK.name}: {self.text}"


def check_task(task: str, trained: tuple[str, ...] | None, strict: bool,
               checkpoint: str = "the checkpoint") -> TaskVerdict | None:
    """None when ``task`` is one the checkpoint was trained on. Otherwise a warning, or with
    ``strict`` a refusal, naming the tasks it knows.

    A checkpoint that records no tasks cannot tell: not strict, nothing is said per
    observation (the node says it once, at load); strict refuses, as it cannot vouch for
    any task."""
    if trained is not None and task in trained:
        return None
    if trained is None and not strict:
        return None
    outcome = ("refused: strict_tasks is true" if strict
               else "answered anyway (strict_tasks is false)")
    code = PolicyErrorCode.BAD_OBSERVATION if strict else PolicyErrorCode.NONE
    if trained is None:
        return TaskVerdict(code, f"{checkpoint} records no training tasks, so task "
                                 f"{task!r} cannot be vouched for; {outcome}")
    known = f"{len(trained)}: {', '.join(trained)}"
    if task:
        text = f"task {task!r} is not among the tasks {checkpoint} was trained on ({known})"
    else:
        text = f"the observation names no task; {checkpoint} was trained on ({known})"
    return TaskVerdict(code, f"{text}; {outcome}")
