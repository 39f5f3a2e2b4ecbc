"""Cantilever and torsion of a bonded chain: the exact discrete theory, quasi-static loads, failure, breaks."""
import math

import numpy as np
import pytest

from conftest import close, scenario
from taichi_fibre.kinds.beams import (AFTER_BREAK_PERIODS, SETTLE_PERIODS, bending_period_bound,
                                      cantilever_compliance, cantilever_shape, twist_period_bound)
from taichi_fibre.runner import prepare_all, run_batch

AXES = ([1, 0, 0], [1, 2, 3], [0, 0, 1])
E_BAR, D = 1.02e10, 0.34e-3           # the unretted fibre's bond modulus and diameter (conftest)
R = D / 2                             # bond radius (lambda = 1)
AREA, INERTIA, POLAR = math.pi * R**2, math.pi * R**4 / 4, math.pi * R**4 / 2
WEAK = {"tensile_strength": "30 MPa", "shear_strength": "30 MPa"}  # small deflections at failure (2 % of l)


def cantilever(n_balls, length_mm=5.1, force="1e-4 N", **solver):
    d = length_mm / (n_balls - 1)
    return scenario(fibre={"length": f"{length_mm} mm", "diameter": f"{d} mm"},
                    test={"kind": "cantilever", "tip_force": force}, solver=solver)


# ---- the exact small-deflection theory of the discrete chain -----------------------------------
def chain_matrices(m, spacing, kni, ksa, mass, inertia):
    """Stiffness and mass of a clamped chain of m bonds in one bending plane, dofs (u_1, theta_1, ...,
    u_m, theta_m), assembled from each bond's energy: shear slip s = u_b - u_a - (theta_a + theta_b) L/2
    against ks_bar A, relative rotation theta_b - theta_a against kn_bar I."""
    k = np.zeros((2 * m + 2, 2 * m + 2))
    for b in range(m):
        a = 2 * b
        shear = np.zeros(2 * m + 2)
        shear[[a, a + 1, a + 2, a + 3]] = [-1.0, -spacing / 2, 1.0, -spacing / 2]
        bend = np.zeros(2 * m + 2)
        bend[[a + 1, a + 3]] = [-1.0, 1.0]
        k += ksa * np.outer(shear, shear) + kni * np.outer(bend, bend)
    mass_matrix = np.diag(np.tile([mass, inertia], m + 1))
    return k[2:, 2:], mass_matrix[2:, 2:]  # ball 0 clamped


@pytest.mark.parametrize("m", [1, 2, 5, 10, 40])
def test_discrete_cantilever_formula_against_the_assembled_chain(m):
    kni, ksa, spacing = 3.0e-3, 7.0e5, 2.0e-4
    k, _ = chain_matrices(m, spacing, kni, ksa, 1.0, 1.0)
    f = np.zeros(2 * m)
    f[-2] = 1.0
    x = np.linalg.solve(k, f)
    assert close(cantilever_compliance(m, spacing, kni, ksa), x[-2], rtol=1e-9)
    u, theta = cantilever_shape(m, spacing, kni, ksa)
    np.testing.assert_allclose(u[1:], x[0::2], rtol=1e-9)
    np.testing.assert_allclose(theta[1:], x[1::2], rtol=1e-9)
    # the continuum's Timoshenko l^3/(3EI) + l/(GA) is too high by l L^2/(12 E I), 1/(4 m^2) of the bending
    l, ei, ga = m * spacing, kni * spacing, ksa * spacing
    assert close(l**3 / (3 * ei) + l / ga - cantilever_compliance(m, spacing, kni, ksa), l * spacing**2 / (12 * ei),
                 rtol=1e-9)


