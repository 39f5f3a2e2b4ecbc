"""A strand whose diameter varies along it (fibre.diameter_profile): the layout, the tapered chain
in tension against its series-spring closed form, refusals, the resolved scenario."""
import copy
import math

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from conftest import SCENARIOS, UNRETTED, close, scenario
from taichi_fibre.errors import ScenarioError
from taichi_fibre.folders import fingerprint
from taichi_fibre.loading import prepare, slowest_transit, theory
from taichi_fibre.runner import run_batch
from taichi_fibre.scenario import load_scenario, resolved, validate
from taichi_fibre.specimen import build_chain, profile_ball_estimate

PROFILE = ["0.30 mm", "0.38 mm", "0.32 mm", "0.36 mm", "0.34 mm"]


def profiled(profile=PROFILE, **sections):
    fibre = {"diameter_profile": profile, **sections.pop("fibre", {})}
    return scenario(fibre=fibre, **sections)


def points(scn):
    d = np.array(scn.fibre.diameter_profile)
    return np.linspace(0.0, scn.fibre.length, len(d)), d


# ---- layout -------------------------------------------------------------
@pytest.mark.parametrize("profile", [PROFILE, ["0.30 mm", "0.38 mm"], ["0.4 mm", "0.25 mm", "0.4 mm"]])
def test_balls_touch_follow_the_profile_and_fill_the_length(profile):
    scn = profiled(profile, fibre={"diameter": "0.32 mm"}, bond={"radius_multiplier": 0.7})
    spec = build_chain(scn)
    x = spec.pos @ spec.axis
    r = spec.radius
    assert x[0] == 0.0 and np.all(np.abs(spec.pos - np.outer(x, spec.axis)) == 0.0)  # straight, along the axis
    # neighbours touch: centres r_i + r_{i+1} apart
    assert np.allclose(np.diff(x), r[:-1] + r[1:], rtol=1e-12, atol=0)
    # each ball's diameter is the profile's, linearly interpolated at its centre
    xs, ds = points(scn)
    assert np.allclose(2 * r, np.interp(x, xs, ds), rtol=1e-12, atol=0)
    # filled from the fixed end while a centre is within the length: one more touching ball would not be
    assert x[-1] <= scn.fibre.length * (1 + 1e-12)
    assert x[-1] + r[-1] + 0.5 * ds.min() > scn.fibre.length
    # the gauge is the last centre; the balls are about their own diameter apart (the estimate bounds the count)
    _, _, plan = prepare(scn)
    assert plan.gauge_length_m == pytest.approx(x[-1], rel=1e-15)
    assert plan.n_balls == len(x) <= profile_ball_estimate(scn)
    assert profile_ball_estimate(scn) <= 1.02 * len(x) + 3
    # each bond: radius lambda min(r_i, r_{i+1}), rest length r_i + r_{i+1}, kn_bar = E_bar / L
    bp = spec.bond_prop
    assert np.array_equal(spec.bonds, np.stack([np.arange(len(x) - 1), np.arange(1, len(x))], axis=1))
    assert np.allclose(bp["radius"], 0.7 * np.minimum(r[:-1], r[1:]), rtol=1e-15)
    assert np.allclose(bp["length0"], np.diff(x), rtol=1e-12)
    assert np.allclose(bp["kn_area"], scn.bond.modulus / np.diff(x) * math.pi * bp["radius"] ** 2, rtol=1e-12)
    # each ball its own mass (the balls' volume is the fibre's ball volume), inertia and contact stiffness
    assert spec.mass.sum() == pytest.approx(scn.fibre.density * math.pi / 6 * np.sum((2 * r) ** 3), rel=1e-13)
    assert np.allclose(spec.inertia, 0.4 * spec.mass * r**2, rtol=1e-15)
    assert np.allclose(spec.contact_prop["kn"], 4 * r * scn.ball.modulus, rtol=1e-15)
    assert len(set(np.round(r / r.min(), 6))) > len(x) // 2  # the balls really differ


