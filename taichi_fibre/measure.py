"""Lab data: tensile-tester exports to the properties of Sadek et al. (2014), Table 1.

Per sample: fineness [tex] from mass and length; diameter from Eq. 1,
d = sqrt(4 f / (pi rho)); from the load-extension curve: maximum load,
maximum stress, specific stress, maximum strain and elongation at maximum
load, work of rupture (area under the curve from the start up to the maximum
load, see ``work_to_max``), modulus (least squares on the linear part, see
``modulus_window``) and the curve type. Per group: mean and SD; between two
groups: Student's t-test per property (scipy.stats.ttest_ind, equal
variances, p = 0.05).
"""
from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import units
from .errors import FibreError

DENSITY = 1480.0  # kg/m^3, hemp fibre particle density used in Eq. 1 (Lilholt and Lawther 2000)
PROPERTIES = ["fineness_tex", "diameter_mm", "max_load_N", "max_stress_MPa", "specific_stress_cN_per_tex",
              "max_strain_percent", "elongation_mm", "work_of_rupture_mJ", "modulus_cN_per_tex", "modulus_GPa"]
LOAD_UNITS = {"n": 1.0, "cn": 1e-2, "mn": 1e-3, "kn": 1e3}
EXTENSION_UNITS = {"mm": 1e-3, "m": 1.0, "cm": 1e-2, "um": 1e-6, "µm": 1e-6}


class CurveError(FibreError):
    """A curve file that cannot be read; reported per file, the others go on."""


@dataclass
class Curve:
    extension_m: np.ndarray
    load_N: np.ndarray


@dataclass
class Sample:
    id: str
    group: str
    mass_kg: float
    length_m: float
    gauge_length_m: float
    notes: str = ""
    discard: bool = False


@dataclass
class Measured:
    id: str
    group: str
    fineness_tex: float
    diameter_mm: float
    max_load_N: float
    max_stress_MPa: float
    specific_stress_cN_per_tex: float
    max_strain_percent: float
    elongation_mm: float
    work_of_rupture_mJ: float
    modulus_cN_per_tex: float | None
    modulus_GPa: float | None
    curve_type: str
    notes: str = ""


# ------------------------------------------------------------------ Eq. 1
def fineness_tex(mass_kg: float, length_m: float) -> float:
    """Mass per length in tex (g/km)."""
    return mass_kg * 1e3 / (length_m * 1e-3)


def diameter_from_fineness(tex: float, density: float = DENSITY) -> float:
    """Paper Eq. 1: d = sqrt(4 f / (pi rho)) [m], f in kg/m (1 tex = 1e-6 kg/m)."""
    return math.sqrt(4.0 * tex * 1e-6 / (math.pi * density))


# ------------------------------------------------------------------ reading curves
_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$")


def _split(line: str, delimiter: str) -> list[str]:
    if delimiter == " ":
        return line.split()
    return [c.strip() for c in next(csv.reader([line], delimiter=delimiter))]


def _delimiter(lines: list[str]) -> str:
    sample = "\n".join(lines[:50])
    for d in ("\t", ";"):
        if d in sample:
            return d
    if "," in sample:
        # "1,5 2,3" (decimal commas, spaces between) versus "1.5,2.3"
        numeric_lines = [ln for ln in lines if re.search(r"\d", ln)]
        if numeric_lines and all(len(ln.split()) >= 2 for ln in numeric_lines[-5:]):
            return " "
        return ","
    return " "


def _unit_in(text: str, table: dict[str, float]) -> str | None:
    t = text.lower().replace("[", "(").replace("]", ")")
    m = re.search(r"\(([^)]*)\)", t)
    token = (m.group(1) if m else t).strip()
    return token if token in table else None


