"""Rich presentation only: one console, tables, a progress helper."""
from __future__ import annotations

import sys
import time
from contextlib import contextmanager

from rich.console import Console
from rich.markup import escape
from rich.table import Table

console = Console()
err_console = Console(stderr=True)


def fmt(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def result_table(result) -> Table:
    r = result
    t = Table(title=f"{r.name}: virtual {r.kind} test", show_header=True, header_style="bold")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    rows = [
        ("balls n", r.n_balls),
        ("fibre length [mm]", r.length_mm),
        ("gauge length (n-1)D [mm]", r.gauge_length_mm),
        ("diameter [mm]", r.diameter_mm),
    ]
    if r.kind == "tensile":
        rows += [
            ("maximum force [N]", r.max_force_N),
            ("maximum stress [MPa]", r.max_stress_MPa),
            ("elongation at maximum force [mm]", r.elongation_mm),
            ("closed form (n-1)D σc/Ē [mm]", r.extra.get("theory_elongation_mm")),
            ("extension at break [mm]", r.extension_at_break_mm),
            ("strain (on fibre length) [%]", r.strain_percent),
            ("work of rupture [mJ]", r.work_of_rupture_mJ),
            ("initial modulus [GPa]", r.modulus_GPa),
            ("initial modulus [cN/tex]", r.modulus_cN_per_tex),
            ("failed bond (0 = at the fixed end)", r.failed_bond),
            ("failure mode", r.failure_mode),
            ("quasi-static imbalance |F_pull-F_fixed|/F", r.quasi_static_imbalance),
            ("speed-up of the pull", r.speedup),
        ]
    elif r.kind == "cantilever":
        rows += [("tip deflection [mm]", r.extra["tip_deflection_mm"]),
                 ("beam theory (bending + shear) [mm]", r.extra["theory_tip_deflection_mm"])]
    else:
        rows += [("twist [rad]", r.extra["twist_rad"]), ("theory T l/(G J) [rad]", r.extra["theory_twist_rad"])]
    rows += [
        ("status", r.status),
        ("steps", r.steps),
        ("time step [s]", r.timestep_s),
        ("simulated time [s]", r.simulated_time_s),
        ("wall time [s]", r.wall_time_s),
    ]
    for name, value in rows:
        t.add_row(escape(name), fmt(value, 5))
    return t


def key_value_table(title: str, rows: list[tuple[str, object]]) -> Table:
    t = Table(title=title, show_header=True, header_style="bold")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    for k, v in rows:
        t.add_row(escape(k), fmt(v, 5))
    return t


def rows_table(title: str, columns: list[str], rows: list[list], highlight: int | None = None) -> Table:
    t = Table(title=title, show_header=True, header_style="bold")
    for c in columns:
        t.add_column(escape(c), justify="right")
    for i, row in enumerate(rows):
        t.add_row(*[escape(fmt(v)) for v in row], style="bold green" if i == highlight else None)
    return t


def rate_text(steps_per_s: float) -> str:
    """Fibre-steps per second, short: ``812 steps/s``, ``12.3k steps/s``, ``4.56M steps/s``
    (at most 999 of the largest prefix: the first update may come a few microseconds in)."""
    for prefix, size in (("T", 1e12), ("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if steps_per_s >= size:
            return f"{min(steps_per_s / size, 999.0):.3g}{prefix} steps/s"
    return f"{steps_per_s:.0f} steps/s"


def progress_columns(width: int, label: str, total: int | None) -> list:
    """The progress display's columns for a line of ``width`` characters.

    The elapsed and remaining times always fit (they are what one waits for):
    the bar takes what is left up to 40 characters, the label is shortened
    with an ellipsis, and on a narrow terminal the rate is left out first.
    """
    from rich.progress import BarColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    from rich.table import Column

    count = len(f"{total}/{total} fibres" if total is not None else "999999 fibres")
    rate, times, bar_min, label_min = len("99.9M steps/s"), 2 * len("0:00:00"), 8, 12
    line = width - 1  # a character spare: writing the terminal's last column may wrap the line
    fixed = count + times + 4  # the count and the times, and a space between each two of the 5 columns
    show_rate = line - fixed - rate - 1 - bar_min >= label_min  # the rate goes first on a narrow terminal
    if show_rate:
        fixed += rate + 1
    room = max(line - fixed - bar_min, 4)
    text = label if len(label) <= room else label[:room - 1] + "…"
    bar = max(1, min(40, line - fixed - len(text)))
    fmt = "{task.completed}/{task.total} fibres" if total is not None else "{task.completed} fibres"
    cols = [TextColumn(escape(text), table_column=Column(no_wrap=True)), BarColumn(bar_width=bar),
            TextColumn(fmt, table_column=Column(no_wrap=True))]
    if show_rate:
        cols.append(TextColumn("{task.fields[rate]}", table_column=Column(no_wrap=True)))
    cols += [TimeElapsedColumn(table_column=Column(no_wrap=True)), TimeRemainingColumn(table_column=Column(no_wrap=True))]
    return cols


@contextmanager
def progress(enabled: bool, total: int | None, label: str, console: Console | None = None):
    """A rich progress display over fibres done, fibre-steps per second and time left; a no-op when
    not on a terminal. ``total`` None: an open count (calibrations, whose rounds are not known).
    Counts add up over the successive batches of one command. ``console``: err_console."""
    console = console or err_console
    if not enabled or not (console.is_terminal if console is not err_console else sys.stderr.isatty()):
        yield None
        return
    from rich.progress import Progress

    with Progress(*progress_columns(console.width, label, total), console=console, transient=True) as bar:
        task = bar.add_task(label, total=total, rate="")
        start = time.perf_counter()
        seen = {"batch": None, "offset": 0, "done": 0, "steps": 0, "steps_offset": 0}

        def update(batch):
            if batch is not seen["batch"]:  # a new batch: keep what the previous ones finished
                seen["offset"] += seen["done"]
                seen["steps_offset"] += seen["steps"]
                seen["batch"] = batch
            seen["done"] = int((~batch.running).sum())
            seen["steps"] = int(batch.steps.sum())
            rate = (seen["steps_offset"] + seen["steps"]) / max(time.perf_counter() - start, 1e-9)
            bar.update(task, completed=seen["offset"] + seen["done"], rate=rate_text(rate))

        yield update
