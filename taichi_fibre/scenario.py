"""The scenario: a strict pydantic model of the YAML file, SI inside.

Quantities are written with units ("25 mm", "358 MPa"); plain numbers are
SI, for the Python API only: ``load_scenario`` refuses a dimensional value
without a unit in the file or in a ``--set`` (``require_units``). It applies
dotted ``--set path=value`` overrides before validation; every error is one
line naming the file and the field. The YAML reader refuses duplicate keys,
aliases that expand a document by more than ``MAX_ALIAS_NODES`` nodes and
files over ``MAX_FILE_BYTES``.
"""
# No ``from __future__ import annotations``: pydantic would compile and evaluate every field's
# annotation from its text when the models are built, at each import (Python >= 3.10 reads ``X | None``).

import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
import yaml
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, ValidationInfo,
                      field_validator, model_validator)

from . import units
from .units import display
from .errors import ScenarioError


from .quantities import (MAX_SEED, MAX_STEPS, RANGES, _NAME, Density, Force, Integer, Length, Number,  # noqa: F401
                         Pressure, QuantityKind, Time, Torque, Velocity, _quantity, _Strict, typical)
from . import kinds, yarn


def _distribution(kind: str, quantity):
    """A distribution of a quantity: normal truncated at a positive minimum, lognormal, or measured values."""

    class Distribution(_Strict):
        distribution: Literal["normal", "lognormal", "values"] = Field(
            description="normal (truncated at min), lognormal (of this mean and sd) or values (drawn from the list)")
        mean: quantity | None = Field(None, gt=0, description="normal, lognormal: the mean")
        sd: quantity | None = Field(None, ge=0, description="normal, lognormal: the standard deviation")
        min: quantity | None = Field(None, gt=0, description="normal: truncation (default mean/10)")
        values: list[quantity] | None = Field(None, description="values: the measured values, drawn with equal chance")

        @model_validator(mode="after")
        def _check(self):
            if self.distribution == "values":
                if not self.values or any(not v > 0 for v in self.values):
                    raise ValueError("'values' needs a non-empty list of positive values")
            elif self.mean is None or self.sd is None:
                raise ValueError(f"a {self.distribution} distribution needs mean and sd")
            elif self.distribution == "normal" and self.min is not None and self.min > self.mean + 3.0 * self.sd:
                raise ValueError(f"min ({self.min:g}) is more than 3 SD above the mean ({self.mean:g}): "
                                 f"the truncated normal distribution would hardly ever reach it")
            return self

        @property
        def typical(self) -> float:
            return float(np.mean(self.values)) if self.distribution == "values" else float(self.mean)

        def draw(self, rng) -> float:
            if self.distribution == "values":
                return float(rng.choice(self.values))
            if self.distribution == "lognormal":
                s2 = math.log1p((self.sd / self.mean) ** 2)
                return float(rng.lognormal(math.log(self.mean) - s2 / 2, math.sqrt(s2)))
            lo = self.min if self.min is not None else self.mean / 10
            for _ in range(10_000):
                x = rng.normal(self.mean, self.sd)
                if x >= lo:
                    return float(x)
            raise ValueError(f"the normal distribution hardly reaches its minimum {lo:g}")

    Distribution.__name__ = Distribution.__qualname__ = f"{kind.title()}Distribution"
    return Distribution


LengthDistribution = _distribution("length", Length)
PressureDistribution = _distribution("pressure", Pressure)


class Crimp(_Strict):
    """Initial waviness: ball centres on a sine of this amplitude and wavelength in the fibre's plane."""

    amplitude: Length = Field(gt=0, description="the crimp's amplitude, at most its wavelength [m]")
    wavelength: Length = Field(gt=0, description="the crimp's wavelength, at least fibre.length / 1000 [m]")


class Interface(_Strict):
    """Bonds joining neighbouring strands of a bundle, ball to ball across."""

    modulus: Pressure = Field(gt=0, description="the interface bonds' modulus E_bar [Pa]")
    stiffness_ratio: Number = Field(1.0, ge=1e-3, le=1e3, description="kn_bar / ks_bar of the interface bonds")
    tensile_strength: Pressure = Field(gt=0, description="the interface bonds' tensile strength [Pa]")
    shear_strength: Pressure = Field(gt=0, description="the interface bonds' shear strength [Pa]")
    radius_multiplier: Number = Field(0.5, ge=1e-3, le=1, description="the interface bond's radius over the ball's")


