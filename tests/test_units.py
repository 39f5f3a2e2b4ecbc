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


@pytest.mark.parametrize("text,kind,message", [
    ("25 percent", "length", "is dimensionless"),
    ("25 %", "length", "is dimensionless"),
    ("3 m/m", "length", "is dimensionless"),
    ("2 5 mm", "length", "cannot read '2 5 mm'"),
    ("2 1 mm", "length", "cannot read"),
    ("mm", "length", "cannot read 'mm'"),
    ("25 mm mm", "length", "is not a length"),
    ("1e999 mm", "length", "must be finite"),
])
def test_dimensionless_and_malformed_quantities_are_refused(text, kind, message):
    with pytest.raises(units.UnitError, match=message):
        units.to_si(text, kind)


def test_pint_still_reads_units_outside_the_table():
    assert units.to_si("0.34 millimeter", "length") == pytest.approx(0.34e-3, rel=1e-15)
    assert units.to_si("2 inch", "length") == pytest.approx(0.0508, rel=1e-15)


@pytest.mark.parametrize("value,text", [(25, "25"), (0.34, "0.34"), ("1.02e10", "1.02e10"), (" 7 ", "7"),
                                        ("25 mm", None), (True, None), (float("nan"), None), ("inf", None),
                                        (None, None), ([1], None)])
def test_unitless_finds_plain_numbers(value, text):
    assert units.unitless(value) == text


@pytest.mark.parametrize("text,kind,hint", [
    ("25", "length", "25 mm?"), ("2", "velocity", "2 mm/min?"), ("358", "pressure", "358 MPa?"),
    ("1.02e10", "pressure", "1.02e10 Pa?"), ("1480", "density", "1480 kg/m^3?"), ("1e-4", "force", "1e-4 N?"),
    ("1e-7", "torque", "1e-7 N m?"), ("5e-8", "time", "5e-8 s?"), ("3.5", "mass", "3.5 mg?"),
])
def test_missing_unit_hints_the_display_unit(text, kind, hint):
    message = units.missing_unit(text, kind)
    assert message == f"{text} has no unit; a {kind} needs one: {hint}"
    assert units.to_si(hint.rstrip("?"), kind) > 0  # the hint itself reads


def test_plain_numbers_stay_si_for_python():
    assert units.to_si(0.025, "length") == 0.025
    assert units.to_si("1.02e10", "pressure") == 1.02e10


@settings(max_examples=300, deadline=None)
@given(kind=st.sampled_from([k for k in units.KINDS if k != "twist"]),
       value=st.floats(min_value=1e-30, max_value=1e30, allow_nan=False, allow_infinity=False))
def test_a_resolved_quantity_reads_back_as_the_same_float(kind, value):
    """scenario.resolved.yaml writes every quantity so that it reruns bitwise (a yarn's twist,
    derived from its helix angle, was written to 10 digits and its rerun differed)."""
    assert units.to_si(units.format_si(value, units.KINDS[kind][0]), kind) == value


@settings(max_examples=100, deadline=None)
@given(value=st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False))
def test_a_resolved_twist_reads_back_as_the_same_float(value):
    from taichi_fibre import yarn

    assert yarn.parse_twist(units.format_si(value, "turns/m")) == ("twist", value)
