"""The engine's sensor presets, by name: the only values ``preset`` of a run accepts."""

from __future__ import annotations

from fastapi import APIRouter

router = APIRouter(tags=["runs"])


@router.get("/presets", response_model=list[str], summary="Engine presets a run may name")
def list_presets() -> list[str]:
    from paloc.engine.config_loader import list_presets as catalogue

    return catalogue()
