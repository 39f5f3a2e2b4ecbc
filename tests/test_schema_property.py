"""Valid-looking input never crashes: random scenarios over the whole schema, through the CLI.

Every document is YAML text with units, mostly in range and sometimes not
(zero, negative, huge, inconsistent sections). `fibre show` must print JSON
(exit 0) or refuse in one line (exit 2, 3 or 4); `fibre run` on short fibres
too. Also: `--set` and `--vary` reach every section.
"""
import json
import math

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS
from taichi_fibre.scenario import Scenario, load_scenario
from taichi_fibre.sweep import expand, parse_vary

runner = CliRunner()

# units each kind may be written in, with their SI factors
UNITS = {
    "length": [("mm", 1e-3), ("um", 1e-6), ("m", 1.0), ("cm", 1e-2)],
    "velocity": [("mm/min", 1e-3 / 60), ("m/s", 1.0), ("mm/s", 1e-3)],
    "pressure": [("MPa", 1e6), ("Pa", 1.0), ("GPa", 1e9), ("kPa", 1e3)],
    "density": [("kg/m^3", 1.0), ("g/cm^3", 1e3)],
    "force": [("N", 1.0), ("mN", 1e-3), ("uN", 1e-6)],
    "torque": [("N m", 1.0), ("mN*mm", 1e-6)],
    "time": [("s", 1.0), ("ns", 1e-9), ("us", 1e-6)],
}


def log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda x: 10.0 ** x)


def written(kind, si):
    """A strategy writing the SI value ``si`` in one of the units of ``kind``."""
    return st.sampled_from(UNITS[kind]).map(lambda u: f"{si / u[1]!r} {u[0]}")


def quantity(kind, lo, hi):
    """A quantity of ``kind`` between ``lo`` and ``hi`` (SI), in one of its units."""
    return log_uniform(lo, hi).flatmap(lambda si: written(kind, si))


def distribution(kind, lo, hi):
    q = quantity(kind, lo, hi)
    return st.one_of(
        st.fixed_dictionaries({"distribution": st.sampled_from(["normal", "lognormal"]), "mean": q,
                               "sd": quantity(kind, lo / 10, hi / 10)}, optional={"min": quantity(kind, lo / 2, lo)}),
        st.fixed_dictionaries({"distribution": st.just("values"), "values": st.lists(q, min_size=1, max_size=4)}),
    )


@st.composite
def loading_section(draw):
    kind = draw(st.sampled_from(["tensile", "tensile", "cantilever", "torsion"]))
    out = {"kind": kind}
    if draw(st.booleans()):
        out["pull_velocity"] = draw(quantity("velocity", 1e-6, 1e-2))
    if kind == "tensile":
        out["stop"] = draw(st.sampled_from(["first_break", "target_stress", "load_drop"]))
        if out["stop"] == "target_stress":
            out["target_stress"] = draw(quantity("pressure", 1e5, 2e9))
        if out["stop"] == "load_drop":
            out["load_drop"] = draw(st.floats(0.01, 0.99))
    elif kind == "cantilever":
        out["tip_force"] = draw(quantity("force", 1e-7, 1e-2))
    else:
        out["end_torque"] = draw(quantity("torque", 1e-11, 1e-5))
    return out


