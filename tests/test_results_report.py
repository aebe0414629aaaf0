import json
from dataclasses import asdict

import pytest

from nbv_mj.errors import ConfigError, InputError
from nbv_mj.experiments.report import markdown_table, summarize, write_report
from nbv_mj.experiments.results import ResultsWriter, read_results
from nbv_mj.experiments.runner import RunSpec
from nbv_mj.policies.config import PolicyConfig


def _rec(trial, policy, outcome, views, search, total, update=10.0):
    stages = {s: {"median": update / 5, "max": update} for s in ("tsdf", "vgn", "select", "views", "ig")}
    stages["total"] = {"median": update, "max": 2 * update}
    return {"trial": trial, "policy": policy, "outcome": outcome, "views": views, "search_s": search,
            "total_s": total, "update_ms": stages}


def test_resume_after_a_kill_duplicates_nothing_and_loses_nothing(tmp_path):
    out = tmp_path / "r.jsonl"
    w = ResultsWriter(out, {"policy": "nbv"})
    for t in range(3):
        w.write(_rec(t, "nbv", "succeeded", 1, 1.0, 2.0))
    # A kill in the middle of a write leaves a torn line.
    with open(out, "a") as f:
        f.write('{"trial": 3, "policy": "nb')
    w2 = ResultsWriter(out, {"policy": "nbv"})
    assert w2.done == {0, 1, 2}
    w2.write(_rec(3, "nbv", "failed", 1, 1.0, 2.0))
    header, records = read_results(out)
    assert header["run"] == {"policy": "nbv"}
    assert sorted(r["trial"] for r in records) == [0, 1, 2, 3]
    for line in out.read_text().splitlines():
        json.loads(line)  # every line whole


def test_the_header_records_software_versions_and_a_resume_under_others_warns(tmp_path, monkeypatch):
    import warnings

    from nbv_mj.experiments import results

    out = tmp_path / "r.jsonl"
    ResultsWriter(out, {"policy": "nbv"}).write(_rec(0, "nbv", "succeeded", 1, 1.0, 2.0))
    header, _ = read_results(out)
    assert header["software"] == results.software_versions()
    assert set(header["software"]) == {"python", *results.RECORDED_DISTRIBUTIONS}
    assert header["software"]["mujoco"] not in ("", "not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ResultsWriter(out, {"policy": "nbv"})  # same versions: a silent resume
    newer = {**results.software_versions(), "mujoco": "99.0"}
    monkeypatch.setattr(results, "software_versions", lambda: newer)
    with pytest.warns(UserWarning, match=r"mujoco .* -> 99\.0"):
        w = ResultsWriter(out, {"policy": "nbv"})
    w.write(_rec(1, "nbv", "succeeded", 1, 1.0, 2.0))
    header, records = read_results(out)
    assert header["software"]["mujoco"] != "99.0" and len(records) == 2  # the first header stays


def test_resume_with_another_config_is_refused(tmp_path):
    out = tmp_path / "r.jsonl"
    ResultsWriter(out, {"policy": "nbv", "config": {"window": 12}}).write(_rec(0, "nbv", "succeeded", 1, 1.0, 2.0))
    with pytest.raises(InputError, match="different run config"):
        ResultsWriter(out, {"policy": "nbv", "config": {"window": 8}})
    ResultsWriter(out, {"policy": "nbv", "config": {"window": 8}}, force=True)


def test_an_edited_scene_file_or_new_weights_are_another_run(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("objects: []\n")
    weights = tmp_path / "w.pt"
    weights.write_bytes(b"one")
    spec = RunSpec("nbv", str(scene), None, 0, str(weights), {})
    assert len(spec.scene_sha256) == len(spec.checkpoint_sha256) == 64
    out = tmp_path / "r.jsonl"
    ResultsWriter(out, asdict(spec)).write(_rec(0, "nbv", "succeeded", 1, 1.0, 2.0))
    ResultsWriter(out, asdict(RunSpec("nbv", str(scene), None, 0, str(weights), {})))  # same files: resume
    scene.write_text("objects: [x]\n")
    with pytest.raises(InputError, match="different run config"):
        ResultsWriter(out, asdict(RunSpec("nbv", str(scene), None, 0, str(weights), {})))
    scene.write_text("objects: []\n")
    weights.write_bytes(b"two")
    with pytest.raises(InputError, match="different run config"):
        ResultsWriter(out, asdict(RunSpec("nbv", str(scene), None, 0, str(weights), {})))
    assert RunSpec("nbv", "packed", None, 0, None, {}).checkpoint_sha256  # the shipped weights


def test_report_reproduces_a_hand_computed_table(tmp_path):
    rows = [_rec(0, "nbv", "succeeded", 10, 4.0, 14.0), _rec(1, "nbv", "succeeded", 20, 6.0, 16.0),
            _rec(2, "nbv", "aborted", 30, 8.0, 8.0), _rec(3, "nbv", "failed", 20, 6.0, 18.0),
            _rec(4, "nbv", "no_motion_plan", 5, 1.0, 1.0),
            {"trial": 5, "seed": 9, "policy": "nbv", "outcome": "error", "reason": "ValueError: boom"},
            _rec(0, "top-view", "succeeded", 1, 10.0, 20.0, update=20.0)]
    s = summarize(rows)
    nbv = s["nbv"]
    assert nbv["n"] == 4 and nbv["no_motion_plan"] == 1 and nbv["errors"] == 1  # errors counted apart
    assert (nbv["sr"], nbv["fr"], nbv["ar"]) == (0.5, 0.25, 0.25)
    assert nbv["views_mean"] == 20.0 and abs(nbv["views_std"] - 7.0710678) < 1e-6
    assert nbv["search_s_mean"] == 6.0 and nbv["total_s_mean"] == 14.0
    assert s["top-view"]["update_ms_median"] == 20.0
    table = markdown_table(s)
    assert "| nbv | 4 | 50 | 25 | 25 | 1 | 1 | 20 ± 7 | 6.0 ± 1.4 | 14.0 ± 3.7 | 10.0 |" in table
    out = tmp_path / "results.jsonl"
    out.write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    printed = write_report([out], tmp_path / "report")
    assert printed.splitlines()[-1] == "error: nbv trial 5 (seed 9): ValueError: boom"
    for name in ("summary.json", "table.md", "compute_breakdown.png", "sr_search_time.png"):
        assert (tmp_path / "report" / name).stat().st_size > 0


def test_config_overrides_check_names_and_types():
    c = PolicyConfig().with_overrides(["window=8", "policy_rate=10", "view_thetas_deg=10,20,30"])
    assert c.window == 8 and c.policy_rate == 10.0 and c.view_thetas_deg == (10.0, 20.0, 30.0)
    with pytest.raises(ConfigError, match="unknown parameter"):
        PolicyConfig().with_overrides(["windw=8"])
    with pytest.raises(ConfigError, match="expected int"):
        PolicyConfig().with_overrides(["window=eight"])
    with pytest.raises(ConfigError, match="policy_rate"):
        PolicyConfig().with_overrides(["policy_rate=100"])
    with pytest.raises(ConfigError, match="stopping must be 'paper'"):
        PolicyConfig().with_overrides(["stopping=sometimes"])
