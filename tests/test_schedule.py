"""The static start of a strand whose bonds differ and the grip speed schedule.

A single straight strand pulled on its series-spring velocity profile moves on its exact static path
at any grip speed, and its first break is known in closed form (the weakest bond's force times the
strand's compliance). The schedule runs the grip fast to two fast steps short of that travel and slowly to the
break: the answer within 0.05 % of a pull 10 times slower than its fast stage, in at most 1 000 steps.
"""
import numpy as np
import pytest

from conftest import SCENARIOS, scenario
from taichi_fibre import loading, runner, specimen
from taichi_fibre.kinds.tensile import SWITCH_STEPS, Tensile, affine_profile, series_profile
from taichi_fibre.runner import prepare_all, run, run_batch
from taichi_fibre.scenario import load_scenario

AGREE = 5e-4  # 0.05 %


def varied_bonds(spec: specimen.Specimen) -> specimen.Specimen:
    """The strand with bonds of three radii, as a fibre whose section varies: the bond radius scaled by
    0.8 over its first third and by 1.3 over its middle third, every section property and stiffness
    with it (area and the stiffnesses on it as s^2, inertias as s^4)."""
    m = len(spec.bonds)
    scale = np.ones(m)
    scale[: m // 3] = 0.8
    scale[m // 3: 2 * m // 3] = 1.3
    prop = spec.bond_prop
    prop["radius"] = prop["radius"] * scale
    for name in ("area", "kn_area", "ks_area"):
        prop[name] = prop[name] * scale**2
    for name in ("inertia", "polar", "kn_inertia", "ks_polar"):
        prop[name] = prop[name] * scale**4
    return spec


@pytest.fixture
def varied(monkeypatch):
    """Every specimen laid out while it is in use has ``varied_bonds``."""
    build = loading.build_chain
    monkeypatch.setattr(loading, "build_chain", lambda scn: varied_bonds(build(scn)))


def closed_form(spec) -> tuple[float, float]:
    """(force [N], grip travel [m]) at the first break of one straight strand, worked out here: every
    bond carries the same force, the weakest (least sigma_j A_j) breaks, the grip has travelled that
    force times the compliance of the springs in series, sum_j 1/(kn_bar_j A_j)."""
    prop = spec.bond_prop
    force = float(np.min(prop["tensile_strength"] * prop["area"]))
    return force, force * float(np.sum(1.0 / prop["kn_area"]))


def slower_pulls(scn, plan):
    """The same test at one speed, 10 times slower than the schedule's fast stage, from its static start
    and from rest (affine_start false), and from rest 1000 times slower."""
    def steady(factor, start=True):
        return scn.with_overrides({"solver.grip_schedule": False, "solver.speedup": plan.speedup / factor,
                                   "solver.force_speedup": True, "solver.affine_start": start})
    return [steady(10), steady(10, False), steady(1000, False)]


def rel(a, b) -> float:
    return abs(a / b - 1.0)


CASES = {
    "uniform": scenario(),
    "weibull": scenario(seed=3, bond={"weibull_modulus": 5.0}),
    "varied": scenario(),
    "profile": load_scenario(SCENARIOS / "profile_unretted.yaml"),  # balls whose diameters vary (fibre.diameter_profile)
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_schedule_gives_the_answer_of_a_ten_times_slower_pull_in_at_most_1000_steps(case, request):
    if case == "varied":
        request.getfixturevalue("varied")
    scn = CASES[case]
    p = prepare_all([scn])[0]
    assert len(p.plan.stages) == 2 and p.plan.expected_steps <= 1000
    force, travel = closed_form(p.specimen)
    if case != "uniform":  # the bonds differ: not (n-1) D sigma_c / E_bar
        assert rel(travel, p.plan.gauge_length_m * scn.bond.tensile_strength / scn.bond.modulus) > 0.05
    scheduled, static, rest, rest_slow = run_batch([scn, *slower_pulls(scn, p.plan)])
    assert scheduled.steps <= 1000 and static.steps > 4000 and rest_slow.steps > 400_000
    assert scheduled.extra["quasi_static"] is True
    assert scheduled.extra["resolution_at_break"] < 2e-4
    assert scheduled.extra["theory_elongation_mm"] == pytest.approx(travel * 1e3, rel=1e-12)
    assert rel(scheduled.max_force_N, force) < AGREE
    assert rel(scheduled.elongation_mm * 1e-3, travel) < AGREE
    assert rel(scheduled.extension_at_break_mm * 1e-3, travel) < AGREE
    for other in (static, rest_slow):
        assert rel(scheduled.max_force_N, other.max_force_N) < AGREE
        assert rel(scheduled.elongation_mm, other.elongation_mm) < AGREE
        assert rel(scheduled.extension_at_break_mm, other.extension_at_break_mm) < AGREE
    if case != "uniform":  # (a uniform chain's bonds carry one force to round-off: any one may break first)
        assert scheduled.failed_bond == static.failed_bond
    # From rest at 10 times slower the grip's start sends a wave down the strand that local damping hardly
    # takes out (its elongation or force 0.3-2 % off): its own indicator says so. It
    # converges on the schedule's answer as the pull slows (within 0.05 % at 1000 times slower).
    assert rest.extra["quasi_static"] is False and rest.extra["quasi_static_max_imbalance"] > 0.05


def test_the_series_profile_of_a_uniform_chain_is_the_affine_one():
    spec = prepare_all([scenario()])[0].specimen
    v = 7.5
    np.testing.assert_allclose(series_profile(spec, v), affine_profile(spec.pos, spec.axis, v, 1),
                               rtol=0, atol=1e-15 * v)
    bundle = prepare_all([scenario(fibre={"length": "5 mm", "diameter": "0.1 mm", "strands": 3},
                                   interface="none")])[0].specimen
    np.testing.assert_allclose(series_profile(bundle, v), affine_profile(bundle.pos, bundle.axis, v, 3),
                               rtol=0, atol=1e-15 * v)


def test_the_series_profile_is_exactly_static_where_the_affine_one_is_not(varied):
    """At one speed, bonds that differ: on the series profile every bond's force rises at the same
    rate and every free ball stays balanced to round-off over a thousand steps (its velocity kept); on
    the affine one the stiff bonds stretch as fast as the soft ones at the start, and the balls are
    out of balance by 0.4 % of the pull after a thousand steps (no wave dies out: local damping hardly
    takes one out)."""
    base = scenario(solver={"grip_schedule": False})
    p = prepare_all([base])[0]
    k = p.specimen.bond_prop["kn_area"]
    v = p.plan.simulated_pull_velocity_m_per_s
    vel = series_profile(p.specimen, v)
    force_rate = np.diff(vel[:, 0]) * k
    assert np.ptp(force_rate) <= 1e-12 * force_rate.mean() and np.ptp(k) > 0.5 * k.mean()
    np.testing.assert_array_equal(p.specimen.vel0, vel)
    affine = prepare_all([base])[0]
    affine.specimen.vel0[:] = affine_profile(affine.specimen.pos, affine.specimen.axis, v, 1)
    batch = runner.build_batch([p, affine])
    batch.advance(1000)
    for f, balanced in ((0, True), (1, False)):
        balls, pull = batch.balls(f), batch.reading(f).force_N
        assert pull > 1.0
        worst = np.abs(balls.force[1:-1]).max() / pull
        assert (worst < 1e-9) if balanced else (worst > 1e-3), (f, worst)
    # the velocities kept to round-off: the residual forces (below 1e-9 of the pull) integrated over the steps
    np.testing.assert_allclose(batch.balls(0).vel, vel, rtol=0, atol=1e-8 * v)


def test_a_wrong_prediction_is_reported_coarse_and_not_quasi_static(monkeypatch):
    """The expected travel 10 % high: the break comes in the fast stage, at 1/1.1 of the planned
    travel (the static start is the exact motion: fast step (n + SWITCH_STEPS) / 1.1 of its n); the
    resolution at the break is the fast stage's travel per step (tens of times break_resolution), more
    than 1/min_steps, and the verdict says not quasi-static."""
    scn = scenario()
    right = run(scn)
    travel = Tensile.travel
    monkeypatch.setattr(Tensile, "travel", lambda self, setup, last=False: 1.1 * travel(self, setup, last))
    wrong = run(scn)
    assert right.extra["resolution_at_break"] == pytest.approx(scn.solver.break_resolution, rel=0.01)
    assert wrong.extra["resolution_at_break"] > 1.0 / scn.solver.min_steps
    assert wrong.extra["quasi_static"] is False and right.extra["quasi_static"] is True
    n = prepare_all([scn])[0].plan.stages[0][1]
    assert abs(wrong.extra["break_step"] - (n + SWITCH_STEPS) / 1.1) <= 1.0 and wrong.extra["break_step"] < n


@pytest.mark.parametrize("sets", [[], ["bond.weibull_modulus=3", "seed=1"], ["fibre.length=2 mm"],
                                  ["fibre.direction=[1, 2, 3]"]])
def test_the_fast_stage_ends_on_its_last_step_and_the_slow_stage_takes_two_of_its_steps(sets):
    """The watch's level is half a fast step short of the fast stage's end: the switch comes at the
    fast stage's last step whatever the round-off (at the level of that end it came one step late for
    some strands), and the slow stage then runs the two fast steps' travel left, to its expected step."""
    scn = load_scenario(SCENARIOS / "unretted.yaml", sets)
    p = prepare_all([scn])[0]
    (_, fast_steps), (_, slow_steps) = p.plan.stages
    batch = runner.build_batch([p])
    batch.advance(10 * fast_steps)
    assert batch.paused[0] and int(batch.steps[0]) == fast_steps
    r = run(scn)
    assert abs(r.steps - (fast_steps + slow_steps)) <= 1 and r.extra["quasi_static"] is True


def test_a_slow_stage_coarser_than_min_steps_is_not_made():
    """break_resolution 1e-2 on a 1 mm strand: a slow stage of 1 % of the travel per step would be
    refused by the verdict (coarser than 1/min_steps); the pull runs at one speed instead, resolved to
    1/min_steps, and is quasi-static."""
    scn = scenario(fibre={"length": "1 mm"}, solver={"break_resolution": 1e-2})
    p = prepare_all([scn])[0]
    assert p.plan.stages == () and p.plan.expected_steps >= scn.solver.min_steps
    r = run(scn)
    assert r.extra["quasi_static"] is True
    assert rel(r.elongation_mm, r.extra["theory_elongation_mm"]) <= 1.0 / scn.solver.min_steps


def test_the_schedule_stops_at_a_target_stress_on_its_closed_form():
    """Stopped at 300 MPa: the grip's travel is sigma A_f sum 1/k, within the slow stage's resolution."""
    scn = scenario(test={"stop": "target_stress", "target_stress": "300 MPa"})
    p = prepare_all([scn])[0]
    r = run(scn)
    force = 300e6 * specimen.fibre_area(scn.fibre.diameter)
    travel = force * float(np.sum(1.0 / p.specimen.bond_prop["kn_area"]))
    assert len(p.plan.stages) == 2 and r.steps <= 1000 and r.failed_bond is None
    assert rel(r.elongation_mm * 1e-3, travel) < 2 * scn.solver.break_resolution
    assert r.extra["quasi_static"] is True


def test_specimens_whose_start_is_not_exact_keep_one_speed():
    """Bundles, a crimp, a yarn, a load_drop stop, no static start, an explicit speed-up: no stages."""
    others = [scenario(fibre={"length": "5 mm", "diameter": "0.1 mm", "strands": 2}, interface="none"),
              scenario(fibre={"length": "10 mm", "diameter": "0.1 mm",
                              "crimp": {"amplitude": "0.05 mm", "wavelength": "2.5 mm"}}),
              load_scenario(SCENARIOS / "yarn_7.yaml"),
              scenario(test={"stop": "load_drop"}),
              scenario(solver={"affine_start": False}),
              scenario(solver={"speedup": 1e5}),
              scenario(solver={"grip_schedule": False})]
    for scn in others:
        plan = runner.plan_of(scn, scn.name)
        assert plan.stages == (), scn.name


def test_a_resumed_run_carries_the_schedule_on_bitwise():
    """A checkpoint in the fast stage and one in the slow stage: the run restored from each ends on
    the same numbers as the run straight through."""
    scn = scenario()
    whole = run(scn)
    for steps in (300, 430):  # 401 fast steps, about 50 slow
        p = prepare_all([scn])
        batch = runner.build_batch(p)
        batch.advance(steps)
        while batch.paused.any():  # at the switch: the kind turns the grip down, as run_batch does
            p[0].kind.on_pause(batch, 0, p[0])
            batch.advance(steps - int(batch.steps[0]))
        assert int(batch.steps[0]) == steps
        state = {k: v.copy() for k, v in batch.state().items()}
        resumed = run_batch([scn], restore=state)[0]
        assert resumed.steps == whole.steps
        assert resumed.max_force_N == whole.max_force_N and resumed.elongation_mm == whole.elongation_mm


@pytest.mark.parametrize("length", ["25 mm", "5 mm"])  # 401 fast steps (2 transits), 140 (the fewest)
def test_check_convergence_halves_both_stages(length):
    """The twin at half the pace: twice the fast steps, the slow stage's speed halved; the fast
    stage's speed halved too but for the margins: travel / (n + 2) per step becomes travel / (2n + 2)."""
    scn = scenario(fibre={"length": length})
    r = run(scn, check_convergence=True)
    assert r.extra["converged"] is True and r.extra["convergence_percent"] < 0.05
    plan = prepare_all([scn])[0].plan
    twin = prepare_all([Tensile().slower(scn, plan)])[0].plan
    (fast, fast_steps), (slow, _) = plan.stages
    (fast_2, fast_steps_2), (slow_2, _) = twin.stages
    assert fast_steps_2 == 2 * fast_steps and slow_2 == pytest.approx(slow / 2, rel=1e-12)
    halved = (fast_steps + SWITCH_STEPS) / (2 * fast_steps + SWITCH_STEPS)
    assert fast_2 == pytest.approx(fast * halved, rel=1e-12)
    assert r.extra["convergence_speedup"] == pytest.approx(r.speedup * halved, rel=1e-12)


@pytest.mark.parametrize("name", ["unretted", "retted"])
def test_the_shipped_scenarios_take_at_most_1000_steps(name):
    scn = load_scenario(SCENARIOS / f"{name}.yaml")
    r = run(scn)
    assert r.steps <= 1000 and r.extra["quasi_static"] is True
    assert rel(r.elongation_mm, r.extra["theory_elongation_mm"]) < AGREE


def test_a_long_strands_slow_stage_is_no_faster_than_a_pull_at_one_speed():
    """400 mm (1177 balls, a transit of about 3 650 steps): break_resolution per step would make the
    slow stage 3 transits to the break, the kinetic energy of its static motion 4.5 % of the work; it
    is slowed to the pull at one speed (quasi_static_ratio transits), and the verdict holds."""
    scn = scenario(fibre={"length": "400 mm"})
    p = prepare_all([scn])[0]
    transits = p.plan.wave_transit_time_s / p.plan.timestep_s
    (fast, fast_steps), (slow, slow_steps) = p.plan.stages
    assert fast_steps == pytest.approx(2 * transits, abs=1)
    margin = SWITCH_STEPS / (fast_steps + SWITCH_STEPS)
    assert slow_steps == pytest.approx(margin * scn.solver.quasi_static_ratio * transits, abs=1)
    r = run(scn)
    assert r.extra["quasi_static"] is True and r.extra["kinetic_energy_fraction_at_peak"] < 0.01
    assert rel(r.elongation_mm, r.extra["theory_elongation_mm"]) < AGREE


def test_a_time_step_too_long_shows_in_the_scheduled_verdict(monkeypatch):
    """A critical step 20 times too long: the unstable oscillation breaks a bond long before the expected
    travel, in the fast stage, before the forces turn non-finite: the result says not quasi-static
    (a pull at one speed diverges: tests/test_reliability.py)."""
    real = loading.critical_timesteps
    monkeypatch.setattr(loading, "critical_timesteps", lambda *a, **k: [20.0 * dt for dt in real(*a, **k)])
    r = run(scenario())
    assert r.extra["quasi_static"] is False and r.elongation_mm < 0.5 * r.extra["theory_elongation_mm"]
