"""Fibre populations: draw many virtual fibres from a scenario's distributions, run them
as batches, and describe the population as a tensile-testing lab would (Table 1).

Every random draw comes from the population seed: fibre i gets its drawn
diameter, modulus and strength, and its own specimen seed (for per-bond
Weibull strengths) from one numpy Generator seeded with ``seed``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .scenario import Scenario, drawn_source, get_path, typical
from .units import display
from . import plots, reference
from .errors import FibreError, Interrupted, ScenarioError
from .executor import execute
from .output import provenance, read_saved as read, saved_result, write_resolved
from .results import _g, atomic_write, csv_text, pandas, to_json

# result key -> Table 1 key of the reference data
TABLE1_KEYS = {"max_force_N": "max_load_N", "max_stress_MPa": "max_stress_MPa", "strain_percent": "max_strain_percent",
               "elongation_mm": "elongation_mm", "work_of_rupture_mJ": "work_of_rupture_mJ",
               "modulus_cN_per_tex": "modulus_cN_per_tex"}
STAT_KEYS = list(TABLE1_KEYS) + ["modulus_GPa", "diameter_mm"]
CURVE_TYPES = ("linear-brittle", "polynomial-brittle", "gradual")


@dataclass
class Population:
    scenario: Scenario
    count: int
    seed: int
    drawn: list[dict[str, float]]             # per fibre: the drawn parameters (SI) and its seed
    results: list[dict[str, Any]]             # per fibre: result keys + curve_type
    sample_curves: list[Any] = field(default_factory=list)   # a few curves for the overlay plot
    stats: dict[str, dict[str, float]] = field(default_factory=dict)
    curve_fractions: dict[str, float] = field(default_factory=dict)
    weibull: dict[str, Any] = field(default_factory=dict)
    reference: str | None = None
    wall_time_s: float = 0.0

    def to_frame(self):
        """One row per fibre as a pandas DataFrame, the columns of population.csv: the drawn
        parameters (SI, units in the names) then the results (``pip install 'taichi-fibre[pandas]'``)."""

        pd = pandas()
        cols, rows = population_rows(self.drawn, dict(enumerate(self.results)))
        return pd.DataFrame(rows, columns=cols)

    def __repr__(self) -> str:
        ref = f", Table 1 reference {self.reference}" if self.reference else ""
        lines = [f"Population {self.scenario.name!r}: {self.count} virtual fibres, seed {self.seed}{ref}, "
                 f"{_g(self.wall_time_s, 3)} s wall"]
        if self.stats:
            lines.append(f"  {'property':<20} {'mean':>10} {'SD':>10} {'p5':>10} {'p95':>10} {'n':>6}")
            for k, v in self.stats.items():
                lines.append(f"  {k:<20} {_g(v['mean']):>10} {_g(v['sd']):>10} {_g(v['p5']):>10} "
                             f"{_g(v['p95']):>10} {v['n']:>6}")
        if self.curve_fractions:
            lines.append("  curve types: " + ", ".join(f"{t} {f:.0%}" for t, f in self.curve_fractions.items()))
        if self.weibull:
            w = self.weibull
            lines.append(f"  Weibull strength: modulus m {_g(w['modulus_m'], 3)}, scale {_g(w['scale_MPa'])} MPa "
                         f"(n = {w['n']})")
        lines.append("  .to_frame(): one row per fibre (pandas), as population.csv")
        return "\n".join(lines)


# Memory a population holds per fibre besides its batch: the drawn scenario (7.2 kB measured over 20 000
# draws of population_unretted) and its result row.
BYTES_PER_FIBRE = 10_000


def sources_of(scn: Scenario, drawn: Sequence[Scenario], source: str) -> list[str]:
    """How a refusal names each drawn fibre of ``scn``: the scenario's file and the values drawn."""
    paths = list(scn.distributions())
    return [drawn_source(source, {p: float(get_path(c, p)) for p in paths}) if paths else source for c in drawn]


