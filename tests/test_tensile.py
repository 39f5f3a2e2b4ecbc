"""Straight chains in tension against the closed form (n-1) D sigma_c / E_bar."""
import math

import numpy as np
import pytest

from conftest import close, scenario
from taichi_fibre.runner import run_batch
from taichi_fibre.scenario import load_scenario
from conftest import SCENARIOS


@pytest.mark.parametrize("name", ["unretted", "retted"])
def test_paper_fibres_fail_at_closed_form_elongation(name):
    scn = load_scenario(SCENARIOS / f"{name}.yaml")
    r = run_batch([scn])[0]
    n = math.floor(scn.fibre.length / scn.fibre.diameter + 1e-9) + 1
    expected = (n - 1) * scn.fibre.diameter * scn.bond.tensile_strength / scn.bond.modulus
    assert r.n_balls == n
    assert r.failure_mode == "tension"
    assert close(r.elongation_mm * 1e-3, expected, rtol=5e-3)
    # the force at failure is sigma_c times the bond area
    assert close(r.max_force_N, scn.bond.tensile_strength * math.pi * scn.fibre.diameter**2 / 4, rtol=5e-3)


def test_paper_fibres_reference_values():
    """The physics note's numbers: 0.871 mm unretted, 0.813 mm retted."""
    r_u, r_r = run_batch([load_scenario(SCENARIOS / "unretted.yaml"), load_scenario(SCENARIOS / "retted.yaml")])
    assert r_u.n_balls == 74 and r_r.n_balls == 84
    assert abs(r_u.elongation_mm - 0.871) < 0.001
    assert abs(r_r.elongation_mm - 0.813) < 0.001


@pytest.mark.parametrize("length_mm,diameter_mm", [(10, 0.2), (40, 0.3), (30, 0.4), (5, 0.5)])
def test_other_lengths_and_diameters(length_mm, diameter_mm):
    scn = scenario(fibre={"length": f"{length_mm} mm", "diameter": f"{diameter_mm} mm"})
    r = run_batch([scn])[0]
    expected = (r.n_balls - 1) * diameter_mm * 1e-3 * 358e6 / 1.02e10
    assert close(r.elongation_mm * 1e-3, expected, rtol=5e-3)


def test_bonds_in_series_stiffness():
    """Below failure, F = kn_bar A / (n - 1) * extension for n-1 bonds in series."""
    scn = scenario(fibre={"length": "5 mm"})
    r = run_batch([scn])[0]
    c = r.curve
    rise = c.extension_mm < 0.9 * r.elongation_mm
    slope = np.polyfit(c.extension_mm[rise] * 1e-3, c.force_N[rise], 1)[0]
    d = 0.34e-3
    k_bond = 1.02e10 / d * math.pi * (d / 2) ** 2
    assert close(slope, k_bond / (r.n_balls - 1), rtol=1e-6)


def test_halving_the_speedup_changes_elongation_by_less_than_0p2_percent():
    """At one speed (a scheduled pull has no quasi_static_ratio: tests/test_schedule.py)."""
    base = load_scenario(SCENARIOS / "unretted.yaml", ["solver.grip_schedule=false"])
    ratio = base.solver.quasi_static_ratio
    fast, slow = run_batch([base, base.with_overrides({"solver.quasi_static_ratio": 2 * ratio})])
    assert slow.speedup == pytest.approx(fast.speedup / 2, rel=1e-12)
    assert abs(slow.elongation_mm / fast.elongation_mm - 1) < 2e-3
    # the quasi-static indicator: both ends carry the same force
    assert fast.quasi_static_imbalance < 1e-3


def test_without_affine_start_converges_with_slower_pull():
    """The start-up wave is the only rate effect: a slower pull removes it."""
    base = load_scenario(SCENARIOS / "unretted.yaml", ["solver.affine_start=false", "fibre.length=8 mm"])
    r_fast, r_slow = run_batch([base, base.with_overrides({"solver.quasi_static_ratio": 100})])
    expected = r_slow.extra["theory_elongation_mm"]
    assert abs(r_slow.elongation_mm / expected - 1) < abs(r_fast.elongation_mm / expected - 1)
    assert abs(r_slow.elongation_mm / expected - 1) < 5e-3


