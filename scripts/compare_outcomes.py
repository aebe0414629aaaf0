"""Which scenes do the policies succeed on, and how do their episodes end?

Reads ``nbv-mj run`` results files of several policies on the same scenes (same ``--scene``
and ``--seed``) and prints: successes per policy, their union and intersection over trials,
the successes only one policy has, per policy the most common update counts and stop
reasons (numbers in the reasons folded to N), and for each pair of policies the paired aborts:
on the scenes both decided (neither "no plan"), how often each aborted where the other did not,
with the two-sided sign-test p-value of that difference, and the trials where one lifted the
target and the other aborted (to rerun them with ``--only`` in the diagnostic scripts).

    .venv/bin/python scripts/compare_outcomes.py docs/results/table2/*.jsonl
"""

from __future__ import annotations

import argparse
import itertools
import math
import re
from collections import Counter
from pathlib import Path

from nbv_mj.experiments.results import read_results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("files", nargs="+", type=Path, help="results JSONL files, one per policy")
    args = parser.parse_args()
    succeeded: dict[str, set[int]] = {}
    outcomes: dict[str, dict[int, str]] = {}
    for path in args.files:
        _, records = read_results(path)
        policy = records[0]["policy"] if records else path.stem
        succeeded[policy] = {r["trial"] for r in records if r["outcome"] == "succeeded"}
        outcomes[policy] = {r["trial"]: r["outcome"] for r in records}
        updates = Counter(r["updates"] for r in records).most_common(3)
        reasons = Counter(re.sub(r"-?[0-9.]+", "N", r["reason"]) for r in records).most_common(3)
        print(f"{policy}: {len(records)} trials, {len(succeeded[policy])} succeeded; "
              f"updates {updates}; reasons {reasons}")
    everyone = set().union(*succeeded.values())
    print(f"succeeded under some policy: {len(everyone)}; under all: {len(set.intersection(*succeeded.values()))}")
    for policy, trials in succeeded.items():
        others = set().union(*(t for p, t in succeeded.items() if p != policy))
        print(f"only {policy}: {len(trials - others)}")
    for a, b in itertools.combinations(outcomes, 2):
        decided = [t for t in outcomes[a].keys() & outcomes[b].keys()
                   if "no_motion_plan" not in (outcomes[a][t], outcomes[b][t])]
        a_only = sum(outcomes[a][t] == "aborted" != outcomes[b][t] for t in decided)
        b_only = sum(outcomes[b][t] == "aborted" != outcomes[a][t] for t in decided)
        print(f"paired aborts over {len(decided)} scenes both decided: {a} only {a_only}, "
              f"{b} only {b_only}, sign test p = {sign_test(a_only, b_only):.2f}")
        for winner, loser in ((a, b), (b, a)):
            trials = sorted(t for t in decided
                            if (outcomes[winner][t], outcomes[loser][t]) == ("succeeded", "aborted"))
            print(f"  {winner} lifted, {loser} aborted: {','.join(map(str, trials)) or '-'}")


def sign_test(k: int, m: int) -> float:
    """Two-sided exact sign-test p-value for ``k`` against ``m`` discordant pairs."""
    n = k + m
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(k, m) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


if __name__ == "__main__":
    main()
