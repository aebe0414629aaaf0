"""Run datagen scenes, trials and clutter rounds on a Ray cluster (``--ray ADDRESS|auto``).

:func:`imap_unordered` has the shape of the local pools: a setup that runs once per worker
process, then one function call per task, results in completion order. Each worker is an actor
holding one CPU; it lives for the whole job, so its Warp kernels (loaded from the node's kernel
cache), its loaded network and its one torch thread are set up once. The files a job reads
(object meshes, weights, scene files) travel in the object store and are unpacked under the
worker's temp folder, so no path needs to exist on the workers. The results file stays the
driver's: callers write what this yields, as they do for local pools.

Faults: a task whose worker dies is run again on a fresh worker, at most ``MAX_TRIES`` times
in all; a task that raises is yielded as a :class:`TaskFailure` with its reason, never rerun.
A worker that cannot set itself up (no EGL, no package) stops the job with an error naming it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import socket
import tempfile
import warnings
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from nbv_mj.errors import ConfigError, InputError, NbvError

INSTALL_HINT = 'pip install -e ".[cluster]"'
MAX_TRIES = 3  # runs of one task whose worker died, before it is recorded as failed
CONNECT_TIMEOUT_S = 5.0  # the TCP check; Ray's own connect gives up after about 20 s more


class ClusterError(NbvError):
    """The cluster cannot run the job: unreachable, or a worker that cannot set itself up."""


@dataclass(frozen=True)
class TaskFailure:
    """A task that did not give a result: ``reason`` names the error and the worker; ``error``
    is the exception the task raised (None when its worker died ``MAX_TRIES`` times)."""

    item: Any
    reason: str
    error: BaseException | None = None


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


def imap_unordered(address: str, setup: Callable[..., None], setup_args: tuple, work: Callable[[Any], Any],
                   items: Iterable[Any], files: Iterable[Path] = (),
                   max_tries: int = MAX_TRIES) -> Iterator[Any]:
    """``work(item)`` for every item on the cluster's workers; results (or :class:`TaskFailure`)
    in completion order.

    Each worker first unpacks ``files`` and calls ``setup(local_paths, *setup_args)``, where
    ``local_paths`` maps each driver path of ``files`` to its copy on the worker.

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
        job = ray.put((setup, setup_args, pack(files)))
        worker_class = ray.remote(num_cpus=1, max_restarts=0)(_Worker)
        actors = [worker_class.remote(job) for _ in range(min(cpus, len(queue)))]
        idle, pending, lost = list(actors), {}, Counter()
        spares = max_tries * len(actors)  # replacements for workers that died
        while queue or pending:
            while idle and queue:
                actor, item = idle.pop(), queue.popleft()
                pending[actor.run.remote(work, item)] = (actor, item)
            if not pending:
                raise ClusterError(f"--ray {address}: every worker died; see the Ray logs (`ray logs`)")
            (ref,), _ = ray.wait(list(pending), num_returns=1)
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
                    actors.append(worker_class.remote(job))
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

    def __init__(self, job: tuple) -> None:
        setup, setup_args, shipment = job
        check_worker()
        warm_kernels()
        local = unpack(shipment, Path(tempfile.gettempdir()) / "nbv_mj-cluster")
        setup(local, *setup_args)

    def run(self, work: Callable[[Any], Any], item: Any) -> Any:
        return work(item)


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