class Fibre(_Strict):
    length: Length = Field(gt=0, description="fibre length l [m]")
    diameter: Union[Length, LengthDistribution] = Field(description="fibre (strand) and ball diameter D [m]")
    density: Density = Field(1480.0, gt=0, description="fibre particle density [kg/m^3]")
    direction: tuple[Number, Number, Number] = Field((1.0, 0.0, 0.0), description="fibre axis in space")
    crimp: Crimp | None = None
    strands: Integer = Field(1, ge=1, le=61, description="parallel strands of a technical fibre (bundle)")
    packing: Literal["clear", "compact"] = Field(
        "clear", description="a twisted yarn's rings: 'clear' (where the strands' helices clear each other) or "
                             "'compact' (each ring on the one inside; docs/theory/yarns.md)")
    twist: Annotated[Any, QuantityKind("twist")] = Field(
        None, description="a twisted yarn: turns per metre ('200 turns/m') or the outer strands' helix angle ('10 deg')")
    diameter_profile: list[Length] | None = Field(
        None, description="diameters measured at equally spaced points from the fixed grip to the pulled grip: each "
                          "ball's diameter is interpolated linearly at its centre (fibre.diameter stays the nominal "
                          "diameter of the stress and modulus; docs/howto/crimp-bundles.md, A diameter that varies along the fibre)")

    @field_validator("diameter")
    @classmethod
    def _thinner_than_long(cls, diameter, info: ValidationInfo):
        length = info.data.get("length")
        d = typical(diameter)
        if not d > 0:
            raise ValueError(f"must be positive, got {d}")
        if length is not None and d >= length:
            raise ValueError(f"diameter ({display(d, 'length'):g} mm) must be smaller than length ({display(length, 'length'):g} mm)")
        return diameter

    @field_validator("crimp")
    @classmethod
    def _sampled_crimp(cls, crimp, info: ValidationInfo):
        length = info.data.get("length")
        if crimp is not None and crimp.amplitude > crimp.wavelength:
            raise ValueError(f"the amplitude ({display(crimp.amplitude, 'length'):g} mm) must not exceed the wavelength "
                             f"({display(crimp.wavelength, 'length'):g} mm)")
        if crimp is not None and length is not None and crimp.wavelength < length / 1000:
            raise ValueError(f"the wavelength ({display(crimp.wavelength, 'length'):g} mm) must be at least a thousandth "
                             f"of the length ({display(length, 'length'):g} mm)")
        return crimp

    @field_validator("twist")
    @classmethod
    def _twist(cls, twist, info: ValidationInfo):
        """Turns per metre [1/m]; a helix angle becomes the twist that lays the outer ring at it."""
        if twist is None:
            return None

        d, k = info.data.get("diameter"), info.data.get("strands")
        if d is None or k is None:
            return twist
        return yarn.check(k, typical(d), twist, bonded=False, crimped=info.data.get("crimp") is not None,
                          compact=info.data.get("packing") == "compact", length=info.data.get("length"))

    @field_validator("diameter_profile")
    @classmethod
    def _profile(cls, profile, info: ValidationInfo):
        """At least two positive points, each thinner than the fibre is long, at least the largest of them apart
        (balls about a diameter long cannot follow a profile that changes within one ball)."""
        if profile is None:
            return None
        if len(profile) < 2:
            raise ValueError(f"needs at least 2 points (the fixed and the pulled grip), got {len(profile)}")
        bad = next((i for i, d in enumerate(profile) if not (d > 0 and math.isfinite(d))), None)
        if bad is not None:
            raise ValueError(f"point {bad} must be a positive diameter, got {profile[bad]!r} m")
        length = info.data.get("length")
        if length is not None:
            widest = max(profile)
            if widest >= length:
                raise ValueError(f"its largest diameter ({display(widest, 'length'):g} mm) must be smaller than the "
                                 f"length ({display(length, 'length'):g} mm)")
            spacing = length / (len(profile) - 1)
            if spacing < widest:
                raise ValueError(f"its {len(profile)} points are {display(spacing, 'length'):.4g} mm apart, closer than "
                                 f"its largest diameter ({display(widest, 'length'):g} mm): balls a diameter long "
                                 f"cannot follow it; give at most {int(length // widest) + 1} points")
        return [float(d) for d in profile]

    @model_validator(mode="after")
    def _profile_alone(self):
        """A diameter profile lays one straight strand; what it does not lay is refused, naming the field."""
        if self.diameter_profile is None:
            return self
        clash = [(self.strands > 1, "strands", "a profile lays one strand; fibre.strands must be 1"),
                 (self.twist is not None, "twist", "a profile lays one straight strand, not a twisted yarn"),
                 (self.crimp is not None, "crimp", "a profile lays a straight strand; drop fibre.crimp or the profile"),
                 (not isinstance(self.diameter, float), "diameter",
                  "is a distribution: with fibre.diameter_profile the balls follow the profile; fibre.diameter is "
                  "its nominal diameter, one value")]
        for bad, field, why in clash:
            if bad:
                raise ValueError(f"fibre.{field} with fibre.diameter_profile: {why}")
        lo, hi = min(self.diameter_profile), max(self.diameter_profile)
        if not lo * (1 - 1e-12) <= self.diameter <= hi * (1 + 1e-12):
            raise ValueError(f"fibre.diameter ({display(self.diameter, 'length'):g} mm), the nominal diameter of the "
                             f"stress, must lie within fibre.diameter_profile ({display(lo, 'length'):g} to "
                             f"{display(hi, 'length'):g} mm), as a mean of the measured diameters does")
        return self

    @field_validator("direction")
    @classmethod
    def _non_zero(cls, direction):
        if not all(abs(c) <= 1e100 for c in direction) or sum(c * c for c in direction) == 0.0:
            raise ValueError("direction must be a non-zero vector of finite components (at most 1e100)")
        return direction


