"""Report figures: written as PNG + SVG; the diagnostics CSV reader accepts any column subset."""

from __future__ import annotations

import numpy as np
import pytest

from paloc.errors import InputFileError
from paloc.eval.map_metrics import evaluate_maps
from paloc.eval.plots import plot_degeneracy, plot_map_histogram, read_diagnostics


def test_diagnostics_subsets_and_aliases(tmp_path) -> None:
    p = tmp_path / "d.csv"
    p.write_text("T,s_x,Map_Mode,other\n1.0,0.5,full,x\n2.0,,skipped,y\n")
    d = read_diagnostics(p)
    assert d["t"].tolist() == [1.0, 2.0]
    assert d["s_x"][0] == 0.5 and np.isnan(d["s_x"][1])
    assert d["map_factor"].tolist() == ["full", "skipped"]
    files = plot_degeneracy(p, tmp_path / "deg")
    assert [f.suffix for f in files] == [".png", ".svg"] and all(
        f.stat().st_size > 0 for f in files
    )


@pytest.mark.parametrize(
    "content,match",
    [
        ("frame,d_e\n0,0.1\n", "needs a 't' column"),
        ("t,d_e\n0,abc\n", "line 2: column 'd_e' value 'abc' is not a number"),
        ("t,other\n0,1\n", "none of d_e"),
    ],
)
def test_diagnostics_errors(tmp_path, content: str, match: str) -> None:
    p = tmp_path / "d.csv"
    p.write_text(content)
    with pytest.raises(InputFileError, match=match):
        plot_degeneracy(p, tmp_path / "deg")


def test_map_histogram(tmp_path) -> None:
    rng = np.random.default_rng(0)
    ref = rng.random((2000, 3))
    ev = evaluate_maps(ref, ref + rng.normal(0, 0.01, ref.shape))
    files = plot_map_histogram(ev, tmp_path / "hist")
    assert files[1].read_text().startswith("<?xml")
