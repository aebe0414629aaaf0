"""cProfile of the nbv policy update on a recorded episode (bench/bench_update.py's), to see where
an update's host time goes; the profiles in docs/device/h100_2026-12-25/ come from it.

  .venv/bin/python scripts/profile_update.py cpu|cuda EPISODE.npz [--rows 70]

Two warm-up passes, then five unprofiled passes (their median update, for scale: cProfile
inflates Python-heavy code), then ten passes under cProfile; the functions by own time, then by
cumulative time. The policy is bench_update's: Table I's parameters, the shipped weights, one
torch thread.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("device", choices=("cpu", "cuda"))
    parser.add_argument("episode", type=Path, help="a recorded episode (bench/bench_update.py --record)")
    parser.add_argument("--rows", type=int, default=70, help="functions listed per ordering")
    args = parser.parse_args()
    if not args.episode.is_file():
        sys.exit(f"profile_update: episode {args.episode} not found; record one with "
                 "`bench/bench_update.py --record`")
    import torch

    from nbv_mj.errors import NbvError
    from nbv_mj.grasping.detection import VGN
    from nbv_mj.policies.config import PolicyConfig
    from nbv_mj.policies.loop import robot_only_ik
    from nbv_mj.policies.policy import NextBestViewPolicy
    from nbv_mj.testing.recorded_episode import RecordedEpisode

    torch.set_num_threads(1)
    try:
        episode = RecordedEpisode.load(args.episode)
        policy = NextBestViewPolicy(PolicyConfig(device=args.device), VGN(None, args.device), robot_only_ik())
    except NbvError as e:
        sys.exit(f"profile_update: {e}")

    def one_pass(profile: cProfile.Profile | None = None) -> list[float]:
        episode.activate(policy)
        ms = []
        for frame, q in episode.frames:
            t = time.perf_counter()
            if profile is not None:
                profile.enable()
            policy.update(frame, q)
            if profile is not None:
                profile.disable()
            ms.append(1e3 * (time.perf_counter() - t))
        return ms

    for _ in range(2):
        one_pass()
    print("unprofiled median ms", statistics.median([m for _ in range(5) for m in one_pass()]))
    profile = cProfile.Profile()
    for _ in range(10):
        one_pass(profile)
    for key in ("tottime", "cumulative"):
        out = io.StringIO()
        pstats.Stats(profile, stream=out).sort_stats(key).print_stats(args.rows)
        print(out.getvalue())


if __name__ == "__main__":
    main()
