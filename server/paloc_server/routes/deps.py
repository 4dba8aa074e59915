"""Shared route dependencies: the app's storage and settings."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from paloc_server.config import Settings
from paloc_server.storage import Storage


def get_storage(request: Request) -> Storage:
    return request.app.state.storage


def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


StorageDep = Annotated[Storage, Depends(get_storage)]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
