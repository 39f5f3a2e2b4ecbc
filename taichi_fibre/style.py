"""How every figure looks, in one place: the display names and units of result keys and
scenario parameters, figure sizes, colours of ours and of the paper's values, and the rule
that keeps a flat result looking flat.

Values inside the code are SI (or carry their unit in their key, ``elongation_mm``); a
figure shows them in the unit named here, and its axis label says which.
"""
from __future__ import annotations

import math
from typing import Iterable

from .units import display

DPI = 120          # figures written by the commands; docs/figures/make.py uses 100
FONT_SIZE = 9      # [pt]

# Figure sizes [in]: one panel, two side by side, three in a row, a 2 x 3 grid.
SIZE = {"single": (5.2, 3.6), "tall": (5.2, 4.8), "pair": (8.4, 3.5), "row3": (10.5, 3.5), "grid": (10.5, 5.6)}

OURS = "C0"                  # this tool's values
PAPER = "0.1"                # Sadek et al. (2014): black, open markers
MEASURED = "0.55"            # lab curves (fibre measure)
REFERENCE_FILL = "0.85"      # a measured mean +- SD band
CHOSEN = "C3"                # the chosen value of a calibration
PAPER_NAME = "Sadek et al. (2014)"

# A series whose spread (max - min) / |mean| is below FLAT_PERCENT is drawn on a y-range of
# mean +- FLAT_HALF_RANGE, so that rounding noise does not look like a trend.
FLAT_PERCENT = 2.0
FLAT_HALF_RANGE = 0.10

# Result keys (results.Result, its extras, population and fibre measure keys, curve columns):
# display name and unit.
QUANTITIES: dict[str, tuple[str, str]] = {
    "max_force_N": ("maximum load", "N"),
    "max_load_N": ("maximum load", "N"),
    "max_stress_MPa": ("maximum stress", "MPa"),
    "target_stress_MPa": ("target stress", "MPa"),
    "elongation_mm": ("elongation", "mm"),
    "strain_percent": ("maximum strain", "%"),
    "max_strain_percent": ("maximum strain", "%"),
    "gauge_strain_percent": ("strain over the gauge length", "%"),
    "extension_at_break_mm": ("extension at break", "mm"),
    "work_of_rupture_mJ": ("work of rupture", "mJ"),
    "modulus_GPa": ("modulus", "GPa"),
    "modulus_cN_per_tex": ("modulus", "cN/tex"),
    "specific_stress_cN_per_tex": ("specific stress", "cN/tex"),
    "fineness_tex": ("fineness", "tex"),
    "length_mm": ("fibre length", "mm"),
    "gauge_length_mm": ("gauge length (n-1)D", "mm"),
    "diameter_mm": ("fibre diameter", "mm"),
    "n_balls": ("balls", ""),
    "broken_bonds": ("broken bonds", ""),
    "failed_bond": ("failed bond (0: fixed end)", ""),
    "steps": ("steps", ""),
    "break_step": ("step of the first break", ""),
    "break_time_s": ("simulated time of the first break", "s"),
    "simulated_time_s": ("simulated time", "s"),
    "timestep_s": ("time step", "s"),
    "speedup": ("pull speed-up", ""),
    "pull_velocity_mm_per_min": ("pull velocity", "mm/min"),
    "simulated_pull_velocity_m_per_s": ("simulated pull velocity", "m/s"),
    "quasi_static_imbalance": ("quasi-static imbalance at peak", ""),
    "quasi_static": ("quasi-static (every indicator within its bound)", ""),
    "wall_time_s": ("wall time", "s"),
    "theory_elongation_mm": ("elongation, closed form", "mm"),
    "tip_deflection_mm": ("tip deflection", "mm"),
    "theory_tip_deflection_mm": ("tip deflection, closed form of the chain (bending and shear)", "mm"),
    "twist_rad": ("twist", "rad"),
    "theory_twist_rad": ("twist, closed form", "rad"),
    # curve columns
    "extension_mm": ("extension", "mm"),
    "tension_ratio": (r"tension ratio $T_\mathrm{pull}/T_\mathrm{hold}$", ""),
    "log_tension_ratio": (r"$\ln(T_\mathrm{pull}/T_\mathrm{hold})$", ""),
    "force_N": ("load", "N"),
    "reaction_N": ("reaction at the fixed ball", "N"),
    "stress_MPa": ("stress", "MPa"),
    "kinetic_energy_J": ("kinetic energy", "J"),
    "contacts": ("ball contacts touching", ""),
    "relative_error_percent": ("relative error RE, Eq. 4", "%"),
}

# Units a key may end with, longest first (for keys not listed above).
_SUFFIXES = (("_cN_per_tex", "cN/tex"), ("_mm_per_min", "mm/min"), ("_m_per_s", "m/s"), ("_percent", "%"),
             ("_MPa", "MPa"), ("_GPa", "GPa"), ("_Pa", "Pa"), ("_mJ", "mJ"), ("_J", "J"), ("_mm", "mm"),
             ("_tex", "tex"), ("_rad", "rad"), ("_N_m", "N m"), ("_N", "N"), ("_s", "s"), ("_m", "m"))