@pytest.mark.parametrize("m", [2, 10, 60])
def test_the_ramp_period_bounds_are_above_the_chains_slowest_periods(m):
    """Dunkerley's bound is above the first eigenperiod of the assembled chain, and close to it."""
    from scipy.linalg import eigh

    spacing = D
    kni, ksa = E_BAR / D * INERTIA, E_BAR / D * AREA
    mass = 1480 * 4 / 3 * math.pi * R**3
    inertia = 0.4 * mass * R**2
    k, mm = chain_matrices(m, spacing, kni, ksa, mass, inertia)
    first = 2 * math.pi / math.sqrt(eigh(k, mm, eigvals_only=True)[0])
    bound = bending_period_bound(m, spacing, kni, ksa, mass, inertia)
    assert first <= bound <= 1.03 * first  # 1.5-2 % above
    # torsion: a chain of twist springs ks_bar J and ball inertias (tridiagonal)
    ksj = E_BAR / D * POLAR
    kt = ksj * (2 * np.eye(m) - np.eye(m, k=1) - np.eye(m, k=-1))
    kt[-1, -1] = ksj
    first_t = 2 * math.pi / math.sqrt(np.linalg.eigvalsh(kt / inertia)[0])
    assert first_t <= twist_period_bound(m, ksj, inertia) <= 1.12 * first_t  # up to 11 % above


@pytest.mark.parametrize("n_balls", [3, 11])
def test_cantilever_tip_deflection_matches_the_discrete_chain(n_balls):
    """The reported theory is the chain's exact small-deflection deflection (by hand here), and the
    simulation meets it within 0.1 % (the continuum formula is 6.3 % high at n = 3, 0.25 % at n = 11)."""
    r = run_batch([cantilever(n_balls)])[0]
    assert r.status == "done" and r.broken_bonds == 0
    m, d = n_balls - 1, 5.1e-3 / (n_balls - 1)
    rb = d / 2
    inertia, area = math.pi * rb**4 / 4, math.pi * rb**2
    kn = ks = E_BAR / d
    by_hand = 1e-4 * (m * (4 * m**2 - 1) * d**2 / (12 * kn * inertia) + m / (ks * area))
    assert close(r.extra["theory_tip_deflection_mm"], 1e3 * by_hand, rtol=1e-12)
    assert close(r.extra["tip_deflection_mm"], r.extra["theory_tip_deflection_mm"], rtol=1e-3)


def test_cantilever_along_another_direction():
    # a tight static criterion, so both runs stop as close to equilibrium as the comparison needs
    ref = run_batch([cantilever(11, static_tolerance=1e-11)])[0]
    tilted = cantilever(11, static_tolerance=1e-11)
    tilted = tilted.with_overrides({"fibre.direction": [1.0, -2.0, 0.5]})
    r = run_batch([tilted])[0]
    assert close(r.extra["tip_deflection_mm"], ref.extra["tip_deflection_mm"], rtol=1e-6)


@pytest.mark.parametrize("ratio", [1.0, 2.5])
def test_torsion_against_TL_over_GJ(ratio):
    scn = scenario(fibre={"length": "5 mm"}, bond={"stiffness_ratio": ratio},
                   test={"kind": "torsion", "end_torque": "1e-7 N m"})
    r = run_batch([scn])[0]
    assert r.status == "done"
    assert close(r.extra["twist_rad"], r.extra["theory_twist_rad"], rtol=1e-4)


def test_beam_theory_is_not_reported_where_it_does_not_apply():
    """Not for a crimped beam, nor past a tip deflection of 5 % of the length (there the linear
    theory is 0.25 % high and rising as the square of the deflection)."""
    base = {"fibre": {"length": "3.4 mm"}, "bond": {"tensile_strength": "3 GPa", "shear_strength": "3 GPa"}}
    compliance = cantilever_compliance(10, D, E_BAR / D * INERTIA, E_BAR / D * AREA)
    crimp = {"length": "3.4 mm", "crimp": {"amplitude": "0.1 mm", "wavelength": "2 mm"}}
    scns = [scenario(**base, test={"kind": "cantilever", "tip_force": f"{f * 3.4e-3 / compliance} N"})
            for f in (0.04, 0.06)]
    scns += [scenario(fibre=crimp, test={"kind": "cantilever", "tip_force": "1e-4 N"}),
             scenario(fibre=crimp, test={"kind": "torsion", "end_torque": "1e-7 N m"})]
    small, large, crimped, twisted = run_batch(scns)
    assert all(r.status == "done" for r in (small, large, crimped, twisted))
    assert close(small.extra["tip_deflection_mm"], small.extra["theory_tip_deflection_mm"], rtol=3e-3)
    assert large.extra["tip_deflection_mm"] > 0.055 * 3.4 and large.extra["theory_tip_deflection_mm"] is None
    assert crimped.extra["tip_deflection_mm"] > 0 and crimped.extra["theory_tip_deflection_mm"] is None
    assert twisted.extra["twist_rad"] > 0 and twisted.extra["theory_twist_rad"] is None