@st.composite
def documents(draw, diameter, ratio, strands_hi, max_steps_hi, distributions=True):
    """A valid-looking scenario: valid, or (one time in three) with one value spoiled or one key removed."""
    d = draw(log_uniform(*diameter))
    dist = distributions and draw(st.integers(0, 4)) == 0  # a distribution somewhere, one time in five
    doc = {
        "name": draw(st.from_regex(r"[a-z0-9][a-z0-9_+-]{0,8}(\.[a-z0-9]{1,3})?", fullmatch=True)),
        "fibre": {"length": draw(written("length", d * draw(st.floats(*ratio)))),
                  "diameter": draw(distribution("length", d / 2, d) if dist else written("length", d))},
        "bond": {"modulus": draw(quantity("pressure", 1e8, 1e12)),
                 "tensile_strength": draw(quantity("pressure", 1e6, 2e9)),
                 "shear_strength": draw(quantity("pressure", 1e6, 2e9))},
    }
    if dist and draw(st.booleans()):
        doc["bond"][draw(st.sampled_from(["modulus", "tensile_strength"]))] = draw(distribution("pressure", 1e7, 1e9))
    optional = {
        "seed": st.integers(0, 2**32 - 1),
        "description": st.text(max_size=10),
        "ball": st.fixed_dictionaries({}, optional={
            "modulus": quantity("pressure", 1e5, 1e9), "stiffness_ratio": st.floats(0.1, 10.0),
            "friction": st.floats(0.0, 2.0)}),
        "test": loading_section(),
        "solver": st.fixed_dictionaries({}, optional={
            "damping": st.floats(0.0, 0.99),
            "timestep_safety": st.floats(0.05, 1.0),
            "timestep": st.one_of(st.just("auto"), quantity("time", 1e-10, 1e-7)),
            "speedup": st.one_of(st.just("auto"), log_uniform(1.0, 1e7)),
            "quasi_static_ratio": st.floats(1.0, 50.0),
            "min_steps": st.integers(1, 20_000),
            "affine_start": st.booleans(),
            "record_points": st.integers(10, 2000),
            "max_steps": st.integers(1, max_steps_hi),
            "static_tolerance": log_uniform(1e-10, 0.1)}),
    }
    for key, strategy in optional.items():
        if draw(st.booleans()):
            doc[key] = draw(strategy)
    fibre = doc["fibre"]
    for key, strategy in (("density", quantity("density", 100.0, 5000.0)),
                          ("direction", st.lists(st.sampled_from([0, 1, -1, 0.5, 1e-3]), min_size=3, max_size=3)
                           .filter(any)),
                          ("crimp", st.fixed_dictionaries({"amplitude": quantity("length", d / 100, 3 * d),
                                                           "wavelength": quantity("length", 5 * d, 100 * d)}))):
        if draw(st.integers(0, 3)) == 0:
            fibre[key] = draw(strategy)
    if doc.get("test", {}).get("kind", "tensile") == "tensile" and draw(st.integers(0, 3)) == 0:
        fibre["strands"] = draw(st.integers(2, strands_hi))
        doc["interface"] = draw(st.fixed_dictionaries(
            {"modulus": quantity("pressure", 1e8, 1e11), "tensile_strength": quantity("pressure", 1e6, 1e9),
             "shear_strength": quantity("pressure", 1e6, 1e9)},
            optional={"stiffness_ratio": st.floats(0.1, 10.0), "radius_multiplier": st.floats(0.1, 1.0)}))
    if draw(st.integers(0, 2)) == 0:
        spoil(draw, doc)
    return doc


def leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from leaves(v, (*path, k))
    yield path, node


def spoil(draw, doc):
    """One value made bad (zero, negative, huge, tiny, no unit, a boolean ...) or one key removed."""
    path, value = draw(st.sampled_from([(p, v) for p, v in leaves(doc) if p]))
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    if draw(st.integers(0, 5)) == 0:
        del parent[path[-1]]
        return
    if isinstance(value, str) and " " in value:  # a quantity
        num, unit = value.split(" ", 1)
        bad = [f"0 {unit}", f"-{num} {unit}", f"1e300 {unit}", f"1e-300 {unit}", num, f"{num} percent",
               f"{num} kg*s", f"{num} {unit} {unit}", f"{num[:1]} {num[1:]} {unit}"]
    elif isinstance(value, bool):
        bad = [0, "maybe", 2]
    elif isinstance(value, int):
        bad = [0, -1, 2**40, True, value + 0.5]
    elif isinstance(value, float):
        bad = [0.0, -1.0, 1e300, 1e-300, True, "1.0e+99", float("inf")]
    elif isinstance(value, list):
        bad = [[0, 0, 0], [1, 0], [], ["x", 1, 2], [True, 0, 0]]
    elif isinstance(value, dict):
        bad = [{}, [], 3, {"unknown": 1}]
    else:
        bad = ["", "..", "a/b", ".hidden", "x.", None, 5]
    parent[path[-1]] = draw(st.sampled_from(bad))


def check_outcome(r):
    """Exit 0, or a refusal in exactly one line on stderr; never an unexpected exception."""
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert r.exit_code in (0, 2, 3, 4), (r.exit_code, r.output)
    assert "Traceback" not in r.output
    if r.exit_code == 0:
        return json.loads(r.stdout)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, r.stderr
    return None


SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                                      HealthCheck.filter_too_much])


@settings(max_examples=200, **SETTINGS)
@given(doc=documents(diameter=(2e-5, 1e-3), ratio=(1.5, 2000.0), strands_hi=19, max_steps_hi=2_000_000_000))
def test_show_over_the_whole_schema(doc, tmp_path_factory):
    path = tmp_path_factory.mktemp("show") / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    out = check_outcome(runner.invoke(app, ["show", str(path), "--json"], catch_exceptions=True))
    if out is not None:
        assert out["derived"]["n_balls"] >= 2


@settings(max_examples=60, **SETTINGS)
@given(doc=documents(diameter=(1e-4, 5e-4), ratio=(1.5, 6.0), strands_hi=3, max_steps_hi=50_000,
                     distributions=False))
def test_short_runs_over_the_whole_schema(doc, tmp_path_factory):
    """Short fibres (l <= 3 mm, D >= 0.1 mm, at most 50 000 steps): each run is well under a second."""
    solver = doc.setdefault("solver", {})
    if isinstance(solver, dict):
        solver.setdefault("max_steps", 50_000)
    tmp = tmp_path_factory.mktemp("run")
    path = tmp / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    r = runner.invoke(app, ["run", str(path), "--out", str(tmp / "o"), "--json", "--no-plot", "--quiet"],
                      catch_exceptions=True)
    out = check_outcome(r)
    if out is not None:
        assert out["result"]["status"] in ("done", "max_steps")
        assert (tmp / "o" / "result.json").is_file()
    elif r.exit_code == 2:
        assert not (tmp / "o").exists()


# --set and --vary reach every section (paths through optional sections and distributions)

BASE = SCENARIOS / "unretted.yaml"
POP = SCENARIOS / "population_unretted.yaml"
CAL = SCENARIOS / "calibrate_unretted.yaml"
BUNDLE = SCENARIOS / "bundle_retted.yaml"

SET_CASES = [  # (scenario, --set overrides, dotted path to read back, expected SI value)
    (BASE, ["name=other"], "name", "other"),
    (BASE, ["seed=4294967295"], "seed", 2**32 - 1),
    (BASE, ["fibre.density=1.2 g/cm^3"], "fibre.density", 1200.0),
    (BASE, ["fibre.crimp.amplitude=0.2 mm", "fibre.crimp.wavelength=5 mm"], "fibre.crimp.amplitude", 2e-4),
    (BASE, ["fibre.crimp={amplitude: 0.2 mm, wavelength: 5 mm}"], "fibre.crimp.wavelength", 5e-3),
    (POP, ["fibre.diameter.sd=0.05 mm"], "fibre.diameter.sd", 5e-5),
    (POP, ["fibre.diameter.min=0.1 mm"], "fibre.diameter.min", 1e-4),
    (BASE, ["bond.tensile_strength={distribution: normal, mean: 358 MPa, sd: 10 MPa}",
            "bond.tensile_strength.mean=300 MPa"], "bond.tensile_strength.mean", 3e8),
    (BASE, ["bond.modulus={distribution: values, values: [1 GPa, 2 GPa]}"], "bond.modulus.values", [1e9, 2e9]),
    (BASE, ["ball.friction=0.5"], "ball.friction", 0.5),
    (BASE, ["bond.weibull_modulus=3"], "bond.weibull_modulus", 3.0),
    (BUNDLE, ["interface.modulus=3 GPa"], "interface.modulus", 3e9),
    (BASE, ["fibre.strands=3", "interface.modulus=3 GPa", "interface.tensile_strength=40 MPa",
            "interface.shear_strength=40 MPa"], "interface.shear_strength", 4e7),
    (BASE, ["test.kind=cantilever", "test.tip_force=1e-4 N"], "test.tip_force", 1e-4),
    (BASE, ["test.kind=torsion", "test.end_torque=1e-7 N m"], "test.end_torque", 1e-7),
    (BASE, ["test.stop=target_stress", "test.target_stress=300 MPa"], "test.target_stress", 3e8),
    (BASE, ["solver.timestep=1e-8 s", "solver.speedup=100", "solver.record_points=50"], "solver.timestep", 1e-8),
    (BASE, ["solver.max_steps=5000", "solver.min_steps=10"], "solver.max_steps", 5000),
    (CAL, ["calibrate.measured.max_stress=300 MPa"], "calibrate.measured.max_stress", 3e8),
    (CAL, ["calibrate.tolerance_percent=1"], "calibrate.tolerance_percent", 1.0),
    (CAL, ["calibrate.grid=[9e9 Pa, 1e10 Pa]"], "calibrate.grid", ["9e9 Pa", "1e10 Pa"]),
    (CAL, ["calibrate.bracket=[5 GPa, 20 GPa]"], "calibrate.bracket", ("5 GPa", "20 GPa")),
    (BASE, ["calibrate.measured.max_stress=358 MPa", "calibrate.measured.elongation=0.88 mm"],
     "calibrate.measured.elongation", 8.8e-4),
]


