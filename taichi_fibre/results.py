"""Results and curves of virtual tests, and their writers.

Every key names its unit. Files are written atomically (a temporary file in
the same folder, then a rename), so an interrupted run leaves no half file.
"""
from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .units import display

# Outcomes that are no result, beside the kernel's: what each means, for messages.
UNFINISHED = {
    "max_steps": "ended at the step cap before its stop rule",
    "diverged": "diverged (non-finite forces or energy)",
    "broken": "broke before it reached a static state, so there is no static measure",
    "broken_before_target": "broke before it reached the target stress",
    "not_sliding": "never slid steadily over its drum, so there is no tension ratio",
}
STATUSES = ("done", "running", *UNFINISHED)

CURVE_COLUMNS = ["step", "time_s", "extension_mm", "force_N", "reaction_N", "stress_MPa", "strain_percent",
                 "tip_deflection_mm", "twist_rad", "kinetic_energy_J", "contacts"]


@dataclass
class Curve:
    """The recorded load-extension curve (arrays, units in the names)."""

    step: np.ndarray
    time_s: np.ndarray
    extension_mm: np.ndarray
    force_N: np.ndarray
    reaction_N: np.ndarray
    stress_MPa: np.ndarray
    strain_percent: np.ndarray
    tip_deflection_mm: np.ndarray
    twist_rad: np.ndarray
    kinetic_energy_J: np.ndarray
    contacts: np.ndarray  # the ball pairs touching (a count, no unit), bonded or not

    def table(self) -> np.ndarray:
        return np.column_stack([getattr(self, c) for c in CURVE_COLUMNS])

    def to_frame(self):
        """The curve as a pandas DataFrame, one row per record, the columns of curve.csv
        (``pip install 'taichi-fibre[pandas]'``)."""
        pd = pandas()
        return pd.DataFrame({c: np.asarray(getattr(self, c)) for c in CURVE_COLUMNS})

    def __repr__(self) -> str:
        n = len(self.step)
        if n == 0:
            return "Curve: no records"
        k = int(np.argmax(self.force_N))
        return "\n".join([
            f"Curve: {n} records, steps {int(self.step[0])}..{int(self.step[-1])}, "
            f"time {_g(self.time_s[0])}..{_g(self.time_s[-1])} s",
            f"  extension {_g(self.extension_mm.min())}..{_g(self.extension_mm.max())} mm; maximum force "
            f"{_g(self.force_N[k])} N ({_g(self.stress_MPa[k])} MPa) at {_g(self.extension_mm[k])} mm",
            f"  columns: {', '.join(CURVE_COLUMNS[:6])},",
            f"           {', '.join(CURVE_COLUMNS[6:])}",
            "  .table(): NumPy array; .to_frame(): pandas DataFrame"])


@dataclass
class Result:
    """One virtual test. ``elongation_mm`` is the extension at maximum force."""

    name: str
    kind: str
    status: str
    n_balls: int
    length_mm: float
    gauge_length_mm: float
    diameter_mm: float
    max_force_N: float
    max_stress_MPa: float
    elongation_mm: float
    extension_at_break_mm: float | None
    strain_percent: float
    gauge_strain_percent: float
    work_of_rupture_mJ: float
    modulus_GPa: float | None
    modulus_cN_per_tex: float | None
    failure_mode: str
    failed_bond: int | None
    broken_bonds: int
    steps: int
    simulated_time_s: float
    timestep_s: float
    speedup: float
    pull_velocity_mm_per_min: float
    simulated_pull_velocity_m_per_s: float
    quasi_static_imbalance: float | None
    wall_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)
    curve: Curve | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        return result_summary(self)

    def as_dict(self) -> dict[str, Any]:
        # its own fields are scalars: read them, not dataclasses.asdict (which deep-copies the curve's arrays)
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("curve", "extra")}
        out.update(self.extra)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Result":
        """Back from ``as_dict`` (a saved result; no curve)."""
        names = {f.name for f in fields(cls)} - {"curve", "extra"}
        return cls(**{k: v for k, v in d.items() if k in names},
                   extra={k: v for k, v in d.items() if k not in names})


