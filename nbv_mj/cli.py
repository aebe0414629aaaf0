"""The ``nbv-mj`` command line."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Any

import typer
from typer.core import TyperGroup

from nbv_mj.errors import NbvError  # importing nbv_mj chooses headless rendering (nbv_mj.rendering)

RAY_HELP = "run the tasks on a Ray cluster: the head's HOST:PORT, or auto (docs/cluster.md)"
RECORD_HELP = "record trials into a Rerun FILE.rrd (the viz extra)"
RECORD_TRIALS_HELP = "with --record: the trials to record, e.g. 0,5 (several: FILE-trialN.rrd each)"
SET_HELP = "override a config field: name=value (group.name for a nested one; a bad name lists them)"


def _fail(message: object) -> None:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


# click's exceptions, wherever this typer takes click from (recent ones bundle their own copy)
_CLICK_ERRORS = sys.modules[typer.BadParameter.__module__]


class _OneLineErrors(TyperGroup):
    """The commands, with the one error handler of them all: a project error (``NbvError``, so
    also ``InputError`` and ``ConfigError``), an option out of its range or a file the command
    cannot read or write becomes one line and exit code 2, never a traceback."""

    def invoke(self, ctx: typer.Context) -> object:
        try:
            return super().invoke(ctx)
        except _CLICK_ERRORS.UsageError as err:  # an option out of its range, a missing or unknown one
            if isinstance(err, getattr(_CLICK_ERRORS, "NoArgsIsHelpError", ())):
                raise  # `nbv-mj compare` alone: its help, not an error
            where = f"nbv-mj {err.ctx.command_path.split(' ', 1)[-1]} --help" if err.ctx else "nbv-mj --help"
            _fail(f"{err.format_message()} (see {where})")
        except NbvError as err:
            _fail(err)
        except OSError as err:
            if err.filename is None:  # not about a path the user gave: a bug, keep its traceback
                raise
            _fail(f"cannot use {err.filename}: {err.strerror or err}; check the path and its permissions")


def seed_option(help: str = "seed (an integer >= 0)") -> Any:
    """Every command's ``--seed``: numpy's generators take no negative seed, so one is refused
    when the command line is parsed, before anything runs or is written."""
    return typer.Option(0, min=0, help=help)


app = typer.Typer(cls=_OneLineErrors, add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Closed-loop next-best-view grasping in MuJoCo.")


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: object = None, line: str | None = None) -> None:
    # One readable line, as errors get, instead of Python's file:line report.
    typer.secho(f"warning: {message}", fg=typer.colors.YELLOW, err=True)


@app.callback()
def main() -> None:
    """Closed-loop next-best-view grasping in MuJoCo."""
    warnings.showwarning = _show_warning


@app.command()
def version() -> None:
    """Print the package version."""
    from nbv_mj import __version__

    typer.echo(__version__)


@app.command()
def scene(scene: str = typer.Option("packed", help="packed, pile or a scene .yaml file"),
          seed: int = seed_option("scene seed"),
          objects: str = typer.Option(None, help="object set name (train, test, vgn-packed, vgn-pile) or a folder"),
          out: Path = typer.Option(Path("out/scene"), help="output folder")) -> None:
    """Generate a scene, pick the target, and save scene.json, depth.png and segmentation.png."""
    from nbv_mj.sim.scenes.snapshot import snapshot_scene

    s = snapshot_scene(scene, seed, out, objects)
    typer.echo(f"{s.kind} scene seed {s.seed}: {len(s.objects)} objects, target {s.target} -> {out}")


@app.command()
def objects(out: Path = typer.Option(Path("assets/objects"), help="output folder"),
            seed: int = seed_option("generator seed"),
            n_train: int = typer.Option(40, min=1, help="objects in the train split"),
            n_test: int = typer.Option(20, min=1, help="objects in the test split")) -> None:
    """Regenerate the project's own object set (meshes + CoACD decomposition)."""
    from nbv_mj.sim.object_generator import generate_object_set

    generate_object_set(out, seed, n_train, n_test)


def _protocol_settings(protocol: str, overrides: list[str] | None, objects: str | None, scene: str):
    """The protocol's policy config with ``--set`` applied, and its default object set (a scene
    file names its own)."""
    from nbv_mj.experiments.protocol import default_objects, policy_config

    return policy_config(protocol, overrides), objects or default_objects(protocol, scene)


def _policy_config(overrides: list[str] | None):
    from nbv_mj.policies.config import PolicyConfig

    return PolicyConfig().with_overrides(list(overrides or []))