def read_curve(path: Path) -> Curve:
    """Read a tester export: CSV or tab/semicolon/space separated, header lines, an optional
    units row, point or comma decimals; extension in mm (or m, cm, um), load in N (or cN, mN, kN)."""
    path = Path(path)
    try:
        lines = [ln.strip() for ln in path.read_text(encoding="utf-8-sig", errors="replace").splitlines()]
    except OSError as exc:
        raise CurveError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    lines = [ln for ln in lines if ln]
    if not lines:
        raise CurveError(f"{path}: empty file")
    delim = _delimiter(lines)
    rows, header = [], []
    for ln in lines:
        cells = _split(ln, delim)
        numeric = [c for c in cells if _NUMBER.match(c)]
        if numeric and len(numeric) == len([c for c in cells if c]):
            rows.append([float(c.replace(",", ".")) for c in cells if c])
        elif not rows:
            header.append(cells)
    if not rows:
        raise CurveError(f"{path}: no rows of numbers found")
    width = min(len(r) for r in rows)
    if width < 2:
        raise CurveError(f"{path}: only one column; need extension and load")
    data = np.array([r[:width] for r in rows])

    # which column is which, and in which unit
    ext_col, load_col = 0, 1
    names = header[-2] if len(header) >= 2 else (header[-1] if header else [])
    unit_row = header[-1] if len(header) >= 2 else []
    for i, name in enumerate(names[:width]):
        low = name.lower()
        if any(k in low for k in ("ext", "elong", "displ", "position")):
            ext_col = i
        elif any(k in low for k in ("load", "force")):
            load_col = i
    def unit_of(col: int, table: dict[str, float], default: str, what: str, known: str) -> str:
        """From the column name ('Load (cN)') or the units row; an unreadable units-row entry is an error."""
        unit = default
        for row in (names, unit_row):
            cell = row[col] if col < len(row) else ""
            if not cell:
                continue
            found = _unit_in(cell, table)
            if found:
                unit = found
            elif row is unit_row:
                raise CurveError(f"{path}: unknown {what} unit {cell!r} (use {known})")
        return unit

    ext_unit = unit_of(ext_col, EXTENSION_UNITS, "mm", "extension", "mm, m, cm or um")
    load_unit = unit_of(load_col, LOAD_UNITS, "n", "load", "N, cN, mN or kN")
    ext = data[:, ext_col] * EXTENSION_UNITS[ext_unit]
    load = data[:, load_col] * LOAD_UNITS[load_unit]
    if len(ext) < 5:
        raise CurveError(f"{path}: only {len(ext)} points; a curve needs at least 5")
    if load.max() <= 0:
        raise CurveError(f"{path}: the load never rises above zero")
    if load.min() < -0.05 * load.max():
        raise CurveError(f"{path}: negative loads down to {load.min():.4g} N (more than 5 % of the maximum)")
    return Curve(ext, load)


# ------------------------------------------------------------------ properties
ONSET = 0.02  # the rise of a measured curve starts after the last point at or below 2 % of the maximum load


def work_to_max(extension: np.ndarray, load: np.ndarray) -> float:
    """Work of rupture [J]: the trapezoidal area under the load-extension curve from the first
    point to the maximum load (the rule of the virtual tests, whose work is taken at the peak).

    A flat zero-load start (slack) adds no area, and load noise averages out in the integral;
    a "first point where the slope reaches zero" rule stops at the first noise wiggle instead.
    """
    i_max = int(np.argmax(load))
    return float(np.trapezoid(load[: i_max + 1], extension[: i_max + 1]))


def onset_index(load: np.ndarray) -> int:
    """The last point before the maximum with load at or below ``ONSET`` of it (0 if none):
    where the slack, flat at zero load, ends and the rise begins."""
    i_max = int(np.argmax(load))
    low = np.nonzero(load[: i_max + 1] <= ONSET * load[i_max])[0]
    return int(low[-1]) if len(low) else 0


def modulus_window(load: np.ndarray, i_max: int) -> np.ndarray:
    """The linear part: points before the maximum with load between 10 % and 50 % of it
    (at least three points, else everything up to the maximum)."""
    peak = load[i_max]
    sel = np.zeros(len(load), dtype=bool)
    sel[: i_max + 1] = (load[: i_max + 1] >= 0.1 * peak) & (load[: i_max + 1] <= 0.5 * peak)
    if sel.sum() < 3:
        sel[: i_max + 1] = True
    return sel


def initial_slope(strain: np.ndarray, y: np.ndarray, load: np.ndarray) -> float | None:
    """Least-squares slope of ``y`` on ``strain`` over ``modulus_window`` (the linear part
    before the maximum load); None when there is nothing to fit."""
    if len(load) < 2 or not load.max() > 0:
        return None
    sel = modulus_window(load, int(np.argmax(load)))
    if sel.sum() < 2 or np.ptp(strain[sel]) == 0:
        return None
    return float(np.polyfit(strain[sel], y[sel], 1)[0])


def rise_shape(extension: np.ndarray, load: np.ndarray) -> str:
    """'polynomial' when the rise to the maximum stiffens (the secant slope from 50 % to 100 %
    of the maximum exceeds that from 0 to 50 % by more than 25 %), else 'linear'."""
    i_max = int(np.argmax(load))
    if i_max < 2:
        return "linear"
    peak = load[i_max]
    rise_e, rise_f = extension[: i_max + 1], load[: i_max + 1]
    half = int(np.clip(np.argmin(np.abs(rise_f - 0.5 * peak)), 1, i_max - 1))
    lower = (rise_f[half] - rise_f[0]) / max(rise_e[half] - rise_e[0], 1e-30)
    upper = (rise_f[i_max] - rise_f[half]) / max(rise_e[i_max] - rise_e[half], 1e-30)
    return "polynomial" if upper > 1.25 * lower else "linear"


