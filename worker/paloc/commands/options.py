"""Options more than one command takes, spelled once: the initial pose of ``paloc run`` and
``paloc submit`` (the service's command reuses them, so both read a pose the same way)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    import numpy as np

InitialPose = Annotated[
    str | None,
    typer.Option("--initial-pose", help='"x y z roll pitch yaw" (m, rad) of the first frame'),
]
InitialPoseFile = Annotated[
    Path | None, typer.Option("--initial-pose-file", help="4x4 body pose of the first frame")
]


def initial_pose(text: str | None, file: Path | None) -> np.ndarray | None:
    """The 4x4 body pose ``--initial-pose`` or ``--initial-pose-file`` gives, or None."""
    from paloc.core.pose import parse_initial_pose

    return parse_initial_pose(text, str(file) if file else None)
