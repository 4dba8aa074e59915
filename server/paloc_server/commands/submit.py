"""``paloc submit``: upload a bag and a map, start a run, optionally wait and download."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from paloc.commands.options import InitialPose, InitialPoseFile

if TYPE_CHECKING:
    from paloc_server.client import Client

Server = Annotated[str, typer.Option("--server", envvar="PALOC_SERVER", help="service URL")]
Token = Annotated[str, typer.Option("--token", envvar="PALOC_TOKEN", help="API token")]
Bag = Annotated[Path, typer.Argument(exists=True, dir_okay=False, help="bag to process")]
MapFile = Annotated[Path, typer.Option("--map", exists=True, dir_okay=False, help="prior map")]
Preset = Annotated[str, typer.Option("--preset", help="sensor preset")]
Wait = Annotated[bool, typer.Option("--wait", help="wait, then download results")]
Out = Annotated[Path, typer.Option("--out", help="where --wait puts results")]
Timeout = Annotated[float | None, typer.Option("--timeout", help="seconds for --wait")]
Sets = Annotated[list[str] | None, typer.Option("--set", help="engine override a.b=VALUE")]
KeepRunning = Annotated[
    bool,
    typer.Option(
        "--keep-running", help="after --timeout, leave the run computing (default: cancel it)"
    ),
]
MinCoverage = Annotated[
    float | None,
    typer.Option(
        "--min-coverage",
        help="with --wait: exit 4 when the certified coverage (0-1) is below this",
    ),
]
AllowDegraded = Annotated[
    bool, typer.Option("--allow-degraded", help="with --wait: exit 0 on a degraded verdict")
]
OUTPUTS = ("trajectory_tum", "trajectory_kitti", "report", "diagnostics", "assembled_map")


def _progress_line(run: dict) -> str:
    p = run.get("progress") or {}
    done, total = p.get("frames_done"), p.get("frames_total")
    frames = f" {done}/{total} frames" if total else ""
    eta = f" ETA {p['eta_s']:.0f} s" if p.get("eta_s") is not None else ""
    return f"run {run['id']}: {run['state']} {p.get('stage') or ''}{frames}{eta}"


def submit(
    bag: Bag,
    map: MapFile,
    server: Server = "http://127.0.0.1:8000",
    token: Token = "",
    preset: Preset = "",
    wait: Wait = False,
    out: Out = Path("."),
    timeout: Timeout = None,
    sets: Sets = None,
    initial_pose: InitialPose = None,
    initial_pose_file: InitialPoseFile = None,
    keep_running: KeepRunning = False,
    min_coverage: MinCoverage = None,
    allow_degraded: AllowDegraded = False,
) -> None:
    """Upload BAG and MAP, queue a run. With --wait: download its results and print its
    quality verdict; exit 0 on pass, 3 degraded, 4 fail, 1 when the run failed."""
    from paloc.commands.options import initial_pose as pose_option
    from paloc.engine.config_loader import deep_merge, load_config, parse_overrides
    from paloc_server.client import sidecar_overrides
    from paloc_server.commands.service_client import one_line_errors, open_client

    _check_verdict_flags(wait, min_coverage, allow_degraded)
    overrides = deep_merge(sidecar_overrides(bag), parse_overrides(sets or []))
    # what the service refuses at run creation, refused before gigabytes are uploaded
    load_config(preset=preset or None, overrides=overrides)
    pose = pose_option(initial_pose, initial_pose_file)
    client = open_client(server, token)
    with one_line_errors(server):
        try:
            initial = None if pose is None else pose.reshape(-1).tolist()
            run = _queue_run(client, bag, map, preset, overrides, initial)
            if not wait:
                return
            run = _wait_and_download(client, run, out, timeout, keep_running)
        finally:
            client.close()
    _report_verdict(run, allow_degraded, min_coverage)


def _check_verdict_flags(wait: bool, min_coverage: float | None, allow_degraded: bool) -> None:
    """The verdict options are checked before anything is uploaded, and need --wait."""
    from paloc.commands.verdict import check_min_coverage
    from paloc.errors import ConfigError

    check_min_coverage(min_coverage)
    if not wait and (min_coverage is not None or allow_degraded):
        flag = "--min-coverage" if min_coverage is not None else "--allow-degraded"
        raise ConfigError(flag, "needs --wait (the verdict is known once the run is done)")


def _queue_run(
    client: Client,
    bag: Path,
    map: Path,
    preset: str,
    overrides: dict[str, Any],
    initial_pose: list[float] | None,
) -> dict:
    """Upload the bag and the map (progress on stderr) and queue a run of them."""

    def show(done: int, total: int) -> None:
        typer.echo(f"\r  {done / 2**20:,.0f} / {total / 2**20:,.0f} MiB", nl=False, err=True)

    typer.echo(f"uploading {bag.name}", err=True)
    sequence = client.upload(bag, "sequence", progress=show)
    typer.echo(f"\nuploading {map.name}", err=True)
    prior_map = client.upload(map, "map", progress=show)
    typer.echo("", err=True)
    run = client.create_run(
        sequence["resource_id"], prior_map["resource_id"], preset, overrides, initial_pose
    )
    typer.echo(f"run {run['id']} queued")
    return run


def _wait_and_download(
    client: Client, run: dict, out: Path, timeout: float | None, keep_running: bool
) -> dict:
    """Wait for the run (each new progress line on stderr), then download its outputs; a run
    that did not succeed, or a timeout (the run cancelled unless ``keep_running``), fails."""
    from paloc_server.commands.service_client import fail

    last = ""

    def report(update: dict) -> None:
        nonlocal last
        line = _progress_line(update)
        if line != last:
            typer.echo(line, err=True)
            last = line

    try:
        run = client.wait(run["id"], report, timeout_s=timeout)
    except TimeoutError as error:
        if not keep_running:
            client.cancel(run["id"])
        fail(f"{error}; {'left running' if keep_running else 'cancelled'}")
    if run["state"] != "succeeded":
        fail(f"run {run['id']} {run['state']}: {run.get('error')}")
    for artifact in run["artifacts"]:
        if artifact["kind"] in OUTPUTS:
            path = client.download(run["id"], artifact["kind"], out / artifact["filename"])
            typer.echo(f"{artifact['kind']}: {path}")
    return run


def _report_verdict(run: dict, allow_degraded: bool, min_coverage: float | None) -> None:
    """The verdict line (stdout on pass, stderr otherwise) and the exit code it calls for."""
    from paloc.commands.verdict import segment_lines, verdict_exit, verdict_line

    quality = run.get("quality")
    code, why = verdict_exit(quality, allow_degraded, min_coverage)
    status = " (partial)" if run.get("engine_status") == "partial" else ""
    line = f"run {run['id']}{status}: {verdict_line(quality, (quality or {}).get('ended_early'))}"
    typer.echo(line, err=quality is None or quality.get("verdict") != "pass")
    for detail in segment_lines(quality):
        typer.echo(detail, err=True)
    if code:
        typer.echo(f"error: {why}", err=True)
        raise typer.Exit(code)
