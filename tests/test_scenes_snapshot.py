"""``nbv-mj scene`` (sim/scenes/snapshot.py): a scene's JSON, depth and segmentation images, the
same from the installed console script as in process."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from nbv_mj.cli import app
from nbv_mj.paths import asset_path
from nbv_mj.sim.scenes import make_scene
from nbv_mj.workspace import WORKSPACE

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
