"""Calibration (Sadek et al. 2014, section 3.2.2), built on batched runs.

The paper's procedure: pull until the fibre stress reaches the measured
maximum stress, record the extension, compare with the measured elongation
through RE = |e_m - e_s| * 100 / e_m (Eq. 4). Grid mode evaluates given
candidates; solve mode brackets the value, each round evaluating several
candidates as one batch. Two targets at once (bond modulus and tensile
strength) use real breakage (first_break) and match the measured maximum
stress and elongation together.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import FibreError, ScenarioError, Unfinished
from .scenario import Scenario, get_path
from . import kinds, plots, units
from .errors import Interrupted
from .executor import execute
from .output import Saved, provenance, read_saved as read, write_resolved
from .results import UNFINISHED, atomic_write, calibration_summary, csv_text, to_json
from .loading import MAX_STRAIN  # a candidate whose expected strain at the measured stress exceeds it: not widened to
from .runner import derive_plans
from .sweep import display as shown
from .scenario import quantity_kind


def relative_error(measured: float, simulated: float) -> float:
    """Paper Eq. 4, in percent."""
    return abs(measured - simulated) * 100.0 / measured


@dataclass
class Row:
    values: dict[str, float]          # parameter path -> SI value
    simulated_elongation_m: float
    simulated_max_stress_Pa: float
    relative_error_percent: float      # on the elongation
    stress_error_percent: float | None = None
    result: Any = field(default=None, repr=False)
    # (elongation [mm], maximum stress [MPa]) as the run reported them and calibration.json keeps them: the
    # SI values are made from these, so that a resumed calibration writes bitwise what it read
    shown: tuple[float, float] | None = field(default=None, repr=False)

    @property
    def shown_values(self) -> tuple[float, float]:
        """(simulated elongation [mm], simulated maximum stress [MPa])."""
        return self.shown or (self.simulated_elongation_m * 1e3, self.simulated_max_stress_Pa * 1e-6)


@dataclass
class Calibration:
    parameters: list[str]
    measured_elongation_m: float
    measured_max_stress_Pa: float
    mode: str                          # "grid" or "solve"
    rows: list[Row]                    # every candidate evaluated, in order
    rounds: list[list[Row]]            # solve mode: the candidates of each round
    best: Row
    tolerance_percent: float

    @property
    def calibrated(self) -> dict[str, float]:
        return dict(self.best.values)

    def __repr__(self) -> str:
        return calibration_summary(self)


def _tensile(base: Scenario, **test) -> Scenario:
    """The scenario's fibre in a tensile test (what a calibration measures), whatever its own test."""

    return base.with_overrides({**kinds.as_kind(base.test, "tensile"), **{f"test.{k}": v for k, v in test.items()}})


def _stress_target(base: Scenario, max_stress: float) -> Scenario:
    return _tensile(base, stop="target_stress", target_stress=max_stress)


def _first_break(base: Scenario) -> Scenario:
    return _tensile(base, stop="first_break", target_stress=None)


def _key(values: dict[str, float]) -> tuple:
    return tuple(sorted((k, float(v)) for k, v in values.items()))


class Evaluator:
    """Runs candidates as batches; remembers every row (a resumed calibration starts from saved rows)."""

    def __init__(self, base: Scenario, e_m: float, s_m: float, progress=None, source: str = "<calibrate>",
                 cache: dict[tuple, "Row"] | None = None, scheduler: str | None = None):
        self.base, self.e_m, self.s_m, self.progress, self.source = base, e_m, s_m, progress, source
        self.scheduler = scheduler  # a Dask scheduler address: candidates run on its workers
        self.cache = dict(cache or {})
        self.evaluated: list[Row] = []

    def __call__(self, candidates: Sequence[dict[str, float]]) -> list[Row]:
        """The rows of ``candidates``; Ctrl-C raises ``errors.Interrupted`` with every row evaluated so far
        as ``partial``."""

        todo = [c for c in candidates if _key(c) not in self.cache]
        try:
            scns = [self.base.with_overrides({**c, "name": f"{self.base.name}-candidate-{i}"}, self.source)
                    for i, c in enumerate(todo)]
            results = execute(scns, [self.source] * len(scns), progress=self.progress, scheduler=self.scheduler,
                              spread=2, raise_on_divergence=True)
        except Interrupted as exc:
            self._keep(todo, exc.results)
            raise Interrupted(partial=self.evaluated) from None
        except KeyboardInterrupt:
            raise Interrupted(partial=self.evaluated) from None
        self._keep(todo, results)
        rows = [self.cache[_key(c)] for c in candidates]
        return [Row(dict(c), r.simulated_elongation_m, r.simulated_max_stress_Pa, r.relative_error_percent,
                    r.stress_error_percent, r.result, r.shown) for c, r in zip(candidates, rows)]

    def _keep(self, candidates, results) -> None:
        for values, r in zip(candidates, results):
            if r is None:
                continue
            if r.status != "done":
                raise Unfinished(f"{self.source}: the candidate {values} {UNFINISHED.get(r.status, r.status)} "
                                 f"(status {r.status}): it cannot be calibrated")
            e_s = r.elongation_mm * 1e-3
            s_s = r.max_stress_MPa * 1e6
            stress_err = relative_error(self.s_m, s_s) if len(values) > 1 else None
            row = Row(dict(values), e_s, s_s, relative_error(self.e_m, e_s), stress_err, r,
                      (r.elongation_mm, r.max_stress_MPa))
            self.cache[_key(values)] = row
            self.evaluated.append(row)


