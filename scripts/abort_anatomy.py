"""Rerun the aborted trials of `nbv-mj run` files under `reference` and dissect each abort
(nbv_mj/experiments/abort_anatomy.py); resumable, one JSON row per trial.

  nice -n 10 .venv/bin/python scripts/abort_anatomy.py run RUN.jsonl ROWS.jsonl [--shard K/N]
  .venv/bin/python scripts/abort_anatomy.py report ROWS.jsonl... --md docs/results/aborts.md \
      --json docs/results/aborts.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from _rerun import add_run_command, append_row, done_seeds, fail, read_run, rerun_trials, shard


TOOL = "abort_anatomy"


def _fail(message: str) -> None:
    fail(TOOL, message)


def _reference_run(args: argparse.Namespace) -> tuple[dict, list[dict], int, int]:
    """The run file's header and records, and the shard (K, N), checked."""
    header, records = read_run(TOOL, args.run_file)
    if header["protocol"] != "reference" or header["scene"] != "packed":
        _fail(f"{args.run_file}: a {header['protocol']} {header['scene']} run; give a reference packed one")
    return (header, records, *shard(TOOL, args.shard))


def run(args: argparse.Namespace) -> None:
    header, records, _, _ = _reference_run(args)
    from nbv_mj.experiments.abort_anatomy import anatomy

    rerun_trials(TOOL, args, header, records, "aborted",
                 lambda record, config, vgn: anatomy(record["seed"], header["policy"], config, vgn, header["objects"]))


def check(args: argparse.Namespace) -> None:
    """The validity check's reconstruction of every ``--every``-th trial's scene (no episode)."""
    header, records, k, n = _reference_run(args)
    import torch

    from nbv_mj.experiments.abort_anatomy import scene_check
    from nbv_mj.grasping.detection import VGN
    from nbv_mj.policies.config import PolicyConfig

    done = done_seeds(args.out)
    torch.set_num_threads(1)
    config = PolicyConfig.from_dict(header["config"])
    vgn = VGN(header["checkpoint"], device="cpu")
    mine = sorted(records, key=lambda r: r["trial"])[::args.every][k::n]
    for record in mine:
        if record["seed"] in done or record.get("outcome") == "error":
            continue
        row = scene_check(record["seed"], config, vgn, header["objects"])
        row.update(trial=record["trial"], outcome={header["policy"]: record["outcome"]})
        append_row(args.out, row)


