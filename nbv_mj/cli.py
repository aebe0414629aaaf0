"""The ``nbv-mj`` command line."""

from __future__ import annotations

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Closed-loop next-best-view grasping in MuJoCo.")


@app.command()
def version() -> None:
    """Print the package version."""
    from nbv_mj import __version__

    typer.echo(__version__)


@app.callback()
def main() -> None:
    """Closed-loop next-best-view grasping in MuJoCo."""
