"""Beyond the paper: distributions, Weibull weakest link, crimp, bundles, populations."""
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS, close, scenario
from taichi_fibre.errors import ScenarioError
from taichi_fibre.population import draw, run_population, weibull_fit
from taichi_fibre.runner import run_batch
from taichi_fibre.scenario import load_scenario

runner = CliRunner()


def test_distributions_draw_from_the_seed():
    scn = load_scenario(SCENARIOS / "population_unretted.yaml")
    a, da = draw(scn, 50, seed=4)
    b, db = draw(scn, 50, seed=4)
    c, _ = draw(scn, 50, seed=5)
    assert da == db
    assert [s.fibre.diameter for s in a] == [s.fibre.diameter for s in b]
    assert [s.fibre.diameter for s in a] != [s.fibre.diameter for s in c]
    d = np.array([s.fibre.diameter for s in draw(scn, 4000, seed=1)[0]])
    assert d.min() >= 0.15e-3
    assert close(d.mean(), 0.34e-3, rtol=0.02) and close(d.std(), 0.071e-3, rtol=0.06)


def test_lognormal_and_values():
    base = scenario()
    logn = base.with_overrides({"bond.tensile_strength": {"distribution": "lognormal", "mean": "358 MPa", "sd": "173 MPa"}})
    x = np.array([s.bond.tensile_strength for s in draw(logn, 4000, seed=2)[0]])
    assert close(x.mean(), 358e6, rtol=0.03) and close(x.std(), 173e6, rtol=0.08)
    vals = base.with_overrides({"fibre.diameter": {"distribution": "values", "values": ["0.3 mm", "0.4 mm"]}})
    assert {s.fibre.diameter for s in draw(vals, 40, seed=3)[0]} == {0.3e-3, 0.4e-3}


def test_a_distribution_needs_fibre_population():
    scn = load_scenario(SCENARIOS / "population_unretted.yaml")
    with pytest.raises(ScenarioError, match="fibre population"):
        run_batch([scn])


def test_weibull_weakest_link_size_effect():
    """sigma(L2)/sigma(L1) = (N1/N2)^(1/m) for the mean strength of a chain of N Weibull bonds (N ~ L)."""
    m = 5.0
    out = {}
    for length in ("5 mm", "20 mm"):
        base = scenario(fibre={"length": length}, bond={"weibull_modulus": m, "tensile_strength": "1000 MPa",
                                                        "shear_strength": "1000 MPa"})
        pop = run_population(base, 300, seed=11)
        out[length] = (pop.stats["max_stress_MPa"]["mean"], pop.results[0]["n_balls"] - 1)
    (s1, n1), (s2, n2) = out["5 mm"], out["20 mm"]
    expected = (n1 / n2) ** (1 / m)
    assert abs((s2 / s1) / expected - 1) < 0.05
    assert abs((s2 / s1) / (5 / 20) ** (1 / m) - 1) < 0.05


def test_weibull_fit_recovers_known_parameters():
    x = 300.0 * np.random.default_rng(0).weibull(4.0, size=2000)
    w = weibull_fit(x, seed=0, resamples=50)
    assert close(w["modulus_m"], 4.0, rtol=0.06) and close(w["scale_MPa"], 300.0, rtol=0.02)
    assert w["modulus_ci95"][0] < w["modulus_m"] < w["modulus_ci95"][1]


@pytest.mark.parametrize("m, scale, n", [(0.8, 5.0, 40), (3.0, 800.0, 500), (12.0, 1e9, 3000)])
def test_the_weibull_fit_is_the_likelihood_maximum(m, scale, n):
    """``weibull_mle`` puts both partial derivatives of the log-likelihood at zero (the closed forms
    of the Weibull likelihood, location 0), and no other fit (scipy's) has a higher likelihood."""
    from scipy import stats

    from taichi_fibre.population import weibull_mle

    x = scale * np.random.default_rng(n).weibull(m, size=n)
    k, lam = weibull_mle(x)
    z = (x / lam) ** k
    d_k = n / k + np.log(x / lam).sum() - (z * np.log(x / lam)).sum()  # d lnL / d k
    d_lam = (k / lam) * (z.sum() - n)                                 # d lnL / d lambda
    assert abs(d_k) * k <= 1e-9 * n and abs(d_lam) * lam <= 1e-9 * n * k
    c, _, s = stats.weibull_min.fit(x, floc=0)
    assert stats.weibull_min.logpdf(x, k, scale=lam).sum() >= stats.weibull_min.logpdf(x, c, scale=s).sum()


def test_per_bond_strengths_come_from_the_seed():
    base = scenario(fibre={"length": "8 mm"}, bond={"weibull_modulus": 3.0})
    a, b, c = run_batch([base.with_overrides({"seed": 1}), base.with_overrides({"seed": 1}),
                         base.with_overrides({"seed": 2})])
    assert a.max_force_N == b.max_force_N and a.failed_bond == b.failed_bond
    assert a.max_force_N != c.max_force_N


def test_crimp_gives_a_stiffening_polynomial_rise():
    scn = scenario(fibre={"crimp": {"amplitude": "0.2 mm", "wavelength": "5 mm"}})
    r = run_batch([scn])[0]
    assert r.extra["curve_type"] == "polynomial-brittle"
    straight = run_batch([scenario()])[0]
    assert r.extra["curve_type"] != straight.extra["curve_type"] == "linear-brittle"
    # the straightening adds extension before the bonds carry their full load
    c = r.curve
    half = np.argmin(abs(c.force_N - 0.5 * r.max_force_N))
    assert c.extension_mm[half] > 0.5 * r.elongation_mm


