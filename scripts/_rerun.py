"""What the rerun diagnostics (scripts/abort_anatomy.py, grasp_anatomy.py, target_graspability.py)
share: reading an `nbv-mj run` file, rerunning its shard of trials of one outcome (the rows already
written are skipped, so a rerun resumes), the check that this checkout runs the file's weights and
physics, and reading the rows back by name."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path


def fail(tool: str, message: str) -> None:
    """One line on stderr, exit status 2."""
    print(f"{tool}: {message}", file=sys.stderr)
    raise SystemExit(2)


def read_run(tool: str, path: Path) -> tuple[dict, list[dict]]:
    """The run header and the trial records of an `nbv-mj run` file."""
    try:
        lines = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    except (OSError, json.JSONDecodeError) as err:
        fail(tool, f"{path}: not a readable nbv-mj run file ({err}); give a run's .jsonl")
    if not lines or "run" not in lines[0]:
        fail(tool, f"{path}: no run header; give an `nbv-mj run` .jsonl")
    return lines[0]["run"], lines[1:]


def shard(tool: str, text: str) -> tuple[int, int]:
    """``K/N`` as ``(K, N)`` with ``0 <= K < N``."""
    try:
        k, n = (int(x) for x in text.split("/"))
        assert 0 <= k < n
    except (ValueError, AssertionError):
        fail(tool, f"--shard {text!r}: use K/N with 0 <= K < N")
    return k, n


def done_seeds(out: Path) -> set[int]:
    """The seeds already in a rows file."""
    if not out.exists():
        return set()
    return {json.loads(line)["seed"] for line in out.read_text().splitlines() if line.strip()}


def check_same_world(tool: str, header: dict, run_file: Path) -> None:
    """Refuse a run made with other weights (at the header's path) or under other physics."""
    from nbv_mj.grasping.checkpoint import default_checkpoint_path
    from nbv_mj.paths import file_sha256
    from nbv_mj.physics import PhysicsConfig

    weights = Path(header["checkpoint"] or default_checkpoint_path())
    if file_sha256(weights) != header["checkpoint_sha256"]:
        fail(tool, f"{weights}: not the weights of {run_file}; rerun with the run's checkpoint")
    if PhysicsConfig().sha256() != header["physics_sha256"]:
        fail(tool, f"{run_file}: run under other physics than this checkout's; use the matching commit")


def rerun_trials(tool: str, args: argparse.Namespace, header: dict, records: list[dict], outcome: str,
                 diagnose: Callable) -> None:
    """Rerun the trials of ``outcome`` in this shard (``args.shard``) that ``args.out`` lacks, in
    trial order: ``diagnose(record, config, vgn)`` makes each one's row. A trial that raises
    gets an error row instead, so one bad trial never ends the diagnostic."""
    k, n = shard(tool, args.shard)
    import torch

    from nbv_mj.grasping.detection import VGN
    from nbv_mj.kernels.warm import warm_up
    from nbv_mj.policies.config import PolicyConfig

    check_same_world(tool, header, args.run_file)
    chosen = sorted((r for r in records if r.get("outcome") == outcome), key=lambda r: r["trial"])[k::n]
    done = done_seeds(args.out)
    torch.set_num_threads(1)
    warm_up()
    config = PolicyConfig.from_dict(header["config"])
    vgn = VGN(header["checkpoint"], device="cpu")
    for record in chosen:
        if record["seed"] in done:
            continue
        try:
            row = diagnose(record, config, vgn)
        except Exception as err:  # noqa: BLE001 - one bad trial never ends the diagnostic
            row = {"error": f"{type(err).__name__}: {err}"}
        row.update(seed=record["seed"], policy=header["policy"], trial=record["trial"],
                   recorded_outcome=record["outcome"], recorded_reason=record["reason"])
        append_row(args.out, row)
        print(row["trial"], row.get("outcome"), row.get("reason", ""), row.get("error", ""), flush=True)


def named_rows(tool: str, items: list[str]) -> dict[str, list[dict]]:
    """``NAME=ROWS.jsonl`` arguments as each name's rows; files given the same name are pooled."""
    named: dict[str, list[dict]] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep:
            fail(tool, f"{item!r}: name each rows file, NAME=ROWS.jsonl")
        try:
            rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
        except (OSError, json.JSONDecodeError) as err:
            fail(tool, f"{path}: not a rows file of `{tool}.py run` ({err})")
        named.setdefault(name, []).extend(rows)
    return named


def append_row(out: Path, row: dict) -> None:
    with out.open("a") as f:
        f.write(json.dumps(row) + "\n")


def add_run_command(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``run RUN.jsonl ROWS.jsonl [--shard K/N]`` subcommand both diagnostics have."""
    r = sub.add_parser("run")
    r.add_argument("run_file", type=Path)
    r.add_argument("out", type=Path)
    r.add_argument("--shard", default="0/1")
    return r


def run_report_main(doc: str, tool: str, run: Callable, report: Callable,
                    run_options: Callable[[argparse.ArgumentParser], None] = lambda parser: None) -> None:
    """The command line of a diagnostic with ``run`` (plus ``run_options``) and a ``report`` of
    ``NAME=ROWS.jsonl`` files into ``--md`` and ``--json``."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run_options(add_run_command(sub))
    p = sub.add_parser("report")
    p.add_argument("rows", nargs="+", help="NAME=ROWS.jsonl")
    p.add_argument("--md", type=Path, required=True)
    p.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    if args.command == "run" and not args.run_file.is_file():
        fail(tool, f"{args.run_file}: no such file")
    {"run": run, "report": report}[args.command](args)
