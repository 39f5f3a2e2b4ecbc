"""Calibration (paper Table 3 procedure), sweeps and the paper reproduced."""
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS, close
from taichi_fibre import calibration as C
from taichi_fibre.errors import FibreError, ScenarioError
from taichi_fibre.scenario import load_scenario
from taichi_fibre.sweep import expand, linear_fit, parse_vary, run_sweep

runner = CliRunner()
TABLE3_GRID = [9.0e9, 9.5e9, 1.02e10, 1.05e10, 1.10e10]


def test_relative_error_is_paper_eq4():
    assert C.relative_error(0.88, 0.87) == pytest.approx(1.1364, abs=1e-4)


@pytest.mark.parametrize("fibre,selected", [("unretted", 1.02e10), ("retted", 1.05e10)])
def test_grid_selects_the_papers_modulus(fibre, selected):
    base = load_scenario(SCENARIOS / f"calibrate_{fibre}.yaml")
    m = base.calibrate.measured
    cal = C.grid(base, "bond.modulus", TABLE3_GRID, m.elongation, m.max_stress)
    assert cal.calibrated["bond.modulus"] == selected
    # elongation at the target stress follows the closed form (n-1) D sigma_m / E_bar
    n = cal.rows[0].result.n_balls
    for row in cal.rows:
        expected = (n - 1) * base.fibre.diameter * m.max_stress / row.values["bond.modulus"]
        assert close(row.simulated_elongation_m, expected, rtol=1e-3)


def test_solve_reaches_the_tolerance_with_batched_rounds():
    base = load_scenario(SCENARIOS / "calibrate_unretted.yaml")
    m = base.calibrate.measured
    cal = C.solve(base, "bond.modulus", m.elongation, m.max_stress, tolerance_percent=0.1, per_round=4)
    assert cal.best.relative_error_percent <= 0.1
    assert all(len(r) == 4 for r in cal.rounds[1:])
    n = cal.best.result.n_balls
    exact = (n - 1) * base.fibre.diameter * m.max_stress / m.elongation
    assert close(cal.calibrated["bond.modulus"], exact, rtol=2e-3)


def test_two_targets_with_breakage():
    base = load_scenario(SCENARIOS / "calibrate_unretted.yaml")
    cal = C.solve_two(base, 0.88e-3, 358e6, tolerance_percent=0.2)
    assert cal.best.relative_error_percent <= 0.2
    assert cal.best.stress_error_percent <= 0.2
    assert close(cal.calibrated["bond.tensile_strength"], 358e6, rtol=3e-3)
    assert cal.best.result.failure_mode == "tension"


def test_unbracketable_target_is_a_clear_error():
    """A bracket whose ends are expected (each end's closed form) to miss the target is refused before
    any candidate runs; one that is expected to hold it but does not, after its ends ran."""
    base = load_scenario(SCENARIOS / "calibrate_unretted.yaml")
    with pytest.raises(ScenarioError, match="measured_elongation: 0.88 mm cannot be reached: bond.modulus from "
                                            "2e[+]10 to 3e[+]10 is expected to give 0.2962 to 0.4443 mm"):
        C.solve(base, "bond.modulus", 0.88e-3, 358e6, bracket=(2e10, 3e10))
    with pytest.raises(FibreError, match="cannot bracket"):  # within the estimate's 1 %, outside the runs'
        C.solve(base, "bond.modulus", 0.2962e-3 / 1.005, 358e6, bracket=(2e10, 3e10))


def test_grid_rejects_non_positive_values():
    base = load_scenario(SCENARIOS / "calibrate_unretted.yaml")
    with pytest.raises(ScenarioError, match="positive"):
        C.grid(base, "bond.modulus", [1e10, -1e9], 0.88e-3, 358e6)


def test_sweep_expansion_product_and_zip():
    base = load_scenario(SCENARIOS / "unretted.yaml")
    a = parse_vary("fibre.length=10mm,20mm")
    b = parse_vary("bond.modulus=1e10 Pa,1.1e10 Pa")
    assert len(expand(base, [a, b])) == 4
    pts = expand(base, [a, b], zip_=True)
    assert [(p.params["fibre.length"], p.params["bond.modulus"]) for p in pts] == [(0.01, 1e10), (0.02, 1.1e10)]
    with pytest.raises(ScenarioError, match="fibre.length"):
        expand(base, [parse_vary("fibre.length=10 MPa")])
    with pytest.raises(ScenarioError, match="no such parameter"):
        expand(base, [parse_vary("fibre.lenth=10mm")])