def draw(scn: Scenario, count: int, seed: int,
         source: str = "<scenario>") -> tuple[list[Scenario], list[dict[str, float]]]:
    """``count`` concrete scenarios, reproducibly from ``seed`` (a draw refused is refused as ``source``).

    With a ``population:`` mix, each fibre then draws one uniform number u and is a bundle of
    ``bundle_strands`` k strands when u < ``bundle_fraction`` (the same u whatever the fraction:
    a larger fraction turns more of the same fibres into bundles). The drawn diameter is the
    measured one, the lab's Eq. 1 diameter from the fineness: a bundle's strands have d / sqrt(k),
    so that its k strands have the cross-section (and fineness) of the measured diameter."""
    rng = np.random.default_rng(seed)
    mix = scn.population
    out, drawn = [], []
    for i in range(count):
        fibre_seed = int(rng.integers(0, 2**31 - 1))
        concrete = scn.draw(rng, {"seed": fibre_seed, "name": f"{scn.name}-{i:06d}"}, source)
        values = {p: float(get_path(concrete, p)) for p in ("fibre.diameter", "bond.modulus", "bond.tensile_strength")}
        if mix is not None:
            k = mix.bundle_strands if rng.random() < mix.bundle_fraction else 1
            measured = concrete.fibre.diameter
            one = {"population": None}  # a member is a plain fibre
            if k > 1:
                one.update({"fibre.strands": k, "fibre.diameter": measured / math.sqrt(k)})
            concrete = concrete.with_overrides(one, source)
            values.update({"fibre.diameter": concrete.fibre.diameter, "strands": k, "measured_diameter": measured})
        out.append(concrete)
        drawn.append({"fibre": i, "seed": fibre_seed, **values})
    return out, drawn


def weibull_mle(x: np.ndarray) -> tuple[float, float]:
    """(modulus m, scale) of the two-parameter Weibull distribution (location 0) that maximises the
    likelihood of the positive samples ``x``: m is the root of the profile equation
    sum x^m ln x / sum x^m - 1/m - mean(ln x) = 0 (increasing in m, so one root; Brent's method to
    machine precision), and scale = mean(x^m)^(1/m). The logarithms are taken relative to the largest,
    so no power overflows. (scipy's generic fit minimises the same likelihood by Nelder-Mead, to about
    1e-4 and a hundred or more passes over the data: over a minute for the 200-resample bootstrap of
    100 000 strengths, against about a second here.)"""
    from scipy.optimize import brentq

    y = np.log(x)
    if not np.ptp(y) > 0.0:
        raise ValueError("a Weibull fit needs strengths that differ")
    top = float(y.max())
    y = y - top
    mean_y = float(y.mean())

    def profile(m):
        w = np.exp(m * y)
        return float((w * y).sum() / w.sum()) - 1.0 / m - mean_y

    lo = hi = math.pi / (math.sqrt(6.0) * float(y.std()))  # the log-moment estimate, a start
    while profile(lo) > 0.0:
        lo /= 2.0
    while profile(hi) < 0.0:
        hi *= 2.0
    m = brentq(profile, lo, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200) if lo < hi else lo
    scale = math.exp(top + math.log(float(np.exp(m * y).mean())) / m)
    return m, scale


def weibull_fit(strengths: np.ndarray, seed: int, resamples: int = 200) -> dict[str, Any]:
    """Two-parameter Weibull fit (maximum likelihood, location 0: ``weibull_mle``) with 95 % bootstrap
    intervals (``resamples`` resamples with replacement)."""
    x = np.asarray(strengths, float)
    x = x[np.isfinite(x) & (x > 0)]
    if len(x) < 5 or not np.ptp(x) > 0.0:
        return {}
    m, scale = weibull_mle(x)
    rng = np.random.default_rng(seed)
    boot = []
    for _ in range(resamples):
        sample = rng.choice(x, size=len(x))
        if np.ptp(sample) > 0.0:  # (a resample of a few equal values has no Weibull fit)
            boot.append(weibull_mle(sample))
    boot = np.array(boot)
    lo, hi = np.percentile(boot, [2.5, 97.5], axis=0)
    return {"modulus_m": float(m), "scale_MPa": float(scale), "modulus_ci95": [float(lo[0]), float(hi[0])],
            "scale_ci95_MPa": [float(lo[1]), float(hi[1])], "n": int(len(x)), "bootstrap_resamples": len(boot)}


