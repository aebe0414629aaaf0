"""SR / FR / AR per VGN detection setting: one markdown row per folder of a top-view run.

Each FOLDER holds ``top-view.jsonl`` and the ``summary.json`` that ``nbv-mj report`` wrote
next to it; the row's quality smoothing (``quality_sigma``) and detection threshold are read
from the run's header, so the folders' names do not matter. Rows are sorted by both.

    .venv/bin/python scripts/threshold_table.py docs/results/detection_threshold/q*
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from nbv_mj.errors import InputError
from nbv_mj.experiments.results import read_results


def row(folder: Path) -> tuple[float, float, str]:
    """(sigma, threshold, markdown row) of one run folder."""
    header, _ = read_results(folder / "top-view.jsonl")
    summary_file = folder / "summary.json"
    if header is None or not summary_file.exists():
        raise InputError(f"{folder} needs top-view.jsonl with its header and summary.json from nbv-mj report")
    config = header["run"]["config"]
    sigma, threshold = float(config["quality_sigma"]), float(config["detection_threshold"])
    s = json.loads(summary_file.read_text())["top-view"]
    return sigma, threshold, (f"| {sigma:g} | {threshold:g} | {s['n']} | {100 * s['sr']:.1f} | {100 * s['fr']:.1f} | "
                              f"{100 * s['ar']:.1f} | {s['no_motion_plan']} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", nargs="+", type=Path)
    try:
        rows = sorted(row(folder) for folder in parser.parse_args().folders)
    except InputError as err:
        parser.error(str(err))
    print("| quality σ (voxels) | detection threshold | n | SR (%) | FR (%) | AR (%) | no plan |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for *_, line in rows:
        print(line)


if __name__ == "__main__":
    main()
