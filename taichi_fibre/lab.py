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
import math
import re
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import units
from .errors import FibreError
from . import specimen
from .units import display, from_display

DENSITY = 1480.0  # kg/m^3, hemp fibre particle density used in Eq. 1 (Lilholt and Lawther 2000)
PROPERTIES = ["fineness_tex", "diameter_mm", "max_load_N", "max_stress_MPa", "specific_stress_cN_per_tex",
              "max_strain_percent", "elongation_mm", "work_of_rupture_mJ", "modulus_cN_per_tex", "modulus_GPa"]
# the units a curve file may state, case as written (mN is not MN); anything else is refused
LOAD_UNITS = {"N": 1.0, "cN": 1e-2, "mN": 1e-3, "kN": 1e3}
EXTENSION_UNITS = {"mm": 1e-3, "m": 1.0, "cm": 1e-2, "um": 1e-6, "\u00b5m": 1e-6}
STRAIN_UNITS = {"%": 1e-2, "mm/mm": 1.0, "m/m": 1.0}  # a strain column: extension = strain x gauge length


class CurveError(FibreError):
    """A curve file that cannot be read; reported per file, the others go on."""


@dataclass
class Curve:
    extension_m: np.ndarray
    load_N: np.ndarray
    notes: list[str] = field(default_factory=list)  # what the reader had to assume or convert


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
    return math.sqrt(tex * 1e-6 / density / specimen.fibre_area(1.0))


# ------------------------------------------------------------------ reading curves
_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$")
DELIMITERS = {",": ",", "comma": ",", ";": ";", "semicolon": ";", "\t": "\t", "\\t": "\t", "tab": "\t",
              " ": " ", "space": " ", "whitespace": " "}
_DELIMITER_NAMES = {",": "','", ";": "';'", "\t": "tab", " ": "space"}
MISSING_UNITS = ("mm", "N")  # a curve file that states no units at all: the tester default, and a warning


@dataclass(frozen=True)
class CurveFormat:
    """How to read the curve files, where detection is not wanted: the extension (or strain)
    and load columns by header name or 1-based number, the column separator (a key of
    ``DELIMITERS``) and lines to skip at the top before the header."""
    extension_column: str | None = None
    load_column: str | None = None
    delimiter: str | None = None
    skip_rows: int = 0

    def __post_init__(self):
        if self.delimiter is not None and self.delimiter not in DELIMITERS:
            raise FibreError(f"--delimiter: {self.delimiter!r} is not one of ',', ';', tab or space")
        if self.skip_rows < 0:
            raise FibreError(f"--skip-rows: must be 0 or more, got {self.skip_rows}")


def _split(line: str, delimiter: str) -> list[str]:
    if delimiter == " ":
        return line.split()
    cells = [c.strip() for c in next(csv.reader([line], delimiter=delimiter))]
    while cells and not cells[-1]:
        cells.pop()
    return cells


def _numeric(cells: list[str]) -> bool:
    """A row of numbers: at least one, and every non-empty cell a number (point or comma decimal)."""
    filled = [c for c in cells if c]
    return bool(filled) and all(_NUMBER.match(c) for c in filled)


def _detect_delimiter(lines: list[str]) -> str:
    """The separator that splits the most lines into two or more numbers; comment and metadata lines
    (a ';' in a note, a ',' in a date) do not vote. Decimal commas between spaces ("1,5 2,3") are
    read with spaces; ties go to tab, then ';', then ','."""
    best, best_count = " ", 0
    for d in ("\t", ";", ",", " "):
        count = 0
        for ln in lines:
            cells = _split(ln, d)
            if len([c for c in cells if c]) >= 2 and _numeric(cells):
                count += 1
        if count > best_count:
            best, best_count = d, count
    return best


def _name_unit(cell: str) -> tuple[str, str | None]:
    """'Load (cN)' -> ('Load', 'cN'); 'Load [N]', 'Force / N' alike; 'Load' -> ('Load', None);
    the last bracket is the unit ('Tensile strain (Extension) (%)' -> '%'), unless it names what the
    column holds (Bluehill's 'Tensile strain (Extension)', its unit in the units row, is a name)."""
    s = cell.strip()
    m = re.match(r"^(.*?)\s*[(\[]([^)\]]*)[)\]]\s*$", s)
    if m:
        unit = m.group(2).strip() or None
        if unit is not None and _unit_kind(unit) is None and _role(unit) is not None:
            return s, None
        return m.group(1).strip(), unit
    m = re.match(r"^(.*\S)\s+/\s*(\S+)$", s)
    if m:
        return m.group(1).strip(), m.group(2)
    return s, None


def _clean_unit(unit: str) -> str:
    return unit.strip().replace("\u03bc", "\u00b5")  # Greek mu to the micro sign


def _unit_kind(unit: str | None) -> str | None:
    """'extension', 'load' or 'strain' for a unit of those tables, else None (case matters: mN, MN)."""
    if unit is None:
        return None
    u = _clean_unit(unit)
    for kind, table in (("extension", EXTENSION_UNITS), ("load", LOAD_UNITS), ("strain", STRAIN_UNITS)):
        if u in table:
            return kind
    return None


