"""Rerun the failed grasps of `nbv-mj run` files on packed scenes and dissect each one
(nbv_mj/experiments/grasp_anatomy.py); resumable, one JSON row per trial.

  nice -n 10 .venv/bin/python scripts/grasp_anatomy.py run RUN.jsonl ROWS.jsonl [--shard K/N]
  .venv/bin/python scripts/grasp_anatomy.py report NAME=ROWS.jsonl... --md OUT.md --json OUT.json
(rows files given the same NAME are pooled into one table)
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

from _rerun import fail, named_rows, read_run, rerun_trials, run_report_main

TOOL = "grasp_anatomy"
VERDICTS = ("label: success on the target", "label: success on another object", "label: failure")


def run(args: argparse.Namespace) -> None:
    header, records = read_run(TOOL, args.run_file)
    if header["scene"] != "packed":
        fail(TOOL, f"{args.run_file}: a {header['scene']} run; give a packed one")
    from nbv_mj.experiments.grasp_anatomy import anatomy

    rerun_trials(TOOL, args, header, records, "failed", lambda record, config, vgn: anatomy(
        record["seed"], header["protocol"], header["policy"], config, vgn, header["objects"]))


def report(args: argparse.Namespace) -> None:
    from nbv_mj.experiments.grasp_anatomy import failure_class, label_verdict

    named = named_rows(TOOL, args.rows)
    summary, lines = {}, []
    for name, rows in named.items():
        rows = [r for r in rows if "error" not in r]
        reproduced = [r for r in rows if r["outcome"] == "failed"]
        classes = Counter(failure_class(r) for r in reproduced)
        cells = Counter((failure_class(r), label_verdict(r)) for r in reproduced)
        summary[name] = {"rows": len(rows), "reproduced": len(reproduced),
                         "classes": {c: {"count": classes[c], **{v: cells[c, v] for v in VERDICTS if cells[c, v]}}
                                     for c in classes}}
        lines += [f"### {name}: {len(reproduced)} failed grasps reproduced of {len(rows)} rerun", "",
                  "| what went wrong | grasps | " + " | ".join(VERDICTS) + " |",
                  "| --- | ---: |" + " ---: |" * len(VERDICTS)]
        for c, count in classes.most_common():
            lines.append(f"| {c} | {count} | " + " | ".join(str(cells[c, v]) for v in VERDICTS) + " |")
        lines.append("")
    args.md.write_text("\n".join(lines))
    args.json.write_text(json.dumps(summary, indent=1) + "\n")
    print("\n".join(lines))


def main() -> None:
    run_report_main(__doc__, TOOL, run, report)


if __name__ == "__main__":
    main()
