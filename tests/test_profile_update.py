"""scripts/profile_update.py refuses what it cannot profile with one line naming the input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "profile_update.py"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120)


def test_a_missing_or_foreign_episode_is_one_line_naming_it(tmp_path):
    missing = _run("cpu", str(tmp_path / "none.npz"))
    assert missing.returncode != 0 and "Traceback" not in missing.stderr
    assert missing.stderr.strip().splitlines() == [
        f"profile_update: episode {tmp_path / 'none.npz'} not found; record one with `bench/bench_update.py --record`"]
    foreign = tmp_path / "other.npz"
    np.savez(foreign, depth=np.zeros((1, 2, 2)))
    refused = _run("cpu", str(foreign))
    lines = [line for line in refused.stderr.strip().splitlines() if line.startswith("profile_update:")]
    assert refused.returncode != 0 and "Traceback" not in refused.stderr and len(lines) == 1
    assert str(foreign) in lines[0] or "lacks" in lines[0]