def _score(row: Row) -> float:
    return max(row.relative_error_percent, row.stress_error_percent or 0.0)


def grid(base: Scenario, parameter: str, values: Sequence[float], measured_elongation: float,
         measured_max_stress: float, progress=None, source: str = "<calibrate>", cache=None,
         scheduler=None) -> Calibration:
    """Table 3 style: one row per candidate value, stopping at the measured maximum stress."""
    if not values:
        raise ScenarioError(source, "grid", "the grid is empty")
    for v in values:
        if not v > 0:
            raise ScenarioError(source, "grid", f"grid values must be positive, got {v:g}")
    scn = _stress_target(base, measured_max_stress)
    ev = Evaluator(scn, measured_elongation, measured_max_stress, progress, source, cache, scheduler)
    rows = ev([{parameter: float(v)} for v in values])
    best = min(rows, key=_score)
    return Calibration([parameter], measured_elongation, measured_max_stress, "grid", rows, [rows], best, 0.0)


# The widest bracket an automatic search tries: [v/2, 2v] widened WIDENINGS - 1 times by 2 each way.
WIDENINGS = 14
# A target is refused before the search when it lies beyond what the bracket is expected to reach (each
# end's plan: its closed-form elongation at the target stress) by more than this factor: 1 % for one
# straight strand, whose closed form is exact; half as much again where it is an estimate (a crimp's
# bending, a bundle's or a yarn's strands add compliance).
REACH_MARGIN_EXACT, REACH_MARGIN = 1.01, 1.5


def _reachable(scn: Scenario, parameter: str, lo: float, hi: float, e_m: float, source: str,
               widenings: int) -> list[tuple[float, float]]:
    """The brackets the search may try: [lo, hi] widened by 2 each way each time, at most ``widenings``
    of them, each end held where the next would not be a valid scenario or its expected strain at the
    target stress would exceed MAX_STRAIN. Refuses (exit 2, before any run) a measured elongation
    ``e_m`` that the widest is not expected to reach (``REACH_MARGIN``)."""

    def expected(v: float) -> float | None:
        try:
            plan = derive_plans([scn.with_overrides({parameter: v}, source)], source)[0]
        except FibreError:
            return None
        return plan.expected_extension_m if plan.expected_extension_m <= MAX_STRAIN * plan.gauge_length_m else None

    sides = []
    for end, factor in ((lo, 0.5), (hi, 2.0)):
        side = [(end, expected(end))]
        while len(side) < widenings and side[-1][1] is not None:
            side.append((side[-1][0] * factor, expected(side[-1][0] * factor)))
        sides.append([row for row in side if row[1] is not None])
    if not all(sides):
        raise ScenarioError(source, parameter, f"the bracket's end {lo if not sides[0] else hi:.4g} is no test the model "
                                               f"can run (refused, or a strain beyond {100 * MAX_STRAIN:g} % at the "
                                               f"measured stress)")
    reach = [e for side in sides for _, e in side]
    fibre = scn.fibre
    margin = REACH_MARGIN_EXACT if fibre.strands == 1 and fibre.crimp is None and fibre.twist is None else REACH_MARGIN
    if not min(reach) / margin <= e_m <= max(reach) * margin:
        raise ScenarioError(source, "measured_elongation",
                            f"{e_m * 1e3:.4g} mm cannot be reached: {parameter} from {sides[0][-1][0]:.4g} to "
                            f"{sides[1][-1][0]:.4g} is expected to give {min(reach) * 1e3:.4g} to "
                            f"{max(reach) * 1e3:.4g} mm at the measured stress (at most a strain of "
                            f"{100 * MAX_STRAIN:g} %, the model's range)")
    n = max(len(side) for side in sides)
    return [(sides[0][min(k, len(sides[0]) - 1)][0], sides[1][min(k, len(sides[1]) - 1)][0]) for k in range(n)]