def describe(values: np.ndarray) -> dict[str, float]:
    v = np.asarray([x for x in values if x is not None], float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {"mean": None, "sd": None, "p5": None, "p50": None, "p95": None, "n": 0}
    p5, p50, p95 = np.percentile(v, [5, 50, 95])
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else None,
            "p5": float(p5), "p50": float(p50), "p95": float(p95), "n": int(len(v))}


def reference_for(name: str) -> str | None:
    low = name.lower()
    return "unretted" if "unretted" in low else ("retted" if "retted" in low else None)


def run_population(scn: Scenario, count: int, seed: int, batch_size: int = 2048, keep_curves: int = 20,
                   progress: Callable | None = None, reference: str | None = None,
                   done: dict[int, dict[str, Any]] | None = None, fit_weibull: bool = True,
                   scheduler: str | None = None, source: str = "<scenario>") -> Population:
    """Draw, run in batches of ``batch_size`` (skipping the fibres in ``done``), classify every
    curve, summarise, fit Weibull (``source``: the scenario's file, named by any refusal).

    Ctrl-C raises ``errors.Interrupted`` with the finished fibres as ``partial`` (a Population
    whose unfinished fibres are None, without statistics)."""
    import time

    t0 = time.perf_counter()
    scenarios, drawn = draw(scn, count, seed, source)
    rows: dict[int, dict[str, Any]] = dict(done or {})
    curves = []

    def row(r):  # what is kept of a fibre: its result keys (curve_type comes with every tensile result)
        if len(curves) < keep_curves:
            curves.append(r.curve)
        return r.as_dict()

    def interrupted():
        return Interrupted(partial=Population(scn, count, seed, drawn, [rows.get(i) for i in range(count)],
                                              reference=reference or reference_for(scn.name)))

    todo = [i for i in range(count) if i not in rows]
    try:  # a diverged fibre is kept, marked
        sources = sources_of(scn, [scenarios[i] for i in todo], source)
        fresh = execute([scenarios[i] for i in todo], sources, progress=progress, scheduler=scheduler,
                        batch_size=batch_size, keep=row)
    except Interrupted as exc:
        rows.update({i: r for i, r in zip(todo, exc.results) if r is not None})
        raise interrupted() from None
    rows.update(zip(todo, fresh))
    results = [rows[i] for i in range(count)]
    pop = Population(scn, count, seed, drawn, results, curves, reference=reference or reference_for(scn.name))
    try:  # Ctrl-C while summarising keeps every fibre
        pop.stats = {k: describe([r.get(k) for r in results]) for k in STAT_KEYS}
        if scn.population is not None:  # a bundle's result has its strands' diameter; the lab measures d
            pop.stats["diameter_mm"] = describe([display(d["measured_diameter"], "length") for d in drawn])
        types = [r["curve_type"] for r in results]
        pop.curve_fractions = {t: types.count(t) / len(types) for t in CURVE_TYPES}
        if fit_weibull:
            pop.weibull = weibull_fit(np.array([r["max_stress_MPa"] for r in results
                                                if r["max_stress_MPa"] is not None], float), seed)
    except KeyboardInterrupt:
        raise interrupted() from None
    pop.wall_time_s = time.perf_counter() - t0
    return pop


