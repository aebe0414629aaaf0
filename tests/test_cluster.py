"""``--ray``: datagen, trials and clutter rounds on a local Ray cluster (head on 127.0.0.1 with two
worker processes) give what a local run gives; faults and bad input (issue 20). Skipped where
Ray is not installed, except the check that ``--ray`` then names the install command."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.executor import Job, TaskFailure, WorkerContext, run_tasks
from nbv_mj.training.datagen import run_datagen
from nbv_mj.training.dataset import read_shard, shard_paths


def test_ray_option_without_ray_names_the_install_command(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails as if not installed
    res = CliRunner().invoke(app, ["datagen", "--ray", "auto", "--grasps", "1", "--out", str(tmp_path / "d")])
    assert res.exit_code == 2
    assert res.output.strip().count("\n") == 0 and 'pip install -e ".[cluster]"' in res.output
    assert not (tmp_path / "d").exists()


@pytest.fixture(scope="session")
def cluster():
    """A Ray head on 127.0.0.1 with two CPUs (two worker processes), joined once by this
    process for the whole session (xdist may interleave other modules' tests, which would end a
    module-scoped one); its address.

    Ray cannot safely shut its driver down and start it again in one process: its worker.io
    thread may touch the freed core worker and segfault in ``_raylet.so`` (ray-project/ray#31145),
    which killed this module's xdist worker twice. So the tests share one driver session, the
    ``run_tasks`` calls find it joined and leave it be, and a test that needs a driver of its
    own runs it in a subprocess."""
    pytest.importorskip("ray")
    import ray

    from nbv_mj.cluster import connect, local_cluster

    with local_cluster(cpus=2) as address:
        connect(address)
        try:
            yield address
        finally:
            ray.shutdown()


def _scenes(out: Path) -> dict[int, dict[str, np.ndarray]]:
    """Each scene's TSDF and grasps of a dataset folder, by scene id."""
    scenes = {}
    for path in shard_paths(out):
        data = read_shard(path)
        for i, scene_id in enumerate(data["scene_id"].tolist()):
            mine = data["grasp_scene"] == i
            scenes[scene_id] = {"tsdf": data["tsdf_values"][i], "label": data["grasp_label"][mine],
                                "position": data["grasp_position"][mine]}
    return scenes


def _of_cluster(pid: str, address: str) -> bool:
    """Whether process ``pid`` descends from the raylet of the cluster at ``address``: the other
    xdist process runs a cluster of its own, whose busy workers are not this test's. The raylet
    names the head by the host's address, so only the port is compared."""
    mark = re.compile(rb"--gcs-address=[^\x00]*:" + address.rsplit(":", 1)[1].encode() + rb"\x00")
    for _ in range(6):
        pid = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1]  # the parent
        if int(pid) <= 1:
            return False
        if mark.search(Path(f"/proc/{pid}/cmdline").read_bytes()):
            return True
    return False


def _busy_worker(address: str, timeout: float = 60.0, stop: threading.Event | None = None) -> int | None:
    """The pid of the first worker of the cluster at ``address`` seen running a task (its title
    ``ray::_Worker.run``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not (stop and stop.is_set()):
        for pid in os.listdir("/proc"):
            try:
                if (Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::_Worker.run")
                        and _of_cluster(pid, address)):
                    return int(pid)
            except (OSError, ValueError, IndexError):
                continue
        time.sleep(0.02)
    return None


@contextmanager
def _killing_a_busy_worker(address: str) -> Iterator[list[int]]:
    """While the block runs, SIGKILL the first Ray worker seen running a task; yields the killed pids.

    The kill follows the sighting at once: these tasks last a fraction of a second, and the run
    kills a worker itself once the queue is empty. A worker that exits before the kill is passed
    over. The watcher stops with the block, so it cannot kill a later test's worker."""
    killed: list[int] = []
    stop = threading.Event()

    def kill() -> None:
        while not killed and (pid := _busy_worker(address, stop=stop)) is not None:
            try:
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            except ProcessLookupError:
                continue

    thread = threading.Thread(target=kill, daemon=True)
    thread.start()
    try:
        yield killed
    finally:
        stop.set()
        thread.join(timeout=5)