# ---- quasi-static loads and the failure load -------------------------------------------------
def failure_tip_force(n_balls, sigma_c):
    """The clamp's bond (0) carries the largest moment, F (n - 3/2) D: its contact point is the farthest
    from the load; it breaks in bending when F (n - 3/2) D R / I reaches sigma_c."""
    return sigma_c * INERTIA / (R * (n_balls - 1.5) * D)


def test_failure_loads_on_any_axis():
    """Ramped until the first break: tip force within 1 % of sigma_c I / (R_b (n - 3/2) D) (bond 0 in
    tension), end torque within 1 % of tau_c J / R_b (shear), the same on every axis."""
    scns = []
    for axis in AXES:
        scns.append(scenario(fibre={"length": "3.4 mm", "direction": axis}, bond=WEAK,
                             test={"kind": "cantilever", "load": "ramp_to_failure"}))
        scns.append(scenario(fibre={"length": "3.4 mm", "direction": axis},
                             test={"kind": "torsion", "load": "ramp_to_failure"}))
    results = run_batch(scns)
    force, torque = failure_tip_force(11, 30e6), 358e6 * POLAR / R
    for r in results[0::2]:
        assert r.status == "done" and r.failed_bond == 0 and r.failure_mode == "tension"
        assert close(r.extra["failure_tip_force_N"], force, rtol=1e-2)
        assert close(r.extra["theory_failure_tip_force_N"], force, rtol=1e-12)
        assert r.extra["tip_deflection_mm"] is None  # a ramp to failure has no static measure
    for r in results[1::2]:
        assert r.status == "done" and r.failure_mode == "shear"
        assert close(r.extra["failure_end_torque_N_m"], torque, rtol=1e-2)
        assert close(r.extra["theory_failure_end_torque_N_m"], torque, rtol=1e-12)
    # quasi-static and undamped on the static path: no dependence on the fibre's orientation left
    for rs, key in ((results[0::2], "failure_tip_force_N"), (results[1::2], "failure_end_torque_N_m")):
        values = [r.extra[key] for r in rs]
        assert max(values) - min(values) <= 1e-6 * max(values)