def table1_comparison(pop: Population) -> list[dict[str, Any]]:
    """Rows of ours (mean, SD) beside the paper's Table 1 for the matching fibre."""

    if pop.reference is None:
        return []
    t1 = reference.sadek2014()["table1_measured"][pop.reference]
    rows = []
    for ours, theirs in TABLE1_KEYS.items():
        s = pop.stats[ours]
        rows.append({"property": ours, "ours_mean": s["mean"], "ours_sd": s["sd"],
                     "paper_mean": t1[theirs]["mean"], "paper_sd": t1[theirs]["sd"]})
    return rows


def paper_curve_fractions(pop: Population) -> dict[str, float] | None:
    if pop.reference is None:
        return None
    ct = reference.sadek2014()["table1_measured"][pop.reference]["curve_types"]
    if pop.reference == "unretted":
        return {"brittle (linear or polynomial)": ct["brittle_linear_or_polynomial"], "gradual": ct["gradual_failure"]}
    return {"linear-brittle": ct["brittle_linear"], "gradual": ct["gradual_failure"]}


# ------------------------------------------------------------------ fitting a population to Table 1
FIT_STATS = {"max_force_N": "max_load_N", "max_stress_MPa": "max_stress_MPa", "elongation_mm": "elongation_mm",
             "modulus_cN_per_tex": "modulus_cN_per_tex"}
TARGET_PERCENT = 5.0   # every targeted mean and SD within this of its target [%]
TARGET_POINTS = 5.0    # every targeted curve-type fraction within this of its target [percentage points]
BUNDLE_SAMPLE = 12     # bundles run to measure the share of them that fail gradually (the outer step)


@dataclass
class PopulationFit:
    parameters: dict[str, float]
    targets: dict[str, dict[str, float]]      # stat -> mean, sd
    simulated: dict[str, dict[str, float]]
    errors_percent: dict[str, dict[str, float]]
    evaluations: int
    count: int
    seed: int
    curve_targets: dict[str, float] = field(default_factory=dict)     # curve type -> fraction
    curve_simulated: dict[str, float] = field(default_factory=dict)
    statistics: dict[str, dict[str, float]] = field(default_factory=dict)  # every STAT_KEYS stat of the population
    bundles: dict[str, Any] = field(default_factory=dict)  # the outer step: sample, share gradual, fraction

    @property
    def worst_percent(self) -> float:
        return max(abs(v) for e in self.errors_percent.values() for v in e.values())

    @property
    def curve_errors_points(self) -> dict[str, float]:
        return {t: (self.curve_simulated[t] - f) * 100.0 for t, f in self.curve_targets.items()}

    @property
    def targets_met(self) -> dict[str, Any]:
        met: dict[str, Any] = {k: {q: bool(abs(v) <= TARGET_PERCENT) for q, v in e.items()}
                               for k, e in self.errors_percent.items()}
        if self.curve_targets:
            met["curve_types"] = {t: bool(abs(v) <= TARGET_POINTS) for t, v in self.curve_errors_points.items()}
        return met

    @property
    def missed(self) -> list[str]:
        """The targets not met, e.g. 'modulus_cN_per_tex sd -31.2 %'."""
        out = [f"{k} {q} {v:+.3g} %" for k, e in self.errors_percent.items() for q, v in e.items()
               if abs(v) > TARGET_PERCENT]
        return out + [f"{t} {v:+.3g} points" for t, v in self.curve_errors_points.items() if abs(v) > TARGET_POINTS]


def table1_targets(fibre: str) -> dict[str, dict[str, float]]:
    t1 = reference.sadek2014()["table1_measured"][fibre]
    return {ours: {"mean": t1[theirs]["mean"], "sd": t1[theirs]["sd"]} for ours, theirs in FIT_STATS.items()}


def table1_curve_targets(fibre: str) -> dict[str, float]:
    """Table 1's curve-type fractions, in the categories it gives (unretted: brittle, linear or
    polynomial together, and gradual; retted: linear-brittle and gradual)."""

    ct = reference.sadek2014()["table1_measured"][fibre]["curve_types"]
    if fibre == "unretted":
        return {"brittle": ct["brittle_linear_or_polynomial"], "gradual": ct["gradual_failure"]}
    return {"linear-brittle": ct["brittle_linear"], "gradual": ct["gradual_failure"]}


