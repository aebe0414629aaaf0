"""``nbv-mj compare``: results files side by side.

Three comparisons of ``nbv-mj run`` results files:

- :func:`trial_agreement`: do two runs of the same trials agree, trial for trial? Outcome, view
  count and search time are simulated, so a rerun of the same code and libraries reproduces them
  exactly; a redesign that must not change behaviour shows it here.
- :func:`outcome_comparison`: several policies on the same scenes: successes per policy, their
  union and intersection, common update counts and stop reasons, and per pair of policies the
  paired aborts with a sign test.
- :func:`threshold_table`: SR / FR / AR per VGN detection setting, one markdown row per folder
  of a top-view run (``scripts/detection_threshold.sh``).
"""

from __future__ import annotations

import itertools
import json
import math
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from nbv_mj.errors import InputError
from nbv_mj.experiments.results import read_results

AGREEING_KEYS = ("outcome", "views", "search_s")  # what a rerun of the same trials must reproduce


def _records(path: Path) -> list[dict]:
    if not path.is_file():
        raise InputError(f"results file {path} does not exist; give the JSONL of an `nbv-mj run`")
    return read_results(path)[1]


# ------------------------------------------------------------------------ trial for trial

@dataclass(frozen=True)
class Agreement:
    """Two results files of the same trials: how many trials both hold, and those that differ
    as (trial, old record, new record)."""

    old: Path
    new: Path
    common: int
    differ: list[tuple[int, dict, dict]]


def trial_agreement(old: Path, new: Path) -> Agreement:
    """Compare the trials both files hold on outcome, views and search time."""
    a = {int(r["trial"]): r for r in _records(old)}
    b = {int(r["trial"]): r for r in _records(new)}
    common = sorted(a.keys() & b.keys())
    differ = [(t, a[t], b[t]) for t in common if any(a[t].get(k) != b[t].get(k) for k in AGREEING_KEYS)]
    return Agreement(old, new, len(common), differ)


def paired_files(old: Path, new: Path) -> list[tuple[Path, Path]]:
    """(old, new) results files: the two files, or each ``*.jsonl`` under directory ``new`` with
    the file at the same relative path under directory ``old``, which must exist."""
    if old.is_dir() != new.is_dir():
        raise InputError(f"compare two results files or two directories, not {old} and {new}")
    if not new.is_dir():
        return [(old, new)]
    pairs = [(old / p.relative_to(new), p) for p in sorted(new.rglob("*.jsonl"))]
    missing = [str(o) for o, _ in pairs if not o.exists()]
    if missing:
        more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
        raise InputError(f"no results file to compare with at {', '.join(missing[:3])}{more}; give the "
                         "directory of the same run as OLD")
    if not pairs:
        raise InputError(f"no results files (*.jsonl) under {new}")
    return pairs


def _trial_summary(r: dict) -> str:
    search = r.get("search_s")
    search = f"{search:.2f} s" if isinstance(search, (int, float)) else "no search time"
    return f"{r['outcome']} after {r.get('views')} views, {search} ({r.get('reason', '')})"


def agreement_lines(agreement: Agreement) -> list[str]:
    """The count of agreeing trials, then a line per differing trial."""
    agree = agreement.common - len(agreement.differ)
    lines = [f"{agreement.new}: {agree} of {agreement.common} common trials agree with {agreement.old}"]
    lines += [f"  trial {t}: {_trial_summary(a)} -> {_trial_summary(b)}" for t, a, b in agreement.differ]
    return lines


def compare_trials(old: Path, new: Path) -> tuple[str, bool]:
    """The report of :func:`trial_agreement` over every pair of :func:`paired_files`, and
    whether they agree: no trial differs and every pair shares a trial (a run that wrote
    nothing agrees with nothing)."""
    agreements = [trial_agreement(o, n) for o, n in paired_files(old, new)]
    differ = sum(len(a.differ) for a in agreements)
    disjoint = sum(a.common == 0 for a in agreements)
    lines = [line for a in agreements for line in agreement_lines(a)]
    total = f"{differ} trial(s) differ in all" + (f"; {disjoint} pair(s) of files share no trial" if disjoint else "")
    return "\n".join([*lines, total]), differ == 0 and disjoint == 0


# ------------------------------------------------------------------------ policies' outcomes

