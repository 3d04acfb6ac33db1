"""What every config model shares: frozen, unknown keys refused, YAML types taken as written
(no string is read as a number, no 1 as true), no infinite or NaN number."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Discriminator


class FileModel(BaseModel):
    """A section of a config file (``extra="forbid"``, strict, frozen)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)


def by_type(*tags: tuple[type | tuple[type, ...], str], default: str) -> Discriminator:
    """A union's member (its ``Tag``) by the YAML type of the value — a list, a mapping, a
    string — else ``default``: the error of one member instead of one per member."""

    def tag(value: Any) -> str:
        return next((name for kind, name in tags if isinstance(value, kind)), default)

    return Discriminator(tag)
