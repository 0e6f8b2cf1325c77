"""The executor interface (console/studies/executor.py): local worker processes survive a job that
raises, a worker killed under its job and a job past its time-out; the strict `map` raises the
job's own exception; bad options are refused naming the option."""

from __future__ import annotations

import os
import signal
import time

import pytest

from amc.console.studies.executor import ExecutorError, LocalExecutor, make_executor


def square(x: int) -> int:
    return x * x


def misbehave(job: tuple[str, int]) -> int:
    """A job that does what its name says: returns, raises, kills its own process, or hangs."""
    what, x = job
    if what == "raise":
        raise ValueError(f"job {x} refused")
    if what == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    if what == "hang":
        time.sleep(60.0)
    return x * x


def test_local_workers_return_every_result_and_survive_a_raise_a_kill_and_a_hang() -> None:
    jobs = [("ok", 1), ("raise", 2), ("kill", 3), ("ok", 4), ("hang", 5), ("ok", 6)]
    t0 = time.perf_counter()
    with LocalExecutor(2) as ex:
        outs = {o.index: o for o in ex.run(misbehave, jobs, timeout_s=3.0)}
    assert time.perf_counter() - t0 < 20.0
    assert sorted(outs) == list(range(len(jobs)))
    assert [outs[i].value for i in (0, 3, 5)] == [1, 16, 36] and all(outs[i].ok for i in (0, 3, 5))
    assert outs[1].status == "error" and "ValueError: job 2 refused" in outs[1].error
    assert isinstance(outs[1].exception, ValueError)
    assert outs[2].status == "crashed" and "SIGKILL" in outs[2].error
    assert outs[4].status == "timed out" and "limit is 3 s" in outs[4].error


def test_isolated_single_worker_still_runs_in_a_process_and_inline_runs_in_order() -> None:
    with LocalExecutor(1, isolate=True) as ex:
        outs = list(ex.run(misbehave, [("kill", 1), ("ok", 2)]))
    assert {o.index: o.status for o in outs} == {0: "crashed", 1: "ok"}
    assert [i for i, _ in LocalExecutor(1).map(square, [3, 1, 2])] == [0, 1, 2]


def test_map_raises_the_jobs_own_exception() -> None:
    with pytest.raises(ValueError, match="job 2 refused"):
        list(LocalExecutor(2).map(misbehave, [("ok", 1), ("raise", 2)]))


def test_bad_options_are_refused_naming_the_option() -> None:
    with pytest.raises(ExecutorError, match=r"--executor = 'dask': must be one of local, ray"):
        make_executor("dask")
    with pytest.raises(ExecutorError, match=r"--workers = 0: must be an integer in \[1, 256\]"):
        make_executor("local", workers=0)
    with pytest.raises(ExecutorError, match="--address.*only with --executor ray"):
        make_executor("local", address="127.0.0.1:6379")


def test_a_missing_ray_is_said_clearly(monkeypatch) -> None:
    import builtins

    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ExecutorError, match=r"needs Ray, which is not installed: pip install .*\[cluster\]"):
        make_executor("ray")
