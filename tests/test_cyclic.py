"""The cyclic test kind: load to rising extensions, unload to zero force, reload, until the first break."""
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import scenario

LEVELS = ["0.04 mm", "0.08 mm", "0.12 mm"]  # the 5 mm fibre breaks near 0.175 mm


def cyclic(levels=LEVELS, **sections):
    return scenario(fibre={"length": "5 mm"}, test={"kind": "cyclic", "pull_velocity": "2 mm/min",
                                                    "cycle_extensions": levels}, **sections)


@pytest.fixture(scope="module")
def runs():
    import taichi_fibre as tf

    scn = cyclic()
    return scn, tf.run(scn), tf.run(scenario(fibre={"length": "5 mm"}))


def test_unloading_slope_equals_loading_slope_and_the_chain_stiffness(runs):
    """Linear bonds: each branch is the line F = k x, k = E_bar A / ((n-1) D) for the chain in series."""
    scn, r, _ = runs
    d = scn.fibre.diameter
    k = scn.bond.modulus * math.pi * d**2 / 4 / (r.gauge_length_mm * 1e-3)  # N/m
    assert r.status == "done" and r.extra["cycles_completed"] == 3
    for c in r.extra["cycles"]:
        assert c["unloading_slope_N_per_mm"] == pytest.approx(c["loading_slope_N_per_mm"], rel=1e-6)
        assert c["loading_slope_N_per_mm"] == pytest.approx(k * 1e-3, rel=1e-6)
        assert abs(c["residual_extension_mm"]) < 1e-6 * c["turn_extension_mm"]  # nothing left at zero force


def test_each_cycle_turns_at_its_level_and_is_recorded(runs):
    scn, r, _ = runs
    step_travel = r.simulated_pull_velocity_m_per_s * r.timestep_s * 1e3  # mm per step
    for level, c in zip(scn.test.cycle_extensions, r.extra["cycles"]):
        assert level * 1e3 <= c["turn_extension_mm"] <= level * 1e3 + step_travel
        assert c["turn_force_N"] == pytest.approx(c["loading_slope_N_per_mm"] * c["turn_extension_mm"], rel=1e-3)
    ext = r.curve.extension_mm
    turns = np.flatnonzero((ext[1:-1] > ext[:-2]) & (ext[1:-1] > ext[2:])) + 1
    assert len(turns) == 3  # the turning points are records of the curve
    assert np.all(r.curve.force_N[(np.diff(np.sign(np.diff(ext))) > 0).nonzero()[0] + 1] <= 0.0)  # reloads at F <= 0


def test_it_stops_at_the_first_break_as_the_tensile_test_does(runs):
    _, r, tensile = runs
    assert r.broken_bonds >= 1 and r.failure_mode == "tension"
    assert r.max_force_N == pytest.approx(tensile.max_force_N, rel=1e-3)
    assert r.elongation_mm == pytest.approx(tensile.elongation_mm, rel=5e-3)
    assert r.quasi_static_imbalance < 1e-3


def test_a_level_beyond_the_break_is_never_reached():
    import taichi_fibre as tf

    r = tf.run(cyclic(levels=["0.05 mm", "5 mm"]))
    assert r.status == "done" and r.extra["cycles_completed"] == 1 and r.broken_bonds >= 1
    assert r.elongation_mm < 0.2


@pytest.mark.parametrize("test,message", [
    ({"kind": "cyclic"}, "needs test.cycle_extensions"),
    ({"kind": "cyclic", "cycle_extensions": ["0.2 mm", "0.1 mm"]}, "strictly rising"),
    ({"kind": "cyclic", "cycle_extensions": ["-0.1 mm"]}, "positive"),
    ({"kind": "cyclic", "cycle_extensions": ["0.1 mm"], "tip_force": "1e-4 N"}, "tip_force belongs to cantilever"),
    ({"kind": "tensile", "cycle_extensions": ["0.1 mm"]}, "cycle_extensions belongs to cyclic"),
])
def test_bad_cyclic_input_is_one_line(tmp_path, test, message):
    import yaml

    from taichi_fibre_cli.app import app

    raw = {"name": "c", "fibre": {"length": "5 mm", "diameter": "0.34 mm", "density": "1480 kg/m^3"},
           "bond": {"modulus": "1.02e10 Pa", "tensile_strength": "358 MPa", "shear_strength": "358 MPa"},
           "test": test}
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(raw))
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0] and "test" in lines[0], r.stderr
    assert not (tmp_path / "o").exists()


def test_the_shipped_cyclic_scenario_runs_from_the_cli(tmp_path):
    import json

    from conftest import SCENARIOS
    from taichi_fibre_cli.app import app

    r = CliRunner().invoke(app, ["run", str(SCENARIOS / "cyclic_unretted.yaml"), "--out", str(tmp_path / "o"),
                                 "--json", "--quiet"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)["result"]
    assert out["kind"] == "cyclic" and out["cycles_completed"] == 3
    assert (tmp_path / "o" / "curve.png").exists()


def test_many_short_cycles_all_complete_with_their_slopes():
    """30 levels a micrometre apart with few curve points: every cycle turns at its own level (the
    controller does not depend on the curve records) and has enough records for its slopes."""
    import taichi_fibre as tf

    levels = [f"{0.03 + 0.001 * i:.3f} mm" for i in range(30)]
    r = tf.run(scenario(fibre={"length": "3 mm"}, test={"kind": "cyclic", "cycle_extensions": levels},
                        solver={"record_points": 10}))
    assert r.status == "done" and r.extra["cycles_completed"] == 30 and r.extra["levels_not_reached"] == 0
    assert all(c["unloading_slope_N_per_mm"] is not None for c in r.extra["cycles"])
    assert r.extra["curve_type"] is not None  # as a tensile test's, for populations and sweeps
