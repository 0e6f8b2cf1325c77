"""One executor interface for long work (trials, Table VI, campaigns): local worker processes by
default, a Ray cluster when asked.

    with make_executor("local", workers=2) as ex:          # or "ray", address="10.0.0.5:6379"
        for out in ex.run(fly, jobs, timeout_s=600):      # as each job ends, in any order
            out.index, out.status, out.value, out.error   # status: ok, error, crashed, timed out

`run` never raises for one job: a job that raises is `error` (with its traceback), a worker that
dies under it (a kill, a segfault, a lost Ray node) is `crashed`, one past `timeout_s` is killed
and `timed out`; the other jobs go on. `map` is the strict form the tables use: (index, value)
as each ends, and the first job's exception re-raised.

- `LocalExecutor`: `workers` persistent processes (forked where the platform allows), each fed
  one job at a time through a pipe, so that a killed worker costs only its own job (it is
  replaced) and a timed-out one can be killed alone. With one worker and `isolate=False` the
  jobs run in this process, in order (no process at all: what the tests and a single trial want).
  Workers ignore Ctrl-C: the parent handles it and ends them.
- `RayExecutor`: each job one Ray task (`num_cpus=1`, no retries of Ray's own: the caller
  decides), at most as many in flight as the cluster has CPUs (so that a task's time-out counts
  from its start). `address=None` starts a local instance with `workers` CPUs; an address
  (`ray start --head` prints it) joins that cluster, whose nodes must have this package installed.
  The tasks run with the kernel pins of console/kernels.py in their environment, so their bits are
  the local workers' bits on the same CPU.

A job is `func(job)` with `func` a module-level function (it is pickled by name) and `job`
picklable; the value comes back pickled.
"""

from __future__ import annotations

import os
import signal
import sys
import time
import traceback
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

__all__ = ["EXECUTORS", "Executor", "ExecutorError", "LocalExecutor", "Outcome", "RayExecutor", "default_workers",
           "make_executor", "RAY_MISSING"]

EXECUTORS = ("local", "ray")
"""The executors `--executor` names."""

MAX_WORKERS = 256
"""Most worker processes (or local Ray CPUs) one executor starts."""

RAY_MISSING = ("--executor ray needs Ray, which is not installed: pip install 'aerial-manipulation-console[cluster]' "
               "(or pip install 'ray>=2.9')")


class ExecutorError(ValueError):
    """An executor that cannot be made (its message names the option and what is allowed)."""


@dataclass(frozen=True)
class Outcome:
    """How one job ended."""

    index: int
    """The job's position in the list given to `run`."""
    status: str
    """ok, error (the job raised), crashed (its worker died), timed out (killed past the limit)."""
    value: Any = None
    """func(job) when ok."""
    error: str = ""
    """What went wrong (the traceback's last line first), empty when ok."""
    wall_s: float = 0.0
    """Wall time from the job's start to its end [s]."""
    exception: BaseException | None = None
    """The job's exception (status error), where it could be carried back."""

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def default_workers() -> int:
    """Worker processes by default: every core of this machine."""
    return max(1, os.cpu_count() or 1)


def _check_workers(workers: int | None) -> int:
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ExecutorError(f"--workers = {workers!r}: must be an integer in [1, {MAX_WORKERS}]")
    return workers


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "its worker process ended"
    if code < 0:
        try:
            return f"its worker process was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"its worker process was killed by signal {-code}"
    return f"its worker process exited with status {code}"