class Ball(_Strict):
    modulus: Pressure = Field(1.25e7, gt=0, description="ball modulus E_c [Pa]; kn = 4 R E_c")
    stiffness_ratio: Number = Field(1.0, ge=1e-3, le=1e3, description="kn/ks of the ball contact")
    friction: Number = Field(1.0, ge=0, le=100, description="ball friction coefficient")


class Bond(_Strict):
    modulus: Union[Pressure, PressureDistribution] = Field(description="bond modulus E_bar [Pa]; kn_bar = E_bar / L")
    stiffness_ratio: Number = Field(1.0, ge=1e-3, le=1e3, description="kn_bar/ks_bar")
    tensile_strength: Union[Pressure, PressureDistribution] = Field(description="sigma_c [Pa] (Weibull scale when weibull_modulus is set)")
    shear_strength: Pressure = Field(gt=0, description="tau_c [Pa]")
    radius_multiplier: Number = Field(1.0, ge=1e-3, le=10, description="lambda: bond radius = lambda R")
    weibull_modulus: Number | None = Field(None, ge=0.1, le=1000, description="per-bond strength scatter: Weibull modulus m")
    weibull_reference_diameter: Length | None = Field(
        None, gt=0, description="size effect: the Weibull scale is a bond's of this diameter, a bond of diameter d "
                                "(volume ~ d^3) has scale sigma_c (d/d_ref)^(-3/m) (specimen.weibull_size_factor)")

    @field_validator("modulus", "tensile_strength")
    @classmethod
    def _positive(cls, v):
        if isinstance(v, float) and not v > 0:
            raise ValueError(f"must be positive, got {v}")
        return v

    @model_validator(mode="after")
    def _size_effect(self):
        if self.weibull_reference_diameter is not None and not self.weibull_modulus:
            raise ValueError("weibull_reference_diameter needs weibull_modulus (the size effect is Weibull's: "
                             "a bond's scale referred to the reference volume)")
        return self


def _choices(annotation) -> tuple | None:
    """The values of a ``Literal[...]`` field type, else None."""
    return get_args(annotation) if get_origin(annotation) is Literal else None


def _shared_field(name: str, specs: dict[str, tuple]) -> tuple:
    """One field of the test: block that several kinds declare: the same, or choices of each
    kind's own (``Literal``) merged, with the one default they share."""
    first = next(iter(specs.values()))
    if len(specs) == 1:
        return first
    choices = [_choices(annotation) for annotation, _ in specs.values()]
    defaults = {repr(getattr(default, "default", default)) for _, default in specs.values()}
    if any(c is None for c in choices) or len(defaults) > 1:
        if len({repr(spec) for spec in specs.values()}) > 1:
            raise TypeError(f"test.{name} is declared differently by {', '.join(specs)}: only choices "
                            f"(Literal) with one default may be merged")
        return first
    merged = tuple(dict.fromkeys(v for c in choices for v in c))
    return (Literal[merged], first[1])


def _test_model():
    """The test: block: ``kind`` and the fields every kind declares (``kinds/``), each kind's checks.

    A field of another kind is refused when it has no default (a quantity only that kind reads) or
    is set to another value than its default (``load: ramp_to_failure`` on a tensile test). A
    field of choices several kinds declare takes each kind's choices, and refuses for a kind
    the choices only others have.
    """
    from pydantic import create_model

    declared: dict[str, dict[str, tuple]] = {}
    owners: dict[str, list[str]] = {}
    for kind in kinds.KINDS.values():
        for name, spec in kind.fields.items():
            declared.setdefault(name, {})[kind.name] = spec
        for name in kind.uses:
            owners.setdefault(name, []).append(kind.name)
    fields = {name: _shared_field(name, specs) for name, specs in declared.items()}

    def check(self):
        kind = kinds.get(self.kind)
        for name, users in owners.items():
            value, default = getattr(self, name), type(self).model_fields[name].default
            if self.kind not in users and value is not None and (
                    default is None or (name in self.model_fields_set and value != default)):
                who = f"{', '.join(users[:-1])} and {users[-1]}" if len(users) > 1 else users[0]
                raise ValueError(f"{name} belongs to {who} tests, not {self.kind}")
        for name, specs in declared.items():
            own = _choices(specs[self.kind][0]) if self.kind in specs else None
            if own is not None and getattr(self, name) not in own:
                names = [str(c) for c in own]
                choices = f"{', '.join(names[:-1])} or {names[-1]}" if len(names) > 1 else names[0]
                raise ValueError(f"{name} {getattr(self, name)!r} is not for {self.kind} tests; choose {choices}")
        kind.check(self)
        return self

    return create_model("Test", __base__=_Strict, __validators__={"_check": model_validator(mode="after")(check)},
                        kind=(Literal[kinds.names()], Field("tensile", description="the test: " + ", ".join(kinds.names()))),
                        **fields)


Test = _test_model()