@pytest.mark.slow
def test_bundle_fails_gradually_in_steps():
    """The shipped bundle, paced to settle after each break (614 000 steps: minutes)."""
    scn = load_scenario(SCENARIOS / "bundle_retted.yaml")
    r = run_batch([scn])[0]
    assert r.extra["curve_type"] == "gradual"
    assert r.broken_bonds > 7
    c = r.curve
    after = c.force_N[np.argmax(c.force_N):]
    assert after[-1] < 0.1 * r.max_force_N
    # the load did not fall at once: it stayed above 30 % of the peak for a while after the peak
    assert np.sum(after > 0.3 * r.max_force_N) > 3


def test_bundle_carries_k_strands():
    one = run_batch([scenario(fibre={"length": "5 mm", "diameter": "0.1 mm"})])[0]
    three = run_batch([scenario(fibre={"length": "5 mm", "diameter": "0.1 mm", "strands": 3},
                                interface={"modulus": "1e9 Pa", "tensile_strength": "1000 MPa",
                                           "shear_strength": "1000 MPa"})])[0]
    assert three.n_balls == 3 * one.n_balls
    # identical strands side by side: three times the force at the same elongation
    assert close(three.max_force_N, 3 * one.max_force_N, rtol=1e-3)
    assert close(three.elongation_mm, one.elongation_mm, rtol=1e-3)


def test_cli_population(tmp_path):
    out = tmp_path / "p"
    r = runner.invoke(app, ["population", str(SCENARIOS / "population_unretted.yaml"), "--count", "40", "--seed", "3",
                            "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["count"] == 40 and doc["reference"] == "unretted"
    for key in ("mean", "sd", "p5", "p50", "p95"):
        assert doc["stats"]["max_force_N"][key] is not None
    assert set(doc["curve_types"]) == {"linear-brittle", "polynomial-brittle", "gradual"}
    assert "modulus_ci95" in doc["weibull_strength"]
    assert doc["table1"][0]["paper_mean"] == 31.6
    rows = (out / "population.csv").read_text().splitlines()
    assert len(rows) == 41 and "diameter_m" in rows[0]
    for name in ("population.json", "histograms.png", "curves.png"):
        assert (out / name).is_file()
    again = runner.invoke(app, ["population", str(SCENARIOS / "population_unretted.yaml"), "--count", "40",
                                "--seed", "3", "--out", str(tmp_path / "q"), "--json"])
    assert json.loads(again.stdout)["stats"] == doc["stats"]


@pytest.mark.slow
def test_fitted_population_is_the_readme_table(tmp_path):
    """fibre population on the shipped fit (150 fibres, about four minutes): the docs' Table 1 fit (docs/howto/populations.md),
    the targets it meets within 5 % (curve types within 5 points) and those it misses."""
    from taichi_fibre.population import table1_targets

    r = runner.invoke(app, ["population", str(SCENARIOS / "population_fit_unretted.yaml"), "--count", "150",
                            "--out", str(tmp_path / "pop"), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    st, t1 = doc["stats"], table1_targets("unretted")
    readme = {"max_force_N": (33.56, 16.13), "max_stress_MPa": (386.7, 166.9), "elongation_mm": (0.729, 0.506),
              "modulus_cN_per_tex": (1141, 615.8), "work_of_rupture_mJ": (13.95, 13.76)}
    for k, (mean, sd) in readme.items():
        assert close(st[k]["mean"], mean, rtol=2e-3) and close(st[k]["sd"], sd, rtol=2e-3), (k, st[k])
    err = {k: {q: abs(st[k][q] / t1[k][q] - 1) * 100 for q in ("mean", "sd")} for k in t1}
    assert err["max_force_N"]["sd"] <= 5 and err["max_stress_MPa"]["sd"] <= 5 and err["modulus_cN_per_tex"]["mean"] <= 5
    assert err["elongation_mm"]["mean"] > 5  # linear bonds: see docs/howto/populations.md
    assert abs(doc["curve_types"]["gradual"] - 0.20) <= 0.05 and doc["bundles"]["count"] == 27


def test_a_drawn_fibre_that_is_refused_names_its_scenario_and_draw():
    """A twist that a drawn diameter cannot take is refused naming the scenario's file and the drawn value."""
    from taichi_fibre.errors import FibreError
    from taichi_fibre.population import draw
    from taichi_fibre import scenario_from_dict

    scn = scenario_from_dict({
        "name": "pop_tw", "seed": 3,
        "fibre": {"length": "2 mm", "strands": 7, "twist": "40 deg",
                  "diameter": {"distribution": "normal", "mean": "0.1 mm", "sd": "0.03 mm", "min": "0.05 mm"}},
        "ball": {"modulus": "1.25e7 Pa", "stiffness_ratio": 1.0, "friction": 1.0},
        "bond": {"modulus": "1.05e10 Pa", "stiffness_ratio": 1.0, "tensile_strength": "700 MPa",
                 "shear_strength": "700 MPa", "radius_multiplier": 1.0},
        "interface": "none", "test": {"kind": "tensile", "pull_velocity": "2 mm/min", "stop": "first_break"}})
    with pytest.raises(FibreError, match=r"pop_tw.yaml \(a fibre drawn with fibre.diameter = [0-9.]+ mm\): "
                                         r"fibre.twist: .* too much twist"):
        draw(scn, 6, 3, "pop_tw.yaml")
