"""One line per bad file: ``FILE: KEY.PATH: got VALUE; MESSAGE``.

The message of a schema error is pydantic's own (``msg`` of its first error: the type and the
bounds it was declared with), at the key path as the file writes it (``eval.freq``,
``scenarios[0].runs[2].label``); an unknown key adds the keys the schema accepts there. The
checks that need the env or a policy say their own message, which names the value and the
accepted range, at the key :func:`culprit` finds.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

#: longest value shown in a message (a longer repr is cut with "...")
MAX_VALUE_CHARS = 80

# What the env's and the policies' own checks raise for a bad value: ValueError (TypeError for
# an unknown argument); a huge number can overflow while they compute (ε = 1e308), and the
# env's constructor lets a few wrong types through to an AttributeError (parameters: 1).
BAD_VALUE = (TypeError, ValueError, ArithmeticError, AttributeError)

Loc = tuple[str | int, ...]


def key_path(loc: Sequence[str | int]) -> str:
    """``("scenarios", 0, "runs")`` → ``scenarios[0].runs`` (``(top level)`` for ``()``)."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def shown(value: Any) -> str:
    """``value``'s repr on one line, at most :data:`MAX_VALUE_CHARS` characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= MAX_VALUE_CHARS else text[: MAX_VALUE_CHARS - 3] + "..."


def line(source: str | Path, loc: Sequence[str | int], message: str) -> str:
    """``SOURCE: KEY.PATH: MESSAGE`` on one line (a check's message may hold an array's
    multi-line repr)."""
    return f"{source}: {key_path(loc)}: {' '.join(message.split())}"


def problem(err: ValidationError, model: type[BaseModel], data: Any) -> tuple[Loc, str]:
    """(key path in ``data``, message) of the first error pydantic found validating ``data``
    against ``model`` (an unknown key before a missing one of the same mapping: a misspelling):
    ``got VALUE; MSG``, just ``MSG`` for a missing key, and the keys accepted there for an
    unknown one."""
    errors = err.errors(include_url=False)
    first = errors[0]
    if first["type"] == "missing":  # a misspelt key says more than the key it was meant as
        same_mapping = first["loc"][:-1]
        first = next(
            (e for e in errors if e["type"] == "extra_forbidden" and e["loc"][:-1] == same_mapping),
            first,
        )
    missing = first["type"] == "missing"
    loc = _in_data(data, first["loc"], missing)
    if missing:
        return loc, first["msg"]
    message = f"got {shown(first['input'])}; {first['msg']}"
    if first["type"] == "extra_forbidden":
        message += f"; accepted keys: {', '.join(accepted_keys(model, first['loc'][:-1]))}"
    return loc, message


def validated(
    model: type[BaseModel], data: Any, source: str | Path, error: type[Exception]
) -> Any:
    """``model`` validated from ``data`` (what file ``source`` holds), or ``error`` (the
    command's exception class) with the one line of its first problem."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise error(line(source, *problem(err, model, data))) from None


def _in_data(data: Any, loc: Sequence[str | int], missing: bool) -> Loc:
    """The parts of a pydantic ``loc`` that are keys or indices of ``data``: a union's tags
    (``'float'``, ``'mapping'``) and a dict key's ``'[key]'`` are not. The last part of a
    missing key is kept though absent."""
    node, kept = data, []
    for i, part in enumerate(loc):
        if isinstance(node, Mapping) and (part in node or (missing and i == len(loc) - 1)):
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            continue
        kept.append(part)
    return tuple(kept)


@functools.cache
def _json_schema(model: type[BaseModel]) -> dict[str, Any]:
    return model.model_json_schema()


def accepted_keys(model: type[BaseModel], loc: Sequence[str | int]) -> list[str]:
    """The keys ``model``'s JSON Schema declares for the mapping at pydantic's ``loc`` (which
    holds the tag of each discriminated union on the way)."""
    schema = _json_schema(model)

    def deref(node: Mapping[str, Any]) -> Mapping[str, Any]:
        while "$ref" in node:
            node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
        return node

    def settled(node: Mapping[str, Any]) -> Mapping[str, Any]:
        # an optional section, or a string-or-mapping: its mapping
        node = deref(node)
        branches = [deref(b) for b in node.get("anyOf", node.get("oneOf", ()))]
        return next((b for b in branches if "properties" in b), node)

    node = deref(schema)
    for part in loc:
        tags = deref(node).get("discriminator", {}).get("mapping", {})
        if part in tags:
            node = {"$ref": tags[part]}
            continue
        node = settled(node)
        if isinstance(part, int):
            node = node.get("items", {})
        elif part in node.get("properties", {}):
            node = node["properties"][part]
        else:  # a mapping's value; else a tag of a union not discriminated by a key: stay
            values = [node.get("additionalProperties"), *node.get("patternProperties", {}).values()]
            node = next((v for v in values if isinstance(v, Mapping)), node)
    return list(settled(node).get("properties", {}))


def culprit(given: Mapping[str, Any], attempt: Callable[[dict[str, Any]], Any]) -> str | None:
    """The key of ``given`` that makes ``attempt(given)`` fail, for a check that does not say
    at which key (the env's constructor, a policy's): the first whose removal makes it pass;
    else, of the keys whose removal changes its message, the first the message names (of two
    bad keys, the one reported), else the first (a key the check cannot do without); None if
    there is none. ``attempt`` raises one of :data:`BAD_VALUE` for a bad value."""

    def error(kwargs: dict[str, Any]) -> str | None:
        try:
            attempt(kwargs)
        except BAD_VALUE as err:
            return str(err)
        return None

    said = error(dict(given)) or ""
    without = {key: error({k: v for k, v in given.items() if k != key}) for key in given}
    passes = [key for key, message in without.items() if message is None]
    changed = [key for key, message in without.items() if message != said]
    named = [key for key in changed if re.search(rf"\b{re.escape(key)}\b", said)]
    return next(iter(passes + named + changed), None)