def solve(base: Scenario, parameter: str, measured_elongation: float, measured_max_stress: float,
          tolerance_percent: float = 0.1, bracket: tuple[float, float] | None = None, per_round: int = 4,
          max_rounds: int = 30, progress=None, source: str = "<calibrate>", cache=None,
          scheduler=None) -> Calibration:
    """Find the value whose simulated elongation matches the measured one to ``tolerance_percent``.

    Each round evaluates ``per_round`` candidates spread over the current
    bracket as one batch and keeps the sub-interval where the elongation
    crosses the measured one. Without a bracket one is found by widening
    [v/2, 2v] around the scenario's value, up to a factor 2^WIDENINGS each way
    and no further than candidates the model can run (``_reachable``, which
    refuses a target none of them is expected to reach before any run).
    """
    scn = _stress_target(base, measured_max_stress)
    e_m = measured_elongation
    rows: list[Row] = []
    rounds: list[list[Row]] = []

    ev = Evaluator(scn, e_m, measured_max_stress, progress, source, cache, scheduler)

    def run(values):
        r = ev([{parameter: float(v)} for v in values])
        rows.extend(r)
        rounds.append(r)
        return r

    if bracket is None:
        v0 = float(get_path(base, parameter))
        lo, hi = v0 / 2.0, v0 * 2.0
    else:
        lo, hi = map(float, bracket)
        if not (0 < lo < hi):
            raise ScenarioError(source, "bracket", f"needs 0 < low < high, got [{lo:g}, {hi:g}]")
    brackets = _reachable(scn, parameter, lo, hi, e_m, source, 1 if bracket is not None else WIDENINGS)
    for k, (lo, hi) in enumerate(brackets):
        ends = run([lo, hi])
        r_lo, r_hi = (row.simulated_elongation_m - e_m for row in ends)
        if r_lo * r_hi <= 0:
            break
        if k + 1 == len(brackets):
            raise FibreError(
                f"{source}: cannot bracket {parameter}: simulated elongation is "
                f"{ends[0].simulated_elongation_m * 1e3:.4g} mm at {lo:.4g} and "
                f"{ends[1].simulated_elongation_m * 1e3:.4g} mm at {hi:.4g}, "
                f"measured {e_m * 1e3:.4g} mm")
    best = min(rows, key=_score)
    while best.relative_error_percent > tolerance_percent and len(rounds) < max_rounds:
        xs = np.linspace(lo, hi, per_round + 2)[1:-1]
        inner = run(xs)
        grid_x = [lo, *xs, hi]
        res = [r_lo, *(row.simulated_elongation_m - e_m for row in inner), r_hi]
        for i in range(len(grid_x) - 1):
            if res[i] * res[i + 1] <= 0:
                lo, hi, r_lo, r_hi = grid_x[i], grid_x[i + 1], res[i], res[i + 1]
                break
        best = min(rows, key=_score)
    return Calibration([parameter], e_m, measured_max_stress, "solve", rows, rounds, best, tolerance_percent)


