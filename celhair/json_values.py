"""Typed reads of untrusted JSON values (glTF and VRM documents, depth sidecars,
session files).

A document is only a tree of dicts, lists, strings, numbers and nulls: any value
may have any type, whatever the specification says. The importers read every
value through these functions, which return the type the caller uses or raise a
one-line :class:`~celhair.errors.CelHairError` naming the JSON path (e.g.
``nodes[3].children``) and the file. Numbers must be finite (``Infinity`` and
``NaN`` parse as JSON in Python but are never valid glTF).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from celhair.errors import CelHairError

FIX = "re-export or fix the file; its JSON does not have the shape this reader expects"


def _type_name(value: object) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(value), "a number"
    )


def _wrong(where: str, expected: str, value: object, file: Path | None) -> CelHairError:
    return CelHairError(f"{where} is {_type_name(value)}, expected {expected}", file=file, fix=FIX)


def parse_json(text: bytes, file: Path | None = None) -> object:
    """Parse JSON text, refusing non-finite constants and nesting deeper than the
    interpreter's recursion limit (both as one-line errors)."""

    def refuse_constant(name: str) -> float:
        raise CelHairError(f"the JSON holds {name}, which is not a valid number here", file=file, fix=FIX)

    try:
        return json.loads(text.decode("utf-8-sig"), parse_constant=refuse_constant)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CelHairError(f"the JSON does not parse ({exc})", file=file, fix="re-export the file") from None
    except RecursionError:
        raise CelHairError("the JSON is nested too deeply to be read", file=file, fix=FIX) from None


def obj(value: object, where: str, file: Path | None = None, *, optional: bool = True) -> dict:
    """A JSON object; a missing (null) one reads as empty when ``optional``."""
    if value is None and optional:
        return {}
    if not isinstance(value, dict):
        raise _wrong(where, "an object", value, file)
    return value


def items(value: object, where: str, file: Path | None = None) -> list:
    """A JSON list; a missing (null) one reads as empty."""
    if value is None:
        return []
    if not isinstance(value, list):
        raise _wrong(where, "a list", value, file)
    return value


def objects(value: object, where: str, file: Path | None = None) -> list[dict]:
    """A list of JSON objects (``where[i]`` named in errors)."""
    return [obj(v, f"{where}[{i}]", file, optional=False) for i, v in enumerate(items(value, where, file))]


def number(
    value: object,
    where: str,
    file: Path | None = None,
    default: float | None = None,
    *,
    low: float | None = None,
    high: float | None = None,
    above: float | None = None,
) -> float:
    """A finite number, optionally in [low, high] or > above; a missing one is
    ``default`` (an error when there is none)."""
    if value is None and default is not None:
        return float(default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _wrong(where, "a number", value, file)
    result = float(value)
    if not math.isfinite(result):
        raise CelHairError(f"{where} is {value}, expected a finite number", file=file, fix=FIX)
    if above is not None and not result > above:
        raise CelHairError(f"{where} is {value}, it must be above {above:g}", file=file, fix=FIX)
    if (low is not None and result < low) or (high is not None and result > high):
        bounds = (
            f"between {low:g} and {high:g}"
            if low is not None and high is not None
            else (f"at least {low:g}" if low is not None else f"at most {high:g}")
        )
        raise CelHairError(f"{where} is {value}, it must be {bounds}", file=file, fix=FIX)
    return result


def index(value: object, where: str, file: Path | None = None, *, high: int | None = None) -> int:
    """A non-negative integer (a float such as 2.0 is refused, as in glTF), at most ``high``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise CelHairError(f"{where} is {value!r}, expected a non-negative integer", file=file, fix=FIX)
    if high is not None and value > high:
        raise CelHairError(f"{where} is {value}, it must be at most {high}", file=file, fix=FIX)
    return value


def vector(
    value: object, size: int, where: str, file: Path | None = None, default: tuple[float, ...] | None = None
) -> tuple[float, ...]:
    """``size`` finite numbers as a list; a missing one is ``default``."""
    if value is None and default is not None:
        return tuple(float(v) for v in default)
    values = items(value, where, file) if value is not None else None
    if values is None or len(values) != size:
        shown = f"{len(values)} values" if values is not None else "missing"
        raise CelHairError(f"{where} has {shown}, expected {size} numbers", file=file, fix=FIX)
    return tuple(number(v, f"{where}[{i}]", file) for i, v in enumerate(values))


def xyz(value: object, where: str, file: Path | None = None, default: tuple[float, float, float] = (0, 0, 0)):
    """A 3-vector written either as ``[x, y, z]`` (VRM 1.0) or ``{x, y, z}`` (VRM 0.x)."""
    if isinstance(value, dict):
        return tuple(number(value.get(axis), f"{where}.{axis}", file, 0.0) for axis in "xyz")
    return vector(value, 3, where, file, default)


def text(value: object, where: str, file: Path | None = None, default: str = "") -> str:
    """A string; a missing one is ``default``."""
    if value is None:
        return default
    if not isinstance(value, str):
        raise _wrong(where, "a string", value, file)
    return value
