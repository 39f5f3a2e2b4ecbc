"""matplotlib figures (imported lazily; the Agg backend, no screen needed)."""
from __future__ import annotations

from pathlib import Path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.dpi": 120, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9})
    return plt


FORMAT = "png"  # png, svg or pdf: set once by the caller (the CLI's --plot-format)


def _save(fig, path: Path) -> None:
    """Save in FORMAT through a temporary name and a rename (no half-written figure)."""
    import os

    path = Path(path).with_suffix(f".{FORMAT}")
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, bbox_inches="tight")
    os.replace(tmp, path)


def paper_band(name: str) -> tuple[float, float] | None:
    """The measured elongation mean +- SD of Table 1 [mm] for a scenario named after a paper fibre."""
    from .population import reference_for
    from .reference import sadek2014

    fibre = reference_for(name)
    if fibre is None:
        return None
    e = sadek2014()["table1_measured"][fibre]["elongation_mm"]
    return (e["mean"] - e["sd"], e["mean"] + e["sd"])


def load_extension(result, path: Path, band: tuple[float, float] | None = None, measured: dict | None = None) -> None:
    """Load-extension curve with the failure (maximum force) marked, as the paper's Figures 4 and 7.

    ``band`` shades a measured elongation range [mm] (default: Table 1's mean +- SD
    when the scenario is named after a paper fibre).
    """
    band = band or paper_band(result.name)
    # ``measured``: sample id -> measure.Curve, drawn thin and grey beneath the simulated curve
    plt = _pyplot()
    c = result.curve
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    for i, m in enumerate((measured or {}).values()):
        ax.plot(m.extension_m * 1e3, m.load_N, lw=0.7, color="0.6", label="measured" if i == 0 else None)
    ax.plot(c.extension_mm, c.force_N, lw=1.4, label="force at the pulled ball")
    ax.plot(c.extension_mm, c.reaction_N, lw=0.8, ls="--", label="reaction at the fixed ball")
    if result.max_force_N is not None:  # an unfinished test (status max_steps) claims no maximum
        ax.plot([result.elongation_mm], [result.max_force_N], marker="v", color="k", ls="none",
                label=f"maximum: {result.max_force_N:.3g} N at {result.elongation_mm:.3g} mm")
    if band is not None:
        ax.axvspan(band[0], band[1], color="0.85", zorder=0, label="measured elongation, Table 1 (mean ± SD)")
    ax.set_xlabel("extension [mm]")
    ax.set_ylabel("force [N]")
    ax.set_title(f"{result.name}: {result.kind} test ({result.failure_mode} failure)" if result.failure_mode != "none"
                 else f"{result.name}: {result.kind} test" + ("" if result.status == "done" else
                                                              f" (unfinished: {result.status})"))
    ax.legend(loc="upper left", fontsize=7)
    _save(fig, path)
    plt.close(fig)


def xy_with_fit(x, y, path: Path, xlabel: str, ylabel: str, title: str, fit=None, marker_y=None,
                marker_label: str | None = None) -> None:
    """Points with an optional fitted line (slope, intercept) and a horizontal marker."""
    import numpy as np

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    ax.plot(x, y, "o", label="simulated")
    if fit is not None:
        xs = np.linspace(min(x), max(x), 50)
        ax.plot(xs, fit["slope"] * xs + fit["intercept"], "-",
                label=f"fit: slope {fit['slope']:.4g}, R² = {fit['r2']:.4f}")
    if marker_y is not None:
        ax.axhline(marker_y, color="k", ls=":", label=marker_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7)
    _save(fig, path)
    plt.close(fig)


def group_curves(curves: dict, groups: dict[str, str], path: Path) -> None:
    """Measured load-extension curves, one colour per group."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    colours = {}
    for sid, c in curves.items():
        g = groups.get(sid, "?")
        colour = colours.setdefault(g, f"C{len(colours)}")
        ax.plot(c.extension_m * 1e3, c.load_N, lw=0.8, color=colour, label=g if g not in ax.get_legend_handles_labels()[1] else None)
    ax.set_xlabel("extension [mm]")
    ax.set_ylabel("load [N]")
    ax.set_title("measured curves by group")
    ax.legend(fontsize=7)
    _save(fig, path)
    plt.close(fig)


def histograms(rows: list[dict], keys: list[str], path: Path, title: str) -> None:
    import numpy as np

    plt = _pyplot()
    fig, axes = plt.subplots(1, len(keys), figsize=(3.0 * len(keys), 2.8))
    for ax, k in zip(np.atleast_1d(axes), keys):
        v = [r[k] for r in rows if r.get(k) is not None]
        ax.hist(v, bins=min(40, max(5, len(v) // 10)), color="C0", alpha=0.8)
        ax.set_xlabel(k)
    np.atleast_1d(axes)[0].set_ylabel("fibres")
    fig.suptitle(title)
    _save(fig, path)
    plt.close(fig)


def curve_overlay(curves: list, path: Path, title: str) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    for c in curves:
        ax.plot(c.extension_mm, c.force_N, lw=0.7, alpha=0.8)
    ax.set_xlabel("extension [mm]")
    ax.set_ylabel("force [N]")
    ax.set_title(title)
    _save(fig, path)
    plt.close(fig)
