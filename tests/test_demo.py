"""``nbv-mj demo``: the picture, the video and the Rerun recording of a short episode, and its errors."""

from __future__ import annotations

import sys
from collections import Counter

import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.errors import InputError
from nbv_mj.experiments.demo import run_demo
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.viz.film import FILM_FPS

# Two updates, then the budget stops it; no grasp passes 0.99, so it stops without one whatever the weights.
SHORT = PolicyConfig().with_overrides(["max_updates=2", "detection.threshold=0.99"])


@pytest.fixture(scope="module")
def short_demo(tmp_path_factory):
    """Seed 0 for two updates: it stops without a target grasp above the threshold."""
    pytest.importorskip("rerun")
    out = tmp_path_factory.mktemp("demo")
    line = run_demo(0, out, config=SHORT, record=out / "episode.rrd", protocol="unfiltered")
    return out, line


def test_picture_and_video(short_demo):
    out, line = short_demo
    assert "aborted" in line and "T_max updates" in line
    with Image.open(out / "episode.png") as png:
        assert png.size == (1450, 640)
        assert np.asarray(png.convert("RGB")).std() > 20  # a picture, not a blank canvas
    assert len(list((out / "depth").glob("*.png"))) == 2
    reader = imageio.get_reader(out / "episode.mp4")
    frames = reader.count_frames()
    # 2 updates 0.25 s apart: the tape holds t = 0, 0.1, 0.2 (and 0.3 if the last update ran past it)
    assert reader.get_meta_data()["fps"] == FILM_FPS and 3 <= frames <= 4
    assert reader.get_data(0).shape == (360, 960, 3)


def test_recording_entities(short_demo):
    rr = pytest.importorskip("rerun")
    out, _ = short_demo
    rows = Counter()
    for chunk in rr.chunk.RrdReader(out / "episode.rrd").stream():
        rows[chunk.entity_path] += chunk.num_rows
    updates = 2
    for entity in ("/world/camera/depth", "/world/tsdf", "/world/target/hidden", "/world/grasps",
                   "/world/views", "/world/views/chosen", "/timings/total", "/policy/chosen_gain"):
        assert rows[entity] == updates, (entity, rows[entity])
    assert rows["/world/camera"] == updates + 1  # the pinhole (static) and one pose per update
    assert rows["/world/target/box"] == 1 and rows["/episode/outcome"] == 1
    assert rows["/world/grasp/best_target"] == 1  # shown, since the search stopped without a grasp


def test_unwritable_out_is_refused_before_the_episode(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(InputError, match="not writable"):
        run_demo(0, blocker / "demo", config=SHORT, protocol="unfiltered")


def test_record_without_the_extra_names_the_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    result = CliRunner().invoke(app, ["demo", "--out", str(tmp_path / "demo"), "--record", str(tmp_path / "e.rrd")])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "pip install -e '.[viz]'" in lines[0]
    assert not (tmp_path / "demo" / "depth").exists()  # nothing ran


def test_run_record_trials_are_checked(tmp_path):
    pytest.importorskip("rerun")
    args = ["run", "--trials", "2", "--out", str(tmp_path / "r.jsonl"), "--record", str(tmp_path / "e.rrd")]
    result = CliRunner().invoke(app, args + ["--record-trials", "0,5"])
    assert result.exit_code == 2 and "0..1" in result.output
    assert not (tmp_path / "r.jsonl").exists()


def test_the_default_protocol_poses_the_trial_as_run_does(tmp_path):
    # reference, as `run`: the validity check draws the scene, the authors' 320x240 camera films
    # the wrist (a panel larger than its images); the project's objects keep it off ../shared.
    from nbv_mj.experiments.protocol import DEFAULT_PROTOCOL, policy_config

    assert DEFAULT_PROTOCOL == "reference"
    config = policy_config("reference", ["max_updates=2"])
    line = run_demo(1234, tmp_path / "demo", objects="test", config=config)
    assert line.startswith("nbv seed 1234: ") and "of the validity check" in line
    reader = imageio.get_reader(tmp_path / "demo" / "episode.mp4")
    assert reader.get_data(0).shape == (360, 960, 3)
    assert (tmp_path / "demo" / "episode.png").is_file()
