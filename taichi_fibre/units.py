"""Quantities at the boundary: strings with units in, SI floats out.

YAML and the command line take "25 mm", "2 mm/min", "358 MPa" or plain SI
numbers (PyYAML reads ``1.02e10`` as a string; it is accepted as a number).
The common units (SI prefixes of m, g, s, N, Pa, J and min, h) are read by
a small parser here; anything else goes to pint, imported only then, which
also writes the error message for a unit of the wrong kind. Importing pint
costs a quarter of a second, about half of a short run's start-up.
"""
from __future__ import annotations

import math
import re
from functools import lru_cache

# Each kind of quantity the scenario uses: its SI unit and an example.
KINDS: dict[str, tuple[str, str]] = {
    "length": ("m", "0.34 mm"),
    "velocity": ("m/s", "2 mm/min"),
    "pressure": ("Pa", "358 MPa"),
    "density": ("kg/m^3", "1480 kg/m^3"),
    "force": ("N", "1e-4 N"),
    "torque": ("N*m", "1e-7 N m"),
    "time": ("s", "5e-8 s"),
    "mass": ("kg", "3.5 mg"),
}


# Dimensions as exponents of (m, kg, s), and the common units' SI factors.
_DIMS = {"length": (1, 0, 0), "velocity": (1, 0, -1), "pressure": (-1, 1, -2), "density": (-3, 1, 0),
         "force": (1, 1, -2), "torque": (2, 1, -2), "time": (0, 0, 1), "mass": (0, 1, 0)}
_BASE = {"m": (1.0, (1, 0, 0)), "g": (1e-3, (0, 1, 0)), "s": (1.0, (0, 0, 1)), "N": (1.0, (1, 1, -2)),
         "Pa": (1.0, (-1, 1, -2)), "J": (1.0, (2, 1, -2))}
_PREFIX = {"": 1.0, "G": 1e9, "M": 1e6, "k": 1e3, "c": 1e-2, "m": 1e-3, "u": 1e-6, "\u00b5": 1e-6, "n": 1e-9}
_UNITS = {p + b: (f * fb, d) for b, (fb, d) in _BASE.items() for p, f in _PREFIX.items()}
_UNITS.update({"min": (60.0, (0, 0, 1)), "h": (3600.0, (0, 0, 1))})
_NUMBER = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*")
_FACTOR = re.compile(r"([A-Za-z\u00b5]+)(?:(?:\^|\*\*)([+-]?\d+))?")


def _fast_si(text: str, kind: str) -> float | None:
    """``text`` in SI if it is a number and common units of ``kind``, else None (pint decides)."""
    m = _NUMBER.match(text)
    if m is None:
        return None
    value, dims, rest, sign = float(m.group(1)), [0, 0, 0], text[m.end():], 1
    while rest:
        f = _FACTOR.match(rest)
        if f is None or f.group(1) not in _UNITS:
            return None
        factor, d = _UNITS[f.group(1)]
        exp = sign * int(f.group(2) or 1)
        value *= factor ** exp
        dims = [a + exp * b for a, b in zip(dims, d)]
        rest = rest[f.end():].strip()
        sign = 1
        if rest[:1] in ("*", "/", "\u00b7"):
            sign = -1 if rest[0] == "/" else 1
            rest = rest[1:].strip()
            if not rest:
                return None
    return value if tuple(dims) == _DIMS[kind] else None


class UnitError(ValueError):
    """A value that is not a quantity of the expected kind."""


@lru_cache(maxsize=1)
def registry():
    import pint

    return pint.UnitRegistry(cache_folder=":auto:")


def to_si(value: object, kind: str) -> float:
    """Return ``value`` in the SI unit of ``kind`` ("length", "pressure", ...).

    Plain numbers (or numeric strings) are taken as SI already.
    """
    si_unit, example = KINDS[kind]
    if isinstance(value, bool):
        raise UnitError(f"expected a {kind} such as '{example}', got {value!r}")
    if isinstance(value, (int, float)):
        number = float(value)
    elif isinstance(value, str):
        text = value.strip()
        try:
            number = float(text)
        except ValueError:
            fast = _fast_si(text, kind)
            number = fast if fast is not None else _parse_with_units(text, kind, si_unit, example)
    else:
        raise UnitError(f"expected a {kind} such as '{example}', got {value!r}")
    if not math.isfinite(number):
        raise UnitError(f"{kind} must be finite, got {value!r}")
    return number


def _parse_with_units(text: str, kind: str, si_unit: str, example: str) -> float:
    import pint

    ureg = registry()
    try:
        quantity = ureg.Quantity(text)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError) as exc:
        raise UnitError(f"cannot read {text!r} as a {kind} (e.g. '{example}'): {exc}") from None
    except Exception:
        raise UnitError(f"cannot read {text!r} as a {kind} (e.g. '{example}')") from None
    if not isinstance(quantity, ureg.Quantity):
        return float(quantity)
    if quantity.dimensionless:
        # "1.02e10" style plain number with no unit: SI
        return float(quantity.to("dimensionless").magnitude)
    try:
        return float(quantity.to(si_unit).magnitude)
    except pint.errors.DimensionalityError:
        raise UnitError(
            f"{text!r} is not a {kind}: its unit is {quantity.units:~} (e.g. '{example}')"
        ) from None


def format_si(value: float, unit: str) -> str:
    """A quantity written back with its unit, for the resolved scenario."""
    return f"{value:.10g} {unit}"
