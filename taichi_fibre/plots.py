"""The figures every command writes (matplotlib, imported lazily; no screen needed).

Each ``*_figure`` function builds and returns a ``matplotlib.figure.Figure`` (no pyplot
state), so a test or a notebook can look at its axes, labels and reference values;
``save`` writes one in ``FORMAT``. Names, units, sizes and colours come from ``style``.
Values arrive in the units their keys name (``elongation_mm``) or in SI (scenario
parameters, shown in their display unit).
"""
from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from . import signals, style
from .units import display, from_display

FORMAT = "png"  # png, svg or pdf: set once by the caller (the CLI's --plot-format)

_CAPTURED: list[dict[str, Any]] = []


@contextmanager
def capture() -> Iterator[dict[str, Any]]:
    """Inside ``with plots.capture() as figs:`` every figure saved is also kept in ``figs``
    (file name -> Figure), to be inspected through matplotlib's objects (tests)."""
    figs: dict[str, Any] = {}
    _CAPTURED.append(figs)
    try:
        yield figs
    finally:
        _CAPTURED.remove(figs)


def _new(size: str | tuple[float, float] = "single"):
    """A Figure with constrained layout, styled by ``style.rc``."""
    import matplotlib
    from matplotlib.figure import Figure

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    with matplotlib.rc_context(style.rc()):
        fig = Figure(figsize=style.SIZE.get(size, size) if isinstance(size, str) else size, layout="constrained")
    FigureCanvasAgg(fig)  # drawable without pyplot (savefig switches to the format's own canvas)
    return fig


