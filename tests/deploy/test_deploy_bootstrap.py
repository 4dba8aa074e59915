"""A fresh deployment's first admin from PALOC_ADMIN_USERNAME / PALOC_ADMIN_PASSWORD:
created once when the API starts, never changed by later starts with other values."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient

from paloc_server.app import create_app
from paloc_server.core.config import Settings


def login(settings: Settings, username: str, password: str) -> int:
    with TestClient(create_app(settings)) as client:
        response = client.post(
            "/api/v1/auth/login", json={"username": username, "password": password}
        )
        if response.status_code == 200:
            assert response.json()["user"]["role"] == "admin"
        return response.status_code


def test_admin_is_created_at_first_start_only(tmp_path: Path) -> None:
    first = Settings(data_dir=tmp_path, admin_username="boss", admin_password="first-pass")
    assert login(first, "boss", "first-pass") == 200
    # redeploying with another password does not reset the account
    second = Settings(data_dir=tmp_path, admin_username="boss", admin_password="other-pass")
    assert login(second, "boss", "other-pass") == 401
    assert login(second, "boss", "first-pass") == 200


def test_no_admin_without_the_variable(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path, admin_username="", admin_password="x")
    assert login(settings, "", "x") in (401, 422)
    with TestClient(create_app(settings)):
        pass
    import sqlite3

    users = sqlite3.connect(tmp_path / "paloc.db").execute("SELECT count(*) FROM users")
    assert users.fetchone()[0] == 0


def test_an_admin_the_api_would_refuse_is_refused_at_start(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import pytest

    from paloc.errors import ConfigError
    from paloc_server.core.config import load_settings

    for name, password, field in (
        ("two words", "long enough", "PALOC_ADMIN_USERNAME"),
        ("boss", "short", "PALOC_ADMIN_PASSWORD"),
    ):
        monkeypatch.setenv("PALOC_ADMIN_USERNAME", name)
        monkeypatch.setenv("PALOC_ADMIN_PASSWORD", password)
        with pytest.raises(ConfigError, match=field):
            load_settings()
