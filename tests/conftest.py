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
