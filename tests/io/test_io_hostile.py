"""Lying, truncated and hostile input files: every reader refuses them with one line.

The corpus (``helpers.hostile_files``) covers every format the readers take: maps (PCD
ascii/binary/binary_compressed, PLY, LAS, LAZ, E57), bags (ROS1, MCAP, SQLite, with lying
PointCloud2 messages inside), Ouster pcaps and trajectory files. Each file must be refused
with an ``InputFileError`` whose message is one line naming the file; through the library
entry points, through ``paloc inspect`` (in process for all of them, as a subprocess for a
few) and, in ``tests/server``, through the upload inspection. Timing is not asserted
tightly (the machine may be loaded): a refusal must not hang (20 s); the measured times are
``benchmarks/bench_hostile_files.py``'s job. Memory is bounded by running the corpus in a
subprocess whose address space is limited to 512 MiB beyond what its imports take.
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from helpers.hostile_files import (
    BAG_FORMATS,
    DIR_FORMATS,
    MAP_FORMATS,
    TRAJECTORY_FORMATS,
    hostile_files,
    mutated,
    refuse,
    valid_files,
)
from paloc.cli import app
from paloc.errors import PalocError

HANG = 20.0  # s: "does not hang", generous for a loaded 2-core machine
FORMATS = (*MAP_FORMATS, *BAG_FORMATS, *DIR_FORMATS, "pcap", *TRAJECTORY_FORMATS)
TESTS = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return hostile_files(tmp_path_factory.mktemp("hostile"))


def _one_line_naming(message: str, path: Path) -> bool:
    return "\n" not in message.strip() and str(path) in message


def test_corpus_covers_every_format(corpus):
    by_format = collections.Counter(c.format for c in corpus)
    assert len(corpus) >= 200
    assert set(by_format) == set(FORMATS)
    kinds = {c.kind for c in corpus}
    for kind in ("zero-length", "wrong-magic", "garbage", "bz2-bomb", "zstd-bomb", "cut-3"):
        assert kind in kinds
    assert all(c.path.is_file() or c.format in DIR_FORMATS for c in corpus)
    assert len({c.path for c in corpus}) == len(corpus)


def test_the_files_the_corpus_is_made_from_still_read(tmp_path):
    from helpers.hostile_files import READERS

    for case in valid_files(tmp_path):
        READERS[case.format](case.path)  # raises on a refusal


@pytest.mark.parametrize("fmt", FORMATS)
def test_library_refuses_each_file(corpus, fmt):
    problems = []
    for case in (c for c in corpus if c.format == fmt):
        start = time.perf_counter()
        try:
            message = refuse(case)
        except AssertionError as error:
            problems.append(str(error))
            continue
        took = time.perf_counter() - start
        if not _one_line_naming(message, case.path):
            problems.append(f"{case.id}: not one line naming the file: {message!r}")
        if took > HANG:
            problems.append(f"{case.id}: took {took:.1f} s")
    assert not problems, "\n".join(problems)


_BOUNDED = """
import json, resource, sys, time
sys.path.insert(0, sys.argv[1])
from helpers.hostile_files import Hostile, refuse
from paloc.io import bag_reader, map_loader, ouster_info, trajectory_io  # noqa: F401
import laspy, lazrs, open3d, pye57  # noqa: F401 - imported before the limit is set
vm = int(open("/proc/self/status").read().split("VmSize:")[1].split()[0]) * 1024
limit = vm + 512 * 2**20
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
for line in sys.stdin:
    path, fmt, kind = json.loads(line)
    start = time.perf_counter()
    try:
        out = {"message": refuse(Hostile(__import__("pathlib").Path(path), fmt, kind))}
    except BaseException as error:
        out = {"error": f"{type(error).__name__}: {error}"}
    out["seconds"] = time.perf_counter() - start
    print(json.dumps(out), flush=True)
