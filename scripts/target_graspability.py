"""Could anything have grasped the targets of a run's aborted trials? Rerun each one's scene and
label grasps on its target with the free hand, then with the arm
(nbv_mj/experiments/target_graspability.py); resumable, one JSON row per trial.

  nice -n 10 .venv/bin/python scripts/target_graspability.py run RUN.jsonl ROWS.jsonl [--shard K/N]
      [--candidates 120] [--arm-tries 10]
  .venv/bin/python scripts/target_graspability.py report NAME=ROWS.jsonl... --md OUT.md --json OUT.json
(rows files given the same NAME are pooled)
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import Counter

from _rerun import fail, named_rows, read_run, rerun_trials, run_report_main

TOOL = "target_graspability"


def run(args: argparse.Namespace) -> None:
    header, records = read_run(TOOL, args.run_file)
    if header["protocol"] == "reference":
        fail(TOOL, f"{args.run_file}: a reference run, whose scenes the validity check draws; "
                   "give an unfiltered one (reference aborts: scripts/abort_anatomy.py)")
    if args.candidates < 1 or args.arm_tries < 0:
        fail(TOOL, f"--candidates {args.candidates} / --arm-tries {args.arm_tries}: use >= 1 and >= 0")
    import numpy as np

    from nbv_mj.experiments.target_graspability import episode_record, graspability, posed_scene

    def diagnose(record: dict, config, vgn) -> dict:
        scene, models = posed_scene(header["scene"], header["objects"], record["seed"], record.get("redraws", 0))
        row = graspability(scene, models, record["target"], record["seed"], args.candidates, args.arm_tries)
        row.update(episode_record(header["protocol"], header["scene"], header["objects"], record["seed"],
                                  header["policy"], config, vgn, np.array(row["lift_poses"]).reshape(-1, 4, 4)))
        return {**row, "threshold": config.detection.threshold}

    rerun_trials(TOOL, args, header, records, "aborted", diagnose)


VERDICTS = ("no free-hand grasp lifts it", "free hand only: the arm cannot reach those grasps",
            "free hand only: the arm's grasps fail", "the arm lifts it")


def verdict(row: dict) -> str:
    """What the row says the target allows."""
    if row["free_hand_target_lifts"] == 0:
        return VERDICTS[0]
    if row["arm_target_lifts"]:
        return VERDICTS[3]
    if all(a in ("no_ik", "pregrasp_collision", "motion_refused") for a in row["arm"]):
        return VERDICTS[1]
    return VERDICTS[2]


def arm_lift_quality(row: dict) -> float | None:
    """The final map's smoothed quality at the first grasp the arm lifted the target with."""
    if not row["arm_target_lifts"]:
        return None
    return row["final_map_quality_at_lifts"][row["arm"].index("succeeded")]


def _reached_threshold(row: dict) -> bool:
    """Whether a grasp in the target's box reached the run's detection threshold at some update."""
    best = row["episode_best"]["box"]
    return best is not None and best >= row["threshold"]


def median(values: list[float]) -> float | None:
    return round(float(statistics.median(values)), 3) if values else None


def report(args: argparse.Namespace) -> None:
    named = named_rows(TOOL, args.rows)
    summary, lines = {}, ["| run | aborts | " + " | ".join(VERDICTS) + " | errors |",
                          "| --- | ---: |" + " ---: |" * (len(VERDICTS) + 1)]
    for name, rows in named.items():
        good = [r for r in rows if "error" not in r]
        counts = Counter(verdict(r) for r in good)
        best = [r["episode_best"]["box"] for r in good if r["episode_best"]["box"] is not None]
        liftable = [q for q in map(arm_lift_quality, good) if q is not None]
        summary[name] = {
            "aborts": len(rows), "errors": len(rows) - len(good), **{v: counts[v] for v in VERDICTS},
            "reproduced_aborts": sum(r["outcome"] == "aborted" for r in good),
            "no_target_box_grasp_at_threshold": sum(not _reached_threshold(r) for r in good),
            "median_best_target_box_quality": median(best),
            "median_quality_at_arm_lift": median(liftable),
            "ungraspable_models": dict(Counter(r["model"] for r in good if verdict(r) == VERDICTS[0]).most_common()),
            "models": dict(Counter(r["model"] for r in good).most_common()),
        }
        lines.append(f"| {name} | {len(rows)} | " + " | ".join(str(counts[v]) for v in VERDICTS)
                     + f" | {len(rows) - len(good)} |")
    args.md.write_text("\n".join(lines) + "\n")
    args.json.write_text(json.dumps(summary, indent=1) + "\n")
    print("\n".join(lines))
    print(json.dumps(summary, indent=1))


def _run_options(r: argparse.ArgumentParser) -> None:
    r.add_argument("--candidates", type=int, default=120, help="labelled free-hand grasps per target")
    r.add_argument("--arm-tries", type=int, default=10, help="target-lifting grasps the arm executes, at most")


def main() -> None:
    run_report_main(__doc__, TOOL, run, report, _run_options)


if __name__ == "__main__":
    main()