def _role(name: str) -> str | None:
    """What a column name says it holds: 'load', 'extension', 'strain', 'other' (time, stress, rate
    and the like) or None (an unknown name). 'Tensile strain (Extension)' is a strain."""
    words = re.findall(r"[^\W\d_]+", name.lower())
    if not words:
        return None
    if any(w.startswith(("time", "stress", "rate", "speed", "temp", "cycle", "zeit", "spannung")) for w in words):
        return "other"
    if any(w.startswith(("strain", "dehnung")) for w in words):
        return "strain"
    if any(w.startswith(("load", "force")) or w.endswith("kraft") for w in words):
        return "load"
    if any(w.startswith(("ext", "displ", "elong", "deform", "travel", "crosshead", "stroke", "position"))
           or w.endswith("weg") for w in words):
        return "extension"
    return None


def _units_row(cells: list[str]) -> bool:
    """A row of units under the names: short unit-like cells, none a column name, at least one a
    unit of extension, load or strain ('mm', '(N)', '[%]')."""
    filled = [c for c in cells if c]
    if not filled or any(_role(c.strip("()[] ")) not in (None,) for c in filled):
        return False
    if not all(re.fullmatch(r"[(\[]?\s*[^\s()\[\]]{1,10}\s*[)\]]?", c) for c in filled):
        return False
    return any(_unit_kind(c.strip("()[] ")) for c in filled)


def _group_header(line: str, width: int) -> list[str] | None:
    """A space-separated header ('Extension (mm) Load (N)') back into one name per column: split
    at runs of two or more spaces, else after each unit token, when that gives ``width`` names."""
    parts = re.split(r"\s{2,}", line.strip())
    if len(parts) == width:
        return parts
    groups, current = [], []
    for tok in line.split():
        current.append(tok)
        if re.fullmatch(r"[(\[][^)\]]*[)\]]", tok):
            groups.append(" ".join(current))
            current = []
    if current:
        groups.append(" ".join(current))
    return groups if len(groups) == width else None


def _pick(names: list[str], width: int, choice: str, what: str, path: Path, option: str) -> int:
    """A column chosen on the command line, by 1-based number or by name (with or without its unit)."""
    if re.fullmatch(r"\d+", choice.strip()):
        i = int(choice) - 1
        if not 0 <= i < width:
            raise CurveError(f"{path}: {option} {choice}: the file has columns 1 to {width}")
        return i
    want = choice.strip().lower()
    for i, n in enumerate(names):
        if want in (n.strip().lower(), _name_unit(n)[0].lower()):
            return i
    listed = ", ".join(repr(n) for n in names) or "none (no header row)"
    raise CurveError(f"{path}: {option} {choice!r}: no such {what} column; the columns are {listed}")


EXCEL = (".xlsx", ".xlsm")  # read with openpyxl (the xlsx extra): the first sheet, its cells tab-separated


def _lines(path: Path, error: type[Exception], strict: bool = False) -> list[str]:
    """The lines of a text export, or of an Excel workbook's first sheet (``EXCEL``: each row its cells
    tab-separated, as a tab-separated export would be). ``strict``: undecodable text is refused, not
    replaced."""
    if path.suffix.lower() in EXCEL:
        try:
            import openpyxl
        except ImportError:
            raise error(f"{path}: an Excel workbook needs openpyxl: pip install 'taichi-fibre[xlsx]' (or save the "
                        f"sheet as CSV)") from None
        try:
            book = openpyxl.load_workbook(path, read_only=True, data_only=True)
            rows = list(book.worksheets[0].iter_rows(values_only=True))
            book.close()
        except Exception as exc:  # openpyxl raises many kinds for a file that is no workbook
            raise error(f"{path}: cannot read the workbook ({exc.__class__.__name__})") from None
        return ["\t".join("" if v is None else str(v) for v in row) for row in rows]
    try:
        return path.read_text(encoding="utf-8-sig", errors="strict" if strict else "replace").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read ({exc.__class__.__name__})") from None


