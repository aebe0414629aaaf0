"""PolicyConfig: Table I defaults, nested configs, ``--set`` overrides and the results round trip."""

import json

import pytest

from nbv_mj.errors import ConfigError
from nbv_mj.grasping.detection import DetectionConfig
from nbv_mj.policies.config import PolicyConfig, SelectionConfig, parameter_names


def test_defaults_are_table_one_and_todays_detection():
    c = PolicyConfig()
    assert (c.tsdf_size, c.tsdf_resolution, c.policy_rate, c.max_updates, c.min_gain, c.window,
            c.quality_threshold) == (0.3, 40, 4.0, 80, 10.0, 12, 0.9)
    assert len(c.view_thetas_deg) * c.view_azimuths == 16
    assert (c.controller.max_linear_velocity, c.controller.control_rate) == (0.05, 30.0)
    assert c.detection == DetectionConfig(threshold=0.6)  # VGN's post-processing, our threshold
    assert c.selection == SelectionConfig() and c.selection.steeper_approaches_deg == (15.0, 30.0)


def test_overrides_reach_nested_fields_and_convert_by_type():
    c = PolicyConfig().with_overrides(["window=8", "view_thetas_deg=10,20,30", "detection.threshold=0.75",
                                       "detection.max_width=none", "detection.max_grasps=3",
                                       "selection.map_collision_depth=0.01", "selection.grasp_on_target=tcp",
                                       "controller.control_rate=60", "policy_rate=40"])
    assert c.window == 8 and c.view_thetas_deg == (10.0, 20.0, 30.0)
    assert (c.detection.threshold, c.detection.max_width, c.detection.max_grasps) == (0.75, None, 3)
    assert c.selection.map_collision_depth == 0.01 and c.selection.grasp_on_target == "tcp"
    assert (c.controller.control_rate, c.policy_rate) == (60.0, 40.0)  # checked together, not one by one
    assert c.detection.nms_window == 5 and PolicyConfig().detection.threshold == 0.6  # the rest untouched
    assert PolicyConfig().with_overrides(["detection.max_grasps=none"]).detection.max_grasps is None


def test_bad_overrides_are_one_line_errors_naming_the_fix():
    for item, match in (("windw=8", "unknown parameter 'windw'; valid: .*detection.threshold"),
                        ("detection.treshold=0.8", "unknown parameter 'detection.treshold'"),
                        ("detection=0.8", "unknown parameter 'detection'"),  # a group, not a value
                        ("window.size=3", "unknown parameter 'window.size'"),
                        ("window=eight", "expected int, like 12"),
                        ("detection.max_width=inf", "expected float, like 0.08"),  # none = no limit
                        ("window", "expects name=value"),
                        ("policy_rate=100", "policy_rate"),
                        ("stopping=sometimes", r"expected one of \['paper', 'reference'\]"),
                        ("detection.nms_window=4", "nms_window")):
        with pytest.raises(ConfigError, match=match) as err:
            PolicyConfig().with_overrides([item])
        assert "\n" not in str(err.value)


def test_literal_modes_are_checked_from_the_annotations():
    with pytest.raises(ConfigError, match=r"stopping must be one of \['paper', 'reference'\], got 'sometimes'"):
        PolicyConfig(stopping="sometimes")
    with pytest.raises(ConfigError, match="grasp_on_target must be one of"):
        SelectionConfig(grasp_on_target="palm")
    with pytest.raises(ConfigError, match="PolicyConfig.detection must be a DetectionConfig"):
        PolicyConfig(detection={"threshold": 0.8})


def test_the_nested_dict_round_trips_through_json():
    c = PolicyConfig().with_overrides(["detection.max_width=none", "selection.steeper_approaches_deg=10",
                                       "stopping=reference"])
    stored = json.loads(json.dumps(c.to_dict()))
    assert stored["detection"]["threshold"] == 0.6 and stored["controller"]["control_rate"] == 30.0
    assert PolicyConfig.from_dict(stored) == c


def test_a_flat_config_of_before_the_nesting_is_refused_by_name():
    with pytest.raises(ConfigError, match=r"no fields \['detection_threshold'"):
        PolicyConfig.from_dict({"window": 12, "detection_threshold": 0.7, "nms_window": 5})


def test_every_parameter_name_can_be_set():
    names = parameter_names()
    assert "detection.sigma" in names and "controller.max_linear_velocity" in names and "window" in names
    assert not any(n in names for n in ("detection", "controller", "selection"))
    defaults = PolicyConfig()
    for name in names:
        value = defaults
        for part in name.split("."):
            value = getattr(value, part)
        raw = ",".join(map(str, value)) if isinstance(value, tuple) else str(value)
        assert defaults.with_overrides([f"{name}={raw}"]) == defaults, name


def test_candidates_use_the_detection_threshold_and_stability_keeps_epsilon():
    config = PolicyConfig().with_overrides(["detection.threshold=0.65"])
    assert config.detection.threshold == 0.65 and config.quality_threshold == 0.9
    assert PolicyConfig().detection.threshold == 0.6  # ours, below VGN's 0.9


def test_thresholds_outside_the_unit_interval_are_refused():
    with pytest.raises(ConfigError, match="threshold"):
        PolicyConfig().with_overrides(["detection.threshold=1.5"])
    with pytest.raises(ConfigError, match="quality_threshold"):
        PolicyConfig().with_overrides(["quality_threshold=0"])


def test_candidates_use_the_configured_nms_window():
    assert PolicyConfig().detection.nms_window == 5
    assert PolicyConfig().with_overrides(["detection.nms_window=1"]).detection.nms_window == 1
    with pytest.raises(ConfigError, match="nms_window"):
        PolicyConfig().with_overrides(["detection.nms_window=4"])


def test_steeper_approach_angles_outside_0_to_90_degrees_are_refused():
    with pytest.raises(ConfigError, match="steeper_approaches_deg"):
        PolicyConfig().with_overrides(["selection.steeper_approaches_deg=15,120"])
    off = PolicyConfig().with_overrides(["selection.steeper_approaches_deg="])
    assert off.selection.steeper_approaches_deg == ()
