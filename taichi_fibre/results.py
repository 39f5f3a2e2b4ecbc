"""Results and curves of virtual tests, and their writers.

Every key names its unit. Files are written atomically (a temporary file in
the same folder, then a rename), so an interrupted run leaves no half file.
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .engine import layout as L

STATUS_NAMES = {L.DONE: "done", L.MAX_STEPS: "max_steps", L.DIVERGED: "diverged", L.RUNNING: "running"}
# Outcomes that are no result, beside the kernel's: what each means, for messages.
UNFINISHED = {
    "max_steps": "ended at the step cap before its stop rule",
    "diverged": "diverged (non-finite forces or energy)",
    "broken": "broke before it reached a static state, so there is no static measure",
    "broken_before_target": "broke before it reached the target stress",
}
STATUSES = ("done", "running", *UNFINISHED)
MODE_NAMES = {L.MODE_NONE: "none", L.MODE_TENSION: "tension", L.MODE_SHEAR: "shear"}

CURVE_COLUMNS = ["step", "time_s", "extension_mm", "force_N", "reaction_N", "stress_MPa", "strain_percent",
                 "tip_deflection_mm", "twist_rad", "kinetic_energy_J"]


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
        out = {k: v for k, v in asdict(self).items() if k not in ("curve", "extra")}
        out.update(self.extra)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Result":
        """Back from ``as_dict`` (a saved result; no curve)."""
        from dataclasses import fields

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
    if r.kind == "tensile":
        failure = "no bond broke" if r.failed_bond is None else \
            f"{r.failure_mode} failure of bond {r.failed_bond} (0 at the fixed end), {r.broken_bonds} broken"
        lines += [f"  maximum     {_g(r.max_force_N)} N, {_g(r.max_stress_MPa)} MPa",
                  f"  elongation  {_g(r.elongation_mm)} mm at maximum force ({_g(r.strain_percent)} % strain); "
                  f"extension at break {_g(r.extension_at_break_mm)} mm",
                  f"  modulus     {_g(r.modulus_GPa)} GPa ({_g(r.modulus_cN_per_tex)} cN/tex); "
                  f"work of rupture {_g(r.work_of_rupture_mJ)} mJ",
                  f"  failure     {failure}; curve type {r.extra.get('curve_type') or '-'}"]
    elif r.kind == "cantilever":
        lines.append(f"  tip         {_g(r.extra.get('tip_deflection_mm'))} mm deflection "
                     f"(beam theory {_g(r.extra.get('theory_tip_deflection_mm'))} mm)")
    else:
        lines.append(f"  twist       {_g(r.extra.get('twist_rad'))} rad (theory T l/(G J) "
                     f"{_g(r.extra.get('theory_twist_rad'))} rad)")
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
        f"  measured: elongation {_g(cal.measured_elongation_m * 1e3)} mm, maximum stress "
        f"{_g(cal.measured_max_stress_Pa * 1e-6)} MPa; simulated: {_g(best.simulated_elongation_m * 1e3)} mm, "
        f"{_g(best.simulated_max_stress_Pa * 1e-6)} MPa",
        "  .rows: every candidate; .best: the chosen one"])


# The keys a result may carry beside the Result fields (``extract`` sets them by kind).
EXTRA_KEYS = ("break_step", "break_time_s", "curve_type", "quasi_static", "target_stress_MPa", "theory_elongation_mm",
              "tip_deflection_mm", "theory_tip_deflection_mm", "twist_rad", "theory_twist_rad")


def result_keys() -> list[str]:
    """Every key of ``Result.as_dict()`` any test kind can give."""
    from dataclasses import fields

    return [f.name for f in fields(Result) if f.name not in ("curve", "extra")] + list(EXTRA_KEYS)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def extract(batch, f: int, name: str, scn, plan, theory: dict[str, float], wall_time: float) -> Result:
    """Read fibre ``f`` of a finished batch into a Result.

    The initial modulus follows the rule of ``fibre measure`` (measure.initial_slope)
    on the recorded curve up to the maximum force.
    """
    from .measure import initial_slope

    fi, ff = batch.fi[f], batch.ff[f]
    nrec = int(min(fi[L.FI_REC_COUNT], batch.records.shape[1]))
    rec = batch.records[f, :nrec]
    area = plan.strands * math.pi * plan.diameter_m**2 / 4.0  # all strands carry the load
    ext = rec[:, L.RC_EXT]
    force = rec[:, L.RC_FORCE]
    stress = force / area
    strain = ext / plan.length_m
    curve = Curve(
        step=rec[:, L.RC_STEP].astype(np.int64), time_s=rec[:, L.RC_STEP] * ff[L.FF_DT], extension_mm=ext * 1e3,
        force_N=force, reaction_N=rec[:, L.RC_FORCE_FIXED], stress_MPa=stress * 1e-6,
        strain_percent=strain * 100.0, tip_deflection_mm=rec[:, L.RC_TIP] * 1e3,
        twist_rad=rec[:, L.RC_TWIST], kinetic_energy_J=rec[:, L.RC_KINETIC],
    )
    peak = float(ff[L.FF_PEAK_FORCE]) if math.isfinite(ff[L.FF_PEAK_FORCE]) else 0.0
    elong = ff[L.FF_EXT_PEAK]
    extra: dict[str, Any] = {}
    if scn.test.kind == "tensile" and scn.test.stop == "target_stress":
        elong = ff[L.FF_EXT_TARGET]
        extra["target_stress_MPa"] = scn.test.target_stress * 1e-6
    rise = rec[:, L.RC_STEP] <= fi[L.FI_PEAK_STEP]  # the curve up to the maximum force
    modulus = initial_slope(strain[rise], stress[rise], force[rise]) if scn.test.kind == "tensile" else None
    n_broken = int(fi[L.FI_N_BROKEN])
    if n_broken:
        extra["break_step"] = int(fi[L.FI_BREAK_STEP])
        extra["break_time_s"] = int(fi[L.FI_BREAK_STEP]) * plan.timestep_s
    if scn.test.kind == "tensile":
        extra["curve_type"] = virtual_curve_type(batch, f, curve, rise) if nrec > 2 else None
        if scn.solver.speedup != "auto" and plan.expected_steps < scn.solver.min_steps:  # --force-speedup
            extra["quasi_static"] = False
    imbalance = abs(peak - ff[L.FF_FORCE_FIXED_PEAK]) / peak if peak > 0 and scn.test.kind == "tensile" else None
    status = STATUS_NAMES[int(fi[L.FI_STATUS])]
    if status in ("done", "max_steps") and scn.test.kind != "tensile" and n_broken:
        status = "broken"  # a beam that broke: the fragment is no static deflection or twist
    if status == "done" and scn.test.kind == "tensile" and scn.test.stop == "target_stress" \
            and not ff[L.FF_EXT_TARGET] > 0.0:
        status = "broken_before_target"
    plain = scn.fibre.strands == 1 and scn.fibre.crimp is None and not scn.bond.weibull_modulus
    if scn.test.kind == "tensile" and plain:  # the closed form holds for a straight, uniform chain
        extra["theory_elongation_mm"] = theory["elongation_m"] * 1e3
    elif scn.test.kind == "tensile":
        pass
    elif scn.test.kind == "cantilever":
        extra["tip_deflection_mm"] = float(rec[-1, L.RC_TIP]) * 1e3 if nrec else None
        extra["theory_tip_deflection_mm"] = theory["tip_deflection_m"] * 1e3
    else:
        extra["twist_rad"] = float(rec[-1, L.RC_TWIST]) if nrec else None
        extra["theory_twist_rad"] = theory["twist_rad"]
    result = Result(
        name=name, kind=scn.test.kind, status=status, n_balls=plan.n_balls,
        length_mm=plan.length_m * 1e3, gauge_length_mm=plan.gauge_length_m * 1e3, diameter_mm=plan.diameter_m * 1e3,
        max_force_N=peak, max_stress_MPa=peak / area * 1e-6, elongation_mm=float(elong) * 1e3,
        extension_at_break_mm=float(ff[L.FF_EXT_BREAK]) * 1e3 if n_broken else None,
        strain_percent=float(elong) / plan.length_m * 100.0,
        gauge_strain_percent=float(elong) / plan.gauge_length_m * 100.0,
        work_of_rupture_mJ=float(ff[L.FF_WORK_PEAK]) * 1e3,
        modulus_GPa=modulus * 1e-9 if modulus is not None else None,
        modulus_cN_per_tex=modulus / scn.fibre.density / 1e4 if modulus is not None else None,
        failure_mode=MODE_NAMES[int(fi[L.FI_BREAK_MODE])],
        failed_bond=int(fi[L.FI_BROKEN_BOND]) if n_broken else None,
        broken_bonds=n_broken, steps=int(fi[L.FI_STEP]), simulated_time_s=float(fi[L.FI_STEP] * ff[L.FF_DT]),
        timestep_s=plan.timestep_s, speedup=plan.speedup,
        pull_velocity_mm_per_min=plan.pull_velocity_m_per_s * 6e4,
        simulated_pull_velocity_m_per_s=plan.simulated_pull_velocity_m_per_s,
        quasi_static_imbalance=_finite_or_none(imbalance) if imbalance is not None else None,
        wall_time_s=wall_time, extra=extra, curve=curve,
    )
    return result if status == "done" else unfinished(result)


# What a test that did not reach its stop rule cannot claim: the properties derived from its curve.
DERIVED = ("max_force_N", "max_stress_MPa", "elongation_mm", "extension_at_break_mm", "strain_percent",
           "gauge_strain_percent", "work_of_rupture_mJ", "modulus_GPa", "modulus_cN_per_tex")
DERIVED_EXTRA = ("curve_type", "tip_deflection_mm", "twist_rad", "target_stress_MPa")


def unfinished(result: Result) -> Result:
    """The result of a test that did not reach its stop rule (``status`` in UNFINISHED): its curve
    and counts, no derived properties."""
    for key in DERIVED:
        setattr(result, key, None)
    for key in DERIVED_EXTRA:
        if key in result.extra:
            result.extra[key] = None
    return result


def load_path_survives_first_break(batch, f: int) -> bool | None:
    """Whether the clamps are still joined by intact bonds with only the first broken bond removed."""
    first = int(batch.fi[f, L.FI_BROKEN_BOND])
    if first < 0:
        return None
    if batch.fi[f, L.FI_NGRIP] == 1:
        return False  # a single strand: every bond is on the only load path
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    bs = batch.bond_slice(f)
    pairs = batch.bond_balls[bs] - batch.fi[f, L.FI_BALL0]
    keep = np.ones(len(pairs), dtype=bool)
    keep[first] = False
    n = int(batch.fi[f, L.FI_NBALL])
    k = int(batch.fi[f, L.FI_NGRIP])
    g = coo_matrix((np.ones(keep.sum()), (pairs[keep, 0], pairs[keep, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    return bool(set(label[:k]) & set(label[-k:]))


def virtual_curve_type(batch, f: int, curve: Curve, rise: np.ndarray) -> str:
    """The paper's three curve types for a virtual fibre.

    gradual when the first break leaves the clamps joined (another strand
    still carries load), else brittle, linear or polynomial by the shape of
    the rise (measure.rise_shape). The load path decides rather than the
    curve after the break: there local damping acts on fragments in motion
    and the dynamic aftermath is no quasi-static measurement.
    """
    from .measure import rise_shape

    if load_path_survives_first_break(batch, f):
        return "gradual"
    return f"{rise_shape(curve.extension_mm[rise], curve.force_N[rise])}-brittle"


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