class Solver(_Strict):
    damping: Number = Field(0.7, ge=0, lt=1, description="PFC local damping alpha")
    timestep_safety: Number = Field(0.8, ge=1e-3, le=1, description="dt = safety * critical step")
    timestep: Union[Literal["auto"], Time] = Field("auto", description="'auto' or a step [s] below the critical one")
    speedup: Union[Literal["auto"], Number] = Field("auto", description="pull speed-up factor; 1 = the real speed")
    quasi_static_ratio: Number = Field(15.0, ge=1e-3, le=1e6, description="auto speed-up: test time in axial wave transit times")
    min_steps: Integer = Field(2000, ge=1, le=MAX_STEPS, description="auto speed-up: at least this many steps to the "
                               "expected end (a scheduled pull: a resolution at the break of at most 1/min_steps)")
    affine_start: bool = Field(True, description="start on the steady quasi-static velocity field (tensile: affine; "
                                                 "cantilever/torsion: the rate of the static response to the ramp)")
    force_speedup: bool = Field(False, description="run an explicit speed-up that leaves fewer than min_steps steps")
    grip_schedule: bool = Field(True, description="tensile, one straight strand, auto speed-up: the grip runs fast to "
                                                  "two fast steps before the expected break, then slow (break_resolution)")
    break_resolution: Number = Field(1e-4, gt=0, le=0.01, description="scheduled pull: grip travel per step in the slow "
                                                                      "stage, relative to the expected travel")
    schedule_transits: Number = Field(2.0, ge=0.1, le=1e4, description="scheduled pull: the fast stage lasts this many "
                                                                       "axial wave transits")
    record_points: Integer = Field(400, ge=10, le=100_000, description="curve points recorded per test")
    max_steps: Integer = Field(200_000_000, gt=0, le=MAX_STEPS, description="hard cap on steps per test")
    static_tolerance: Number = Field(1e-7, gt=0, lt=1, description="cantilever/torsion: relative change that counts as static")
    ramp_periods: Number = Field(20.0, ge=1, le=1e6, description="cantilever/torsion: the load rises over this many "
                                                                 "periods of the beam's slowest mode (an upper bound)")

    @field_validator("speedup")
    @classmethod
    def _speedup(cls, v):
        if v != "auto" and not 1.0 <= v <= 1e12:
            raise ValueError(f"must be 'auto' or a number from 1 to 1e12, got {v}")
        return v

    @field_validator("timestep")
    @classmethod
    def _timestep(cls, v):
        if v != "auto" and not v > 0:
            raise ValueError(f"must be 'auto' or a positive time, got {v} s")
        return v


class Measured(_Strict):
    max_stress: Pressure = Field(gt=0, description="measured maximum stress [Pa] (Table 1)")
    elongation: Length = Field(gt=0, description="measured elongation at maximum load [m] (Table 1)")


class Calibrate(_Strict):
    """What to calibrate and against which measurement (paper section 3.2.2)."""

    parameter: str = Field("bond.modulus", description="the dotted path of the parameter calibrated")
    targets: Literal["elongation", "stress_and_elongation"] = Field(
        "elongation", description="elongation: one parameter at the measured stress; stress_and_elongation: "
                                  "bond.modulus and bond.tensile_strength with real breakage")
    measured: Measured
    grid: list[Union[Number, str]] | None = Field(None, description="candidate values (grid mode)")
    bracket: tuple[Union[Number, str], Union[Number, str]] | None = Field(
        None, description="solve mode: the range searched, two values with their units")
    tolerance_percent: Number = Field(0.1, gt=0, description="solve mode: relative error to reach [%]")
    candidates_per_round: Integer = Field(4, ge=1, le=64, description="solve mode: candidates run in one batch a round")


class PopulationMix(_Strict):
    """A population that mixes single strands and bundles (``fibre population``, ``fibre calibrate --population``)."""

    bundle_fraction: Number = Field(ge=0, le=1, description="the share of a population's fibres drawn as bundles")
    bundle_strands: Integer = Field(2, ge=2, le=19, description="strands of a bundle member, each of diameter "
                                                                "d / sqrt(k) for the drawn (measured) diameter d")


# The test kinds that pull a fibre laid out along a diameter profile (kinds whose loads and readings
# hold per bond: the tensile pull and the cyclic one built on it).
PROFILE_KINDS = ("tensile", "cyclic")

# The values a population draws per fibre (a distribution in the scenario) and their quantity kinds.
DRAWN = {"fibre.diameter": "length", "bond.modulus": "pressure", "bond.tensile_strength": "pressure"}


