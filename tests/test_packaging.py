"""kernels/ and assets/ ship inside the package (nbv_mj.kernels, nbv_mj.assets), never top-level."""

import subprocess
import sys
import zipfile
from pathlib import Path

import nbv_mj.kernels
from nbv_mj.paths import asset_path

ROOT = Path(__file__).resolve().parents[1]


def test_editable_install_maps_kernels_and_assets():
    assert Path(nbv_mj.kernels.__file__).parent == ROOT / "kernels"
    assert asset_path("panda", "panda.xml").is_file()


def test_wheel_contains_kernels_and_assets_inside_the_package(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "-w", str(tmp_path), str(ROOT)], check=True, capture_output=True)
    (wheel,) = tmp_path.glob("nbv_mj-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "nbv_mj/kernels/tsdf.py" in names and "nbv_mj/kernels/information_gain.py" in names
    assert "nbv_mj/assets/panda/panda.xml" in names and "nbv_mj/assets/objects/test/manifest.json" in names
    assert not any(n.startswith(("kernels/", "assets/")) for n in names)
