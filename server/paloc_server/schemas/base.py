"""Shared bases of the request and response bodies: what every request refuses, and
the parsing of stored options."""

from __future__ import annotations

from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field

M = TypeVar("M", bound=BaseModel)


class ORM(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class Request(BaseModel):
    """A request body: finite numbers only, ids that are integers (not ``true``), and no field
    it does not know (a misspelt one, `overides`, is a 422, not silently ignored)."""

    model_config = ConfigDict(allow_inf_nan=False, extra="forbid")


Ident = Annotated[int, Field(ge=1, le=2**31 - 1, strict=True)]


def parse_options(model: type[M], data: dict[str, Any], where: str) -> M:
    """``data`` as ``model``, or a ``ConfigError`` (422) naming the first bad key."""
    from pydantic import ValidationError

    from paloc.errors import ConfigError

    try:
        return model.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        raise ConfigError(
            ".".join([where, *(str(p) for p in first["loc"][:1])]), first["msg"]
        ) from None
