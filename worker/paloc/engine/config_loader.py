"""Where an engine configuration comes from: defaults <- a sensor preset <- a YAML file <-
overrides (``--set a.b=1``), validated into ``EngineConfig`` with the first bad field named."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from paloc.engine.config import EngineConfig
from paloc.errors import ConfigError, InputFileError

PRESET_DIR = Path(__file__).resolve().parent.parent / "presets"


def parse_overrides(items: list[str], field: str = "--set") -> dict[str, Any]:
    """``a.b=1`` strings to nested overrides; values are JSON when they parse as JSON."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(field, f"expected KEY=VALUE, got {item!r}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        node = out
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as error:
        raise InputFileError(path, f"cannot read config ({error.strerror})") from error
    except yaml.YAMLError as error:
        raise InputFileError(path, f"not valid YAML ({error})") from error
    if not isinstance(data, dict):
        raise InputFileError(path, "config must be a YAML mapping")
    return data


def list_presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def load_config(
    path: str | Path | None = None,
    preset: str | None = None,
    overrides: dict[str, Any] | None = None,
) -> EngineConfig:
    """Defaults <- preset <- file <- overrides. The file may name a preset itself."""
    data: dict[str, Any] = {}
    file_data = _read_yaml(Path(path)) if path else {}
    preset = preset or file_data.get("preset")
    if preset:
        if preset not in list_presets():  # a name from the catalogue, never a path
            raise ConfigError("preset", f"unknown preset {preset!r}; known: {list_presets()}")
        data = deep_merge(data, _read_yaml(PRESET_DIR / f"{preset}.yaml"))
    data = deep_merge(data, file_data)
    data = deep_merge(data, overrides or {})
    data["preset"] = preset
    try:
        return EngineConfig.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(p) for p in first["loc"])
        raise ConfigError(field, first["msg"]) from error