def read_curve(path: Path, fmt: CurveFormat | None = None, gauge_length_m: float | None = None) -> Curve:
    """Read a tester export into extension [m] and load [N].

    CSV or tab/semicolon/space separated (detected from the rows of numbers, or ``fmt.delimiter``);
    metadata lines, '#' comments (and ';' comments in files not separated by ';') above and among
    the rows; a header row of names with the units in them ('Load (cN)', 'Extension [mm]',
    'Force / N') or in a units row below; point decimals, or comma decimals where the separator is
    not a comma (a comma-separated file with decimal commas is refused, never misread). The
    columns are found by name (load/force; extension/displacement/elongation/position, else a
    tensile strain) or chosen with ``fmt``. A unit that is not recognised is an error; a strain
    column (%, mm/mm) is converted with ``gauge_length_m`` (refused without one); a file that
    states no units at all is read in mm and N, with a note in ``Curve.notes``.
    """
    path = Path(path)
    fmt = fmt or CurveFormat()
    raw = _lines(path, CurveError)
    if fmt.skip_rows and fmt.skip_rows >= len(raw):
        raise CurveError(f"{path}: --skip-rows {fmt.skip_rows} skips the whole file ({len(raw)} lines)")
    numbered = [(n, ln.strip()) for n, ln in enumerate(raw, start=1) if n > fmt.skip_rows and ln.strip()]
    numbered = [(n, ln) for n, ln in numbered if not ln.startswith("#")]
    if not numbered:
        raise CurveError(f"{path}: empty file")
    delim = DELIMITERS[fmt.delimiter] if fmt.delimiter else _detect_delimiter([ln for _, ln in numbered])
    if delim != ";":
        numbered = [(n, ln) for n, ln in numbered if not ln.startswith(";")]
    split = [(n, ln, _split(ln, delim)) for n, ln in numbered]
    # a row of numbers: two or more, or one with separators after it (an empty cell: refused below if it is used)
    is_row = [_numeric(cells) and (len([c for c in cells if c]) >= 2 or (delim != " " and delim in ln))
              for _, ln, cells in split]

    # the rows of numbers: the longest unbroken block; another block of 3 or more rows is refused
    blocks, start = [], None
    for i, ok in enumerate([*is_row, False]):
        if ok and start is None:
            start = i
        elif not ok and start is not None:
            blocks.append((start, i))
            start = None
    if not blocks:
        ones = [cells for (_, _, cells), ok in zip(split, is_row) if _numeric(cells)]
        if ones:
            raise CurveError(f"{path}: only one column; need extension and load")
        raise CurveError(f"{path}: no rows of numbers found")
    b0, b1 = max(blocks, key=lambda b: b[1] - b[0])
    for s0, s1 in blocks:
        if (s0, s1) != (b0, b1) and s1 - s0 >= 3:
            (a0, a1), (c0, c1) = sorted([(b0, b1), (s0, s1)])
            raise CurveError(f"{path}: two blocks of numbers (lines {split[a0][0]}-{split[a1 - 1][0]} and"
                             f" {split[c0][0]}-{split[c1 - 1][0]}) split by {split[a1][1]!r}; one curve per file"
                             " ('#' comments a line out)")
    data_lines = split[b0:b1]
    before = [cells for (_, _, cells), ok in zip(split[:b0], is_row[:b0])]

    # header: the names row (and a units row under it) right above the numbers
    width = max(len(cells) for _, _, cells in data_lines)
    names: list[str] = []
    units_row: list[str] = []
    above = before[-2:] if before else []
    if len(above) == 2 and _units_row(above[1]) and len(above[1]) >= 2:
        names, units_row = above[0], above[1]
    elif above and _units_row(above[-1]) and len(above[-1]) >= 2:
        raise CurveError(f"{path}: a units row {', '.join(above[-1])!r} with no names row above it")
    elif above:
        names = above[-1]
    if names and delim == " " and len(names) != width:
        names = _group_header(split[b0 - (2 if units_row else 1)][1], width) or names
    if names and len([c for c in names if c]) < 2:
        names = []  # a one-cell line ('Specimen 1', 'Test report') is metadata, not a header
    if names and len(names) < width:
        hint = " (decimal commas in a comma-separated file? use ';' or tab between columns)" if delim == "," else ""
        raise CurveError(f"{path}: the header names {len(names)} columns but the rows have {width}{hint}")
    if units_row and len(units_row) > len(names):
        raise CurveError(f"{path}: the units row has {len(units_row)} entries for {len(names)} columns")
    width = max(width, len(names))

    # decimal commas in a comma-separated file: refuse what cannot be read unambiguously
    if delim == ",":
        counts = {len([c for c in cells if c]) for _, _, cells in data_lines}
        for n, ln, cells in data_lines:
            if any(re.fullmatch(r"[+-]?0\d+", c) for c in cells):
                raise CurveError(f"{path}: line {n} ({ln!r}): decimal commas in a comma-separated file"
                                 f" ('0,05' read as two numbers); use ';' or tab between columns, or quote the numbers")
        if not names and len(counts) > 1:
            raise CurveError(f"{path}: rows of {min(counts)} to {max(counts)} comma-separated fields and no header:"
                             " decimal commas in a comma-separated file? use ';' or tab between columns")
        if not names and fmt.delimiter is None and not any(re.search(r"[.eE]", c) for _, _, cells in data_lines for c in cells):
            raise CurveError(f"{path}: a comma-separated file of whole numbers only, with no header: decimal commas"
                             " cannot be ruled out; give --delimiter ',' if the commas separate columns")
    marks = {m for _, _, cells in data_lines for c in cells for m in re.findall(r"[.,]", c)}
    if marks == {".", ","}:
        raise CurveError(f"{path}: both '.' and ',' used as decimal marks (a thousands separator?); one kind only")

    # which column is which
    def candidates(role_of: str) -> list[int]:
        found = []
        for i, n in enumerate(names):
            name, unit = _name_unit(n)
            unit = unit or (units_row[i].strip("()[] ") if i < len(units_row) and units_row[i] else None)
            role, kind = _role(name), _unit_kind(unit)
            if role in ("extension", "strain"):
                role = kind if kind in ("extension", "strain") else role
            elif role is None and kind is not None:
                role = kind
            if role == role_of:
                found.append(i)
        return found

    def choose(option: str, what: str, choice: str | None, roles: tuple[str, ...]) -> int:
        if choice is not None:
            return _pick(names, width, choice, what, path, option)
        if not names:
            if width == 2:
                return 0 if what == "extension" else 1
            raise CurveError(f"{path}: {width} columns and no header row naming them; choose with"
                             " --extension-column and --load-column (1-based numbers)")
        for role in roles:  # an extension column before a strain column
            found = candidates(role)
            if len(found) > 1:
                listed = ", ".join(repr(names[i]) for i in found)
                raise CurveError(f"{path}: {len(found)} {role} columns ({listed}); choose one with {option}")
            if found:
                return found[0]
        raise CurveError(f"{path}: no {what} column in the header ({', '.join(repr(n) for n in names)});"
                         f" choose one with {option}")

    ext_col = choose("--extension-column", "extension", fmt.extension_column, ("extension", "strain"))
    load_col = choose("--load-column", "load", fmt.load_column, ("load",))
    if ext_col == load_col:
        raise CurveError(f"{path}: the extension and the load column are the same ({ext_col + 1})")

    notes: list[str] = []

    def unit_of(col: int, what: str) -> tuple[str, str | None]:
        """(kind, unit) of a column from its name and the units row; an unknown unit is an error."""
        label = names[col] if col < len(names) else f"column {col + 1}"
        name, in_name = _name_unit(names[col]) if col < len(names) else ("", None)
        in_row = units_row[col].strip("()[] ") or None if col < len(units_row) else None
        if in_name and in_row and _clean_unit(in_name) != _clean_unit(in_row):
            raise CurveError(f"{path}: column {label!r}: unit {in_name!r} in the name but {in_row!r} in the units row")
        unit = in_name or in_row
        allowed = ("extension", "strain") if what == "extension" else ("load",)
        known = "mm, m, cm, um (extension) or %, mm/mm (strain)" if what == "extension" else "N, cN, mN or kN"
        if unit is None:
            if _role(name) == "strain":
                raise CurveError(f"{path}: column {label!r}: a strain with no unit (give '%' or 'mm/mm')")
            return what, None
        kind = _unit_kind(unit)
        if kind not in allowed:
            raise CurveError(f"{path}: column {label!r}: unknown {what} unit {unit!r} (use {known})")
        return kind, _clean_unit(unit)

    ext_kind, ext_unit = unit_of(ext_col, "extension")
    _, load_unit = unit_of(load_col, "load")
    if ext_unit is None or load_unit is None:
        missing = [w for w, u in (("extension", ext_unit), ("load", load_unit)) if u is None]
        notes.append(f"no unit stated for the {' and '.join(missing)}: read as "
                     + " and ".join(u for w, u in zip(("extension", "load"), MISSING_UNITS) if w in missing))
        ext_unit = ext_unit or MISSING_UNITS[0]
        load_unit = load_unit or MISSING_UNITS[1]

    def column(col: int, what: str) -> np.ndarray:
        values = []
        for n, ln, cells in data_lines:
            cell = cells[col] if col < len(cells) else ""
            if not cell:
                raise CurveError(f"{path}: line {n}: no {what} value (column {col + 1})")
            value = float(cell.replace(",", "."))
            if not math.isfinite(value):
                raise CurveError(f"{path}: line {n}: {what} {cell!r} is not a finite number")
            values.append(value)
        return np.array(values)

    ext = column(ext_col, "extension")
    load = column(load_col, "load") * LOAD_UNITS[load_unit]
    if ext_kind == "strain":
        label = names[ext_col] if ext_col < len(names) else f"column {ext_col + 1}"
        if gauge_length_m is None:
            raise CurveError(f"{path}: column {label!r} is a strain; a gauge length is needed to convert it to extension")
        ext = ext * STRAIN_UNITS[ext_unit] * gauge_length_m
        notes.append(f"extension = {label!r} x gauge length {display(gauge_length_m, 'length'):.6g} mm")
    else:
        ext = ext * EXTENSION_UNITS[ext_unit]
    if len(ext) < 5:
        raise CurveError(f"{path}: only {len(ext)} points; a curve needs at least 5")
    if load.max() <= 0:
        raise CurveError(f"{path}: the load never rises above zero")
    if load.min() < -0.05 * load.max():
        raise CurveError(f"{path}: negative loads down to {load.min():.4g} N (more than 5 % of the maximum)")
    i_max = int(np.argmax(load))
    if not ext[i_max] > ext[0]:
        raise CurveError(f"{path}: the extension does not grow up to the maximum load ({display(ext[0], 'length'):.4g} -> "
                         f"{display(ext[i_max], 'length'):.4g} mm): a compression sign convention or a reversed column? "
                         f"(see --extension-column)")
    if not (np.isfinite(ext).all() and np.isfinite(load).all()) or np.ptp(ext) > 1e3 or load.max() > 1e9:
        raise CurveError(f"{path}: extension or load out of any tester's range (extension span "
                         f"{np.ptp(ext):.3g} m, maximum load {load.max():.3g} N)")
    return Curve(ext, load, notes)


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