class Executor:
    """Runs jobs; see the module's docstring."""

    name = "executor"
    workers = 1
    """Jobs run at once."""

    def run(self, func: Callable[[Any], Any], jobs: Sequence[Any], timeout_s: float | None = None
            ) -> Iterator[Outcome]:
        raise NotImplementedError

    def map(self, func: Callable[[Any], Any], jobs: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """(index, func(job)) as each job ends; the first failure is raised (the job's own
        exception where it came back, else RuntimeError with what happened)."""
        for out in self.run(func, jobs):
            if not out.ok:
                if out.exception is not None:
                    raise out.exception
                raise RuntimeError(f"job {out.index} {out.status}: {out.error}")
            yield out.index, out.value

    def describe(self) -> str:
        """One line for logs and summaries."""
        return f"{self.name}, {self.workers} worker(s)"

    def close(self) -> None:
        """Release what the executor holds (a Ray instance it started)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# ---------------------------------------------------------------------------- local processes
def _worker_main(conn: Any) -> None:
    """A local worker: (func, job) in, ("ok", value, "") or ("error", exception, traceback) out,
    until None or the parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # Ctrl-C is the parent's to handle
    for sig in (signal.SIGTERM, signal.SIGHUP):       # the parent ends its workers with these
        signal.signal(sig, signal.SIG_DFL)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        func, job = msg
        try:
            reply: tuple[str, Any, str] = ("ok", func(job), "")
        except Exception as exc:
            reply = ("error", exc, traceback.format_exc())
        try:
            conn.send(reply)
        except Exception as exc:       # an unpicklable value or exception: say what it was
            if reply[0] == "ok":
                reply = ("error", None, f"the job's result cannot be sent back: {type(exc).__name__}: {exc}")
            else:
                reply = ("error", None, reply[2])
            try:
                conn.send(reply)
            except (OSError, EOFError):
                return


def _last_line(tb: str) -> str:
    lines = [x for x in tb.strip().splitlines() if x.strip()]
    return (lines[-1] + "\n" + tb) if lines else tb


class _Worker:
    def __init__(self, ctx: Any) -> None:
        parent, child = ctx.Pipe()
        self.conn = parent
        self.proc = ctx.Process(target=_worker_main, args=(child,), name="amc-worker", daemon=False)
        self.proc.start()
        child.close()
        self.job: int | None = None
        self.t0 = 0.0

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.proc.kill()
        else:
            try:
                self.conn.send(None)
            except (OSError, EOFError, BrokenPipeError):
                pass
        self.proc.join(0.0 if kill else 2.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(2.0)
        self.conn.close()


class LocalExecutor(Executor):
    """Worker processes on this machine (see the module's docstring)."""

    name = "local"

    def __init__(self, workers: int | None = None, isolate: bool = False) -> None:
        self.workers = _check_workers(workers)
        self.isolate = isolate
        """Run every job in a worker process, even with one worker (crash isolation, time-outs)."""

    def run(self, func: Callable[[Any], Any], jobs: Sequence[Any], timeout_s: float | None = None
            ) -> Iterator[Outcome]:
        if not self.isolate and (self.workers <= 1 or len(jobs) <= 1):
            yield from self._inline(func, jobs)
            return
        yield from self._processes(func, jobs, timeout_s)

    @staticmethod
    def _inline(func: Callable[[Any], Any], jobs: Sequence[Any]) -> Iterator[Outcome]:
        for i, job in enumerate(jobs):
            t0 = time.perf_counter()
            try:
                value = func(job)
            except Exception as exc:
                yield Outcome(i, "error", error=_last_line(traceback.format_exc()), wall_s=time.perf_counter() - t0,
                              exception=exc)
                continue
            yield Outcome(i, "ok", value, wall_s=time.perf_counter() - t0)

    def _processes(self, func: Callable[[Any], Any], jobs: Sequence[Any], timeout_s: float | None
                   ) -> Iterator[Outcome]:
        import multiprocessing as mp
        from multiprocessing.connection import wait

        ctx = mp.get_context("spawn" if sys.platform == "darwin" else "fork")
        todo = deque(range(len(jobs)))
        pool = [_Worker(ctx) for _ in range(min(self.workers, len(jobs)))]
        try:
            while todo or any(w.job is not None for w in pool):
                for w in pool:
                    if w.job is None and todo:
                        w.job, w.t0 = todo.popleft(), time.perf_counter()
                        try:
                            w.conn.send((func, jobs[w.job]))
                        except (OSError, EOFError, BrokenPipeError):
                            pass       # the worker is gone: its sentinel says so below
                busy = [w for w in pool if w.job is not None]
                wait_s = None
                if timeout_s is not None:
                    now = time.perf_counter()
                    wait_s = max(0.0, min(w.t0 + timeout_s - now for w in busy))
                ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], wait_s))
                for k, w in enumerate(pool):
                    if w.job is None:
                        continue
                    i, wall = w.job, time.perf_counter() - w.t0
                    if w.conn in ready:
                        try:
                            kind, value, tb = w.conn.recv()
                        except (EOFError, OSError):
                            kind = ""
                        if kind == "ok":
                            w.job = None
                            yield Outcome(i, "ok", value, wall_s=wall)
                            continue
                        if kind == "error":
                            w.job = None
                            yield Outcome(i, "error", error=_last_line(tb), wall_s=wall,
                                          exception=value if isinstance(value, BaseException) else None)
                            continue
                    if w.conn in ready or w.proc.sentinel in ready:
                        w.proc.join(1.0)
                        code = w.proc.exitcode
                        w.stop(kill=True)
                        pool[k] = _Worker(ctx)
                        yield Outcome(i, "crashed", error=_describe_exit(code), wall_s=wall)
                    elif timeout_s is not None and wall >= timeout_s:
                        w.stop(kill=True)
                        pool[k] = _Worker(ctx)
                        yield Outcome(i, "timed out", error=f"killed after {wall:.0f} s (the limit is {timeout_s:g} s)",
                                      wall_s=wall)
        finally:   # the end, a Ctrl-C, or the caller leaving the loop: no worker outlives it
            for w in pool:
                w.stop(kill=w.job is not None)


