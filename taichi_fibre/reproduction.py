"""Reproduce Sadek et al. (2014): Table 3 and both Figure 8 sweeps, in one batch.

Inputs come from the paper's Table 2 and Table 1 (as model inputs and
calibration targets); the paper's outputs are only set beside ours.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import reference
from .calibration import relative_error
from .scenario import validate
from .sweep import linear_fit
from . import __version__, plots
from .output import provenance, provenance_markdown
from .results import atomic_write, to_json
from .runner import run_batch
from .style import label, spread_percent
from .units import display


@dataclass
class Comparison:
    title: str
    columns: list[str]
    rows: list[dict[str, Any]]          # each: label columns + {paper, ours, difference}
    notes: list[str] = field(default_factory=list)


@dataclass
class Reproduction:
    tables: list[Comparison]
    checks: dict[str, bool]
    series: dict[str, dict[str, list[float]]]  # for the figures

    def as_dict(self) -> dict[str, Any]:
        return {"tables": [{"title": t.title, "rows": t.rows, "notes": t.notes} for t in self.tables],
                "checks": self.checks}


def _row(label: dict[str, Any], paper: float | None, ours: float) -> dict[str, Any]:
    diff = None if paper is None else ours - paper
    return {**label, "paper": paper, "ours": ours, "difference": diff}


def reproduce(progress=None) -> Reproduction:
    """The paper's results from the physics: Table 3 calibration, the length and diameter sweeps,
    each beside the paper's values (``progress(batch)`` between kernel launches)."""

    ref = reference.sadek2014()
    t3 = ref["table3_calibration"]
    f8 = ref["figure8_sweeps"]

    scenarios, tags = [], []
    for fibre in ("unretted", "retted"):
        m = reference.measured(fibre)
        raw = reference.paper_inputs(fibre)
        raw["test"].update({"stop": "target_stress", "target_stress": m["max_stress"]})
        for modulus, *_ in t3[fibre]["rows"]:
            raw["bond"]["modulus"] = float(modulus)
            raw["name"] = f"table3-{fibre}-{modulus:.3g}"
            scenarios.append(validate(raw, "reproduce"))
            tags.append(("table3", fibre, float(modulus)))
    unretted = reference.paper_inputs("unretted")
    unretted["bond"]["modulus"] = float(t3["unretted"]["selected_E_bar_Pa"])
    unretted["test"]["stop"] = "first_break"
    for length in f8["length_sweep"]["lengths_mm"]:
        raw = {**unretted, "name": f"fig8a-{length}mm",
               "fibre": {**unretted["fibre"], "length": f"{length} mm", "diameter": f"{f8['length_sweep']['diameter_mm']} mm"}}
        scenarios.append(validate(raw, "reproduce"))
        tags.append(("length", None, float(length)))
    for diameter in f8["diameter_sweep"]["diameters_mm"]:
        raw = {**unretted, "name": f"fig8b-{diameter}mm",
               "fibre": {**unretted["fibre"], "length": f"{f8['diameter_sweep']['length_mm']} mm", "diameter": f"{diameter} mm"}}
        scenarios.append(validate(raw, "reproduce"))
        tags.append(("diameter", None, float(diameter)))

    results = run_batch(scenarios, ["reproduce"] * len(scenarios), progress=progress)
    by_tag = dict(zip(tags, results))

    tables, checks, series = [], {}, {}
    # ---- Table 3
    for fibre in ("unretted", "retted"):
        e_m = t3[fibre]["measured_elongation_mm"]
        rows, ours_re = [], []
        for modulus, paper_e, paper_re in t3[fibre]["rows"]:
            r = by_tag[("table3", fibre, float(modulus))]
            re = relative_error(e_m, r.elongation_mm)
            ours_re.append(re)
            shown = display(float(modulus), "pressure")
            rows.append(_row({"bond_modulus_MPa": shown, "quantity": "simulated elongation [mm]"}, paper_e, r.elongation_mm))
            rows.append(_row({"bond_modulus_MPa": shown, "quantity": "relative error [%]"}, paper_re, re))
        moduli = [row[0] for row in t3[fibre]["rows"]]
        ours_sel = moduli[int(np.argmin(ours_re))]
        rows.append(_row({"bond_modulus_MPa": None, "quantity": "selected bond modulus [MPa]"},
                         display(float(t3[fibre]["selected_E_bar_Pa"]), "pressure"), display(float(ours_sel), "pressure")))
        elong_diffs = [abs(row["difference"]) for row in rows if row["quantity"].startswith("simulated")]
        checks[f"table3_{fibre}_elongations_within_0.015_mm"] = bool(max(elong_diffs) <= 0.015)
        checks[f"table3_{fibre}_same_selected_modulus"] = ours_sel == t3[fibre]["selected_E_bar_Pa"]
        n = results[tags.index(("table3", fibre, float(moduli[0])))].n_balls
        tables.append(Comparison(
            f"Table 3, {fibre}: stop at the measured maximum stress, measured elongation {e_m} mm",
            ["bond_modulus_MPa", "quantity"], rows,
            notes=[f"n = {n} balls, gauge length (n-1)D; the paper's relative errors come from its rounded "
                   f"elongations, ours from unrounded ones, hence their small differences."]))
        series[f"table3_{fibre}"] = {"x": moduli, "ours": [by_tag[("table3", fibre, float(m))].elongation_mm for m in moduli],
                                     "paper": [row[1] for row in t3[fibre]["rows"]]}

    # ---- Figure 8a: length sweep
    ls = f8["length_sweep"]
    lengths = [float(v) for v in ls["lengths_mm"]]
    e = np.array([by_tag[("length", None, v)].elongation_mm for v in lengths])
    strain = np.array([by_tag[("length", None, v)].strain_percent for v in lengths])
    fit = linear_fit(np.array(lengths), e)
    rows = [
        _row({"quantity": f"elongation at {lengths[0]:g} mm [mm]"}, ls["elongation_range_mm"][0], float(e[0])),
        _row({"quantity": f"elongation at {lengths[-1]:g} mm [mm]"}, ls["elongation_range_mm"][1], float(e[-1])),
        _row({"quantity": "R^2 of the linear fit"}, 0.99, fit.r2),
        _row({"quantity": "mean strain [%]"}, ls["mean_strain_percent"], float(strain.mean())),
        _row({"quantity": "strain SD [%]"}, ls["strain_sd_percent"], float(strain.std(ddof=1))),
        _row({"quantity": "slope [mm/mm]"}, None, fit.slope),
    ]
    notes = ["n = floor(l/D) + 1, so the gauge length (n-1)D falls short of l by up to one diameter; "
             "strain is elongation over l, as a tester reports it, which spreads the strains by about 0.01 %."]
    checks["fig8a_linear_r2_at_least_0.99"] = bool(fit.r2 >= 0.99)
    checks["fig8a_range_within_0.015_mm"] = bool(abs(e[0] - ls["elongation_range_mm"][0]) <= 0.015
                                                 and abs(e[-1] - ls["elongation_range_mm"][1]) <= 0.015)
    checks["fig8a_mean_strain_within_0.05"] = bool(abs(strain.mean() - ls["mean_strain_percent"]) <= 0.05)
    tables.append(Comparison(f"Figure 8a: elongation against length, D = {ls['diameter_mm']} mm", ["quantity"], rows, notes))
    series["fig8a"] = {"x": lengths, "ours": e.tolist(), "fit": [fit.slope, fit.intercept, fit.r2]}

    # ---- Figure 8b: diameter sweep
    ds = f8["diameter_sweep"]
    diameters = [float(v) for v in ds["diameters_mm"]]
    e = np.array([by_tag[("diameter", None, v)].elongation_mm for v in diameters])
    spread = float((e.max() - e.min()) / e.mean() * 100.0)
    rows = [_row({"quantity": f"elongation at D = {d:g} mm [mm]"}, None, float(v)) for d, v in zip(diameters, e)]
    rows.append(_row({"quantity": "spread (max - min) / mean [%]"}, None, spread))
    fitd = linear_fit(np.array(diameters), e)
    rows.append(_row({"quantity": "slope [mm/mm]"}, None, fitd.slope))
    checks["fig8b_flat_within_2_percent"] = bool(spread <= 2.0)
    tables.append(Comparison(f"Figure 8b: elongation against diameter, l = {ds['length_mm']} mm "
                             f"(paper: {ds['finding']})", ["quantity"], rows,
                             ["The remaining spread comes from rounding n down: (n-1)D differs from l by up to one D."]))
    series["fig8b"] = {"x": diameters, "ours": e.tolist(), "fit": [fitd.slope, fitd.intercept, fitd.r2]}
    return Reproduction(tables, checks, series)


