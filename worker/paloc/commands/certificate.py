"""``paloc certificate``: the page to publish with a run's ground truth (HTML, and PDF)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def certificate(
    run_dir: Annotated[Path, typer.Argument(help="Run output directory (has trajectory.tum).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The HTML page to write.")],
    pdf: Annotated[
        Path | None, typer.Option(help="Also print it to this PDF (Debian's chromium).")
    ] = None,
    title: Annotated[str | None, typer.Option(help="The sequence's name on the page.")] = None,
) -> None:
    """Write the run's certificate: verdict, coverage, certification along time, top view,
    sigma along the path, degenerate segments, the inputs' sha256, engine version, config hash
    and thresholds; one self-contained page."""
    from paloc.export.certificate import write_certificate

    page = write_certificate(run_dir, out, title=title)
    typer.echo(f"certificate -> {page}")
    if pdf is not None:
        from paloc.viewer.chromium import find_chromium, print_to_pdf

        if find_chromium() is None:
            from paloc.errors import ConfigError

            raise ConfigError("--pdf", "no chromium to print with (apt-get install chromium)")
        typer.echo(f"pdf -> {print_to_pdf(page.resolve().as_uri(), pdf)}")
