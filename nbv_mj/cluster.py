"""The Ray side of :mod:`nbv_mj.executor`: a job's tasks on a Ray cluster (``--ray ADDRESS|auto``).

:func:`imap_unordered` runs an executor :class:`~nbv_mj.executor.Job` as the local pool does:
the job's setup once per worker process, then one task call per item, results in completion
order. Each worker is an actor
holding one CPU; it lives for the whole job, so its Warp kernels (loaded from the node's kernel
cache), its loaded network and its one torch thread are set up once. The files a job reads
(object meshes, weights, scene files) travel in the object store and are unpacked under the
worker's temp folder, so no path needs to exist on the workers. The results file stays the
driver's: callers write what this yields, as they do for local pools.

Faults: a task whose worker dies is run again on a fresh worker, at most ``MAX_TRIES`` times
in all; a task that raises is yielded as a :class:`~nbv_mj.executor.TaskFailure` with its
reason, never rerun.
A worker that cannot set itself up (no EGL, no package) stops the job with an error naming it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import socket
import tempfile
from collections import Counter, deque
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from nbv_mj.errors import ConfigError, InputError, NbvError
from nbv_mj.jobs import Job, TaskFailure, WorkerContext, run_item, start_worker

INSTALL_HINT = 'pip install -e ".[cluster]"'
MAX_TRIES = 3  # runs of one task whose worker died, before it is recorded as failed
CONNECT_TIMEOUT_S = 5.0  # the TCP check; Ray's own connect gives up after about 20 s more


class ClusterError(NbvError):
    """The cluster cannot run the job: unreachable, or a worker that cannot set itself up."""


# --------------------------------------------------------------------------------- driver


def require_ray():
    """The ``ray`` module, or a one-line error naming the install command."""
    try:
        import ray
    except ImportError:
        raise InputError(f"--ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def check_address(address: str) -> None:
    """Refuse a malformed or unreachable ``HOST:PORT`` within ``CONNECT_TIMEOUT_S``; ``auto``
    (the cluster started on this machine) is checked by Ray itself."""
    if address == "auto":
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        raise InputError(f"--ray {address!r}: expected HOST:PORT of the head (e.g. 10.0.0.1:6379) or auto")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise ClusterError(f"--ray {address}: cannot reach the Ray head ({err}); start it with "
                           "`ray start --head` there (docs/cluster.md) or fix the address") from None


def connect(address: str) -> bool:
    """Join the cluster at ``address``; True if this call connected (and should disconnect)."""
    ray = require_ray()
    if ray.is_initialized():
        return False
    check_address(address)
    env = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    try:
        with _quiet_stderr():  # Ray's C++ client logs each retry: the error below is the one line
            ray.init(address=address, runtime_env={"env_vars": env}, log_to_driver=False,
                     logging_level="ERROR", configure_logging=True)
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise ClusterError(f"--ray {address}: cannot join the cluster ({_first_line(err)}); start one "
                           "with `ray start --head` (docs/cluster.md)") from None
    return True


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Send this process's file descriptor 2 (C++ libraries log there) to /dev/null meanwhile."""
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def pack(paths: Iterable[Path]) -> dict[str, dict[str, bytes]]:
    """The bytes of each file or folder (recursively) in ``paths``, by its path on the driver."""
    shipment = {}
    for path in {Path(p).resolve() for p in paths}:
        if path.is_dir():
            shipment[str(path)] = {str(f.relative_to(path)): f.read_bytes()
                                   for f in sorted(path.rglob("*")) if f.is_file()}
        elif path.is_file():
            shipment[str(path)] = {"": path.read_bytes()}
        else:
            raise InputError(f"{path} does not exist; it is needed on the cluster's workers")
    return shipment