def toe_compensated(curve: Curve) -> Curve:
    """The curve with its toe taken off, as ASTM D3822 and ISO 11566 compensate it: the line through its
    linear part (``modulus_window``) is extended to zero load, and extensions are measured from where
    it meets it, e0 (the points before, the slack and the toe, are left out; the curve starts at 0, 0).
    Unchanged, with a note, where that line meets zero load at e0 <= 0 (no toe) or does not rise."""
    ext, load = curve.extension_m, curve.load_N
    if len(load) < 3 or not load.max() > 0:
        return curve
    sel = modulus_window(load, int(np.argmax(load)))
    slope, intercept = np.polyfit(ext[sel], load[sel], 1) if np.ptp(ext[sel]) > 0 else (0.0, 0.0)
    e0 = -intercept / slope if slope > 0 else 0.0
    if not e0 > 1e-9 * float(np.max(np.abs(ext))):  # beyond the rounding of a line through the origin
        return Curve(ext, load, [*curve.notes, "no toe to compensate (the linear part meets zero load at the origin "
                                               "or before it)"])
    keep = ext > e0
    note = (f"toe compensated: the linear part meets zero load at {display(e0, 'length'):.4g} mm; extensions "
            f"measured from there")
    return Curve(np.concatenate([[0.0], ext[keep] - e0]), np.concatenate([[0.0], load[keep]]), [*curve.notes, note])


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
    area = specimen.fibre_area(d)
    ext, load = curve.extension_m, curve.load_N
    i_max = int(np.argmax(load))
    f_max, e_max = float(load[i_max]), float(ext[i_max])
    work = work_to_max(ext, load)
    strain = ext / sample.gauge_length_m
    slope = initial_slope(strain, load, load)  # N per unit strain
    return Measured(
        id=sample.id, group=sample.group, fineness_tex=tex, diameter_mm=display(d, "length"), max_load_N=f_max,
        max_stress_MPa=display(f_max / area, "pressure"), specific_stress_cN_per_tex=display(f_max, "force_per_tex") / tex,
        max_strain_percent=display(e_max / sample.gauge_length_m, "strain"), elongation_mm=display(e_max, "length"),
        work_of_rupture_mJ=display(work, "energy"),
        modulus_cN_per_tex=display(slope, "force_per_tex") / tex if slope is not None else None,
        modulus_GPa=display(slope / area, "modulus") if slope is not None else None,
        curve_type=classify(ext, load), notes=sample.notes,
    )


