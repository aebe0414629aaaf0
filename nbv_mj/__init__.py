"""nbv_mj: closed-loop next-best-view planning for target-driven grasping (Breyer et al., IROS 2022)."""

__version__ = "0.1.0"
