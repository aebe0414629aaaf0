"""How the CLI reports errors and warnings: bad names, a resume under other library versions, one
known-bad input per command (one line, exit 2, nothing written)."""

from pathlib import Path

import torch
import typer
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.grasping.checkpoint import save_checkpoint
from nbv_mj.grasping.network import VGNNet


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
        "run": ["run", "--policy", "moon", "--out", str(tmp / "r.jsonl")],
        "robot-run": ["robot-run", "--out", str(tmp / "robot.jsonl")],  # no --host, no --calibration
        "report": ["report", none, "--out", str(tmp / "report")],
        "compare": ["compare", "trials", none, none],
        "sweep": ["sweep", "--set", "bogus=1", "--out", str(tmp / "sweep")],
        "demo": ["demo", "--set", "bogus=1", "--out", str(tmp / "demo")],
        "datagen": ["datagen", "--set", "trial.bogus=1", "--out", str(tmp / "data")],
        "train": ["train", "--data", none, "--out", str(tmp / "vgn.pt")],
        "data": ["data", none],
        "calibrate": ["calibrate", "--checkpoint", "nope.pt", "--data", none, "--out", str(tmp / "cal")],
        "clutter": ["clutter", "--checkpoint", "nope.pt", "--out", str(tmp / "clutter.json")],
        "clutter --set": ["clutter", "--set", "views=two", "--out", str(tmp / "clutter.json")],
        "import-vgn": ["import-vgn", none, "--out", str(tmp / "vgn_authors.pt")],
        "shift-prior": ["shift-prior", "--checkpoint", "nope.pt", "--out", str(tmp / "shifted.pt")],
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


def test_run_keeps_at_most_16_options_and_the_real_arm_has_its_own_command():
    commands = typer.main.get_command(app).commands
    run_options = {p.name for p in commands["run"].params}
    assert len(run_options) <= 16, sorted(run_options)
    arm_only = {"host", "calibration", "bbox", "bbox_file", "arm", "dry_run"}
    assert not arm_only & run_options and arm_only <= {p.name for p in commands["robot-run"].params}


def test_the_training_configs_take_set_through_the_one_engine(tmp_path):
    from nbv_mj.configs import with_overrides
    from nbv_mj.training.clutter import ClutterConfig
    from nbv_mj.training.datagen import DatagenConfig

    config = with_overrides(DatagenConfig(), ["physics.grasp_force=30", "views=1,4", "tsdf_backend=numpy"])
    assert config.physics.grasp_force == 30.0 and config.views == (1, 4) and config.tsdf_backend == "numpy"
    assert with_overrides(ClutterConfig(), ["detection_threshold=0.8"]).detection_threshold == 0.8
    res = CliRunner().invoke(app, ["datagen", "--set", "trial.grip=1", "--out", str(tmp_path / "d")])
    assert res.exit_code == 2 and "unknown parameter 'trial.grip'" in res.output and "trial.close_time" in res.output
    res = CliRunner().invoke(app, ["train", "--data", str(tmp_path), "--set", "lr_schedule=step",
                                   "--out", str(tmp_path / "vgn.pt")])
    assert res.exit_code == 2 and "expected one of ['constant', 'cosine']" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == []
