"""The one validation framework of the kit's settings: a field is declared with :func:`spec` (its
default, unit, meaning, range or choices, kind) in a frozen dataclass, and :func:`check` /
:func:`coerce` validate and convert a value, raising the caller's one-line error that names the
field, the value and what is allowed.  Used by the model parameters (shpbkit.params.Params) and by
the engine options (shpbkit.engines.base.EngineOptions)."""
from __future__ import annotations

import math
from dataclasses import field
from typing import Any

from .errors import ParameterError

_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def spec(default, unit, doc, lo=None, hi=None, lo_open=False, hi_open=False, kind=float, choices=None):
    """A dataclass field with its validation metadata (``kind`` float, int, bool or str)."""
    return field(default=default, metadata=dict(unit=unit, doc=doc, lo=lo, hi=hi, lo_open=lo_open,
                                                hi_open=hi_open, kind=kind, choices=choices))


def allowed(md) -> str:
    """What a field allows, in words (the end of its error message)."""
    kind = md["kind"]
    if kind is str:
        return "one of " + ", ".join(repr(c) for c in md["choices"])
    if kind is bool:
        return "0 or 1 (false/true)"
    lo, hi = md["lo"], md["hi"]
    return (f"{'(' if md['lo_open'] else '['}{lo:g}, {hi:g}{')' if md['hi_open'] else ']'} "
            f"[{md['unit']}]")


def check(name: str, md, value, error=ParameterError) -> None:
    """Raise ``error(name, value, allowed)`` unless ``value`` is allowed by the field's metadata."""
    kind = md["kind"]
    if kind is str:
        if not isinstance(value, str) or value not in md["choices"]:
            raise error(name, value, allowed(md))
        return
    if kind is bool:
        if not isinstance(value, bool):
            raise error(name, value, allowed(md))
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(name, value, f"a number [{md['unit']}]")
    if not math.isfinite(value):
        raise error(name, value, "a finite number")
    if kind is int and value != int(value):
        raise error(name, value, "an integer")
    lo, hi = md["lo"], md["hi"]
    bad = (lo is not None and (value < lo or (md["lo_open"] and value == lo))) or \
          (hi is not None and (value > hi or (md["hi_open"] and value == hi)))
    if bad:
        raise error(name, value, allowed(md))


def coerce(name: str, md, value: Any, error=ParameterError):
    """Convert a value (a string from the command line or a table, or a JSON number) to the
    field's kind; the range is :func:`check`'s."""
    kind = md["kind"]
    if isinstance(value, str):
        s = value.strip()
        if kind is str:
            if len(s) >= 2 and s[0] == s[-1] and s[0] in "'\"":
                s = s[1:-1]
            return s
        if kind is bool:
            if s.lower() in _TRUE:
                return True
            if s.lower() in _FALSE:
                return False
            raise error(name, value, allowed(md))
        try:
            v = float(s)
        except ValueError:
            raise error(name, value, f"a number [{md['unit']}]") from None
        if kind is int:
            if not v.is_integer():   # also NaN and inf (int() of them raises)
                raise error(name, value, "an integer")
            return int(v)
        return v
    if kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value
