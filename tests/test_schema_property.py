"""`--set` and `--vary` reach every section (optional sections and distributions too)."""
import pytest
from typer.testing import CliRunner

from cli.app import app
from conftest import SCENARIOS
from taichi_fibre.scenario import Scenario, load_scenario
from taichi_fibre.sweep import expand, parse_vary

runner = CliRunner()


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
    (BASE, ["solver.max_steps=1000", "solver.min_steps=10"], "solver.max_steps", 1000),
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
