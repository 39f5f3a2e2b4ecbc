"""The capstan test kind: a flexible fibre slid over a fixed drum follows the capstan law exp(mu theta)."""
import math
from pathlib import Path

import pytest
import yaml

from taichi_fibre.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "scenarios" / "capstan.yaml"


def capstan(mu: float, theta_deg: float, *overrides: str):
    """The shipped capstan scenario at friction mu and wrap angle theta, its fibre the wrap and short tails."""
    over = [f"ball.friction={mu}", f"test.wrap_angle_deg={theta_deg}", *overrides]
    scn = load_scenario(SHIPPED, over)
    wrap = math.radians(theta_deg) * (scn.test.drum_diameter + scn.fibre.diameter) / 2.0
    return load_scenario(SHIPPED, [*over, f"fibre.length={(wrap + 0.5e-3) * 1e3:.6f}mm"])


def check_capstan_law(cases):
    from taichi_fibre.runner import run_batch

    scenarios = [capstan(mu, theta) for mu, theta in cases]
    results = run_batch(scenarios)
    for (mu, theta), scn, r in zip(cases, scenarios, results):
        x = r.extra
        law = math.exp(mu * math.radians(theta))
        assert r.status == "done" and x["sliding"] is True, (mu, theta, r.status, x)
        assert x["capstan_ratio"] == pytest.approx(law, rel=1e-12)
        # the Done-when criterion: within 5 % of exp(mu theta) ...
        assert abs(x["tension_ratio"] / law - 1.0) < 0.05, (mu, theta, x["tension_ratio"], law)
        # ... and within 1 % of the model's own closed form, the fibre's finite thickness
        assert abs(x["tension_ratio"] / x["theory_tension_ratio"] - 1.0) < 0.01, (mu, theta, x)
        # the coefficient a lab would infer, ln(ratio) / theta: mu D_d / (D_d + D) to the ratio's 1 % over theta
        thin = scn.test.drum_diameter / (scn.test.drum_diameter + scn.fibre.diameter)
        assert abs(x["friction_coefficient"] - mu * thin) < 0.01 / math.radians(theta), (mu, theta, x)
        assert x["bending_share"] < 0.01  # a flexible fibre
        rho = (scn.test.drum_diameter + scn.fibre.diameter) / 2.0
        assert x["drum_contacts"] >= 0.95 * math.radians(theta) * rho / scn.fibre.diameter  # the whole wrap on the drum


def test_a_flexible_fibre_slides_over_the_drum_at_exp_mu_theta():
    check_capstan_law([(0.7, 45.0), (0.3, 90.0)])


@pytest.mark.slow
def test_the_capstan_law_holds_from_mu_0_1_to_0_7_and_a_quarter_to_half_a_turn():
    check_capstan_law([(mu, th) for mu in (0.1, 0.4, 0.7) for th in (45.0, 90.0, 180.0)])


def test_a_wrap_of_more_than_half_a_turn_lies_as_a_helix_whose_turns_clear():
    """Over half a turn the tails would cross: the wrap rises along the drum's axis, its turns and tails
    TURN_CLEARANCE fibre diameters apart, every fibre ball on the drum ball's surface or off it."""
    import numpy as np

    from taichi_fibre.kinds.capstan import TURN_CLEARANCE
    from taichi_fibre.loading import prepare

    for theta in (90.0, 270.0, 720.0):
        scn = capstan(0.3, theta, "test.drum_diameter=10mm", "test.hold_force=0.1mN")
        spec, _, _ = prepare(scn)
        d, rc = scn.fibre.diameter, scn.test.drum_diameter / 2.0
        fibre, centre = spec.pos[3:], spec.pos[1]
        gap = np.linalg.norm(fibre - centre, axis=1) - (rc + d / 2.0)
        assert gap.min() > -1e-9 * d  # none inside the drum
        assert (np.abs(gap) < 1e-9 * d).sum() >= 0.9 * math.radians(theta) * (rc + d / 2.0) / d  # the wrap touches
        bonded = {tuple(sorted(b)) for b in (spec.bonds - 3).tolist()}
        far = [(i, j) for i in range(len(fibre)) for j in range(i + 2, len(fibre))]
        dist = min(np.linalg.norm(fibre[i] - fibre[j]) for i, j in far if (i, j) not in bonded)
        assert dist > (TURN_CLEARANCE - 0.25) * d if theta > 180 else dist > 1.9 * d


def test_a_test_that_ends_before_the_wrap_slides_reports_no_ratio(tmp_path):
    """Pulled less than the fibre's elastic travel, the wrap never slides: sliding false, no tension ratio,
    status not_sliding and exit 4 with one line."""
    from typer.testing import CliRunner

    from taichi_fibre.runner import run_batch
    from taichi_fibre_cli.app import app

    [r] = run_batch([capstan(0.7, 45.0, "test.slide_distance=0.0005mm")])
    assert r.status == "not_sliding" and r.extra["sliding"] is False and r.extra["tension_ratio"] is None
    raw = yaml.safe_load(SHIPPED.read_text())
    raw["test"].update(wrap_angle_deg=45, slide_distance="0.0005 mm", drum_diameter="5 mm")
    raw["fibre"]["length"] = "2.5 mm"
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(raw))
    out = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert out.exit_code == 4, out.output
    assert "never slid steadily" in out.output and "Traceback" not in out.output