class Scenario(_Strict):
    """A validated scenario: the fibre, its materials, the test and the solver settings (SI inside)."""

    def __repr__(self) -> str:
        """Its values in their display units, as a scenario file would give them (unset ones left out)."""
        return "Scenario\n" + yaml.safe_dump(resolved(self, shown=True), sort_keys=False, allow_unicode=True,
                                              default_flow_style=None).rstrip()

    name: str = Field(max_length=200, description="a file-name-safe slug: results/<name>/")
    description: str = Field("", description="a line on what the scenario is, shown in tables and the gallery")
    seed: Integer = Field(0, ge=0, le=MAX_SEED, description="the seed of every random draw (Weibull strengths, a "
                                                           "population): the same seed, the same numbers")
    fibre: Fibre
    ball: Ball = Ball()
    bond: Bond
    test: Test = Test()
    solver: Solver = Solver()
    interface: Interface | Literal["none"] | None = None  # "none": strands held by friction (contacts) only
    calibrate: Calibrate | None = None
    sweep: dict[str, Any] | None = Field(None, description="a sweep: {vary: {PATH: [values]}, zip: bool, outputs: "
                                                          "[result keys]} (fibre sweep)")
    population: PopulationMix | None = None

    @field_validator("name")
    @classmethod
    def _slug(cls, name):
        if not _NAME.fullmatch(name) or ".." in name:
            raise ValueError(f"must be a file-name-safe name: letters, digits, _, -, + and . (a dot neither "
                             f"first nor last, no '..'; no '/'), got {name!r}")
        return name

    @model_validator(mode="after")
    def _bundle(self):
        if self.fibre.strands > 1 and self.interface is None:
            raise ValueError("fibre.strands > 1 needs an interface: block (modulus, tensile_strength, shear_strength), "
                             "or interface: none for strands held by their contacts only")
        if self.fibre.packing == "compact" and self.fibre.twist is None:
            raise ValueError("fibre.packing: compact lays a twisted yarn's rings; it needs fibre.twist (0 deg for straight)")
        if self.fibre.twist is not None and isinstance(self.interface, Interface):
            try:
                yarn.check(self.fibre.strands, typical(self.fibre.diameter), self.fibre.twist, bonded=True, crimped=False,
                           compact=self.fibre.packing == "compact", length=self.fibre.length)
            except ValueError as exc:
                raise ValueError(f"fibre.twist: {exc}") from None

        if self.fibre.strands > 1 and not kinds.get(self.test.kind).bundles:
            bundled = [k.name for k in kinds.KINDS.values() if k.bundles]
            raise ValueError(f"bundles (fibre.strands > 1) support {' and '.join(bundled)} tests only")
        if self.population is not None and self.population.bundle_fraction > 0:
            if self.interface is None:
                raise ValueError("population.bundle_fraction > 0 needs an interface: block for its bundles "
                                 "(modulus, tensile_strength, shear_strength)")
            if not kinds.get(self.test.kind).bundles:
                bundled = [k.name for k in kinds.KINDS.values() if k.bundles]
                raise ValueError(f"population.bundle_fraction: bundles support {' and '.join(bundled)} tests only")
            if self.fibre.strands > 1:
                raise ValueError("population.bundle_fraction mixes single strands and bundles: fibre.strands "
                                 "must be 1 (population.bundle_strands sets the bundles')")
        return self

    @model_validator(mode="after")
    def _profiled(self):
        """What a diameter profile does not support, refused naming the field (docs/howto/crimp-bundles.md, A diameter that varies)."""
        if self.fibre.diameter_profile is None:
            return self
        if self.test.kind not in PROFILE_KINDS:
            raise ValueError(f"fibre.diameter_profile: {self.test.kind} tests assume equal balls (their closed forms "
                             f"and loads); a profile supports {' and '.join(PROFILE_KINDS)} tests")
        if self.bond.weibull_reference_diameter is not None:
            raise ValueError("bond.weibull_reference_diameter with fibre.diameter_profile: the size effect is written "
                             "for bonds of one diameter; drop it (weibull_modulus alone scatters the strengths)")
        if self.population is not None and self.population.bundle_fraction > 0:
            raise ValueError("population.bundle_fraction with fibre.diameter_profile: a profile lays one strand, "
                             "not a bundle")
        return self

    def distributions(self) -> dict[str, Any]:
        """Dotted path -> distribution, for every value drawn per fibre of a population."""
        out = {}
        for path in DRAWN:
            v = get_path(self, path)
            if isinstance(v, BaseModel):
                out[path] = v
        return out

    def draw(self, rng, also: dict[str, Any] | None = None, source: str = "<scenario>") -> "Scenario":
        """One concrete fibre: every distribution replaced by a draw, and the dotted-path values ``also``
        set in the same validation (a population's seed and name of each fibre). A draw the schema
        refuses is refused as ``source`` (the scenario's file), with the drawn values."""
        values = {p: d.draw(rng) for p, d in self.distributions().items()}
        if not values:
            return self.with_overrides(also, source) if also else self
        return self.with_overrides({**values, **(also or {})}, drawn_source(source, values))

    def with_overrides(self, overrides: dict[str, Any], source: str = "<override>") -> "Scenario":
        """A copy with dotted-path values replaced (and validated)."""
        raw = self.model_dump(mode="python")
        for path, value in overrides.items():
            set_path(raw, path, value, source)
        return validate(raw, source)


def drawn_source(source: str, values: dict[str, float]) -> str:
    """How a refusal names a population's drawn fibre: its scenario's file and the values drawn (SI in,
    shown in the units of the tables)."""
    drawn = ", ".join(f"{p} = {display(v, DRAWN[p]):.6g} {units.SHOWN[DRAWN[p]][0]}" for p, v in values.items())
    return f"{source} (a fibre drawn with {drawn})"