def get(scn, dotted):
    node = scn
    for key in dotted.split("."):
        node = getattr(node, key)
    return node


@pytest.mark.parametrize("case", SET_CASES, ids=[c[2] for c in SET_CASES])
def test_set_reaches_every_section(case):
    path, sets, dotted, expected = case
    scn = load_scenario(path, sets)
    value = get(scn, dotted)
    assert value == (pytest.approx(expected, rel=1e-15) if isinstance(expected, float) else expected)
    r = runner.invoke(app, ["show", str(path), *sum((["--set", s] for s in sets), []), "--json"])
    if scn.distributions():
        assert r.exit_code == 2 and "population" in r.stderr
    else:
        assert r.exit_code == 0, r.output


VARY_CASES = [  # (scenario, --vary, dotted path, expected SI values)
    (BASE, "fibre.crimp.amplitude=0.1 mm,0.2 mm", "fibre.crimp.amplitude", [1e-4, 2e-4]),
    (POP, "fibre.diameter.sd=0.01 mm,0.02 mm", "fibre.diameter.sd", [1e-5, 2e-5]),
    (BUNDLE, "interface.tensile_strength=30 MPa,50 MPa", "interface.tensile_strength", [3e7, 5e7]),
    (CAL, "calibrate.measured.max_stress=300 MPa,350 MPa", "calibrate.measured.max_stress", [3e8, 3.5e8]),
    (BASE, "test.load_drop=0.1,0.2", "test.load_drop", [0.1, 0.2]),
]


@pytest.mark.parametrize("case", VARY_CASES, ids=[c[2] for c in VARY_CASES])
def test_vary_reaches_every_section(case):
    path, vary, dotted, expected = case
    base = load_scenario(path)
    pairs = [parse_vary(vary)]
    if dotted.startswith("fibre.crimp"):
        base = base.with_overrides({"fibre.crimp": {"amplitude": 1e-4, "wavelength": 5e-3}})
    points = expand(base, pairs)
    assert [get(p.scenario, dotted) for p in points] == expected
    assert [p.params[dotted] for p in points] == expected  # numeric: a fit is made against it
    assert len({p.scenario.name for p in points}) == len(points)


def test_vary_over_a_section_gives_file_name_safe_distinct_points():
    base = load_scenario(BASE)
    pairs = [parse_vary("fibre.crimp=[{amplitude: 0.1 mm, wavelength: 5 mm}, {amplitude: 0.2 mm, wavelength: 5 mm}]")]
    points = expand(base, pairs)
    names = [p.scenario.name for p in points]
    assert len(set(names)) == 2 and all("=" not in n and "," not in n for n in names)
    assert [p.scenario.fibre.crimp.amplitude for p in points] == [1e-4, 2e-4]


def test_every_section_is_reachable_by_set():
    """Every field of every section (through optional sections and distributions) is a settable path."""
    from taichi_fibre.scenario import _model_at, _section

    def paths(model, prefix=""):
        for key, field in model.model_fields.items():
            yield prefix + key
            inner = _section(field.annotation)
            if inner is not None:
                yield from paths(inner, f"{prefix}{key}.")

    all_paths = list(paths(Scenario))
    for dotted in ("fibre.crimp.amplitude", "interface.radius_multiplier", "calibrate.measured.max_stress",
                   "fibre.diameter.sd", "bond.tensile_strength.mean", "bond.modulus.values"):
        assert dotted in all_paths
    for dotted in all_paths:
        model, key = _model_at(dotted.split("."))
        assert model is not None and key in model.model_fields, dotted
