"""The typed values of a scenario: quantities with units (SI inside), plain numbers, strict sections.

Shared by the scenario schema and the test kinds (each kind declares its
own ``test:`` fields with these types).
"""
# No ``from __future__ import annotations`` (see scenario.py): the sections' fields are read as objects.

import re
from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict

from . import units
from .limits import MAX_SEED, MAX_STEPS  # noqa: F401 (the scenario's bounds)


@dataclass(frozen=True)
class QuantityKind:
    """Marks a float field as a quantity of this kind (see ``units.KINDS``)."""

    kind: str


# Magnitudes a quantity may have (SI, zero aside), many decades beyond any fibre test: past
# them the derived masses, stiffnesses and steps leave floating point (1/mass overflows ...).
RANGES = {"length": (1e-9, 1e6), "velocity": (1e-15, 1e4), "pressure": (1e-3, 1e15), "density": (1e-3, 1e6),
          "force": (1e-18, 1e9), "torque": (1e-27, 1e9), "time": (1e-18, 1e6)}


def _quantity(kind: str):
    lo, hi = RANGES[kind]

    def parse(value: Any) -> float:
        try:
            v = units.to_si(value, kind)
        except units.UnitError as exc:
            raise ValueError(str(exc)) from None
        if v != 0 and not lo <= abs(v) <= hi:
            raise ValueError(f"{value!r} is outside the magnitudes this model takes for a {kind} "
                             f"({lo:g} to {hi:g} {units.KINDS[kind][0]})")
        return v

    return Annotated[float, BeforeValidator(parse), QuantityKind(kind)]


Length = _quantity("length")
Velocity = _quantity("velocity")
Pressure = _quantity("pressure")
Density = _quantity("density")
Force = _quantity("force")
Torque = _quantity("torque")
Time = _quantity("time")


def _not_bool(value: Any) -> Any:
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got a boolean ({value})")
    return value


# Plain numbers: YAML's true/yes are no numbers (pydantic would read them as 1).
Number = Annotated[float, BeforeValidator(_not_bool)]
Integer = Annotated[int, BeforeValidator(_not_bool)]

_NAME = re.compile(r"[A-Za-z0-9_+-]([A-Za-z0-9_.+-]*[A-Za-z0-9_+-])?")


class _Strict(BaseModel):
    # defer_build: a section's own validator is built when it is first used on its own; validating a
    # Scenario needs only the Scenario's (which holds every section's schema), so importing the
    # scenario builds a few validators rather than one per section (the checks are the same)
    model_config = ConfigDict(extra="forbid", validate_default=True, frozen=True, allow_inf_nan=False,
                              defer_build=True)


def typical(value) -> float:
    """A plain value, or a distribution's typical value (its mean, or the mean of its values)."""
    return float(value) if isinstance(value, (int, float)) else value.typical
