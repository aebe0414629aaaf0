"""``nbv-mj demo``: one seeded NBV episode with its depth frames, a picture and an outcome line."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nbv_mj.experiments.episode import EpisodeResult, run_episode
from nbv_mj.grasping.detection import VGN
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.sim.scene import Scene
from nbv_mj.sim.scenes import make_scene
from nbv_mj.sim.simulation import Simulation
from nbv_mj.sim.snapshot import save_depth_png


def run_demo(seed: int, out: Path, scene_kind: str = "packed", objects: str | None = None,
             policy: str = "nbv", config: PolicyConfig | None = None, checkpoint: str | None = None) -> str:
    """Run the episode, write ``depth/NNN.png``, ``episode.png`` and ``outcome.txt``; return the line."""
    config = config or PolicyConfig()
    scene, models = make_scene(scene_kind, seed, objects)
    frames_dir = out / "depth"
    frames_dir.mkdir(parents=True, exist_ok=True)
    count = [0]

    def save(frame) -> None:
        save_depth_png(frames_dir / f"{count[0]:03d}.png", frame.depth)
        count[0] += 1

    result = run_episode(scene, models, policy, config, VGN(checkpoint, device=config.device), frame_callback=save)
    plot_episode(Simulation(scene, models), scene, result, out / "episode.png")
    line = (f"{policy} seed {seed}: {result.outcome} ({result.reason}); target {result.target}, "
            f"{result.views} views, search {result.search_s:.1f} s, total {result.total_s:.1f} s")
    (out / "outcome.txt").write_text(line + "\n")
    return line


def plot_episode(sim: Simulation, scene: Scene, result: EpisodeResult, path: Path) -> None:
    """Top and side views of the objects' boxes, the camera path and the executed grasp."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    cam = np.array(result.camera_path)
    for ax, (i, j), title in zip(axes, [(0, 1), (0, 2)], ["top (x-y)", "side (x-z)"]):
        for o in scene.objects:
            lo, hi = sim.object_bbox(o.name)
            colour = "tab:green" if o.name == result.target else "tab:gray"
            ax.add_patch(plt.Rectangle((lo[i], lo[j]), hi[i] - lo[i], hi[j] - lo[j], color=colour, alpha=0.5))
        if len(cam):
            ax.plot(cam[:, i], cam[:, j], "-o", ms=2, color="tab:blue", label="camera path (policy updates)")
            ax.plot(cam[0, i], cam[0, j], "s", color="tab:blue")
        if result.grasp_pose is not None:
            T = np.array(result.grasp_pose)
            p, z = T[:3, 3], T[:3, 2]
            ax.annotate("", xy=(p[i], p[j]), xytext=(p[i] - 0.08 * z[i], p[j] - 0.08 * z[j]),
                        arrowprops=dict(arrowstyle="->", color="tab:red", lw=2))
            ax.plot(p[i], p[j], "x", color="tab:red", label="grasp (approach arrow)")
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=7)
    fig.suptitle(f"{result.outcome}: {result.views} views, search {result.search_s:.1f} s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
