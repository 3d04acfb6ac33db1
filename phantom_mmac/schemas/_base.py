"""What every config model shares: frozen, unknown keys refused, YAML types taken as written
(no string is read as a number, no 1 as true), no infinite or NaN number."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class FileModel(BaseModel):
    """A section of a config file (``extra="forbid"``, strict, frozen)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)
