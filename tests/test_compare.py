"""``nbv-mj compare``: trials, outcomes and thresholds, on small hand-made results files."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.errors import InputError
from nbv_mj.experiments.compare import detection_settings, outcome_comparison, sign_test, trial_agreement
from nbv_mj.experiments.results import ResultsWriter


def _results(path: Path, trials: list[tuple[str, int, float]], policy: str = "top-view",
             config: dict | None = None) -> Path:
    writer = ResultsWriter(path, {"policy": policy, "config": config or {}})
    for t, (outcome, views, search) in enumerate(trials):
        writer.write({"trial": t, "seed": t, "outcome": outcome, "views": views, "updates": views,
                      "search_s": search, "reason": f"why {views}"})
    return path


def _compare(*args) -> tuple[int, str]:
    res = CliRunner().invoke(app, ["compare", *map(str, args)])
    return res.exit_code, res.output


def test_trials_lists_exactly_the_trials_that_differ_and_exits_1(tmp_path):
    old = _results(tmp_path / "old" / "a.jsonl", [("succeeded", 1, 7.0), ("aborted", 1, 7.0), ("failed", 3, 2.0)])
    _results(tmp_path / "new" / "a.jsonl", [("succeeded", 1, 7.0), ("aborted", 2, 7.5), ("aborted", 3, 2.0)])
    code, out = _compare("trials", tmp_path / "old", tmp_path / "new")
    assert code == 1, out
    assert "1 of 3 common trials agree" in out
    assert "trial 1: aborted after 1 views, 7.00 s (why 1) -> aborted after 2 views, 7.50 s" in out
    assert "trial 2: failed after 3 views" in out and "trial 0" not in out
    assert out.strip().endswith("2 trial(s) differ in all")
    code, same = _compare("trials", old, old)
    assert code == 0 and "3 of 3 common trials agree" in same and "0 trial(s) differ" in same


def test_trials_compare_only_the_common_trials_and_ignore_timing_noise(tmp_path):
    old = _results(tmp_path / "old.jsonl", [("succeeded", 1, 7.0), ("aborted", 1, 7.0)])
    new = _results(tmp_path / "new.jsonl", [("succeeded", 1, 7.0)])
    with open(new, "a") as f:  # wall-clock update times differ between reruns; they do not count
        f.write(json.dumps({"trial": 5, "seed": 5, "outcome": "failed", "reason": "r", "views": 2, "search_s": 1.0,
                            "update_ms": {"total": {"median": 3.0, "max": 4.0}}}) + "\n")
    agreement = trial_agreement(old, new)
    assert agreement.common == 1 and agreement.differ == []
    assert _compare("trials", old, new)[0] == 0


def test_trials_of_a_run_that_wrote_nothing_do_not_agree(tmp_path):
    old = _results(tmp_path / "old.jsonl", [("succeeded", 1, 7.0)])
    empty = tmp_path / "new.jsonl"
    empty.write_text("")  # a run that crashed before its first trial
    code, out = _compare("trials", old, empty)
    assert code == 1 and "0 of 0 common trials agree" in out and "1 pair(s) of files share no trial" in out


def test_trials_refuse_a_file_without_a_counterpart_in_one_line(tmp_path):
    _results(tmp_path / "new" / "b.jsonl", [("succeeded", 1, 7.0)])
    (tmp_path / "old").mkdir()
    code, out = _compare("trials", tmp_path / "old", tmp_path / "new")
    assert code == 2 and "no results file to compare with" in out and str(tmp_path / "old" / "b.jsonl") in out
    assert out.strip().count("\n") == 0 and "Traceback" not in out
    code, out = _compare("trials", tmp_path / "old", tmp_path / "new" / "b.jsonl")
    assert code == 2 and "two results files or two directories" in out


def test_outcomes_count_successes_and_paired_aborts(tmp_path):
    a = _results(tmp_path / "a.jsonl", [("succeeded", 1, 1.0), ("aborted", 1, 1.0), ("aborted", 1, 1.0),
                                        ("no_motion_plan", 1, 1.0), ("aborted", 2, 1.0)], policy="top-view")
    b = _results(tmp_path / "b.jsonl", [("succeeded", 3, 1.0), ("succeeded", 3, 1.0), ("aborted", 3, 1.0),
                                        ("aborted", 3, 1.0), ("failed", 3, 1.0)], policy="nbv")
    lines = outcome_comparison([a, b]).splitlines()
    assert lines[0] == "top-view: 5 trials, 1 succeeded; updates [(1, 4), (2, 1)]; reasons [('why N', 5)]"
    assert lines[1].startswith("nbv: 5 trials, 2 succeeded")
    assert lines[2] == "succeeded under some policy: 2; under all: 1"
    assert lines[3:5] == ["only top-view: 0", "only nbv: 1"]
    # trial 3 is "no plan" for top-view: 4 decided; top-view alone aborts 1 and 4, nbv alone none
    assert lines[5] == "paired aborts over 4 scenes both decided: top-view only 2, nbv only 0, sign test p = 0.50"
    assert lines[6:] == ["  top-view lifted, nbv aborted: -", "  nbv lifted, top-view aborted: 1"]
    code, out = _compare("outcomes", a, b)
    assert code == 0 and out.strip() == "\n".join(lines)


def test_outcomes_need_two_distinct_policies(tmp_path):
    a = _results(tmp_path / "a.jsonl", [("succeeded", 1, 1.0)])
    with pytest.raises(InputError, match="two or more policies"):
        outcome_comparison([a])
    code, out = _compare("outcomes", a, a)
    assert code == 2 and "holds policy top-view again" in out and "Traceback" not in out


def test_sign_test_is_the_exact_two_sided_binomial():
    assert sign_test(0, 0) == 1.0
    assert sign_test(0, 5) == pytest.approx(2 / 32)
    assert sign_test(13, 10) == sign_test(10, 13) == pytest.approx(0.6776, abs=1e-4)
    assert sign_test(3, 3) == 1.0


def test_thresholds_read_the_settings_from_each_header_and_sort_by_them(tmp_path):
    configs = {"x": {"quality_sigma": 1.0, "detection_threshold": 0.9},
               "y": {"detection": {"sigma": 0.5, "threshold": 0.9}, "quality_threshold": 0.8},  # nested
               "z": {"quality_sigma": 1.0, "detection_threshold": 0.7}}
    for (name, config), sr in zip(configs.items(), (0.25, 0.5, 0.75)):
        _results(tmp_path / name / "top-view.jsonl", [("succeeded", 1, 7.0)], config=config)
        summary = {"top-view": {"n": 4, "sr": sr, "fr": 0.0, "ar": 1 - sr, "no_motion_plan": 1}}
        (tmp_path / name / "summary.json").write_text(json.dumps(summary))
    code, out = _compare("thresholds", tmp_path / "x", tmp_path / "y", tmp_path / "z")
    assert code == 0, out
    assert out.splitlines()[2:] == ["| 0.5 | 0.9 | 4 | 50.0 | 0.0 | 50.0 | 1 |", "| 1 | 0.7 | 4 | 75.0 | 0.0 | 25.0 | 1 |",
                                    "| 1 | 0.9 | 4 | 25.0 | 0.0 | 75.0 | 1 |"]


@pytest.mark.parametrize("missing", ["summary.json", "top-view.jsonl"])
def test_thresholds_name_an_incomplete_folder(tmp_path, missing):
    folder = tmp_path / "q"
    _results(folder / "top-view.jsonl", [("succeeded", 1, 7.0)], config={"quality_sigma": 1.0, "detection_threshold": 0.7})
    (folder / "summary.json").write_text("{}")
    (folder / missing).unlink()
    code, out = _compare("thresholds", folder)
    assert code == 2 and f"{folder} needs top-view.jsonl" in out and "Traceback" not in out


def test_thresholds_name_a_header_without_the_settings(tmp_path):
    folder = tmp_path / "q"
    _results(folder / "top-view.jsonl", [("succeeded", 1, 7.0)], config={"window": 12})
    (folder / "summary.json").write_text(json.dumps({"top-view": {"n": 1, "sr": 1, "fr": 0, "ar": 0, "no_motion_plan": 0}}))
    code, out = _compare("thresholds", folder)
    assert code == 2 and "lacks 'quality_sigma'" in out and out.strip().count("\n") == 0


def test_detection_settings_of_flat_and_nested_configs():
    from dataclasses import replace

    from nbv_mj.grasping.detection import DetectionConfig
    from nbv_mj.policies.config import PolicyConfig

    assert detection_settings({"quality_sigma": 0.5, "detection_threshold": 0.8}) == (0.5, 0.8)
    nested = replace(PolicyConfig(), detection=DetectionConfig(sigma=0.5, threshold=0.75))
    assert detection_settings(nested.to_dict()) == (0.5, 0.75)
    with pytest.raises(KeyError):
        detection_settings({"window": 12})