def classify(extension: np.ndarray, load: np.ndarray) -> str:
    """linear-brittle, polynomial-brittle or gradual for a measured curve (paper section 2.3.1, Figure 4).

    gradual when, after the maximum, the load does not fall below 20 % of it
    within a further 5 % of the elongation at maximum (or never does): a fibre
    that fails strand by strand; otherwise brittle, of the ``rise_shape`` from the onset of load
    (``onset_index``: slack before it would look like a stiffening rise).
    """
    i_max = int(np.argmax(load))
    peak, e_peak = load[i_max], extension[i_max]
    after = slice(i_max, None)
    window = extension[after] <= e_peak * 1.05 + 1e-15
    if not np.any(load[after][window] < 0.2 * peak):
        return "gradual"
    i0 = onset_index(load)
    return f"{rise_shape(extension[i0:], load[i0:])}-brittle"


def properties(sample: Sample, curve: Curve, density: float = DENSITY) -> Measured:
    tex = fineness_tex(sample.mass_kg, sample.length_m)
    d = diameter_from_fineness(tex, density)
    area = math.pi * d**2 / 4.0
    ext, load = curve.extension_m, curve.load_N
    i_max = int(np.argmax(load))
    f_max, e_max = float(load[i_max]), float(ext[i_max])
    work = work_to_max(ext, load)
    strain = ext / sample.gauge_length_m
    slope = initial_slope(strain, load, load)  # N per unit strain
    return Measured(
        id=sample.id, group=sample.group, fineness_tex=tex, diameter_mm=d * 1e3, max_load_N=f_max,
        max_stress_MPa=f_max / area * 1e-6, specific_stress_cN_per_tex=f_max * 100.0 / tex,
        max_strain_percent=e_max / sample.gauge_length_m * 100.0, elongation_mm=e_max * 1e3,
        work_of_rupture_mJ=work * 1e3,
        modulus_cN_per_tex=slope * 100.0 / tex if slope is not None else None,
        modulus_GPa=slope / area * 1e-9 if slope is not None else None,
        curve_type=classify(ext, load), notes=sample.notes,
    )


# ------------------------------------------------------------------ sample table
def _column(header: list[str], *names: str) -> int | None:
    low = [h.lower().strip() for h in header]
    for i, h in enumerate(low):
        base = re.split(r"[\s(\[_]", h)[0]
        if base in names or h in names:
            return i
    return None


def _quantity(cell: str, header: str, kind: str, where: str) -> float:
    m = re.search(r"[(\[]([^)\]]+)[)\]]|_(mg|g|kg|mm|cm|m)$", header.strip())
    unit = (m.group(1) or m.group(2)) if m else None
    text = cell.strip().replace(",", ".")
    if unit and _NUMBER.match(cell.strip()):
        text = f"{text} {unit}"
    try:
        value = units.to_si(text, kind)
    except units.UnitError as exc:
        raise FibreError(f"{where}: {exc}") from None
    if not value > 0:
        raise FibreError(f"{where}: must be positive, got {cell!r}")
    return value