def test_real_speed_short_fibre():
    """No speed-up at all (2 mm/min): a 1.7 mm fibre, 5 balls, agrees with the speeded-up run."""
    base = scenario(fibre={"length": "1.36 mm"}, bond={"tensile_strength": "10 MPa", "shear_strength": "10 MPa"})
    real = base.with_overrides({"solver.speedup": 1.0, "solver.record_points": 50})
    r_auto, r_real = run_batch([base, real])
    assert r_real.speedup == 1.0
    assert r_real.steps > 100 * r_auto.steps
    assert close(r_real.elongation_mm, r_auto.elongation_mm, rtol=2e-3)


@pytest.mark.parametrize("direction", [[0, 1, 0], [0, 0, 1], [1, 2, -3], [-1, 0, 0]])
def test_direction_invariance(direction):
    ref = run_batch([scenario(fibre={"length": "8 mm"})])[0]
    r = run_batch([scenario(fibre={"length": "8 mm", "direction": direction})])[0]
    assert close(r.elongation_mm, ref.elongation_mm, rtol=1e-9)
    assert close(r.max_force_N, ref.max_force_N, rtol=1e-9)


def test_batch_gives_bitwise_single_results():
    scns = [scenario(fibre={"length": f"{l} mm"}) for l in (5, 8, 12)]
    batch = run_batch(scns)
    for scn, rb in zip(scns, batch):
        rs = run_batch([scn])[0]
        assert rs.elongation_mm == rb.elongation_mm
        assert rs.max_force_N == rb.max_force_N
        assert rs.steps == rb.steps
        assert np.array_equal(rs.curve.force_N, rb.curve.force_N)


def test_same_scenario_same_numbers():
    scn = scenario(fibre={"length": "8 mm"})
    a, b = run_batch([scn])[0], run_batch([scn])[0]
    assert a.as_dict() | {"wall_time_s": 0} == b.as_dict() | {"wall_time_s": 0}


def test_target_stress_stops_at_the_measured_stress():
    scn = scenario(test={"stop": "target_stress", "target_stress": "200 MPa"})
    r = run_batch([scn])[0]
    expected = (r.n_balls - 1) * 0.34e-3 * 200e6 / 1.02e10
    assert r.failure_mode == "none"
    assert close(r.elongation_mm * 1e-3, expected, rtol=1e-3)


def test_load_drop_stops_after_the_break():
    scn = scenario(fibre={"length": "8 mm"}, test={"stop": "load_drop", "load_drop": 0.1})
    r = run_batch([scn])[0]
    assert r.status == "done"
    assert r.failure_mode == "tension"
    assert r.curve.force_N[-1] < 0.9 * r.max_force_N
    assert r.extension_at_break_mm >= r.elongation_mm


def test_work_of_rupture_is_the_triangle_under_a_linear_curve():
    r = run_batch([scenario(fibre={"length": "8 mm"})])[0]
    assert close(r.work_of_rupture_mJ, 0.5 * r.max_force_N * r.elongation_mm, rtol=2e-3)


def test_launch_size_does_not_change_the_numbers():
    from taichi_fibre.runner import run_batch as rb

    scn = scenario(fibre={"length": "8 mm"})
    a = rb([scn], chunk_steps=7)[0]
    b = rb([scn], chunk_steps=20_000)[0]
    assert a.elongation_mm == b.elongation_mm and np.array_equal(a.curve.force_N, b.curve.force_N)


def test_aot_and_jit_backends_give_the_same_numbers(jit_runtime):
    """The saved module (C API) and Taichi's Python front end run the same kernel source, bit for bit."""
    from taichi_fibre.engine import runtime

    scns = [scenario(fibre={"length": "8 mm"}), scenario(fibre={"length": "5.1 mm"}, test={"kind": "cantilever", "tip_force": "1e-4 N"})]
    jit = run_batch(scns)
    assert runtime.init(arch="cpu", precision="f64").backend == "aot"
    aot = run_batch(scns)
    for a, b in zip(aot, jit):
        assert a.as_dict() | {"wall_time_s": 0} == b.as_dict() | {"wall_time_s": 0}
        assert np.array_equal(a.curve.force_N, b.curve.force_N)
