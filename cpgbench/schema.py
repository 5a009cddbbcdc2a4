"""Checks of a loaded JSON document (or any stored dict): each helper returns the value it checked, or raises a
one-line :class:`~cpgbench.errors.CpgbenchError` naming the file and the field, and what was found there, e.g.

    zoo/x/cpg.json: params.hip_amp_front must be a finite number, got 'abc'

``where`` names the field with its file in front (``f"{path}: params.hip_amp_front"``); a file's top level is
``f"{path}:"`` (a message drops the colon); :func:`field` adds a key to either.  A number is an int or a float,
never a bool, NaN or an infinity; a whole number is an int (neither ``10.5`` nor ``10.0``); an object is a dict,
not a list.  Pure functions of the standard library."""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Iterable
from typing import Any

from cpgbench.errors import CpgbenchError


def field(where: str, key: str | int) -> str:
    """The name of ``where``'s member ``key``: ``"f.json: a"`` + ``"b"`` is ``"f.json: a.b"``, a file's top level
    ``"f.json:"`` + ``"a"`` is ``"f.json: a"``, ``""`` + ``"a"`` is ``"a"``; an int key is an index, ``a[2]``."""
    if isinstance(key, int):
        return f"{label(where)}[{key}]"
    if not where:
        return key
    return f"{where} {key}" if where.endswith(":") else f"{where}.{key}"


def label(where: str) -> str:
    """``where`` as a message says it: a file's top level ``"f.json:"`` is ``"f.json"``."""
    return where[:-1] if where.endswith(":") else where


def shown(value: Any) -> str:
    """``value`` as an error message shows it: its repr, cut to 60 characters; a list or an object by its kind."""
    if isinstance(value, (list, tuple)):
        return f"a list ({len(value)} item{'s' * (len(value) != 1)})"
    if isinstance(value, dict):
        return "an object"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool) or type(value).__name__ == "bool_"  # numpy's bool too


def is_number(value: Any) -> bool:
    """A real number that is not a bool (NaN and infinities included: see :func:`require_number`)."""
    return isinstance(value, numbers.Real) and not _is_bool(value)


def _bounds_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    return f"{'<' if hi_open else '<='} {hi:g}"


def require_number(value: Any, where: str, lo: float | None = None, hi: float | None = None, integer: bool = False,
                   lo_open: bool = False, hi_open: bool = False, tol: float = 0.0):
    """``value`` if it is a finite number (``integer``: an int) within ``lo`` .. ``hi`` (inclusive unless
    ``lo_open`` / ``hi_open``; ``tol`` widens both ends, e.g. for a stored value clipped to a bound)."""
    if integer:
        if not isinstance(value, numbers.Integral) or _is_bool(value):
            raise CpgbenchError(f"{label(where)} must be a whole number, got {shown(value)}")
    elif not is_number(value) or not math.isfinite(value):
        raise CpgbenchError(f"{label(where)} must be a finite number, got {shown(value)}")
    low = lo is not None and (value <= lo - tol if lo_open else value < lo - tol)
    high = hi is not None and (value >= hi + tol if hi_open else value > hi + tol)
    if low or high:
        raise CpgbenchError(f"{label(where)} must be {_bounds_text(lo, hi, lo_open, hi_open)}, got {shown(value)}")
    return value


def require_string(value: Any, where: str, choices: Iterable[str] | None = None) -> str:
    """``value`` if it is a string (one of ``choices`` when given)."""
    if not isinstance(value, str):
        raise CpgbenchError(f"{label(where)} must be a string, got {shown(value)}")
    if choices is not None:
        choices = tuple(choices)
        if value not in choices:
            raise CpgbenchError(f"{label(where)} must be one of {', '.join(choices)}, got {value!r}")
    return value


def require_bool(value: Any, where: str) -> bool:
    """``value`` if it is true or false (not 0 or 1)."""
    if not _is_bool(value):
        raise CpgbenchError(f"{label(where)} must be true or false, got {shown(value)}")
    return bool(value)


def require_object(value: Any, where: str) -> dict:
    """``value`` if it is an object (a dict)."""
    if not isinstance(value, dict):
        raise CpgbenchError(f"{label(where)} must be an object, got {shown(value)}")
    return value