def test_a_constant_profile_is_the_uniform_fibre_bitwise():
    uniform = build_chain(scenario())
    constant = build_chain(profiled(["0.34 mm"] * 4))
    assert np.array_equal(uniform.pos, constant.pos)
    for name in ("radius", "mass", "inertia", "bonds", "axis"):
        assert np.array_equal(getattr(uniform, name), getattr(constant, name)), name
    assert uniform.bond_prop.keys() == constant.bond_prop.keys()
    for name in uniform.bond_prop:
        assert np.array_equal(uniform.bond_prop[name], constant.bond_prop[name]), name
    for name in uniform.contact_prop:
        assert np.array_equal(uniform.contact_prop[name], constant.contact_prop[name]), name
    # and the transit its pacing outlasts, the plan and the run
    p_u, p_c = prepare(scenario())[2], prepare(profiled(["0.34 mm"] * 4))[2]
    assert p_c.wave_transit_time_s == pytest.approx(p_u.wave_transit_time_s, rel=1e-12)
    assert p_c.n_balls == p_u.n_balls and p_c.gauge_length_m == p_u.gauge_length_m
    assert p_c.chain_axial_stiffness_N_per_m == pytest.approx(p_u.bond_axial_stiffness_N_per_m / (p_u.n_balls - 1),
                                                              rel=1e-12)


def test_the_axial_transit_sums_each_bond_over_its_balls():
    """sum_j sqrt(m_j / k_j), m_j the mean of bond j's two masses: between the thinnest and the thickest
    balls' uniform chains of the same count, and the uniform (n-1) sqrt(m/k) for equal balls."""
    scn = profiled()
    spec, _, plan = prepare(scn)
    n = spec.n_balls
    t = slowest_transit(scn, spec, n, spec.bond_prop["kn_area"][0])
    assert t == plan.wave_transit_time_s
    thin, thick = (np.argmin(spec.radius), np.argmax(spec.radius))
    k = spec.bond_prop["kn_area"]
    lo = (n - 1) * math.sqrt(spec.mass[thin] / k.max())
    hi = (n - 1) * math.sqrt(spec.mass[thick] / k.min())
    assert lo < t < hi
    m = 0.5 * (spec.mass[:-1] + spec.mass[1:])
    assert t == pytest.approx(sum(math.sqrt(mj / kj) for mj, kj in zip(m, k)), rel=1e-13)


# ---- physics: a tapered strand in tension ----------------------------------
# The affine start (v_i = v s_i / s_last) is a uniform chain's static velocity field, not a tapered
# one's: at the default 15 transits the grip force reads 1 % high after the start-up; 60 transits
# bring it within 0.15 %.
SLOW = {"quasi_static_ratio": 60.0}


def test_a_tapered_strand_breaks_at_its_thinnest_bond_at_the_series_spring_closed_form():
    scn = profiled(["0.36 mm", "0.30 mm", "0.38 mm"], solver=SLOW)
    spec, _, plan = prepare(scn)
    r = run_batch([scn])[0]
    area = spec.bond_prop["area"]
    thinnest = int(np.argmin(spec.radius))  # the two bonds of the thinnest ball share the smallest section
    assert r.failure_mode == "tension"
    assert r.failed_bond in (thinnest - 1, thinnest) and area[r.failed_bond] == area.min()
    assert 0 < thinnest < spec.n_balls - 1  # in the middle, not at a grip
    force = scn.bond.tensile_strength * area.min()  # sigma_c A_min
    assert close(r.max_force_N, force, rtol=2e-3)
    compliance = np.sum(1.0 / spec.bond_prop["kn_area"])  # the bonds in series
    assert close(r.elongation_mm * 1e-3, force * compliance, rtol=5e-3)
    assert close(theory(scn, plan)["elongation_m"], force * compliance, rtol=1e-12)
    assert close(r.extra["theory_elongation_mm"] * 1e-3, force * compliance, rtol=1e-12)
    # the stiffness: the initial modulus is on the fibre's length and nominal section
    k_chain = r.modulus_GPa * 1e9 * math.pi * scn.fibre.diameter**2 / 4 / scn.fibre.length
    assert close(k_chain, 1.0 / compliance, rtol=5e-3)
    assert close(plan.chain_axial_stiffness_N_per_m, 1.0 / compliance, rtol=1e-12)
    # the stress is on the nominal diameter, as a lab's on its mean diameter
    assert close(r.max_stress_MPa * 1e6, r.max_force_N / (math.pi * scn.fibre.diameter**2 / 4), rtol=1e-12)


