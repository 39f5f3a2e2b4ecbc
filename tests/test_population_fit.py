"""The diameter effect, the modulus distribution, populations mixing strands and bundles, and the
population fit to Table 1 with the measured diameter SD held."""
import copy
import json
import math

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS, UNRETTED, close, scenario
from taichi_fibre.population import (FIT_STATS, draw, fit_doc, fit_parameters, fit_population, run_population,
                                     table1_curve_targets, table1_targets)
from taichi_fibre.scenario import load_scenario
from taichi_fibre.specimen import ball_count, build_chain, weibull_size_factor

runner = CliRunner()
M = 4.0
SIZE = {"weibull_modulus": M, "tensile_strength": "1000 MPa", "shear_strength": "1000 MPa",
        "weibull_reference_diameter": "0.34 mm"}


def weakest(scn, seeds) -> np.ndarray:
    """A single strand's first-break stress for each seed: the weakest of its axial bonds (its stress
    is uniform), straight from the drawn strengths."""
    return np.array([build_chain(scn.with_overrides({"seed": s})).axial_strengths().min() for s in seeds])


def test_size_effect_closed_form():
    """Weakest link of N Weibull bonds of scale sigma_0 (d/d_ref)^(-3/m): median
    sigma_0 (d/d_ref)^(-3/m) (ln 2 / N)^(1/m), N = floor(l/d) bonds; with N ~ l/d the median of a
    population of strands of diameter d goes as d^(-2/m) (its volume d^2 l to the -1/m)."""
    medians = {}
    for d in (0.2e-3, 0.5e-3):
        scn = scenario(fibre={"diameter": d}, bond=SIZE)
        n_bonds = ball_count(scn.fibre.length, d) - 1
        closed = 1000e6 * (d / 0.34e-3) ** (-3 / M) * (math.log(2) / n_bonds) ** (1 / M)
        medians[d] = np.median(weakest(scn, range(2000)))
        assert close(medians[d], closed, rtol=0.03), (d, medians[d], closed)
    assert medians[0.5e-3] < medians[0.2e-3]  # thinner is stronger


def test_size_effect_in_a_simulated_population():
    """The simulated first break is the weakest bond's, and the population's median stress follows
    the closed form at two diameters."""
    for d in ("0.2 mm", "0.5 mm"):
        scn = scenario(fibre={"diameter": d}, bond=SIZE)
        pop = run_population(scn, 80, seed=5, fit_weibull=False)
        concrete, _ = draw(scn, 1, 5)
        first = weakest(concrete[0], [concrete[0].seed])[0]
        assert close(pop.results[0]["max_stress_MPa"], first * 1e-6, rtol=0.01)
        dd = scn.fibre.diameter
        n_bonds = ball_count(scn.fibre.length, dd) - 1
        closed = 1000 * (dd / 0.34e-3) ** (-3 / M) * (math.log(2) / n_bonds) ** (1 / M)
        # 80 fibres: the median's standard error is about 4 % for m = 4; 12 % is three of them
        assert close(pop.stats["max_stress_MPa"]["p50"], closed, rtol=0.12), (d, pop.stats["max_stress_MPa"])


def test_size_effect_off_is_bitwise_the_plain_weibull_draw():
    """Without weibull_reference_diameter the strengths are the scale times numpy's Weibull draws from
    the seed, bit for bit; at d_ref = d the factor is exactly 1."""
    plain = scenario(bond={k: v for k, v in SIZE.items() if k != "weibull_reference_diameter"})
    spec = build_chain(plain)
    w = np.random.default_rng(plain.seed).weibull(M, size=ball_count(25e-3, 0.34e-3) - 1)
    assert np.array_equal(spec.bond_prop["tensile_strength"], 1000e6 * w)
    at_ref = build_chain(scenario(bond=SIZE))
    assert np.array_equal(at_ref.bond_prop["tensile_strength"], spec.bond_prop["tensile_strength"])
    assert weibull_size_factor(plain.bond, 0.1e-3) == 1.0


def test_bundle_member_has_the_strength_of_its_measured_diameter():
    """With the size effect, k strands of d / sqrt(k) (the lab's Eq. 1 diameter d from their
    fineness) have the volume of a strand of d, and so its first-break strength distribution."""
    single = scenario(bond=SIZE)
    bundle = scenario(fibre={"diameter": 0.34e-3 / math.sqrt(3), "strands": 3}, bond=SIZE,
                      interface={"modulus": "2e9 Pa", "tensile_strength": "40 MPa", "shear_strength": "40 MPa"})
    a, b = np.median(weakest(single, range(500))), np.median(weakest(bundle, range(500)))
    assert close(a, b, rtol=0.04), (a, b)
    no_size = np.median(weakest(bundle.with_overrides({"bond.weibull_reference_diameter": None}), range(200)))
    assert no_size < 0.8 * a, "without the size effect a bundle's many thinner bonds make it weaker"


def modulus_population():
    return scenario(bond={"modulus": {"distribution": "lognormal", "mean": "1.5e10 Pa", "sd": "0.8e10 Pa"},
                          "weibull_modulus": 3.0})


