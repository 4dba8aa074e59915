"""The certificate: one self-contained page, the same bytes for the same run, stating the
verdict, the uncertified and degenerate spans, the inputs' sha256 and the thresholds; it
prints to PDF in Debian's chromium."""

from __future__ import annotations

import csv
import hashlib
import json
import re
from pathlib import Path

import pytest

from helpers.export_runs import simulated_sequence, truth_run
from paloc.export.certificate import certificate_html, write_certificate


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("cert")
    run = truth_run(root, simulated_sequence(root / "sim"), bridged=slice(30, 40))
    info = json.loads((run / "run.json").read_text())
    info.update(
        quality={"verdict": "degraded", "certified_coverage": 0.875, "longest_gap_s": 1.0,
                 "reasons": ["1.0 s bridged"], "thresholds": {"pass_coverage": 0.99}},
        config={"preset": "vlp16", "quality": {"max_sigma": 0.03}},
        config_hash="abc123", versions={"paloc": "0.1.0"},
    )  # fmt: skip
    (run / "run.json").write_text(json.dumps(info))
    rows = list(csv.DictReader((run / "diagnostics.csv").open()))
    for row in rows:
        row["flagged_axes"] = "x" if 50 <= int(row["frame"]) < 55 else ""
    with open(run / "diagnostics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, [*rows[0].keys()])
        writer.writeheader()
        writer.writerows(rows)
    return run


def test_the_page_states_verdict_spans_inputs_and_thresholds(run) -> None:
    page = certificate_html(run)
    assert page == certificate_html(run)  # the same bytes for the same run
    assert re.search(r'id="verdict"[^>]*>DEGRADED<', page)
    assert "87.5 %" in page and "10 bridged" in page and "1.0 s bridged" in page
    bag = json.loads((run / "run.json").read_text())["bag"]
    digest = hashlib.sha256(Path(bag).read_bytes()).hexdigest()
    assert digest in page and "abc123" in page and "max_sigma" in page and "pass_coverage" in page
    assert "<td>x</td><td>5</td>" in page  # the degenerate segment: weak x over 5 frames
    assert "<script" not in page and "http" not in page.replace("http-equiv", "")  # no resource


def test_inputs_given_by_the_caller_replace_the_files(run) -> None:
    page = certificate_html(run, [("bag", "walk.bag", "1.0 MB", "f" * 64)], "walk")
    assert "walk.bag" in page and "f" * 64 in page and "Ground-truth certificate: walk" in page


@pytest.mark.browser
def test_the_cli_prints_it_to_pdf(run, tmp_path) -> None:
    import subprocess
    import sys

    command = [sys.executable, "-m", "paloc.cli", "certificate", str(run), "-o", "c.html"]
    out = subprocess.run(
        [*command, "--pdf", "c.pdf"], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "c.pdf").read_bytes().startswith(b"%PDF")
    assert (tmp_path / "c.html").read_text() == certificate_html(run)
    assert (
        write_certificate(run, tmp_path / "again.html").read_bytes()
        == (tmp_path / "c.html").read_bytes()
    )