def warm_kernels() -> None:
    """Load the Warp kernels into this worker from its node's kernel cache, building them first
    where the cache lacks them: under a lock, so a node's workers never race to build them."""
    import fcntl

    import warp as wp

    from nbv_mj.kernels import information_gain, tsdf

    with open(Path(tempfile.gettempdir()) / "nbv_mj-warp.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for module in (tsdf, information_gain):
            wp.load_module(module, device="cpu")


def _one_torch_thread() -> None:
    import torch

    torch.set_num_threads(1)  # one core per worker, as the local pools do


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


# --------------------------------------------------------------------------------- nbv-mj run

_RUN: dict = {}


def object_folder(objects: str) -> tuple[Path, str]:
    """The folder an object set name (or folder) loads from, and its ``@part`` suffix."""
    from nbv_mj.paths import asset_path
    from nbv_mj.sim.object_sets import (
        GENERATED_SETS,
        SEPARATOR,
        SHARED_SETS,
        parse_part,
        shared_objects_root,
    )

    base, part = parse_part(objects)
    suffix = f"{SEPARATOR}{part}" if part else ""
    if base in GENERATED_SETS:
        return asset_path("objects", base), suffix
    if base in SHARED_SETS:
        return shared_objects_root().joinpath(*SHARED_SETS[base]), suffix
    return Path(base).expanduser(), suffix


def _run_inputs(spec) -> tuple[str, Path, str, Path]:
    """The object set a run's scenes are built from (``--objects``, else a scene file's own, else
    ``test``), its folder and ``@part`` suffix, and the weights the workers load."""
    from nbv_mj.grasping.checkpoint import default_checkpoint_path
    from nbv_mj.sim.scenes.yaml_file import load_scene_yaml

    objects = spec.objects
    if objects is None:
        scene_file = spec.scene.endswith((".yaml", ".yml"))
        objects = load_scene_yaml(spec.scene, spec.seed).object_set if scene_file else "test"
    folder, suffix = object_folder(objects)
    return objects, folder.resolve(), suffix, Path(spec.checkpoint or default_checkpoint_path()).resolve()


def map_trials(address: str, spec, trials: list[int]) -> Iterator[dict]:
    """Trial records of ``spec`` (a :class:`~nbv_mj.experiments.runner.RunSpec`) from the
    cluster, in completion order, each as a local worker writes it."""
    from nbv_mj.experiments.protocol import SceneDrawError
    from nbv_mj.experiments.results import ERROR
    from nbv_mj.experiments.runner import trial_seed

    objects, folder, suffix, weights = _run_inputs(spec)
    scene = Path(spec.scene).resolve() if Path(spec.scene).is_file() else None
    files = [folder, weights] + ([scene] if scene else [])
    inputs = (objects, str(folder), suffix, str(weights), str(scene) if scene else None)
    for out in imap_unordered(address, _setup_run, (spec, inputs), _run_trial, trials, files):
        if not isinstance(out, TaskFailure):
            yield out
            continue
        if isinstance(out.error, SceneDrawError):
            raise out.error  # as locally: no scene passes the filter, so no trial can run
        kind, _, message = out.reason.partition(": ")
        yield {"trial": out.item, "seed": trial_seed(spec.seed, out.item), "objects": spec.objects,
               "outcome": ERROR, "reason": out.reason, "error": {"type": kind, "message": message, "where": "ray"}}


class TrialPool:
    """What ``run_trials`` needs of a ``multiprocessing.Pool``, with the trials on the cluster."""

    def __init__(self, address: str, spec) -> None:
        self.address, self.spec, self._records = address, spec, None

    def imap_unordered(self, run_trial: Callable[[int], dict], trials: list[int]) -> Iterator[dict]:
        """The records of ``trials``; ``run_trial`` is the runner's, which each worker calls."""
        self._records = map_trials(self.address, self.spec, trials)
        return self._records

    def close(self) -> None:
        pass

    def terminate(self) -> None:
        if self._records is not None:
            self._records.close()  # the job's workers stop

    def join(self) -> None:
        pass


def _setup_run(local: dict[str, str], spec, inputs: tuple[str, str, str, str, str | None]) -> None:
    """This worker's run: ``spec`` with the object folder, weights and scene file of ``local``."""
    from nbv_mj.experiments import runner

    objects, folder, suffix, weights, scene = inputs
    here = runner.RunSpec(spec.policy, local[scene] if scene else spec.scene, local[folder] + suffix, spec.seed,
                          local[weights], spec.config, spec.protocol)
    runner._init_worker(here)
    _RUN.update(objects=objects, local_objects=here.objects)


def _run_trial(trial: int) -> dict:
    """The runner's record, naming the object set as a local run does (not the copy)."""
    from nbv_mj.experiments import runner

    record = runner.run_trial(trial)
    if record["objects"] == _RUN["local_objects"]:
        record["objects"] = _RUN["objects"]
    return record


# --------------------------------------------------------------------------------- datagen

def map_scenes(address: str, todo: list[int], config, models: list) -> Iterator:
    """Datagen :class:`SceneResult` s from the cluster in completion order. A scene that raises
    is skipped with a warning and a line in ``OUT/failed_scenes.jsonl`` (resume tries it again)."""
    import json

    files = [p for m in models for p in (m.visual_mesh, *m.collision_meshes) if p is not None]
    for out in imap_unordered(address, _setup_datagen, (config, models), _datagen_scene, todo, files):
        if not isinstance(out, TaskFailure):
            yield out
            continue
        warnings.warn(f"datagen scene {out.item} failed on the cluster and is skipped: {out.reason}")
        with open(Path(config.out) / "failed_scenes.jsonl", "a") as f:
            f.write(json.dumps({"scene_id": out.item, "seed": config.seed, "reason": out.reason}) + "\n")


def _localize(model, local: dict[str, str]):
    """``model`` with its mesh paths on this worker."""
    def here(p: Path) -> Path:
        return Path(local[str(Path(p).resolve())])

    return replace(model, visual_mesh=None if model.visual_mesh is None else here(model.visual_mesh),
                   collision_meshes=tuple(here(p) for p in model.collision_meshes))


def _setup_datagen(local: dict[str, str], config, models: list) -> None:
    from nbv_mj.training import datagen

    datagen._init_worker(config, [_localize(m, local) for m in models])


def _datagen_scene(scene_id: int):
    from nbv_mj.training import datagen

    return datagen._work(scene_id)


# --------------------------------------------------------------------------------- clutter

_CLUTTER: dict = {}


def map_rounds(address: str, rounds: list[int], config, models: list) -> Iterator[tuple[int, dict | None]]:
    """``(round, row)`` of clutter rounds from the cluster in completion order (row None: no
    scene for this round's seed, as locally)."""
    from nbv_mj.grasping.checkpoint import default_checkpoint_path

    weights = Path(config.checkpoint or default_checkpoint_path()).resolve()
    files = [weights, *(p for m in models for p in (m.visual_mesh, *m.collision_meshes) if p is not None)]
    for out in imap_unordered(address, _setup_clutter, (config, models, str(weights)), _clutter_round, rounds, files):
        if isinstance(out, TaskFailure):
            warnings.warn(f"clutter round {out.item} failed on the cluster and is skipped: {out.reason}")
            continue
        yield out


def _setup_clutter(local: dict[str, str], config, models: list, weights: str) -> None:
    from nbv_mj.grasping.detection import VGN

    _one_torch_thread()
    here = [_localize(m, local) for m in models]
    _CLUTTER.update(config=config, models=here, vgn=VGN(local[weights]))


def _clutter_round(r: int) -> tuple[int, dict | None]:
    from nbv_mj.training.clutter import clutter_round

    return r, clutter_round(r, _CLUTTER["models"], _CLUTTER["vgn"], _CLUTTER["config"])


def prepare(address: str | None, record: object = None) -> None:
    """Join the cluster of ``--ray`` now, before anything is written: a missing Ray install, a bad
    or unreachable address, or an option that would write on the workers is refused here."""
    if address is None:
        return
    require_ray()
    if record is not None:
        raise ConfigError("--record writes its files where a trial runs; record without --ray")
    connect(address)
