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
from pathlib import Path

from _rerun import add_run_command, append_row, check_same_world, done_seeds, fail, read_run, shard

TOOL = "grasp_anatomy"
VERDICTS = ("label: success on the target", "label: success on another object", "label: failure")


def run(args: argparse.Namespace) -> None:
    header, records = read_run(TOOL, args.run_file)
    if header["scene"] != "packed":
        fail(TOOL, f"{args.run_file}: a {header['scene']} run; give a packed one")
    k, n = shard(TOOL, args.shard)
    import torch

    from nbv_mj.experiments.grasp_anatomy import anatomy
    from nbv_mj.grasping.detection import VGN
    from nbv_mj.kernels.warm import warm_up
    from nbv_mj.policies.config import PolicyConfig

    check_same_world(TOOL, header, args.run_file)
    failed = sorted((r for r in records if r.get("outcome") == "failed"), key=lambda r: r["trial"])
    done = done_seeds(args.out)
    torch.set_num_threads(1)
    warm_up()
    config = PolicyConfig.from_dict(header["config"])
    vgn = VGN(header["checkpoint"], device="cpu")
    for record in failed[k::n]:
        if record["seed"] in done:
            continue
        try:
            row = anatomy(record["seed"], header["protocol"], header["policy"], config, vgn, header["objects"])
        except Exception as err:  # noqa: BLE001 - one bad trial never ends the diagnostic
            row = {"seed": record["seed"], "policy": header["policy"], "error": f"{type(err).__name__}: {err}"}
        row.update(trial=record["trial"], recorded_outcome=record["outcome"], recorded_reason=record["reason"])
        append_row(args.out, row)
        print(row["trial"], row.get("outcome"), row.get("reason"), row.get("error", ""), flush=True)


def _rows(path: Path) -> list[dict]:
    try:
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    except (OSError, json.JSONDecodeError) as err:
        fail(TOOL, f"{path}: not a rows file of `grasp_anatomy.py run` ({err})")


def report(args: argparse.Namespace) -> None:
    from nbv_mj.experiments.grasp_anatomy import failure_class, label_verdict

    named: dict[str, list[dict]] = {}  # files of the same name are pooled
    for item in args.rows:
        name, sep, path = item.partition("=")
        if not sep:
            fail(TOOL, f"{item!r}: name each rows file, NAME=ROWS.jsonl")
        named.setdefault(name, []).extend(_rows(Path(path)))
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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    add_run_command(sub)
    p = sub.add_parser("report")
    p.add_argument("rows", nargs="+", help="NAME=ROWS.jsonl")
    p.add_argument("--md", type=Path, required=True)
    p.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    if args.command == "run" and not args.run_file.is_file():
        fail(TOOL, f"{args.run_file}: no such file")
    {"run": run, "report": report}[args.command](args)


if __name__ == "__main__":
    main()
