"""The runner's process set-up: BLAS on one thread for the 500 Hz loop."""

from __future__ import annotations

import pytest

from console.runner import Runner
from tests.conftest import mission


def test_the_loop_runs_blas_on_one_thread(monkeypatch) -> None:
    from threadpoolctl import threadpool_info, threadpool_limits

    import console.runner as runner_mod

    monkeypatch.delenv(runner_mod.BLAS_THREADS_ENV, raising=False)
    monkeypatch.setattr(runner_mod, "_blas_limit", None)
    with threadpool_limits(2):  # as a fresh process on a 2-core machine starts (restored on exit)
        Runner(mission("hold", "duration=0.1", "metrics.start=0"))
        assert {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"} == {1}


@pytest.mark.parametrize("raw", ["x", "-1", "1.5", "300"])
def test_a_bad_blas_thread_count_names_the_variable(monkeypatch, raw: str) -> None:
    import console.runner as runner_mod

    monkeypatch.setattr(runner_mod, "_blas_limit", None)
    monkeypatch.setenv(runner_mod.BLAS_THREADS_ENV, raw)
    with pytest.raises(ValueError, match=r"AMC_BLAS_THREADS = .*integer in \[0, 256\]"):
        runner_mod.limit_blas_threads()