def test_a_static_load_just_below_failure_breaks_nothing_on_any_axis():
    """97 % of the failure load, applied as a static load (ramped), breaks no bond on any axis; 101 % does."""
    force, torque = failure_tip_force(11, 30e6), 358e6 * POLAR / R
    scns = []
    for axis in AXES:
        for share in (0.97, 1.01):
            scns.append(scenario(fibre={"length": "3.4 mm", "direction": axis}, bond=WEAK,
                                 test={"kind": "cantilever", "tip_force": f"{share * force} N"}))
            scns.append(scenario(fibre={"length": "3.4 mm", "direction": axis},
                                 test={"kind": "torsion", "end_torque": f"{share * torque} N m"}))
    results = run_batch(scns)
    for i, r in enumerate(results):
        below = (i // 2) % 2 == 0
        assert (r.broken_bonds == 0) == below, (i, r.kind, r.broken_bonds)
        assert r.status == ("done" if below else "broken")


def test_a_broken_beam_stops_at_the_break_without_a_static_measure():
    """A static load above failure: the run ends at the first break (stop: first_break, the default),
    status broken, no tip deflection or twist reported, on any axis."""
    scns = []
    for axis in AXES:
        scns.append(scenario(fibre={"length": "3.4 mm", "direction": axis}, bond=WEAK,
                             test={"kind": "cantilever", "tip_force": f"{2 * failure_tip_force(11, 30e6)} N"}))
        scns.append(scenario(fibre={"length": "3.4 mm", "direction": axis},
                             test={"kind": "torsion", "end_torque": f"{2 * 358e6 * POLAR / R} N m"}))
    for r in run_batch(scns):
        assert r.status == "broken" and r.broken_bonds >= 1
        assert r.steps == r.extra["break_step"]
        measure = "tip_deflection_mm" if r.kind == "cantilever" else "twist_rad"
        assert r.extra[measure] is None and r.extra["theory_" + measure] is None


def test_stop_at_rest_runs_a_bounded_aftermath_past_a_break():
    """stop: at_rest does not stop at the break: the beam runs on AFTER_BREAK_PERIODS of its (bounded)
    slowest period, then ends, still broken and without a static measure, on any axis."""
    scns = []
    for axis in AXES:
        scns.append(scenario(fibre={"length": "3.4 mm", "direction": axis}, bond=WEAK,
                             test={"kind": "cantilever", "stop": "at_rest",
                                   "tip_force": f"{2 * failure_tip_force(11, 30e6)} N"}))
        scns.append(scenario(fibre={"length": "3.4 mm", "direction": axis},
                             test={"kind": "torsion", "stop": "at_rest", "end_torque": f"{2 * 358e6 * POLAR / R} N m"}))
    plans = [p.plan for p in prepare_all(scns)]
    for r, plan in zip(run_batch(scns), plans):
        assert r.status == "broken"
        per_period = plan.expected_steps / (20 + SETTLE_PERIODS)  # a static load: ramp (20 periods) and settling
        assert r.steps - r.extra["break_step"] == pytest.approx(AFTER_BREAK_PERIODS * per_period, rel=0.01)
        measure = "tip_deflection_mm" if r.kind == "cantilever" else "twist_rad"
        assert r.extra[measure] is None


def test_a_fragment_flying_off_ends_the_run_in_every_direction():
    """The engine: a fragment a broken bond let go that flies a hundred fibre lengths, in whatever
    direction, ends its test (done; the kind reads the break); an intact fibre flying off diverges."""
    from taichi_fibre.engine.state import Batch, Control
    from taichi_fibre.specimen import build_chain, critical_timestep, perpendicular

    weak = scenario(fibre={"length": "0.7 mm", "direction": [1, 2, 3]}, bond={"tensile_strength": "1 kPa",
                                                                               "shear_strength": "1 kPa"})
    spec = build_chain(weak)
    t1 = perpendicular(spec.axis)
    directions = [spec.axis, t1, -t1, np.cross(spec.axis, t1), (spec.axis + t1) / math.sqrt(2)]
    specs, controls = [], []
    for clamped, v in [(True, d) for d in directions] + [(False, spec.axis), (False, t1)]:
        s = build_chain(weak)
        if clamped:
            s.clamp(0)
            s.vel0[-1] = 100.0 * v  # the last ball breaks its bond at once and flies on
        else:
            s.vel0[:] = 100.0 * v  # the whole intact fibre
        dt = 0.8 * critical_timestep(s)
        specs.append(s)
        controls.append(Control(dt=dt, damping=0.0, max_steps=10**7, record_every=10**6, tdir=t1))
    batch = Batch(specs, controls, record_capacity=8)
    batch.run(chunk_steps=10**6)
    span = 2 * D
    for f in range(len(specs)):
        reading = batch.reading(f)
        assert reading.status == ("done" if f < len(directions) else "diverged"), f
        assert (reading.broken_bonds > 0) == (f < len(directions))
        flown = reading.steps * controls[f].dt * 100.0  # at 100 m/s (a break slows the fragment a little)
        assert 100 * span <= flown <= 1.2 * 100 * span
