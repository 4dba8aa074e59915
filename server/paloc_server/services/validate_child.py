"""Upload validation in a child process, under a memory and a wall-time limit.

A reader asked to make sense of an untrusted 60 GB file may take minutes or all the memory
there is; in the API process that would grow the server, stall other requests and, when a
transaction was open, hold the database's write lock. So the API starts
``python -m paloc_server.services.validate_child`` for every completed upload: the child
caps its own address space (``RLIMIT_AS``), runs the validator
(``PALOC_UPLOAD_VALIDATOR``, normally ``inspect_upload.inspect_file``) and writes the
metadata or the rejection to a result file. The parent waits without a database session;
a child over its time limit is killed with its process group. Every way a child can end
is a ``RejectedError`` with a one-line reason naming the user's file, never a server error.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import logging
import os
import resource
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from paloc_server.services.inspect_upload import RejectedError

log = logging.getLogger("paloc_server")
DEFAULT_MEMORY_CAP = 4 * 1024**3
# the limit is on address space, which the readers' native libraries alone take about 1 GB of
MEMORY_FLOOR = 2 * 1024**3
# imported before the limit is set, so that a library mapped late (Open3D, ~0.9 GB of address
# space) fails as "over the memory limit", not as an ImportError blamed on the file
PRELOAD = {
    "map": ("paloc.io.map_loader", "open3d"),
    "sequence": ("paloc.io.bag_reader",),
    "trajectory": (),
}
MEMORY_EXIT = 75  # the child's exit status after a MemoryError (result file may be missing)
# native libraries start a thread pool per core, each reserving address space
_CHILD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def default_memory_bytes() -> int:
    """min(4 GiB, half of this machine's RAM), but at least 2 GiB."""
    try:
        ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):
        return DEFAULT_MEMORY_CAP
    return max(MEMORY_FLOOR, min(DEFAULT_MEMORY_CAP, ram // 2))


def format_bytes(value: int) -> str:
    for unit, size in (("GB", 1024**3), ("MB", 1024**2), ("kB", 1024)):
        if value >= size:
            return f"{value / size:.3g} {unit}"
    return f"{value} bytes"


def format_seconds(value: float) -> str:
    if value >= 120 and value % 60 == 0:
        return f"{value / 60:g} min"
    return f"{value:g} s"


@dataclass(frozen=True)
class Limits:
    memory_bytes: int
    seconds: float

    @classmethod
    def from_settings(cls, settings: Any) -> Limits:
        memory = settings.upload_validation_memory_bytes or default_memory_bytes()
        return cls(int(memory), float(settings.upload_validation_seconds))


def _kill_group(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def _signal_name(returncode: int) -> str:
    try:
        return signal.Signals(-returncode).name
    except ValueError:
        return f"signal {-returncode}"


def validate(
    kind: str, path: Path, filename: str, limits: Limits, validator: str
) -> dict[str, Any]:
    """The validator's metadata for ``path``, computed in a limited child process, or
    ``RejectedError`` with the reason (the file's, or the limit it ran into)."""
    with tempfile.TemporaryDirectory(prefix="paloc-validate-") as scratch:
        result = Path(scratch) / "result.json"
        spec = {
            "validator": validator,
            "kind": kind,
            "path": str(path),
            "filename": filename,
            "memory_bytes": limits.memory_bytes,
            "result": str(result),
            "parent_pid": os.getpid(),
        }
        with open(Path(scratch) / "log.txt", "w+b") as output:
            proc = subprocess.Popen(
                [sys.executable, "-m", __name__],
                stdin=subprocess.PIPE,
                stdout=output,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # its own process group, killed as a whole
                env={**os.environ, **_CHILD_ENV},
                cwd=scratch,
            )
            try:
                proc.communicate(json.dumps(spec).encode(), timeout=limits.seconds)
            except subprocess.TimeoutExpired:
                _kill_group(proc)
                raise RejectedError(
                    f"{filename}: validation exceeded the {format_seconds(limits.seconds)} "
                    "time limit"
                ) from None
            except BaseException:
                _kill_group(proc)
                raise
            with contextlib.suppress(ProcessLookupError):  # anything it left behind
                os.killpg(proc.pid, signal.SIGKILL)
            answer = json.loads(result.read_text()) if result.exists() else {}
            if answer.get("memory") or proc.returncode == MEMORY_EXIT:
                raise RejectedError(
                    f"{filename}: validation exceeded the {format_bytes(limits.memory_bytes)} "
                    "memory limit"
                )
            if "rejected" in answer:
                raise RejectedError(str(answer["rejected"]))
            if "info" in answer and proc.returncode == 0:
                return answer["info"]
            output.seek(0, os.SEEK_END)
            output.seek(max(0, output.tell() - 2000))
            log.warning(
                "validation of upload %s ended with %s:\n%s",
                filename,
                proc.returncode,
                output.read().decode(errors="replace"),
            )
        how = (
            f"crashed ({_signal_name(proc.returncode)})"
            if proc.returncode < 0
            else f"failed (exit status {proc.returncode})"
        )
        raise RejectedError(
            f"{filename}: validation {how}; the file is damaged or needs more than the "
            f"{format_bytes(limits.memory_bytes)} memory limit"
        )


def _load(spec: str) -> Any:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _write(path: Path, answer: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(answer))
    os.replace(tmp, path)


def main() -> int:
    spec = json.loads(sys.stdin.read())
    from paloc_server.core.parent import die_with_parent

    die_with_parent(int(spec["parent_pid"]))
    validator = _load(spec["validator"])
    for module in PRELOAD.get(spec["kind"], ()):
        with contextlib.suppress(ImportError):
            importlib.import_module(module)
    memory = int(spec["memory_bytes"])
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    result = Path(spec["result"])
    try:
        info = validator(spec["kind"], Path(spec["path"]), spec["filename"])
    except MemoryError:
        with contextlib.suppress(MemoryError):  # the exit status says it too
            _write(result, {"memory": True})
        return MEMORY_EXIT
    except RejectedError as error:
        _write(result, {"rejected": error.reason})
        return 0
    _write(result, {"info": info})
    return 0


if __name__ == "__main__":
    sys.exit(main())
