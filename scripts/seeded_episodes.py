"""Shared by the diagnostic scripts: the seeded episodes of ``nbv-mj run``, one at a time."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import torch

from nbv_mj.experiments.episode import run_episode
from nbv_mj.experiments.runner import trial_seed
from nbv_mj.grasping.detection import VGN
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import EpisodeResult
from nbv_mj.sim.scenes import make_scene


def episode_parser(description: str, trials: int) -> argparse.ArgumentParser:
    """``--policy``, ``--scene``, ``--trials``, ``--seed``, ``--set`` and ``--checkpoint``, as
    ``nbv-mj run`` reads them, and ``--only``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--policy", default="top-view")
    parser.add_argument("--scene", default="packed", help="packed, pile or a scene .yaml file")
    parser.add_argument("--trials", type=int, default=trials)
    parser.add_argument("--only", type=lambda s: [int(t) for t in s.split(",")], default=None,
                        help="comma-separated trial indices to run instead of 0..trials-1")
    parser.add_argument("--seed", type=int, default=0, help="run seed, as nbv-mj run --seed")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override a PolicyConfig parameter, as nbv-mj run --set (repeatable)")
    parser.add_argument("--checkpoint", default=None,
                        help="VGN checkpoint, as nbv-mj run --checkpoint (default: the shipped weights)")
    return parser


def seeded_episodes(args: argparse.Namespace) -> Iterator[tuple[int, PolicyConfig, EpisodeResult]]:
    """Trial ``t`` of ``nbv-mj run`` with these arguments, for each ``t``."""
    torch.set_num_threads(1)
    config = PolicyConfig().with_overrides(args.set)
    vgn = VGN(args.checkpoint, device=config.device)
    for t in args.only if args.only is not None else range(args.trials):
        scene, models = make_scene(args.scene, trial_seed(args.seed, t), None)
        yield t, config, run_episode(scene, models, args.policy, config, vgn)