def test_modulus_distribution_drawn_as_stated_and_measured():
    """A lognormal bond modulus: drawn with its mean and SD, the same from the same seed; each fibre's
    modulus [cN/tex] is its bond modulus over the density (lambda = 1: the bond's section is the
    fibre's), so the population's modulus SD is the distribution's; the fit takes its mean and SD."""
    scn = modulus_population()
    _, drawn = draw(scn, 3000, seed=9)
    e = np.array([d["bond.modulus"] for d in drawn])
    assert close(e.mean(), 1.5e10, rtol=0.03) and close(e.std(), 0.8e10, rtol=0.06)
    assert [d["bond.modulus"] for d in draw(scn, 20, seed=9)[1]] == list(e[:20])
    assert [d["bond.modulus"] for d in draw(scn, 20, seed=10)[1]] != list(e[:20])
    pop = run_population(scn, 30, seed=9, fit_weibull=False)
    specific = np.array([r["modulus_cN_per_tex"] for r in pop.results])
    assert np.allclose(specific, e[:30] / 1480 / 1e4, rtol=0.015)
    assert set(fit_parameters(scn)) == {"bond.weibull_modulus", "bond.tensile_strength", "bond.modulus.mean",
                                        "bond.modulus.sd"}


MIX = {"interface": {"modulus": "2e9 Pa", "tensile_strength": "40 MPa", "shear_strength": "40 MPa"},
       "population": {"bundle_fraction": 0.3, "bundle_strands": 3}}


def mixed(fraction=0.3):
    scn = load_scenario(SCENARIOS / "population_unretted.yaml")
    return scn.with_overrides({**MIX, "population": {**MIX["population"], "bundle_fraction": fraction}})


def test_mixed_population_proportion():
    """Each fibre is a bundle with probability bundle_fraction (binomial, 4 SE); a bundle member's
    strands have d / sqrt(k) of the measured (drawn) diameter d; a larger fraction turns more of the
    same fibres into bundles; the same seed gives the same population."""
    n = 3000
    scns, drawn = draw(mixed(), n, seed=2)
    k = np.array([d["strands"] for d in drawn])
    share = (k > 1).mean()
    assert abs(share - 0.3) < 4 * math.sqrt(0.3 * 0.7 / n), share
    for s, d in zip(scns[:200], drawn[:200]):
        assert s.fibre.strands == d["strands"] and s.population is None
        assert close(s.fibre.diameter * math.sqrt(s.fibre.strands), d["measured_diameter"], rtol=1e-12)
    measured = np.array([d["measured_diameter"] for d in drawn])
    assert close(measured.mean(), 0.34e-3, rtol=0.02) and close(measured.std(), 0.071e-3, rtol=0.06)
    more = np.array([d["strands"] for d in draw(mixed(0.6), n, seed=2)[1]])
    assert np.all(more[k > 1] > 1) and (more > 1).mean() > share
    assert draw(mixed(), 50, seed=2)[1] == drawn[:50]
    assert np.all(np.array([d["strands"] for d in draw(mixed(0.0), 200, seed=2)[1]]) == 1)


def test_fit_holds_the_measured_diameter_sd():
    """A small fit: the diameter distribution is not a fitted parameter, the fitted population's
    diameters are the base's draws (same mean and SD), every targeted statistic is reported with
    whether it met 5 % (curve types 5 points), and the document says so."""
    base = load_scenario(SCENARIOS / "population_unretted.yaml").with_overrides(
        {"bond.weibull_reference_diameter": 0.34e-3, "bond.weibull_modulus": 2.5, "bond.tensile_strength": 2.2e9,
         "bond.shear_strength": 2.2e9})
    fit = fit_population(base, table1_targets("unretted"), count=12, seed=3, max_evaluations=6,
                         curve_targets=table1_curve_targets("unretted"))
    assert not any("diameter" in p for p in fit.parameters)
    plain = run_population(base, 12, seed=3, fit_weibull=False)
    assert fit.statistics["diameter_mm"] == plain.stats["diameter_mm"]
    assert set(fit.simulated) == set(FIT_STATS) == {"max_force_N", "max_stress_MPa", "elongation_mm",
                                                    "modulus_cN_per_tex"}
    doc = fit_doc(fit)
    assert doc["target_percent"] == 5.0 and doc["target_points"] == 5.0
    assert set(doc["targets_met"]) == set(FIT_STATS) | {"curve_types"}
    assert set(doc["curve_type_targets"]) == {"brittle", "gradual"}
    assert doc["within_targets"] == (not doc["missed"])
    # a single-strand population never fails gradually: Table 1's 20 % gradual is missed, and said
    assert doc["curve_types_simulated"]["gradual"] == 0.0 and not doc["targets_met"]["curve_types"]["gradual"]
    assert any(m.startswith("gradual") for m in doc["missed"])


def test_cli_population_fit_missed_targets_exit_4(tmp_path):
    r = runner.invoke(app, ["calibrate", str(SCENARIOS / "population_unretted.yaml"), "--population", "--count", "10",
                            "--max-evaluations", "5", "--out", str(tmp_path / "fit"), "--json"])
    assert r.exit_code == 4, r.output
    doc = json.loads(r.stdout)
    assert doc["within_targets"] is False and doc["missed"]
    assert "missed" in r.stderr and "gradual" in r.stderr
    assert (tmp_path / "fit" / "calibration.json").exists()


