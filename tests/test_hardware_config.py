"""The hardware configuration's validation: the arm, the TCP box inside the workspace, speeds,
the host."""

import pytest

from nbv_mj.errors import ConfigError, InputError
from nbv_mj.geometry import Box
from nbv_mj.hardware import HardwareConfig, SafetyConfig


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="arm"):
        HardwareConfig(host="h", calibration="c", arm="ur5")
    with pytest.raises(InputError, match="TCP safety box"):
        HardwareConfig(host="h", calibration="c",
                       safety=SafetyConfig(tcp_box=Box((0.5, -0.4, 0.0), (0.8, 0.4, 0.7))))
    with pytest.raises(InputError, match="max_linear_speed"):
        SafetyConfig(max_linear_speed=0.0)
    with pytest.raises(InputError, match="empty"):
        HardwareConfig(host=" ", calibration="c")
