"""Episodes in parallel: worker processes on this machine, or a Ray cluster beyond it.

Benchmark episodes and demo generation are independent jobs, one simulator each. Two
engines run them with the same ``--workers N`` flag:

- ``processes``: a ``concurrent.futures.ProcessPoolExecutor`` on this machine.
- ``ray``: Ray tasks (one CPU each, at most ``workers`` in flight) on a running cluster
  (``--ray-address auto`` or ``ray://host:10001``) or, without an address, on a local Ray
  instance on loopback started for the run. Ray is an optional dependency
  (``pip install bi3d[ray]``); why Ray and not a hand-written job queue: it already
  schedules, restarts and ships results across machines, and the same code runs on a
  laptop and a cluster.

``fresh_process=True`` runs every job in a process of its own (Ray: ``max_calls=1``;
processes: ``max_tasks_per_child=1``): OMPL's random generator is process-wide and cannot
be re-seeded, so a benchmark episode's plans would otherwise depend on the episodes that
ran before it in the same worker.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, TypeVar

Job = TypeVar("Job")
Result = TypeVar("Result")


class Engine(StrEnum):
    """Where parallel jobs run."""

    PROCESSES = "processes"
    RAY = "ray"


@dataclass(frozen=True)
class ParallelConfig:
    """How many jobs run at once, and on what.

    ``ray_address``: with the Ray engine, the cluster to join (``"auto"``: the one this
    machine belongs to; ``"ray://host:10001"``: a remote one); None starts a local
    instance with ``workers`` CPUs for the run and stops it afterwards.
    """

    workers: int = 1
    engine: Engine = Engine.PROCESSES
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.ray_address is not None and self.engine != Engine.RAY:
            raise ValueError("ray_address needs engine='ray'")


def run_parallel(fn: Callable[[Job], Result], jobs: Sequence[Job], cfg: ParallelConfig,
                 initializer: Callable[..., None] | None = None, initargs: tuple = (),
                 fresh_process: bool = False) -> Iterator[Result]:
    """``fn(job)`` for every job, yielded as each finishes (not in job order).

    ``fn``, ``initializer`` and the jobs must be picklable (module-level functions and
    dataclasses). ``initializer(*initargs)`` runs once in every worker process before its
    first job.
    """
    if cfg.engine == Engine.RAY:
        yield from _run_ray(fn, jobs, cfg, initializer, initargs, fresh_process)
        return
    with ProcessPoolExecutor(cfg.workers, initializer=initializer, initargs=initargs,
                             max_tasks_per_child=1 if fresh_process else None) as pool:
        futures = [pool.submit(fn, job) for job in jobs]
        for future in as_completed(futures):
            yield future.result()


_initialised: set[Any] = set()  # (initializer, initargs) already run in this Ray worker


def _call_in_ray_worker(fn: Callable, job: Any, initializer: Callable | None,
                        initargs: tuple) -> Any:
    key = (initializer, initargs)
    if initializer is not None and key not in _initialised:
        initializer(*initargs)
        _initialised.add(key)
    return fn(job)


def _run_ray(fn: Callable[[Job], Result], jobs: Sequence[Job], cfg: ParallelConfig,
             initializer: Callable[..., None] | None, initargs: tuple,
             fresh_process: bool) -> Iterator[Result]:
    try:
        import ray
    except ImportError as err:
        raise RuntimeError("the Ray engine needs ray: pip install 'bi3d[ray]'") from err
    started_here = not ray.is_initialized()
    if started_here:
        if cfg.ray_address is None:
            # A local instance: on loopback only, and its workers import what this process
            # imports (the driver's sys.path; a cluster's nodes need bi3d installed).
            ray.init(num_cpus=cfg.workers, include_dashboard=False, log_to_driver=False,
                     _node_ip_address="127.0.0.1",
                     runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(sys.path)}})
        else:
            ray.init(address=cfg.ray_address, log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_calls=1 if fresh_process else 0)(_call_in_ray_worker)
    pending = list(reversed(jobs))
    in_flight: list = []
    try:
        while pending or in_flight:
            while pending and len(in_flight) < cfg.workers:
                in_flight.append(remote.remote(fn, pending.pop(), initializer, initargs))
            done, in_flight = ray.wait(in_flight, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in in_flight:  # an interrupted run: stop what is still running
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()
