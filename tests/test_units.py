"""The fast unit reader against pint: same SI value, and pint's say when it declines."""
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taichi_fibre import units

CASES = {
    "length": ["mm", "m", "um", "\u00b5m", "cm", "nm"],
    "velocity": ["mm/min", "m/s", "mm/s", "um/s", "m*s^-1", "m s**-1"],
    "pressure": ["Pa", "kPa", "MPa", "GPa", "N/mm^2", "N/m**2"],
    "density": ["kg/m^3", "g/cm^3", "kg m^-3", "kg/m**3"],
    "force": ["N", "mN", "kN", "uN"],
    "torque": ["N m", "N*m", "mN*mm", "N\u00b7m", "J"],
    "time": ["s", "ms", "us", "ns", "min", "h"],
    "mass": ["kg", "g", "mg", "ug"],
}
PAIRS = [(kind, unit) for kind, us in CASES.items() for unit in us]


@settings(max_examples=200, deadline=None)
@given(pair=st.sampled_from(PAIRS),
       number=st.floats(min_value=1e-12, max_value=1e12, allow_nan=False, allow_infinity=False))
def test_fast_reader_matches_pint(pair, number):
    kind, unit = pair
    text = f"{number!r} {unit}"
    fast = units._fast_si(text, kind)
    assert fast is not None, text
    assert fast == pytest.approx(units._parse_with_units(text, kind, *units.KINDS[kind]), rel=1e-14)


@pytest.mark.parametrize("text,kind", [
    ("25 mm", "pressure"),       # right unit, wrong kind: pint writes the error
    ("25 furlong", "length"),    # a unit not in the table
    ("25 mm/", "length"),        # dangling operator
    ("mm", "length"),            # no number
])
def test_fast_reader_declines(text, kind):
    assert units._fast_si(text, kind) is None


def test_wrong_kind_is_an_error_naming_the_unit():
    with pytest.raises(units.UnitError, match="is not a pressure"):
        units.to_si("25 mm", "pressure")
