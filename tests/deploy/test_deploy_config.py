"""Deployment configuration: every setting documented exactly as the model defines it, every
variable the compose file or .env.example uses is a real setting or documented, and a bad
value stops `paloc serve` / `paloc worker` with one line that names the variable."""

from __future__ import annotations

import re
import subprocess

import pytest

from helpers.service import PALOC, REPO, service_env
from paloc_server.core.config import ENV_PREFIX, Settings
from paloc_server.settings_doc import section_of, settings_table

DOC = REPO / "docs" / "deployment.md"
COMPOSE = REPO / "docker" / "compose.yaml"
ENV_EXAMPLE = REPO / "docker" / ".env.example"
SETTINGS = {ENV_PREFIX + name.upper() for name in Settings.model_fields}


def test_settings_table_in_the_docs_is_the_generated_one() -> None:
    assert section_of(DOC.read_text()) == settings_table(), (
        "docs/deployment.md is out of date: python -m paloc_server.settings_doc"
    )


def test_every_setting_has_a_description() -> None:
    missing = [name for name, field in Settings.model_fields.items() if not field.description]
    assert missing == []


def test_compose_and_env_example_use_only_real_settings() -> None:
    used = set(re.findall(r"\bPALOC_[A-Z_]+", COMPOSE.read_text() + ENV_EXAMPLE.read_text()))
    compose_only = {"PALOC_IMAGE", "PALOC_BASE_IMAGE", "PALOC_PUBLISH", "PALOC_WORKERS"}
    assert used - SETTINGS - compose_only == set()
    doc = DOC.read_text()
    # the compose-level variables (not settings) are documented too
    for name in compose_only | set(re.findall(r"\$\{([A-Z_]+)", COMPOSE.read_text())):
        assert f"`{name}`" in doc, name


def test_env_example_sets_values_the_settings_accept(monkeypatch: pytest.MonkeyPatch) -> None:
    values = dict(
        line.split("=", 1)
        for line in ENV_EXAMPLE.read_text().splitlines()
        if line and not line.startswith("#")
    )
    for name in SETTINGS:
        monkeypatch.delenv(name, raising=False)
    for name, value in values.items():
        if name in SETTINGS:
            monkeypatch.setenv(name, value)
    parsed = Settings()  # parsed as the containers will parse them
    assert parsed.log_format == "json" and parsed.max_attempts == 3
    assert parsed.cors_origins == []


@pytest.mark.parametrize(
    ("command", "variable", "value"),
    [
        (["worker"], "PALOC_MAX_ATTEMPTS", "0"),
        (["worker"], "PALOC_REAPER_SECONDS", "soon"),
        (["serve", "--workers", "0"], "PALOC_LOG_FORMAT", "xml"),
        (["serve", "--workers", "0"], "PALOC_PORT", "70000"),
        (["worker", "--healthcheck"], "PALOC_ENGINE", "not an entry point"),
    ],
)
def test_bad_setting_is_one_line_naming_the_variable(tmp_path, command, variable, value) -> None:  # type: ignore[no-untyped-def]
    env = service_env(tmp_path, **{variable: value})
    result = subprocess.run(
        [*PALOC, *command], env=env, capture_output=True, text=True, timeout=60, cwd=REPO
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"error: {variable}: ")