def test_a_thinner_taper_is_weaker_and_softer():
    """Scaling every diameter by s keeps the count near l / (s D) and scales the force s^2."""
    wide = run_batch([profiled(["0.36 mm", "0.30 mm", "0.38 mm"], solver=SLOW)])[0]
    thin = run_batch([profiled(["0.18 mm", "0.15 mm", "0.19 mm"], fibre={"diameter": "0.17 mm"}, solver=SLOW)])[0]
    assert abs(thin.n_balls - 2 * wide.n_balls) <= 2
    assert close(thin.max_force_N / wide.max_force_N, 0.25, rtol=4e-3)  # where the balls land shifts R_min


def test_a_cycled_taper_loads_and_unloads_at_its_series_stiffness():
    scn = load_scenario(SCENARIOS / "cyclic_unretted.yaml", ["fibre.diameter_profile=[0.36 mm, 0.30 mm, 0.38 mm]"])
    spec, _, _ = prepare(scn)
    r = run_batch([scn])[0]
    k = 1.0 / np.sum(1.0 / spec.bond_prop["kn_area"])  # [N/m]
    assert r.status == "done" and r.extra["cycles_completed"] == 3
    for c in r.extra["cycles"]:
        assert close(c["loading_slope_N_per_mm"] * 1e3, k, rtol=1e-2)
        assert close(c["unloading_slope_N_per_mm"] * 1e3, k, rtol=1e-2)
    assert close(r.max_force_N, scn.bond.tensile_strength * spec.bond_prop["area"].min(), rtol=1e-2)


# ---- refusals --------------------------------------------------------------
def raw_with(**fibre):
    raw = copy.deepcopy(UNRETTED)
    raw["fibre"].update({"diameter_profile": PROFILE, **fibre})
    return raw


def interface(raw):
    raw["interface"] = "none"
    return raw


REFUSED = [
    ("one-point", raw_with(diameter_profile=["0.3 mm"]), "fibre.diameter_profile", "at least 2 points"),
    ("empty", raw_with(diameter_profile=[]), "fibre.diameter_profile", "at least 2 points"),
    ("zero", raw_with(diameter_profile=["0.3 mm", "0 mm"]), "fibre.diameter_profile", "point 1 must be a positive"),
    ("negative", raw_with(diameter_profile=["-0.3 mm", "0.3 mm"]), "fibre.diameter_profile", "point 0"),
    ("not-a-length", raw_with(diameter_profile=["0.3 mm", "3 MPa"]), "fibre.diameter_profile.1", ""),
    ("too-wide", raw_with(diameter_profile=["0.3 mm", "30 mm"]), "fibre.diameter_profile", "smaller than the length"),
    ("too-dense", raw_with(diameter_profile=["0.34 mm"] * 100), "fibre.diameter_profile", "give at most 74 points"),
    ("strands", interface(raw_with(strands=2)), "fibre", "fibre.strands with fibre.diameter_profile"),
    ("twist", interface(raw_with(strands=3, twist="10 deg")), "fibre", "fibre.strands"),
    ("crimp", raw_with(crimp={"amplitude": "0.5 mm", "wavelength": "5 mm"}), "fibre", "fibre.crimp"),
    ("distribution", raw_with(diameter={"distribution": "normal", "mean": "0.34 mm", "sd": "0.05 mm"}), "fibre",
     "fibre.diameter with fibre.diameter_profile: is a distribution"),
    ("nominal-outside", raw_with(diameter="0.5 mm"), "fibre", "must lie within fibre.diameter_profile"),
]


@pytest.mark.parametrize("case", REFUSED, ids=[c[0] for c in REFUSED])
def test_what_a_profile_does_not_lay_is_refused_naming_the_field(case):
    _, raw, field, words = case
    with pytest.raises(ScenarioError) as err:
        validate(raw, "bad.yaml")
    assert err.value.field == field, str(err.value)
    assert words in str(err.value)


@pytest.mark.parametrize("edit,words", [
    (lambda raw: raw["test"].update(kind="cantilever", tip_force="1 mN", stop=None) or raw["test"].pop("stop")
     or raw["test"].pop("pull_velocity"), "cantilever tests assume equal balls"),
    (lambda raw: raw["bond"].update(weibull_modulus=5, weibull_reference_diameter="0.34 mm"),
     "bond.weibull_reference_diameter with fibre.diameter_profile"),
    (lambda raw: raw.update(population={"bundle_fraction": 0.5}, interface="none"),
     "population.bundle_fraction with fibre.diameter_profile"),
])
def test_what_a_profile_does_not_support_is_refused(edit, words):
    raw = raw_with()
    edit(raw)
    with pytest.raises(ScenarioError) as err:
        validate(raw, "bad.yaml")
    assert words in str(err.value)


