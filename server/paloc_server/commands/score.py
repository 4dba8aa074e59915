"""``paloc score``: score a SLAM trajectory against a run's ground truth on the service."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from paloc_server.commands.submit import Server, Token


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
    all_frames: Annotated[
        bool,
        typer.Option(
            "--all-frames",
            help="score against every ground-truth pose, not only the certified ones",
        ),
    ] = False,
) -> None:
    """Print ATE/RPE against the run's certified poses (every pose with --all-frames), and a
    warning when the ground truth's quality verdict is not pass; exit 1 if the ATE RMSE
    exceeds --max-ate."""
    from paloc_server.commands.service_client import fail, one_line_errors, open_client
    from paloc_server.services.scoring import headline

    client = open_client(server, token)
    params = {"align": align, "format": fmt, "frames": "all" if all_frames else "certified"}
    with one_line_errors(server):
        try:
            evaluation = client.evaluate(run, estimate, label or estimate.stem, params, map)
        finally:
            client.close()
    ate, rpe = headline(evaluation["report"])
    if as_json:
        typer.echo(json.dumps(evaluation["report"], indent=2))
    typer.echo(f"evaluation {evaluation['id']}: ATE RMSE {_metres(ate)}, RPE RMSE {_metres(rpe)}")
    warning = ground_truth_warning(evaluation["report"].get("ground_truth") or {})
    if warning:
        typer.echo(f"warning: {warning}", err=True)
    if max_ate is not None and (ate is None or ate > max_ate):
        fail(f"ATE {_metres(ate)} is above the limit of {max_ate} m")


def ground_truth_warning(note: dict) -> str | None:
    """What a score against a ground truth that is not certified throughout must say."""
    verdict, frames = note.get("verdict"), str(note.get("frames"))
    if verdict == "pass" and note.get("poses") == note.get("total"):
        return None
    if verdict is None:
        quality = "has no quality verdict"
    else:
        coverage = note.get("certified_coverage") or 0.0
        quality = f"is {verdict.upper()} ({coverage * 100:.1f} % of its frames certified)"
    if frames == "certified":
        used = f"{note.get('poses')} of its {note.get('total')} poses (the certified ones)"
    elif frames == "all":
        used = f"all {note.get('total')} poses, uncertified ones included"
    else:
        used = f"all {note.get('total')} poses (it has no per-frame status)"
    return f"run {note.get('run_id')}'s ground truth {quality}; scored against {used}"


def _metres(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4f} m"