# ---------------------------------------------------------------- summaries (repr) and DataFrames
def pandas():
    """pandas, or an ImportError that says how to get it (an optional dependency)."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("to_frame() needs pandas, an optional dependency: "
                          "pip install 'taichi-fibre[pandas]' (or pip install pandas)") from None
    return pd


def _g(value, digits: int = 4) -> str:
    """A number for a summary line: 4 significant digits, '-' for None (not measured)."""
    if value is None:
        return "-"
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.{digits}g}"
    return str(value)


def result_summary(r: "Result") -> str:
    """A few lines about a Result, every number with its unit (its ``repr``)."""
    ended = {"done": "done", "max_steps": "ended at solver.max_steps (no result)", "diverged": "diverged",
             "running": "running"}.get(r.status, r.status)
    lines = [f"Result {r.name!r}: {r.kind} test, {ended}",
             f"  fibre       {_g(r.length_mm)} mm long, {_g(r.diameter_mm)} mm diameter, {r.n_balls} balls "
             f"(gauge length (n-1)D {_g(r.gauge_length_mm)} mm)"]
    from . import kinds

    lines += kinds.get(r.kind).summary_lines(r)
    lines.append(f"  run         {r.steps} steps of {_g(r.timestep_s)} s = {_g(r.simulated_time_s)} s simulated "
                 f"(speed-up {_g(r.speedup)}), {_g(r.wall_time_s, 3)} s wall")
    lines.append(f"  curve       {len(r.curve.step)} records in .curve" if r.curve is not None else "  curve       none (a saved result)")
    return "\n".join(lines)


def _values(values, limit: int = 8) -> str:
    items = [_g(v) for v in values]
    return ", ".join(items if len(items) <= limit else [*items[:3], "...", *items[-3:]])


def sweep_summary(sw) -> str:
    """A few lines about a SweepResult (its ``repr``): the points in their display units, each output, the fits."""
    from .sweep import display

    lines = [f"SweepResult: {len(sw.points)} points over {', '.join(sw.paths)}"]
    for p in sw.paths:
        if all(p in pt.params for pt in sw.points):
            unit = display(p, 0.0)[1]
            lines.append(f"  {p} [{unit}]: {_values(display(p, pt.params[p])[0] for pt in sw.points)}"
                         if unit else f"  {p}: {_values(pt.params[p] for pt in sw.points)}")
    for name in sw.outputs:
        fit = sw.fits.get(name)
        line = f"  {name}: {_values(r.as_dict().get(name) for r in sw.results)}"
        if fit is not None:
            line += f"  (line: slope {_g(fit.slope)}, intercept {_g(fit.intercept)}, R^2 {_g(fit.r2)})"
        lines.append(line)
    lines.append("  .rows(): one dict per point; .results: the Results")
    return "\n".join(lines)


def calibration_summary(cal) -> str:
    """A few lines about a Calibration (its ``repr``): the calibrated values in their units, the error, the targets."""
    from .scenario import quantity_kind
    from .units import KINDS

    def value(path, v):  # in SI, as the calibration's files write it
        unit = KINDS.get(quantity_kind(path), ("",))[0].replace("*", " ")
        return f"{path} = {_g(v, 6)} {unit}".rstrip()

    best = cal.best
    rounds = f", {len(cal.rounds)} rounds" if cal.mode == "solve" else ""
    stress = f", stress {_g(best.stress_error_percent, 3)} %" if best.stress_error_percent is not None else ""
    tolerance = f" (tolerance {_g(cal.tolerance_percent, 3)} %)" if cal.mode != "grid" else ""
    return "\n".join([
        f"Calibration ({cal.mode}{rounds}, {len(cal.rows)} runs): " + "; ".join(value(p, v) for p, v in cal.calibrated.items()),
        f"  relative error (Eq. 4) {_g(best.relative_error_percent, 3)} % on the elongation{stress}{tolerance}",
        f"  measured: elongation {_g(display(cal.measured_elongation_m, 'length'))} mm, maximum stress "
        f"{_g(display(cal.measured_max_stress_Pa, 'pressure'))} MPa; simulated: "
        f"{_g(display(best.simulated_elongation_m, 'length'))} mm, {_g(display(best.simulated_max_stress_Pa, 'pressure'))} MPa",
        "  .rows: every candidate; .best: the chosen one"])


# Keys the runner adds to any kind's result: a rerun with every contact counted, a convergence check
RUN_KEYS = ("timestep_rerun", "convergence_percent", "convergence_force_percent", "convergence_elongation_percent",
            "convergence_speedup", "converged")


def result_keys() -> list[str]:
    """Every key of ``Result.as_dict()`` any test kind can give."""
    from . import kinds

    extra = dict.fromkeys([*(k for kind in kinds.KINDS.values() for k in kind.extra_keys), *RUN_KEYS])
    return [f.name for f in fields(Result) if f.name not in ("curve", "extra")] + list(extra)


def extract(batch, f: int, prepared, wall_time: float) -> Result:
    """Read fibre ``f`` of a finished batch into a Result: what every test reports, and what its kind adds.

    ``prepared``: the runner's Prepared of this fibre (scenario, plan, theory).
    """
    from .specimen import fibre_area
    scn, plan = prepared.scenario, prepared.plan
    rd = batch.reading(f)
    rec = batch.records(f)
    area = fibre_area(plan.diameter_m, plan.strands)  # all strands carry the load
    ext, force = rec["extension"], rec["force"]
    curve = Curve(
        step=rec["step"].astype(np.int64), time_s=rec["step"] * rd.timestep_s, extension_mm=display(ext, "length"),
        force_N=force, reaction_N=rec["reaction"], stress_MPa=display(force / area, "pressure"),
        strain_percent=display(ext / plan.length_m, "strain"), tip_deflection_mm=display(rec["tip"], "length"),
        twist_rad=rec["twist"], kinetic_energy_J=rec["kinetic"], contacts=rec["contacts"].astype(np.int64),
    )
    out = prepared.kind.outcome(batch, f, prepared, rd, rec, curve)
    peak = rd.peak_force_N if rd.peak_force_N is not None else 0.0
    elong = out.elongation_m
    extra: dict[str, Any] = {}
    if rd.broken_bonds:
        extra["break_step"] = rd.break_step
        extra["break_time_s"] = rd.break_step * plan.timestep_s
    extra.update(out.extra)
    result = Result(
        name=scn.name, kind=plan.kind, status=out.status, n_balls=plan.n_balls,
        length_mm=display(plan.length_m, "length"), gauge_length_mm=display(plan.gauge_length_m, "length"),
        diameter_mm=display(plan.diameter_m, "length"),
        max_force_N=peak, max_stress_MPa=display(peak / area, "pressure"), elongation_mm=display(float(elong), "length"),
        extension_at_break_mm=display(rd.extension_at_break_m, "length") if rd.broken_bonds else None,
        strain_percent=display(float(elong) / plan.length_m, "strain"),
        gauge_strain_percent=display(float(elong) / plan.gauge_length_m, "strain"),
        work_of_rupture_mJ=display(rd.work_at_peak_J, "energy"),
        modulus_GPa=display(out.modulus_Pa, "modulus") if out.modulus_Pa is not None else None,
        modulus_cN_per_tex=display(out.modulus_Pa / scn.fibre.density, "specific_modulus")
        if out.modulus_Pa is not None else None,
        failure_mode=rd.failure_mode, failed_bond=rd.first_broken_bond, broken_bonds=rd.broken_bonds,
        steps=rd.steps, simulated_time_s=float(rd.steps * rd.timestep_s),
        timestep_s=plan.timestep_s, speedup=plan.speedup,
        pull_velocity_mm_per_min=display(plan.pull_velocity_m_per_s, "velocity"),
        simulated_pull_velocity_m_per_s=plan.simulated_pull_velocity_m_per_s,
        quasi_static_imbalance=out.imbalance, wall_time_s=wall_time, extra=extra, curve=curve,
    )
    measures = prepared.kind.measures
    for key in DERIVED if measures is not None else ():
        if key not in measures:
            setattr(result, key, None)
    return result if result.status == "done" else unfinished(result)


# What a test that did not reach its stop rule cannot claim: the properties derived from its curve.
DERIVED = ("max_force_N", "max_stress_MPa", "elongation_mm", "extension_at_break_mm", "strain_percent",
           "gauge_strain_percent", "work_of_rupture_mJ", "modulus_GPa", "modulus_cN_per_tex")
# (the quasi-static verdict too: there is no result for it to vouch for; the measures stay, they describe the run)
DERIVED_EXTRA = ("curve_type", "tip_deflection_mm", "twist_rad", "target_stress_MPa", "cycles", "failure_tip_force_N",
                 "failure_end_torque_N_m", "quasi_static")


def unfinished(result: Result) -> Result:
    """The result of a test that did not reach its stop rule (``status`` in UNFINISHED): its curve
    and counts, no derived properties."""
    for key in DERIVED:
        setattr(result, key, None)
    for key in DERIVED_EXTRA:
        if key in result.extra:
            result.extra[key] = None
    return result


# ---------------------------------------------------------------- writers
def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (mode per the umask)."""
    from .folders import write_text

    write_text(path, text)


def to_json(data: Any) -> str:
    def default(o):
        if isinstance(o, np.bool_):
            return bool(o)
        if isinstance(o, (np.integer,)):
            return int(o)
        if isinstance(o, (np.floating,)):
            return float(o)
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(type(o))

    return json.dumps(data, indent=2, default=default, allow_nan=False) + "\n"


def csv_text(columns: list[str], rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow([f"{v + 0.0:.10g}" if isinstance(v, float) else v for v in row])  # + 0.0: no "-0"
    return buf.getvalue()


def curve_csv(curve: Curve) -> str:
    return csv_text(CURVE_COLUMNS, curve.table().tolist())
