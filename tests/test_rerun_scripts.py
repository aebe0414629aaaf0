"""The rerun diagnostics' shared loop (scripts/_rerun.py): shard, resume, error rows, refusals."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pytest

from nbv_mj.grasping.checkpoint import default_checkpoint_path
from nbv_mj.paths import file_sha256
from nbv_mj.physics import PhysicsConfig
from nbv_mj.policies.config import PolicyConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import _rerun  # noqa: E402 - a script module, found through the path set above


def _header() -> dict:
    return {"checkpoint": None, "checkpoint_sha256": file_sha256(default_checkpoint_path()),
            "physics_sha256": PhysicsConfig().sha256(), "config": PolicyConfig().to_dict(), "policy": "nbv"}


def _records() -> list[dict]:
    outcomes = ["aborted", "succeeded", "aborted", "aborted", "failed", "aborted"]
    return [{"trial": t, "seed": 100 + t, "outcome": o, "reason": f"reason {t}"} for t, o in enumerate(outcomes)]


def _args(tmp_path: Path, shard: str = "0/1") -> argparse.Namespace:
    return argparse.Namespace(run_file=tmp_path / "run.jsonl", out=tmp_path / "rows.jsonl", shard=shard)


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_the_loop_reruns_one_outcome_by_shard_resumes_and_survives_a_bad_trial(tmp_path):
    seen: list[int] = []

    def diagnose(record: dict, config: PolicyConfig, vgn) -> dict:
        seen.append(record["trial"])
        if record["trial"] == 3:
            raise RuntimeError("a bad scene")
        return {"outcome": "aborted", "threshold": config.detection.threshold}

    args = _args(tmp_path, shard="1/2")  # aborted trials 0, 2, 3, 5: this shard takes 2 and 5
    _rerun.rerun_trials("t", args, _header(), _records(), "aborted", diagnose)
    assert seen == [2, 5]
    _rerun.rerun_trials("t", _args(tmp_path), _header(), _records(), "aborted", diagnose)
    assert seen == [2, 5, 0, 3]  # the rows already written are skipped
    rows = {r["trial"]: r for r in _rows(args.out)}
    assert sorted(rows) == [0, 2, 3, 5]
    assert rows[3]["error"] == "RuntimeError: a bad scene" and "outcome" not in rows[3]
    assert rows[5] == {"outcome": "aborted", "threshold": PolicyConfig().detection.threshold, "seed": 105, "policy": "nbv", "trial": 5,
                       "recorded_outcome": "aborted", "recorded_reason": "reason 5"}


def test_the_loop_refuses_other_physics_and_a_bad_shard(tmp_path, capsys):
    header = {**_header(), "physics_sha256": "0" * 64}
    with pytest.raises(SystemExit):
        _rerun.rerun_trials("t", _args(tmp_path), header, _records(), "aborted", lambda *a: {})
    assert "other physics" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _rerun.rerun_trials("t", _args(tmp_path, shard="2/2"), _header(), _records(), "aborted", lambda *a: {})
    assert "--shard '2/2'" in capsys.readouterr().err
    assert not (tmp_path / "rows.jsonl").exists()


def test_named_rows_pool_files_of_one_name_and_refuse_bad_ones(tmp_path, capsys):
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    a.write_text('{"x": 1}\n')
    b.write_text('{"x": 2}\n\n')
    assert _rerun.named_rows("t", [f"n={a}", f"n={b}", f"m={a}"]) == {"n": [{"x": 1}, {"x": 2}], "m": [{"x": 1}]}
    for bad in (str(a), f"n={tmp_path / 'missing.jsonl'}"):
        with pytest.raises(SystemExit):
            _rerun.named_rows("t", [bad])
    err = capsys.readouterr().err.splitlines()
    assert "NAME=ROWS.jsonl" in err[0] and "missing.jsonl" in err[1] and len(err) == 2
