"""Where the camera goes: the view candidates on the sphere over the target (paper Sec.
III-B.2) and the camera velocity controller (Sec. III-C)."""

from __future__ import annotations

from nbv_mj.planning.controller import ControllerConfig, StallMonitor, camera_twist
from nbv_mj.planning.views import ViewSphere

__all__ = ["ControllerConfig", "StallMonitor", "ViewSphere", "camera_twist"]
