"""Mechanics beyond the straight fibre that can be trusted: crimp held by grips, an
honest quasi-static indicator and convergence check, curve types from what carries load, and
Weibull fibres paced on their weakest bond."""
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SCENARIOS, scenario
from taichi_fibre import specimen
from taichi_fibre.kinds.tensile import KINETIC_LIMIT
from taichi_fibre.runner import CONVERGENCE_LIMIT_PERCENT, ConvergenceWarning, prepare_all, run, run_batch
from taichi_fibre.engine.state import Batch
from taichi_fibre.errors import ScenarioError
from taichi_fibre.scenario import load_scenario

E_BAR, SIGMA_C = 1.02e10, 358e6
THIN = {"length": "25 mm", "diameter": "0.1 mm"}  # 251 balls: a 5 mm crimp wavelength has 50 of them


def crimped(amplitude: str, wavelength: str = "5 mm", **fibre):
    return scenario(fibre={**THIN, **fibre, "crimp": {"amplitude": amplitude, "wavelength": wavelength}})


def crest_stress(scn) -> float:
    """sigma_c - E_bar R kappa_0: the axial stress at which the sharpest crest, bent straight, breaks [Pa]."""
    return SIGMA_C - E_BAR * scn.fibre.diameter / 2 * specimen.crimp_peak_curvature(scn)


def crests(scn) -> np.ndarray:
    """Where along the axis the crimp's crests of the largest curvature lie [m]."""
    x, y, _ = specimen.crimp_curve(scn)
    curvature = np.abs(np.gradient(np.gradient(y, x), x))
    peaks = (curvature[1:-1] >= curvature[:-2]) & (curvature[1:-1] >= curvature[2:])
    sharp = peaks & (curvature[1:-1] >= 0.99 * curvature.max())
    return x[1:-1][sharp]


# ---- 3. the crimp at the grips -----------------------------------------------------------------
@pytest.mark.parametrize("wavelength", ["2 mm", "5 mm", "25 mm", "60 mm"])
def test_the_crimp_leaves_each_grip_straight_along_the_axis(wavelength):
    """y, y' and y'' vanish at both grips; the sharpest curvature is the sine's A k^2, at a crest
    (the middle one always has it), nowhere near a grip."""
    scn = crimped("0.05 mm", wavelength)
    x, y, _ = specimen.crimp_curve(scn)
    slope = np.gradient(y, x)
    curvature = np.gradient(slope, x)
    k = 2 * math.pi / scn.fibre.crimp.wavelength
    kappa0 = scn.fibre.crimp.amplitude * k**2
    lead = x <= 2 * scn.fibre.diameter
    for end in (lead, lead[::-1]):
        assert np.abs(y[end]).max() < 1e-12 and np.abs(slope[end]).max() < 1e-9
        assert np.abs(curvature[end]).max() < 1e-6 * kappa0
    assert specimen.crimp_peak_curvature(scn) == pytest.approx(kappa0, rel=2e-3)
    middle = len(x) // 2
    assert abs(curvature[middle]) == pytest.approx(kappa0, rel=2e-3)
    assert abs(slope[middle]) < 1e-9
    # the laid-out balls: both grips' bonds along the axis, the last ball on it
    spec = prepare_all([scn])[0].specimen
    pos = spec.pos
    assert abs(pos[-1, 1]) < 1e-12 and abs(pos[1, 1]) < 1e-12 and abs(pos[-2, 1]) < 1e-12
    assert spec.fix_rotation[0] and spec.fix_rotation[-1]  # both grips hold their ball's rotation


def test_a_gentle_crimp_breaks_at_a_crest_at_the_straight_fibres_strength():
    """A gentle crimp (E R kappa_0 = 2.7 % of sigma_c): the fibre breaks at sigma_c - E R kappa_0,
    i.e. within 5 % of the straight fibre's strength, at a crest, not at a grip (it broke at
    bond 0, at 92 % of it, when the crimp met the clamp tilted)."""
    scn = crimped("0.012 mm")
    r = run(scn)
    assert abs(r.max_stress_MPa * 1e6 / crest_stress(scn) - 1) < 0.05
    assert abs(r.max_stress_MPa / 358.0 - 1) < 0.05
    x = prepare_all([scn])[0].specimen.pos[r.failed_bond:r.failed_bond + 2, 0].mean()
    assert np.min(np.abs(crests(scn) - x)) < 1.5 * scn.fibre.diameter
    assert min(x, r.gauge_length_mm * 1e-3 - x) > scn.fibre.crimp.wavelength