def solve_two(base: Scenario, measured_elongation: float, measured_max_stress: float,
              tolerance_percent: float = 0.1, per_round: int = 3, max_rounds: int = 30, progress=None,
              source: str = "<calibrate>", parameters: tuple[str, str] = ("bond.modulus", "bond.tensile_strength"),
              cache=None, scheduler=None) -> Calibration:
    """Bond modulus and tensile strength together, with real breakage.

    Each round evaluates a per_round x per_round grid of (modulus, strength)
    as one batch; the strength bracket is narrowed on the maximum stress and
    the modulus bracket on the elongation (each along the row or column
    nearest the best candidate). The shear strength follows the tensile one
    (tau_c = sigma_c, as in the paper).
    """
    p_mod, p_str = parameters
    scn = _first_break(base)
    e_m, s_m = measured_elongation, measured_max_stress
    rows: list[Row] = []
    rounds: list[list[Row]] = []
    m0 = float(get_path(base, p_mod))
    brackets = {p_mod: [m0 / 4.0, m0 * 4.0], p_str: [s_m / 2.0, s_m * 2.0]}
    # the moduli its widening (by 1.5, up to 8 times) can reach, within 2^6 of the first bracket's ends:
    # a measured elongation none of them is expected to give at the measured stress is refused at once
    _reachable(_stress_target(base, s_m), p_mod, m0 / 4.0, m0 * 4.0, e_m, source, 6)

    def values_for(p):
        lo, hi = brackets[p]
        return list(np.linspace(lo, hi, per_round))

    best = None
    widened = {p_mod: 0, p_str: 0}
    ev = Evaluator(scn, e_m, s_m, progress, source, cache, scheduler)
    for _ in range(max_rounds):
        mods, strs = values_for(p_mod), values_for(p_str)
        cands = [{p_mod: m, p_str: s, "bond.shear_strength": s} for m in mods for s in strs]
        got = ev(cands)
        for row in got:
            row.values.pop("bond.shear_strength", None)
        rows.extend(got)
        rounds.append(got)
        best = min(rows, key=_score)
        if _score(best) <= tolerance_percent:
            break
        table = {(row.values[p_mod], row.values[p_str]): row for row in got}
        # strength: along the column of moduli nearest the best modulus
        m_near = min(mods, key=lambda m: abs(m - best.values[p_mod]))
        stress_res = [table[(m_near, s)].simulated_max_stress_Pa - s_m for s in strs]
        s_near = min(strs, key=lambda s: abs(s - best.values[p_str]))
        elong_res = [table[(m, s_near)].simulated_elongation_m - e_m for m in mods]
        for p, xs, res in ((p_str, strs, stress_res), (p_mod, mods, elong_res)):
            for i in range(len(xs) - 1):
                if res[i] * res[i + 1] <= 0:
                    brackets[p] = [xs[i], xs[i + 1]]
                    break
            else:
                # the other parameter moved the crossing out: widen around the best
                widened[p] += 1
                if widened[p] > 8:
                    raise FibreError(f"{source}: cannot bracket {p} between {xs[0]:.4g} and {xs[-1]:.4g}")
                brackets[p] = [best.values[p] / 1.5, best.values[p] * 1.5]
    return Calibration([p_mod, p_str], e_m, s_m, "solve", rows, rounds, best, tolerance_percent)


def from_spec(base: Scenario, spec, grid_values: Sequence[Any] | None = None, force_solve: bool = False,
              progress=None, source: str = "<calibrate>", cache=None, scheduler=None) -> Calibration:
    """Run the calibration a scenario's ``calibrate:`` block (or the CLI) asks for."""

    if spec.targets == "stress_and_elongation":
        return solve_two(base, spec.measured.elongation, spec.measured.max_stress, spec.tolerance_percent,
                         per_round=max(2, min(spec.candidates_per_round, 5)), progress=progress, source=source,
                         cache=cache, scheduler=scheduler)
    if not isinstance(get_path_safe(base, spec.parameter, source), float):
        raise ScenarioError(source, "calibrate.parameter", f"{spec.parameter!r} is not a numeric scenario parameter")
    if spec.parameter == "fibre.diameter" and base.fibre.diameter_profile is not None:
        raise ScenarioError(source, "calibrate.parameter", "fibre.diameter is only the nominal diameter of the stress "
                                                           "with fibre.diameter_profile (the balls follow the profile)")
    kind = quantity_kind(spec.parameter)

    def si(v, field_name):
        # text (the --grid option, a YAML string) must carry the unit; Python numbers are SI
        text = units.unitless(v) if kind and isinstance(v, str) else None
        if text is not None:
            raise ScenarioError(source, field_name, units.missing_unit(text, kind))
        try:
            return units.to_si(v, kind) if kind else float(v)
        except (units.UnitError, ValueError) as exc:
            raise ScenarioError(source, field_name, str(exc)) from None

    values = grid_values if grid_values is not None else (None if force_solve else spec.grid)
    if values is not None and not force_solve:
        return grid(base, spec.parameter, [si(v, "calibrate.grid") for v in values], spec.measured.elongation,
                    spec.measured.max_stress, progress, source, cache, scheduler)
    bracket = tuple(si(v, "calibrate.bracket") for v in spec.bracket) if spec.bracket else None
    return solve(base, spec.parameter, spec.measured.elongation, spec.measured.max_stress, spec.tolerance_percent,
                 bracket, spec.candidates_per_round, progress=progress, source=source, cache=cache,
                 scheduler=scheduler)