# Scenario parameters (dotted paths): display name, unit and the factor from SI to that unit.
PARAMETERS: dict[str, tuple[str, str, float]] = {
    "fibre.length": ("fibre length $l$", "mm", 1e3),
    "fibre.diameter": ("fibre diameter $D$", "mm", 1e3),
    "fibre.density": (r"density $\rho$", "kg/m³", 1.0),
    "fibre.strands": ("strands", "", 1.0),
    "ball.modulus": ("ball modulus $E_c$", "MPa", 1e-6),
    "ball.stiffness_ratio": ("ball stiffness ratio $k_n/k_s$", "", 1.0),
    "ball.friction": ("ball friction", "", 1.0),
    "bond.modulus": (r"bond modulus $\bar{E}_c$", "GPa", 1e-9),
    "bond.stiffness_ratio": (r"bond stiffness ratio $\bar{k}^n/\bar{k}^s$", "", 1.0),
    "bond.tensile_strength": (r"bond tensile strength $\sigma_c$", "MPa", 1e-6),
    "bond.shear_strength": (r"bond shear strength $\tau_c$", "MPa", 1e-6),
    "bond.radius_multiplier": (r"bond radius multiplier $\lambda$", "", 1.0),
    "bond.weibull_modulus": ("Weibull modulus $m$ of the bond strengths", "", 1.0),
    "interface.modulus": ("interface bond modulus", "GPa", 1e-9),
    "interface.tensile_strength": ("interface tensile strength", "MPa", 1e-6),
    "interface.shear_strength": ("interface shear strength", "MPa", 1e-6),
    "test.pull_velocity": ("pull velocity", "mm/min", 6e4),
    "test.target_stress": ("target stress", "MPa", 1e-6),
    "test.wrap_angle_deg": (r"wrap angle $\theta$", "rad", math.pi / 180.0),
    "solver.damping": (r"local damping $\alpha$", "", 1.0),
    "solver.timestep_safety": ("time step safety factor", "", 1.0),
    "solver.quasi_static_ratio": ("quasi-static ratio", "", 1.0),
}

# A result's status (results.STATUS_NAMES) in words.
STATUS = {"done": "done", "max_steps": "ended at the step cap before its stop rule", "diverged": "diverged",
          "running": "still running"}

# Curve types (results.virtual_curve_type, measure.classify) as the paper's Figure 4 names them.
CURVE_TYPES = {"linear-brittle": ("a", "linear curve and sudden failure"),
               "polynomial-brittle": ("b", "polynomial curve and sudden failure"),
               "gradual": ("c", "gradual failure")}


def quantity(key: str) -> tuple[str, str]:
    """(display name, unit) of a result key; the unit comes from the key's suffix when not listed."""
    if key in QUANTITIES:
        return QUANTITIES[key]
    for suffix, unit in _SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            return key[: -len(suffix)].replace("_", " "), unit
    return key.replace("_", " "), ""


def with_unit(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def label(key: str) -> str:
    """An axis label for a result key: 'maximum load [N]'."""
    return with_unit(*quantity(key))


def name(key: str) -> str:
    return quantity(key)[0]


def unit(key: str) -> str:
    return quantity(key)[1]


def parameter(path: str) -> tuple[str, str, float]:
    """(display name, unit, factor from SI) of a scenario parameter; unlisted ones in the
    display unit of their kind (sweep.DISPLAY_UNITS)."""
    if path in PARAMETERS:
        return PARAMETERS[path]
    from .scenario import quantity_kind
    from .sweep import DISPLAY_UNITS

    try:
        kind = quantity_kind(path)
    except Exception:  # not a scenario path: shown as it is
        kind = None
    unit_, factor = DISPLAY_UNITS.get(kind, ("", 1.0))
    return path.replace(".", " ").replace("_", " "), unit_, factor


def parameter_label(path: str) -> str:
    """An axis label for a scenario parameter: 'bond modulus $\\bar{E}_c$ [GPa]'."""
    n, u, _ = parameter(path)
    return with_unit(n, u)


def to_display(path: str, si_value: float) -> float:
    return si_value * parameter(path)[2]


def number(value: float | None, digits: int = 3) -> str:
    """A value for a legend or title, ``digits`` significant figures, no exponent for ordinary sizes."""
    if value is None or not math.isfinite(value):
        return "-"
    text = f"{value:.{digits}g}"
    if "e" in text and 1e-4 <= abs(value) < 1e6:
        text = f"{value:.{max(0, digits - 1 - int(math.floor(math.log10(abs(value)))))}f}"
    return text.replace("-", "\u2212")


def quantity_text(value: float | None, unit_: str, digits: int = 3) -> str:
    """'32.5 N', '3.5 %'."""
    return f"{number(value, digits)} {unit_}".strip()


def spread_percent(values: Iterable[float]) -> float | None:
    """(max - min) / |mean| in percent of the finite values; None for fewer than two."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if len(v) < 2:
        return None
    mean = sum(v) / len(v)
    if mean == 0:
        return None
    return display((max(v) - min(v)) / abs(mean), "percent")


def flat_limits(values: Iterable[float]) -> tuple[float, float] | None:
    """The y-range mean +- FLAT_HALF_RANGE for a series flat within FLAT_PERCENT, else None
    (let the data decide)."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    s = spread_percent(v)
    if s is None or s >= FLAT_PERCENT:
        return None
    mean = sum(v) / len(v)
    half = abs(mean) * FLAT_HALF_RANGE
    return mean - half, mean + half


def rc() -> dict:
    """matplotlib settings of every figure."""
    return {"figure.dpi": DPI, "savefig.dpi": DPI, "font.size": FONT_SIZE, "axes.titlesize": FONT_SIZE + 1,
            "axes.labelsize": FONT_SIZE, "legend.fontsize": FONT_SIZE - 1, "xtick.labelsize": FONT_SIZE - 1,
            "ytick.labelsize": FONT_SIZE - 1, "axes.grid": True, "grid.alpha": 0.3, "lines.linewidth": 1.4,
            "axes.formatter.useoffset": False, "axes.formatter.limits": (-4, 5), "legend.frameon": False,
            "axes.unicode_minus": True}