def _members(annotation) -> list:
    """The alternatives of a field's type: Union/Optional flattened (Annotated kept)."""
    if get_origin(annotation) is Union or type(annotation).__name__ == "UnionType":
        return [m for arg in get_args(annotation) for m in _members(arg)]
    return [annotation]


def _section(annotation, next_key: str | None = None):
    """The model class inside a field's type (a section, or a distribution), or None."""
    models = [m for m in _members(annotation) if isinstance(m, type) and issubclass(m, BaseModel)]
    return next((m for m in models if next_key in m.model_fields), models[0] if models else None)


def _model_at(path: list[str]):
    """The pydantic model class owning the last key of ``path`` (or None).

    Walks optional sections (``interface``, ``calibrate``, ``fibre.crimp``) and
    distributions (``fibre.diameter.sd``) too.
    """
    model: Any = Scenario
    for i, key in enumerate(path[:-1]):
        field = model.model_fields.get(key)
        model = _section(field.annotation, path[i + 1]) if field is not None else None
        if model is None:
            return None, key
    return model, path[-1]


def set_path(raw: dict, dotted: str, value: Any, source: str) -> None:
    """Set ``raw[a][b]... = value`` for ``dotted = 'a.b...'``, checking the path."""
    keys = dotted.split(".")
    model, key = _model_at(keys)
    if model is None or key not in model.model_fields:
        known = list(model.model_fields) if model is not None else list(Scenario.model_fields)
        hint = difflib.get_close_matches(key, known, n=1)
        suggestion = f" (did you mean '{hint[0]}'?)" if hint else ""
        raise ScenarioError(source, dotted, f"no such parameter{suggestion}")
    node = raw
    for i, k in enumerate(keys[:-1]):
        child = node.get(k)
        if child is None:
            child = node[k] = {}
        elif not isinstance(child, dict):
            parent = ".".join(keys[:i + 1])
            raise ScenarioError(source, dotted, f"{parent} is {child!r}, not a section of fields; "
                                                f"set {parent} as a whole (e.g. {parent}={{...}})")
        node = child
    node[keys[-1]] = value


def _quantity_kinds(annotation, metadata=()) -> list[str]:
    kinds = [m.kind for m in metadata if isinstance(m, QuantityKind)]
    return kinds + [m.kind for arg in _members(annotation) for m in getattr(arg, "__metadata__", ())
                    if isinstance(m, QuantityKind)]


def _unitless_in(value: Any, annotation, metadata, loc: list[str], parameter: Any):
    """(dotted field, number text, kind) of the first plain number where a quantity belongs, or None."""
    if isinstance(value, dict):
        model = _section(annotation)
        if model is None:
            return None
        for key, v in value.items():
            field = model.model_fields.get(key) if isinstance(key, str) else None
            if field is None:
                continue
            sub = [*loc, key]
            if model is Calibrate and key in ("grid", "bracket"):
                param = value.get("parameter", parameter)
                kind = quantity_kind(param) if isinstance(param, str) else None
                found = _unitless_in(v, list[_quantity(kind)], (), sub, parameter) if kind else None
            elif model is Scenario and key == "sweep":
                found = _unitless_in_sweep(v, sub)
            else:
                found = _unitless_in(v, field.annotation, field.metadata, sub, parameter)
            if found:
                return found
        return None
    if isinstance(value, (list, tuple)):
        inner = next((get_args(m)[0] for m in _members(annotation) if get_origin(m) is list), None)
        for i, v in enumerate(value if inner is not None else ()):
            found = _unitless_in(v, inner, (), [*loc, str(i)], parameter)
            if found:
                return found
        return None
    kinds = _quantity_kinds(annotation, metadata)
    text = units.unitless(value) if kinds else None
    return (".".join(loc), text, kinds[0]) if text is not None else None


def _unitless_in_sweep(block: Any, loc: list[str]):
    vary = block.get("vary") if isinstance(block, dict) else None
    for path, values in (vary.items() if isinstance(vary, dict) else ()):
        if isinstance(path, str) and isinstance(values, list):
            for i, v in enumerate(values):
                found = _unitless_in(_nest(path, v), Scenario, (), [], "bond.modulus")
                if found:
                    return f"{'.'.join(loc)}.vary.{path}[{i}]{found[0][len(path):]}", found[1], found[2]
    return None


def _nest(dotted: str, value: Any) -> dict:
    for key in reversed(dotted.split(".")):
        value = {key: value}
    return value


def require_units(raw: Any, source: str, path: str | None = None, parameter: Any = None) -> None:
    """Refuse a plain number where a dimensional value belongs, in text input (a file, ``--set``, ``--vary``).

    ``raw`` is a whole raw scenario, or the value set at ``path``. A plain
    number (YAML reads ``25`` as an int, ``1.02e10`` as a string) is SI for the
    Python API but ambiguous in a file: ``fibre.length: 25`` is an error with
    the hint ``25 mm?``. ``parameter`` is the calibrated parameter the values
    of ``calibrate.grid`` and ``calibrate.bracket`` belong to, when ``raw``
    does not say.
    """
    if parameter is None:
        parameter = "bond.modulus"
    doc = _nest(path, raw) if path else raw
    if not isinstance(doc, dict):
        return
    found = _unitless_in(doc, Scenario, (), [], parameter)
    if found:
        field, text, kind = found
        raise ScenarioError(source, field, units.missing_unit(text, kind))