"""


def test_refusals_fit_in_bounded_memory(corpus):
    """The whole corpus in one subprocess whose address space may grow by 512 MiB only; a
    MemoryError on the way to a refusal counts as a failure (``refuse`` checks)."""
    lines = "".join(json.dumps([str(c.path), c.format, c.kind]) + "\n" for c in corpus)
    result = subprocess.run(
        [sys.executable, "-c", _BOUNDED, str(TESTS)],
        input=lines,
        capture_output=True,
        text=True,
        timeout=HANG * 30,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    outcomes = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(outcomes) == len(corpus), result.stderr[-2000:]
    problems = [
        f"{case.id}: {out['error']}"
        for case, out in zip(corpus, outcomes, strict=True)
        if "error" in out
    ]
    assert not problems, "\n".join(problems)


RUNNER = CliRunner()


@pytest.mark.parametrize("fmt", (*MAP_FORMATS, *BAG_FORMATS, *DIR_FORMATS, "pcap"))
def test_inspect_refuses_each_file(corpus, fmt):
    """``paloc inspect`` (in process): a PalocError naming the file, nothing printed."""
    problems = []
    for case in (c for c in corpus if c.format == fmt):
        result = RUNNER.invoke(app, ["inspect", str(case.path)])
        error = result.exception
        if not isinstance(error, PalocError):
            problems.append(f"{case.id}: exit {result.exit_code}, {error!r}")
        elif not _one_line_naming(str(error), case.path):
            problems.append(f"{case.id}: not one line naming the file: {error}")
    assert not problems, "\n".join(problems)


def _cli(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "paloc.cli", "inspect", str(path)],
        capture_output=True,
        text=True,
        timeout=HANG,
        env={**os.environ, "COLUMNS": "200"},
    )


def _check_cli(path: Path) -> None:
    result = _cli(path)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(path) in lines[0], lines


@pytest.mark.parametrize("name", ["las-vlrs-4e9.las", "ros1-bz2-bomb.bag", "mcap-zstd-bomb.mcap"])
def test_inspect_subprocess_one_line_exit_2(corpus, name):
    _check_cli(next(c.path for c in corpus if c.path.name == name))


# the probe that started this: a 227-byte LAS declaring 4e9 VLRs, one declaring 4e9
# points, and cut LAS files declaring 1e7 and 1e8 points
PROBE = (
    "las-header-only-vlrs.las",
    "las-points-4e9.las",
    "las-points-1e7.las",
    "las-points-1e8.las",
)


@pytest.mark.slow
def test_inspect_subprocess_each_format_and_the_probe(corpus):
    """The first file of each format and the probe's files, each in a subprocess (~1-2 s
    each for the imports)."""
    firsts = {}
    for case in corpus:
        if case.format not in TRAJECTORY_FORMATS:
            firsts.setdefault(case.format, case.path)
    names = {c.path.name: c.path for c in corpus}
    for path in [*firsts.values(), *(names[n] for n in PROBE)]:
        _check_cli(path)


@pytest.mark.slow
def test_randomly_mutated_files_are_read_or_refused_in_one_line(tmp_path):
    """Bytes overwritten at random in the valid files: each mutant is read, or refused with
    one line naming it; no other exception, no hang."""
    from helpers.hostile_files import READERS

    problems = []
    for valid in valid_files(tmp_path / "valid"):
        data = valid.path.read_bytes()
        for seed in range(25):
            path = tmp_path / f"mutant{seed}{valid.path.suffix}"
            path.write_bytes(mutated(data, seed))
            if valid.format == "pcap":
                path.with_suffix(".json").write_bytes(valid.path.with_suffix(".json").read_bytes())
            start = time.perf_counter()
            try:
                READERS[valid.format](path)
            except PalocError as error:
                if not _one_line_naming(str(error), path):
                    problems.append(f"{valid.id} #{seed}: {error!r}")
            except AssertionError:
                pass  # read, but without a LiDAR topic or sweeps
            except Exception as error:  # noqa: BLE001 - the failure being looked for
                problems.append(f"{valid.id} #{seed}: {type(error).__name__}: {error}")
            if time.perf_counter() - start > HANG:
                problems.append(f"{valid.id} #{seed}: took more than {HANG} s")
    assert not problems, "\n".join(problems)
