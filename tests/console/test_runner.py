"""The runner's process set-up: BLAS on one thread for the 500 Hz loop."""

from __future__ import annotations

import pytest

from amc.console.kernels import BLAS_THREADS_ENV, limit_blas_threads
from amc.console.run.runner import Runner
from tests.conftest import mission


def test_the_loop_runs_blas_on_one_thread(monkeypatch) -> None:
    from threadpoolctl import threadpool_info, threadpool_limits

    monkeypatch.delenv(BLAS_THREADS_ENV, raising=False)
    with threadpool_limits(2):  # as a fresh process on a 2-core machine starts (restored on exit)
        Runner(mission("hold", "duration=0.1", "metrics.start=0"))
        assert {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"} == {1}


@pytest.mark.parametrize("raw", ["x", "-1", "1.5", "300"])
def test_a_bad_blas_thread_count_names_the_variable(monkeypatch, raw: str) -> None:
    monkeypatch.setenv(BLAS_THREADS_ENV, raw)
    with pytest.raises(ValueError, match=r"AMC_BLAS_THREADS = .*integer in \[0, 256\]"):
        limit_blas_threads()
