"""The executor seam: a job's task over items in this process, in local worker processes (and on
Ray, tests/test_cluster.py) gives the same results; a task that raises is a failure with its
reason, never fatal to the others; a worker whose setup raised fails each of its items."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import pytest

from nbv_mj.executor import Job, TaskFailure, WorkerContext, run_tasks


def offset_setup(context: WorkerContext, offset: int, path: str) -> dict:
    return {"offset": offset + int(Path(context.local(path)).read_text()), "own_process": context.own_process,
            "pid": os.getpid()}


def square_task(state: dict, x: int) -> tuple[int, bool, int]:
    if x == 3:
        raise ValueError("three is refused")
    return x * x + state["offset"], state["own_process"], state["pid"]


def failing_setup(context: WorkerContext) -> None:
    raise RuntimeError("no detector here")


def split(results) -> tuple[list, dict]:
    """The results in item order and the failures' reasons by item."""
    failures = {r.item: r.reason for r in results if isinstance(r, TaskFailure)}
    return sorted(r for r in results if not isinstance(r, TaskFailure)), failures


@pytest.fixture()
def job(tmp_path) -> Job:
    data = tmp_path / "offset.txt"
    data.write_text("100")
    return Job(offset_setup, (5, str(data)), square_task, (data,))


def test_in_this_process_and_in_worker_processes_the_same_results(job):
    here = list(run_tasks(job, range(6)))
    pool = list(run_tasks(job, range(6), processes=2))
    (values, failures), (pool_values, pool_failures) = split(here), split(pool)
    assert [v for v, _, _ in values] == [v for v, _, _ in pool_values] == [105, 106, 109, 121, 130]
    assert failures == pool_failures == {3: "ValueError: three is refused"}
    assert {own for _, own, _ in values} == {False} and {pid for _, _, pid in values} == {os.getpid()}
    assert {own for _, own, _ in pool_values} == {True} and os.getpid() not in {pid for _, _, pid in pool_values}
    (failure,) = [r for r in here if isinstance(r, TaskFailure)]
    assert isinstance(failure.error, ValueError) and "square_task" in failure.where


def test_a_worker_whose_setup_raises_fails_each_item_and_the_job_ends():
    out = list(run_tasks(Job(failing_setup, (), square_task), range(3), processes=1))
    assert sorted(r.item for r in out) == [0, 1, 2]
    assert {r.reason for r in out} == {"RuntimeError: no detector here"}
    assert all("failing_setup" in r.where for r in out)
    with pytest.raises(RuntimeError, match="no detector here"):  # in this process: the caller's error
        list(run_tasks(Job(failing_setup, (), square_task), range(3)))


def test_closing_the_results_stops_the_workers(job):
    with contextlib.closing(run_tasks(job, range(50), processes=2)) as results:
        first = next(results)
    assert not isinstance(first, TaskFailure)
    assert list(results) == []  # closed: nothing more comes
    assert list(run_tasks(job, [])) == []


def test_workers_get_the_job_from_a_file_not_their_start_up_pipe(job, monkeypatch):
    """spawn pipes a worker's start-up arguments to it, and a write larger than the pipe waits
    until that worker has imported its modules: a large job (an object set's models) then
    started the pool's workers one after another. The arguments must stay a few bytes."""
    import multiprocessing as mp
    import pickle

    import nbv_mj.executor as executor

    large = Job(offset_setup_ignoring_extra, (*job.setup_args, b"x" * 1_000_000), square_task, job.files)
    spawned_args = []
    spawn = mp.get_context("spawn")

    class RecordingContext:
        def Pool(self, processes, initializer, initargs):  # noqa: N802 - multiprocessing's name
            spawned_args.append(initargs)
            return spawn.Pool(processes, initializer=initializer, initargs=initargs)

    monkeypatch.setattr(executor.mp, "get_context", lambda method: RecordingContext())
    values, failures = split(list(run_tasks(large, range(3), processes=2)))
    assert failures == {} and [v for v, _, _ in values] == [105, 106, 109]
    (initargs,) = spawned_args
    assert len(pickle.dumps(initargs)) < 1000
    assert not Path(initargs[0]).exists()  # the job's file goes with the pool


def offset_setup_ignoring_extra(context: WorkerContext, offset: int, path: str, extra: bytes) -> dict:
    return offset_setup(context, offset, path)
