"""The versions of the installed dependency closure, for ``paloc version --packages``: two
installs (a hand-made machine, the image) are the same when these lines are."""

from __future__ import annotations

import platform
from importlib import metadata

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name


def dependency_versions(
    root: str = "paloc", extras: tuple[str, ...] = ("server",)
) -> dict[str, str]:
    """Installed distributions that ``root[extras]`` requires, directly or not, with their
    versions (requirements whose distribution is not installed are left out)."""
    found: dict[str, str] = {}
    pending: list[tuple[str, frozenset[str]]] = [(root, frozenset(extras))]
    seen: set[tuple[str, frozenset[str]]] = set()
    while pending:
        name, wanted = pending.pop()
        key = (canonicalize_name(name), wanted)
        if key in seen:
            continue
        seen.add(key)
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            continue
        found[key[0]] = dist.version
        for line in dist.requires or []:
            req = Requirement(line)
            if req.marker is None or any(
                req.marker.evaluate({"extra": extra}) for extra in ("", *wanted)
            ):
                pending.append((req.name, frozenset(req.extras)))
    return found


def version_lines(extras: tuple[str, ...] = ("server",)) -> list[str]:
    """``python X.Y.Z`` then ``name==version`` per distribution, sorted by name."""
    versions = dependency_versions(extras=extras)
    return [f"python {platform.python_version()}"] + [
        f"{name}=={versions[name]}" for name in sorted(versions)
    ]