def parse_override(text: str, source: str = "--set") -> tuple[str, Any]:
    """'bond.modulus=1.05e10 Pa' -> ('bond.modulus', '1.05e10 Pa').

    The value is read as YAML ('[1 mm, 2 mm]' is a list); one that is not
    YAML stays the text given.
    """
    if "=" not in text:
        raise ScenarioError(source, text, "expected PATH=VALUE, e.g. bond.modulus='1.05e10 Pa'")
    path, _, value = text.partition("=")
    path = path.strip()
    try:
        parsed = load_yaml_text(value) if value.strip() else value
    except YAMLRefused as exc:
        raise ScenarioError(source, f"{path}.{exc.field}" if exc.field else path, exc.problem) from None
    except yaml.YAMLError:
        parsed = value
    return path, parsed


def _clean_loc(err) -> list[str]:
    loc = [str(p) for p in err["loc"] if not (isinstance(p, str) and p.startswith(("function-", "literal[", "union[")))]
    return [p for p in loc if p not in ("float", "str", "constrained-float", "Interface")]  # Interface: or "none"


def _format_error(exc: ValidationError) -> tuple[str, str]:
    errors = exc.errors()
    err = errors[0]
    loc = _clean_loc(err)
    # a union ('auto' or a quantity): the quantity's complaint says more than "should be 'auto'"
    if err["type"] == "literal_error":
        err = next((e for e in errors if _clean_loc(e) == loc and e["type"] != "literal_error"), err)
    # a union given a mapping (a distribution): the model's complaint, not the plain value's
    if err["type"] == "value_error" and isinstance(err.get("input"), dict):
        err = next((e for e in errors if e is not err and _clean_loc(e)[:len(loc)] == loc), err)
        loc = _clean_loc(err)
    field = ".".join(loc) or None
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden" and loc:
        model, key = _model_at(loc)
        known = list(model.model_fields) if model is not None else []
        hint = difflib.get_close_matches(key, known, n=1)
        msg = "unknown key" + (f" (did you mean '{hint[0]}'?)" if hint else "")
    elif err["type"] == "missing":
        msg = "required field is missing"
    elif "input" in err and err["type"] not in ("value_error", "assertion_error") and not isinstance(err["input"], dict):
        msg = f"{msg} (got {err['input']!r})"
    return field, msg


def validate(raw: Any, source: str) -> Scenario:
    if not isinstance(raw, dict):
        raise ScenarioError(source, None, "a scenario must be a YAML mapping of sections (name, fibre, bond, ...)")
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        field, msg = _format_error(exc)
        raise ScenarioError(source, field, msg) from None


MAX_FILE_BYTES = 10_000_000   # a scenario is a few hundred bytes; measured value lists fit easily
MAX_ALIAS_NODES = 100_000     # nodes YAML aliases may add to a document (billion laughs)