def test_datagen_on_the_cluster_matches_local_despite_a_killed_worker(cluster, datagen_config, tmp_path):
    local = run_datagen(datagen_config(tmp_path / "local", grasps=24))
    with _killing_a_busy_worker(cluster) as killed:
        remote = run_datagen(datagen_config(tmp_path / "ray", grasps=24, ray=cluster))
    assert killed, "no worker was killed"
    assert remote["scenes"] == local["scenes"] == 4 and remote["grasps"] == local["grasps"]
    a, b = _scenes(tmp_path / "local"), _scenes(tmp_path / "ray")
    assert sorted(b) == sorted(a) == [0, 1, 2, 3]  # every scene once
    for scene_id in a:
        for key in a[scene_id]:
            assert np.array_equal(a[scene_id][key], b[scene_id][key]), (scene_id, key)
    again = run_datagen(datagen_config(tmp_path / "ray", grasps=24, ray=cluster))  # resume: nothing left
    assert again["scenes"] == 0 and again["scenes_done_before"] == 4


def test_a_worker_without_the_code_is_a_clear_error_naming_it(cluster):
    from nbv_mj.cluster import ClusterError

    # The workers cannot import this test module, as a worker without nbv_mj cannot import it.
    with pytest.raises(ClusterError, match=r"the worker pid \d+ on .* cannot set up: ModuleNotFoundError"):
        list(run_tasks(Job(_nothing, (), _double), range(4), ray=cluster))


@pytest.fixture()
def by_value():
    """Ship this module's functions to the workers by value (they cannot import it)."""
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def _double(state: None, x: int) -> int:
    if x == 3:
        raise ValueError("three is refused")
    return 2 * x


def _nothing(context: WorkerContext) -> None:
    pass


def _read_offset(context: WorkerContext, path: str) -> tuple[int, bool]:
    return int(Path(context.local(path)).read_text()), context.own_process


def _offset_square(state: tuple[int, bool], x: int) -> tuple[int, bool]:
    if x == 3:
        raise ValueError("three is refused")
    offset, own_process = state
    return x * x + offset, own_process


def test_the_executor_on_the_cluster_gives_what_local_workers_give(cluster, by_value, tmp_path):
    data = tmp_path / "offset.txt"
    data.write_text("100")  # a file the job reads: on the cluster, the worker's copy of it
    job = Job(_read_offset, (str(data),), _offset_square, (data,))

    def split(results: list) -> tuple[list, dict]:
        failures = {r.item: r.reason for r in results if isinstance(r, TaskFailure)}
        return sorted(r for r in results if not isinstance(r, TaskFailure)), failures

    local = split(list(run_tasks(job, range(8), processes=2)))
    remote = split(list(run_tasks(job, range(8), ray=cluster)))
    assert remote == local
    assert local == ([(100, True), (101, True), (104, True), (116, True), (125, True), (136, True), (149, True)],
                     {3: "ValueError: three is refused"})


def test_a_task_that_raises_is_a_failure_with_its_reason_and_runs_once(cluster, by_value):
    out = list(run_tasks(Job(_nothing, (), _double), range(6), ray=cluster))
    failures = [o for o in out if isinstance(o, TaskFailure)]
    assert sorted(o for o in out if not isinstance(o, TaskFailure)) == [0, 2, 4, 8, 10]
    assert len(failures) == 1 and failures[0].item == 3 and failures[0].reason == "ValueError: three is refused"


def _crash_on_two(state: None, x: int) -> int:
    if x == 2:
        os._exit(1)  # the worker process dies, as on a segfault
    return x


def test_a_task_that_kills_its_worker_every_time_fails_after_bounded_tries(cluster, by_value):
    from nbv_mj.cluster import MAX_TRIES

    out = list(run_tasks(Job(_nothing, (), _crash_on_two), range(5), ray=cluster))
    assert sorted(o for o in out if not isinstance(o, TaskFailure)) == [0, 1, 3, 4]
    (failure,) = [o for o in out if isinstance(o, TaskFailure)]
    assert failure.item == 2 and failure.reason.startswith(f"WorkerDied: its worker died {MAX_TRIES} times")


