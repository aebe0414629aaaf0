"""``nbv-mj sweep`` (experiments/sweep.py): one run per value, its summary and plot."""

import json

import torch
from PIL import Image
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.experiments.results import read_results
from nbv_mj.grasping.checkpoint import save_checkpoint
from nbv_mj.grasping.network import VGNNet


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