# ------------------------------------------------------------------ sample table
# header names of the sample table (lower case, '_' and '-' as spaces, the unit taken off);
# tester software writes 'Specimen label', 'Name', 'Weight'
SAMPLE_COLUMNS = {
    "id": ("id", "sample", "sample id", "sample name", "specimen", "specimen id", "specimen label",
           "specimen name", "name", "label"),
    "group": ("group", "type", "treatment"),
    "mass": ("mass", "weight", "fibre mass", "fiber mass", "sample mass", "specimen mass", "sample weight",
             "specimen weight"),
    "length": ("length", "fibre length", "fiber length", "sample length", "specimen length"),
    "gauge": ("gauge", "gauge length"),
    "notes": ("notes", "note", "comment", "comments", "remarks"),
    "discard": ("discard", "discarded", "valid"),
}
_YES, _NO = ("1", "yes", "true", "y", "x"), ("0", "no", "false", "n")


def _sample_name_unit(header: str) -> tuple[str, str | None]:
    """'Weight (mg)' -> ('weight', 'mg'); 'mass_mg' -> ('mass', 'mg'); 'Specimen label' -> ('specimen label', None)."""
    name, unit = _name_unit(header)
    if unit is None:
        m = re.fullmatch(r"(.*?)_(mg|g|kg|ug|\u00b5g|mm|cm|m|um|\u00b5m)", name.strip())
        if m:
            name, unit = m.group(1), m.group(2)
    return re.sub(r"\s+", " ", name.replace("_", " ").replace("-", " ")).strip().lower(), unit


def _sample_columns(header: list[str], path: Path) -> dict[str, int | None]:
    """Each role's column in the header; two columns for one role are refused."""
    cols: dict[str, int | None] = dict.fromkeys(SAMPLE_COLUMNS)
    for i, h in enumerate(header):
        name = _sample_name_unit(h)[0]
        for role, names in SAMPLE_COLUMNS.items():
            if name in names:
                if cols[role] is not None:
                    raise FibreError(f"{path}: two {role} columns ({header[cols[role]]!r} and {h!r}); keep one")
                cols[role] = i
    return cols


def _header_unit(header: str, units_cell: str, kind: str, path: Path) -> str | None:
    """The unit of a quantity column, from its name or the units row; checked to be a ``kind`` once."""
    in_name = _sample_name_unit(header)[1]
    in_row = units_cell.strip().strip("()[]").strip() or None
    if in_name and in_row and in_name != in_row:
        raise FibreError(f"{path}: column {header!r}: unit {in_name!r} in the name but {in_row!r} in the units row")
    unit = in_name or in_row
    if unit is not None:
        try:
            units.to_si(f"1 {unit}", kind)
        except units.UnitError as exc:
            raise FibreError(f"{path}: column {header!r}: unit {unit!r} is not a {kind} ({exc})") from None
    return unit


def _quantity(cell: str, unit: str | None, kind: str, where: str) -> float:
    """A positive quantity in SI from a cell ('6.2', '6,2' or '6.2 mg') and its column's unit; a bare
    number in a column without a unit is refused, never taken as SI."""
    text = cell.strip()
    if not text:
        raise FibreError(f"{where}: empty")
    if _NUMBER.match(text):
        if unit is None:
            raise FibreError(f"{where}: {text!r} has no unit (give it in the header, e.g. '{kind} "
                             f"({'mg' if kind == 'mass' else 'mm'})', or in the cell)")
        text = f"{text.replace(',', '.')} {unit}"
    try:
        value = units.to_si(text, kind)
    except units.UnitError as exc:
        raise FibreError(f"{where}: {exc}") from None
    if not value > 0:
        raise FibreError(f"{where}: must be positive, got {cell!r}")
    return value