@app.command()
def run(policy: str = typer.Option("nbv", help="nbv, initial-view, top-view or top-trajectory"),
        scene: str = typer.Option("packed", help="packed, pile or a scene .yaml file"),
        objects: str = typer.Option(None, help="object set or folder (default: the test split)"),
        trials: int = typer.Option(10, min=1), seed: int = seed_option(),
        workers: int = typer.Option(1, min=1, help="parallel worker processes"),
        ray: str = typer.Option(None, help=RAY_HELP),
        out: Path = typer.Option(Path("out/results.jsonl"), help="JSONL results file (resumed if it exists)"),
        set_: list[str] = typer.Option(None, "--set", help="override a policy parameter: name=value"),
        checkpoint: str = typer.Option(None, help="VGN checkpoint (default: the shipped weights)"),
        protocol: str = typer.Option("reference", help="reference (the authors' code: filtered scenes, "
                                     "their camera and stop tests; objects default vgn:packed/test) or "
                                     "unfiltered (ours); docs/protocol.md"),
        force: bool = typer.Option(False, help="append to a results file of another config"),
        retry_errors: bool = typer.Option(False, help="rerun only the trials of --out that raised an error "
                                          "(their error records are replaced)"),
        max_error_share: float = typer.Option(0.02, min=0.0, max=1.0, help="stop once more than this share "
                                              "of the trials raised an error"),
        record: Path = typer.Option(None, help=RECORD_HELP),
        record_trials: str = typer.Option("0", help=RECORD_TRIALS_HELP)) -> None:
    """Run trials of a policy in simulation; every finished trial is one JSON line in --out.

    The trials are seeded scenes run in parallel workers (the real arm: ``nbv-mj robot-run``).
    A trial that raises is recorded with outcome ``error`` and the run goes on.
    """
    from nbv_mj.experiments.runner import RunSpec, run_trials

    recordings = _recordings(record, record_trials, trials)
    config, objects = _protocol_settings(protocol, set_, objects, scene)
    spec = RunSpec(policy, scene, objects, seed, checkpoint, config.to_dict(), protocol)
    from nbv_mj.grasping.checkpoint import load_checkpoint

    load_checkpoint(checkpoint)  # fail before starting workers
    from nbv_mj.cluster import prepare

    prepare(ray, record)  # join the cluster before anything is written
    if retry_errors and not out.is_file():
        raise NbvError(f"--retry-errors: results file {out} does not exist; give the --out of the run to retry")
    tally = run_trials(spec, trials, out, workers, force, max_error_share, retry_errors, recordings,
                       ray=ray)
    if retry_errors:
        typer.echo(f"retried {len(tally.retried)} error trials; results in {out}" if tally.retried
                   else f"no error trials in {out}; nothing to retry")
        return
    if tally.errors:
        typer.secho(f"warning: {tally.errors} trials in {out} raised an error (outcome 'error'); `nbv-mj report` "
                    "lists them, --retry-errors reruns them", fg=typer.colors.YELLOW, err=True)
    typer.echo(f"results in {out}")


@app.command("robot-run")
def robot_run(policy: str = typer.Option("nbv", help="nbv, initial-view, top-view or top-trajectory"),
              trials: int = typer.Option(1, min=1, help="episodes, each confirmed by the operator"),
              out: Path = typer.Option(Path("out/robot.jsonl"), help="JSONL results file (resumed if it exists)"),
              set_: list[str] = typer.Option(None, "--set", help="override a policy parameter: name=value"),
              checkpoint: str = typer.Option(None, help="VGN checkpoint (default: the shipped weights)"),
              host: str = typer.Option(None, help="FCI host name or IP of the Franka"),
              calibration: Path = typer.Option(None, help="hand-eye calibration YAML"),
              bbox: tuple[float, float, float, float, float, float] = typer.Option(
                  None, help="target box XMIN YMIN ZMIN XMAX YMAX ZMAX (m, base frame)"),
              bbox_file: Path = typer.Option(None, help="YAML/JSON file {min: [x, y, z], max: [x, y, z]}"),
              arm: str = typer.Option("panda", help="panda or fr3"),
              dry_run: bool = typer.Option(False, help="perceive and plan, send no motion"),
              record: Path = typer.Option(None, help=RECORD_HELP),
              record_trials: str = typer.Option("0", help=RECORD_TRIALS_HELP)) -> None:
    """Run a policy on the real Franka + RealSense: each trial is one episode, after the operator
    confirms, appended to --out as a simulated run's are (docs/hardware.md)."""
    from nbv_mj.experiments.hardware_run import run_franka_trials
    from nbv_mj.policies.config import check_policy

    check_policy(policy)  # before the arm is reached
    recordings = _recordings(record, record_trials, trials)
    run_franka_trials(policy, _policy_config(set_), trials, out, host, bbox, bbox_file, calibration, arm, dry_run,
                      checkpoint, recordings, report=typer.echo)