def curve_shares(fractions: dict[str, float], categories) -> dict[str, float]:
    """A population's curve-type fractions in ``categories`` ('brittle': linear and polynomial together)."""
    return {t: fractions["linear-brittle"] + fractions["polynomial-brittle"] if t == "brittle" else fractions[t]
            for t in categories}


def fit_parameters(base: Scenario, source: str = "<population fit>") -> dict[str, float]:
    """The fitted parameters and their start values: the Weibull modulus and scale of the bond
    strengths, the bond modulus (mean and SD when it is a distribution). The diameter
    distribution is the measured one and stays."""
    x0 = {"bond.weibull_modulus": base.bond.weibull_modulus or 3.0,
          "bond.tensile_strength": typical(base.bond.tensile_strength)}
    mod = base.bond.modulus
    if isinstance(mod, float):
        x0["bond.modulus"] = mod
    elif mod.distribution == "values" or not mod.sd > 0:
        raise ScenarioError(source, "bond.modulus", "a population fit needs a plain value or a normal or lognormal "
                                                    "distribution with a positive sd, not "
                                                    + ("measured values" if mod.distribution == "values" else "sd 0"))
    else:
        x0.update({"bond.modulus.mean": mod.mean, "bond.modulus.sd": mod.sd})
    return x0


def _fitted(base: Scenario, values: dict[str, float], bundle_fraction: float | None = None) -> Scenario:
    over: dict[str, Any] = {"bond.weibull_modulus": values["bond.weibull_modulus"],
                            "bond.tensile_strength": values["bond.tensile_strength"],
                            "bond.shear_strength": values["bond.tensile_strength"]}
    if "bond.modulus" in values:
        over["bond.modulus"] = values["bond.modulus"]
    else:
        over["bond.modulus"] = {**base.bond.modulus.model_dump(), "mean": values["bond.modulus.mean"],
                                "sd": values["bond.modulus.sd"]}
    if bundle_fraction is not None:
        over["population.bundle_fraction"] = bundle_fraction
    return base.with_overrides(over)


