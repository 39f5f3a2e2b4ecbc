"""Quantities at the boundary: strings with units in, SI floats out.

YAML and the command line take "25 mm", "2 mm/min", "358 MPa": a number
then a unit. Plain numbers are SI, for the Python API; text (YAML files,
command-line strings) must carry a unit for a dimensional value, which the
scenario checks with ``unitless`` and ``missing_unit`` (PyYAML reads
``1.02e10`` as a string, so a numeric string counts as a plain number too).
A dimensionless quantity ("25 percent") or a malformed one ("2 5 mm") is
refused for any kind. The common units (SI prefixes of m, g, s, N, Pa, J and min, h) are read by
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
    "twist": ("turns/m", "200 turns/m"),  # or a helix angle, "10 deg": read by yarn.parse_twist, not to_si
}

# The one table of display units: the unit each quantity is shown and written in (results,
# tables, figures; the hint for a number without a unit), as (unit, a, b, c):
# shown = SI * a / b, and back, SI = shown * c. (The factors keep each conversion the single
# rounding it always was: mm = m * 1e3 and m = mm * 1e-3, cN/tex = (N m/kg) / 1e4.)
SHOWN: dict[str, tuple[str, float, float, float]] = {
    "length": ("mm", 1e3, 1.0, 1e-3),
    "velocity": ("mm/min", 6e4, 1.0, 1.0 / 6e4),
    "pressure": ("MPa", 1e-6, 1.0, 1e6),
    "density": ("kg/m^3", 1.0, 1.0, 1.0),
    "force": ("N", 1.0, 1.0, 1.0),
    "torque": ("N m", 1.0, 1.0, 1.0),
    "time": ("s", 1.0, 1.0, 1.0),
    "mass": ("mg", 1e6, 1.0, 1e-6),
    "twist": ("turns/m", 1.0, 1.0, 1.0),
    "strain": ("%", 100.0, 1.0, 1e-2),
    "percent": ("%", 100.0, 1.0, 1e-2),     # any other ratio as a percentage
    "energy": ("mJ", 1e3, 1.0, 1e-3),
    "modulus": ("GPa", 1e-9, 1.0, 1e9),
    "specific_modulus": ("cN/tex", 1.0, 1e4, 1e4),  # Pa / (kg/m^3) = N m/kg; 1 cN/tex = 1e4 N m/kg
    "force_per_tex": ("cN/tex", 100.0, 1.0, 1e-2),  # N/tex as cN/tex
    "stiffness": ("N/mm", 1e-3, 1.0, 1e3),
    "short_time": ("us", 1e6, 1.0, 1e-6),
}
DISPLAY: dict[str, str] = {k: v[0] for k, v in SHOWN.items() if k in KINDS}  # the hint for a number without a unit


def display(value, quantity: str):
    """An SI value (a float or an array) in its display unit, ``SHOWN[quantity]``."""
    _, a, b, _ = SHOWN[quantity]
    return value * a / b


def from_display(value, quantity: str):
    """A value in its display unit (``SHOWN[quantity]``, e.g. a reference table's mm) back in SI."""
    return value * SHOWN[quantity][3]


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
    """A number then a unit pint knows (the unit alone is parsed, so "2 5 mm" is no quantity)."""
    import pint

    m = _NUMBER.match(text)
    unit_text = text[m.end():].strip() if m else ""
    if m is None or not unit_text or unit_text[0] in "0123456789+-.":
        raise UnitError(f"cannot read {text!r} as a {kind}: write a number then a unit, e.g. '{example}'")
    ureg = registry()
    try:
        unit = ureg.parse_units(unit_text)
    except pint.errors.UndefinedUnitError as exc:
        raise UnitError(f"cannot read {text!r} as a {kind} (e.g. '{example}'): {exc}") from None
    except Exception:
        raise UnitError(f"cannot read {text!r} as a {kind} (e.g. '{example}')") from None
    if unit.dimensionless:
        raise UnitError(f"{text!r} is dimensionless, not a {kind} (e.g. '{example}')")
    try:
        return float(ureg.Quantity(float(m.group(1)), unit).to(si_unit).magnitude)
    except pint.errors.DimensionalityError:
        raise UnitError(f"{text!r} is not a {kind}: its unit is {unit:~} (e.g. '{example}')") from None


def unitless(value: object) -> str | None:
    """The text of ``value`` if it is a plain finite number (or a numeric string), else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return str(value) if math.isfinite(value) else None
    if isinstance(value, str):
        text = value.strip()
        try:
            number = float(text)
        except ValueError:
            return None
        return text if math.isfinite(number) else None
    return None


def missing_unit(text: str, kind: str) -> str:
    """The error for a plain number given as text where a ``kind`` belongs, with a hint.

    The hint is the number in the kind's display unit (mm, MPa, mm/min ...);
    a pressure of 1e5 or more is hinted in Pa (1e5 MPa is beyond any fibre).
    """
    unit = DISPLAY[kind]
    if kind == "pressure" and abs(float(text)) >= 1e5:
        unit = "Pa"
    return f"{text} has no unit; a {kind} needs one: {text} {unit}?"


def format_si(value: float, unit: str) -> str:
    """A quantity written back with its unit, for the resolved scenario: every digit (the shortest
    text that reads back as the same float), so a resolved scenario reruns bitwise."""
    text = next(t for t in (f"{value:.{p}g}" for p in range(10, 18)) if float(t) == value)
    return f"{text} {unit}"