@pytest.mark.parametrize("test, fibre, field, words", [
    ({"wrap_angle_deg": 0}, {}, "test", "wrap_angle_deg must be above 0 and at most 720"),
    ({"wrap_angle_deg": 800}, {}, "test", "wrap_angle_deg must be above 0 and at most 720"),
    ({"wrap_angle_deg": None}, {}, "test", "needs test.wrap_angle_deg"),
    ({"wrap_angle_deg": 720.0001}, {}, "test", "got 720.0001"),
    ({"wrap_angle_deg": 1e-9}, {}, "test.wrap_angle_deg", "a capstan needs at least 5"),
    ({"hold_force": "1e-12 N"}, {}, "test.pull_velocity", "fewer than solver.min_steps"),
    ({"hold_force": "0 N"}, {}, "test", "positive test.hold_force"),
    ({"hold_force": None}, {}, "test", "positive test.hold_force"),
    ({"drum_diameter": "0.02 mm"}, {}, "test.drum_diameter", "thinner than the fibre"),
    ({"drum_diameter": "0.5 mm", "wrap_angle_deg": 720}, {"length": "40 mm"}, "test.drum_diameter",
     "lies as a helix"),
    ({}, {"length": "5 mm"}, "fibre.length", "too short for a wrap of 180 degrees"),
    ({"drum_friction": -0.1}, {}, "test.drum_friction", "greater than or equal to 0"),
    ({"hold_force": "10 N"}, {}, "test.hold_force", "a linear contact is for overlaps up to 0.05 D"),
    ({}, {"crimp": {"amplitude": "0.02 mm", "wavelength": "1 mm"}}, "fibre.crimp", "straight fibre"),
])
def test_a_capstan_that_cannot_be_laid_is_refused_in_one_line(tmp_path, test, fibre, field, words):
    from conftest import refused_in_one_line

    raw = yaml.safe_load(SHIPPED.read_text())
    raw["test"].update(test)
    raw["test"] = {k: v for k, v in raw["test"].items() if v is not None}
    raw["fibre"].update(fibre)
    refused_in_one_line(tmp_path, raw, field, words)


def test_a_frictionless_drum_passes_the_hold_force_on_and_a_jerky_slide_is_no_result():
    """Friction 0: T_pull = T_hold. Friction 1.5 over a quarter turn: the wrap slides in jerks (the fibre's
    kinetic energy above 1.3 (1/2) M v^2) and the test says it never slid steadily."""
    from taichi_fibre.runner import run_batch

    free, jerky = run_batch([capstan(0.3, 45.0, "test.drum_friction=0"),
                             capstan(0.3, 90.0, "test.drum_friction=1.5", "test.hold_force=0.1mN")])
    assert free.status == "done" and free.extra["tension_ratio"] == pytest.approx(1.0, abs=2e-3)
    assert jerky.status == "not_sliding" and jerky.extra["tension_ratio"] is None
    assert jerky.extra["sliding_kinetic_ratio"] > 1.3


def test_capstan_fields_belong_to_capstan_tests():
    from conftest import scenario
    from taichi_fibre.errors import ScenarioError

    with pytest.raises(ScenarioError, match="wrap_angle_deg belongs to capstan tests"):
        scenario(test={"wrap_angle_deg": 90.0})


def test_the_drum_friction_is_the_pairs_friction():
    """test.drum_friction sets the fibre-on-drum friction above or below the fibre's own."""
    from taichi_fibre.kinds.capstan import drum_pair

    for mu in (0.1, 0.9):
        scn = capstan(0.3, 90.0, f"test.drum_friction={mu}")
        assert drum_pair(scn, scn.fibre.diameter)[2] == mu


def test_the_run_figure_shows_the_ratio_against_the_travel_with_the_law(tmp_path):
    from taichi_fibre import plots
    from taichi_fibre.loading import prepare
    from taichi_fibre.output import write_run
    from taichi_fibre.runner import run_batch

    scn = capstan(0.7, 45.0)
    [r] = run_batch([scn])
    with plots.capture() as figs:
        write_run(tmp_path, r, scn, prepare(scn)[2])
    ax = figs["curve.png"].axes[0]
    lines = {ln.get_label(): ln.get_ydata() for ln in ax.get_lines()}
    law = [y for label, y in lines.items() if label.startswith("capstan law exp(μθ)")]
    assert law and law[0][0] == pytest.approx(math.exp(0.7 * math.pi / 4))
    assert "travel [mm]" in ax.get_xlabel() and "T" in ax.get_ylabel()
    assert (tmp_path / "curve.png").stat().st_size > 0
