"""The ``nbv-mj`` command line."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering unless the user chose otherwise

import typer  # noqa: E402

from nbv_mj.errors import NbvError  # noqa: E402

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Closed-loop next-best-view grasping in MuJoCo.")


def _fail(err: Exception) -> None:
    typer.secho(f"error: {err}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


@app.callback()
def main() -> None:
    """Closed-loop next-best-view grasping in MuJoCo."""


@app.command()
def version() -> None:
    """Print the package version."""
    from nbv_mj import __version__

    typer.echo(__version__)


@app.command()
def scene(scene: str = typer.Option("packed", help="packed, pile or a scene .yaml file"),
          seed: int = typer.Option(0, help="scene seed"),
          objects: str = typer.Option(None, help="object set name (train, test, vgn-packed, vgn-pile) or a folder"),
          out: Path = typer.Option(Path("out/scene"), help="output folder")) -> None:
    """Generate a scene, pick the target, and save scene.json, depth.png and segmentation.png."""
    from nbv_mj.sim.snapshot import snapshot_scene

    try:
        s = snapshot_scene(scene, seed, out, objects)
    except NbvError as err:
        _fail(err)
    typer.echo(f"{s.kind} scene seed {s.seed}: {len(s.objects)} objects, target {s.target} -> {out}")


@app.command()
def objects(out: Path = typer.Option(Path("assets/objects"), help="output folder"),
            seed: int = typer.Option(0, help="generator seed"),
            n_train: int = typer.Option(40, help="objects in the train split"),
            n_test: int = typer.Option(20, help="objects in the test split")) -> None:
    """Regenerate the project's own object set (meshes + CoACD decomposition)."""
    from nbv_mj.sim.object_generator import generate_object_set

    generate_object_set(out, seed, n_train, n_test)
