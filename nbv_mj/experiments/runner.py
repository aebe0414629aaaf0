"""``nbv-mj run``: many seeded trials in worker processes, streamed into a resumable JSONL file."""

from __future__ import annotations

import multiprocessing as mp
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tqdm import tqdm

from nbv_mj.errors import ConfigError
from nbv_mj.grasping.checkpoint import default_checkpoint_path
from nbv_mj.paths import file_sha256
from nbv_mj.policies.config import POLICIES, PolicyConfig
from nbv_mj.experiments.results import ResultsWriter


@dataclass(frozen=True)
class RunSpec:
    """What a run is; two files with different specs never mix.

    ``scene_sha256`` and ``checkpoint_sha256`` are filled in from the files, so an edited scene
    YAML or new weights under the same path are a different run, not a resume.
    """

    policy: str
    scene: str
    objects: str | None
    seed: int
    checkpoint: str | None
    config: dict
    scene_sha256: str = field(default="", init=False)
    checkpoint_sha256: str = field(default="", init=False)

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ConfigError(f"unknown policy {self.policy!r}; choose one of {list(POLICIES)}")
        scene_file = Path(self.scene)
        if scene_file.suffix in (".yaml", ".yml") and scene_file.is_file():
            object.__setattr__(self, "scene_sha256", file_sha256(scene_file))
        weights = Path(self.checkpoint) if self.checkpoint else default_checkpoint_path()
        if weights.is_file():
            object.__setattr__(self, "checkpoint_sha256", file_sha256(weights))


_worker: dict = {}


def _init_worker(spec: RunSpec, recordings: dict[int, Path] | None = None) -> None:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from nbv_mj.grasping.detection import VGN

    torch.set_num_threads(1)  # one core per worker process
    _worker["spec"] = spec
    _worker["recordings"] = recordings or {}  # trial -> Rerun file (--record)
    _worker["config"] = PolicyConfig(**_tuples(spec.config))
    _worker["vgn"] = VGN(spec.checkpoint, device=_worker["config"].device)


def _tuples(config: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in config.items()}


def trial_seed(run_seed: int, trial: int) -> int:
    """Scene seed of a trial: every policy sees the same scene for the same trial index."""
    return run_seed * 1_000_003 + trial


def run_trial(trial: int) -> dict:
    """Run one trial in this worker and return its JSONL record."""
    from nbv_mj.experiments.episode import run_episode, stage_summary
    from nbv_mj.sim.scenes import make_scene

    spec: RunSpec = _worker["spec"]
    seed = trial_seed(spec.seed, trial)
    record = {"trial": trial, "seed": seed, "policy": spec.policy, "scene": spec.scene, "config": spec.config}
    scene, models = make_scene(spec.scene, seed, spec.objects)
    with _recorder(trial) as recorder:
        result = run_episode(scene, models, spec.policy, _worker["config"], _worker["vgn"], observer=recorder)
    record.update(target=result.target, outcome=result.outcome, reason=result.reason, views=result.views,
                  updates=result.updates, search_s=round(result.search_s, 4), total_s=round(result.total_s, 4),
                  update_ms=stage_summary(result))
    return record


def _recorder(trial: int):
    """A Rerun recorder for a trial of ``--record-trials``, else a context that yields None."""
    import contextlib

    path = _worker["recordings"].get(trial)
    if path is None:
        return contextlib.nullcontext()
    from nbv_mj.viz.rerun_recorder import RerunRecorder

    return RerunRecorder(path, name=f"trial {trial}")


def run_trials(spec: RunSpec, trials: int, out: Path, workers: int = 1, force: bool = False,
               recordings: dict[int, Path] | None = None) -> Path:
    """Run trials 0..trials-1 that ``out`` does not hold yet; every finished one is on disk at once.

    ``recordings`` maps trials to Rerun files to record them into (``--record``).
    """
    writer = ResultsWriter(out, asdict(spec), force=force)
    todo = [t for t in range(trials) if t not in writer.done]
    done = len(writer.done)
    successes = 0
    bar = tqdm(total=trials, initial=done, desc=f"{spec.policy} on {Path(spec.scene).name}", unit="trial")
    ctx = mp.get_context("spawn")
    pool = ctx.Pool(max(1, workers), initializer=_init_worker, initargs=(spec, recordings))
    try:
        for record in pool.imap_unordered(run_trial, todo):
            writer.write(record)
            done += 1
            successes += record["outcome"] == "succeeded"
            bar.update(1)
            bar.set_postfix(SR=f"{successes / max(1, done - (trials - len(todo))):.2f}")
        pool.close()
    except BaseException:
        pool.terminate()  # finished trials are already on disk; stop the rest now
        raise
    finally:
        pool.join()
        bar.close()
    return out
