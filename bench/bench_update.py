"""The whole nbv policy update, per stage, on a fixed recorded episode: CPU and CUDA in one run.

Usage: ``MUJOCO_GL=egl python bench/bench_update.py [--device cpu|cuda] [--episode FILE]
[--record] [--seed S] [--repeat N] [--threads T] [--stopping paper|reference] [--json]``.

The episode is what one seeded simulated nbv episode fed its policy: the packed scene of
``--seed`` (default 1, the demo's lifting seed) on the project's objects, the CPU policy with
Table I's parameters and the shipped weights. Its target box, camera mount and first joint
positions, and per update the depth frame (float32, exact), the camera pose and the joint
positions, are recorded once into ``--episode`` (default
``out/bench/update_episode_seed<S>_<first 12 hex of the shipped weights' sha256>.npz``, recorded
when missing or with ``--record``; recording needs MuJoCo rendering, replaying does not).

Each pass activates a fresh nbv policy on the recorded box and calls ``update`` on every
recorded frame in order, whatever it decides (the views dropped after a stall in the recording
stay candidates). The first pass is a warm-up (Warp compiles, cuDNN picks its kernels); the
other ``--repeat`` passes give the samples. The CPU path (``torch.set_num_threads(T)``, the
runner's 1 by default) is always measured, first, as the baseline; ``--device cuda`` then
measures the same episode with the TSDF, the gain, the hand check and VGN on the GPU.

Reported per device: ``update_total`` and each stage of the policy's ``StageTimer`` (``tsdf``,
``vgn``, ``select``, ``ig``; a stage's samples are the updates that ran it), as the median with
``p95_ms`` (the total also with ``cpu_median_ms``, the process CPU time); with the paper's stop
rule (the recorded one) ``update_replay_matches_recording``, the share of updates where the CPU
replay decided as the episode did; with CUDA ``update_ratio_cpu_over_cuda`` and
``update_decisions_agree``, the share of updates where CUDA decided as the CPU did (the same
action, goal and grasp voxel). On a GPU the launches are asynchronous: the fusion kernel's time
shows in ``vgn`` (whose input check waits for it), and ``total`` ends once the last result
reached the host.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _common import emit, machine, timing, value  # noqa: E402

from nbv_mj.errors import InputError  # noqa: E402
from nbv_mj.grasping.checkpoint import default_checkpoint_path  # noqa: E402
from nbv_mj.grasping.detection import VGN  # noqa: E402
from nbv_mj.paths import file_sha256  # noqa: E402
from nbv_mj.policies.config import PolicyConfig  # noqa: E402
from nbv_mj.policies.loop import robot_only_ik  # noqa: E402
from nbv_mj.policies.policy import NextBestViewPolicy  # noqa: E402
from nbv_mj.testing.recorded_episode import RecordedEpisode, decision_key, record_episode  # noqa: E402

NOTES = ("device", "threads", "samples", "p95_ms", "cpu_median_ms", "target_ms", "updates")
STAGES = ("tsdf", "vgn", "select", "ig", "total")


def replay(episode: RecordedEpisode, device: str, passes: int,
           stopping: str) -> tuple[list[dict], list[float], list[tuple]]:
    """Per-update stage timings and process CPU ms of ``passes`` timed passes (after one
    warm-up), and the first pass's decisions."""
    policy = NextBestViewPolicy(PolicyConfig(device=device, stopping=stopping), VGN(None, device), robot_only_ik())
    timings, cpu, decisions = [], [], []
    for n in range(passes + 1):
        episode.activate(policy)
        for frame, q in episode.frames:
            c = time.process_time()
            decision = policy.update(frame, q)
            if n == 0:
                decisions.append(decision_key(decision))
            else:
                timings.append(decision.timings)
                cpu.append((time.process_time() - c) * 1e3)
    return timings, cpu, decisions


def agreement(a: list[tuple], b: list[tuple]) -> float:
    """The share of updates with the same decision in both lists."""
    return sum(x == y for x, y in zip(a, b)) / max(len(a), len(b))


def p95(samples: list[float]) -> float:
    return float(np.percentile(samples, 95))


def stage_results(timings: list[dict], cpu: list[float], ctx: dict) -> list[dict]:
    """One result per stage; the total's also carries the median process CPU time, which other
    jobs on a shared machine disturb less than the wall clock."""
    results = []
    for stage in STAGES:
        samples = [t[stage] for t in timings if stage in t]
        if samples:
            target = ctx.pop("target_ms", None) if stage == "total" else None
            extra = {} if target is None else {"target_ms": target}
            results.append(timing(f"update_{stage}", samples, cpu if stage == "total" else None,
                                  p95_ms=p95(samples), **extra, **ctx))
    return results


def default_episode(seed: int) -> Path:
    """The cached episode of ``seed``, named for the shipped weights that record it: new weights
    decide otherwise, so their episode is recorded afresh instead of replaying to mismatches."""
    return Path("out/bench") / f"update_episode_seed{seed}_{file_sha256(default_checkpoint_path())[:12]}.npz"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", choices=["cpu", "cuda"],
                        help="cpu, or cuda (measured after the cpu baseline)")
    parser.add_argument("--episode", type=Path, help="recorded episode .npz (default out/bench/...)")
    parser.add_argument("--record", action="store_true", help="record the episode again (needs MuJoCo rendering)")
    parser.add_argument("--seed", type=int, default=1, help="packed scene seed of the recorded episode")
    parser.add_argument("--repeat", type=int, default=5, help="timed passes over the episode")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (the runner's 1)")
    parser.add_argument("--stopping", default="paper", choices=["paper", "reference"], help="the stop rule")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    args = parser.parse_args()
    if args.repeat < 1 or args.threads < 1:
        parser.error("--repeat and --threads must be >= 1")
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: torch finds no CUDA device; use --device cpu")
    path = args.episode or default_episode(args.seed)
    try:
        if args.record or not path.is_file():
            record_episode(args.seed).save(path)
        episode = RecordedEpisode.load(path)
    except InputError as exc:
        sys.exit(f"error: --episode {exc}")

    torch.set_num_threads(args.threads)
    context = {**machine(), "torch": torch.__version__, "episode": str(path), "recorded": episode.description,
               "stopping": args.stopping}
    updates = len(episode.frames)
    cpu_timings, cpu_process, cpu_decisions = replay(episode, "cpu", args.repeat, args.stopping)
    results = stage_results(cpu_timings, cpu_process, {"device": "cpu", "threads": args.threads, "updates": updates})
    if args.stopping == "paper":  # the rule the episode was recorded with: the replay must decide as it did
        results.append(value("update_replay_matches_recording", agreement(cpu_decisions, episode.decisions),
                             "share", device="cpu", updates=updates))
    if args.device == "cuda":
        gpu_timings, gpu_process, gpu_decisions = replay(episode, "cuda", args.repeat, args.stopping)
        name = torch.cuda.get_device_name()
        results += stage_results(gpu_timings, gpu_process, {"device": name, "updates": updates, "target_ms": 2.0})
        median = {key: statistics.median(t["total"] for t in ts) for key, ts in (("cpu", cpu_timings),
                                                                               ("cuda", gpu_timings))}
        results.append(value("update_ratio_cpu_over_cuda", median["cpu"] / median["cuda"], "x", device=name))
        results.append(value("update_decisions_agree", agreement(cpu_decisions, gpu_decisions), "share",
                             device=name, updates=updates))
    for r in results:
        r.update({k: v for k, v in context.items() if k not in r})
    emit(results, args.json, NOTES)


if __name__ == "__main__":
    main()