def _recordings(record: Path | None, record_trials: str, trials: int) -> dict[int, Path] | None:
    """The Rerun file of each trial that ``--record`` / ``--record-trials`` name."""
    if record is None:
        return None
    from nbv_mj.viz.rerun_recorder import recording_paths

    return recording_paths(record, record_trials, trials)


@app.command()
def report(files: list[Path] = typer.Argument(..., help="JSONL results files"),
           out: Path = typer.Option(Path("out/report"), help="output folder")) -> None:
    """Print the paper's Table II and write summary.json, table.md and plots."""
    from nbv_mj.experiments.report import write_report

    typer.echo(write_report(files, out))


compare_app = typer.Typer(no_args_is_help=True, help="Compare results files: trial for trial, policies' "
                          "outcomes on the same scenes, or detection settings.")
app.add_typer(compare_app, name="compare")


@compare_app.command("trials")
def compare_trials(old: Path = typer.Argument(..., help="a results file, or a directory of them"),
                   new: Path = typer.Argument(..., help="the same kind as OLD")) -> None:
    """Do two runs of the same trials agree on outcome, views and search time? Exit 1 if not."""
    from nbv_mj.experiments.compare import compare_trials as compare

    text, agree = compare(old, new)
    typer.echo(text)
    raise typer.Exit(code=0 if agree else 1)


@compare_app.command("outcomes")
def compare_outcomes(files: list[Path] = typer.Argument(..., help="results files, one per policy")) -> None:
    """Successes, stop reasons and paired aborts of policies run on the same scenes."""
    from nbv_mj.experiments.compare import outcome_comparison

    typer.echo(outcome_comparison(files))


@compare_app.command("thresholds")
def compare_thresholds(folders: list[Path] = typer.Argument(..., help="folders of top-view runs, each with "
                                                            "top-view.jsonl and its summary.json")) -> None:
    """SR / FR / AR per quality smoothing and detection threshold, as a markdown table."""
    from nbv_mj.experiments.compare import threshold_table

    typer.echo(threshold_table(folders))


@app.command()
def sweep(param: str = typer.Option("window", help="policy parameter to sweep"),
          values: str = typer.Option("4,8,12,16,20", help="comma-separated values"),
          policy: str = typer.Option("nbv"), scene: str = typer.Option("packed"),
          objects: str = typer.Option(None), trials: int = typer.Option(20, min=1),
          seed: int = seed_option(), workers: int = typer.Option(1, min=1),
          ray: str = typer.Option(None, help=RAY_HELP),
          out: Path = typer.Option(Path("out/sweep")),
          set_: list[str] = typer.Option(None, "--set", help="fixed overrides: name=value"),
          checkpoint: str = typer.Option(None),
          protocol: str = typer.Option("reference", help="reference or unfiltered (docs/protocol.md)")) -> None:
    """Sweep one parameter (paper Fig. 5): SR and search time against its value."""
    from nbv_mj.experiments.sweep import run_sweep

    config, objects = _protocol_settings(protocol, set_, objects, scene)
    from nbv_mj.cluster import prepare

    prepare(ray)
    rows = run_sweep(param, [v.strip() for v in values.split(",") if v.strip()], config, scene,
                     objects, trials, seed, workers, out, policy, checkpoint, protocol, ray)
    for value, r in rows.items():
        typer.echo(f"{param}={value}: SR {100 * r['sr']:.0f} %, search {r['search_s_mean']:.1f} s")


@app.command()
def demo(seed: int = seed_option("the trial's seed (the scene drawn for it)"),
         out: Path = typer.Option(Path("out/demo")),
         scene: str = typer.Option("packed"), objects: str = typer.Option(None),
         policy: str = typer.Option("nbv"),
         set_: list[str] = typer.Option(None, "--set", help="override a policy parameter: name=value"),
         checkpoint: str = typer.Option(None),
         protocol: str = typer.Option("reference", help="reference or unfiltered, as for run (docs/protocol.md)"),
         record: Path = typer.Option(None, help="also write a Rerun recording FILE.rrd (the viz extra)"),
         video: bool = typer.Option(True, help="write episode.mp4 (episode.gif without an encoder)")) -> None:
    """Run one seeded episode; write episode.png, episode.mp4, its depth frames and a one-line outcome."""
    from nbv_mj.experiments.demo import run_demo

    from nbv_mj.experiments.protocol import policy_config

    config = policy_config(protocol, set_)  # objects: the demo's own default (run_demo)
    typer.echo(run_demo(seed, out, scene, objects, policy, config, checkpoint, record, video, protocol))