def _positive(value: float, what: str, unit: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise FibreError(f"{source}: {what} must be a positive number of {unit}, got {value!r}")
    return float(value)


def read_samples(path: Path, gauge_length: float) -> list[Sample]:
    """The sample table: id, group, mass and length with units (in the cells, the header names or a
    units row under them), optional gauge length, notes and discard/valid columns.

    Lines above the header (a tester's metadata) and '#' comments are skipped; the header is the
    first line naming an id and a mass column (SAMPLE_COLUMNS), with ',', ';' or tab between.
    Refused: a missing column, a row with more cells than the header (decimal commas in a
    comma-separated table), an empty or duplicate id, an empty group, a bare number without a
    unit, a value that is not positive, a discard flag that is not yes/no.
    """
    path = Path(path)
    gauge_length = _positive(gauge_length, "the default gauge length", "m", str(path))
    lines = [(n, ln) for n, ln in enumerate(_lines(path, FibreError, strict=True), start=1)
             if ln.strip() and not ln.lstrip().startswith("#")]
    header, delim, start = None, ",", 0
    for k, (_, ln) in enumerate(lines):
        for d in ("\t", ";", ","):
            cells = [c.strip() for c in next(csv.reader([ln], delimiter=d))]
            roles = {r for c in cells for r, names in SAMPLE_COLUMNS.items() if _sample_name_unit(c)[0] in names}
            if {"id", "mass"} <= roles:
                header, delim, start = cells, d, k
                break
        if header:
            break
    if header is None:
        raise FibreError(f"{path}: no header row naming an id (id, sample, specimen, specimen label, name) and a"
                         " mass (mass, weight) column")
    while header and not header[-1]:
        header.pop()
    rows = [(n, [c.strip() for c in r]) for n, ln in lines[start + 1:] for r in csv.reader([ln], delimiter=delim)]
    cols = _sample_columns(header, path)
    for key in ("id", "group", "mass", "length"):
        if cols[key] is None:
            raise FibreError(f"{path}: no '{key}' column in the header {header}")
    units_row: list[str] = []
    first = rows[0][1] if rows else []

    def at(key: str) -> str:
        return first[cols[key]] if cols[key] is not None and cols[key] < len(first) else ""

    if rows and not at("id") and (at("mass") or at("length")) and all(
            re.fullmatch(r"[(\[]?[^\d\s()\[\]]{1,8}[)\]]?", c) for c in first if c):
        units_row = rows.pop(0)[1]  # under the names: ',,(mg),(mm)': no id, short unit-like cells

    def unit(key: str, kind: str) -> str | None:
        if cols[key] is None:
            return None
        cell = units_row[cols[key]] if cols[key] < len(units_row) else ""
        return _header_unit(header[cols[key]], cell, kind, path)

    mass_unit, length_unit, gauge_unit = unit("mass", "mass"), unit("length", "length"), unit("gauge", "length")
    if not rows:
        raise FibreError(f"{path}: needs a header row and at least one sample")
    valid_col = cols["discard"] is not None and _sample_name_unit(header[cols["discard"]])[0] == "valid"
    samples, seen = [], {}
    for n, row in rows:
        while row and not row[-1]:
            row.pop()
        where = f"{path}: row {n}"
        if len(row) > len(header):
            hint = " (decimal commas in a comma-separated table? use ';' or tab between columns)" if delim == "," else ""
            raise FibreError(f"{where}: {len(row)} cells for {len(header)} columns{hint}")

        def cell(k, row=row):
            return row[cols[k]].strip() if cols[k] is not None and cols[k] < len(row) else ""

        sid, group = cell("id"), cell("group")
        if not sid:
            raise FibreError(f"{where}, {header[cols['id']]}: empty sample id")
        if sid in seen:
            raise FibreError(f"{where}, {header[cols['id']]}: duplicate sample id {sid!r} (also row {seen[sid]})")
        seen[sid] = n
        if not group:
            raise FibreError(f"{where}, {header[cols['group']]}: empty group for sample {sid!r}")
        flag = cell("discard").lower()
        if flag and flag not in _YES + _NO:
            raise FibreError(f"{where}, {header[cols['discard']]}: {cell('discard')!r} is not yes/no (or 1/0, true/false)")
        discard = flag in _NO if valid_col else flag in _YES  # a 'valid' column: no means discard
        samples.append(Sample(
            id=sid, group=group,
            mass_kg=_quantity(cell("mass"), mass_unit, "mass", f"{where}, {header[cols['mass']]}"),
            length_m=_quantity(cell("length"), length_unit, "length", f"{where}, {header[cols['length']]}"),
            gauge_length_m=_quantity(cell("gauge"), gauge_unit, "length", f"{where}, {header[cols['gauge']]}")
            if cell("gauge") else gauge_length,
            notes=cell("notes"), discard=discard))
    return samples


# ------------------------------------------------------------------ the whole measurement
@dataclass
class Measurement:
    samples: list[Measured]
    errors: list[str]                      # one line per sample that could not be measured
    discarded: list[str]
    warnings: list[str] = field(default_factory=list)                              # assumptions, conversions
    groups: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)   # group -> prop -> mean, sd, n
    ttests: dict[str, dict[str, Any]] = field(default_factory=dict)                # prop -> t, p, significant
    curve_types: dict[str, dict[str, float]] = field(default_factory=dict)
    curves: dict[str, Curve] = field(default_factory=dict, repr=False)   # sample id -> its curve

    def summary(self) -> dict[str, Any]:
        return {"groups": self.groups, "curve_types": self.curve_types, "t_tests": self.ttests,
                "errors": self.errors, "discarded": self.discarded, "warnings": self.warnings}


