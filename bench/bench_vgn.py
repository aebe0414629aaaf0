"""VGN benchmark: network forward and post-processing on CPU (1 and 2 threads) and GPU.

Usage: ``MUJOCO_GL=egl python bench/bench_vgn.py [--device cpu|cuda|all] [--json] [--repeat N]
[--threads 1 2] [--tsdf FILE | --save-tsdf FILE]``.

Input: a real single-view TSDF (640x480 MuJoCo depth of three boxes, seen from the side-top,
fused into the paper's 0.3 m, 40^3 grid by the kernels). Weights: the shipped checkpoint when
it exists, else a seeded random network whose width bias is set to 5 voxels; with random
weights the quality threshold is set so that 10% of the masked voxels pass it, to give the
post-processing a realistic load (the count is reported as ``candidates``).

Reported, per device and CPU thread count (medians of ``--repeat`` samples):

- ``forward_naive``: the plain fp32 eager ``VGNNet`` forward with all heads dense (the
  baseline: the authors' network as written, in PyTorch);
- ``forward_dense``: :class:`FoldedVGN` (exact rewrite, ~5x fewer MACs, oneDNN convs) with all
  heads dense, as ``VGN.predict`` runs it;
- ``forward_quality``: the folded trunk plus the quality head only, what ``VGN.detect`` runs;
- ``postprocess``: smoothing, mask, threshold, sparse width/orientation heads at the
  candidates, NMS and pose conversion, given the forward's outputs (``VGN.postprocess``);
- ``postprocess_dense_outputs``: ``detect_grasps`` on ``VGN.predict``'s dense numpy outputs;
- ``detect``: ``VGN.detect`` end to end (checks, input mapping, forward, post-processing);
- ``detect_resident``: the same with the TSDF already a tensor on the device, as the policy
  passes it (the volume's zero-copy views): no upload;
- ``detect_naive``: naive forward, then ``detect_grasps`` on its dense outputs;
- ``ratio_*``: naive over optimised, measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _common import emit, machine, time_ms, timing, value  # noqa: E402

from nbv_mj.grasping.checkpoint import default_checkpoint_path  # noqa: E402
from nbv_mj.grasping.detection import VGN, detect_grasps  # noqa: E402
from nbv_mj.grasping.postprocess import DetectionConfig, smooth_quality, surface_mask  # noqa: E402
from nbv_mj.grasping.network import VGNNet, split_heads, tsdf_to_network_input  # noqa: E402

NOTES = ("device", "threads", "candidates", "grasps", "target_ms", "weights")


def load_model(device: str) -> tuple[VGN, str]:
    if default_checkpoint_path().is_file():
        return VGN(None, device), "shipped"
    torch.manual_seed(0)
    net = VGNNet()
    with torch.no_grad():
        net.heads["width"].bias.fill_(5.0)
    return VGN.from_network(net, device), "random"


def scene_tsdf(path: str | None):
    """(values, weights, T_base_task, voxel_size): rendered and fused, or loaded from ``path``."""
    if path:
        with np.load(path) as f:
            return f["values"], f["weights"], f["T_base_task"], float(f["voxel_size"])
    from nbv_mj.testing.box_scene import fuse_box_scene

    scene = fuse_box_scene(resolution=40, n_views=1)
    return (np.array(scene.volume.values), np.array(scene.volume.weights), scene.T_base_task,
            scene.volume.voxel_size)


def detection_config(vgn: VGN, weights_kind: str, values, weights) -> DetectionConfig:
    if weights_kind == "shipped":
        return DetectionConfig()
    q = torch.from_numpy(vgn.predict(values, weights).quality)
    v, w = torch.from_numpy(values), torch.from_numpy(weights)
    masked = smooth_quality(q, 1.0)[surface_mask(v, w, DetectionConfig())]
    return DetectionConfig(threshold=float(torch.quantile(masked, 0.9)))


def bench_device(device: str, threads: int | None, repeat: int, scene) -> list[dict]:
    values, weights, T_base_task, vs = scene
    vgn, kind = load_model(device)
    cfg = detection_config(vgn, kind, values, weights)
    dev = torch.device(device)
    sync = torch.cuda.synchronize if dev.type == "cuda" else None
    if threads is not None:
        torch.set_num_threads(threads)
    ctx = {"device": torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu", "threads": threads,
           "weights": kind}
    v, w = torch.from_numpy(values).to(dev), torch.from_numpy(weights).to(dev)
    x = tsdf_to_network_input(v, w)[None, None]
    net, fast = vgn.network, vgn.folded
    target = 2.0 if dev.type == "cuda" else 30.0

    with torch.inference_mode():
        coarse, quality = vgn.quality_volume(x)

        def postprocess():
            return vgn.postprocess(coarse, quality, v, w, T_base_task, vs, cfg)

        passing = (smooth_quality(quality, cfg.sigma) >= cfg.threshold) & surface_mask(v, w, cfg)
        n_candidates = int(passing.sum())
        grasps = vgn.detect(values, weights, T_base_task, vs, cfg)
        dense = vgn.predict(values, weights, vs)

        def detect_naive():
            out = split_heads(net.head_logits(net.trunk(x))[0], dim=0)
            outputs = (out.quality.cpu().numpy(), out.rotation.cpu().numpy(), (out.width * vs).cpu().numpy())
            return detect_grasps(outputs, values, weights, T_base_task, vs, cfg, vgn.conventions)

        naive_grasps = detect_naive()
        assert [g.voxel for g in naive_grasps] == [g.voxel for g in grasps], "fast and naive detection differ"
        runs = {
            "forward_naive": lambda: net(x),
            "forward_dense": lambda: fast(x),
            "forward_quality": lambda: fast.dense(fast.coarse_features(x), ("quality",)),
            "postprocess": postprocess,
            "postprocess_dense_outputs": lambda: detect_grasps(dense, values, weights, T_base_task, vs, cfg,
                                                               vgn.conventions),
            "detect": lambda: vgn.detect(values, weights, T_base_task, vs, cfg),
            "detect_resident": lambda: vgn.detect(v, w, T_base_task, vs, cfg),
            "detect_naive": detect_naive,
        }
        med = {}
        results = []
        for name, fn in runs.items():
            samples = time_ms(fn, repeat, warmup=5, sync=sync)
            targets = {"forward_quality": target, "detect": target,
                       "detect_resident": 1.0 if dev.type == "cuda" else None}
            r = timing(f"vgn_{name}", samples, **ctx, candidates=n_candidates, grasps=len(grasps),
                       target_ms=targets.get(name))
            med[name] = r["median_ms"]
            results.append(r)
    for num, den in (("forward_naive", "forward_quality"), ("forward_naive", "forward_dense"),
                     ("detect_naive", "detect")):
        results.append(value(f"vgn_ratio_{num}_over_{den}", med[num] / med[den], "x", **ctx))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="all", choices=["cpu", "cuda", "all"],
                        help="cpu, cuda or all available (default)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument("--repeat", type=int, default=30, help="timed samples per benchmark")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2],
                        help="CPU thread counts (default 1 2)")
    parser.add_argument("--tsdf", help="load the scene from this .npz instead of rendering it")
    parser.add_argument("--save-tsdf", help="also write the scene to this .npz, for --tsdf elsewhere")
    args = parser.parse_args()

    scene = scene_tsdf(args.tsdf)
    if args.save_tsdf:
        np.savez(args.save_tsdf, **dict(zip(("values", "weights", "T_base_task", "voxel_size"), scene)))
    results = []
    if args.device in ("cpu", "all"):
        for t in args.threads:
            results += bench_device("cpu", t, args.repeat, scene)
    if args.device == "cuda" or (args.device == "all" and torch.cuda.is_available()):
        results += bench_device("cuda", None, args.repeat, scene)
    context = {**machine(), "torch": torch.__version__}
    for r in results:
        r.update({k: v for k, v in context.items() if k not in r})
    emit(results, args.json, NOTES)


if __name__ == "__main__":
    main()