def read_samples(path: Path, gauge_length: float) -> list[Sample]:
    """The sample table: id, group, mass and length with units (in the cells or the header),
    optional gauge_length, notes and discard columns."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise FibreError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    delim = "\t" if "\t" in text.splitlines()[0] else (";" if ";" in text.splitlines()[0] else ",")
    rows = [r for r in csv.reader(io.StringIO(text), delimiter=delim) if any(c.strip() for c in r)]
    if len(rows) < 2:
        raise FibreError(f"{path}: needs a header row and at least one sample")
    header = rows[0]
    cols = {"id": _column(header, "id", "sample", "sample_id"), "group": _column(header, "group", "type"),
            "mass": _column(header, "mass"), "length": _column(header, "length"),
            "gauge": _column(header, "gauge", "gauge_length"), "notes": _column(header, "notes", "note"),
            "discard": _column(header, "discard", "discarded", "valid")}
    for key in ("id", "group", "mass", "length"):
        if cols[key] is None:
            raise FibreError(f"{path}: no '{key}' column in the header {header}")
    samples = []
    for n, row in enumerate(rows[1:], start=2):
        def cell(k, row=row):
            return row[cols[k]].strip() if cols[k] is not None and cols[k] < len(row) else ""

        where = f"{path}: row {n}"
        flag = cell("discard").lower()
        if cols["discard"] is not None and header[cols["discard"]].lower().startswith("valid"):
            discard = flag in ("0", "no", "false", "n")  # a 'valid' column: no means discard
        else:
            discard = flag in ("1", "yes", "true", "x", "y")
        samples.append(Sample(
            id=cell("id"), group=cell("group"),
            mass_kg=_quantity(cell("mass"), header[cols["mass"]], "mass", f"{where}, mass"),
            length_m=_quantity(cell("length"), header[cols["length"]], "length", f"{where}, length"),
            gauge_length_m=_quantity(cell("gauge"), header[cols["gauge"]], "length", f"{where}, gauge length")
            if cell("gauge") else gauge_length,
            notes=cell("notes"), discard=discard))
    return samples


# ------------------------------------------------------------------ the whole measurement
@dataclass
class Measurement:
    samples: list[Measured]
    errors: list[str]                      # one line per sample that could not be measured
    discarded: list[str]
    groups: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)   # group -> prop -> mean, sd, n
    ttests: dict[str, dict[str, Any]] = field(default_factory=dict)                # prop -> t, p, significant
    curve_types: dict[str, dict[str, float]] = field(default_factory=dict)
    curves: dict[str, Curve] = field(default_factory=dict, repr=False)   # sample id -> its curve

    def summary(self) -> dict[str, Any]:
        return {"groups": self.groups, "curve_types": self.curve_types, "t_tests": self.ttests,
                "errors": self.errors, "discarded": self.discarded}


def _curve_for(sample: Sample, curves: Sequence[Path], folder: Path) -> Path | None:
    for c in curves:
        if Path(c).stem == sample.id:
            return Path(c)
    for ext in (".csv", ".txt", ".tsv", ".dat"):
        p = folder / f"{sample.id}{ext}"
        if p.is_file():
            return p
    return None


def measure(samples_path: Path, curves: Sequence[Path] = (), gauge_length: float = 25e-3,
            density: float = DENSITY, alpha: float = 0.05) -> Measurement:
    from scipy import stats

    samples = read_samples(samples_path, gauge_length)
    folder = Path(samples_path).parent
    measured, errors, discarded, loaded = [], [], [], {}
    for s in samples:
        if s.discard:
            discarded.append(s.id)
            continue
        path = _curve_for(s, curves, folder)
        if path is None:
            errors.append(f"{s.id}: no curve file found (looked for {s.id}.csv/.txt/.tsv/.dat)")
            continue
        try:
            loaded[s.id] = read_curve(path)
            measured.append(properties(s, loaded[s.id], density))
        except CurveError as exc:
            errors.append(f"{s.id}: {exc}")
    if not measured:
        raise FibreError(f"{samples_path}: no sample could be measured: " + "; ".join(errors or ["none listed"]))
    m = Measurement(measured, errors, discarded, curves=loaded)
    by_group: dict[str, list[Measured]] = {}
    for r in measured:
        by_group.setdefault(r.group, []).append(r)
    for g, rows in by_group.items():
        m.groups[g] = {}
        for p in PROPERTIES:
            vals = np.array([getattr(r, p) for r in rows if getattr(r, p) is not None], float)
            m.groups[g][p] = {"mean": float(vals.mean()) if len(vals) else None,
                              "sd": float(vals.std(ddof=1)) if len(vals) > 1 else None, "n": int(len(vals))}
        types = [r.curve_type for r in rows]
        m.curve_types[g] = {t: types.count(t) / len(types) for t in ("linear-brittle", "polynomial-brittle", "gradual")}
    if len(by_group) == 2:
        (ga, ra), (gb, rb) = by_group.items()
        for p in PROPERTIES:
            a = [getattr(r, p) for r in ra if getattr(r, p) is not None]
            b = [getattr(r, p) for r in rb if getattr(r, p) is not None]
            if len(a) > 1 and len(b) > 1:
                t, pv = stats.ttest_ind(a, b, equal_var=True)
                if math.isfinite(t) and math.isfinite(pv):  # not when both groups have no spread
                    m.ttests[p] = {"groups": [ga, gb], "t": float(t), "p": float(pv), "significant": bool(pv < alpha)}
    return m


def samples_rows(m: Measurement) -> tuple[list[str], list[list[Any]]]:
    cols = list(asdict(m.samples[0]))
    return cols, [[getattr(r, c) for c in cols] for r in m.samples]


def targets_from_summary(summary: dict, group: str, source: str) -> dict[str, float]:
    """Calibration targets (SI) from a summary.json: the group's mean maximum stress and elongation."""
    groups = summary.get("groups", {})
    if group not in groups:
        raise FibreError(f"{source}: no group {group!r}; the summary has {', '.join(groups) or 'none'}")
    g = groups[group]
    try:
        return {"max_stress": g["max_stress_MPa"]["mean"] * 1e6, "elongation": g["elongation_mm"]["mean"] * 1e-3}
    except (KeyError, TypeError):
        raise FibreError(f"{source}: group {group!r} lacks max_stress_MPa or elongation_mm means") from None
