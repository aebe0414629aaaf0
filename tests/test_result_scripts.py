"""The result scripts: same_trials.py, threshold_table.py and target_graspability.py."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nbv_mj.experiments.results import ResultsWriter

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _run(script: str, *args: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPTS / script), *map(str, args)], check=False, capture_output=True,
                          text=True)


def _results(path: Path, trials: list[tuple[str, int, float]], config: dict | None = None) -> Path:
    writer = ResultsWriter(path, {"policy": "top-view", "config": config or {}})
    for t, (outcome, views, search) in enumerate(trials):
        writer.write({"trial": t, "outcome": outcome, "views": views, "search_s": search, "reason": "why"})
    return path


def test_same_trials_lists_exactly_the_trials_that_differ(tmp_path):
    old = _results(tmp_path / "old" / "a.jsonl", [("succeeded", 1, 7.0), ("aborted", 1, 7.0), ("failed", 3, 2.0)])
    _results(tmp_path / "new" / "a.jsonl", [("succeeded", 1, 7.0), ("aborted", 2, 7.5), ("aborted", 3, 2.0)])
    out = _run("same_trials.py", tmp_path / "old", tmp_path / "new")
    assert out.returncode == 0, out.stderr
    assert "1 of 3 common trials agree" in out.stdout
    assert "trial 1: aborted after 1 views" in out.stdout and "trial 2: failed after 3 views" in out.stdout
    assert "trial 0" not in out.stdout and "2 trial(s) differ in all" in out.stdout
    same = _run("same_trials.py", old, old)
    assert "3 of 3 common trials agree" in same.stdout and "0 trial(s) differ" in same.stdout


def test_same_trials_refuses_a_file_without_a_counterpart(tmp_path):
    _results(tmp_path / "new" / "b.jsonl", [("succeeded", 1, 7.0)])
    (tmp_path / "old").mkdir()
    out = _run("same_trials.py", tmp_path / "old", tmp_path / "new")
    assert out.returncode == 2 and "no results file to compare with" in out.stderr
    assert "Traceback" not in out.stderr


def test_threshold_table_reads_the_settings_from_each_header_and_sorts_by_them(tmp_path):
    for name, sigma, threshold, sr in (("x", 1.0, 0.9, 0.25), ("y", 0.5, 0.9, 0.5), ("z", 1.0, 0.7, 0.75)):
        folder = tmp_path / name
        _results(folder / "top-view.jsonl", [("succeeded", 1, 7.0)], {"quality_sigma": sigma, "detection_threshold": threshold})
        summary = {"top-view": {"n": 4, "sr": sr, "fr": 0.0, "ar": 1 - sr, "no_motion_plan": 1}}
        (folder / "summary.json").write_text(json.dumps(summary))
    out = _run("threshold_table.py", tmp_path / "x", tmp_path / "y", tmp_path / "z")
    assert out.returncode == 0, out.stderr
    rows = out.stdout.splitlines()[2:]
    assert rows == ["| 0.5 | 0.9 | 4 | 50.0 | 0.0 | 50.0 | 1 |", "| 1 | 0.7 | 4 | 75.0 | 0.0 | 25.0 | 1 |",
                    "| 1 | 0.9 | 4 | 25.0 | 0.0 | 75.0 | 1 |"]


@pytest.mark.parametrize("missing", ["summary.json", "top-view.jsonl"])
def test_threshold_table_names_an_incomplete_folder(tmp_path, missing):
    folder = tmp_path / "q"
    _results(folder / "top-view.jsonl", [("succeeded", 1, 7.0)], {"quality_sigma": 1.0, "detection_threshold": 0.7})
    (folder / "summary.json").write_text("{}")
    (folder / missing).unlink()
    out = _run("threshold_table.py", folder)
    assert out.returncode == 2 and f"{folder} needs top-view.jsonl" in out.stderr
    assert "Traceback" not in out.stderr


def test_roc_auc_counts_ranked_pairs_and_half_of_the_ties():
    sys.path.insert(0, str(SCRIPTS))
    from target_graspability import roc_auc

    assert roc_auc([0.9, 0.8, 0.1], [True, True, False]) == 1.0
    assert roc_auc([0.1, 0.8, 0.9], [True, False, False]) == 0.0
    assert roc_auc([0.5, 0.5, 0.7, 0.2], [True, False, True, False]) == pytest.approx((2 + 0.5 + 1) / 4)
    assert np.isnan(roc_auc([0.3, 0.4], [True, True]))


def test_target_graspability_scores_each_candidate_with_vgn(tmp_path):
    out = tmp_path / "g.json"
    run = subprocess.run([sys.executable, str(SCRIPTS / "target_graspability.py"), "--trials", "1", "--candidates", "12",
                          "--checkpoint", "shipped", "--out", str(out)], capture_output=True, text=True, check=False,
                         env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    assert run.returncode == 0, run.stderr
    summary = json.loads(out.read_text())
    row = summary["rows"][0]
    assert len(row["target_quality"]) == len(row["target_lifted"]) == row["candidates"] == 12
    assert sum(row["target_lifted"]) == row["target_lifts"] <= row["successes"]
    assert len(row["scene_quality"]) == len(row["scene_lifted"]) == 12
    assert all(0.0 <= q <= 1.0 for q in row["target_quality"] + row["scene_quality"])
    assert "VGN's ROC AUC" in run.stdout and 0.0 <= summary["target_share_at_0.7"] <= 1.0
    assert summary["targets_best_candidate_at_0.7_lifts"] <= summary["targets_best_candidate_at_0.7"] <= 1


def test_target_graspability_names_a_missing_checkpoint(tmp_path):
    out = _run("target_graspability.py", "--trials", "1", "--checkpoint", tmp_path / "missing.pt",
               "--out", tmp_path / "g.json")
    assert out.returncode == 2 and "missing.pt" in out.stderr and "is not a file" in out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "g.json").exists()