@pytest.mark.slow
def test_mixed_fit_outer_step_sets_the_bundle_fraction():
    """The outer step: the bundle fraction solves p g_b + (1 - p) g_s = Table 1's gradual share,
    g_b measured on a sample of bundles; the reported population is mixed (a minute or two)."""
    base = load_scenario(SCENARIOS / "population_fit_unretted.yaml")
    fit = fit_population(base, table1_targets("unretted"), count=10, seed=1, max_evaluations=5,
                         curve_targets=table1_curve_targets("unretted"), bundle_sample=3)
    b = fit.bundles
    g_b, g_s = b["gradual_share_of_bundles"], b["gradual_share_of_strands"]
    assert g_s == 0.0 and g_b > 0.5
    assert close(b["bundle_fraction"], min(1.0, 0.2 / g_b), rtol=1e-12)
    assert fit.parameters["population.bundle_fraction"] == b["bundle_fraction"]
    _, drawn = draw(base.with_overrides({"population.bundle_fraction": b["bundle_fraction"]}), 10, 1)
    assert fit.curve_simulated["gradual"] <= sum(d["strands"] > 1 for d in drawn) / 10


# ---- bad input: one line naming the file and the field, exit 2, nothing written
def doc_with(edit):
    raw = copy.deepcopy(UNRETTED)
    raw["bond"].update({"weibull_modulus": 3.0})
    raw["fibre"]["diameter"] = {"distribution": "normal", "mean": "0.34 mm", "sd": "0.071 mm"}
    edit(raw)
    return raw


def _bond(**kv):
    return lambda raw: raw["bond"].update(kv)


def _mix(population, interface=True):
    def edit(raw):
        raw["population"] = population
        if interface:
            raw["interface"] = dict(MIX["interface"])
    return edit


BAD = [
    ("reference-diameter-unitless", _bond(weibull_reference_diameter=0.34), "bond.weibull_reference_diameter"),
    ("reference-diameter-zero", _bond(weibull_reference_diameter="0 mm"), "bond.weibull_reference_diameter"),
    ("reference-diameter-unit", _bond(weibull_reference_diameter="0.34 MPa"), "bond.weibull_reference_diameter"),
    ("reference-diameter-no-weibull", _bond(weibull_reference_diameter="0.34 mm", weibull_modulus=None),
     "weibull_reference_diameter needs weibull_modulus"),
    ("fraction-over-one", _mix({"bundle_fraction": 1.5}), "population.bundle_fraction"),
    ("fraction-negative", _mix({"bundle_fraction": -0.1}), "population.bundle_fraction"),
    ("fraction-word", _mix({"bundle_fraction": "some"}), "population.bundle_fraction"),
    ("fraction-missing", _mix({"bundle_strands": 3}), "population.bundle_fraction: required field is missing"),
    ("strands-one", _mix({"bundle_fraction": 0.2, "bundle_strands": 1}), "population.bundle_strands"),
    ("strands-too-many", _mix({"bundle_fraction": 0.2, "bundle_strands": 20}), "population.bundle_strands"),
    ("strands-fraction", _mix({"bundle_fraction": 0.2, "bundle_strands": 2.5}), "population.bundle_strands"),
    ("mix-unknown-key", _mix({"bundle_fraction": 0.2, "bundle_strand": 2}),
     "population.bundle_strand: unknown key (did you mean 'bundle_strands'?)"),
    ("mix-without-interface", _mix({"bundle_fraction": 0.2}, interface=False), "needs an interface: block"),
    ("mix-of-bundles", lambda raw: (_mix({"bundle_fraction": 0.2})(raw), raw["fibre"].update(strands=2)),
     "fibre.strands must be 1"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_new_fields_one_line_exit_2(case, tmp_path):
    _, edit, expected = case
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc_with(edit)))
    out = tmp_path / "out"
    r = runner.invoke(app, ["population", str(path), "--count", "10", "--out", str(out)])
    assert r.exit_code == 2, r.output
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and str(path) in lines[0] and expected in lines[0], r.stderr
    assert "Traceback" not in r.output and not out.exists()


@pytest.mark.parametrize("modulus,why", [
    ({"distribution": "values", "values": ["1e10 Pa", "2e10 Pa"]}, "not measured values"),
    ({"distribution": "lognormal", "mean": "1.7e10 Pa", "sd": "0 Pa"}, "not sd 0"),
])
def test_population_fit_refuses_a_modulus_it_cannot_fit(modulus, why, tmp_path):
    path = tmp_path / "values.yaml"
    path.write_text(yaml.safe_dump(doc_with(_bond(modulus=modulus))))
    r = runner.invoke(app, ["calibrate", str(path), "--population", "--reference", "unretted", "--count", "10",
                            "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and f"{path}: bond.modulus: a population fit needs" in lines[0], r.stderr
    assert why in lines[0] and not (tmp_path / "o").exists()
