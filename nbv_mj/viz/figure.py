"""``episode.png``: the scene render with the episode drawn on it, the wrist depth and the curves.

Sim-free: it takes an RGB render and the function that projects base-frame points onto it, so
the same picture can be drawn over any camera image.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from nbv_mj.viz.episode_log import EpisodeLog
from nbv_mj.viz.shapes import box_edges, gripper_outline

Projector = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
AXIS_TICK = 0.04  # m: the drawn length of each camera pose's optical axis


def plot_episode_figure(log: EpisodeLog, scene_rgb: np.ndarray, project: Projector, path: Path,
                        title: str) -> None:
    """Draw and save the picture (about 1300 x 620 px)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(14.5, 6.4), dpi=100)
    grid = fig.add_gridspec(2, 3, width_ratios=[2.6, 1, 1], height_ratios=[1, 1.2])
    _draw_scene(fig.add_subplot(grid[:, 0]), log, scene_rgb, project)
    for k, (depth, name) in enumerate([(log.first_depth, "first"), (log.last_depth, "last")]):
        ax = fig.add_subplot(grid[0, 1 + k])
        if depth is not None:
            shown = np.where(depth > 0, depth, np.nan)
            ax.imshow(shown, cmap="magma_r", vmin=0.2, vmax=1.0)
        ax.set_title(f"wrist depth, {name} update", fontsize=9)
        ax.axis("off")
    _draw_curves(fig.add_subplot(grid[1, 1:]), log)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _polyline(ax, project: Projector, points: np.ndarray, **style) -> None:
    uv, front = project(points)
    if front.all():
        ax.plot(uv[:, 0], uv[:, 1], **style)


def _draw_scene(ax, log: EpisodeLog, rgb: np.ndarray, project: Projector) -> None:
    ax.imshow(rgb)
    h, w = rgb.shape[:2]
    for i, line in enumerate(box_edges(*log.bbox)):
        _polyline(ax, project, line, color="lime", lw=1.5, label="target box" if i == 0 else None)
    cams = np.array([r.T_base_cam for r in log.records])
    if len(cams):
        uv, _ = project(cams[:, :3, 3])
        ax.plot(uv[:, 0], uv[:, 1], "-", color="deepskyblue", lw=1.5, label="camera path")
        for T in cams:  # each update's pose: its position and where it looked
            _polyline(ax, project, np.array([T[:3, 3], T[:3, 3] + AXIS_TICK * T[:3, 2]]), color="deepskyblue", lw=1)
        ax.plot(uv[:, 0], uv[:, 1], "o", ms=3, color="deepskyblue")
    if log.candidates is not None and len(log.candidates):
        uv, _ = project(log.candidates)
        dots = ax.scatter(uv[:, 0], uv[:, 1], c=log.gains, cmap="viridis", s=40, edgecolors="white",
                          linewidths=0.6, zorder=3, label="view candidates (last gain)")
        cbar = ax.figure.colorbar(dots, ax=ax, fraction=0.03, pad=0.01)
        cbar.set_label("gain (hidden target voxels)", fontsize=8)
        if log.chosen_view is not None:
            c = uv[log.chosen_view]
            ax.scatter([c[0]], [c[1]], s=180, facecolors="none", edgecolors="red", linewidths=2, zorder=4,
                       label="chosen view")
    grasp, style, label = _shown_grasp(log)
    if grasp is not None:
        for i, line in enumerate(gripper_outline(grasp.T_base_tcp, grasp.width)):
            _polyline(ax, project, line, lw=2.5, label=label if i == 0 else None, **style)
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.axis("off")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.8)


def _shown_grasp(log: EpisodeLog):
    if log.final_grasp is not None:
        return log.final_grasp, {"color": "red"}, f"executed grasp (quality {log.final_grasp.quality:.2f})"
    if log.best_target is not None:
        q, eps = log.best_target.quality, log.detection_threshold
        verdict = "<" if q < eps else ">="
        return (log.best_target, {"color": "orange", "ls": "--"},
                f"best target grasp: quality {q:.2f} {verdict} threshold {eps:.2f}")
    return None, {}, ""


def _draw_curves(ax, log: EpisodeLog) -> None:
    n = np.arange(1, len(log.records) + 1)
    target = [r.target_quality for r in log.records]
    selected = [np.nan if r.selected_quality is None else r.selected_quality for r in log.records]
    ax.plot(n, target, "-", color="tab:green", label="best target grasp, any quality")
    ax.plot(n, selected, "o", ms=4, color="tab:red", label="selected (above threshold, with a motion plan)")
    ax.axhline(log.detection_threshold, ls="--", lw=1, color="tab:gray", label="detection threshold")
    ax.axhline(log.stable_threshold, ls=":", lw=1, color="black", label="stable-grasp threshold")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("policy update")
    ax.set_ylabel("grasp quality")
    gains = [np.nan if r.chosen_gain is None else r.chosen_gain for r in log.records]
    if not np.all(np.isnan(gains)):
        twin = ax.twinx()
        twin.plot(n, gains, "s-", ms=3, lw=1, color="tab:purple", label="gain of the chosen view")
        twin.set_ylabel("gain (voxels)", color="tab:purple")
        twin.set_ylim(bottom=0)
        twin.legend(loc="lower right", fontsize=7)
    if len(n):
        ax.set_title(f"stop rule: {log.records[-1].reason or log.records[-1].action}", fontsize=9)
    ax.legend(loc="lower left", fontsize=7)
    ax.grid(alpha=0.3)