def _views(angles: list[list[float]]) -> str:
    """Polar range and how many 45-degree azimuth sectors the fused views fall in."""
    if not angles:
        return "–"
    a = np.array(angles)
    sectors = len({int(((phi + 22.5) % 360) // 45) for phi in a[:, 1]}) if a[:, 0].max() > 5 else 0
    return f"{a[:, 0].min():.0f}-{a[:, 0].max():.0f}, {sectors}"


def _fmt(v) -> str:
    return "–" if v is None else f"{v:.2f}"


def _share(rows: list[dict], test) -> str:
    k = sum(bool(test(r)) for r in rows)
    return f"{k}/{len(rows)}"


def _aborted(check_row: dict) -> bool:
    return next(iter(check_row["outcome"].values())) == "aborted"


def _bins(rows: list[dict], value, edges: tuple[float, ...]):
    """(lo, hi, rows with lo <= value < hi) for each non-empty bin between ``edges``."""
    for lo, hi in zip(edges[:-1], edges[1:]):
        rs = [r for r in rows if lo <= value(r) < hi]
        if rs:
            yield lo, hi, rs


def _binned_table(by: str, column: str, rows: list[dict], value, edges: tuple[float, ...],
                  edge_format: str) -> list[str]:
    """The check rows binned by ``value``: aborts, the target-cube test and the median qualities."""
    out = ["", f"All of these scenes by {by}:", "",
           f"| {column} | scenes | nbv aborted | target grasp >= 0.9 in the target-centred cube (same 4 views) | "
           "median best target quality: workspace / target cube |", "| --- | ---: | ---: | ---: | --- |"]
    for lo, hi, rs in _bins(rows, value, edges):
        ws = np.median([r["workspace"]["on_target"] or 0.0 for r in rs])
        tc = np.median([r["target_cube"]["on_target"] or 0.0 for r in rs])
        out.append(f"| {edge_format.format(lo)}-{edge_format.format(min(hi, 1.0) if hi < 2 else hi)} | {len(rs)} | "
                   f"{_share(rs, _aborted)} | {_share(rs, lambda r: r['target_cube']['detected'])} | "
                   f"{ws:.3f} / {tc:.3f} |")
    return out


def _contrast(checks: list[dict]) -> list[str]:
    """The check's reconstruction of aborted scenes against the other accepted scenes."""
    out = ["### The check's own 4-view reconstruction: aborted scenes against the others", "",
           f"{len(checks)} scenes of the nbv run (every trial's scene is the same for all policies).", "",
           "| nbv outcome | scenes | median best target quality, workspace cube | target grasp >= 0.9 in the "
           "target-centred cube | placements (of 16 shifts) with a target grasp >= 0.9 | median of the shifts' "
           "min / max |", "| --- | ---: | ---: | ---: | ---: | --- |"]
    for name, test in (("aborted", lambda o: o == "aborted"), ("not aborted", lambda o: o != "aborted")):
        rs = [r for r in checks if test(next(iter(r["outcome"].values())))]
        if not rs:
            continue
        ws = np.median([r["workspace"]["on_target"] or 0.0 for r in rs])
        acc = np.mean([r["workspace_shifted"]["accepted"] for r in rs])
        lo = np.median([r["workspace_shifted"]["on_target"][0] for r in rs])
        hi = np.median([r["workspace_shifted"]["on_target"][2] for r in rs])
        out.append(f"| {name} | {len(rs)} | {ws:.3f} | {_share(rs, lambda r: r['target_cube']['detected'])} | "
                   f"{100 * acc:.0f} % | {lo:.3f} / {hi:.3f} |")
    out += _binned_table("the check's best target quality (its workspace cube)", "check's quality", checks,
                         lambda r: r["workspace"]["detected"] or 0.0, (0.9, 0.92, 0.94, 0.96, 1.01), "{:.2f}")
    offsets = [r for r in checks if "target_cube_offset_voxels" in r]
    if offsets:
        out += _binned_table("how far the policy's target-centred cube lies from the check's cube (the larger "
                             "of |dx|, |dy| in voxels of 7.5 mm)", "offset", offsets,
                             lambda r: max(abs(r["target_cube_offset_voxels"][0]),
                                           abs(r["target_cube_offset_voxels"][1])), (0, 4, 8, 12, 99), "{:.0f}")
    toward = [r for r in checks if "toward_target" in r]
    if toward:
        out += ["", "The same 4 views, the check's cube moved part of the way to the policy's (whole voxels in x "
                "and y; 1.0 is the policy's cube on the check's lattice):", "",
                "| scenes | moved | target grasp >= 0.9 | median best target quality |", "| --- | ---: | ---: | ---: |"]
        for name, test in (("aborted", lambda o: o == "aborted"), ("not aborted", lambda o: o != "aborted")):
            rs = [r for r in toward if test(next(iter(r["outcome"].values())))]
            if not rs:
                continue
            cells = [("0", "workspace")] + [(f, None) for f in rs[0]["toward_target"]]
            for f, key in cells:
                q = [r[key] if key else r["toward_target"][f] for r in rs]
                med = np.median([x["on_target"] or 0.0 for x in q])
                out.append(f"| {name} ({len(rs)}) | {f} | {_share(q, lambda x: x['detected'])} | {med:.3f} |")
    return out + [""]


def report(args: argparse.Namespace) -> None:
    rows, checks = [], []
    for path in args.rows:
        lines = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        checks += [r for r in lines if "workspace_shifted" in r]  # `check` rows
        rows += [r for r in lines if "workspace_shifted" not in r]
    rows.sort(key=lambda r: (r["policy"], r["trial"]))
    checks = sorted({r["seed"]: r for r in checks}.values(), key=lambda r: r["trial"])  # shards may overlap
    good = [r for r in rows if "error" not in r]
    keys = ["check_views/workspace", "check_views/target", "check_views/target_on_workspace_lattice",
            "policy_views/workspace", "policy_views/target", "policy_views/target_on_workspace_lattice"]
    out = [f"Rows: {len(rows)} trials ({len(rows) - len(good)} errors).", ""]
    for policy in sorted({r["policy"] for r in good}):
        rs = [r for r in good if r["policy"] == policy]
        same = _share(rs, lambda r: r["outcome"] == r["recorded_outcome"])
        out += [f"### {policy}: {len(rs)} aborted trials (rerun reproduces the outcome in {same})", "",
                "Target grasp at >= 0.9 (after NMS, TCP in the box: the check's test), per reconstruction:", "",
                "| reconstruction | trials with a target grasp >= 0.9 | median best on-target quality (any) |",
                "| --- | ---: | ---: |"]
        for key in keys + ["policy_final_map"]:
            med = np.median([r["quality"][key]["on_target"] or 0.0 for r in rs])
            out.append(f"| {key} | {_share(rs, lambda r: r['quality'][key]['detected'])} | {med:.3f} |")
        for key in ("check_views/workspace_shifted", "policy_views/workspace_shifted"):
            acc = np.mean([r["quality"][key]["accepted"] for r in rs])
            lo, mid, hi = (np.median([r["quality"][key]["on_target"][i] for r in rs]) for i in range(3))
            out.append(f"| {key} (16 whole-voxel x, y shifts) | {100 * acc:.0f} % of placements | "
                       f"{mid:.3f} (min {lo:.3f}, max {hi:.3f}) |")
        out += ["", "Over the episode (each update's detection in the policy's map):", "",
                "| filter | trials reaching 0.9 in some update | median of the episode's best |",
                "| --- | ---: | ---: |"]
        for k, name in (("box", "none (max smoothed quality in the target box)"),
                        ("on_target", "on-target (TCP in the box), any quality, no NMS"),
                        ("detected", "on-target, detected (>= 0.9, NMS)"),
                        ("selected", "on-target + IK + hand sweep (the policy's grasp)")):
            med = np.median([r["episode_best"][k] or 0.0 for r in rs])
            out.append(f"| {name} | {_share(rs, lambda r: (r['episode_best'][k] or 0) >= 0.9)} | {med:.3f} |")
        polar = np.concatenate([np.array(r["view_angles"])[:, 0] for r in rs if r["view_angles"]])
        dist = np.concatenate([np.array(r["view_angles"])[:, 2] for r in rs if r["view_angles"]])
        cpolar = np.concatenate([np.array(r["check_view_angles"])[:, 0] for r in rs])
        cdist = np.concatenate([np.array(r["check_view_angles"])[:, 2] for r in rs])
        out += ["", f"Views fused: median {np.median([r['views'] for r in rs]):.0f} a trial; polar angle about the "
                f"target centre median {np.median(polar):.1f} deg (max {polar.max():.1f}), distance median "
                f"{np.median(dist):.3f} m. The check's views about the same centre: polar median "
                f"{np.median(cpolar):.1f} deg, distance median {np.median(cdist):.3f} m.", ""]
        out += ["| trial | target | reason | views | ep. best box / on-target / detected / selected | "
                "check: ws / tgt / tgt-aligned | policy views: ws / tgt / tgt-aligned | "
                "views: polar deg min-max, 45-deg azimuth sectors |",
                "| ---: | --- | --- | ---: | --- | --- | --- | --- |"]
        for r in rs:
            e, q = r["episode_best"], r["quality"]
            det = lambda v: " / ".join(_fmt(q[f"{v}/{c}"]["on_target"]) + ("*" if q[f"{v}/{c}"]["detected"] else "")
                                       for c in ("workspace", "target", "target_on_workspace_lattice"))
            out.append(f"| {r['trial']} | {r['target']} | {r['reason']} | {r['views']} | "
                       f"{' / '.join(_fmt(e[k]) for k in ('box', 'on_target', 'detected', 'selected'))} | "
                       f"{det('check_views')} | {det('policy_views')} | {_views(r['view_angles'])} |")
        out.append("")
    if checks:
        out += _contrast(checks)
    text = "\n".join(out)
    args.json.write_text(json.dumps({"aborts": rows, "checks": checks}) + "\n")
    md = args.md.read_text() if args.md.exists() else ""
    marker = "<!-- table -->"
    if marker in md:  # the prose above the marker is kept, the generated table replaced
        md = md[:md.index(marker) + len(marker)] + "\n\n" + text
    else:
        md = md + marker + "\n\n" + text
    args.md.write_text(md)
    print(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    add_run_command(sub)
    c = sub.add_parser("check")
    c.add_argument("run_file", type=Path)
    c.add_argument("out", type=Path)
    c.add_argument("--every", type=int, default=4)
    c.add_argument("--shard", default="0/1")
    p = sub.add_parser("report")
    p.add_argument("rows", type=Path, nargs="+")
    p.add_argument("--md", type=Path, required=True)
    p.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    for path in (args.rows if args.command == "report" else [args.run_file]):
        if not path.is_file():
            _fail(f"{path}: no such file")
    {"run": run, "check": check, "report": report}[args.command](args)


if __name__ == "__main__":
    main()
