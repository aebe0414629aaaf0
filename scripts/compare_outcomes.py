"""Which scenes do the policies succeed on, and how do their episodes end?

Reads ``nbv-mj run`` results files of several policies on the same scenes (same ``--scene``
and ``--seed``) and prints: successes per policy, their union and intersection over trials,
the successes only one policy has, and per policy the most common update counts and stop
reasons (numbers in the reasons folded to N).

    .venv/bin/python scripts/compare_outcomes.py docs/results/table2/*.jsonl
"""

from __future__ import annotations

import argparse
import re
from collections import Counter
from pathlib import Path

from nbv_mj.experiments.results import read_results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("files", nargs="+", type=Path, help="results JSONL files, one per policy")
    args = parser.parse_args()
    succeeded: dict[str, set[int]] = {}
    for path in args.files:
        _, records = read_results(path)
        policy = records[0]["policy"] if records else path.stem
        succeeded[policy] = {r["trial"] for r in records if r["outcome"] == "succeeded"}
        updates = Counter(r["updates"] for r in records).most_common(3)
        reasons = Counter(re.sub(r"-?[0-9.]+", "N", r["reason"]) for r in records).most_common(3)
        print(f"{policy}: {len(records)} trials, {len(succeeded[policy])} succeeded; "
              f"updates {updates}; reasons {reasons}")
    everyone = set().union(*succeeded.values())
    print(f"succeeded under some policy: {len(everyone)}; under all: {len(set.intersection(*succeeded.values()))}")
    for policy, trials in succeeded.items():
        others = set().union(*(t for p, t in succeeded.items() if p != policy))
        print(f"only {policy}: {len(trials - others)}")


if __name__ == "__main__":
    main()