# A driver whose workers cannot render: its own Ray session, so its own process (see `cluster`).
_NO_EGL_DRIVER = """
import sys, time
import ray
from nbv_mj.cluster import ClusterError
from nbv_mj.executor import Job, run_tasks

def setup(context):
    pass

def double(state, x):
    return 2 * x

ray.init(address=sys.argv[1], runtime_env={"env_vars": {"MUJOCO_GL": "no-such-backend"}}, logging_level="ERROR")
start = time.monotonic()
try:
    list(run_tasks(Job(setup, (), double), range(4), ray=sys.argv[1]))
except ClusterError as err:
    print(f"{time.monotonic() - start:.1f} {err}")
"""


def test_a_worker_without_egl_is_a_clear_error_naming_it(cluster):
    import subprocess

    done = subprocess.run([sys.executable, "-c", _NO_EGL_DRIVER, cluster], capture_output=True, text=True,
                          timeout=120)
    seconds, _, message = done.stdout.strip().partition(" ")
    assert re.search(r"worker \S+ \(pid \d+\) cannot render with MuJoCo.*install EGL", message), done
    assert float(seconds) < 60


def test_an_unreachable_address_is_one_line_within_30_s(tmp_path):
    import subprocess

    pytest.importorskip("ray")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed once the socket is

    def datagen(address: str) -> subprocess.CompletedProcess:
        # Its own process: this one may hold the module's cluster session, which --ray would reuse.
        return subprocess.run([str(Path(sys.executable).with_name("nbv-mj")), "datagen", "--ray", address,
                               "--grasps", "1", "--out", str(tmp_path / "d")], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, timeout=60)

    start = time.monotonic()
    res = datagen(f"127.0.0.1:{port}")
    assert time.monotonic() - start < 30
    assert res.returncode == 2 and "cannot reach the Ray head" in res.stdout
    assert res.stdout.strip().count("\n") == 0, res.stdout
    res = datagen("nonsense")
    assert res.returncode == 2 and "HOST:PORT" in res.stdout


def test_clutter_rounds_on_the_cluster_match_local(cluster, tmp_path):
    from nbv_mj.training.clutter import ClutterConfig, run_clutter

    config = ClutterConfig(rounds=2, detection_threshold=0.7)
    local = run_clutter(config, tmp_path / "local.json")
    remote = run_clutter(config, tmp_path / "ray.json", cluster)
    assert remote == local

    def rows(name: str) -> dict:
        lines = (tmp_path / f"{name}.rounds.jsonl").read_text().splitlines()
        return {row["round"]: row for row in map(json.loads, lines)}

    assert rows("ray") == rows("local") and len(rows("ray")) == 2


TIMINGS = ("search_s", "total_s", "update_ms")  # wall clock: the only fields that differ by machine


def test_trials_on_the_cluster_match_local_and_survive_a_killed_worker(cluster, tmp_path):
    from nbv_mj.experiments.protocol import policy_config
    from nbv_mj.experiments.results import read_results
    from nbv_mj.experiments.runner import RunSpec, run_trials

    fast = ["max_updates=4", "window=3", "policy_rate=8.0"]
    spec = RunSpec("initial-view", "packed", "test", 7, None, policy_config("unfiltered", fast).to_dict(),
                   "unfiltered")
    run_trials(spec, 4, tmp_path / "local.jsonl", workers=1)
    with _killing_a_busy_worker(cluster) as killed:
        tally = run_trials(spec, 4, tmp_path / "ray.jsonl", ray=cluster)
    assert killed, "no worker was killed"
    assert tally.ran == 4

    def records(name: str) -> dict[int, dict]:
        lines = [json.loads(line) for line in (tmp_path / name).read_text().splitlines()]
        trials = [r for r in lines if "trial" in r]
        assert len(trials) == len({r["trial"] for r in trials}), "a trial is in the file twice"
        return {r["trial"]: {k: v for k, v in r.items() if k not in TIMINGS} for r in trials}

    assert records("ray.jsonl") == records("local.jsonl") and sorted(records("ray.jsonl")) == [0, 1, 2, 3]
    assert run_trials(spec, 4, tmp_path / "ray.jsonl", ray=cluster).ran == 0  # resume: all there
    _, kept = read_results(tmp_path / "ray.jsonl")
    assert sorted(r["trial"] for r in kept) == [0, 1, 2, 3]


