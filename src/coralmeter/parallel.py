"""Run independent per-coral tasks locally (a process pool) or on a cluster (submitit/SLURM)."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable, Sequence

from tqdm.auto import tqdm

from coralmeter.errors import CoralmeterError

LAUNCHERS = ("local", "slurm", "submitit-local")


def run_tasks(
    function: Callable[[Any], Any],
    items: Sequence[Any],
    workers: int = 1,
    launcher: str = "local",
    description: str = "",
    log_dir: str | Path | None = None,
    slurm: dict[str, Any] | None = None,
    progress: bool = True,
    fresh_workers: bool = False,
) -> list[Any]:
    """Apply ``function`` to each item and return the results in item order.

    Args:
        function: a picklable top-level function of one argument.
        items: the per-task arguments.
        workers: processes for the local launcher (1 = run in this process).
        launcher: "local" (process pool), "slurm" (submitit on a SLURM cluster) or
            "submitit-local" (submitit's local executor, for testing the cluster path).
        description: progress bar label.
        log_dir: where submitit writes its logs (default ``./submitit_logs``).
        slurm: extra ``update_parameters`` for the submitit executor (partition, timeout, ...).
        progress: show a progress bar.
        fresh_workers: a new local worker process for every task (tasks that leave gigabytes
            of memory behind, such as Infinigen's repairs, then hand it back each time).
    """
    items = list(items)
    if launcher not in LAUNCHERS:
        raise CoralmeterError(f"unknown launcher {launcher!r}: choose one of {', '.join(LAUNCHERS)}")
    if workers < 1:
        raise CoralmeterError(f"--workers must be at least 1, got {workers}")
    if launcher != "local":
        return _run_submitit(function, items, launcher, description, log_dir, slurm or {}, progress)
    bar = tqdm(total=len(items), desc=description, disable=not progress or not items, unit="coral")
    results: list[Any] = [None] * len(items)
    if (workers == 1 and not fresh_workers) or len(items) <= 1:
        for index, item in enumerate(items):
            results[index] = function(item)
            bar.update()
    else:
        # one task a child needs the spawn start method: children start with a clean memory
        recycle = {"max_tasks_per_child": 1, "mp_context": multiprocessing.get_context("spawn")} if fresh_workers else {}
        with ProcessPoolExecutor(max_workers=min(workers, len(items)), initializer=_single_thread, **recycle) as pool:
            futures = {pool.submit(function, item): index for index, item in enumerate(items)}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                bar.update()
    bar.close()
    return results


def _single_thread() -> None:
    """Worker processes use one thread each (BLAS, torch; COLMAP always does) so that N workers use N cores.

    OpenCV's thread pool is left alone: a worker forked from a process that used it hangs in
    ``cv2.setNumThreads``.
    """
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def _run_submitit(function, items, launcher, description, log_dir, slurm, progress) -> list[Any]:
    import submitit
    folder = Path(log_dir or "submitit_logs")
    if launcher == "slurm":
        executor = submitit.AutoExecutor(folder=folder, cluster="slurm")
    else:
        executor = submitit.LocalExecutor(folder=folder)
    executor.update_parameters(timeout_min=slurm.pop("timeout_min", 60), **slurm)
    jobs = executor.map_array(function, items)
    results = []
    for job in tqdm(jobs, desc=description, disable=not progress, unit="coral"):
        results.append(job.result())
    return results