@app.command()
def datagen(scene: str = typer.Option("packed", help="packed or pile"),
            objects: str = typer.Option("train", help="object set name or folder"),
            grasps: int = typer.Option(10_000, min=1, help="labelled grasps wanted in --out in total"),
            workers: int = typer.Option(0, min=0, help="worker processes (0 = one per CPU core)"),
            out: Path = typer.Option(Path("runs/datagen"), help="dataset folder (resumed if it exists)"),
            seed: int = seed_option(),
            grasps_per_scene: int = typer.Option(120, min=1),
            tsdf: str = typer.Option("warp", help="TSDF backend: warp or numpy"),
            ray: str = typer.Option(None, help=RAY_HELP),
            set_: list[str] = typer.Option(None, "--set", help=SET_HELP + ", e.g. trial.grasp_force=30")) -> None:
    """Self-supervised VGN grasp data in MuJoCo: scenes, fused TSDFs, labelled grasp trials.

    Stopped with Ctrl-C or SIGTERM it writes the finished scenes; the same command resumes.
    """
    from nbv_mj.cluster import prepare
    from nbv_mj.configs import with_overrides
    from nbv_mj.training.datagen import DatagenConfig, run_datagen

    config = with_overrides(DatagenConfig(scene=scene, objects=objects, grasps=grasps, out=str(out), workers=workers,
                                          seed=seed, grasps_per_scene=grasps_per_scene, tsdf_backend=tsdf, ray=ray),
                            set_ or [])
    prepare(ray)
    summary = run_datagen(config)
    typer.echo(summary)


@app.command()
def train(data: list[Path] = typer.Option(..., "--data", help="dataset folders (repeatable)"),
          val_data: list[Path] = typer.Option(None, "--val-data", help="validation dataset folders of "
                                              "held-out objects (repeatable; datagen --objects SET@heldout)"),
          epochs: int = typer.Option(30, min=1), out: Path = typer.Option(Path("runs/vgn.pt")),
          batch_size: int = typer.Option(16, min=1), lr: float = typer.Option(3e-4),
          device: str = typer.Option("auto", help="auto, cpu or cuda"), seed: int = seed_option(),
          time_limit: float = typer.Option(None, min=0.0, help="stop after the epoch that passes this many seconds"),
          shift_z: int = typer.Option(7, min=0, help="largest random upward shift of a training grid, voxels"),
          quality_sigma: float = typer.Option(1.0, min=0.0, help="train the quality after this Gaussian "
                                              "smoothing (voxels), as detection thresholds it; 0 = per voxel"),
          lr_schedule: str = typer.Option("cosine", help="cosine decay over --epochs / --time-limit, "
                                          "or constant"),
          input_mapping: str = typer.Option("observed", help="network input: observed (0.5*(v+1) where "
                                            "observed) or narrow_band (VGN's: only the truncation band)"),
          resume: bool = typer.Option(False, help="continue from <out>.state.pt (same data and settings)"),
          init: str = typer.Option(None, help="fine-tune: start from this checkpoint's weights "
                                   "(e.g. assets/weights/vgn.pt) instead of a random initialisation"),
          set_: list[str] = typer.Option(None, "--set", help=SET_HELP + ", e.g. width_weight=0.02")) -> None:
    """Train VGN on datagen shards (balanced, augmented), validated on held-out objects' data.

    Datagen grids have the table at the grid floor; the policy's grid floor lies 5 cm (6.7
    voxels) below the target, so the default upward shift covers both.
    """
    from nbv_mj.configs import with_overrides
    from nbv_mj.training.dataset import AugmentConfig
    from nbv_mj.training.train import TrainConfig
    from nbv_mj.training.train import train as train_vgn

    config = TrainConfig(epochs=epochs, batch_size=batch_size, lr=lr, device=device, seed=seed,
                         time_limit_s=time_limit, augment_config=AugmentConfig(max_shift_z=shift_z),
                         quality_sigma=quality_sigma, lr_schedule=lr_schedule,
                         init_checkpoint=init, input_mapping=input_mapping)
    result = train_vgn(data, out, with_overrides(config, set_ or []), val_data or (), resume)
    typer.echo(f"checkpoint {result.checkpoint}; curves {result.curves_png}")