@pytest.mark.parametrize("raw,words", [
    (interface(raw_with(strands=2)), "fibre.strands with fibre.diameter_profile"),
    (raw_with(diameter_profile=["0.3 mm", 0.0004]), "fibre.diameter_profile.1: 0.0004 has no unit"),
])
def test_a_refusal_is_one_line_on_the_command_line(raw, words, tmp_path):
    from taichi_fibre_cli.app import app

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "o")])
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.exit_code == 2 and len(lines) == 1 and "Traceback" not in r.output, r.output
    assert str(path) in lines[0] and words in lines[0]
    assert not (tmp_path / "o").exists()


def test_a_sweep_of_the_nominal_diameter_and_a_too_large_profile_are_refused(monkeypatch):
    from taichi_fibre import loading
    from taichi_fibre.sweep import expand

    scn = profiled()
    with pytest.raises(ScenarioError) as err:
        expand(scn, [("fibre.diameter", ["0.32 mm", "0.36 mm"])])
    assert err.value.field == "fibre.diameter" and "nominal diameter" in str(err.value)
    with pytest.raises(ScenarioError) as err:
        expand(scn, [("fibre.diameter_profile", [["0.3 mm", "0.3 mm"]])])
    assert err.value.field == "fibre.diameter_profile"  # a list: not swept
    monkeypatch.setattr(loading, "memory_limit_bytes", lambda: 10 * loading.BYTES_PER_BALL)
    with pytest.raises(ScenarioError) as err:
        prepare(scn)
    assert err.value.field == "fibre.diameter_profile" and "balls would need" in str(err.value)


# ---- the scenario on file --------------------------------------------------
def test_the_resolved_scenario_round_trips_and_tells_profiles_apart(tmp_path):
    scn = load_scenario(SCENARIOS / "profile_unretted.yaml")
    doc = resolved(scn)
    assert all(v.endswith(" m") for v in doc["fibre"]["diameter_profile"])  # units written out
    path = tmp_path / "scenario.resolved.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    again = load_scenario(path)
    assert again == scn and again.fibre.diameter_profile == scn.fibre.diameter_profile
    assert fingerprint(resolved(again)) == fingerprint(doc)
    assert np.array_equal(build_chain(again).pos, build_chain(scn).pos)
    other = scn.with_overrides({"fibre.diameter_profile": ["0.30 mm", "0.38 mm", "0.32 mm", "0.36 mm", "0.35 mm"]})
    assert fingerprint(resolved(other)) != fingerprint(doc)


def test_the_shipped_scenario_plans_from_its_balls():
    scn = load_scenario(SCENARIOS / "profile_unretted.yaml")
    spec, _, plan = prepare(scn, build=False)  # no short section stands for a profile: laid out whole
    assert not plan.derived_from_section and plan.n_balls == spec.n_balls == len(build_chain(scn).radius)
    assert plan.diameter_m == scn.fibre.diameter  # nominal
    assert plan.ball_diameter_min_m == pytest.approx(0.30e-3, rel=1e-12) and plan.ball_diameter_max_m < 0.38e-3
    assert plan.ball_mass_kg == spec.mass.min() and plan.ball_mass_max_kg == spec.mass.max()
    assert plan.bond_axial_stiffness_N_per_m == spec.bond_prop["kn_area"].min()


def test_a_population_keeps_the_profile_and_calibrating_the_nominal_diameter_is_refused():
    from taichi_fibre.calibration import from_spec
    from taichi_fibre.population import draw
    from taichi_fibre.scenario import Calibrate

    scn = profiled(bond={"tensile_strength": {"distribution": "normal", "mean": "358 MPa", "sd": "50 MPa"}})
    fibres, drawn = draw(scn, 3, seed=1)
    assert all(f.fibre.diameter_profile == scn.fibre.diameter_profile for f in fibres)
    assert len({d["bond.tensile_strength"] for d in drawn}) == 3
    spec = Calibrate(parameter="fibre.diameter", measured={"max_stress": 3e8, "elongation": 6e-4})
    with pytest.raises(ScenarioError) as err:
        from_spec(profiled(), spec)
    assert err.value.field == "calibrate.parameter" and "nominal diameter" in str(err.value)