def unpack(shipment: dict[str, dict[str, bytes]], root: Path) -> dict[str, str]:
    """Write a :func:`pack` shipment under ``root``; returns driver path -> local path.

    Each entry lands in a folder named by its content hash, so workers of one node share it
    and a changed file never reuses a stale copy."""
    local = {}
    for source, files in shipment.items():
        digest = hashlib.sha256()
        for rel, data in sorted(files.items()):
            digest.update(rel.encode() + b"\0" + hashlib.sha256(data).digest())
        folder = root / digest.hexdigest()[:16]
        for rel, data in files.items():
            target = folder / (rel or Path(source).name)
            if not target.is_file() or target.stat().st_size != len(data):
                target.parent.mkdir(parents=True, exist_ok=True)
                part = target.with_name(f".{target.name}.{os.getpid()}")
                part.write_bytes(data)
                part.replace(target)  # atomic: a worker beside this one never reads half a file
        local[source] = str(folder if "" not in files else folder / Path(source).name)
    return local


def imap_unordered(address: str, job: Job, items: Iterable[Any], max_tries: int = MAX_TRIES) -> Iterator[Any]:
    """``job``'s task for every item on the cluster's workers; results (or :class:`TaskFailure`)
    in completion order.

    Each worker first unpacks the job's files and sets itself up for the job, its
    :class:`~nbv_mj.executor.WorkerContext` naming its copies of those files.

    Raises:
        ClusterError: unreachable cluster, no CPUs, a worker that cannot set itself up, or
            every worker lost.
    """
    ray = require_ray()
    from ray.exceptions import (
        NodeDiedError,
        OutOfMemoryError,
        RayActorError,
        RayError,
        RayTaskError,
        WorkerCrashedError,
    )

    worker_lost = (RayActorError, WorkerCrashedError, OutOfMemoryError, NodeDiedError)

    queue = deque(items)
    if not queue:
        return
    joined = connect(address)
    actors: list = []
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if cpus < 1:
            raise ClusterError(f"--ray {address}: the cluster has no CPUs for workers; start workers "
                               "with `ray start --address HEAD:PORT` (docs/cluster.md)")
        shipped = ray.put((job, pack(job.files)))
        worker_class = ray.remote(num_cpus=1, max_restarts=0)(_Worker)
        actors = [worker_class.remote(shipped) for _ in range(min(cpus, len(queue)))]
        idle, pending, lost = list(actors), {}, Counter()
        spares = max_tries * len(actors)  # replacements for workers that died
        while queue or pending:
            while idle and queue:
                actor, item = idle.pop(), queue.popleft()
                pending[actor.run.remote(item)] = (actor, item)
            if not pending:
                raise ClusterError(f"--ray {address}: every worker died; see the Ray logs (`ray logs`)")
            ready: list = []
            while not ready:  # a timeout returns to Python, so a Ctrl-C is seen within 0.5 s
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            (ref,) = ready
            actor, item = pending.pop(ref)
            try:
                result = ray.get(ref)
            except worker_lost as err:
                if getattr(err, "actor_init_failed", False):
                    raise ClusterError(f"--ray {address}: {_setup_reason(err)}") from None
                ray.kill(actor)
                actors.remove(actor)
                if spares > 0:  # a fresh worker in its place, where the cluster has room
                    spares -= 1
                    actors.append(worker_class.remote(shipped))
                    idle.append(actors[-1])
                lost[item] += 1
                if lost[item] < max_tries:
                    queue.appendleft(item)
                else:
                    yield TaskFailure(item, f"WorkerDied: its worker died {lost[item]} times "
                                            f"({_first_line(err)})")
                continue
            except RayTaskError as err:
                idle.append(actor)
                cause = err.cause if isinstance(err.cause, BaseException) else None
                yield TaskFailure(item, _task_reason(err, cause), cause)
                continue
            except RayError as err:  # e.g. its runtime environment failed to set up
                raise ClusterError(f"--ray {address}: a task could not run: {_first_line(err)}") from None
            idle.append(actor)
            yield result
    finally:
        for actor in actors:
            ray.kill(actor)  # stop what still runs: Ctrl-C or an error ends the job's work too
        if joined:
            ray.shutdown()


def _first_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return lines[0] if lines else type(err).__name__


