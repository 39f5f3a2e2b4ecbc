"""Every figure the commands write, looked at through matplotlib's objects: axis labels with
display names and units, the reference values drawn where they belong, nothing hidden by
a legend, no maximum claimed by an unfinished test."""
import copy
import math
import re

import numpy as np
import pytest
from matplotlib.container import ErrorbarContainer
from matplotlib.patches import Rectangle

from conftest import SCENARIOS, scenario
from taichi_fibre import calibration as calibration_module
from taichi_fibre import lab as measure_module
from taichi_fibre import output, plots, style
from taichi_fibre import population as population_module
from taichi_fibre import reproduction as reproduce_module
from taichi_fibre import sweep as sweep_module
from taichi_fibre.reference import sadek2014
from taichi_fibre.results import unfinished
from taichi_fibre.runner import plan_of, run_batch
from taichi_fibre.scenario import load_scenario

REF = sadek2014()
T1 = REF["table1_measured"]


@pytest.fixture(autouse=True)
def png():
    plots.FORMAT = "png"
    yield
    plots.FORMAT = "png"


# ------------------------------------------------------------------ helpers
def texts(fig) -> list[str]:
    """Every piece of text a reader sees: titles, axis labels (secondary axes too), legend entries."""
    out = [t.get_text() for t in fig.texts]
    out.append(fig.get_suptitle())
    for leg in fig.legends:
        out += [t.get_text() for t in leg.get_texts()]
    for ax in fig.axes:
        for a in [ax, *ax.child_axes]:
            out += [getattr(a, "get_title", str)(), a.get_xlabel(), a.get_ylabel()]
            out += [t.get_text() for t in a.texts]
            if a.get_legend() is not None:
                out += [t.get_text() for t in a.get_legend().get_texts()]
    return [t for t in out if t]


def assert_readable_labels(fig, names=()):
    """No raw result key (snake_case), no '[SI]', every axis of data labelled; ``names``
    (scenario names, chosen by the user) may be snake_case."""
    for t in texts(fig):
        plain = re.sub(r"\$[^$]*\$", "", t)  # mathtext symbols ($\bar{E}_c$) may use underscores
        for n in names:
            plain = plain.replace(n, "")
        assert "[SI]" not in plain, t
        assert not re.search(r"[A-Za-z]_[A-Za-z]", plain), f"raw key in {t!r}"
    for ax in fig.axes:
        if ax.get_visible() and (ax.lines or ax.patches or ax.collections or ax.images) and ax.get_label() != "<colorbar>":
            shared = ax.get_shared_x_axes().get_siblings(ax)  # stacked panels: the bottom one says it
            assert any(a.get_xlabel() for a in shared), f"no x label on {ax.get_title()!r}"


def line(ax, label_part):
    found = [ln for ln in ax.get_lines() if label_part in ln.get_label()]
    assert found, f"no line labelled {label_part!r} among {[ln.get_label() for ln in ax.get_lines()]}"
    return found[0]


def overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def assert_legend_outside(fig):
    """The legends sit outside every axes (so they cover no data)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        assert ax.get_legend() is None, "a legend inside the axes"
    for leg in fig.legends:
        box = leg.get_window_extent(renderer)
        for ax in fig.axes:
            if ax.get_visible():
                assert not overlaps(box, ax.get_window_extent(renderer)), "the legend overlaps an axes"


def secondary(ax, axis):
    """The label of a secondary axis ('x' on top, 'y' on the right)."""
    labels = [(c.get_xlabel() if axis == "x" else c.get_ylabel()) for c in ax.child_axes]
    labels = [lab for lab in labels if lab]
    assert labels, f"no secondary {axis} axis"
    return labels[0]


def run_one(scn):
    return run_batch([scn], ["<test>"])[0]


# ------------------------------------------------------------------ the style module
def test_style_names_every_result_key_with_its_unit():
    r = run_one(scenario(fibre={"length": "8 mm"}))
    for key in r.as_dict():
        lab = style.label(key)
        assert "_" not in lab, (key, lab)
        for suffix, unit in (("_m_per_s", "[m/s]"), ("_mm_per_min", "[mm/min]"), ("_cN_per_tex", "[cN/tex]"),
                             ("_mm", "[mm]"), ("_N", "[N]"), ("_MPa", "[MPa]"), ("_percent", "[%]"), ("_mJ", "[mJ]"),
                             ("_GPa", "[GPa]"), ("_s", "[s]")):
            if key.endswith(suffix):
                assert lab.endswith(unit), (key, lab)
                break
    assert style.label("max_force_N") == "maximum load [N]"
    assert style.label("some_new_value_mJ") == "some new value [mJ]"
    assert style.parameter_label("bond.modulus").endswith("[GPa]")
    assert style.parameter("bond.tensile_strength")[1:] == ("MPa", 1e-6)
    assert style.parameter("interface.radius_multiplier")[1] == ""          # a plain number
    assert style.parameter("ball.modulus")[1:] == ("MPa", 1e-6)


def test_flat_rule():
    assert style.flat_limits([1.053, 1.052, 1.044, 1.053]) == pytest.approx((1.0505 * 0.9, 1.0505 * 1.1), rel=1e-3)
    assert style.flat_limits([0.69, 1.05, 1.40]) is None
    assert style.spread_percent([1.0, 1.01]) == pytest.approx(0.995, rel=1e-3)
    assert style.number(-0.0170) == "\u22120.017"


# ------------------------------------------------------------------ curve.png
@pytest.fixture(scope="module")
def unretted_run():
    scn = load_scenario(SCENARIOS / "unretted.yaml")
    return scn, run_one(scn), plan_of(scn, "<test>")


def test_curve_stress_force_maximum_and_table1(unretted_run, tmp_path):
    scn, r, plan = unretted_run
    with plots.capture() as figs:
        output.write_run(tmp_path, r, scn, plan)
    assert (tmp_path / "curve.png").stat().st_size > 10_000
    fig = figs["curve.png"]
    ax = fig.axes[0]
    assert ax.get_xlabel() == "extension [mm]" and ax.get_ylabel() == "stress [MPa]"
    assert secondary(ax, "y") == "load [N]" and secondary(ax, "x").endswith("[%]")
    sim = line(ax, "pulled ball")
    assert np.allclose(sim.get_ydata(), r.curve.stress_MPa)
    peak = line(ax, "maximum")
    assert peak.get_marker() == "v"
    assert peak.get_xdata()[0] == pytest.approx(r.elongation_mm) and peak.get_ydata()[0] == pytest.approx(r.max_stress_MPa)
    note = [t for t in ax.texts if t.get_text().startswith("maximum")][0].get_text()
    assert f"{r.max_stress_MPa:.3g} MPa" in note and f"{r.max_force_N:.3g} N" in note and f"{r.elongation_mm:.3g} mm" in note
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 <= r.elongation_mm <= x1 and y0 <= r.max_stress_MPa < y1  # inside the axes
    fig.canvas.draw()
    box = [t for t in ax.texts if t.get_text().startswith("maximum")][0].get_window_extent()
    assert overlaps(box, ax.get_window_extent()) and box.y1 <= ax.get_window_extent().y1  # the label is inside too
    # Table 1: mean +- SD of elongation and maximum stress, as an error-bar cross
    cross = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(cross) == 1 and "Table 1" in cross[0].get_label()
    data = cross[0].lines[0]
    e, s = T1["unretted"]["elongation_mm"], T1["unretted"]["max_stress_MPa"]
    assert data.get_xdata()[0] == e["mean"] and data.get_ydata()[0] == s["mean"]
    assert ax.get_ylim()[1] >= s["mean"] + s["sd"] and ax.get_xlim()[1] >= e["mean"] + e["sd"]
    assert_legend_outside(fig)
    assert_readable_labels(fig)


def test_curve_of_an_unfinished_test_claims_no_maximum(unretted_run):
    _, r, _ = unretted_run
    cut = unfinished(copy.deepcopy(r))
    cut.status = "max_steps"
    fig = plots.curve_figure(cut)
    ax = fig.axes[0]
    assert not [ln for ln in ax.get_lines() if "maximum" in ln.get_label()]
    assert not [t for t in ax.texts if t.get_text().startswith("maximum")]
    assert "unfinished (ended at the step cap before its stop rule)" in ax.get_title()
    assert_readable_labels(fig)


def test_curve_with_measured_curves_is_in_newtons(unretted_run):
    from taichi_fibre.lab import Curve

    _, r, _ = unretted_run
    e = np.linspace(0, 0.8e-3, 50)
    measured = {"u1": Curve(e, 30 * e / 0.8e-3), "u2": Curve(e, 25 * e / 0.8e-3)}
    fig = plots.curve_figure(r, measured=measured)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "load [N]" and secondary(ax, "y") == "stress [MPa]"
    assert len([ln for ln in ax.get_lines() if ln.get_color() == style.MEASURED]) == 2
    assert line(ax, "maximum").get_ydata()[0] == pytest.approx(r.max_force_N)
    cross = [c for c in ax.containers if isinstance(c, ErrorbarContainer)][0].lines[0]
    assert cross.get_ydata()[0] == T1["unretted"]["max_load_N"]["mean"]
    assert_legend_outside(fig)


def test_curve_without_a_paper_fibre_has_no_reference():
    r = run_one(scenario(name="flax", fibre={"length": "8 mm"}))
    fig = plots.curve_figure(r)
    assert not [c for c in fig.axes[0].containers if isinstance(c, ErrorbarContainer)]


# ------------------------------------------------------------------ fibre reproduce
@pytest.fixture(scope="module")
def reproduction():
    from taichi_fibre.reproduction import reproduce

    return reproduce()


def test_reproduce_figures_beside_the_paper(reproduction, tmp_path):
    rep = reproduction
    with plots.capture() as figs:
        reproduce_module.write_reproduction(tmp_path, rep)
    assert set(figs) == {"table3_unretted.png", "table3_retted.png", "fig8a.png", "fig8b.png"}
    for fibre in ("unretted", "retted"):
        t3 = REF["table3_calibration"][fibre]
        fig = figs[f"table3_{fibre}.png"]
        top, bottom = fig.axes[:2]
        assert bottom.get_xlabel() == style.parameter_label("bond.modulus") and "[GPa]" in bottom.get_xlabel()
        paper = line(top, "Table 3")
        assert list(paper.get_ydata()) == [row[1] for row in t3["rows"]]
        assert np.allclose(paper.get_xdata(), [row[0] * 1e-9 for row in t3["rows"]])
        assert np.allclose(line(top, "ours").get_ydata(), rep.series[f"table3_{fibre}"]["ours"])
        target = line(top, "measured elongation")
        assert set(target.get_ydata()) == {t3["measured_elongation_mm"]}
        assert line(top, "selected").get_xdata()[0] == pytest.approx(t3["selected_E_bar_Pa"] * 1e-9)
        bars = [p.get_height() for p in bottom.patches if isinstance(p, Rectangle)]
        assert sorted(round(b, 2) for b in bars[:5]) == sorted(row[2] for row in t3["rows"])  # the paper's RE
        assert_legend_outside(fig)
        assert_readable_labels(fig)
    a = figs["fig8a.png"].axes[0]
    assert a.get_xlabel() == "fibre length $l$ [mm]" and a.get_ylabel() == "elongation [mm]"
    ends = line(a, "0.69 mm at 20 mm")
    assert list(ends.get_ydata()) == REF["figure8_sweeps"]["length_sweep"]["elongation_range_mm"]
    assert np.allclose(line(a, "ours, mean strain").get_ydata(), rep.series["fig8a"]["ours"])
    b = figs["fig8b.png"].axes[0]
    e = np.array(rep.series["fig8b"]["ours"])
    spread = (e.max() - e.min()) / e.mean() * 100
    assert spread < style.FLAT_PERCENT
    assert f"flat within {spread:.2g} %" in b.get_title()
    lo, hi = b.get_ylim()
    assert hi - lo >= 0.18 * e.mean()  # the range is the mean +- 10 %, not the rounding noise
    assert lo < e.min() and hi > e.max()
    report = (tmp_path / "report.md").read_text()
    assert "(fig8a.png)" in report and f"flat within {spread:.2g} %" in report
    for name in ("fig8a", "fig8b", "table3_unretted", "table3_retted"):
        assert_readable_labels(figs[f"{name}.png"])


def test_report_links_the_plot_format(reproduction, tmp_path):
    plots.FORMAT = "svg"
    reproduce_module.write_reproduction(tmp_path, reproduction)
    report = (tmp_path / "report.md").read_text()
    for name in ("table3_unretted", "table3_retted", "fig8a", "fig8b"):
        assert f"({name}.svg)" in report and (tmp_path / f"{name}.svg").is_file()
    assert ".png" not in report


def test_a_trend_keeps_its_data_range(reproduction):
    s = reproduction.series["fig8b"]
    trend = {**s, "ours": [0.7, 0.9, 1.1, 1.3, 1.5]}
    ax = plots.fig8b_figure(trend).axes[0]
    assert "flat" not in ax.get_title() and ax.get_ylim()[1] - ax.get_ylim()[0] < 1.2


# ------------------------------------------------------------------ calibration.png
def test_calibration_in_display_units(tmp_path):
    from taichi_fibre import calibration as C

    base = load_scenario(SCENARIOS / "calibrate_unretted.yaml").with_overrides({"fibre.length": 0.01})
    grid = [9.0e9, 1.02e10, 1.1e10]
    cal = C.grid(base, "bond.modulus", grid, 0.35e-3, 358e6)
    with plots.capture() as figs:
        calibration_module.write_calibration(tmp_path, cal, base)
    fig = figs["calibration.png"]
    names = [base.name]
    top, bottom = fig.axes[:2]
    assert bottom.get_xlabel() == "bond modulus $\\bar{E}_c$ [GPa]"
    pts = line(top, "simulated")
    assert np.allclose(pts.get_xdata(), np.array(grid) * 1e-9)
    assert np.allclose(pts.get_ydata(), [r.simulated_elongation_m * 1e3 for r in cal.rows])
    assert all(v == pytest.approx(0.35) for v in line(top, "measured elongation").get_ydata())
    chosen = line(top, "chosen")
    assert chosen.get_xdata()[0] == pytest.approx(cal.best.values["bond.modulus"] * 1e-9)
    assert "GPa" in chosen.get_label()
    assert bottom.get_ylabel().startswith("relative error")
    assert_legend_outside(fig)
    assert_readable_labels(fig, names)


def test_two_target_calibration_shows_both_parameters():
    from taichi_fibre.calibration import Calibration, Row

    rows = [Row({"bond.modulus": m, "bond.tensile_strength": s}, 0.88e-3 * 1.02e10 / m, s * 0.99,
                abs(1.02e10 / m - 1) * 100, abs(s * 0.99 / 358e6 - 1) * 100)
            for m in (5e9, 1.02e10, 2e10) for s in (200e6, 362e6, 700e6)]
    best = rows[4]
    cal = Calibration(["bond.modulus", "bond.tensile_strength"], 0.88e-3, 358e6, "solve", rows, [rows], best, 0.1)
    fig = plots.calibration_figure(cal, "two")
    plane, elong, stress = fig.axes[:3]
    assert plane.get_xlabel().endswith("[GPa]") and plane.get_ylabel().endswith("[MPa]")
    assert "bond modulus" in plane.get_xlabel() and "tensile strength" in plane.get_ylabel()
    star = line(plane, "chosen")
    assert (star.get_xdata()[0], star.get_ydata()[0]) == pytest.approx((10.2, 362.0))
    assert all(v == pytest.approx(0.88) for v in line(elong, "measured elongation").get_ydata())
    assert all(v == pytest.approx(358.0) for v in stress.get_lines()[1].get_ydata())
    assert stress.get_xlabel().endswith("[MPa]") and stress.get_ylabel() == "maximum stress [MPa]"
    assert_legend_outside(fig)
    assert_readable_labels(fig)


# ------------------------------------------------------------------ fibre population
@pytest.fixture(scope="module")
def population():
    from taichi_fibre.population import run_population

    scn = load_scenario(SCENARIOS / "population_unretted.yaml").with_overrides(
        {"fibre.crimp": {"amplitude": 0.2e-3, "wavelength": 5e-3}, "fibre.length": 0.012})
    return run_population(scn, 24, seed=2, reference="unretted")


def test_population_figures(population, tmp_path):
    from taichi_fibre.population import TABLE1_KEYS

    pop = population
    with plots.capture() as figs:
        population_module.write_population(tmp_path, pop)
    assert set(figs) == {"histograms.png", "weibull.png", "curves.png"}
    # histograms: Table 1 mean and mean +- SD in every panel with a Table 1 property
    hist = figs["histograms.png"]
    panels = [ax for ax in hist.axes if ax.get_visible()]
    assert [ax.get_xlabel() for ax in panels] == [style.label(k) for k in plots.POPULATION_KEYS]
    for ax, key in zip(panels, plots.POPULATION_KEYS):
        ref = T1["unretted"][TABLE1_KEYS[key]]
        mean = line(ax, "Table 1 mean")
        assert set(mean.get_xdata()) == {ref["mean"]}
        band = [p for p in ax.patches if "mean ± SD" in p.get_label()][0]
        x = [band.get_x(), band.get_x() + band.get_width()] if isinstance(band, Rectangle) else band.get_xy()[:, 0]
        assert min(x) == pytest.approx(ref["mean"] - ref["sd"]) and max(x) == pytest.approx(ref["mean"] + ref["sd"])
        ours = [r[key] for r in pop.results if r.get(key) is not None]
        assert all(v == pytest.approx(np.mean(ours)) for v in line(ax, "mean of the virtual").get_xdata())
    assert_legend_outside(hist)
    assert_readable_labels(hist, [pop.scenario.name])
    # Weibull plot: ln(-ln(1 - F)) against ln sigma, with the fit of pop.weibull
    w = figs["weibull.png"].axes[0]
    assert w.get_ylabel().startswith("ln(−ln(1 − F))") and w.get_xlabel().startswith("ln(σ / 1 MPa)")
    assert secondary(w, "x") == "maximum stress [MPa]" and secondary(w, "y") == "F [%]"
    pts = line(w, "virtual fibres")
    s = np.sort([r["max_stress_MPa"] for r in pop.results])
    assert np.allclose(pts.get_xdata(), np.log(s))
    n = len(s)
    assert np.allclose(pts.get_ydata(), np.log(-np.log(1 - (np.arange(1, n + 1) - 0.3) / (n + 0.4))))
    fit = line(w, "maximum-likelihood fit")
    slope = np.polyfit(fit.get_xdata(), fit.get_ydata(), 1)[0]
    assert slope == pytest.approx(pop.weibull["modulus_m"])
    assert f"m = {pop.weibull['modulus_m']:.3g}" in fit.get_label()
    assert_readable_labels(figs["weibull.png"], [pop.scenario.name])
    # curve types: panels (a), (b), (c) like Figure 4, each curve in its fibre's panel, maxima marked
    ct = figs["curves.png"]
    axes = ct.axes[:3]
    assert [ax.get_title()[:3] for ax in axes] == ["(a)", "(b)", "(c)"]
    types = [r["curve_type"] for r in pop.results[: len(pop.sample_curves)]]  # not resumed: curve j is fibre j's
    for ax, kind in zip(axes, ("linear-brittle", "polynomial-brittle", "gradual")):
        assert kind in ax.get_title() and ax.get_xlabel() == "extension [mm]"
        curves = [ln for ln in ax.get_lines() if ln.get_marker() in ("None", "", None)]
        marks = [ln for ln in ax.get_lines() if ln.get_marker() == "v"]
        assert len(curves) == types.count(kind) == len(marks)
        for c, m in zip(curves, marks):
            assert m.get_ydata()[0] == pytest.approx(np.max(c.get_ydata()))
    assert types.count("linear-brittle") and types.count("polynomial-brittle")  # both panels drawn from data
    assert "80%" in ct.get_suptitle()  # the paper's share of brittle curves
    assert axes[0].get_ylabel() == "load [N]"
    assert_legend_outside(ct)
    assert_readable_labels(ct, [pop.scenario.name])


def test_curve_pairing_survives_a_reordering(population):
    import dataclasses

    pop = dataclasses.replace(population, sample_curves=list(reversed(population.sample_curves)))
    typed = plots.typed_sample_curves(pop)
    expect = [r["curve_type"] for r in population.results[: len(population.sample_curves)]][::-1]
    assert [t for _, t in typed] == expect


# ------------------------------------------------------------------ fibre sweep
def test_sweep_one_parameter_and_heat_maps(tmp_path):
    from taichi_fibre.sweep import run_sweep

    base = scenario(fibre={"length": "8 mm"})
    one = run_sweep(base, [("fibre.length", ["6 mm", "8 mm", "10 mm"])], outputs=["elongation_mm", "max_force_N"])
    with plots.capture() as figs:
        sweep_module.write_sweep(tmp_path / "one", one, base)
    ax = figs["sweep_elongation_mm.png"].axes[0]
    assert ax.get_xlabel() == "fibre length $l$ [mm]" and ax.get_ylabel() == "elongation [mm]"
    assert np.allclose(line(ax, "simulated").get_xdata(), [6, 8, 10])
    assert "mm/mm" in line(ax, "least squares").get_label()
    flat = figs["sweep_max_force_N.png"].axes[0]
    assert "flat within" in flat.get_title() and flat.get_ylabel() == "maximum load [N]"
    two = run_sweep(base, [("fibre.length", ["6 mm", "8 mm"]), ("bond.modulus", ["9e9", "1.02e10", "1.1e10"])],
                    outputs=["elongation_mm", "max_force_N"])
    plots.FORMAT = "svg"
    with plots.capture() as figs:
        sweep_module.write_sweep(tmp_path / "two", two, base)
    assert set(figs) == {"sweep_elongation_mm.svg", "sweep_max_force_N.svg"}
    assert (tmp_path / "two" / "sweep_elongation_mm.svg").is_file()
    fig = figs["sweep_elongation_mm.svg"]
    ax = fig.axes[0]
    assert ax.get_xlabel() == "fibre length $l$ [mm]" and ax.get_ylabel() == "bond modulus $\\bar{E}_c$ [GPa]"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["6", "8"]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["9", "10.2", "11"]
    z = ax.images[0].get_array()
    assert z.shape == (3, 2)
    for pt, r in zip(two.points, two.results):
        i = [9e9, 1.02e10, 1.1e10].index(pt.params["bond.modulus"])
        j = [6e-3, 8e-3].index(pt.params["fibre.length"])
        assert z[i, j] == pytest.approx(r.elongation_mm)
    assert fig.axes[1].get_ylabel() == "elongation [mm]"  # the colour bar
    assert "flat within" in figs["sweep_max_force_N.svg"].axes[0].get_title()
    for f in figs.values():
        assert_readable_labels(f)


# ------------------------------------------------------------------ fibre measure
def test_measured_curves_with_maxima_and_group_means(tmp_path):
    from taichi_fibre import lab as M

    lines = ["id,group,mass (mg),length (mm)"]
    for i, (group, tex, f_max, e_max) in enumerate([("unretted", 139, 30, 0.8), ("unretted", 139, 34, 0.9),
                                                    ("retted", 107, 24, 0.7)]):
        lines.append(f"s{i},{group},{tex * 45e-3:.6g},45")
        e = np.append(np.linspace(0, e_max, 40), e_max * 1.001)
        f = np.append(f_max * e[:-1] / e_max, 0.0)
        (tmp_path / f"s{i}.csv").write_text("extension (mm),load (N)\n" + "".join(f"{a},{b}\n" for a, b in zip(e, f)))
    (tmp_path / "samples.csv").write_text("\n".join(lines) + "\n")
    m = M.measure(tmp_path / "samples.csv")
    with plots.capture() as figs:
        measure_module.write_measurement(tmp_path / "out", m)
    fig = figs["curves.png"]
    ax = fig.axes[0]
    assert ax.get_xlabel() == "extension [mm]" and ax.get_ylabel() == "load [N]"
    marks = sorted(ln.get_ydata()[0] for ln in ax.get_lines() if ln.get_marker() == "v")
    assert marks == pytest.approx([24, 30, 34])
    means = {c.get_label().split(":")[0]: c.lines[0].get_ydata()[0] for c in ax.containers}
    assert means == pytest.approx({"unretted": 32.0, "retted": 24.0})
    assert_legend_outside(fig)
    assert_readable_labels(fig)


def test_every_saved_figure_is_captured_and_written(unretted_run, tmp_path):
    scn, r, plan = unretted_run
    plots.FORMAT = "pdf"
    with plots.capture() as figs:
        output.write_run(tmp_path, r, scn, plan)
    assert list(figs) == ["curve.pdf"] and (tmp_path / "curve.pdf").read_bytes()[:4] == b"%PDF"
    assert not list(tmp_path.glob(".*tmp*"))
    assert math.isfinite(r.max_force_N)



# ------------------------------------------------------------------ what each figure carries of the physics
def test_a_brittle_curve_drops_to_zero_at_its_failure_and_its_title_names_the_type(unretted_run):
    """Figure 4a / 7: the curve of a test stopped at its first break falls to zero at the break (a single
    strand carries nothing once broken), after its maximum; the title names the curve type."""
    _, r, _ = unretted_run
    fig = plots.curve_figure(r)
    ax = fig.axes[0]
    drop = line(ax, "drops to zero")
    x, y = drop.get_xdata(), drop.get_ydata()
    assert y[-1] == 0.0 and x[-1] == pytest.approx(r.extension_at_break_mm) and x[-1] >= r.elongation_mm
    assert y[0] == pytest.approx(r.curve.stress_MPa[-1])
    assert "curve type (a): linear curve and sudden failure" in ax.get_title()


def test_a_gradual_curve_draws_no_drop_and_says_where_it_stopped(unretted_run):
    _, r, _ = unretted_run
    r = copy.deepcopy(r)
    r.extra["curve_type"] = "gradual"
    fig = plots.curve_figure(r)
    ax = fig.axes[0]
    assert not [ln for ln in ax.get_lines() if "drops to zero" in ln.get_label()]
    assert "curve type (c): gradual failure" in ax.get_title() and "stopped at its first break" in ax.get_title()


def test_a_cyclic_curve_shows_each_cycle_in_its_own_colour_and_in_time():
    scn = load_scenario(SCENARIOS / "cyclic_unretted.yaml", ["fibre.length=5 mm", "test.cycle_extensions=[0.04 mm, 0.08 mm]"])
    r = run_one(scn)
    fig = plots.curve_figure(r)
    ax, when = fig.axes[0], [a for a in fig.axes if a.get_xlabel() == "simulated time [s]"][0]
    cycles = [ln for ln in ax.get_lines() if ln.get_label().startswith("cycle ")]
    turns = len(r.extra["cycles"])
    assert len(cycles) == turns + 1  # the last loading runs to the break
    runs = [ln for ln in ax.get_lines() if ln.get_linestyle() in ("-", "--") and len(ln.get_xdata()) > 1
            and "drops" not in ln.get_label()]
    colours = {ln.get_color() for ln in runs}
    assert len(colours) == turns + 1
    assert {ln.get_linestyle() for ln in runs} == {"-", "--"}  # loading and unloading told apart
    assert len(when.get_lines()) == len(runs) and when.get_ylabel() == "extension [mm]"
    assert_readable_labels(fig, names=[scn.name])


def test_no_fit_line_on_a_flat_sweep_and_the_papers_points_on_figure_8a(tmp_path):
    from taichi_fibre.sweep import run_sweep

    base = load_scenario(SCENARIOS / "sweep_length.yaml")
    sw = run_sweep(base, [("fibre.length", ["20 mm", "30 mm", "40 mm"])], outputs=["elongation_mm", "max_force_N"])
    with plots.capture() as figs:
        sweep_module.write_sweep(tmp_path / "s", sw, base)
    ax = figs["sweep_elongation_mm.png"].axes[0]
    paper = line(ax, "Figure 8a")
    ls_ = REF["figure8_sweeps"]["length_sweep"]
    assert list(paper.get_xdata()) == [ls_["lengths_mm"][0], ls_["lengths_mm"][-1]]
    assert list(paper.get_ydata()) == ls_["elongation_range_mm"]
    assert line(ax, "least squares")
    flat = figs["sweep_max_force_N.png"].axes[0]
    assert "flat within" in flat.get_title()
    assert not [ln for ln in flat.get_lines() if "least squares" in ln.get_label()]
    assert not [ln for ln in flat.get_lines() if "Figure 8a" in ln.get_label()]  # no paper points for the load
    other = base.with_overrides({"fibre.diameter": "0.34 mm"})  # not the paper's sweep: no paper points
    sw2 = run_sweep(other, [("fibre.length", ["20 mm", "30 mm"])], outputs=["elongation_mm"])
    with plots.capture() as figs:
        sweep_module.write_sweep(tmp_path / "t", sw2, other)
    assert not [ln for ln in figs["sweep_elongation_mm.png"].axes[0].get_lines() if "Figure 8a" in ln.get_label()]


def test_a_sweep_without_a_linear_trend_gets_no_line():
    fig = plots.sweep_figure("fibre.length", [0.01, 0.02, 0.03, 0.04], [1.0, 1.5, 1.0, 1.5], "elongation_mm", "t",
                             fit={"slope": 5.0, "intercept": 1.0, "r2": 0.2}, fit_factor=1e3)
    ax = fig.axes[0]
    assert not [ln for ln in ax.get_lines() if "least squares" in ln.get_label()]
    assert [ln for ln in ax.get_lines() if "no linear trend" in ln.get_label()]
    assert_legend_outside(fig)


def test_a_crossing_reports_no_tensile_measures_and_draws_force_against_slip(tmp_path):
    r = run_one(load_scenario(SCENARIOS / "crossing.yaml"))
    d = r.as_dict()
    for key in ("max_stress_MPa", "elongation_mm", "strain_percent", "work_of_rupture_mJ", "max_force_N"):
        assert d[key] is None, key
    fig = plots.RUN_FIGURES["friction"](r)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "tangential force [N]" and "slide" in ax.get_xlabel()
    mu_n = [ln for ln in ax.get_lines() if "μN" in ln.get_label() and "limit" in ln.get_label()][0]
    assert mu_n.get_ydata()[0] == pytest.approx(r.extra["theory_friction_coefficient"] * r.extra["theory_normal_force_N"])


def test_the_population_curves_of_brittle_fibres_drop_to_zero(population):
    fig = plots.curve_types_figure(population)
    for ax in fig.axes[:2]:  # (a) and (b): brittle
        curves = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
        assert all(ln.get_ydata()[-1] == 0.0 and ln.get_xdata()[-1] == ln.get_xdata()[-2] for ln in curves)


def test_a_test_stopped_at_its_target_stress_claims_no_failure(unretted_run):
    _, r, _ = unretted_run
    r = copy.deepcopy(r)
    r.broken_bonds, r.failure_mode = 0, "none"
    r.extra["target_stress_MPa"] = 100.0
    ax = plots.curve_figure(r).axes[0]
    assert "stopped at its target stress 100 MPa" in ax.get_title() and "curve type" not in ax.get_title()
    assert not [ln for ln in ax.get_lines() if "drops to zero" in ln.get_label()]


def test_the_maximum_label_leaves_the_papers_marker_in_sight():
    """The label box of the maximum goes to the side away from Table 1's mean when that lies above it."""
    r = run_one(load_scenario(SCENARIOS / "profile_unretted.yaml"))
    fig = plots.curve_figure(r)
    ax = fig.axes[0]
    fig.canvas.draw()
    box = [t for t in ax.texts if t.get_text().startswith("maximum")][0].get_bbox_patch().get_window_extent()
    cross = [c for c in ax.containers if isinstance(c, ErrorbarContainer)][0].lines[0]
    x, y = ax.transData.transform((cross.get_xdata()[0], cross.get_ydata()[0]))
    assert not (box.x0 <= x <= box.x1 and box.y0 <= y <= box.y1)
