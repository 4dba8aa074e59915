"""Shared fixtures. Tests use small simulated sequences (16 beams, a few seconds)."""

from __future__ import annotations

import os

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The docker tests build and run the real deployment; ``scripts/deploy-check.sh`` runs
    them (PALOC_DOCKER_TESTS=1). Elsewhere they are deselected, not skipped, so that a skip in
    the report always means a missing prerequisite."""
    if os.environ.get("PALOC_DOCKER_TESTS") == "1":
        return
    docker = [item for item in items if item.get_closest_marker("docker")]
    if docker:
        config.hook.pytest_deselected(items=docker)
        items[:] = [item for item in items if not item.get_closest_marker("docker")]


@pytest.fixture(autouse=True, scope="session")
def _map_cache(tmp_path_factory) -> None:
    """Runs cache their prior maps' structure (``paloc.engine.map_cache``): in the session's
    temporary directory, never in the user's home."""
    if "PALOC_MAP_CACHE" not in os.environ:
        os.environ["PALOC_MAP_CACHE"] = str(tmp_path_factory.mktemp("map-cache"))