@app.command()
def data(dirs: list[Path] = typer.Argument(..., help="dataset folders written by nbv-mj datagen")) -> None:
    """Scenes, grasps and positives per object set over dataset folders (their manifests' counts)."""
    from nbv_mj.training.dataset import counts_table

    typer.echo(counts_table(dirs))


@app.command()
def calibrate(checkpoint: str = typer.Option("shipped", help="VGN checkpoint, or 'shipped'"),
              data: list[Path] = typer.Option(..., "--data", help="dataset folders of held-out objects "
                                              "(repeatable; datagen --objects SET@heldout)"),
              out: Path = typer.Option(Path("out/calibration"), help="output folder"),
              device: str = typer.Option("cpu", help="cpu, cuda or auto")) -> None:
    """VGN's reliability on labelled grasps: predicted against measured success, precision at 0.9."""
    from nbv_mj.grasping.checkpoint import checkpoint_file
    from nbv_mj.training.reliability import calibrate as run_calibration
    from nbv_mj.training.reliability import summary_line

    typer.echo(summary_line(run_calibration(checkpoint_file(checkpoint), data, out, device), out))


@app.command("shift-prior")
def shift_prior(checkpoint: str = typer.Option(..., help="VGN checkpoint written by nbv-mj train, or 'shipped'"),
                out: Path = typer.Option(..., help="checkpoint file to write"),
                reference_share: float = typer.Option(None, help="the positive share to refer the quality to "
                                                      "(default: v3's training labels, 0.2652)")) -> None:
    """Refer a checkpoint's quality to another share of positive labels (the prior-shift correction)."""
    from nbv_mj.grasping.checkpoint import checkpoint_file
    from nbv_mj.grasping.score_prior import REFERENCE_POSITIVE_SHARE, shift_score_prior

    share = REFERENCE_POSITIVE_SHARE if reference_share is None else reference_share
    path, offset = shift_score_prior(checkpoint_file(checkpoint), out, share)
    typer.echo(f"{checkpoint} -> {path}: quality logit {offset:+.4f}")


@app.command("import-vgn")
def import_vgn(src: Path = typer.Argument(..., help="VGN's ConvNet state dict (e.g. vgn_conv.pth)"),
               out: Path = typer.Option(..., help="checkpoint file to write")) -> None:
    """Import VGN's own weights as a checkpoint with the authors' conventions (for --checkpoint)."""
    from nbv_mj.grasping.vgn_weights import import_vgn as write_checkpoint

    typer.echo(f"{src} -> {write_checkpoint(src, out)} (VGN's conventions: grasp frame closing along y, "
               "finger-base grasp point, corner voxels, front-of-surface mask, narrow-band input)")


@app.command()
def clutter(scene: str = typer.Option("packed", help="packed or pile"),
            rounds: int = typer.Option(100, min=1), objects: str = typer.Option("test"),
            seed: int = seed_option(), views: int = typer.Option(1, min=1, help="views fused per grasp"),
            threshold: float = typer.Option(0.9, min=0.0, max=1.0, help="VGN quality threshold"),
            checkpoint: str = typer.Option(None, help="VGN checkpoint, or 'shipped' (the default)"),
            grid_floor: float = typer.Option(0.0, min=0.0, max=0.25, help="how far the TSDF's floor lies "
                                             "below the table, m (VGN's benchmark: 0.05)"),
            out: Path = typer.Option(Path("out/clutter.json")),
            ray: str = typer.Option(None, help=RAY_HELP),
            set_: list[str] = typer.Option(None, "--set", help=SET_HELP + ", e.g. view_polar_deg=45")) -> None:
    """VGN's clutter-removal benchmark with the free-floating hand: GSR and DR."""
    from nbv_mj.cluster import prepare
    from nbv_mj.configs import with_overrides
    from nbv_mj.grasping.checkpoint import checkpoint_option
    from nbv_mj.training.clutter import ClutterConfig, run_clutter

    config = with_overrides(ClutterConfig(scene=scene, objects=objects, rounds=rounds, seed=seed, views=views,
                                          detection_threshold=threshold, checkpoint=checkpoint_option(checkpoint),
                                          grid_floor=grid_floor),
                            set_ or [])
    prepare(ray)
    summary = run_clutter(config, out, ray)
    typer.echo(f"{scene}: GSR {100 * summary['gsr']:.1f} %, DR {100 * summary['dr']:.1f} % "
               f"over {summary['rounds']} rounds, {summary['attempts']} attempts -> {out}")


if __name__ == "__main__":
    app()