def sign_test(k: int, m: int) -> float:
    """Two-sided exact sign-test p-value for ``k`` against ``m`` discordant pairs."""
    n = k + m
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(k, m) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def outcome_comparison(files: list[Path]) -> str:
    """Which scenes the policies of ``files`` (one results file each, same scenes and seed)
    succeed on, how their episodes end (numbers in the stop reasons folded to N), and per pair
    the paired aborts on the scenes both decided (neither "no plan"), with the trials where one
    lifted the target and the other aborted."""
    if len(files) < 2:
        raise InputError("compare outcomes needs the results files of two or more policies")
    succeeded: dict[str, set[int]] = {}
    outcomes: dict[str, dict[int, str]] = {}
    lines = []
    for path in files:
        records = _records(path)
        policy = records[0]["policy"] if records else path.stem
        if policy in outcomes:
            raise InputError(f"{path} holds policy {policy} again; give one results file per policy")
        succeeded[policy] = {r["trial"] for r in records if r["outcome"] == "succeeded"}
        outcomes[policy] = {r["trial"]: r["outcome"] for r in records}
        updates = Counter(r.get("updates") for r in records).most_common(3)
        reasons = Counter(re.sub(r"-?[0-9.]+", "N", r.get("reason", "")) for r in records).most_common(3)
        lines.append(f"{policy}: {len(records)} trials, {len(succeeded[policy])} succeeded; "
                     f"updates {updates}; reasons {reasons}")
    everyone = set().union(*succeeded.values())
    lines.append(f"succeeded under some policy: {len(everyone)}; under all: {len(set.intersection(*succeeded.values()))}")
    for policy, trials in succeeded.items():
        others = set().union(*(t for p, t in succeeded.items() if p != policy))
        lines.append(f"only {policy}: {len(trials - others)}")
    for a, b in itertools.combinations(outcomes, 2):
        decided = [t for t in sorted(outcomes[a].keys() & outcomes[b].keys())
                   if "no_motion_plan" not in (outcomes[a][t], outcomes[b][t])]
        a_only = sum(outcomes[a][t] == "aborted" != outcomes[b][t] for t in decided)
        b_only = sum(outcomes[b][t] == "aborted" != outcomes[a][t] for t in decided)
        lines.append(f"paired aborts over {len(decided)} scenes both decided: {a} only {a_only}, "
                     f"{b} only {b_only}, sign test p = {sign_test(a_only, b_only):.2f}")
        for winner, loser in ((a, b), (b, a)):
            trials = [t for t in decided if (outcomes[winner][t], outcomes[loser][t]) == ("succeeded", "aborted")]
            lines.append(f"  {winner} lifted, {loser} aborted: {','.join(map(str, trials)) or '-'}")
    return "\n".join(lines)


# ------------------------------------------------------------------------ detection settings

THRESHOLD_HEADER = ("| quality σ (voxels) | detection threshold | n | SR (%) | FR (%) | AR (%) | no plan |\n"
                    "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")


def detection_settings(config: dict) -> tuple[float, float]:
    """(quality smoothing sigma, detection threshold) of a run's policy config: the nested
    config's ``detection`` section, or the flat config of older headers."""
    detection = config.get("detection")
    if isinstance(detection, dict):
        return float(detection["sigma"]), float(detection["threshold"])
    return float(config["quality_sigma"]), float(config["detection_threshold"])


def threshold_row(folder: Path) -> tuple[float, float, str]:
    """(σ, threshold, markdown row) of one run folder: ``top-view.jsonl`` with its header, for the
    settings, and the ``summary.json`` that ``nbv-mj report`` wrote next to it, for the rates."""
    header, _ = read_results(folder / "top-view.jsonl")
    summary_file = folder / "summary.json"
    if header is None or not summary_file.exists():
        raise InputError(f"{folder} needs top-view.jsonl with its header and summary.json from nbv-mj report")
    try:
        config = header["run"]["config"]
        sigma, threshold = detection_settings(config)
        s = json.loads(summary_file.read_text())["top-view"]
        row = (f"| {sigma:g} | {threshold:g} | {s['n']} | {100 * s['sr']:.1f} | {100 * s['fr']:.1f} | "
               f"{100 * s['ar']:.1f} | {s['no_motion_plan']} |")
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(f"{folder}: its header or summary.json lacks {err}; rerun nbv-mj report on "
                         "top-view.jsonl there") from None
    return sigma, threshold, row


def threshold_table(folders: list[Path]) -> str:
    """The markdown table of :func:`threshold_row` over ``folders``, sorted by σ and threshold
    (read from each run's header, so the folders' names do not matter)."""
    rows = sorted(threshold_row(folder) for folder in folders)
    return "\n".join([THRESHOLD_HEADER, *(line for *_, line in rows)])
