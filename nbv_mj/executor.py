"""Run one task function over many items: in this process, in local worker processes, or on Ray.

A :class:`Job` (:mod:`nbv_mj.jobs`) names a worker's setup, its task and the files it reads;
runner, datagen and clutter each hand one to :func:`run_tasks`. The setup's
:class:`WorkerContext` says where the job's files are on this worker (their copies on a Ray
worker, the paths themselves elsewhere) and whether the worker has a process of its own.

Results come back in completion order. A task that raises is a :class:`TaskFailure` with its
reason, never fatal to the others; so is every task of a local worker whose setup raised (a
pool's initializer that raises is restarted forever). On Ray a worker that cannot set itself
up stops the job (:mod:`nbv_mj.cluster`).
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import signal
import tempfile
from collections.abc import Iterable, Iterator
from typing import Any

from nbv_mj.jobs import Job, TaskFailure, WorkerContext, run_item, start_worker

__all__ = ["Job", "TaskFailure", "WorkerContext", "run_tasks"]  # the job's names, for the callers


def _start_pool_worker(job_file: str) -> None:
    # Ctrl-C (or `timeout -s INT`) reaches the whole process group: the driver alone handles it
    # and stops the pool, keeping what has finished.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with open(job_file, "rb") as f:
        job = pickle.load(f)
    start_worker(job, WorkerContext(), keep_error=True)  # a raising initializer restarts forever


def run_tasks(job: Job, items: Iterable[Any], processes: int | None = None,
              ray: str | None = None) -> Iterator[Any]:
    """The results (or :class:`TaskFailure` s) of ``job`` over ``items``, in completion order.

    ``ray`` (a cluster's ``HOST:PORT`` or ``auto``) runs them on that cluster's workers;
    else ``processes`` spawned local worker processes run them, or this process when None.
    Close the iterator (``contextlib.closing``) to stop the workers early.
    """
    items = list(items)
    if not items:
        return
    if ray is not None:
        from nbv_mj.cluster import imap_unordered

        yield from imap_unordered(ray, job, items)
        return
    if processes is None:
        yield from _in_this_process(job, items)
        return
    with tempfile.TemporaryDirectory(prefix="nbv_mj-job-") as folder:
        # The job reaches the workers through a file: spawn writes a worker's start-up arguments
        # into a pipe, and a write larger than the pipe waits until that worker has imported its
        # modules, so a pool of an object set's models started its workers one after another.
        job_file = f"{folder}/job.pkl"
        with open(job_file, "wb") as f:
            pickle.dump(job, f)
        # spawn: each worker starts clean and opens its own OpenGL context; nothing GL is inherited.
        pool = mp.get_context("spawn").Pool(max(1, min(processes, len(items))), initializer=_start_pool_worker,
                                            initargs=(job_file,))
        try:
            yield from pool.imap_unordered(run_item, items)
            pool.close()
        except BaseException:
            pool.terminate()  # Ctrl-C, an error or an early close: stop what still runs
            raise
        finally:
            pool.join()


def _in_this_process(job: Job, items: list[Any]) -> Iterator[Any]:
    start_worker(job, WorkerContext(own_process=False))  # a setup that raises here ends the job
    for item in items:
        yield run_item(item)
