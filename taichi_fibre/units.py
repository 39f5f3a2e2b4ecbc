"""Quantities at the boundary: strings with units in, SI floats out.

YAML and the command line take "25 mm", "2 mm/min", "358 MPa" or plain SI
numbers (PyYAML reads ``1.02e10`` as a string; it is accepted as a number).
pint is imported on first use only.
"""
from __future__ import annotations

import math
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
            number = _parse_with_units(text, kind, si_unit, example)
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
