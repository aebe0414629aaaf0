"""What the rerun diagnostics (scripts/abort_anatomy.py, scripts/grasp_anatomy.py) share: reading
an `nbv-mj run` file, its shard of trials, the rows already written (a rerun resumes), and the
check that this checkout runs the file's weights and physics."""

from __future__ import annotations

import argparse
import json
import sys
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
