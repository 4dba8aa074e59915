"""``paloc benchmark submit``: one trajectory per sequence of a benchmark, uploaded resumably
(tus) and scored at once; with ``--wait`` the scores are printed and gate the CI job.

Exit status: 0 scored (and within the thresholds), 1 the service refused the submission or
could not be reached, 2 bad input, 4 a threshold failed, 5 the daily quota is used up (try
again later; the reason says when).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from paloc.errors import ConfigError
from paloc_server.commands.submit import Server, Token

EXIT_THRESHOLD, EXIT_QUOTA = 4, 5
SUFFIXES = (".tum", ".txt", ".csv", ".kitti", ".zip")

app = typer.Typer(help="Benchmarks: submit trajectories to a suite and gate on the scores.")


def submission_files(directory: Path) -> list[Path]:
    files = sorted(p for p in directory.iterdir() if p.is_file() and p.suffix.lower() in SUFFIXES)
    if not files:
        raise ConfigError(
            str(directory), f"no trajectory files ({', '.join(SUFFIXES)}) in this directory"
        )
    return files


def _suite(client: Any, suite: str) -> dict[str, Any]:
    """The suite named ``suite`` (or with that id)."""
    from paloc_server.client import ServiceError

    for row in client.get("/suites"):
        if row["name"] == suite or str(row["id"]) == suite:
            return client.get(f"/suites/{row['id']}")
    raise ServiceError(404, f"no benchmark named {suite!r}")


def _metres(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4f} m"


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{value * 100:.1f} %"


def report_lines(result: dict[str, Any], suite: dict[str, Any]) -> list[str]:
    lines = [
        f"  {s['sequence']}{' (hidden)' if s.get('hidden') else ''}: ATE {_metres(s['ate_rmse'])}"
        f", RPE {_metres(s['rpe_rmse'])}, coverage {_percent(s['coverage'])}"
        f", score {s['score']:.2f}{'; ' + s['error'] if s.get('error') else ''}"
        for s in result["sequences"]
    ]
    lines.append(
        f"submission {result['id']} to {suite['name']} v{result['version']}: score "
        f"{result['score']:.2f}, ATE {_metres(result['ate_rmse'])}, coverage "
        f"{_percent(result['coverage'])} (evaluator {result['evaluator_version']})"
    )
    return lines


def threshold_failure(
    result: dict[str, Any], max_ate: float | None, min_score: float | None
) -> str | None:
    ate, score = result.get("ate_rmse"), result.get("score") or 0.0
    if max_ate is not None and (ate is None or ate > max_ate):
        worst = max(result["sequences"], key=lambda s: s["ate_rmse"] or float("inf"))
        return (
            f"ATE {_metres(ate)} is above --max-ate {max_ate} m "
            f"(worst sequence {worst['sequence']}: {_metres(worst['ate_rmse'])})"
        )
    if min_score is not None and score < min_score:
        return f"score {score:.2f} is below --min-score {min_score}"
    return None


def _quota_refusal(suite: dict[str, Any]) -> str | None:
    quota = suite.get("quota_per_day")
    if quota is not None and suite.get("submissions_today", 0) >= quota:
        return (
            f"quota: {quota} submissions per day to benchmark {suite['name']!r} are used up "
            f"(you made {suite['submissions_today']} in the last 24 h)"
        )
    return None


def _stop(message: str, status: int) -> None:
    typer.echo(f"error: {message}", err=True)
    sys.exit(status)


@app.command("submit")
def submit(
    suite: Annotated[str, typer.Argument(help="benchmark name (or id)")],
    directory: Annotated[
        Path,
        typer.Argument(
            exists=True,
            file_okay=False,
            help="NAME.tum per sequence (.txt .csv .kitti too), or a zip",
        ),
    ],
    label: Annotated[str, typer.Option("--label", help="method name on the leaderboard")] = "",
    wait: Annotated[bool, typer.Option("--wait", help="print the scores and gate on them")] = False,
    max_ate: Annotated[
        float | None, typer.Option("--max-ate", help="fail above this overall ATE (m)")
    ] = None,
    min_score: Annotated[
        float | None, typer.Option("--min-score", help="fail below this overall score")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the whole result")] = False,
    server: Server = "http://127.0.0.1:8000",
    token: Token = "",
) -> None:
    """Upload the directory's trajectories as one submission; with --wait print the scores
    per sequence and overall, and exit 4 when --max-ate or --min-score fails."""
    from paloc_server.client import ServiceError
    from paloc_server.commands.service_client import one_line_errors, open_client

    if (max_ate is not None or min_score is not None) and not wait:
        raise ConfigError("--max-ate/--min-score", "thresholds need --wait")
    files = submission_files(directory)
    client = open_client(server, token)
    with one_line_errors(server):
        try:
            info = _suite(client, suite)
            refusal = _quota_refusal(info)
            if refusal:
                _stop(refusal, EXIT_QUOTA)
            uploads = [client.upload(path, "trajectory")["id"] for path in files]
            result = client.post(
                f"/suites/{info['id']}/submissions/uploads",
                json={"label": label, "uploads": uploads},
            )
        except ServiceError as error:
            if error.status == 429:
                _stop(str(error).removeprefix("HTTP 429: "), EXIT_QUOTA)
            raise
        finally:
            client.close()
    if not wait:
        typer.echo(f"submission {result['id']} to {info['name']}: score {result['score']:.2f}")
        return
    if as_json:
        typer.echo(json.dumps(result, indent=2))
    for line in report_lines(result, info):
        typer.echo(line)
    failure = threshold_failure(result, max_ate, min_score)
    if failure:
        _stop(failure, EXIT_THRESHOLD)