def require_list(value: Any, where: str, length: int | None = None, min_length: int = 0) -> list | tuple:
    """``value`` if it is a list (or a tuple) of ``length`` items (at least ``min_length``)."""
    if not isinstance(value, (list, tuple)):
        raise CpgbenchError(f"{label(where)} must be a list, got {shown(value)}")
    if length is not None and len(value) != length:
        raise CpgbenchError(f"{label(where)} must be a list of {length} items, got {len(value)}")
    if len(value) < min_length:
        raise CpgbenchError(f"{label(where)} must be a list of at least {min_length} item{'s' * (min_length != 1)}, "
                            f"got {len(value)}")
    return value


def require_keys(value: Any, where: str, required: Iterable[str] = (), optional: Iterable[str] = (),
                 others: bool = False) -> dict:
    """``value`` if it is an object holding every ``required`` key and, unless ``others``, no key outside
    ``required`` and ``optional``."""
    obj = require_object(value, where)
    required = tuple(required)
    missing = [k for k in required if k not in obj]
    if missing:
        raise CpgbenchError(f"{field(where, missing[0])} is missing"
                            + (f" (and {', '.join(missing[1:])})" if len(missing) > 1 else ""))
    if not others:
        known = set(required) | set(optional)
        unknown = sorted(str(k) for k in obj if k not in known)
        if unknown:
            raise CpgbenchError(f"{label(where)} has unknown key{'s' * (len(unknown) > 1)} {', '.join(unknown)} "
                                f"(known: {', '.join(sorted(known))})")
    return obj


def default_of(f: dataclasses.Field) -> Any:
    """A dataclass field's default value (``dataclasses.MISSING`` when it has none)."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def require_like(value: Any, example: Any, where: str) -> Any:
    """``value`` if it has the shape of ``example`` as JSON stores it: a bool for a bool, a whole number for an
    int, a finite number for a float, a string for a string, a list of items like the first for a tuple or a
    list, an object for a dict, and for a dataclass an object of its fields (:func:`require_fields`, all of them).
    An example of ``None`` (or of another type) accepts anything."""
    if _is_bool(example):
        return require_bool(value, where)
    if isinstance(example, numbers.Integral):
        return require_number(value, where, integer=True)
    if isinstance(example, numbers.Real):
        return require_number(value, where)
    if isinstance(example, str):
        return require_string(value, where)
    if isinstance(example, (list, tuple)):
        require_list(value, where)
        if example:
            for i, item in enumerate(value):
                require_like(item, example[0], field(where, i))
        return value
    if isinstance(example, dict):
        return require_object(value, where)
    if dataclasses.is_dataclass(example) and not isinstance(example, type):
        return require_fields(value, type(example), where)
    return value


def require_fields(value: Any, cls: type, where: str, complete: bool = True, may_lack: Iterable[str] = (),
                   skip: Iterable[str] = ()) -> dict:
    """``value`` if it is an object of ``cls``'s (a dataclass's) fields, each like its default
    (:func:`require_like`; a field whose default is a dataclass, an object of that one's fields, checked alike):
    no other key, and (``complete``) none missing but those named in ``may_lack`` (dotted for a nested one,
    ``"cpg.gait"``: fields added after a file was written, whose defaults are what the code before them did).
    Fields named in ``skip`` are let through unchecked (their class checks them)."""
    may_lack, skip = set(may_lack), set(skip)
    fs = dataclasses.fields(cls)
    names = [f.name for f in fs]
    obj = require_keys(value, where, required=[n for n in names if n not in may_lack] if complete else (),
                       optional=names)
    for f in fs:
        if f.name not in obj or f.name in skip:
            continue
        example = default_of(f)
        if dataclasses.is_dataclass(example) and not isinstance(example, type):
            inner = {n.split(".", 1)[1] for n in may_lack if n.startswith(f.name + ".")}
            require_fields(obj[f.name], type(example), field(where, f.name), complete, inner)
        elif example is not dataclasses.MISSING:
            require_like(obj[f.name], example, field(where, f.name))
    return obj