def test_a_crimp_breaks_at_sigma_c_less_its_crest_bending_and_regains_its_contour():
    """E R kappa_0 = 100 MPa: the fibre breaks at 258 MPa (within 5 %), at a crest, once pulled
    straight: its elongation holds at least 80 % of the extra contour length beside the bonds'
    own stretch."""
    scn = crimped("0.124 mm")
    p = prepare_all([scn])[0]
    r = run(scn)
    expected = crest_stress(scn)
    assert 0.25 < 1 - expected / SIGMA_C < 0.3  # the crest bending matters here
    assert abs(r.max_stress_MPa * 1e6 / expected - 1) < 0.05
    x = p.specimen.pos[r.failed_bond:r.failed_bond + 2, 0].mean()
    assert np.min(np.abs(crests(scn) - x)) < 1.5 * scn.fibre.diameter
    arc = (p.plan.n_balls - 1) * scn.fibre.diameter
    excess = arc - p.plan.gauge_length_m
    assert excess > 0.1e-3
    stretch = arc * r.max_stress_MPa * 1e6 / E_BAR
    assert (r.elongation_mm * 1e-3 - stretch) / excess >= 0.8
    assert r.extra["curve_type"] == "polynomial-brittle"


# ---- 4. quasi-static honesty -------------------------------------------------------------------
def four_times_slower(scn):
    """The scenario and the same pull at a quarter of its auto speed-up."""
    speedup = prepare_all([scn])[0].plan.speedup
    return [scn, scn.with_overrides({"solver.speedup": speedup / 4})]


def test_a_crimped_fibre_converges():
    """The auto speed-up outlasts the crimp's flexural period: a 4 times slower pull gives the
    same peak force and elongation within 2 %."""
    auto, slow = run_batch(four_times_slower(crimped("0.06 mm", "2.5 mm", length="10 mm")))
    assert abs(auto.max_force_N / slow.max_force_N - 1) < 0.02
    assert abs(auto.elongation_mm / slow.elongation_mm - 1) < 0.02
    assert auto.extra["quasi_static"] is True


