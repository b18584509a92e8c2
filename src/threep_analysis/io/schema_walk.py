"""Schema-driven checks shared by dataset.yaml and the workflow config.

JSON Schema alone lets three classes of bad values through, so they are checked here once,
for every key, by walking the data alongside its schema rather than key by key:

* non-finite numbers: ``.nan`` passes every ``minimum``/``maximum`` (NaN compares false)
  and ``.inf`` / ``1e400`` pass every lower bound (:func:`non_finite`);
* integers written as floats: ``count: 2.0`` is a valid JSON-Schema ``integer`` but not a
  Python ``int``, so later ``isinstance(x, int)`` checks would skip it; integral floats
  are turned into the integer, non-integral ones are left for the schema to refuse
  (:func:`coerce_integers`);
* unknown keys: the message names the closest allowed key, at the same level or, for a
  key given at the wrong level, anywhere in the schema (:func:`unknown_keys`).

:func:`numeric_leaves` lists every number in a schema (a test asserts each has a lower
and an upper bound: the physical ranges of docs/data-format.md).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterator
from typing import Any


def _types(schema: dict) -> set[str]:
    t = schema.get("type")
    if isinstance(t, str):
        return {t}
    return set(t) if isinstance(t, list) else set()


def _children(schema: dict, key: str) -> dict | None:
    """Sub-schema of mapping key ``key`` (``properties``, else ``additionalProperties``)."""
    props = schema.get("properties") or {}
    if key in props:
        return props[key]
    extra = schema.get("additionalProperties")
    return extra if isinstance(extra, dict) else None


def _alternatives(schema: dict) -> list[dict]:
    return [s for k in ("oneOf", "anyOf") for s in schema.get(k, []) if isinstance(s, dict)]


def key_path(path: tuple) -> str:
    """Dotted key path, list indices in brackets: ``instruments.cameras.image_height_px[1]``."""
    out = ""
    for p in path:
        if isinstance(p, int) or p == "[]":
            out += "[]" if p == "[]" else f"[{p}]"
        else:
            out += f".{p}" if out else str(p)
    return out


def non_finite(data: Any, path: tuple = ()) -> Iterator[tuple[str, float]]:
    """``(key path, value)`` of every NaN or infinite number anywhere in ``data``."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield from non_finite(v, (*path, str(k)))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from non_finite(v, (*path, i))
    elif isinstance(data, float) and not math.isfinite(data):
        yield key_path(path), data


def coerce_integers(data: Any, schema: dict) -> Any:
    """``data`` with every integral float at an ``integer``-typed place of ``schema``
    replaced by the ``int`` (in place for mappings and lists; returns the new value)."""
    if not isinstance(schema, dict):
        return data
    if isinstance(data, float) and "integer" in _types(schema) and math.isfinite(data) \
            and data.is_integer():
        return int(data)
    if isinstance(data, dict):
        for k in list(data):
            sub = _children(schema, str(k))
            if sub is not None:
                data[k] = coerce_integers(data[k], sub)
    elif isinstance(data, list) and isinstance(schema.get("items"), dict):
        for i, v in enumerate(data):
            data[i] = coerce_integers(v, schema["items"])
    for alt in _alternatives(schema):
        data = coerce_integers(data, alt)
    return data


def _all_keys(schema: dict, path: tuple = ()) -> Iterator[tuple[str, ...]]:
    for k, sub in (schema.get("properties") or {}).items():
        yield (*path, k)
        if isinstance(sub, dict):
            yield from _all_keys(sub, (*path, k))


def suggest_key(key: str, allowed: list[str], schema: dict) -> str:
    """``"; did you mean 'x'?"``: the closest key allowed here, else the closest key
    anywhere in ``schema`` (as a dotted path), else ``""``."""
    close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    if close:
        return f"; did you mean {close[0]!r}?"
    paths = {p[-1]: ".".join(p) for p in _all_keys(schema)}
    close = difflib.get_close_matches(key, list(paths), n=1, cutoff=0.75)
    return f"; did you mean {paths[close[0]]!r}?" if close else ""