# ------------------------------------------------------------------ its files
def _md_value(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_reproduction(out: Path, rep: Reproduction) -> None:
    """report.md (tables: paper, ours, difference; figures) and reproduce.json."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    prov = provenance()
    atomic_write(out / "reproduce.json", to_json({**rep.as_dict(), "provenance": prov}))

    for fibre in ("unretted", "retted"):
        plots.draw(out / f"table3_{fibre}.png", lambda: plots.table3_figure(fibre, rep.series[f"table3_{fibre}"]))
    plots.draw(out / "fig8a.png", lambda: plots.fig8a_figure(rep.series["fig8a"]))
    plots.draw(out / "fig8b.png", lambda: plots.fig8b_figure(rep.series["fig8b"]))
    lines = ["# Sadek et al. (2014) reproduced with taichi-fibre", "",
             f"taichi-fibre {__version__}. Paper values from the packaged reference data; ours from the physics.", ""]
    for t in rep.tables:
        lines += [f"## {t.title}", ""]
        header = [*t.columns, "paper", "ours", "difference"]
        lines.append("| " + " | ".join(map(label, header)) + " |")
        lines.append("|" + "---|" * len(header))
        for row in t.rows:
            lines.append("| " + " | ".join(_md_value(row.get(c)) for c in header) + " |")
        lines.append("")
        lines += [f"_{n}_" for n in t.notes] + [""]
    lines += ["## Checks", ""] + [f"- {k}: {'pass' if v else 'FAIL'}" for k, v in rep.checks.items()] + [""]
    ext = plots.FORMAT
    spread = spread_percent(rep.series["fig8b"]["ours"])
    lines += ["## Figures", "",
              f"![Table 3 unretted](table3_unretted.{ext}) ![Table 3 retted](table3_retted.{ext})", "",
              "Table 3: simulated elongation at the measured maximum stress and its relative error (Eq. 4) against "
              "the bond modulus, the paper's values (open squares, hatched bars) beside ours.", "",
              f"![Figure 8a](fig8a.{ext}) ![Figure 8b](fig8b.{ext})", "",
              "Figure 8a: elongation against fibre length, with the paper's range and mean strain. "
              f"Figure 8b: elongation against fibre diameter, flat within {spread:.2g} % (max - min over mean), "
              "drawn on a range of the mean +- 10 % so that rounding does not look like a trend.", ""]
    lines += provenance_markdown(prov)
    atomic_write(out / "report.md", "\n".join(lines))
