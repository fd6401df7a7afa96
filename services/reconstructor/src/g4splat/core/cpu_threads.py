"""How many CPU threads each job of a reconstruct worker may use.

Torch and the native rasterizer size their thread pools to every core by default. Two jobs that
each do so on the same cores spin-wait on each other: measured on a 2-core machine, two runs of
2 threads each took 5-6x as long as one, where two runs of one thread each lost nothing. So a
worker running N jobs at once gives each job cores // N threads.
"""

from __future__ import annotations

import os


def threads_per_job(cpu_count: int, concurrency: int, requested: int | None = None) -> int:
    """Threads for each of `concurrency` jobs sharing `cpu_count` cores.

    Args:
        cpu_count: cores this worker may use (>= 1).
        concurrency: jobs it runs at once (>= 1).
        requested: an explicit count (the `--threads` option), taken as it is when given.
    Returns:
        `requested`, else max(1, cpu_count // concurrency).
    """
    if requested is not None:
        if requested < 1:
            raise ValueError(f"threads must be at least 1, got {requested}")
        return requested
    if cpu_count < 1 or concurrency < 1:
        raise ValueError(f"cpu_count and concurrency must be at least 1, got {cpu_count}, {concurrency}")
    return max(1, cpu_count // concurrency)


def usable_cpu_count() -> int:
    """Cores this process may run on (its affinity set where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def apply_thread_budget(threads: int) -> None:
    """Limit this process to `threads`: torch's pools (which the native rasterizer follows) and,
    through the environment, the OpenMP/BLAS libraries loaded after this call."""
    for variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[variable] = str(threads)
    import torch

    torch.set_num_threads(threads)


def current_threads() -> int:
    """Threads torch's intra-op pool (and so the native rasterizer) uses in this process now."""
    import torch

    return torch.get_num_threads()