def _curve_for(sample: Sample, curves: Sequence[Path], folder: Path) -> Path | None:
    for c in curves:
        if Path(c).stem == sample.id:
            return Path(c)
    for ext in (".csv", ".txt", ".tsv", ".dat", *EXCEL):
        p = folder / f"{sample.id}{ext}"
        if p.is_file():
            return p
    return None


def measure(samples_path: Path, curves: Sequence[Path] = (), gauge_length: float = 25e-3,
            density: float = DENSITY, alpha: float = 0.05, fmt: CurveFormat | None = None,
            toe_compensation: bool = False) -> Measurement:
    """Every sample of the table measured from its curve file (``fmt``: how to read those files; with
    ``toe_compensation``, each curve ``toe_compensated`` first); a curve that cannot be read is one
    line in ``errors`` and the others go on."""
    density = _positive(density, "the fibre density", "kg/m^3", str(samples_path))
    if not 0.0 < alpha < 1.0:
        raise FibreError(f"{samples_path}: the t-test level alpha must lie between 0 and 1, got {alpha!r}")
    samples = read_samples(samples_path, gauge_length)
    folder = Path(samples_path).parent
    stems: dict[str, Path] = {}
    for c in curves:
        if Path(c).stem in stems:
            raise FibreError(f"{c}: a second curve file for sample {Path(c).stem!r} (also {stems[Path(c).stem]})")
        stems[Path(c).stem] = Path(c)
    measured, errors, discarded, warnings, loaded = [], [], [], [], {}
    for s in samples:
        if s.discard:
            discarded.append(s.id)
            continue
        path = _curve_for(s, curves, folder)
        if path is None:
            errors.append(f"{s.id}: no curve file found (looked for {s.id}.csv/.txt/.tsv/.dat/.xlsx/.xlsm)")
            continue
        try:
            curve = read_curve(path, fmt, s.gauge_length_m)
            if toe_compensation:
                curve = toe_compensated(curve)
            with np.errstate(all="ignore"):
                props = properties(s, curve, density)
            bad = [k for k, v in asdict(props).items() if isinstance(v, float) and not math.isfinite(v)]
            if bad:  # e.g. a mass so small that the stress overflows
                raise CurveError(f"{path}: {bad[0]} is not a finite number (mass, length and loads of this "
                                 f"sample are out of any real fibre's range)")
            loaded[s.id] = curve
            measured.append(props)
            warnings += [f"{s.id}: {path.name}: {note}" for note in curve.notes]
        except (CurveError, np.linalg.LinAlgError) as exc:
            errors.append(f"{s.id}: {exc}")
    ids = {s.id for s in samples}
    warnings += [f"{c}: no sample {Path(c).stem!r} in {samples_path}; not used" for c in curves if Path(c).stem not in ids]
    if not measured:
        raise FibreError(f"{samples_path}: no sample could be measured: " + "; ".join(errors or ["none listed"]))
    m = Measurement(measured, errors, discarded, warnings, curves=loaded)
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
            test = t_test(a, b, alpha)
            if test is not None:
                m.ttests[p] = {"groups": [ga, gb], **test}
    return m


def t_test(a: Sequence[float], b: Sequence[float], alpha: float = 0.05) -> dict[str, Any] | None:
    """Student's t-test (equal variances) of two groups: t, p and whether p < alpha; None with fewer
    than two values in a group, or when neither group spreads by more than 1e-9 of the mean: there
    scipy divides rounding noise (1-ulp differences come out 'significant', p = 0.01)."""
    from scipy import stats

    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return None
    if max(np.ptp(a), np.ptp(b)) <= 1e-9 * max(abs(a.mean()), abs(b.mean())):
        return None
    t, pv = stats.ttest_ind(a, b, equal_var=True)
    if not (math.isfinite(t) and math.isfinite(pv)):
        return None
    return {"t": float(t), "p": float(pv), "significant": bool(pv < alpha)}


def samples_rows(m: Measurement) -> tuple[list[str], list[list[Any]]]:
    cols = list(asdict(m.samples[0]))
    return cols, [[getattr(r, c) for c in cols] for r in m.samples]


