"""``paloc score``: score a SLAM trajectory against a run's ground truth on the service."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from paloc.commands.submit import Server, Token


def score(
    estimate: Annotated[
        Path, typer.Argument(exists=True, dir_okay=False, help="TUM, KITTI or EuRoC trajectory")
    ],
    run: Annotated[int, typer.Option("--run", help="run whose trajectory is the ground truth")],
    server: Server = "http://127.0.0.1:8000",
    token: Token = "",
    max_ate: Annotated[float | None, typer.Option("--max-ate", help="fail above (m)")] = None,
    align: Annotated[str, typer.Option("--align", help="se3, sim3, origin, none")] = "se3",
    fmt: Annotated[str, typer.Option("--format", help="auto, tum, kitti, euroc")] = "auto",
    label: Annotated[str, typer.Option("--label", help="name on the leaderboard")] = "",
    map: Annotated[Path | None, typer.Option("--map", help="estimated map for ACC/COM")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the whole report")] = False,
) -> None:
    """Print ATE/RPE; exit 1 if the ATE RMSE exceeds --max-ate."""
    from paloc.commands.service_client import fail, one_line_errors, open_client
    from paloc_server.scoring import headline

    client = open_client(server, token)
    with one_line_errors(server):
        try:
            evaluation = client.evaluate(
                run, estimate, label or estimate.stem, {"align": align, "format": fmt}, map
            )
        finally:
            client.close()
    ate, rpe = headline(evaluation["report"])
    if as_json:
        typer.echo(json.dumps(evaluation["report"], indent=2))
    typer.echo(f"evaluation {evaluation['id']}: ATE RMSE {_metres(ate)}, RPE RMSE {_metres(rpe)}")
    if max_ate is not None and (ate is None or ate > max_ate):
        fail(f"ATE {_metres(ate)} is above the limit of {max_ate} m")


def _metres(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4f} m"