# ---------------------------------------------------------------------------- Ray
def _ray_call(func: Callable[[Any], Any], job: Any) -> Any:
    """A Ray task: the job under this project's BLAS thread limit (console/kernels.py)."""
    from amc.console.kernels import limit_blas_threads

    limit_blas_threads()
    return func(job)


class RayExecutor(Executor):
    """Ray tasks on a local instance or a cluster (see the module's docstring)."""

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise ExecutorError(RAY_MISSING) from None
        self._ray = ray
        self.address = address
        self._owns = False
        if not ray.is_initialized():
            import logging

            from amc.console.kernels import pinned_environment

            env = dict(pinned_environment())
            for key in ("AMC_KERNELS", "AMC_BLAS_THREADS", "AMC_CACHE_DIR"):
                if key in os.environ:
                    env[key] = os.environ[key]
            opts: dict[str, Any] = {"runtime_env": {"env_vars": env}, "log_to_driver": False,
                                    "logging_level": logging.WARNING, "include_dashboard": False}
            try:
                if address:
                    ray.init(address=address, **opts)
                else:
                    ray.init(address="local", num_cpus=_check_workers(workers), **opts)
            except ConnectionError as exc:
                raise ExecutorError(f"--address = {address!r}: no Ray cluster answers there ({exc})") from None
            self._owns = True
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._task = ray.remote(num_cpus=1, max_retries=0)(_ray_call)

    def describe(self) -> str:
        return f"ray ({self.address or 'local instance'}), {self.workers} CPU(s)"

    def run(self, func: Callable[[Any], Any], jobs: Sequence[Any], timeout_s: float | None = None
            ) -> Iterator[Outcome]:
        ray = self._ray
        from ray.exceptions import RayTaskError

        todo = deque(range(len(jobs)))
        flying: dict[Any, tuple[int, float]] = {}
        try:
            while todo or flying:
                while todo and len(flying) < self.workers:
                    i = todo.popleft()
                    flying[self._task.remote(func, jobs[i])] = (i, time.perf_counter())
                wait_s = None
                if timeout_s is not None:
                    wait_s = max(0.0, min(t0 + timeout_s for _, t0 in flying.values()) - time.perf_counter())
                ready, _ = ray.wait(list(flying), num_returns=1, timeout=wait_s)
                for ref in ready:
                    i, t0 = flying.pop(ref)
                    wall = time.perf_counter() - t0
                    try:
                        value = ray.get(ref)
                    except RayTaskError as exc:       # the job raised: its own exception type
                        yield Outcome(i, "error", error=_last_line(str(exc)), wall_s=wall,
                                      exception=exc.as_instanceof_cause())
                        continue
                    except ray.exceptions.RayError as exc:     # a worker or node lost under the task
                        yield Outcome(i, "crashed", error=f"{type(exc).__name__}: {str(exc).splitlines()[0]}",
                                      wall_s=wall)
                        continue
                    yield Outcome(i, "ok", value, wall_s=wall)
                if timeout_s is not None:
                    now = time.perf_counter()
                    for ref, (i, t0) in list(flying.items()):
                        if now - t0 >= timeout_s:
                            ray.cancel(ref, force=True)
                            del flying[ref]
                            yield Outcome(i, "timed out", error=f"killed after {now - t0:.0f} s (the limit is "
                                          f"{timeout_s:g} s)", wall_s=now - t0)
        finally:
            for ref in flying:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns = False


def make_executor(kind: str = "local", workers: int | None = None, address: str | None = None,
                  isolate: bool = False) -> Executor:
    """The executor `--executor KIND [--workers N] [--address A]` names. Raises ExecutorError."""
    if kind not in EXECUTORS:
        raise ExecutorError(f"--executor = {kind!r}: must be one of {', '.join(EXECUTORS)}")
    if kind == "local":
        if address:
            raise ExecutorError(f"--address = {address!r}: only with --executor ray")
        return LocalExecutor(workers, isolate=isolate)
    if address and workers is not None:
        raise ExecutorError("--workers: not with --address (the cluster's CPUs are its workers)")
    return RayExecutor(address, workers)
