"""Target selection as in the paper: the least visible object (above a minimum pixel count) in
the initial view, and its axis-aligned bounding box in the base frame."""

import numpy as np
import pytest

from nbv_mj.errors import NbvError
from nbv_mj.sim.camera import DepthCamera
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.targets import select_target, visible_pixels

# Seen from the home view (camera above x = 0.31 looking at the workspace centre) the wall
# hides half of "peek" and all of "hidden"; the smaller "open" stands in full view, so only
# the occlusion makes "peek" the least visible object.
SIZES = {"tall": (0.04, 0.12, 0.16), "small": (0.04, 0.04, 0.04), "tiny": (0.025, 0.025, 0.025),
         "medium": (0.05, 0.05, 0.06)}
PLACES = {"wall": ("tall", 0.46, 0.0), "peek": ("medium", 0.52, 0.06),
          "hidden": ("tiny", 0.5, -0.01), "open": ("small", 0.55, -0.1)}


@pytest.fixture(scope="module")
def models(tmp_path_factory, box_model):
    folder = tmp_path_factory.mktemp("objects")
    return {name: box_model(folder, name, size) for name, size in SIZES.items()}


@pytest.fixture(scope="module")
def placed(models, resting_box, hand_scene):
    """``placed(names, yaw=0.0)``: a settled simulation of the named ``PLACES``."""
    def simulation(names, yaw=0.0) -> Simulation:
        objects = tuple(resting_box(n, models[PLACES[n][0]], *PLACES[n][1:], yaw=yaw) for n in names)
        sim = Simulation(hand_scene(objects), models)
        sim.settle()
        return sim

    return simulation


def _counts(sim):
    with DepthCamera(sim.model) as camera:
        return visible_pixels(sim, camera.render_segmentation(sim.data))


def test_picks_the_most_hidden_visible_object(placed):
    sim = placed(PLACES)
    with DepthCamera(sim.model) as camera:
        choice = select_target(sim, camera, min_pixels=100)
    counts = choice.visible_pixels
    assert choice.name == "peek"
    assert counts["hidden"] < 100  # fully hidden: never the target
    assert 100 <= counts["peek"] < min(counts["open"], counts["wall"])
    # Without the wall, "peek" shows far more pixels than "open", and "hidden" becomes visible.
    unoccluded = _counts(placed(["peek", "hidden", "open"]))
    assert unoccluded["peek"] > 1.5 * counts["peek"] and unoccluded["peek"] > counts["open"]
    assert unoccluded["hidden"] >= 100


def test_target_box_is_the_object_aabb_in_the_base_frame(placed):
    sim = placed(["peek", "open"])
    with DepthCamera(sim.model) as camera:
        choice = select_target(sim, camera)
    assert choice.name == "open"  # nothing hides "peek" now, and it is the larger one
    half = np.array(SIZES["small"]) / 2
    centre = np.array([0.55, -0.1, half[2]])
    assert np.allclose(choice.bbox_min, centre - half, atol=1e-3)
    assert np.allclose(choice.bbox_max, centre + half, atol=1e-3)


def test_aabb_of_a_turned_object_grows_with_its_yaw(placed):
    yaw = np.deg2rad(30)
    sim = placed(["peek"], yaw=yaw)
    lo, hi = sim.object_bbox("peek")
    sx, sy, sz = SIZES["medium"]
    half = np.array([abs(np.cos(yaw)) * sx + abs(np.sin(yaw)) * sy,
                     abs(np.sin(yaw)) * sx + abs(np.cos(yaw)) * sy, sz]) / 2
    centre = np.array([0.52, 0.06, sz / 2])
    assert np.allclose(lo, centre - half, atol=1e-3) and np.allclose(hi, centre + half, atol=1e-3)


def test_no_visible_object_is_an_error(placed):
    sim = placed(["wall", "hidden"])
    with DepthCamera(sim.model) as camera, pytest.raises(NbvError, match="min_pixels"):
        select_target(sim, camera, min_pixels=100_000)
