from __future__ import annotations

import os

import pytest
import torch

from g4splat.core.cpu_threads import apply_thread_budget, current_threads, threads_per_job, usable_cpu_count


@pytest.mark.parametrize(
    ("cores", "concurrency", "requested", "expected"),
    [(16, 1, None, 16), (16, 4, None, 4), (16, 3, None, 5), (2, 4, None, 1), (16, 4, 7, 7), (1, 1, None, 1)],
)
def test_jobs_share_the_cores(cores, concurrency, requested, expected):
    assert threads_per_job(cores, concurrency, requested) == expected


@pytest.mark.parametrize(("cores", "concurrency", "requested"), [(0, 1, None), (4, 0, None), (4, 1, 0)])
def test_impossible_budgets_are_refused(cores, concurrency, requested):
    with pytest.raises(ValueError):
        threads_per_job(cores, concurrency, requested)


def test_usable_cores_follow_the_affinity_set():
    assert usable_cpu_count() == len(os.sched_getaffinity(0))


def test_the_budget_reaches_torch_and_the_environment(monkeypatch):
    before = torch.get_num_threads()
    for variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        monkeypatch.delenv(variable, raising=False)
    target = 1 if before > 1 else 2
    try:
        apply_thread_budget(target)
        assert current_threads() == target
        assert os.environ["OMP_NUM_THREADS"] == str(target) and os.environ["MKL_NUM_THREADS"] == str(target)
    finally:
        torch.set_num_threads(before)