def test_ctrl_c_on_the_driver_leaves_a_resumable_dataset(cluster, box_set, tmp_path):
    import subprocess

    from nbv_mj.training.datagen import DatagenConfig

    out = tmp_path / "ray"
    # 96 scenes in shards of 32: once the first shard is written the driver is in its result loop
    # (a busy worker alone may still be another test's, and the driver still starting), and 64
    # scenes are left to interrupt.
    cli = [str(Path(sys.executable).with_name("nbv-mj")), "datagen", "--objects", str(box_set), "--grasps", "576",
           "--grasps-per-scene", "6", "--seed", "3", "--out", str(out), "--ray", cluster]
    # SIGINT at its default in the driver, as in a terminal: a suite started in the background
    # (`nohup ... &`) runs with SIGINT ignored, which its children would inherit.
    driver = subprocess.Popen(cli, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                              preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    end = time.monotonic() + 60.0
    while not any(out.glob("shard_*.npz")) and driver.poll() is None and time.monotonic() < end:
        time.sleep(0.02)
    assert driver.poll() is None and any(out.glob("shard_*.npz")), "the run ended before its first shard"
    driver.send_signal(signal.SIGINT)
    stdout, stderr = driver.communicate(timeout=60)
    assert driver.returncode == 0, stderr
    assert "'interrupted': True" in stdout
    resumed = subprocess.run(cli, capture_output=True, text=True, timeout=120, check=False)
    assert resumed.returncode == 0, resumed.stderr
    run_datagen(DatagenConfig(objects=str(box_set), grasps=576, grasps_per_scene=6, seed=3, workers=1,
                              out=str(tmp_path / "local"), progress=False))
    a, b = _scenes(tmp_path / "local"), _scenes(out)
    assert sorted(b) == sorted(a) == list(range(96))
    assert all(np.array_equal(a[i][k], b[i][k]) for i in a for k in a[i])


def test_record_with_ray_is_refused_before_anything_is_written(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "run.jsonl"
    res = CliRunner().invoke(app, ["run", "--policy", "initial-view", "--objects", "test", "--protocol", "unfiltered",
                                   "--trials", "1", "--out", str(out), "--ray", "auto",
                                   "--record", str(tmp_path / "t.rrd")])
    assert res.exit_code == 2 and "record without --ray" in res.output and not out.exists()


def test_a_scene_file_run_on_the_cluster_names_its_files_as_locally(cluster, tmp_path):
    from nbv_mj.experiments.protocol import policy_config
    from nbv_mj.experiments.results import read_results
    from nbv_mj.experiments.runner import RunSpec, run_trials
    from nbv_mj.paths import asset_path
    from nbv_mj.sim.object_sets import shared_objects_root

    if not (shared_objects_root() / "vgn").is_dir():
        pytest.skip("VGN's objects are not in the shared folder")
    scene = str(asset_path("scenes", "a_favourable.yaml"))  # names its own set, vgn:packed/test
    config = policy_config("unfiltered", ["max_updates=2", "window=2", "policy_rate=8.0"]).to_dict()
    spec = RunSpec("initial-view", scene, None, 3, None, config, "unfiltered")
    run_trials(spec, 1, tmp_path / "local.jsonl")
    run_trials(spec, 1, tmp_path / "ray.jsonl", ray=cluster)

    def record(name: str) -> dict:
        (line,) = read_results(tmp_path / name)[1]  # with the run's scene from the header
        return {k: v for k, v in line.items() if k not in TIMINGS}

    assert record("ray.jsonl") == record("local.jsonl")
    assert record("ray.jsonl")["objects"] == "vgn:packed/test" and record("ray.jsonl")["scene"] == scene


def test_sweep_through_the_cli_on_the_cluster(cluster, tmp_path):
    import ray

    out = tmp_path / "sweep"
    res = CliRunner().invoke(app, ["sweep", "--param", "window", "--values", "2", "--policy", "initial-view",
                                   "--protocol", "unfiltered", "--objects", "test", "--trials", "2",
                                   "--set", "max_updates=2", "--out", str(out), "--ray", cluster])
    assert ray.is_initialized()  # the CLI found the module's session joined and left it be
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in (out / "window=2.jsonl").read_text().splitlines()]
    assert sorted(r["trial"] for r in lines if "trial" in r) == [0, 1]
    assert json.loads((out / "sweep.json").read_text())["results"]["2"]["n"] == 2