def _task_reason(err: Exception, cause: BaseException | None) -> str:
    if cause is None:
        return _first_line(err)
    return f"{type(cause).__name__}: {cause}"


def _setup_reason(err: Exception) -> str:
    """Which worker failed its setup and the last error line (Ray's text holds a traceback)."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(err))  # Ray colours the task name
    where = re.search(r"pid=(\d+), ip=([\w.:-]+)", text)
    lines = [line.strip() for line in text.splitlines() if "Error" in line and "creation task" not in line]
    reason = lines[-1] if lines else _first_line(err)
    own = f"{ClusterError.__module__}.{ClusterError.__name__}: "
    if reason.startswith(own):  # check_worker's error names the worker and the fix already
        return reason.removeprefix(own)
    worker = f"the worker pid {where[1]} on {where[2]}" if where else "a worker"
    missing = "ModuleNotFoundError" in reason or "ImportError" in reason
    return f"{worker} cannot set up: {reason}" + (f"; install nbv_mj there ({INSTALL_HINT})" if missing else "")


class _Worker:
    """One worker process of a job: sets up once, then runs tasks."""

    def __init__(self, shipped: tuple[Job, dict[str, dict[str, bytes]]]) -> None:
        job, shipment = shipped
        check_worker()
        copies = unpack(shipment, Path(tempfile.gettempdir()) / "nbv_mj-cluster")
        start_worker(job, WorkerContext(copies))

    def run(self, item: Any) -> Any:
        return run_item(item)


def check_worker() -> None:
    """Fail this worker's setup with its host name if MuJoCo cannot render headless here."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    where = f"worker {socket.gethostname()} (pid {os.getpid()})"
    try:
        import mujoco

        context = mujoco.GLContext(8, 8)
        context.make_current()
        context.free()
    except Exception as err:  # noqa: BLE001 - any failure here means no headless rendering
        raise ClusterError(f"{where} cannot render with MuJoCo (MUJOCO_GL={os.environ['MUJOCO_GL']}: "
                           f"{type(err).__name__}: {err}); install EGL there (e.g. libegl1)") from None


_LOCAL_TOKEN: dict[str, str] = {}


@contextlib.contextmanager
def local_cluster(cpus: int = 2, timeout: float = 60.0) -> Iterator[str]:
    """A Ray head on 127.0.0.1 with ``cpus`` worker slots, for tests and benches; its address.

    It runs with its own token (Ray's token authentication) and is stopped on exit: the head,
    started with ``--block``, stops the processes it started; what is left of its process
    group is killed.
    """
    import secrets
    import signal
    import subprocess
    import sys
    import time

    require_ray()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # One token per process: Ray's driver reads it once, so every local cluster here shares it.
    before = os.environ.get("RAY_AUTH_TOKEN")
    os.environ["RAY_AUTH_TOKEN"] = _LOCAL_TOKEN.setdefault("token", secrets.token_hex(32))
    head = subprocess.Popen([str(Path(sys.executable).with_name("ray")), "start", "--head", "--block",
                             "--node-ip-address", "127.0.0.1", "--port", str(port), "--num-cpus", str(cpus),
                             "--include-dashboard", "false", "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        end = time.monotonic() + timeout
        while True:
            if head.poll() is not None or time.monotonic() > end:
                raise ClusterError("the local Ray head did not start (see /tmp/ray/session_latest/logs)")
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        time.sleep(2.0)  # the raylet registers just after the GCS opens its port
        yield f"127.0.0.1:{port}"
    finally:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pass
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)
        if before is None:
            os.environ.pop("RAY_AUTH_TOKEN", None)
        else:
            os.environ["RAY_AUTH_TOKEN"] = before


def prepare(address: str | None, record: object = None) -> None:
    """Join the cluster of ``--ray`` now, before anything is written: a missing Ray install, a bad
    or unreachable address, or an option that would write on the workers is refused here."""
    if address is None:
        return
    require_ray()
    if record is not None:
        raise ConfigError("--record writes its files where a trial runs; record without --ray")
    connect(address)