def unknown_keys(data: Any, schema: dict, root: dict | None = None,
                 path: tuple = ()) -> Iterator[tuple[str, str, list[str], str]]:
    """``(key path of the mapping, unknown key, allowed keys, hint)`` for every key of a
    mapping whose schema says ``additionalProperties: false`` and does not list it."""
    root = schema if root is None else root
    if not isinstance(schema, dict):
        return
    if isinstance(data, dict):
        props = schema.get("properties") or {}
        closed = schema.get("additionalProperties") is False
        for k, v in data.items():
            sk = str(k)
            if closed and sk not in props:
                allowed = sorted(props)
                yield key_path(path), sk, allowed, suggest_key(sk, allowed, root)
                continue
            sub = _children(schema, sk)
            if sub is not None:
                yield from unknown_keys(v, sub, root, (*path, sk))
    elif isinstance(data, list) and isinstance(schema.get("items"), dict):
        for i, v in enumerate(data):
            yield from unknown_keys(v, schema["items"], root, (*path, i))


def numeric_leaves(schema: dict, path: tuple = ()) -> Iterator[tuple[str, dict]]:
    """``(key path, sub-schema)`` of every ``number``/``integer`` place in ``schema``
    (``*`` for any key of an open mapping, ``[]`` for list items)."""
    if not isinstance(schema, dict):
        return
    if _types(schema) & {"number", "integer"}:
        yield key_path(path), schema
    for k, sub in (schema.get("properties") or {}).items():
        yield from numeric_leaves(sub, (*path, k))
    if isinstance(schema.get("additionalProperties"), dict):
        yield from numeric_leaves(schema["additionalProperties"], (*path, "*"))
    if isinstance(schema.get("items"), dict):
        yield from numeric_leaves(schema["items"], (*path, "[]"))
    for alt in _alternatives(schema):
        yield from numeric_leaves(alt, path)


def coerce_numbers(data: Any, schema: dict, path: tuple = ()) -> list[str]:
    """Make the values at ``number``/``integer`` places of ``schema`` numbers, in place.

    For the workflow config: ``--config key=value`` may deliver strings. A string that
    parses as a number becomes one; ``number`` places hold floats (so ``35`` and ``35.0``
    are the same threshold and do not re-run jobs); ``integer`` places hold the ``int``
    when the value is integral (``2000.0`` -> ``2000``) and keep a non-integral float for
    the schema to refuse. Returns a message per non-finite number (refused)."""
    problems: list[str] = []
    if not isinstance(data, dict):
        return problems
    for k in list(data):
        sub = _children(schema, str(k))
        if not isinstance(sub, dict):
            continue
        here = (*path, str(k))
        val = data[k]
        if isinstance(val, dict):
            problems += coerce_numbers(val, sub, here)
            continue
        types = _types(sub)
        if not types & {"number", "integer"} or isinstance(val, bool):
            continue
        if isinstance(val, str):
            try:
                val = float(val)
            except ValueError:
                continue  # left for the schema to report
        if not isinstance(val, int | float):
            continue
        if not math.isfinite(val):
            problems.append(f"{key_path(here)}: must be a finite number, got {val}")
            continue
        if "integer" in types and float(val).is_integer():
            data[k] = int(val)
        else:
            data[k] = float(val) if "number" in types else val
    return problems


def table_matches(df: Any, schema: dict) -> bool:
    """Whether every row of a string table (a pandas DataFrame) satisfies a flat row
    ``schema`` of string columns (``required``, ``additionalProperties`` closed or a
    string rule, ``enum``, ``pattern``, ``minLength``), checked per column at once. Only a quick yes: on False
    the caller runs the row-by-row validation that names the row and column (the
    workflow's trials.csv check, linear and fast for big tables)."""
    import re

    props = schema.get("properties") or {}
    cols = set(df.columns)
    if set(schema.get("required", ())) - cols:
        return False
    extra = schema.get("additionalProperties")
    if extra is False and cols - set(props):
        return False
    for c in df.columns:
        sub = props.get(c, extra)  # a column not listed: the additionalProperties rule
        if not isinstance(sub, dict):
            continue
        if set(sub) - {"type", "enum", "pattern", "minLength", "description"} or \
                sub.get("type", "string") != "string":
            return False  # a rule this quick check does not know: validate row by row
        col = df[c]
        if not col.map(lambda v: isinstance(v, str)).all():
            return False
        if "enum" in sub and not col.isin(sub["enum"]).all():
            return False
        if "pattern" in sub:
            search = re.compile(sub["pattern"]).search  # JSON Schema patterns search
            if not all(search(v) is not None for v in col):
                return False
        if "minLength" in sub and (col.str.len() < sub["minLength"]).any():
            return False
    return True