def get_path_safe(base: Scenario, path: str, source: str):
    try:
        return get_path(base, path)
    except ScenarioError:
        raise ScenarioError(source, "calibrate.parameter", f"{path!r}: no such parameter") from None


# ------------------------------------------------------------------ its files
FILE = "calibration.json"  # also read back for --resume


def row_doc(r: Row) -> dict[str, Any]:
    """A candidate as calibration.json keeps it."""
    elongation_mm, stress_MPa = r.shown_values
    return {"values": r.values, "simulated_elongation_mm": elongation_mm, "simulated_max_stress_MPa": stress_MPa,
            "relative_error_percent": r.relative_error_percent,
            **({"stress_error_percent": r.stress_error_percent} if r.stress_error_percent is not None else {})}


def calibration_doc(cal: Calibration) -> dict[str, Any]:
    """calibration.json without its provenance (what ``fibre calibrate --json`` prints)."""
    doc: dict[str, Any] = {
        "mode": cal.mode, "parameters": cal.parameters, "calibrated": cal.calibrated,
        "relative_error_percent": cal.best.relative_error_percent,
        "measured_elongation_mm": cal.measured_elongation_m * 1e3,
        "measured_max_stress_MPa": cal.measured_max_stress_Pa * 1e-6,
        "tolerance_percent": cal.tolerance_percent,
    }
    if cal.best.stress_error_percent is not None:
        doc["stress_error_percent"] = cal.best.stress_error_percent
    if cal.mode == "grid":
        doc["rows"] = [row_doc(r) for r in cal.rows]
    else:
        doc["rounds"] = [[row_doc(r) for r in rnd] for rnd in cal.rounds]
    doc["partial"] = False
    doc["evaluated"] = [row_doc(r) for r in cal.rows]
    return doc


def write_calibration(out: Path, cal: Calibration, scn: Scenario) -> None:
    """calibration.json, calibration.csv and calibration.png (simulated elongation against the parameter)."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = calibration_doc(cal)
    doc["provenance"] = provenance(scn.seed)
    atomic_write(out / FILE, to_json(doc))
    cols = [f"{p} [{shown(p, 0.0)[1]}]" if shown(p, 0.0)[1] else p for p in cal.parameters]
    cols += ["round", "measured_elongation_mm", "simulated_elongation_mm", "simulated_max_stress_MPa",
             "relative_error_percent"]
    rows = []
    for k, rnd in enumerate(cal.rounds):
        for row in rnd:
            rows.append([*(shown(p, row.values[p])[0] for p in cal.parameters), k, cal.measured_elongation_m * 1e3,
                         *row.shown_values, row.relative_error_percent])
    atomic_write(out / "calibration.csv", csv_text(cols, rows))
    write_resolved(out, scn)
    plots.draw(out / "calibration.png", lambda: plots.calibration_figure(cal, scn.name))


def write_partial_calibration(out: Path, rows: Sequence[Row], scn: Scenario) -> None:
    """An interrupted calibration: every candidate evaluated so far, for --resume."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"partial": True, "evaluated": [row_doc(r) for r in rows], "provenance": provenance(scn.seed)}
    atomic_write(out / FILE, to_json(doc))
    write_resolved(out, scn)


def read_saved(path: Path) -> dict[tuple, Row]:
    """The candidates a calibration.json (complete or partial) holds, checked, as an Evaluator cache."""

    class SavedRow(Saved):
        values: dict[str, float]
        simulated_elongation_mm: float
        simulated_max_stress_MPa: float
        relative_error_percent: float
        stress_error_percent: float | None = None

    cache = {}
    for r in read(path, evaluated=(list[SavedRow], ...))["evaluated"]:
        values = {k: float(v) for k, v in r["values"].items()}
        shown = (r["simulated_elongation_mm"], r["simulated_max_stress_MPa"])
        cache[_key(values)] = Row(values, shown[0] * 1e-3, shown[1] * 1e6, r["relative_error_percent"],
                                  r.get("stress_error_percent"), None, shown)
    return cache
