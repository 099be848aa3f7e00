"""Parallel jobs on worker processes and on a local Ray instance (the engine a cluster
run uses): every job's result comes back once, workers initialised, fresh processes when
asked."""

from __future__ import annotations

import os

import pytest

from bi3d.eval.parallel import Engine, ParallelConfig, run_parallel

_STATE: dict[str, int] = {}


def _init(offset: int) -> None:
    _STATE["offset"] = offset


def _square_plus_offset(x: int) -> tuple[int, int]:
    """(x * x + the worker's initialised offset, the worker's pid)."""
    return x * x + _STATE["offset"], os.getpid()


def test_ray_without_an_address_starts_and_stops_a_local_instance():
    # First in the module: the module's own instance (local_ray) is not up yet.
    import ray

    assert not ray.is_initialized()
    results = list(run_parallel(_square_plus_offset, [3], ParallelConfig(1, Engine.RAY),
                                initializer=_init, initargs=(1,)))
    assert [v for v, _ in results] == [10]
    assert not ray.is_initialized()


@pytest.fixture(scope="module")
def local_ray():
    import sys

    import ray

    # As run_parallel starts one: loopback, and this test module importable by workers.
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             _node_ip_address="127.0.0.1",
             runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(sys.path)}})
    yield
    ray.shutdown()


def _run(cfg: ParallelConfig, fresh: bool) -> list[tuple[int, int]]:
    return list(run_parallel(_square_plus_offset, list(range(6)), cfg, initializer=_init,
                             initargs=(10,), fresh_process=fresh))


@pytest.mark.parametrize("engine", [Engine.PROCESSES, Engine.RAY])
def test_every_job_runs_once_in_an_initialised_worker(engine, request):
    if engine == Engine.RAY:
        request.getfixturevalue("local_ray")
    results = _run(ParallelConfig(2, engine), fresh=False)
    assert sorted(v for v, _ in results) == [x * x + 10 for x in range(6)]
    assert os.getpid() not in {pid for _, pid in results}


@pytest.mark.parametrize("engine", [Engine.PROCESSES, Engine.RAY])
def test_fresh_process_gives_every_job_a_process_of_its_own(engine, request):
    if engine == Engine.RAY:
        request.getfixturevalue("local_ray")
    results = _run(ParallelConfig(2, engine), fresh=True)
    assert len({pid for _, pid in results}) == 6


def test_config_refuses_no_workers_and_an_address_without_ray():
    with pytest.raises(ValueError, match="workers"):
        ParallelConfig(0)
    with pytest.raises(ValueError, match="engine='ray'"):
        ParallelConfig(2, Engine.PROCESSES, ray_address="auto")
