"""Soak benchmark: many trials through ``nbv-mj run``'s runner, over policies, seeds and object sets.

Usage: ``MUJOCO_GL=egl python bench/bench_soak.py [--json] [--trials N] [--policies P,..]
[--seeds S,..] [--workers W] [--out DIR]``. Every (policy, seed) pair is one run of
``N / (policies x seeds)`` trials through :func:`~nbv_mj.experiments.runner.run_trials`, the
code behind ``nbv-mj run``; even seeds use the generated ``test`` objects, odd seeds VGN's
``vgn:packed/test`` when ``$NBV_MJ_SHARED_OBJECTS/vgn`` exists (else ``test`` as well). The
results files in ``--out`` are resumed, so a killed soak continues where it stopped.

Per run and in total it reports trials/s, error records, outcome counts, crashed runs (a run
that raised instead of finishing) and the worker's resident memory (RSS) after its first
trial, in the middle, after trial 100 and after its last, with the growth from trial 100 to
the last (issue 17's target: <= 5 %).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _common import emit, machine, value  # noqa: E402

from nbv_mj.experiments.results import ERROR, read_results  # noqa: E402
from nbv_mj.experiments.runner import RunSpec, run_trials  # noqa: E402
from nbv_mj.policies.config import POLICIES, PolicyConfig  # noqa: E402
from nbv_mj.sim.object_sets import SHARED_SETS, shared_objects_root  # noqa: E402

VGN_SET = "vgn:packed/test"
RSS_AT = 100  # the trial from which the memory growth is measured


def worker_rss_mb() -> float:
    """Resident memory of the pool's worker processes (MB), summed."""
    total = 0
    for child in mp.active_children():
        try:
            with open(f"/proc/{child.pid}/status") as f:
                total += next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
        except (OSError, StopIteration):
            pass
    return total / 1024


def object_set(seed: int) -> str:
    vgn_there = shared_objects_root().joinpath(*SHARED_SETS[VGN_SET]).is_dir()
    return VGN_SET if seed % 2 and vgn_there else "test"


def soak_run(policy: str, seed: int, trials: int, workers: int, out: Path) -> dict:
    """One run; its counts come from the results file, so a resumed run counts all its trials."""
    objects = object_set(seed)
    path = out / f"{policy}_seed{seed}.jsonl"
    rss: list[float] = []
    crashed, t0 = "", time.perf_counter()
    try:
        tally = run_trials(RunSpec(policy, "packed", objects, seed, None, PolicyConfig().to_dict()), trials, path,
                           workers, on_record=lambda record: rss.append(worker_rss_mb()))
        ran = tally.ran
    except Exception as err:  # noqa: BLE001 - a crashed run is what the soak counts
        crashed, ran = f"{type(err).__name__}: {err}", len(rss)
    wall = time.perf_counter() - t0
    records = read_results(path)[1]
    outcomes = Counter(r["outcome"] for r in records)
    at = lambda i: round(rss[min(i, len(rss) - 1)], 1) if rss else None  # noqa: E731
    growth = (rss[-1] / rss[RSS_AT - 1] - 1.0) if len(rss) > RSS_AT else None
    return {"policy": policy, "seed": seed, "objects": objects, "trials": len(records), "ran_now": ran,
            "trials_per_s": ran / wall if ran else 0.0, "errors": outcomes.get(ERROR, 0),
            "outcomes": dict(sorted(outcomes.items())), "crashed": crashed,
            "rss_mb_first": at(0), "rss_mb_middle": at(len(rss) // 2),
            f"rss_mb_trial{RSS_AT}": at(RSS_AT - 1) if len(rss) >= RSS_AT else None,
            "rss_mb_last": at(len(rss) - 1), f"rss_growth_from_trial{RSS_AT}": growth,
            "error_seeds": [r["seed"] for r in records if r["outcome"] == ERROR][:5]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--trials", type=int, default=2000, help="trials in total")
    parser.add_argument("--policies", default=",".join(POLICIES))
    parser.add_argument("--seeds", default="0,1,2,3")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("out/soak"))
    args = parser.parse_args()
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    per_run = max(1, args.trials // (len(policies) * len(seeds)))
    context = {**machine(), "workers": args.workers, "trials_per_run": per_run}
    rows, t0 = [], time.perf_counter()
    for seed in seeds:  # seed by seed, so a soak stopped early has run every policy alike
        for policy in policies:
            row = soak_run(policy, seed, per_run, args.workers, args.out)
            rows.append(row)
            if not args.json:
                print(f"# {row}", flush=True)
    wall = time.perf_counter() - t0
    trials = sum(r["trials"] for r in rows)
    errors = sum(r["errors"] for r in rows)
    outcomes = sum((Counter(r["outcomes"]) for r in rows), Counter())
    growths = [r[f"rss_growth_from_trial{RSS_AT}"] for r in rows if r[f"rss_growth_from_trial{RSS_AT}"] is not None]
    ran = sum(r["ran_now"] for r in rows)
    results = [value(f"soak_run_{r['policy']}_seed{r['seed']}", r["trials_per_s"], "trial/s", **r, **context)
               for r in rows]
    results += [
        value("soak_trials_per_s", ran / wall if ran else 0.0, "trial/s", ran_now=ran, wall_s=round(wall, 1), **context),
        value("soak_trials", trials, "trials", outcomes=dict(sorted(outcomes.items())), **context),
        value("soak_error_share", errors / max(trials, 1), "ratio", errors=errors, **context),
        value("soak_crashed_runs", sum(bool(r["crashed"]) for r in rows), "runs", runs=len(rows), **context),
        value(f"soak_max_rss_growth_from_trial{RSS_AT}", max(growths) if growths else float("nan"), "ratio",
              runs_measured=len(growths), **context),
    ]
    emit(results, args.json, note_keys=("errors", "trials", "rss_mb_first", "rss_mb_last", "wall_s", "runs"))


if __name__ == "__main__":
    main()