@settings(max_examples=16, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(amplitude=st.floats(0.005, 0.6), wavelength=st.floats(0.25, 2.9))
def test_the_auto_pace_makes_any_crimp_quasi_static(amplitude, wavelength):
    """Any crimp a scenario accepts (its amplitude at most its wavelength, which may be shorter than a
    ball) is paced for the earliest force at which it can break and outlasts its start's axial ringing:
    it reaches its first break (not max_steps) and the verdict is quasi-static. A 3 mm fibre of 9 balls.
    A crimp whose balls would overlap (folded onto itself) is refused, naming fibre.crimp."""
    wavelength = max(wavelength, amplitude)
    scn = scenario(fibre={"length": "3 mm", "crimp": {"amplitude": f"{amplitude} mm", "wavelength": f"{wavelength} mm"}})
    if specimen.crimp_fold(scn):
        with pytest.raises(ScenarioError, match="fibre.crimp: too tight for balls"):
            run(scn)
        return
    r = run(scn)
    assert r.status == "done" and r.broken_bonds >= 1
    assert r.extra["quasi_static"] is True, (r.steps, r.extra["quasi_static_max_imbalance"],
                                             r.extra["kinetic_energy_fraction_at_peak"])


@pytest.mark.parametrize("amplitude, wavelength", [("0.2 mm", "1 mm"), ("0.05 mm", "0.3 mm"), ("0.5 mm", "0.7 mm"),
                                                   ("0.2 mm", "0.4 mm"), ("0.012 mm", "5 mm")])
def test_a_crimped_chain_is_laid_with_touching_neighbours_and_starts_at_rest(amplitude, wavelength):
    """Neighbours D apart on the crimp's curve, no other pair closer than D: no bond stretched and no
    contact pressed at the start, so one pulled slowly moves no ball faster than its grip (with
    neighbours spaced D along the arc they overlapped, and their contacts threw the balls apart at
    0.19 m/s, which broke weak or thin bonds and diverged with stiff balls)."""
    scn = scenario(fibre={"length": "3 mm", "crimp": {"amplitude": amplitude, "wavelength": wavelength}},
                   solver={"speedup": 1, "max_steps": 2_000_000_000})
    d = scn.fibre.diameter
    line = specimen.crimp_centres(scn, d)
    np.testing.assert_allclose(np.linalg.norm(np.diff(line, axis=0), axis=1), d, rtol=1e-9)
    apart = np.linalg.norm(line[:, None] - line[None], axis=-1)[np.triu_indices(len(line), 2)]
    assert apart.min() >= d * (1 - 1e-6) and specimen.crimp_fold(scn) is None
    p = prepare_all([scn])[0]
    batch = Batch([p.specimen], [p.loading.control], record_capacity=8)
    v = p.plan.simulated_pull_velocity_m_per_s
    batch.advance(20)
    assert np.abs(batch.vel).max() <= 1.001 * v


@pytest.mark.parametrize("material", [{"bond": {"radius_multiplier": 0.05}}, {"ball": {"modulus": "1e11 Pa"}},
                                      {"bond": {"tensile_strength": "1 MPa", "shear_strength": "1 MPa"}},
                                      {"bond": {"weibull_modulus": 0.5}}, {"solver": {"damping": 0.99}},
                                      {"bond": {"modulus": "1e9 Pa"}}])
def test_a_crimp_with_extreme_materials_is_quasi_static(material):
    """A 0.2 mm crimp on 1 mm with material values far from hemp's: thin or weak bonds, stiff balls,
    widely scattered strengths, heavy damping, soft bonds (a strain at break of 36 %). Each diverged or failed its verdict when the
    crimped chain started with its neighbours overlapping."""
    r = run(scenario(fibre={"length": "3 mm", "crimp": {"amplitude": "0.2 mm", "wavelength": "1 mm"}}, **material))
    assert r.status == "done" and r.broken_bonds >= 1 and r.extra["quasi_static"] is True


def test_a_crimp_pulled_to_a_load_drop_ends_after_a_break_not_in_its_slack_start():
    """The load drop is watched once a bond has broken: a crimp's force dips while it straightens (a
    0.2 mm crimp on 1 mm stopped after 22 steps, a tenth of its peak 'dropped')."""
    r = run(scenario(fibre={"length": "3 mm", "crimp": {"amplitude": "0.2 mm", "wavelength": "1 mm"}},
                     test={"stop": "load_drop"}))
    assert r.status == "done" and r.broken_bonds >= 1 and r.extra["quasi_static"] is True
    assert r.curve.force_N[-1] < 0.9 * r.max_force_N
    assert r.extra["curve_type"].endswith("-brittle")  # one strand carries nothing once broken


@pytest.mark.slow
@pytest.mark.parametrize("amplitude, wavelength, stop", [("0.05 mm", "0.5 mm", "first_break"),
                                                         ("0.1 mm", "1.2 mm", "first_break"),
                                                         ("0.2 mm", "1.5 mm", "first_break"),
                                                         ("0.01 mm", "0.3 mm", "first_break"),
                                                         ("0.05 mm", "8 mm", "first_break"),
                                                         ("0.2 mm", "1 mm", "load_drop")])
def test_the_auto_pace_makes_a_crimped_25_mm_fibre_quasi_static(amplitude, wavelength, stop):
    """The unretted fibre (74 balls) crimped at wavelengths from under one ball to 24 of them. Pulled on
    past its break (load_drop), its force peaks 491 steps after it, within the crimped chain's transit
    (559 steps, 288 straight): that peak's kinetic energy is read at the break."""
    r = run(scenario(fibre={"crimp": {"amplitude": amplitude, "wavelength": wavelength}}, test={"stop": stop}))
    assert r.status == "done" and r.extra["quasi_static"] is True, r.extra["quasi_static_max_imbalance"]
    # one strand carries nothing once broken, even where the test ends before the news reaches the grip
    assert r.extra["curve_type"].endswith("-brittle")


BUNDLE = {"seed": 7, "fibre": {"length": "8 mm", "diameter": "0.1 mm", "strands": 3},
          "bond": {"modulus": "1.05e10 Pa", "tensile_strength": "700 MPa", "shear_strength": "700 MPa",
                   "weibull_modulus": 4.0},
          "interface": {"modulus": "2e9 Pa", "tensile_strength": "40 MPa", "shear_strength": "40 MPa",
                        "radius_multiplier": 0.5},
          "test": {"stop": "load_drop", "load_drop": 0.9}}


def test_a_bundle_fails_gradually_in_steps():
    """Three strands of Weibull bonds joined by weak interface bonds: after the first break the
    others still carry the load, which falls in steps (a small cousin of bundle_retted)."""
    b = {**BUNDLE, "fibre": {**BUNDLE["fibre"], "length": "5 mm"}}
    # paced at twice the default clock: at the default (15 transits) its kinetic energy at peak is
    # 0.0097 to 0.0120 of the grip's work with the time step alone (about KINETIC_LIMIT: the verdict
    # says not quasi-static at today's step); the kinetic fraction goes as (t_transit / t_test)^2
    r = run(scenario(**b, solver={"quasi_static_ratio": 30.0}))
    assert r.extra["curve_type"] == "gradual" and r.broken_bonds > 3
    after = r.curve.force_N[np.argmax(r.curve.force_N):]
    assert after[-1] < 0.1 * r.max_force_N and np.sum(after > 0.3 * r.max_force_N) > 3
    assert r.extra["quasi_static"] is True, (r.extra["quasi_static_max_imbalance"],
                                             r.extra["kinetic_energy_fraction_at_peak"])


@pytest.mark.slow
def test_a_bundles_peak_force_converges():
    """After a strand breaks the bundle settles sideways while the grip pulls on: the peak
    overshoots the quasi-static one by about the sideways transit over the test time. The clock
    makes that 2 %: a 4 times slower pull gives the same peak force within 2 % (about a minute)."""
    auto, slow = run_batch(four_times_slower(scenario(**BUNDLE)))
    assert abs(auto.max_force_N / slow.max_force_N - 1) < 0.02
    assert auto.extra["curve_type"] == slow.extra["curve_type"]


@pytest.mark.slow
def test_the_shipped_bundle_converges():
    """scenarios/bundle_retted.yaml: 12.99 N at the old speed-up, 8.82 N at a 4 times slower pull;
    now within 2 % of a 4 times slower pull (about half an hour on 2 cores)."""
    auto, slow = run_batch(four_times_slower(load_scenario(SCENARIOS / "bundle_retted.yaml")))
    assert abs(auto.max_force_N / slow.max_force_N - 1) < 0.02


def test_the_kinetic_indicator_shows_a_pull_too_fast_where_the_forces_balance():
    """On its affine start a uniform chain is exactly static at any speed: the force imbalance is
    ~1e-12 even at 752 m/s in 35 steps. The kinetic energy at peak over the grip's work does not
    vanish: (t_transit / t_test)^2 / 3 for a steady pull, 1/675 at the auto speed-up (15 transits),
    far above 1 at 752 m/s; the verdict says so. (At one speed; a scheduled pull's slow stage keeps it
    to (t_transit / t_slow)^2 / 3, t_slow the time it would take to the break: test_schedule.py.)"""
    base = scenario(solver={"grip_schedule": False})
    fast = base.with_overrides({"solver.speedup": 752.0 / (2e-3 / 60), "solver.force_speedup": True})
    auto, quick = run_batch([base, fast])
    assert quick.steps < 40 and quick.quasi_static_imbalance < 1e-9  # the old indicator sees nothing
    assert auto.extra["kinetic_energy_fraction_at_peak"] == pytest.approx(1 / 3 / 15**2, rel=0.05)
    assert auto.extra["quasi_static_max_imbalance"] < 1e-6 and auto.extra["quasi_static"] is True
    assert quick.extra["kinetic_energy_fraction_at_peak"] > 100 * KINETIC_LIMIT
    assert quick.extra["quasi_static"] is False


def test_the_imbalance_over_the_loading_shows_a_start_up_wave():
    """Without the affine start the pull sends a wave down the fibre that local damping hardly
    takes out (every free ball keeps moving forwards): at 30 transits the imbalance at peak is
    2 %, over the loading 11 % of the peak force (the modulus is 6 % low). The same pull on the
    affine start balances throughout."""
    base = scenario(fibre={"length": "10 mm"}, solver={"quasi_static_ratio": 30, "min_steps": 200})
    wave, steady = run_batch([base.with_overrides({"solver.affine_start": False}), base])
    assert wave.quasi_static_imbalance < 0.05
    assert wave.extra["quasi_static_max_imbalance"] > 3 * wave.quasi_static_imbalance
    assert wave.extra["quasi_static_max_imbalance"] > 0.08 and wave.extra["quasi_static"] is False
    assert steady.extra["quasi_static_max_imbalance"] < 1e-6 and steady.extra["quasi_static"] is True


def test_check_convergence_runs_the_test_at_half_the_pace_in_the_same_batch():
    base = scenario(fibre={"length": "5 mm"}, solver={"grip_schedule": False})  # one speed: half the speed-up
    fast = base.with_overrides({"solver.affine_start": False, "solver.quasi_static_ratio": 1, "solver.min_steps": 50})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        good, bad, plain = run_batch([base, fast, base], check_convergence=[0, 1])
    # the same to within one step's travel (the break is found at a step: 1 in the 2000 of min_steps)
    assert good.extra["converged"] is True and good.extra["convergence_percent"] < 1.01 * 100.0 / good.steps
    assert good.extra["convergence_speedup"] == pytest.approx(good.speedup / 2)
    assert bad.extra["converged"] is False and bad.extra["convergence_percent"] > CONVERGENCE_LIMIT_PERCENT
    assert "convergence_percent" not in plain.extra
    assert plain.max_force_N == good.max_force_N  # the twin changes nothing of the test itself
    messages = [str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning)]
    assert len(messages) == 1 and "not converged" in messages[0]
    assert run(base, check_convergence=True).extra["converged"] is True


