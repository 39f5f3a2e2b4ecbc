"""Sweeps: a spec of varied parameters expanded into validated scenarios,
run as one batch, with a least-squares line when one number varies."""
from __future__ import annotations

import difflib
import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import FibreError, ScenarioError
from .scenario import Scenario, get_path, parse_override, quantity_kind, require_units
from . import kinds, plots, yarn
from .errors import Interrupted
from .executor import execute
from .output import provenance, read_saved as read, saved_result, write_resolved
from .results import Result, atomic_write, csv_text, result_keys, sweep_summary, to_json
from .style import name as display_name, parameter
from .reference import figure8_points

# The unit each kind is shown in at the boundary (tables, CSV, fits).
DISPLAY_UNITS = {"length": ("mm", 1e3), "pressure": ("MPa", 1e-6), "velocity": ("mm/min", 6e4),
                 "force": ("N", 1.0), "torque": ("N m", 1.0), "density": ("kg/m^3", 1.0), "time": ("s", 1.0),
                 "twist": ("turns/m", 1.0)}
DEFAULT_OUTPUTS = ["elongation_mm", "strain_percent", "max_force_N", "max_stress_MPa", "work_of_rupture_mJ"]


def display(path: str, si_value: float) -> tuple[float, str]:
    """A parameter value in its display unit (mm for lengths, MPa for stresses ...)."""
    kind = quantity_kind(path)
    unit, factor = DISPLAY_UNITS.get(kind, ("", 1.0))
    return si_value * factor, unit


def parse_vary(text: str, source: str = "--vary") -> tuple[str, list[Any]]:
    """'fibre.length=20mm,25mm' -> ('fibre.length', ['20mm', '25mm']).

    Text: a dimensional value needs its unit ('fibre.length=20,25' is refused).
    """
    path, value = parse_override(text, source)
    values = value if isinstance(value, list) else [v.strip() for v in str(value).split(",") if v.strip()]
    if not values:
        raise ScenarioError(source, path, "no values to vary")
    for v in values:
        require_units(v, source, path)
    return path, values


@dataclass
class Point:
    params: dict[str, float]  # SI values
    scenario: Scenario


@dataclass
class Fit:
    slope: float
    intercept: float
    r2: float


@dataclass
class SweepResult:
    paths: list[str]
    points: list[Point]
    results: list
    fits: dict[str, Fit] = field(default_factory=dict)
    outputs: list[str] = field(default_factory=lambda: list(DEFAULT_OUTPUTS))

    def rows(self) -> list[dict[str, Any]]:
        out = []
        for p, r in zip(self.points, self.results):
            row = {}
            for path, v in p.params.items():
                value, unit = display(path, v)
                row[f"{path} [{unit}]" if unit else path] = value
            row.update(r.as_dict())
            out.append(row)
        return out

    def __repr__(self) -> str:
        return sweep_summary(self)


def expand(base: Scenario, vary: Sequence[tuple[str, list[Any]]], zip_: bool = False,
           source: str = "--vary") -> list[Point]:
    """Scenarios for the cartesian product (or, with ``zip_``, the pairing) of the values."""
    if not vary:
        raise ScenarioError(source, None, "nothing to vary: give --vary PATH=V1,V2,... or a sweep: block")
    paths = [p for p, _ in vary]
    twice = next((p for i, p in enumerate(paths) if p in paths[:i]), None)
    if twice is not None:
        raise ScenarioError(source, twice, "varied twice; give all its values in one --vary PATH=V1,V2,...")
    listed = next((p for p in paths if isinstance(_value_or_none(base, p), (list, tuple))), None)
    if listed is not None:
        raise ScenarioError(source, listed, "is a list: a sweep varies one value at a time "
                                            "(sweep a number or a section, or run each list on its own)")
    if "fibre.diameter" in paths and base.fibre.diameter_profile is not None:
        raise ScenarioError(source, "fibre.diameter", "with fibre.diameter_profile it is only the nominal diameter of "
                                                      "the stress (the balls follow the profile): vary the profile's "
                                                      "scenario files instead")
    lists = [vs for _, vs in vary]
    if zip_:
        if len({len(v) for v in lists}) != 1:
            raise ScenarioError(source, ", ".join(paths), "--zip needs the same number of values for each parameter")
        combos = list(zip(*lists))
    else:
        combos = list(itertools.product(*lists))
    points = []
    names: set[str] = set()
    for combo in combos:
        overrides = dict(zip(paths, combo))
        scn = base.with_overrides(overrides, source)
        # a file-name-safe point name (a section value such as a crimp is written with '=' and ',')
        name = re.sub(r"\.{2,}", ".", re.sub(r"[^A-Za-z0-9_.+-]", "", _point_name(base.name, paths, scn)))[:200]
        name = name.rstrip(".") or base.name
        if name in names:
            name = f"{name[:190]}-{len(points)}"
        names.add(name)
        scn = scn.with_overrides({"name": name}, source)
        points.append(Point({p: float(get_path(scn, p)) for p in paths if _is_number(get_path(scn, p))}, scn))
    return points