def test_length_sweep_is_linear_with_constant_strain():
    base = load_scenario(SCENARIOS / "sweep_length.yaml")
    sw = run_sweep(base, [("fibre.length", ["20 mm", "30 mm", "40 mm"])])
    assert sw.fits["elongation_mm"].r2 > 0.999
    strains = [r.strain_percent for r in sw.results]
    assert np.ptp(strains) < 0.05
    # slope is the bond strain sigma_c / E_bar (mm per mm)
    assert close(sw.fits["elongation_mm"].slope, 358e6 / 1.02e10, rtol=0.01)


def test_linear_fit_exact_line():
    fit = linear_fit(np.array([1.0, 2.0, 3.0]), np.array([3.0, 5.0, 7.0]))
    assert (fit.slope, fit.intercept, fit.r2) == pytest.approx((2.0, 1.0, 1.0))


def test_reproduce_meets_the_papers_tables():
    from taichi_fibre.reproduction import reproduce

    rep = reproduce()
    assert all(rep.checks.values()), rep.checks
    t3 = rep.tables[0]
    for row in t3.rows:
        if row["quantity"].startswith("simulated"):
            assert abs(row["difference"]) <= 0.015


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_cli_calibrate_grid_json(tmp_path):
    r = invoke("calibrate", SCENARIOS / "calibrate_retted.yaml", "--out", tmp_path / "c", "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["calibrated"] == {"bond.modulus": 1.05e10}
    assert len(doc["rows"]) == 5
    for name in ("calibration.json", "calibration.csv", "calibration.png"):
        assert (tmp_path / "c" / name).is_file()


def test_cli_calibrate_solve_json(tmp_path):
    r = invoke("calibrate", SCENARIOS / "calibrate_unretted.yaml", "--solve", "--out", tmp_path / "c", "--json")
    doc = json.loads(r.stdout)
    assert doc["relative_error_percent"] <= 0.1
    assert doc["rounds"]


def test_cli_calibrate_explicit_grid_and_measurements(tmp_path):
    r = invoke("calibrate", SCENARIOS / "unretted.yaml", "--grid", "9.0e9 Pa,1.02e10 Pa,1.1e10 Pa",
               "--measured-stress", "358 MPa", "--measured-elongation", "0.88 mm", "--out", tmp_path / "c", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["calibrated"]["bond.modulus"] == 1.02e10


@pytest.mark.parametrize("args,expected", [
    (["--grid", "1e10 Pa,-2e9 Pa"], "positive"),
    (["--grid", "1e10 Pa,2 mm"], "calibrate.grid"),
    (["--parameter", "bond.modulos"], "calibrate.parameter"),
])
def test_cli_calibrate_bad_input(args, expected, tmp_path):
    r = invoke("calibrate", SCENARIOS / "calibrate_unretted.yaml", *args, "--out", tmp_path / "c")
    assert r.exit_code == 2, r.output
    assert expected in r.stderr
    assert not (tmp_path / "c").exists()


def test_cli_calibrate_without_measurements(tmp_path):
    r = invoke("calibrate", SCENARIOS / "unretted.yaml", "--out", tmp_path / "c")
    assert r.exit_code == 2
    assert "calibrate.measured" in r.stderr


def test_cli_sweep_json_has_points_and_fit(tmp_path):
    r = invoke("sweep", SCENARIOS / "unretted.yaml", "--vary", "fibre.length=10mm,15mm,20mm",
               "--out", tmp_path / "s", "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert len(doc["points"]) == 3
    assert doc["points"][0]["parameters"]["fibre.length"]["unit"] == "mm"
    assert "elongation_mm" in doc["points"][0]
    assert doc["fit"]["elongation_mm"]["r2"] > 0.999
    assert (tmp_path / "s" / "sweep.csv").is_file()


@pytest.mark.parametrize("vary,expected", [
    ("fibre.length=20 MPa,30 MPa", "fibre.length"),
    ("fibre.nothing=1,2", "no such parameter"),
    ("fibre.length=", "no values"),
])
def test_cli_sweep_bad_input(vary, expected, tmp_path):
    r = invoke("sweep", SCENARIOS / "unretted.yaml", "--vary", vary, "--out", tmp_path / "s")
    assert r.exit_code == 2, r.output
    assert expected in r.stderr
    assert not (tmp_path / "s").exists()


def test_cli_sweep_needs_something_to_vary(tmp_path):
    r = invoke("sweep", SCENARIOS / "unretted.yaml", "--out", tmp_path / "s")
    assert r.exit_code == 2
    assert "nothing to vary" in r.stderr


def test_cli_reproduce_report(tmp_path):
    r = invoke("reproduce", "--out", tmp_path / "rep", "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert all(doc["checks"].values())
    assert {"paper", "ours", "difference"} <= set(doc["tables"][0]["rows"][0])
    assert "| paper | ours | difference |" in (tmp_path / "rep" / "report.md").read_text()