# ---- 5. curve types from what carries load after the first break -------------------------------
TWO = {"fibre": {"length": "5 mm", "diameter": "0.1 mm", "strands": 2},
       "interface": {"modulus": "2e9 Pa", "tensile_strength": "1000 MPa", "shear_strength": "1000 MPa"}}


@pytest.mark.parametrize("stop", ["first_break", "load_drop"])
def test_strands_that_all_break_in_one_step_fail_brittle(stop):
    """Two identical strands of uniform bonds break together (every axial bond in the same step):
    nothing carries load after the first break, so the curve is brittle, not gradual."""
    r = run(scenario(**TWO, test={"stop": stop}))
    assert r.broken_bonds >= 2 * 49
    assert r.extra["curve_type"] == "linear-brittle"


def test_a_strand_left_whole_after_the_first_break_fails_gradually():
    r = run(scenario(**TWO, bond={"weibull_modulus": 3.0}, seed=2))
    assert r.extra["curve_type"] == "gradual"


# ---- 7. Weibull fibres paced on their own weakest bond -----------------------------------------
def test_a_weibull_fibre_is_paced_on_its_weakest_bond():
    """The expected extension is that of the fibre's weakest bond, so the pull reaches it in the
    quasi-static time and at least solver.min_steps steps (428 steps when paced on the scale). At one
    speed; the schedule's slow stage on it: tests/test_schedule.py."""
    scn = scenario(bond={"weibull_modulus": 3.0, "tensile_strength": "1000 MPa", "shear_strength": "1000 MPa"},
                   solver={"grip_schedule": False})
    p = prepare_all([scn])[0]
    weakest = p.specimen.axial_strengths().min()
    assert weakest < 0.5 * scn.bond.tensile_strength
    assert p.plan.expected_extension_m == pytest.approx(p.plan.gauge_length_m * weakest / scn.bond.modulus, rel=1e-12)
    r = run(scn)
    assert r.extension_at_break_mm * 1e-3 == pytest.approx(p.plan.expected_extension_m, rel=1e-3)
    assert r.steps >= 0.99 * scn.solver.min_steps
    assert r.extra["quasi_static"] is True


def test_a_crimp_broken_long_before_its_plan_expected_is_recorded_again_with_the_same_numbers(monkeypatch):
    """A weak crimped strand breaks at its earliest (0.2 % of its planned steps): its records up to the
    peak were 2; it is run again recording often enough to type its curve and fit its modulus, and every
    number the first run gave is the same (records are read, never fed back)."""
    from taichi_fibre import runner

    scn = scenario(fibre={"length": "3 mm", "crimp": {"amplitude": "0.1 mm", "wavelength": "0.2 mm"}},
                   bond={"tensile_strength": "2 MPa", "shear_strength": "2 MPa"})
    again = run(scn)
    least = runner.MIN_CURVE_RECORDS
    monkeypatch.setattr(runner, "MIN_CURVE_RECORDS", 0)  # never run again
    once = run(scn)
    assert len(once.curve.step) < least <= len(again.curve.step) and again.steps == once.steps
    for key in ("max_force_N", "elongation_mm", "extension_at_break_mm", "work_of_rupture_mJ", "failed_bond",
                "broken_bonds", "steps"):
        assert getattr(again, key) == getattr(once, key), key
    assert again.extra["curve_type"].endswith("-brittle") and again.modulus_GPa is not None
    assert again.extra["quasi_static"] is True