class YAMLRefused(Exception):
    """YAML that parses but is refused: a duplicate key, aliases expanding too far."""

    def __init__(self, field: str | None, problem: str):
        super().__init__(f"{field}: {problem}" if field else problem)
        self.field, self.problem = field, problem


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing duplicate keys and alias bombs before anything is built."""

    def get_single_node(self):
        node = super().get_single_node()
        if node is not None:
            self._inspect(node)
        return node

    def _inspect(self, root) -> None:
        """Duplicate keys (with their dotted path), recursive aliases and the expanded size, on the node graph."""
        size: dict[int, int] = {}
        active: set[int] = set()
        stack = [(root, False, "")]
        while stack:
            node, finished, where = stack.pop()
            nid = id(node)
            children = ([n for pair in node.value for n in pair] if isinstance(node, yaml.MappingNode)
                        else list(node.value) if isinstance(node, yaml.SequenceNode) else [])
            if finished:
                active.discard(nid)
                size[nid] = 1 + sum(size[id(c)] for c in children)
                continue
            if nid in size:
                continue
            if nid in active:
                raise YAMLRefused(where or None, "a recursive YAML alias (a node containing itself)")
            active.add(nid)
            stack.append((node, True, where))
            if isinstance(node, yaml.MappingNode):
                seen = set()
                for key_node, value_node in node.value:
                    merge = key_node.tag == "tag:yaml.org,2002:merge"  # '<<: *base' may repeat keys
                    key = self.construct_object(key_node) if isinstance(key_node, yaml.ScalarNode) and not merge else None
                    name = repr(key) if not isinstance(key, str) or not key.isprintable() else key
                    label = where if merge else f"{where}.{name}" if where else name
                    try:
                        duplicate = key is not None and key in seen
                        seen.add(key)
                    except TypeError:
                        duplicate = False
                    if duplicate:
                        mark = key_node.start_mark
                        raise YAMLRefused(label, f"duplicate key (line {mark.line + 1}, column {mark.column + 1})")
                    stack.append((key_node, False, label))
                    stack.append((value_node, False, label))
            elif isinstance(node, yaml.SequenceNode):
                stack.extend((c, False, f"{where}.{i}" if where else str(i)) for i, c in enumerate(node.value))
        if size[id(root)] - len(size) > MAX_ALIAS_NODES:
            raise YAMLRefused(None, f"YAML aliases would expand the document to {size[id(root)]:.3g} nodes "
                                    f"(at most {MAX_ALIAS_NODES} more than written); refused before expanding")


def load_yaml_text(text: str) -> Any:
    """``yaml.safe_load`` refusing duplicate keys and alias bombs (``YAMLRefused``)."""
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def read_yaml(path: str | Path) -> Any:
    path = Path(path)
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ScenarioError(str(path), None, f"file is over {MAX_FILE_BYTES // 1_000_000} MB; not read")
        with path.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise ScenarioError(str(path), None, f"file is over {MAX_FILE_BYTES // 1_000_000} MB; not read")
        text = data.decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(str(path), None, "file not found") from None
    except (OSError, ValueError) as exc:  # a folder, no permission, not UTF-8, a bad path
        raise ScenarioError(str(path), None, f"cannot read: {exc.__class__.__name__}") from None
    try:
        return load_yaml_text(text)
    except YAMLRefused as exc:
        raise ScenarioError(str(path), exc.field, exc.problem) from None
    except RecursionError:
        raise ScenarioError(str(path), None, "invalid YAML: nested too deeply") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(str(path), None, f"invalid YAML: {where}{problem}") from None


def load_scenario(path: str | Path, overrides: list[str] | dict[str, Any] | None = None) -> Scenario:
    """Read, override and validate a scenario file.

    ``overrides`` are ``--set`` strings ('fibre.length=30 mm', text: a
    dimensional value needs its unit) or a dict of dotted paths to Python
    values (plain numbers are SI).
    """
    source = str(path)
    raw = read_yaml(path)
    if isinstance(raw, dict):
        require_units(raw, source)
        if overrides:
            text = not isinstance(overrides, dict)
            items = list(overrides.items()) if not text else [parse_override(o) for o in overrides]
            for dotted, value in items:
                set_path(raw, dotted, value, source)
            calibrate = raw.get("calibrate")
            parameter = calibrate.get("parameter") if isinstance(calibrate, dict) else None
            for dotted, value in items if text else ():
                require_units(value, source, dotted, parameter)
    return validate(raw, source)


def resolved(scn: Scenario, shown: bool = False) -> dict[str, Any]:
    """Every value after defaults and overrides, quantities with SI units (``shown``: in their display
    units, ``units.SHOWN``, and without the values left unset)."""

    def text(value: float, kind: str) -> str:
        if shown:
            return f"{float(units.display(value, kind)):.12g} {units.SHOWN[kind][0]}"  # rounding noise off
        return units.format_si(value, units.KINDS[kind][0])

    def walk(model: BaseModel) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, info in type(model).model_fields.items():
            value = getattr(model, key)
            kind = _kind_of(info)
            if isinstance(value, BaseModel):
                out[key] = walk(value)
            elif kind is not None and isinstance(value, float):
                out[key] = text(value, kind)
            elif isinstance(value, (list, tuple)) and _element_kind(info) is not None:  # a list of quantities
                out[key] = [text(v, _element_kind(info)) for v in value]
            elif isinstance(value, tuple):
                out[key] = list(value)
            elif value is not None or not shown:
                out[key] = value
        return out

    return walk(scn)


def get_path(scn: Scenario, dotted: str) -> Any:
    """The value at a dotted path, e.g. get_path(scn, 'bond.modulus') -> 1.02e10."""
    node: Any = scn
    for key in dotted.split("."):
        if not isinstance(node, BaseModel) or key not in type(node).model_fields:
            raise ScenarioError("<scenario>", dotted, "no such parameter")
        node = getattr(node, key)
    return node


def quantity_kind(dotted: str) -> str | None:
    """The quantity kind ('length', 'pressure', ...) of a dotted path, or None."""
    model, key = _model_at(dotted.split("."))
    if model is None or key not in model.model_fields:
        return None
    return _kind_of(model.model_fields[key])


def _element_kind(info) -> str | None:
    """The quantity kind of the items of a list field (``list[Length] | None``), or None."""
    for arg in _members(info.annotation):
        if get_origin(arg) is list:
            return next((k for a in get_args(arg) for k in _quantity_kinds(a)), None)
    return None


def _kind_of(info) -> str | None:
    """The quantity kind of a field, looking inside Union[quantity, ...] too."""
    kind = next((m.kind for m in info.metadata if isinstance(m, QuantityKind)), None)
    for arg in getattr(info.annotation, "__args__", ()) if kind is None else ():
        kind = next((m.kind for m in getattr(arg, "__metadata__", ()) if isinstance(m, QuantityKind)), kind)
    return kind
