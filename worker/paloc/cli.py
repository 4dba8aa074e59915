"""The core ``paloc`` command line: one typer app, one module per subcommand under ``commands/``.

The service commands (serve, worker, admin, submit, score) belong to ``paloc_server``, whose
``paloc_server.cli`` adds them to this app; the installed ``paloc`` command is that one.

Command modules import heavy libraries (open3d, gtsam) inside the command body, so that
``paloc --help`` stays fast. Expected failures (``PalocError``) print one line and exit 2.
"""

from __future__ import annotations

import sys

import typer

from paloc.commands import (
    certificate,
    convert_ouster,
    evaluate,
    export,
    inspect,
    run,
    simulate,
    view,
)
from paloc.errors import PalocError

app = typer.Typer(
    name="paloc",
    help="Prior-map-assisted ground-truth trajectories and SLAM evaluation.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Prior-map-assisted ground-truth trajectories and SLAM evaluation."""


@app.command("version")
def version(
    packages: bool = typer.Option(
        False,
        "--packages",
        help="Also the Python version and every installed dependency of paloc[server], "
        "one name==version a line (compare two installs, e.g. the image and a machine).",
    ),
) -> None:
    """Print the package version."""
    from paloc import __version__

    typer.echo(__version__)
    if packages:
        from paloc.versions import version_lines

        typer.echo("\n".join(version_lines()))


app.command("inspect")(inspect.inspect)
app.command("run")(run.run)
app.command("eval")(evaluate.evaluate)
app.command("eval-map")(evaluate.evaluate_map)
app.command("simulate")(simulate.simulate)
app.command("view")(view.view)
app.command("export")(export.export)
app.command("certificate")(certificate.certificate)
app.command("convert-ouster")(convert_ouster.convert_ouster)


def main(cli: typer.Typer = app) -> None:
    """Run ``cli``; a ``PalocError`` is one line on stderr and exit status 2."""
    try:
        cli(standalone_mode=True)
    except PalocError as error:
        typer.echo(f"error: {error}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