def fit_population(base: Scenario, targets: dict[str, dict[str, float]], count: int = 200, seed: int = 1,
                   max_evaluations: int = 80, progress: Callable | None = None,
                   curve_targets: dict[str, float] | None = None, bundle_sample: int = BUNDLE_SAMPLE,
                   source: str = "<scenario>") -> PopulationFit:
    """Fit a population to the means and SDs of ``targets`` (maximum load, maximum stress,
    elongation, modulus) and, with a ``population:`` mix, to the gradual share of ``curve_targets``,
    the diameter distribution held as given (the measured one).

    1. Inner: Nelder-Mead on the logarithms of ``fit_parameters`` (Weibull modulus and scale,
       bond modulus mean and SD), minimising the sum of squared relative errors of the eight
       statistics; every evaluation is a population of ``count`` fibres drawn with the same
       ``seed`` (common random numbers), every fibre a single strand of its measured diameter
       (bundle fraction 0). With the Weibull size effect (``bond.weibull_reference_diameter``) a
       bundle of k strands of d / sqrt(k) has the same total volume, area and bond modulus as
       that strand, so the same distribution of these statistics up to its first break.
    2. Outer (a mix only): the gradual share is linear in the bundle fraction p,
       g(p) = p g_b + (1 - p) g_s; g_b is measured on the first ``bundle_sample`` bundles of
       the population drawn as all bundles, g_s on the inner fit's strands, and p solves
       g(p) = the target (clipped to 0..1). Bundles cost about a hundred times a strand
       (their sideways settling sets the speed-up), too much for every evaluation.
    3. The population of ``count`` fibres with the fitted values and p, mixed, as reported:
       its statistics, not the inner fit's, are the result.
    """
    from scipy.optimize import minimize

    x0 = fit_parameters(base)
    names = list(x0)
    mix = base.population
    inner = _fitted(base, x0, 0.0 if mix is not None else None)
    seen: dict[tuple, Population] = {}

    def values_for(x):
        return {k: float(v) for k, v in zip(names, np.exp(x))}

    def pop_for(x):
        key = tuple(np.round(x, 12))
        if key not in seen:
            seen[key] = run_population(_fitted(inner, values_for(x)), count, seed, progress=progress, fit_weibull=False,
                                       source=source)
        return seen[key]

    def objective(x):
        st = pop_for(x).stats
        return sum(((st[k][q] - targets[k][q]) / targets[k][q]) ** 2 for k in FIT_STATS for q in ("mean", "sd"))

    res = minimize(objective, np.log(list(x0.values())), method="Nelder-Mead",
                   options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-6})
    values = values_for(res.x)
    final, bundles = pop_for(res.x), {}
    curve_targets = dict(curve_targets or {})
    if mix is not None and "gradual" in curve_targets:
        all_bundles = _fitted(base, values, 1.0)
        sample = run_population(all_bundles, min(bundle_sample, count), seed, progress=progress, fit_weibull=False,
                                source=source)
        g_b, g_s = sample.curve_fractions["gradual"], final.curve_fractions["gradual"]
        p = float(np.clip((curve_targets["gradual"] - g_s) / (g_b - g_s), 0.0, 1.0)) if g_b != g_s else mix.bundle_fraction
        bundles = {"sample": sample.count, "strands": mix.bundle_strands, "gradual_share_of_bundles": g_b,
                   "gradual_share_of_strands": g_s, "bundle_fraction": p}
        values["population.bundle_fraction"] = p
        final = run_population(_fitted(base, values, p), count, seed, progress=progress, fit_weibull=False,
                               source=source)
    elif mix is not None:
        final = run_population(_fitted(base, values), count, seed, progress=progress, fit_weibull=False,
                               source=source)
    st = final.stats
    errors = {k: {q: (st[k][q] - targets[k][q]) / targets[k][q] * 100.0 for q in ("mean", "sd")} for k in FIT_STATS}
    sim = {k: {"mean": st[k]["mean"], "sd": st[k]["sd"]} for k in FIT_STATS}
    curves = curve_shares(final.curve_fractions, curve_targets) if curve_targets else {}
    return PopulationFit(values, targets, sim, errors, len(seen), count, seed, curve_targets, curves, {k: dict(v) for k, v in st.items()}, bundles)


# ------------------------------------------------------------------ its files
FILE = "population.json"  # also read back for --resume


def population_doc(pop: Population) -> dict[str, Any]:
    """population.json without its provenance (what ``fibre population --json`` prints)."""
    return {"count": pop.count, "seed": pop.seed, "reference": pop.reference, "stats": pop.stats,
            "table1": table1_comparison(pop), "curve_types": pop.curve_fractions,
            "paper_curve_types": paper_curve_fractions(pop), "weibull_strength": pop.weibull,
            "wall_time_s": pop.wall_time_s, "partial": False, **mix_doc(pop)}


def mix_doc(pop: Population) -> dict[str, Any]:
    """A population that mixes strands and bundles: how many of its fibres are bundles (else nothing)."""
    if pop.scenario.population is None:
        return {}
    mix = pop.scenario.population
    return {"bundles": {"fraction": mix.bundle_fraction, "strands": mix.bundle_strands,
                        "count": sum(d["strands"] > 1 for d in pop.drawn)}}


