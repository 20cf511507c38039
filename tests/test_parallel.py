"""The local process pool: results in item order, and a fresh worker per task when asked."""

import os

import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.parallel import run_tasks


def pid_and_square(value: int) -> tuple[int, int]:
    return os.getpid(), value * value


@pytest.mark.parametrize("fresh", [False, True])
def test_results_come_in_item_order(fresh):
    results = run_tasks(pid_and_square, range(6), workers=2, progress=False, fresh_workers=fresh)
    assert [square for _, square in results] == [v * v for v in range(6)]
    pids = [pid for pid, _ in results]
    assert os.getpid() not in pids
    if fresh:  # every task in a process of its own, so its memory goes back when it ends
        assert len(set(pids)) == 6
    else:
        assert len(set(pids)) <= 2


def test_one_worker_still_gets_a_fresh_process_per_task_when_asked():
    results = run_tasks(pid_and_square, range(3), workers=1, progress=False, fresh_workers=True)
    pids = [pid for pid, _ in results]
    assert [square for _, square in results] == [0, 1, 4]
    assert os.getpid() not in pids and len(set(pids)) == 3
    assert {pid for pid, _ in run_tasks(pid_and_square, range(3), workers=1, progress=False)} == {os.getpid()}


def test_bad_workers_are_refused():
    with pytest.raises(CoralmeterError, match="--workers must be at least 1"):
        run_tasks(pid_and_square, [1], workers=0)


def threads_here(_: int) -> int:
    import torch

    return torch.get_num_threads()


def blur_sum(value: int) -> int:
    import cv2
    import numpy as np

    return int(cv2.GaussianBlur(np.full((64, 64), value, np.uint8), (5, 5), 0).sum())


def test_workers_use_one_torch_thread():
    for fresh in (False, True):
        assert set(run_tasks(threads_here, range(2), workers=2, progress=False, fresh_workers=fresh)) == {1}


def test_workers_forked_after_opencv_ran_threads_do_not_hang():
    import cv2
    import numpy as np

    image = np.random.default_rng(0).integers(0, 255, (1500, 1500, 3), dtype=np.uint8)
    cv2.GaussianBlur(image, (31, 31), 0)  # OpenCV's thread pool is up in this process
    assert run_tasks(blur_sum, [1, 2], workers=2, progress=False) == [64 * 64, 2 * 64 * 64]
