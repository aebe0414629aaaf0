"""The CLI commands that other tests do not drive (sweep, clutter, scene, objects help), and how
the CLI reports errors and warnings."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import typer
from PIL import Image
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.experiments.results import read_results
from nbv_mj.grasping.checkpoint import save_checkpoint
from nbv_mj.grasping.network import VGNNet
from nbv_mj.paths import asset_path
from nbv_mj.sim.scenes import make_scene
from nbv_mj.workspace import WORKSPACE


def test_sweep_runs_each_value_and_plots(tmp_path):
    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "untrained.pt", VGNNet())
    out = tmp_path / "sweep"
    res = CliRunner().invoke(app, ["sweep", "--protocol", "unfiltered", "--param", "window", "--values", "2,3",
                                   "--policy", "initial-view", "--trials", "1", "--objects", "test", "--out", str(out),
                                   "--checkpoint", str(ckpt)])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["param"] == "window" and set(summary["results"]) == {"2", "3"}
    assert (summary["protocol"], summary["objects"]) == ("unfiltered", "test")
    assert summary["results"]["2"]["acceptance_rate"] == 1.0 and not summary["results"]["2"]["filtered"]
    with Image.open(out / "sweep.png") as png:
        assert png.size[0] > 200 and png.size[1] > 200
    for value in (2, 3):  # one run per value, each with its value in the header and one trial
        header, records = read_results(out / f"window={value}.jsonl")
        assert header["run"]["config"]["window"] == value and [r["trial"] for r in records] == [0]
        row = summary["results"][str(value)]
        assert row["n"] + row["no_motion_plan"] + row["errors"] == 1  # the one trial, counted once


def test_clutter_writes_its_summary(tmp_path):
    out = tmp_path / "clutter.json"
    res = CliRunner().invoke(app, ["clutter", "--rounds", "1", "--threshold", "0.7", "--checkpoint", "shipped",
                                   "--out", str(out)])
    assert res.exit_code == 0, res.output
    summary = json.loads(out.read_text())
    assert summary["config"]["checkpoint"] is None  # 'shipped' names the default weights
    assert {"scene", "rounds", "gsr", "dr", "attempts"} <= set(summary)
    assert summary["rounds"] == 1 and 0.0 <= summary["gsr"] <= 1.0 and 0.0 <= summary["dr"] <= 1.0
    # The summary is the rates of the round written beside it.
    (round_row,) = [json.loads(line) for line in out.with_suffix(".rounds.jsonl").read_text().splitlines()]
    assert round_row["round"] == 0 and summary["attempts"] == round_row["attempts"] >= 1
    assert summary["gsr"] == round_row["successes"] / round_row["attempts"]
    assert summary["dr"] == round_row["removed"] / round_row["initial"]


def test_bad_scene_and_policy_names_fail_cleanly(tmp_path):
    res = CliRunner().invoke(app, ["scene", "--scene", "heap", "--out", str(tmp_path / "s")])
    assert res.exit_code == 2 and "unknown scene" in res.output
    res = CliRunner().invoke(app, ["clutter", "--scene", "heap", "--rounds", "1", "--out", str(tmp_path / "c.json")])
    assert res.exit_code == 2 and "packed or pile" in res.output


def test_a_resume_under_other_library_versions_warns_in_one_line(tmp_path, monkeypatch):
    from nbv_mj.experiments import results

    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "untrained.pt", VGNNet())
    args = ["run", "--protocol", "unfiltered", "--policy", "initial-view", "--trials", "1", "--objects", "test",
            "--checkpoint", str(ckpt), "--out", str(tmp_path / "r.jsonl")]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    assert "warning" not in first.output
    newer = {**results.software_versions(), "warp-lang": "99.0"}
    monkeypatch.setattr(results, "software_versions", lambda: newer)
    again = CliRunner().invoke(app, args)  # every trial is done: a resume that runs nothing
    assert again.exit_code == 0, again.output
    assert "warning: " in again.output and "-> 99.0" in again.output
    assert "UserWarning" not in again.output  # the CLI's one-line form, not Python's report


def _bad_inputs(tmp: Path) -> dict[str, list[str]]:
    """One known-bad invocation per command (an --out under a file for those that take no name)."""
    blocker = tmp / "a_file"
    blocker.write_text("x")
    none = str(tmp / "none")
    return {
        "scene": ["scene", "--scene", "heap", "--out", str(tmp / "scene")],
        "objects": ["objects", "--out", str(blocker / "objects"), "--n-train", "1", "--n-test", "1"],
        "run": ["run", "--robot", "moon", "--out", str(tmp / "r.jsonl")],
        "report": ["report", none, "--out", str(tmp / "report")],
        "compare": ["compare", "trials", none, none],
        "sweep": ["sweep", "--set", "bogus=1", "--out", str(tmp / "sweep")],
        "demo": ["demo", "--set", "bogus=1", "--out", str(tmp / "demo")],
        "datagen": ["datagen", "--scene", "heap", "--out", str(tmp / "data")],
        "train": ["train", "--data", none, "--out", str(tmp / "vgn.pt")],
        "data": ["data", none],
        "calibrate": ["calibrate", "--checkpoint", "nope.pt", "--data", none, "--out", str(tmp / "cal")],
        "clutter": ["clutter", "--checkpoint", "nope.pt", "--out", str(tmp / "clutter.json")],
    }


def test_every_command_reports_bad_input_in_one_line_and_writes_nothing(tmp_path):
    cases = _bad_inputs(tmp_path)
    commands = set(typer.main.get_command(app).commands) - {"version"}  # version takes no input
    assert commands <= set(cases), f"add a bad input for {sorted(commands - set(cases))}"
    for name, args in cases.items():
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 2, (name, res.output, res.exception)
        assert res.output.startswith("error: ") and res.output.strip().count("\n") == 0, (name, res.output)
        assert "Traceback" not in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # validated before writing


FAVOURABLE = str(asset_path("scenes", "generated", "a_favourable.yaml"))  # no VGN folder needed


@pytest.mark.parametrize("kind", ["packed", "pile", FAVOURABLE])
def test_scene_command_writes_json_and_images(kind, tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["scene", "--scene", kind, "--seed", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "scene.json").read_text())
    assert doc["seed"] == 1 and doc["target"] in [o["name"] for o in doc["objects"]]
    lo, hi = np.array(doc["bbox_min"]), np.array(doc["bbox_max"])
    assert np.all(hi > lo) and WORKSPACE.contains((lo + hi) / 2)
    assert len(doc["arm_q"]) == 7
    depth = np.array(Image.open(out / "depth.png"))
    seg = np.array(Image.open(out / "segmentation.png"))
    assert depth.dtype == np.uint16 and depth.shape == (480, 640)
    assert 300 < np.median(depth[depth > 0]) < 1000  # mm: the table 0.5-0.7 m away
    target_label = 1 + [o["name"] for o in doc["objects"]].index(doc["target"])
    assert np.count_nonzero(seg == target_label) >= 100
    assert set(np.unique(seg)) <= set(range(len(doc["objects"]) + 1))


def test_console_script_matches_in_process_scene(tmp_path):
    # A fresh process (the installed nbv-mj entry point) places the same objects at the same
    # poses as this one.
    script = Path(sys.executable).with_name("nbv-mj")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    subprocess.run([str(script), "scene", "--scene", "packed", "--seed", "2", "--out",
                    str(tmp_path / "cli")], check=True, env=env, capture_output=True, timeout=120)
    scene, _ = make_scene("packed", 2)
    written = json.loads((tmp_path / "cli" / "scene.json").read_text())
    assert written["objects"] == scene.to_json()["objects"]
    for name in ("depth.png", "segmentation.png"):
        with Image.open(tmp_path / "cli" / name) as png:
            assert png.size == (640, 480)


def test_scene_command_reports_bad_input_without_a_traceback(tmp_path):
    result = CliRunner().invoke(app, ["scene", "--scene", "heap", "--out", str(tmp_path)])
    assert result.exit_code != 0
    assert "unknown scene 'heap'" in result.output
    assert "Traceback" not in result.output


def test_cli_refuses_an_unknown_protocol(tmp_path):
    out = tmp_path / "r.jsonl"
    res = CliRunner().invoke(app, ["run", "--protocol", "paper", "--out", str(out)])
    assert res.exit_code == 2 and "unknown protocol 'paper'" in res.output and "Traceback" not in res.output
    assert not out.exists()
    res = CliRunner().invoke(app, ["run", "--objects", "vgn:packed/val", "--out", str(out)])
    assert res.exit_code == 2 and "unknown object set 'vgn:packed/val'" in res.output