def population_rows(drawn, rows: dict[int, dict]) -> tuple[list[str], list[list[Any]]]:
    """One row per finished fibre (``rows`` by fibre index), its drawn values first."""
    keys = ["max_force_N", "max_stress_MPa", "strain_percent", "elongation_mm", "work_of_rupture_mJ",
            "modulus_GPa", "modulus_cN_per_tex", "failure_mode", "broken_bonds", "curve_type", "status"]
    mix = "strands" in drawn[0] if drawn else False  # a population mixing single strands and bundles
    cols = ["fibre", "seed", "diameter_mm", "bond_modulus_MPa", "bond_tensile_strength_MPa"] + keys
    cols += ["strands", "measured_diameter_mm"] if mix else []
    out = []
    for d in drawn:
        r = rows.get(d["fibre"])
        if r is None:
            continue
        out.append([d["fibre"], d["seed"], display(d["fibre.diameter"], "length"), display(d["bond.modulus"], "pressure"),
                    display(d["bond.tensile_strength"], "pressure")] + [r.get(k) for k in keys]
                   + ([d["strands"], display(d["measured_diameter"], "length")] if mix else []))
    return cols, out


def write_population(out: Path, pop: Population) -> None:
    """population.csv (one row per fibre, drawn parameters and results), population.json, histograms.png
    (Table 1's properties), weibull.png (Weibull plot of the strengths), curves.png (curve types, Figure 4)."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols, rows = population_rows(pop.drawn, dict(enumerate(pop.results)))
    atomic_write(out / "population.csv", csv_text(cols, rows))
    atomic_write(out / FILE, to_json({**population_doc(pop), "provenance": provenance(pop.seed)}))
    write_resolved(out, pop.scenario)
    plots.draw(out / "histograms.png", lambda: plots.histograms_figure(pop))
    plots.draw(out / "weibull.png", lambda: plots.weibull_figure(pop))
    plots.draw(out / "curves.png", lambda: plots.curve_types_figure(pop))


def write_partial_population(out: Path, pop: Population) -> None:
    """An interrupted population (``pop.results`` None for the unfinished fibres): the finished fibres,
    for --resume."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = {i: r for i, r in enumerate(pop.results) if r is not None}
    cols, table = population_rows(pop.drawn, rows)
    atomic_write(out / "population.csv", csv_text(cols, table))
    doc = {"count": pop.count, "seed": pop.seed, "partial": True, "done": {str(i): r for i, r in rows.items()},
           "provenance": provenance(pop.seed)}
    atomic_write(out / FILE, to_json(doc))
    write_resolved(out, pop.scenario)


def read_saved(path: Path) -> dict[int, dict[str, Any]]:
    """The finished fibres a population.json (complete or partial) holds, checked, by fibre index."""

    doc = read(path, count=(int, ...), seed=(int, ...), done=(dict[int, saved_result()], {}))
    if any(not 0 <= i < doc["count"] for i in doc["done"]):
        raise FibreError(f"{path}: done: fibre index out of range 0..{doc['count'] - 1}; "
                         f"use --force to start again")
    return {int(i): r for i, r in doc["done"].items()}


def fit_doc(fit: PopulationFit) -> dict[str, Any]:
    """The calibration.json of a population fit without its provenance (what ``fibre calibrate
    --population --json`` prints)."""
    return {"mode": "population", "calibrated": fit.parameters, "targets": fit.targets,
            "simulated": fit.simulated, "errors_percent": fit.errors_percent,
            "worst_error_percent": fit.worst_percent, "curve_type_targets": fit.curve_targets,
            "curve_types_simulated": fit.curve_simulated, "curve_type_errors_points": fit.curve_errors_points,
            "target_percent": TARGET_PERCENT, "target_points": TARGET_POINTS, "targets_met": fit.targets_met,
            "within_targets": not fit.missed, "missed": fit.missed, "statistics": fit.statistics,
            "bundles": fit.bundles, "evaluations": fit.evaluations, "count": fit.count, "seed": fit.seed}


def write_fit(out: Path, fit: PopulationFit, scn: Scenario) -> None:
    """calibration.json and the resolved scenario of a population fit."""

    atomic_write(Path(out) / "calibration.json", to_json({**fit_doc(fit), "provenance": provenance(scn.seed)}))
    write_resolved(out, scn)
