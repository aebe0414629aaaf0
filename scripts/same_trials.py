"""Do two runs of the same trials agree, trial for trial?

Compares each trial's outcome, view count and search time (simulated, so a rerun of the same
code and libraries reproduces them exactly) between two ``nbv-mj run`` results files, or
between every results file under directory NEW and the file at the same relative path under
directory OLD. Prints, per file, how many common trials agree and each trial that does not.

    .venv/bin/python scripts/same_trials.py docs/results/table2 docs/results/rerun_2026-12-17/table2
"""

from __future__ import annotations

import argparse
from pathlib import Path

from nbv_mj.errors import InputError
from nbv_mj.experiments.results import read_results


def _by_trial(path: Path) -> dict[int, dict]:
    return {int(r["trial"]): r for r in read_results(path)[1]}


def _summary(r: dict) -> str:
    return f"{r['outcome']} after {r['views']} views, {r['search_s']:.2f} s ({r['reason']})"


def compare(old: Path, new: Path) -> int:
    """Print the comparison of two results files; return the number of differing trials."""
    a, b = _by_trial(old), _by_trial(new)
    common = sorted(set(a) & set(b))
    differ = [t for t in common if any(a[t][k] != b[t][k] for k in ("outcome", "views", "search_s"))]
    print(f"{new}: {len(common) - len(differ)} of {len(common)} common trials agree with {old}")
    for t in differ:
        print(f"  trial {t}: {_summary(a[t])} -> {_summary(b[t])}")
    return len(differ)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("old", type=Path, help="a results file, or a directory of them")
    parser.add_argument("new", type=Path, help="the same kind as OLD")
    args = parser.parse_args()
    if args.old.is_dir() != args.new.is_dir():
        parser.error("pass two results files or two directories")
    pairs = [(args.old, args.new)] if not args.new.is_dir() else \
        [(args.old / p.relative_to(args.new), p) for p in sorted(args.new.rglob("*.jsonl"))]
    missing = [str(old) for old, _ in pairs if not old.exists()]
    if missing:
        parser.error(f"no results file to compare with at {', '.join(missing)}")
    try:
        differ = sum(compare(old, new) for old, new in pairs)
    except InputError as err:  # a corrupt results file
        parser.error(str(err))
    print(f"{differ} trial(s) differ in all")


if __name__ == "__main__":
    main()