# ------------------------------------------------------------------ summary.json read back
@lru_cache(maxsize=1)
def _summary_model():
    """The pydantic model of a summary.json (built on first use: pydantic costs start-up time)."""
    from typing import Annotated, Literal, Optional

    from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

    Finite = Annotated[float, Field(allow_inf_nan=False)]

    class Stat(BaseModel):
        model_config = ConfigDict(strict=True, extra="forbid")
        mean: Optional[Annotated[Finite, Field(gt=0)]]   # every Table 1 property is positive
        sd: Optional[Annotated[Finite, Field(ge=0)]]
        n: Annotated[int, Field(ge=0)]

        @model_validator(mode="after")
        def _counts(self):
            if (self.mean is None) != (self.n == 0):
                raise ValueError(f"mean {self.mean} does not fit n = {self.n} (a mean exactly when n >= 1)")
            if (self.sd is None) != (self.n < 2):
                raise ValueError(f"sd {self.sd} does not fit n = {self.n} (an SD exactly when n >= 2)")
            return self

    Group = create_model("Group", __config__=ConfigDict(strict=True, extra="allow"),
                         **{p: (Stat, ...) for p in PROPERTIES})

    class TTest(BaseModel):
        model_config = ConfigDict(strict=True, extra="forbid")
        groups: Annotated[list[str], Field(min_length=2, max_length=2)]
        t: Finite
        p: Annotated[Finite, Field(ge=0, le=1)]
        significant: bool

    Fraction = Annotated[Finite, Field(ge=0, le=1)]
    CurveType = Literal["linear-brittle", "polynomial-brittle", "gradual"]

    class Summary(BaseModel):
        model_config = ConfigDict(strict=True, extra="allow")
        groups: Annotated[dict[str, Group], Field(min_length=1)]
        curve_types: dict[str, dict[CurveType, Fraction]] = {}
        t_tests: dict[str, TTest] = {}
        errors: list[str] = []
        discarded: list[str] = []
        warnings: list[str] = []

    return Summary


def load_summary(path: Path) -> dict[str, Any]:
    """A summary.json of `fibre measure`, checked against its schema before any use: every group
    with each Table 1 property's mean (finite, positive), SD (finite, >= 0) and n consistent with
    them; t-tests and curve-type fractions well formed. Anything else is a FibreError naming the
    file and the field. Returns the document as read."""
    from pydantic import ValidationError

    from .folders import read_json

    path = Path(path)
    if not path.is_file():
        raise FibreError(f"{path}: file not found" if not path.exists() else f"{path}: not a file")
    doc = read_json(path, "expected the summary.json of 'fibre measure'")
    if not isinstance(doc, dict):
        raise FibreError(f"{path}: a JSON {type(doc).__name__}, not the object of a summary.json of 'fibre measure'")
    try:
        _summary_model().model_validate(doc)
    except ValidationError as exc:
        errs = exc.errors()
        e = errs[0]
        where = ".".join(str(k) for k in e["loc"]) or "(top level)"
        msg = e["msg"].removeprefix("Value error, ")
        got = "" if e["type"] in ("missing", "value_error") else f" (got {e['input']!r:.60})"
        more = f" (and {len(errs) - 1} more)" if len(errs) > 1 else ""
        raise FibreError(f"{path}: {where}: {msg}{got}{more}") from None
    return doc


def _group(summary: dict, group: str, source: str) -> dict:
    groups = summary.get("groups", {})
    if group not in groups:
        raise FibreError(f"{source}: no group {group!r}; the summary has {', '.join(groups) or 'none'}")
    return groups[group]


def targets_from_summary(summary: dict, group: str, source: str) -> dict[str, float]:
    """Calibration targets (SI) from a summary.json (``load_summary``): the group's mean maximum
    stress and elongation."""
    g = _group(summary, group, source)
    for p in ("max_stress_MPa", "elongation_mm"):
        if not isinstance(g.get(p), dict) or g[p].get("mean") is None:
            raise FibreError(f"{source}: groups.{group}.{p}: no measured mean")
    return {"max_stress": from_display(g["max_stress_MPa"]["mean"], "pressure"),
            "elongation": from_display(g["elongation_mm"]["mean"], "length")}


def population_targets(summary: dict, group: str, source: str) -> dict[str, dict[str, float]]:
    """Targets of a population fit from a summary.json: mean and SD (both positive: the fit divides
    by them) of maximum load, maximum stress and elongation, keyed as ``population.FIT_STATS``."""
    from .population import FIT_STATS

    g = _group(summary, group, source)
    out = {}
    for ours, theirs in FIT_STATS.items():
        st = g.get(theirs) or {}
        for q in ("mean", "sd"):
            v = st.get(q)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not (math.isfinite(v) and v > 0):
                n = st.get("n")
                raise FibreError(f"{source}: groups.{group}.{theirs}.{q}: a population fit needs a positive {q}, got {v!r}"
                                 f" (n = {n})")
        out[ours] = {"mean": float(st["mean"]), "sd": float(st["sd"])}
    return out


def write_measurement(out: Path, m: Measurement) -> None:
    """samples.csv, summary.json (read back by ``load_summary``), summary.csv and curves.png (each group's
    curves overlaid)."""
    from .output import provenance
    from .results import atomic_write, csv_text, to_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols, rows = samples_rows(m)
    atomic_write(out / "samples.csv", csv_text(cols, rows))
    atomic_write(out / "summary.json", to_json({**m.summary(), "provenance": provenance()}))
    srows = []
    for g, props in m.groups.items():
        for p in PROPERTIES:
            t = m.ttests.get(p, {})
            srows.append([g, p, props[p]["mean"], props[p]["sd"], props[p]["n"], t.get("t"), t.get("p"),
                          t.get("significant")])
    atomic_write(out / "summary.csv", csv_text(["group", "property", "mean", "sd", "n", "t", "p", "significant"], srows))
    from . import plots

    plots.draw(out / "curves.png", lambda: plots.measured_curves_figure(m))