def _styled(fn):
    """Build the figure under the style's rc settings (fonts, grid, formatters)."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context(style.rc()):
            return fn(*args, **kwargs)

    return wrapper


def save(fig, path: Path, dpi: float | None = None) -> Path:
    """Save in FORMAT through a temporary name and a rename (no half-written figure); the path written."""
    import os

    import matplotlib

    path = Path(path).with_suffix(f".{FORMAT}")
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    ours = not os.path.lexists(tmp)  # a file of that name that was there before is not removed
    try:
        with matplotlib.rc_context(style.rc()):
            fig.savefig(tmp, dpi=dpi or style.DPI, format=FORMAT, bbox_inches="tight", pad_inches=0.05)
        os.replace(tmp, path)
    except BaseException:
        if ours:
            tmp.unlink(missing_ok=True)
        raise
    for figs in _CAPTURED:
        figs[path.name] = fig
    return path


def draw(path: Path, make: Callable[[], Any]) -> Path | None:
    """``save(make(), path)``: the figure drawn and saved, unless an interruption is waiting or comes
    while it is drawn (``signals.skippable``): then none, and None (the results are written without it)."""
    try:
        with signals.skippable(Path(path).with_suffix(f".{FORMAT}").name):
            return save(make(), path)
    except signals.Skipped:
        return None


def _legend_below(fig, ax_or_axes, ncols: int = 2) -> None:
    """One legend under the axes, outside them: it never covers data."""
    axes = ax_or_axes if isinstance(ax_or_axes, (list, tuple)) else [ax_or_axes]
    handles, labels, seen = [], [], set()
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab and not lab.startswith("_") and lab not in seen:
                seen.add(lab)
                handles.append(h)
                labels.append(lab)
    if handles:
        ncols = min(ncols, len(handles))
        labels = [_wrap(fig, lab, ncols) for lab in labels]
        fig.legend(handles, labels, loc="outside lower center", ncols=ncols)


def _wrap(fig, text: str, ncols: int) -> str:
    """``text`` broken into lines that fit a legend column of a figure ``ncols`` columns wide
    (measured with the renderer, at the legend's font size)."""
    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    prop = FontProperties(size=style.FONT_SIZE - 1)
    em = prop.get_size_in_points() * fig.dpi / 72.0
    room = fig.get_figwidth() * fig.dpi / ncols - 4.5 * em  # less the handle and the padding

    def width(t):
        return renderer.get_text_width_height_descent(t, prop, ismath=False)[0]

    lines, current = [], ""
    for word in text.split(" "):
        trial = f"{current} {word}".strip()
        if current and width(trial) > room:
            lines.append(current)
            current = word
        else:
            current = trial
    return "\n".join(lines + [current])


# A least-squares line is drawn where the points show a linear trend: not on a flat series
# (style.flat_limits), nor where the line explains less than 90 % of their variance (an S-shaped or
# levelling series, a scatter).
FIT_MIN_R2 = 0.9


def _flat(ax, values: Sequence[float]) -> float | None:
    """Apply the flat-result rule to ``ax``'s y-range; the spread in percent when it applied."""
    lim = style.flat_limits(values)
    if lim is None:
        return None
    ax.set_ylim(*lim)
    return style.spread_percent(values)


# ------------------------------------------------------------------ the paper's reference values
def table1_reference(name: str, fibre: str | None = None) -> dict[str, Any] | None:
    """Table 1 of the paper for the fibre a scenario is named after (or ``fibre``): means and SDs
    of elongation [mm], maximum stress [MPa], maximum load [N], the sample count."""
    from .population import reference_for
    from .reference import sadek2014

    fibre = fibre or reference_for(name)
    if fibre is None:
        return None
    t1 = sadek2014()["table1_measured"][fibre]
    return {"fibre": fibre, "n": t1["samples_valid"], **{k: t1[k] for k in (
        "elongation_mm", "max_stress_MPa", "max_load_N", "max_strain_percent", "work_of_rupture_mJ",
        "modulus_cN_per_tex")}}


def paper_band(name: str) -> tuple[float, float] | None:
    """The measured elongation mean +- SD of Table 1 [mm] for a scenario named after a paper fibre."""
    ref = table1_reference(name)
    if ref is None:
        return None
    e = ref["elongation_mm"]
    return (e["mean"] - e["sd"], e["mean"] + e["sd"])


# ------------------------------------------------------------------ curve.png (Figures 4 and 7)
def _newton_per_mpa(curve) -> float | None:
    """The load [N] of 1 MPa for this fibre (its loaded area x 1e6), read off the curve."""
    import numpy as np

    s, f = np.asarray(curve.stress_MPa, float), np.asarray(curve.force_N, float)
    ok = np.isfinite(s) & np.isfinite(f) & (np.abs(s) > 0)
    if not ok.any():
        return None
    k = float(np.median(f[ok] / s[ok]))
    return k if k > 0 and math.isfinite(k) else None


def _mark_maximum(ax, x: float, y: float, text: str, color: str = "k", avoid: tuple[float, float] | None = None) -> None:
    """The paper's triangle at the maximum, labelled beside it inside the axes, clear of a rising curve
    and of the point ``avoid`` (a reference marker the label box must not cover): on the side away from it."""
    ax.plot([x], [y], marker="v", ms=8, color=color, ls="none", zorder=5, label="maximum (▼)")
    x0, x1 = ax.get_xlim()
    right_half = (x - x0) > 0.5 * (x1 - x0)
    if avoid is not None and avoid[1] >= y:  # a reference above: a box above would cover it on its side
        right_half = avoid[0] > x
    ax.annotate(text, (x, y), xytext=(-14 if right_half else 14, 16), textcoords="offset points",
                ha="right" if right_half else "left", va="bottom", fontsize=style.FONT_SIZE - 1,
                arrowprops={"arrowstyle": "-", "color": "0.5", "lw": 0.6, "shrinkB": 5},
                bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.6", "alpha": 0.9}, zorder=6)


@_styled
def curve_figure(result, band: tuple[float, float] | None = None, measured: dict | None = None,
                 primary: str | None = None, reference: bool = True):
    """Load-extension curve of one test, as the paper's Figures 4 and 7.

    ``primary``: "stress" [MPa] (default) or "force" [N] on the left axis, the other on the
    right; "force" when ``measured`` curves (sample id -> lab.Curve, loads in N) are
    overlaid, since their stresses would need each sample's diameter. Strain [%] over the
    fibre length is on the top axis. The maximum is marked (value and elongation) unless the
    test is unfinished (status other than done: no maximum is claimed). Where the scenario is
    named after a paper fibre, Table 1's mean +- SD of elongation and of maximum stress (or
    load) is drawn as a cross; ``band`` shades an elongation range [mm] instead.
    """
    import numpy as np

    c = result.curve
    k = _newton_per_mpa(c)
    primary = primary or ("force" if measured else "stress")
    if primary not in ("stress", "force"):
        raise ValueError(f"primary must be 'stress' or 'force', not {primary!r}")
    if primary == "stress" and k is None:
        primary = "force"  # an empty curve has no area to convert with
    stress = primary == "stress"
    ref = table1_reference(result.name) if (reference and band is None) else None

    turns = [t for t in (result.extra.get("cycles") or []) if t.get("turn_extension_mm") is not None]
    fig = _new("tall")
    if turns:  # the cycles in time below: on the load-extension plane they lie on one another
        ax, when = fig.subplots(2, 1, height_ratios=[3, 1.3])
    else:
        ax, when = fig.subplots(), None
    ys = []
    for i, m in enumerate((measured or {}).values()):
        ax.plot(display(m.extension_m, "length"), m.load_N, lw=0.7, color=style.MEASURED, zorder=1,
                label=f"measured curves ({len(measured)})" if i == 0 else None)
        ys.append(np.nanmax(m.load_N) if len(m.load_N) else 0.0)
    y = c.stress_MPa if stress else c.force_N
    if turns:  # cycles: one colour each, loading solid, unloading dashed
        for i, (part, unloading) in enumerate(_cycles(c.extension_mm)):
            look = dict(ls="--" if unloading else "-", color=f"C{(i // 2) % 10}")
            ax.plot(c.extension_mm[part], y[part], lw=1.4, zorder=3, **look,
                    label=f"cycle {i // 2 + 1}" + (" (loading —, unloading – –)" if i == 0 else "")
                    if not unloading else None)
            when.plot(c.time_s[part], c.extension_mm[part], lw=1.2, **look)
        when.set_xlabel(style.label("simulated_time_s"))
        when.set_ylabel(style.label("extension_mm"))
        when.set_ylim(bottom=0)
        tx = [t["turn_extension_mm"] for t in turns]
        ty = [t["turn_force_N"] / k if stress else t["turn_force_N"] for t in turns]
        ax.plot(tx, ty, "^", color="k", mfc="white", ms=7, zorder=5,
                label=f"turned round and unloaded to zero force ({len(turns)} cycles)")
    else:
        ax.plot(c.extension_mm, y, color=style.OURS, lw=1.6, zorder=3, label="simulated, at the pulled ball")
        ax.plot(c.extension_mm, c.reaction_N / k if stress else c.reaction_N, lw=0.9, ls="--", color="C1", zorder=4,
                label="simulated, reaction at the fixed ball")
    ys.append(float(np.nanmax(y)) if len(y) else 0.0)
    typed = result.extra.get("curve_type") if result.broken_bonds else None  # a failure's type: none without one
    if result.status == "done" and typed in ("linear-brittle", "polynomial-brittle") and len(y) \
            and y[-1] > 0.2 * np.nanmax(y):  # stopped at the break: a single strand then carries nothing
        at = result.extension_at_break_mm if result.extension_at_break_mm is not None else float(c.extension_mm[-1])
        ax.plot([c.extension_mm[-1], at, at], [y[-1], y[-1], 0.0], ":", color=style.OURS, lw=1.4, zorder=3,
                label="failure: the load drops to zero (the test stops at its first break)")
    elif result.status == "done" and typed == "gradual" and len(y) and 0 < y[-1] < 0.2 * np.nanmax(y):
        ax.plot([c.extension_mm[-1]], [y[-1]], "x", color=style.OURS, ms=7, zorder=4,
                label=f"end of the test: the load fell to {y[-1] / np.nanmax(y):.0%} of its maximum")
    xmax = float(np.nanmax(c.extension_mm)) if len(c.extension_mm) else 1.0
    if band is not None:
        ax.axvspan(band[0], band[1], color=style.REFERENCE_FILL, zorder=0, label="measured elongation range")
        xmax = max(xmax, band[1])
    if ref is not None:
        e = ref["elongation_mm"]
        q = ref["max_stress_MPa"] if stress else ref["max_load_N"]
        ax.errorbar([e["mean"]], [q["mean"]], xerr=[e["sd"]], yerr=[q["sd"]], fmt="o", ms=10, mfc="none",
                    mec=style.PAPER, ecolor=style.PAPER, color=style.PAPER, capsize=3, lw=0.9, zorder=2,
                    label=f"{style.PAPER_NAME}, Table 1, {ref['fibre']} (n = {ref['n']}): mean ± SD")
        xmax = max(xmax, e["mean"] + e["sd"])
        ys.append(q["mean"] + q["sd"])
    top = max([v for v in ys if math.isfinite(v)] or [1.0])
    ax.set_xlim(0.0, 1.06 * xmax if xmax > 0 else 1.0)
    ymin = float(np.nanmin(y)) if len(y) else 0.0
    ax.set_ylim(min(0.0, 1.1 * ymin), 1.18 * top if top > 0 else 1.0)
    ax.set_xlabel(style.label("extension_mm"))
    ax.set_ylabel(style.label("stress_MPa" if stress else "force_N"))
    if k is not None:
        conv = ((lambda s: s * k), (lambda f: f / k)) if stress else ((lambda f: f / k), (lambda s: s * k))
        sec = ax.secondary_yaxis("right", functions=conv)
        sec.set_ylabel(style.label("force_N" if stress else "stress_MPa"))
    length = result.length_mm
    if length:
        top_ax = ax.secondary_xaxis("top", functions=(lambda e: display(e / length, "strain"), lambda s: from_display(s, "strain") * length))
        top_ax.set_xlabel(f"strain over the fibre length {style.number(length)} mm [%]")
    if result.max_force_N is not None:  # an unfinished test (status max_steps) claims no maximum
        peak = result.max_stress_MPa if stress else result.max_force_N
        other = (style.quantity_text(result.max_force_N, "N") if stress
                 else style.quantity_text(result.max_stress_MPa, "MPa"))
        text = (f"maximum {style.quantity_text(peak, 'MPa' if stress else 'N')} ({other})\n"
                f"at {style.quantity_text(result.elongation_mm, 'mm')}"
                + (f" ({style.quantity_text(result.strain_percent, '%')})" if result.strain_percent is not None else ""))
        mark = (ref["elongation_mm"]["mean"], ref["max_stress_MPa"]["mean"] if stress else ref["max_load_N"]["mean"]) \
            if ref is not None else None
        _mark_maximum(ax, result.elongation_mm, peak, text, avoid=mark)
    title = f"{result.name}: {result.kind} test" + (f", {result.failure_mode} failure of its first bond"
                                                    if result.failure_mode != "none" else "")
    if result.extra.get("target_stress_MPa") is not None:
        title += f", stopped at its target stress {style.quantity_text(result.extra['target_stress_MPa'], 'MPa')}"
    if typed in style.CURVE_TYPES:
        letter, words = style.CURVE_TYPES[typed]
        title += f"\ncurve type ({letter}): {words}"
        if typed == "gradual" and result.extra.get("break_step") is not None \
                and result.steps <= result.extra["break_step"]:
            title += "\n(its intact strands still join the grips: the test stopped at its first break)"
    if result.status != "done":
        title += f"\nunfinished ({style.STATUS.get(result.status, result.status)}): no maximum claimed"
    ax.set_title(title)
    _legend_below(fig, ax, ncols=2 if ref is None else 1)
    return fig


def _cycles(extension) -> list[tuple[slice, bool]]:
    """The loading and unloading runs of a cyclic curve, in order: (slice of its records, unloading),
    each run sharing its turning record with the next (loading and unloading alternate)."""
    import numpy as np

    step = np.sign(np.diff(np.asarray(extension, float)))
    for i in range(1, len(step)):  # a record without motion keeps the run it is in
        if step[i] == 0:
            step[i] = step[i - 1]
    runs, start = [], 0
    for i in range(1, len(step) + 1):
        if i == len(step) or step[i] != step[start]:
            runs.append((slice(start, i + 1), bool(step[start] < 0)))
            start = i
    if runs and runs[0][1]:  # an unloading first (never): counted as a run of its own cycle
        runs.insert(0, (slice(0, 1), False))
    return runs


@_styled
def tension_ratio_figure(result, measured: dict | None = None):
    """A capstan test: the pull over the hold force against the pulled end's travel, with the capstan
    law exp(mu theta), the ratio of a fibre of finite thickness and the window over which steady sliding
    is judged (the mean there is the test's tension ratio). ``measured``: unused (no lab
    export of a capstan test is read)."""
    import numpy as np

    from .kinds.capstan import STEADY_WINDOW

    c, x = result.curve, result.extra
    hold = x["hold_force_N"]
    fig = _new("single")
    ax = fig.subplots()
    ax.plot(c.extension_mm, c.force_N / hold, color=style.OURS, lw=1.4, zorder=3, label=r"simulated $T_\mathrm{pull}/T_\mathrm{hold}$")
    ax.axhline(x["capstan_ratio"], color=style.PAPER, ls="--", lw=1.1,
               label=f"capstan law exp(μθ) = {style.number(x['capstan_ratio'], 4)}")
    ax.axhline(x["theory_tension_ratio"], color="0.3", ls=":", lw=1.1,
               label=r"fibre of finite thickness $\exp(\mu\theta D_d/(D_d + D))$" + f" = {style.number(x['theory_tension_ratio'], 4)}")
    travel = float(np.nanmax(c.extension_mm)) if len(c.extension_mm) else 0.0
    if travel > 0:
        ax.axvspan((1.0 - STEADY_WINDOW) * travel, travel, color=style.REFERENCE_FILL, zorder=0,
                   label="steady sliding judged here")
    if x.get("tension_ratio") is not None:
        ax.plot([travel], [x["tension_ratio"]], "o", color=style.OURS, ms=6, zorder=4,
                label=f"tension ratio while sliding {style.number(x['tension_ratio'], 4)}")
    ax.set_xlim(0.0, travel * 1.02 if travel > 0 else 1.0)
    ax.set_ylim(0.0, 1.15 * max([x["capstan_ratio"], *(c.force_N / hold if len(c.force_N) else [1.0])]))
    ax.set_xlabel("pulled end's travel [mm]")
    ax.set_ylabel(r"tension ratio $T_\mathrm{pull}/T_\mathrm{hold}$")
    sec = ax.secondary_yaxis("right", functions=(lambda r: r * hold, lambda f: f / hold))
    sec.set_ylabel(style.label("force_N").replace("load", "pull"))
    title = f"{result.name}: capstan test, hold {style.quantity_text(hold, 'N')}"
    if result.status != "done":
        title += f"\n{style.STATUS.get(result.status, result.status)}: no tension ratio claimed"
    ax.set_title(title)
    _legend_below(fig, ax, ncols=1)
    return fig


@_styled
def friction_figure(result, measured: dict | None = None):
    """A crossing test: the pull on fibre B against its slide along A, with the friction limit mu N of
    the contact and the sliding friction measured at the end. ``measured``: unused."""
    import numpy as np

    c, x = result.curve, result.extra
    limit = x["theory_friction_coefficient"] * x["theory_normal_force_N"]
    fig = _new("single")
    ax = fig.subplots()
    ax.plot(c.extension_mm * 1e3, c.force_N, color=style.OURS, lw=1.4, zorder=3,
            label="pull on fibre B (rising: past μN its excess accelerates B)")
    ax.axhline(limit, color=style.PAPER, ls="--", lw=1.1,
               label=f"friction limit μN = {style.number(limit, 4)} N (μ = {style.number(x['theory_friction_coefficient'])})")
    if x.get("friction_force_N") is not None and len(c.extension_mm):
        ax.plot([c.extension_mm[-1] * 1e3], [x["friction_force_N"]], "o", color="0.2", ms=6, zorder=4,
                label=f"the contact's friction force at the end, {style.number(x['friction_force_N'], 4)} N")
    top = max([limit, *(c.force_N if len(c.force_N) else [0.0])])
    ax.set_ylim(0.0, 1.2 * top if top > 0 else 1.0)
    ax.set_xlim(0.0, float(np.nanmax(c.extension_mm)) * 1e3 * 1.02 if len(c.extension_mm) else 1.0)
    ax.set_xlabel("slide of fibre B along A [µm]")
    ax.set_ylabel("tangential force [N]")
    title = f"{result.name}: crossing test, normal load {style.quantity_text(x['theory_normal_force_N'], 'N')}"
    if result.status != "done":
        title += f"\n{style.STATUS.get(result.status, result.status)}"
    ax.set_title(title)
    _legend_below(fig, ax, ncols=1)
    return fig


# The figure of one run (curve.png), by the kind's ``figure``
RUN_FIGURES = {"load_extension": curve_figure, "tension_ratio": tension_ratio_figure, "friction": friction_figure}


def load_extension(result, path: Path, band: tuple[float, float] | None = None, measured: dict | None = None,
                   primary: str | None = None):
    """curve.png: ``curve_figure`` saved at ``path`` (in FORMAT); the Figure."""
    fig = curve_figure(result, band=band, measured=measured, primary=primary)
    save(fig, path)
    return fig


# ------------------------------------------------------------------ fibre reproduce
@_styled
def table3_figure(fibre: str, series: dict[str, list[float]]):
    """Table 3 of the paper beside ours: simulated elongation at the measured maximum stress and
    the relative error (Eq. 4) against the bond modulus, the measured elongation and the
    selected moduli marked."""
    import numpy as np

    from .calibration import relative_error
    from .reference import sadek2014

    t3 = sadek2014()["table3_calibration"][fibre]
    e_m = t3["measured_elongation_mm"]
    x = display(np.asarray(series["x"], float), "modulus")
    ours = np.asarray(series["ours"], float)
    paper = np.asarray(series["paper"], float)
    re_ours = np.array([relative_error(e_m, v) for v in ours])
    re_paper = np.array([row[2] for row in t3["rows"]], float)
    sel_paper = display(t3["selected_E_bar_Pa"], "modulus")
    sel_ours = float(x[int(np.argmin(re_ours))])

    fig = _new("tall")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    top.plot(x, paper, "s--", color=style.PAPER, mfc="white", lw=0.9, label=f"{style.PAPER_NAME}, Table 3")
    top.plot(x, ours, "o-", color=style.OURS, lw=1.2, ms=5, label="ours (taichi-fibre)")
    top.axhline(e_m, color="0.4", ls=":", lw=1.2, label=f"measured elongation, Table 1: {e_m:g} mm")
    if sel_ours == sel_paper:
        selected = [(sel_paper, f"selected: {style.number(sel_paper)} GPa (paper and ours)", "-")]
    else:
        selected = [(sel_paper, f"selected by the paper: {style.number(sel_paper)} GPa", "-"),
                    (sel_ours, f"selected by ours: {style.number(sel_ours)} GPa", "--")]
    for sel, text, ls in selected:
        for a in (top, bottom):
            a.axvline(sel, color=style.CHOSEN, ls=ls, lw=1.0, alpha=0.8, label=text if a is top else None)
    top.set_ylabel("elongation at the measured\nmaximum stress [mm]")
    w = 0.8 * float(np.min(np.diff(np.sort(x)))) / 2 if len(x) > 1 else 0.2
    bottom.bar(x - w / 2, re_paper, w, color="white", edgecolor=style.PAPER, hatch="///", lw=0.8,
               label=f"{style.PAPER_NAME}, relative error")
    bottom.bar(x + w / 2, re_ours, w, color=style.OURS, label="ours, relative error")
    bottom.set_ylabel(style.label("relative_error_percent").replace(", Eq. 4", "\n(Eq. 4)"))
    bottom.set_xlabel(style.parameter_label("bond.modulus"))
    bottom.set_xticks(x, [style.number(v) for v in x])
    top.set_title(f"Table 3, {fibre} fibre: calibration of the bond modulus")
    _legend_below(fig, [top, bottom], ncols=2)
    return fig


@_styled
def fig8a_figure(series: dict[str, list[float]]):
    """Figure 8a: simulated elongation against fibre length, the paper's range and mean strain beside ours."""
    import numpy as np

    from .reference import sadek2014

    ls_ = sadek2014()["figure8_sweeps"]["length_sweep"]
    x = np.asarray(series["x"], float)
    e = np.asarray(series["ours"], float)
    slope, intercept, r2 = series["fit"]
    strain = float(np.mean(display(e / x, "strain")))
    fig = _new("single")
    ax = fig.subplots()
    xs = np.linspace(0.0, x.max() * 1.05, 50)
    ax.plot(xs, from_display(ls_["mean_strain_percent"], "strain") * xs, "--", color=style.PAPER, lw=0.9,
            label=f"{style.PAPER_NAME}: mean strain {ls_['mean_strain_percent']:g} % (elongation = strain × l)")
    lo, hi = ls_["elongation_range_mm"]
    ax.plot([x.min(), x.max()], [lo, hi], "s", color=style.PAPER, mfc="white", ms=7,
            label=f"{style.PAPER_NAME}: {lo:g} mm at {x.min():g} mm, {hi:g} mm at {x.max():g} mm, R² = 0.99")
    ax.plot(x, e, "o", color=style.OURS, ms=5, zorder=4, label=f"ours, mean strain {strain:.3f} %")
    ax.plot(xs, slope * xs + intercept, "-", color=style.OURS, lw=1.0,
            label=f"ours, least squares: slope {style.number(slope, 4)} mm/mm, R² = {r2:.4f}")
    ax.set_xlim(x.min() - 2.5, x.max() + 2.5)
    ax.set_ylim(0.85 * min(e.min(), lo), 1.08 * max(e.max(), hi))
    ax.set_xlabel(style.parameter_label("fibre.length"))
    ax.set_ylabel(style.label("elongation_mm"))
    ax.set_title(f"Figure 8a: effect of fibre length (unretted, D = {ls_['diameter_mm']:.2f} mm)")
    _legend_below(fig, ax, ncols=1)
    return fig


@_styled
def fig8b_figure(series: dict[str, list[float]]):
    """Figure 8b: simulated elongation against fibre diameter, on a y-range that keeps a flat
    result flat (style.flat_limits); the spread in the title."""
    import numpy as np

    from .reference import sadek2014

    f8 = sadek2014()["figure8_sweeps"]
    ds, strain = f8["diameter_sweep"], f8["length_sweep"]["mean_strain_percent"]
    x = np.asarray(series["x"], float)
    e = np.asarray(series["ours"], float)
    slope, intercept, r2 = series["fit"]
    fig = _new("single")
    ax = fig.subplots()
    expected = from_display(strain, "strain") * ds["length_mm"]
    ax.axhline(expected, color=style.PAPER, ls="--", lw=0.9,
               label=f"{style.PAPER_NAME}: {ds['finding']}; its Figure 8a mean strain {strain:g} % "
                     f"× l = {expected:.3f} mm")
    ax.plot(x, e, "o", color=style.OURS, ms=5, zorder=4, label="ours")
    if _flat(ax, list(e) + [expected]) is None and r2 >= FIT_MIN_R2:  # a line only where the points show a trend
        xs = np.linspace(x.min(), x.max(), 20)
        ax.plot(xs, slope * xs + intercept, "-", color=style.OURS, lw=1.0,
                label=f"ours, least squares: slope {style.number(slope, 3)} mm/mm, R² = {r2:.2f}")
    pad = 0.1 * float(np.ptp(x)) if len(x) > 1 else 0.05
    ax.set_xlim(x.min() - pad, x.max() + pad)
    ax.set_xlabel(style.parameter_label("fibre.diameter"))
    ax.set_ylabel(style.label("elongation_mm"))
    spread = style.spread_percent(e)
    words = "flat within" if spread is not None and spread < style.FLAT_PERCENT else "spread"
    ax.set_title(f"Figure 8b: effect of fibre diameter (unretted, l = {ds['length_mm']:g} mm)\n"
                 f"ours {words} {style.number(spread, 2)} % (max − min over mean)")
    _legend_below(fig, ax, ncols=1)
    return fig


# ------------------------------------------------------------------ calibration.png
@_styled
def calibration_figure(cal, name: str):
    """The candidates of a calibration against the parameter in its display unit, the measured
    target as a line, the chosen value marked; two targets: both parameters."""
    if len(cal.parameters) > 1:
        return _calibration_two(cal, name)
    import numpy as np

    p = cal.parameters[0]
    pname, punit, factor = style.parameter(p)
    rows = sorted(cal.rows, key=lambda r: r.values[p])
    x = np.array([r.values[p] * factor for r in rows])
    e = display(np.array([r.simulated_elongation_m for r in rows]), "length")
    re = np.array([r.relative_error_percent for r in rows])
    e_m = display(cal.measured_elongation_m, "length")
    bx, be = cal.best.values[p] * factor, display(cal.best.simulated_elongation_m, "length")

    fig = _new("tall")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    top.plot(x, e, "-", color="0.75", lw=0.8, zorder=1)
    top.plot(x, e, "o", color=style.OURS, ms=5, zorder=3,
             label=f"simulated ({len(rows)} candidates" + (f", {len(cal.rounds)} rounds)" if cal.mode == "solve" else ")"))
    top.axhline(e_m, color="0.3", ls=":", lw=1.2, label=f"measured elongation (target): {style.number(e_m)} mm")
    for a in (top, bottom):
        a.axvline(bx, color=style.CHOSEN, ls="--", lw=1.0, zorder=2)
    top.plot([bx], [be], "*", color=style.CHOSEN, ms=13, zorder=5,
             label=f"chosen: {style.quantity_text(bx, punit, 4)}, RE = {cal.best.relative_error_percent:.3g} %")
    top.set_ylabel("simulated elongation at the\nmeasured maximum stress [mm]")
    bottom.plot(x, re, "o-", color=style.OURS, ms=4, lw=0.8)
    bottom.plot([bx], [cal.best.relative_error_percent], "*", color=style.CHOSEN, ms=11, zorder=5)
    if cal.mode != "solve":
        bottom.set_ylim(bottom=0.0)
    else:  # the rounds close in on the target: RE spans decades
        bottom.set_yscale("log")
        if cal.tolerance_percent:
            bottom.axhline(cal.tolerance_percent, color="0.3", ls=":", lw=1.0,
                           label=f"tolerance {cal.tolerance_percent:g} %")
    bottom.set_ylabel("relative error RE\n(Eq. 4) [%]")
    bottom.set_xlabel(style.with_unit(pname, punit))
    top.set_title(f"{name}: {cal.mode} calibration of {pname}\n"
                  f"at the measured maximum stress {style.number(display(cal.measured_max_stress_Pa, 'pressure'))} MPa")
    _legend_below(fig, [top, bottom], ncols=1)
    return fig


def _calibration_two(cal, name: str):
    import numpy as np
    from matplotlib.colors import LogNorm

    pm, ps = cal.parameters[:2]
    (nm, um, fm), (ns, us, fs) = style.parameter(pm), style.parameter(ps)
    rows = cal.rows
    xm = np.array([r.values[pm] * fm for r in rows])
    xs = np.array([r.values[ps] * fs for r in rows])
    e = display(np.array([r.simulated_elongation_m for r in rows]), "length")
    s = display(np.array([r.simulated_max_stress_Pa for r in rows]), "pressure")
    score = np.array([max(r.relative_error_percent, r.stress_error_percent or 0.0) for r in rows])
    b = cal.best
    bm, bs = b.values[pm] * fm, b.values[ps] * fs
    e_m, s_m = display(cal.measured_elongation_m, "length"), display(cal.measured_max_stress_Pa, "pressure")

    fig = _new("row3")
    a, b1, b2 = fig.subplots(1, 3)
    sc = a.scatter(xm, xs, c=np.maximum(score, 1e-3), cmap="viridis_r", s=22, zorder=3,
                   norm=LogNorm(vmin=max(1e-3, score.min()), vmax=max(score.max(), 1e-3 * 10)))
    fig.colorbar(sc, ax=a, label="the larger relative error,\nelongation or stress [%]")
    a.set_xlabel(style.with_unit(nm, um))
    a.set_ylabel(style.with_unit(ns, us))
    a.set_title(f"(a) {len(rows)} candidates, {len(cal.rounds)} rounds")
    b1.plot(xm, e, "o", color=style.OURS, ms=4, label="simulated candidates")
    b1.axhline(e_m, color="0.3", ls=":", lw=1.2, label=f"measured elongation {style.number(e_m)} mm, "
                                                       f"measured maximum stress {style.number(s_m)} MPa")
    b1.set_xlabel(style.with_unit(nm, um))
    b1.set_ylabel(style.label("elongation_mm"))
    b1.set_title("(b) elongation")
    b2.plot(xs, s, "o", color=style.OURS, ms=4)
    b2.axhline(s_m, color="0.3", ls=":", lw=1.2)
    b2.set_xlabel(style.with_unit(ns, us))
    b2.set_ylabel(style.label("max_stress_MPa"))
    b2.set_title("(c) maximum stress")
    chosen = (f"chosen: {style.quantity_text(bm, um, 4)}, {style.quantity_text(bs, us, 4)} "
              f"(RE {b.relative_error_percent:.2g} % on elongation, {b.stress_error_percent or 0.0:.2g} % on stress)")
    for ax_, (u, v) in ((a, (bm, bs)), (b1, (bm, display(b.simulated_elongation_m, "length"))),
                        (b2, (bs, display(b.simulated_max_stress_Pa, "pressure")))):
        ax_.plot([u], [v], "*", color=style.CHOSEN, ms=13, zorder=5, label=chosen if ax_ is a else None)
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    for ax_, axis in ((a, "x"), (a, "y"), (b1, "x"), (b2, "x")):  # candidates spread over brackets of factors
        getattr(ax_, f"set_{axis}scale")("log")
        which = getattr(ax_, f"{axis}axis")
        which.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        which.set_major_formatter(ScalarFormatter())
        which.set_minor_formatter(NullFormatter())
    fig.suptitle(f"{name}: calibration of {nm} and {ns} with breakage (logarithmic parameter axes)")
    _legend_below(fig, [b1, a], ncols=1)
    return fig


# ------------------------------------------------------------------ fibre sweep
def _along(v, x, y):
    """y(v) through the points (x, y) (x increasing), straight on beyond the ends (an axis's margins)."""
    import numpy as np

    v = np.asarray(v, float)
    out = np.interp(v, x, y)
    if len(x) > 1:
        lo, hi = v < x[0], v > x[-1]
        out = np.where(lo, y[0] + (v - x[0]) * (y[1] - y[0]) / (x[1] - x[0]), out)
        out = np.where(hi, y[-1] + (v - x[-1]) * (y[-1] - y[-2]) / (x[-1] - x[-2]), out)
    return out


@_styled
def sweep_figure(path: str, x_si: Sequence[float], y: Sequence[float | None], output: str, title: str,
                 fit: dict | None = None, fit_factor: float | None = None, theory: Sequence | None = None,
                 top: tuple | None = None, paper: Sequence | None = None):
    """One output against one parameter (its display unit). ``fit``: slope, intercept, r2 of a
    line fitted against the parameter times ``fit_factor`` (the sweep's display unit), drawn where
    the points show a trend (``FIT_MIN_R2``, not flat). ``theory``: curves (label, x [SI], y
    [output's unit]) drawn as lines; ``paper``: the paper's points (label, x [SI], y) where the
    sweep is one of its figures; ``top``: (label, x [SI], the same points in the top axis's unit)
    for a second, monotone scale of the parameter above."""
    import numpy as np

    pname, punit, factor = style.parameter(path)
    x = np.asarray(x_si, float) * factor
    yv = np.array([np.nan if v is None else v for v in y], float)
    fig = _new("single")
    ax = fig.subplots()
    ax.plot(x, yv, "o", color=style.OURS, ms=5, zorder=3, label="simulated")
    for label, px, py in paper or ():
        ax.plot(np.asarray(px, float) * factor, py, "s", color=style.PAPER, mfc="white", ms=7, zorder=2, label=label)
    for i, (label, tx, ty) in enumerate(theory or ()):
        ax.plot(np.asarray(tx, float) * factor, ty, ("--", ":", "-.")[i % 3], color="0.2", lw=1.1, label=label)
    spread = _flat(ax, list(yv) + [v for _, _, ty in theory or () for v in ty]
                   + [v for _, _, py in paper or () for v in py])
    if fit is not None and spread is None and fit["r2"] >= FIT_MIN_R2:
        k = (fit_factor or factor) / factor  # slope per display unit of this axis
        xs = np.linspace(np.nanmin(x), np.nanmax(x), 50)
        slope = fit["slope"] * k
        ax.plot(xs, slope * xs + fit["intercept"], "-", color=style.OURS, lw=1.0,
                label=f"least squares: slope {style.number(slope, 4)} "
                      f"{style.unit(output) or '1'}/{punit or '1'}, R² = {fit['r2']:.4f}")
    elif fit is not None and spread is None:  # said in the legend, below the axes: it covers no point
        ax.plot([], [], " ", label=f"no least-squares line: no linear trend (R² = {fit['r2']:.2f})")
    if top is not None:
        tlabel, tx, tv = top
        tx = np.asarray(tx, float) * factor
        second = ax.secondary_xaxis("top", functions=(lambda v: _along(v, tx, tv), lambda v: _along(v, tv, tx)))
        second.set_xlabel(tlabel)
    ax.set_xlabel(style.with_unit(pname, punit))
    ax.set_ylabel(style.label(output))
    ax.set_title(title + (f"\nflat within {style.number(spread, 2)} % (max − min over mean)" if spread is not None else ""),
                 pad=30 if top is not None else None)  # above the top axis's label
    missing = int(np.isnan(yv).sum())
    if missing:
        ax.text(0.02, 0.02, f"{missing} point(s) without a value (unfinished)", transform=ax.transAxes, fontsize=7)
    _legend_below(fig, ax, ncols=1)
    return fig


@_styled
def heatmap_figure(paths: tuple[str, str], xs_si: Sequence[float], ys_si: Sequence[float],
                   values: dict[tuple[float, float], float | None], output: str, title: str):
    """One output over a 2-D grid of two parameters (display units), each cell labelled with its value."""
    import numpy as np

    (nx, ux, fx), (ny, uy, fy) = style.parameter(paths[0]), style.parameter(paths[1])
    xs, ys = sorted(set(xs_si)), sorted(set(ys_si))
    z = np.full((len(ys), len(xs)), np.nan)
    for (vx, vy), v in values.items():
        if v is not None:
            z[ys.index(vy), xs.index(vx)] = v
    fig = _new("single")
    ax = fig.subplots()
    finite = z[np.isfinite(z)]
    lim = style.flat_limits(finite) if finite.size else None
    vmin, vmax = lim if lim else ((finite.min(), finite.max()) if finite.size else (0, 1))
    im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis", vmin=vmin, vmax=vmax)
    ax.grid(False)
    for i in range(len(ys)):
        for j in range(len(xs)):
            v = z[i, j]
            shade = (v - vmin) / (vmax - vmin) if math.isfinite(v) and vmax > vmin else 0.0
            ax.text(j, i, style.number(v) if math.isfinite(v) else "–", ha="center", va="center", fontsize=7,
                    color="black" if shade > 0.6 else "white")
    ax.set_xticks(range(len(xs)), [style.number(v * fx) for v in xs])
    ax.set_yticks(range(len(ys)), [style.number(v * fy) for v in ys])
    ax.set_xlabel(style.with_unit(nx, ux))
    ax.set_ylabel(style.with_unit(ny, uy))
    fig.colorbar(im, ax=ax, label=style.label(output))
    spread = style.spread_percent(finite) if lim else None
    ax.set_title(title + (f"\nflat within {style.number(spread, 2)} % (max − min over mean)" if spread is not None else ""))
    return fig


# ------------------------------------------------------------------ fibre population
POPULATION_KEYS = ("max_force_N", "max_stress_MPa", "strain_percent", "elongation_mm", "work_of_rupture_mJ",
                   "modulus_cN_per_tex")


@_styled
def histograms_figure(pop, keys: Sequence[str] = POPULATION_KEYS):
    """Histograms of Table 1's properties over the population, with our mean and, when the
    population has a reference fibre, Table 1's mean and mean +- SD."""
    import numpy as np

    from .population import TABLE1_KEYS
    from .reference import sadek2014

    t1 = sadek2014()["table1_measured"][pop.reference] if pop.reference else None
    ncol = 3 if len(keys) > 4 else len(keys)
    nrow = -(-len(keys) // ncol)
    fig = _new("grid" if nrow > 1 else "row3")
    axes = np.atleast_1d(fig.subplots(nrow, ncol)).ravel()
    for ax, key in zip(axes, keys):
        v = np.array([r[key] for r in pop.results if r.get(key) is not None], float)
        v = v[np.isfinite(v)]
        ref = t1.get(TABLE1_KEYS.get(key, ""), None) if t1 else None
        if len(v):
            # bins over the range shown (data and Table 1's mean +- SD): a narrow population stays visible
            lo, hi = float(v.min()), float(v.max())
            if ref:
                lo, hi = min(lo, ref["mean"] - ref["sd"]), max(hi, ref["mean"] + ref["sd"])
            if hi <= lo:
                lo, hi = lo - 0.5 * (abs(lo) or 1.0), hi + 0.5 * (abs(hi) or 1.0)
            ax.hist(v, bins=np.linspace(lo, hi, min(30, max(6, int(round(2 * len(v) ** (1 / 3))))) + 1),
                    color=style.OURS, alpha=0.75, label="virtual fibres")
            ax.axvline(v.mean(), color=style.OURS, ls="--", lw=1.4, label="mean of the virtual fibres")
        else:
            ax.text(0.5, 0.5, "no values", ha="center", transform=ax.transAxes)
        if ref:
            ax.axvspan(ref["mean"] - ref["sd"], ref["mean"] + ref["sd"], color=style.REFERENCE_FILL, zorder=0,
                       label=f"Table 1 mean ± SD (n = {t1['samples_valid']})")
            ax.axvline(ref["mean"], color=style.PAPER, lw=1.4, label="Table 1 mean")
        ax.set_xlabel(style.label(key))
        ours = f"ours {style.number(v.mean())} ± {style.number(v.std(ddof=1) if len(v) > 1 else 0.0)}" if len(v) else ""
        paper = f"; paper {style.number(ref['mean'])} ± {style.number(ref['sd'])}" if ref else ""
        ax.set_title(ours + paper, fontsize=style.FONT_SIZE - 1)
    for ax in axes[len(keys):]:
        ax.set_visible(False)
    for ax in axes[::ncol]:
        ax.set_ylabel("fibres")
    ref_text = f" beside Table 1 of {style.PAPER_NAME}, {pop.reference} fibres" if t1 else ""
    fig.suptitle(f"{pop.scenario.name}: {pop.count} virtual fibres{ref_text} (panel titles: mean ± SD)")
    _legend_below(fig, list(axes), ncols=4)
    return fig


@_styled
def weibull_figure(pop):
    """Weibull plot of the maximum stresses: ln(-ln(1 - F)) against ln sigma (median ranks
    F = (i - 0.3)/(n + 0.4)), with the maximum-likelihood fit of ``pop.weibull``."""
    import numpy as np

    s = np.sort(np.array([r["max_stress_MPa"] for r in pop.results if r.get("max_stress_MPa") is not None], float))
    s = s[np.isfinite(s) & (s > 0)]
    n = len(s)
    fig = _new("single")
    ax = fig.subplots()
    if n:
        F = (np.arange(1, n + 1) - 0.3) / (n + 0.4)
        ax.plot(np.log(s), np.log(-np.log(1.0 - F)), "o", ms=3.5, color=style.OURS, zorder=3,
                label=f"virtual fibres (n = {n}), median ranks")
    w = pop.weibull or {}
    if w.get("modulus_m"):
        m, s0 = w["modulus_m"], w["scale_MPa"]
        lo, hi = (np.log(s.min()), np.log(s.max())) if n else (np.log(s0) - 1, np.log(s0) + 1)
        xs = np.linspace(lo - 0.1, hi + 0.1, 50)
        ci_m, ci_s = w.get("modulus_ci95"), w.get("scale_ci95_MPa")
        ax.plot(xs, m * (xs - np.log(s0)), "-", color=style.CHOSEN, lw=1.2,
                label=f"maximum-likelihood fit: m = {m:.3g}"
                      + (f" [{ci_m[0]:.3g}, {ci_m[1]:.3g}]" if ci_m else "")
                      + f", σ₀ = {s0:.4g} MPa" + (f" [{ci_s[0]:.4g}, {ci_s[1]:.4g}]" if ci_s else "")
                      + (" (95 % bootstrap)" if ci_m else ""))
    else:
        ax.text(0.5, 0.5, "too few fibres for a Weibull fit", ha="center", transform=ax.transAxes)
    ax.set_xlabel("ln(σ / 1 MPa), σ: maximum stress")
    ax.set_ylabel("ln(−ln(1 − F)), F: failure probability")
    top = ax.secondary_xaxis("top", functions=(np.exp, lambda v: np.log(np.clip(v, 1e-12, None))))
    top.set_xlabel(style.label("max_stress_MPa"))

    def to_f(y):
        return 100.0 * (1.0 - np.exp(-np.exp(np.clip(y, -50, 5))))

    def from_f(f):
        f = np.clip(from_display(np.asarray(f, float), "percent"), 1e-12, 1 - 1e-12)
        return np.log(-np.log(1.0 - f))

    right = ax.secondary_yaxis("right", functions=(to_f, from_f))
    right.set_ylabel("F [%]")
    right.set_yticks([1, 5, 20, 50, 90, 99])
    ax.set_title(f"{pop.scenario.name}: Weibull plot of the strengths")
    _legend_below(fig, ax, ncols=1)
    return fig


def typed_sample_curves(pop) -> list[tuple[Any, str | None]]:
    """The population's sample curves, each with its fibre's curve type.

    A sample curve is the curve of one of the fibres; it is paired with that fibre's result by
    the loaded area (load over stress), the maximum load and the number of steps. A curve
    that matches no result closely (within 2 %) gets type None.
    """
    import numpy as np

    keys = []
    for r in pop.results:
        f, s = r.get("max_force_N"), r.get("max_stress_MPa")
        keys.append((f / s if f and s else None, f, r.get("steps")))
    out = []
    for j, c in enumerate(pop.sample_curves):
        k = _newton_per_mpa(c)
        peak = float(np.nanmax(c.force_N)) if len(c.force_N) else None
        steps = int(c.step[-1]) if len(c.step) else None

        def distance(key):
            area, f, st = key
            if area is None or k is None or not peak or not f:
                return math.inf
            return abs(math.log(area / k)) + abs(math.log(peak / f)) + (abs(st - steps) / max(st, 1) if st and steps else 0)

        d = [distance(key) for key in keys]
        # the j-th sample curve is the j-th fibre's in a run that was not resumed: try it first
        best = j if j < len(d) and d[j] < 0.02 else (int(np.argmin(d)) if d else None)
        out.append((c, pop.results[best].get("curve_type") if best is not None and d[best] < 0.02 else None))
    return out


@_styled
def curve_types_figure(pop):
    """The paper's Figure 4 for the population: one panel per curve type (a) linear-brittle,
    (b) polynomial-brittle, (c) gradual, the sample curves of that type with their maxima
    marked, each type's share beside the paper's."""
    import numpy as np

    from .population import paper_curve_fractions

    typed = typed_sample_curves(pop)
    paper = paper_curve_fractions(pop) or {}
    n_total = len(pop.results)
    fig = _new("row3")
    axes = fig.subplots(1, 3, sharex=True, sharey=True)
    single = getattr(getattr(pop.scenario, "fibre", None), "strands", 1) == 1
    for ax, (kind, (letter, words)) in zip(axes, style.CURVE_TYPES.items()):
        curves = [c for c, t in typed if t == kind]
        for i, c in enumerate(curves):
            x, y = c.extension_mm, c.force_N
            if kind != "gradual" and len(y) and y[-1] > 0:  # stopped at the break: the load then drops to zero
                x, y = np.append(x, x[-1]), np.append(y, 0.0)
            ax.plot(x, y, lw=0.9, color=f"C{i % 10}", alpha=0.85)
            if len(c.force_N):
                i_max = int(np.nanargmax(c.force_N))
                ax.plot(c.extension_mm[i_max], c.force_N[i_max], "v", color="k", ms=5, zorder=4,
                        label="maximum of each curve (▼)" if i == 0 else None)
        share = pop.curve_fractions.get(kind)
        count = sum(1 for r in pop.results if r.get("curve_type") == kind)
        ax.set_title(f"({letter}) {words}\n{kind}: {count} of {n_total} fibres"
                     + (f" ({share:.0%})" if share is not None else ""), fontsize=style.FONT_SIZE)
        if not curves:
            ax.text(0.5, 0.5, "no sample curve of this type" + ("\n(a single strand fails at its first break)"
                                                                  if kind == "gradual" and single else ""),
                    ha="center", va="center", transform=ax.transAxes, fontsize=7, color="0.4")
        ax.set_xlabel(style.label("extension_mm"))
    axes[0].set_ylabel(style.label("force_N"))
    for ax in axes:
        ax.set_ylim(bottom=0)
    unmatched = sum(1 for _, t in typed if t is None)
    title = f"{pop.scenario.name}: curve types (the paper's Figure 4), {len(typed) - unmatched} sample curves"
    if unmatched:
        title += f" ({unmatched} of unknown type left out)"
    if paper:
        title += f"\n{style.PAPER_NAME}, {pop.reference} fibres: " + ", ".join(f"{k} {v:.0%}" for k, v in paper.items())
    fig.suptitle(title)
    _legend_below(fig, list(axes), ncols=1)
    return fig


# ------------------------------------------------------------------ fibre measure
@_styled
def measured_curves_figure(m):
    """Measured load-extension curves, one colour per group, maxima marked, each group's mean +- SD
    of elongation and maximum load as a cross."""
    import numpy as np

    groups = {r.id: r.group for r in m.samples}
    fig = _new("tall")
    ax = fig.subplots()
    colours: dict[str, str] = {}
    for sid, c in m.curves.items():
        g = groups.get(sid, "?")
        first = g not in colours
        colour = colours.setdefault(g, f"C{len(colours)}")
        x, y = display(c.extension_m, "length"), c.load_N
        ax.plot(x, y, lw=0.8, color=colour, alpha=0.8, label=f"{g}: curves" if first else None)
        if len(y):
            i = int(np.nanargmax(y))
            ax.plot(x[i], y[i], "v", color=colour, mec="k", mew=0.5, ms=5, zorder=4)
    for g, colour in colours.items():
        props = m.groups.get(g, {})
        e, f = props.get("elongation_mm", {}), props.get("max_load_N", {})
        if e.get("mean") is not None and f.get("mean") is not None:
            ax.errorbar([e["mean"]], [f["mean"]], xerr=[e.get("sd") or 0.0], yerr=[f.get("sd") or 0.0], fmt="s",
                        color="k", mfc=colour, capsize=3, lw=0.9, zorder=5,
                        label=f"{g}: mean ± SD of elongation and maximum load (n = {f.get('n')})")
    ax.set_xlabel(style.label("extension_mm"))
    ax.set_ylabel(style.label("force_N"))
    ax.set_ylim(bottom=0)
    ax.set_xlim(left=0)
    ax.set_title(f"measured load-extension curves ({len(m.curves)}), maxima marked (▼)")
    _legend_below(fig, ax, ncols=1)
    return fig