def _value_or_none(scn: Scenario, path: str) -> Any:
    try:
        return get_path(scn, path)
    except (KeyError, AttributeError, ScenarioError):
        return None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _point_name(name: str, paths: list[str], scn: Scenario) -> str:
    parts = []
    for p in paths:
        v = get_path(scn, p)
        parts.append(f"{p.split('.')[-1]}-{display(p, v)[0]:.6g}" if _is_number(v) else f"{p.split('.')[-1]}-{v}")
    return "_".join([name] + parts).replace(" ", "")


def linear_fit(x: np.ndarray, y: np.ndarray) -> Fit | None:
    """Least-squares line y = slope x + intercept and its R^2."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2 or np.ptp(x) == 0:
        return None
    slope, intercept = np.polyfit(x, y, 1)
    ss_res = float(((y - (slope * x + intercept)) ** 2).sum())
    ss_tot = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    return Fit(float(slope), float(intercept), r2)


def check_outputs(outputs: Sequence[str] | None, source: str) -> None:
    """Refuse, before any work, an output that no result has."""

    keys = result_keys()
    for name in outputs or ():
        if name not in keys:
            hint = difflib.get_close_matches(name, keys, n=1)
            raise FibreError(f"{source}: unknown output {name!r}" + (f" (did you mean {hint[0]!r}?)" if hint else "")
                             + f"; choose from {', '.join(keys)}")


def run_sweep(base: Scenario, vary: Sequence[tuple[str, list[Any]]], zip_: bool = False,
              outputs: Sequence[str] | None = None, progress=None, source: str = "--vary",
              done: dict[str, Any] | None = None, scheduler: str | None = None) -> SweepResult:
    """Expand, run every point not in ``done`` (results by point name) as one batch (or as batches
    on the Dask cluster at ``scheduler``), fit when one number varies.

    Ctrl-C raises ``errors.Interrupted`` with the finished points as ``partial`` (a SweepResult)."""

    points = expand(base, vary, zip_, source)
    check_outputs(outputs, source)
    done = dict(done or {})
    todo = [p for p in points if p.scenario.name not in done]
    outputs = list(outputs or DEFAULT_OUTPUTS)
    paths = [p for p, _ in vary]
    try:  # a diverged point is kept, marked
        fresh = execute([p.scenario for p in todo], [source] * len(todo), progress=progress, scheduler=scheduler,
                        spread=8)
    except Interrupted as exc:
        done.update({p.scenario.name: r for p, r in zip(todo, exc.results) if r is not None})
        kept = [p for p in points if p.scenario.name in done]
        raise Interrupted(partial=SweepResult(paths, kept, [done[p.scenario.name] for p in kept],
                                              outputs=outputs)) from None
    done.update({p.scenario.name: r for p, r in zip(todo, fresh)})
    results = [done[p.scenario.name] for p in points]
    sr = SweepResult(paths, points, results, outputs=outputs)
    numeric = [p for p in sr.paths if all(p in pt.params for pt in points)]
    if len(sr.paths) == 1 and numeric:
        path = numeric[0]
        x = np.array([display(path, pt.params[path])[0] for pt in points])
        try:  # Ctrl-C while fitting keeps every point
            for name in outputs:
                values = [r.as_dict().get(name) for r in results]
                if not all(v is None or isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                    continue  # a text output (failure_mode, curve_type) is tabulated, not fitted
                y = np.array([np.nan if v is None else v for v in values], float)
                fit = linear_fit(x, y)
                if fit is not None:
                    sr.fits[name] = fit
        except KeyboardInterrupt:
            raise Interrupted(partial=SweepResult(paths, points, results, outputs=outputs)) from None
    return sr


def spec_from_scenario(scn: Scenario, source: str) -> tuple[list[tuple[str, list[Any]]], bool, list[str] | None]:
    """Read a ``sweep:`` block: {vary: {path: [values]}, zip: bool, outputs: [...]}."""
    block = scn.sweep or {}
    unknown = set(block) - {"vary", "zip", "outputs"}
    if unknown:
        raise ScenarioError(source, f"sweep.{sorted(unknown)[0]}", "unknown key (use vary, zip, outputs)")
    vary = block.get("vary") or {}
    if not isinstance(vary, dict):
        raise ScenarioError(source, "sweep.vary", "must map parameter paths to lists of values")
    pairs = []
    for path, values in vary.items():
        if not isinstance(path, str):
            raise ScenarioError(source, "sweep.vary", f"{path!r} is not a dotted parameter path such as fibre.length")
        if not isinstance(values, list) or not values:
            raise ScenarioError(source, f"sweep.vary.{path}", "must be a non-empty list of values")
        pairs.append((path, values))
    zip_, outputs = block.get("zip", False), block.get("outputs")
    if not isinstance(zip_, bool):
        raise ScenarioError(source, "sweep.zip", f"must be true or false, got {zip_!r}")
    if outputs is not None and not (isinstance(outputs, list) and outputs and all(isinstance(o, str) for o in outputs)):
        raise ScenarioError(source, "sweep.outputs", f"must be a non-empty list of result keys, got {outputs!r}")
    return pairs, zip_, outputs


# ------------------------------------------------------------------ its files
FILE = "sweep.json"  # also read back for --resume


def sweep_doc(sweep: SweepResult) -> dict[str, Any]:
    """sweep.json without its partial state and provenance (what ``fibre sweep --json`` prints)."""
    points = []
    for pt, r in zip(sweep.points, sweep.results):
        params = {p: {"value": display(p, v)[0], "unit": display(p, v)[1], "si": v} for p, v in pt.params.items()}
        points.append({"parameters": params, **r.as_dict()})
    return {"parameters": sweep.paths, "points": points,
            "fit": {k: {"slope": f.slope, "intercept": f.intercept, "r2": f.r2} for k, f in sweep.fits.items()}}


def write_sweep(out: Path, sweep: SweepResult, scn: Scenario, missing: list[str] | None = None) -> None:
    """sweep.csv, sweep.json and one plot per output: against the parameter (with the fitted line when
    there is one) when one number varies, a heat map over a full grid of two.

    With ``missing`` (an interrupted sweep) the files hold the completed points
    and sweep.json says ``partial: true`` and which points are missing.
    """

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = sweep.rows()
    cols = list(rows[0]) if rows else ["name"]
    atomic_write(out / "sweep.csv", csv_text(cols, [[r[c] for c in cols] for r in rows]))
    doc = {**sweep_doc(sweep), "partial": bool(missing), "missing": missing or [], "provenance": provenance(scn.seed)}
    atomic_write(out / FILE, to_json(doc))
    write_resolved(out, scn)
    if missing or not rows:
        return

    numeric = [p for p in sweep.paths if all(p in pt.params for pt in sweep.points)]
    plotted = [o for o in sweep.outputs  # text outputs (failure_mode, curve_type) are tabulated only
               if all(v is None or isinstance(v, (int, float)) and not isinstance(v, bool)
                      for v in (r.as_dict().get(o) for r in sweep.results))]
    if len(sweep.paths) == 1 and numeric:
        path = sweep.paths[0]
        x = [pt.params[path] for pt in sweep.points]

        # a yarn of one diameter: its theory, and the helix angle above; else the kind's closed forms
        twisted = path == "fibre.twist" and scn.fibre.strands > 1 and isinstance(scn.fibre.diameter, float)
        top = {"top": yarn.angle_scale(scn, x)} if twisted else {}
        for name in plotted:
            y = [r.as_dict()[name] for r in sweep.results]
            fit = sweep.fits.get(name)
            theory = yarn.sweep_theory(scn, name, x) if twisted else \
                kinds.get(scn.test.kind).sweep_theory(scn, path, name, x)
            plots.draw(out / f"sweep_{name}.png", lambda: plots.sweep_figure(
                path, x, y, name, f"{scn.name}: {display_name(name)} against {parameter(path)[0]}",
                fit=fit.__dict__ if fit else None, fit_factor=display(path, 1.0)[0], theory=theory,
                paper=figure8_points(scn, path, name), **top))
    elif len(sweep.paths) == 2 and len(numeric) == 2:
        grid = [(pt.params[numeric[0]], pt.params[numeric[1]]) for pt in sweep.points]
        xs, ys = {g[0] for g in grid}, {g[1] for g in grid}
        if len(set(grid)) == len(grid) == len(xs) * len(ys):  # a full cartesian grid: one heat map per output
            for name in plotted:
                values = {g: r.as_dict()[name] for g, r in zip(grid, sweep.results)}
                plots.draw(out / f"sweep_{name}.png", lambda: plots.heatmap_figure(
                    (numeric[0], numeric[1]), [g[0] for g in grid], [g[1] for g in grid], values, name,
                    f"{scn.name}: {display_name(name)} over {parameter(numeric[0])[0]} and {parameter(numeric[1])[0]}"))


def read_saved(path: Path) -> dict[str, Any]:
    """The points a sweep.json (complete or partial) holds, checked, as results by point name."""

    points = read(path, points=(list[saved_result()], ...))["points"]
    return {p["name"]: Result.from_dict({k: v for k, v in p.items() if k != "parameters"}) for p in points}
