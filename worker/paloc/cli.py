"""The core ``paloc`` command line: one typer app, one module per subcommand under ``commands/``.

The service commands (serve, worker, admin, submit, score) belong to ``paloc_server``, whose
``paloc_server.cli`` adds them to this app; the installed ``paloc`` command is that one.

Command modules import heavy libraries (open3d, gtsam) inside the command body, so that
``paloc --help`` stays fast. Expected failures (``PalocError``) print one line and exit 2.
"""

from __future__ import annotations

import sys

import typer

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


# Each subcommand module registers here: app.command("name")(module.function)
app.command("inspect")(__import__("paloc.commands.inspect", fromlist=["inspect"]).inspect)
app.command("run")(__import__("paloc.commands.run", fromlist=["run"]).run)
app.command("eval")(__import__("paloc.commands.evaluate", fromlist=["x"]).evaluate)
app.command("eval-map")(__import__("paloc.commands.evaluate", fromlist=["x"]).evaluate_map)
app.command("simulate")(__import__("paloc.commands.simulate", fromlist=["x"]).simulate)
app.command("view")(__import__("paloc.commands.view", fromlist=["x"]).view)
app.command("export")(__import__("paloc.commands.export", fromlist=["x"]).export)
app.command("certificate")(__import__("paloc.commands.certificate", fromlist=["x"]).certificate)
app.command("convert-ouster")(
    __import__("paloc.commands.convert_ouster", fromlist=["x"]).convert_ouster
)


def main(cli: typer.Typer = app) -> None:
    """Run ``cli``; a ``PalocError`` is one line on stderr and exit status 2."""
    try:
        cli(standalone_mode=True)
    except PalocError as error:
        typer.echo(f"error: {error}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
