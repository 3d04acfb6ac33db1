"""One line per bad file: ``FILE: key.path: got VALUE; what is accepted``.

The message of a schema error is pydantic's own (``msg`` of the first error, for the first
location that failed), addressed by the key path as the file writes it (``eval.freq``,
``scenarios[0].runs[2].label``); an unknown key adds the keys the schema accepts there. The
checks that need the env or a policy report through :func:`at_key` in the same form.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

#: longest value shown in a message (a longer repr is cut with "...")
MAX_VALUE_CHARS = 80


class ConfigFileError(ValueError):
    """A config, sweep or study file that is not accepted: one line naming the file, the key
    path, the value given and what is accepted."""


def key_path(loc: Sequence[str | int]) -> str:
    """``("scenarios", 0, "runs")`` → ``scenarios[0].runs``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def shown(value: Any) -> str:
    """``value`` as a message shows it: its repr, at most :data:`MAX_VALUE_CHARS` characters,
    on one line."""
    text = " ".join(repr(value).split())
    return text if len(text) <= MAX_VALUE_CHARS else text[: MAX_VALUE_CHARS - 3] + "..."


def at_key(source: str | Path, path: str, value: Any, message: str) -> ConfigFileError:
    """The error of a check at ``path`` of file ``source`` that refused ``value``."""
    return ConfigFileError(f"{source}: {path}: got {shown(value)}; {' '.join(message.split())}")


def _in_data(data: Any, loc: Sequence[str | int], missing: bool) -> tuple[str | int, ...]:
    """The parts of a pydantic ``loc`` that are keys or indices of ``data``: a union's
    member tags (``'list[int]'``, ``'function-after[...]'``) are not. The last part of a
    missing key is kept though absent."""
    node, kept = data, []
    for i, part in enumerate(loc):
        last = i == len(loc) - 1
        if isinstance(node, Mapping) and (part in node or (last and missing)):
            kept.append(part)
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            kept.append(part)
            node = node[part]
    return tuple(kept)


def _resolve(schema: Mapping[str, Any], node: Mapping[str, Any]) -> Mapping[str, Any]:
    while "$ref" in node:
        node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
    for branch in node.get("anyOf", ()):  # e.g. an optional section: its object branch
        branch = _resolve(schema, branch)
        if "properties" in branch:
            return branch
    return node


def accepted_keys(model: type[BaseModel], loc: Sequence[str | int]) -> list[str]:
    """The keys the JSON Schema of ``model`` accepts in the mapping at ``loc`` (empty if it
    declares none there)."""
    schema = model.model_json_schema()
    node = _resolve(schema, schema)
    for part in loc:
        if isinstance(part, int):
            node = node.get("items", {})
        elif part in node.get("properties", {}):
            node = node["properties"][part]
        else:
            node = node.get("additionalProperties") or {}
        node = _resolve(schema, node)
    return list(node.get("properties", {}))


def first_problem(
    err: ValidationError, model: type[BaseModel], data: Any
) -> tuple[tuple[str | int, ...], str]:
    """(the key path of the first problem pydantic found in ``data`` against ``model``, its
    message): ``got VALUE; MSG`` (``MSG`` for a missing key), the messages of a union's members
    at the same key joined with "or", an unknown key followed by the keys accepted there."""
    errors = err.errors(include_url=False)
    locs = [_in_data(data, e["loc"], e["type"] == "missing") for e in errors]
    # of the members of a union, the one that got furthest into the value says most
    deeper = [loc for loc in locs if loc[: len(locs[0])] == locs[0]]
    loc = max(deeper, key=len)
    same = [e for e, at in zip(errors, locs, strict=True) if at == loc]
    first = same[0]
    msg = " or ".join(dict.fromkeys(e["msg"] for e in same))
    if first["type"] == "missing":
        return loc, msg
    if first["type"] == "extra_forbidden":
        keys = accepted_keys(model, loc[:-1])
        msg += f"; accepted keys: {', '.join(keys)}" if keys else ""
    return loc, f"got {shown(first['input'])}; {msg}"


def schema_error(
    source: str | Path, err: ValidationError, model: type[BaseModel], data: Any
) -> ConfigFileError:
    """The one line of the first problem of ``data`` (what file ``source`` holds)."""
    loc, message = first_problem(err, model, data)
    return ConfigFileError(f"{source}: {key_path(loc) or '(top level)'}: {message}")


def validated(model: type[BaseModel], data: Any, source: str | Path) -> Any:
    """``model`` validated from ``data`` (read from ``source``), or its ConfigFileError."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise schema_error(source, err, model, data) from None


def culprit(given: Mapping[str, Any], attempt: Callable[[dict[str, Any]], Any]) -> str | None:
    """The key of ``given`` that makes ``attempt(given)`` fail, for a check that does not say
    which (the env's constructor, a policy's): the one whose removal makes it pass, else the
    first that fails alone where ``attempt({})`` passes; None if no single key is to blame.
    ``attempt`` raises what the check raises for a bad value (:data:`BAD_VALUE`)."""

    def fails(kwargs: dict[str, Any]) -> bool:
        try:
            attempt(kwargs)
        except BAD_VALUE:
            return True
        return False

    for key in given:
        if not fails({k: v for k, v in given.items() if k != key}):
            return key
    if fails({}):
        return None
    return next((key for key in given if fails({key: given[key]})), None)


# What the env's and the policies' own checks raise for a bad value: ValueError (TypeError for
# an unknown argument); a huge number can overflow while they compute (ε = 1e308), and the
# env's constructor lets a few wrong types through to an AttributeError (parameters: 1).
BAD_VALUE = (TypeError, ValueError, ArithmeticError, AttributeError)
