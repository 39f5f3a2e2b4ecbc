"""Rich presentation only: one console, tables, a progress display, and what each command shows of
the outcome the library returns."""
from __future__ import annotations

import sys
import time
from contextlib import contextmanager

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from taichi_fibre import style

# No emoji codes: text is printed as it is (a ':smile:' in a description or a path stays those
# characters, and the YAML 'fibre show' prints still parses as printed); it also saves loading
# rich's table of emoji names in every command.
console = Console(emoji=False)
err_console = Console(stderr=True, emoji=False)


def fmt(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def result_table(result) -> Table:
    from taichi_fibre import kinds

    r = result
    t = Table(title=f"{r.name}: virtual {kinds.get(r.kind).title}", show_header=True, header_style="bold")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    rows = [
        ("balls n", r.n_balls),
        ("fibre length [mm]", r.length_mm),
        ("gauge length (n-1)D [mm]", r.gauge_length_mm),
        ("diameter [mm]", r.diameter_mm),
    ]
    rows += kinds.get(r.kind).result_rows(r)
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


def plan_table(p, title: str) -> Table:
    """The quantities ``fibre show`` derives from a scenario: the plan, with the rows its kind adds."""
    from taichi_fibre import kinds
    from taichi_fibre.units import display

    rows = [
        ("balls (all strands and fibres; n = floor(l/D) + 1 per straight strand)", p.n_balls),
        ("gauge length (n-1)D [mm]", display(p.gauge_length_m, "length")),
        ("ball mass [kg]", p.ball_mass_kg),
        ("bond kn_bar [Pa/m]", p.bond_kn_bar_Pa_per_m),
        ("bond ks_bar [Pa/m]", p.bond_ks_bar_Pa_per_m),
        ("bond axial stiffness kn_bar A [N/m]", p.bond_axial_stiffness_N_per_m),
    ]
    if p.ball_diameter_min_m is not None:  # a diameter profile: its balls and bonds differ (loading.Plan)
        rows = [
            ("balls (touching, along the diameter profile)", p.n_balls),
            ("gauge length, first to last centre [mm]", display(p.gauge_length_m, "length")),
            ("nominal diameter of the stress and modulus [mm]", display(p.diameter_m, "length")),
            ("ball diameters, thinnest to thickest [mm]",
             f"{display(p.ball_diameter_min_m, 'length'):.4g} to {display(p.ball_diameter_max_m, 'length'):.4g}"),
            ("ball mass, lightest to heaviest [kg]", f"{p.ball_mass_kg:.5g} to {p.ball_mass_max_kg:.5g}"),
            ("softest bond's kn_bar [Pa/m]", p.bond_kn_bar_Pa_per_m),
            ("softest bond's ks_bar [Pa/m]", p.bond_ks_bar_Pa_per_m),
            ("bond axial stiffness kn_bar A, softest to stiffest [N/m]",
             f"{p.bond_axial_stiffness_N_per_m:.5g} to {p.bond_axial_stiffness_max_N_per_m:.5g}"),
            ("the strand's bonds in series 1/Σ(1/kn_bar A) [N/m]", p.chain_axial_stiffness_N_per_m),
        ]
    rows += [
        ("critical time step [s]", p.critical_timestep_s),
        ("critical time step counts", p.critical_timestep_from),
        ("time step used [s]", p.timestep_s),
        ("slowest transit time (quasi-static clock) [s]", p.wave_transit_time_s),
        *kinds.get(p.kind).plan_rows(p),
        ("expected steps", p.expected_steps), ("record every [steps]", p.record_every),
        ("work: balls x expected steps", p.ball_steps),
        ("estimated wall time, one thread [s]", p.estimated_wall_time_s),
    ]
    if p.derived_from_section:
        rows.append(("time step derived from", "a short section of the fibre (not laid out)"))
    return key_value_table(title, rows)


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
    """Fibre-steps per second, short: ``812 steps/s``, ``12.3k steps/s``, ``4.56M steps/s`` (at most
    ``999G``: a first update right after the start would otherwise divide by almost nothing)."""
    for prefix, size in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if steps_per_s >= size:
            return f"{min(steps_per_s / size, 999):.3g}{prefix} steps/s"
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


def step_columns(width: int, label: str, steps: int) -> list:
    """The columns of a single test's bar over its ``steps`` expected steps: the label, the bar, the steps
    done of those its plan expects, the grip's extension and force now, the elapsed and the remaining time."""
    from rich.progress import BarColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    from rich.table import Column

    count = 2 * len(f"{10 * steps:,}") + len("/ steps")  # room for a run ten times longer than expected
    fixed = count + len("0.1234 mm, 12.34 N") + 2 * len("0:00:00") + 5
    room = max(width - 1 - fixed - 8, 4)
    text = label if len(label) <= room else label[:room - 1] + "…"
    bar = max(1, min(40, width - 1 - fixed - len(text)))
    return [TextColumn(escape(text), table_column=Column(no_wrap=True)), BarColumn(bar_width=bar),
            TextColumn("{task.completed:,}/{task.total:,} steps", table_column=Column(no_wrap=True)),
            TextColumn("{task.fields[now]}", table_column=Column(no_wrap=True)),
            TimeElapsedColumn(table_column=Column(no_wrap=True)), TimeRemainingColumn(table_column=Column(no_wrap=True))]


@contextmanager
def progress(enabled: bool, total: int | None, label: str, console: Console | None = None, steps: int | None = None):
    """A rich progress display over fibres done, fibre-steps per second and time left; a no-op when
    not on a terminal. ``total`` None: an open count (calibrations, whose rounds are not known).
    Counts add up over the successive batches of one command. ``steps``: one test's expected steps
    (its plan's), shown as a bar over its steps with its extension and force (``step_columns``).
    ``console``: err_console."""
    console = console or err_console
    if not enabled or not (console.is_terminal if console is not err_console else sys.stderr.isatty()):
        yield None
        return
    from rich.progress import Progress

    if steps is not None:
        with Progress(*step_columns(console.width, label, int(steps)), console=console, transient=True) as bar:
            task = bar.add_task(label, total=max(int(steps), 1), now="")

            def update_steps(batch):
                done, now = int(batch.steps.max()), batch.reading(0)
                bar.update(task, completed=done, total=max(int(steps), done),
                           now=f"{now.extension_m * 1e3:.4g} mm, {now.force_N:.4g} N")

            yield update_steps
        return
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


def display(enabled: bool):
    """The progress display the library's commands take: ``display(total, label, steps=None)`` (see
    ``progress``)."""
    return lambda total, label, steps=None: progress(enabled, total, label, steps=steps)


def note(message: str) -> None:
    """What a command found in its results folder (a lock taken over, staging removed)."""
    err_console.print(f"note: {escape(message)}", highlight=False, soft_wrap=True)


def try_again(why: str) -> None:
    """A refused answer at a prompt; it is asked again."""
    err_console.print(f"[bold red]error:[/] {escape(why)}; try again", highlight=False, soft_wrap=True)


def emit_json(doc) -> None:
    """Only JSON on stdout (--json)."""
    from taichi_fibre.results import to_json

    sys.stdout.write(to_json(doc))


def wrote(folder, what: str) -> None:
    console.print(escape(f"wrote {folder}/{what}"), highlight=False)


def run(outcome) -> None:
    """``fibre run``: the result and the files written."""
    console.print(result_table(outcome.result))
    from taichi_fibre.commands import run_named

    wrote(outcome.folder, f" ({', '.join(run_named(outcome.files))})")


def shown(path: str, si_value) -> tuple[float, str]:
    """A scenario parameter's value in its display unit and that unit (``sweep.display``; imported by the
    commands that show parameters, which have imported the studies already)."""
    from taichi_fibre.sweep import display

    return display(path, si_value)


def parameter_name(path: str) -> str:
    """A scenario parameter as the tables name it, in the display unit of ``units``: 'bond.modulus [MPa]'."""
    unit = shown(path, 0.0)[1]
    return f"{path} [{unit}]" if unit else path


def parameter_value(path: str, si_value) -> str:
    """A parameter's value with its display unit: '1.02e+04 MPa'."""
    value, unit = shown(path, si_value)
    return f"{value:.6g} {unit}".rstrip()


def key_name(key: str) -> str:
    """A result key as the tables name it (``style``'s display name and unit): 'maximum load [N]'."""
    return style.label(key)


def calibration(outcome) -> None:
    """``fibre calibrate``: every candidate, the best highlighted."""
    cal, name = outcome.result, outcome.scenario.name
    p = cal.parameters
    rows = [[*(shown(k, r.values[k])[0] for k in p), cal.measured_elongation_m * 1e3, r.simulated_elongation_m * 1e3,
             r.simulated_max_stress_Pa * 1e-6, r.relative_error_percent] for r in cal.rows]
    cols = [*map(parameter_name, p), "measured elongation [mm]", "simulated elongation [mm]", "maximum stress [MPa]",
            "relative error [%]"]
    title = f"{name}: {cal.mode} calibration of {', '.join(p)}"
    if cal.mode == "solve":
        title += f" ({len(cal.rounds)} rounds, {len(cal.rows)} runs)"
    console.print(rows_table(title, cols, rows, highlight=cal.rows.index(cal.best)))
    values = ", ".join(f"{k} = {parameter_value(k, v)}" for k, v in cal.calibrated.items())
    console.print(f"calibrated: {values}; relative error {cal.best.relative_error_percent:.3g} %", highlight=False)
    wrote(outcome.folder, " (calibration.json, calibration.csv, calibration.png)")


def population_fit(outcome) -> None:
    """``fibre calibrate --population``: each fitted statistic beside its target."""
    from taichi_fibre.population import FIT_STATS

    fit = outcome.result
    met = fit.targets_met
    rows = [[key_name(k), q, fit.targets[k][q], fit.simulated[k][q], fit.errors_percent[k][q],
             "yes" if met[k][q] else "no"] for k in FIT_STATS for q in ("mean", "sd")]
    rows += [[f"curve type {t}", "fraction", f, fit.curve_simulated[t], f"{fit.curve_errors_points[t]:+.3g} points",
              "yes" if met["curve_types"][t] else "no"] for t, f in fit.curve_targets.items()]
    console.print(rows_table(f"{outcome.scenario.name}: population fit ({fit.evaluations} populations of {fit.count})",
                             ["statistic", "", "target", "simulated", "error [%]", "met"], rows))
    if fit.bundles:
        b = fit.bundles
        console.print(f"bundles of {b['strands']} strands: {b['gradual_share_of_bundles']:.0%} of {b['sample']} fail "
                      f"gradually; bundle fraction {b['bundle_fraction']:.3g}", highlight=False)
    console.print("calibrated: " + ", ".join(f"{k} = {parameter_value(k, v)}" for k, v in fit.parameters.items()),
                  highlight=False)
    wrote(outcome.folder, "calibration.json")


def sweep(outcome) -> None:
    """``fibre sweep``: the points and, when one number varies, the least-squares lines."""
    sw = outcome.result
    cols = [parameter_name(p) for p in sw.paths] + [key_name(o) for o in sw.outputs]
    rows = [[shown(p, pt.params[p])[0] if p in pt.params else pt.scenario for p in sw.paths]
            + [r.as_dict()[o] for o in sw.outputs] for pt, r in zip(sw.points, sw.results)]
    console.print(rows_table(f"{outcome.scenario.name}: {len(rows)} points", cols, rows))
    if sw.fits:
        fit_rows = [[key_name(name), f.slope, f.intercept, f.r2] for name, f in sw.fits.items()]
        console.print(rows_table(f"least-squares lines against {parameter_name(sw.paths[0])}",
                                 ["output", "slope", "intercept", "R²"], fit_rows))
    wrote(outcome.folder, " (sweep.csv, sweep.json, plots)")


def population(outcome) -> None:
    """``fibre population``: the statistics, beside Table 1 and the paper's curve types when it has them."""
    pop, doc = outcome.result, outcome.doc
    rows = [[key_name(k), v["mean"], v["sd"], v["p5"], v["p50"], v["p95"]] for k, v in pop.stats.items()]
    console.print(rows_table(f"{outcome.scenario.name}: {pop.count} virtual fibres (seed {pop.seed})",
                             ["property", "mean", "SD", "p5", "p50", "p95"], rows))
    if doc["table1"]:
        console.print(rows_table(f"beside Table 1 of the paper ({pop.reference})",
                                 ["property", "ours mean", "ours SD", "paper mean", "paper SD"],
                                 [[key_name(r["property"]), r["ours_mean"], r["ours_sd"], r["paper_mean"], r["paper_sd"]]
                                  for r in doc["table1"]]))
    frac = [[t, f"{v:.0%}"] for t, v in pop.curve_fractions.items()]
    paper = doc["paper_curve_types"]
    title = "curve types" + (f" (paper: {', '.join(f'{k} {v:.0%}' for k, v in paper.items())})" if paper else "")
    console.print(rows_table(title, ["type", "fraction"], frac))
    w = pop.weibull
    if w:
        console.print(f"Weibull fit of the strengths: m = {w['modulus_m']:.3g} "
                      f"[{w['modulus_ci95'][0]:.3g}, {w['modulus_ci95'][1]:.3g}], scale = {w['scale_MPa']:.4g} MPa "
                      f"[{w['scale_ci95_MPa'][0]:.4g}, {w['scale_ci95_MPa'][1]:.4g}] (95 % bootstrap)", highlight=False)
    wrote(outcome.folder, f" (population.csv, population.json, histograms, weibull and curves figures) "
                          f"in {pop.wall_time_s:.1f} s")


def reproduction(outcome) -> None:
    """``fibre reproduce``: the paper's values, ours and the difference, and the checks."""
    rep = outcome.result
    for t in rep.tables:
        cols = [*t.columns, "paper", "ours", "difference"]
        console.print(rows_table(t.title, [key_name(c) for c in cols], [[row.get(c) for c in cols] for row in t.rows]))
        for n in t.notes:
            console.print(escape(f"  {n}"), style="dim", highlight=False)
    checks = [[k, "pass" if v else "FAIL"] for k, v in rep.checks.items()]
    console.print(rows_table("checks", ["check", "result"], checks))
    wrote(outcome.folder, "report.md")


def measurement(outcome, as_json: bool) -> None:
    """``fibre measure``: its notes, then the JSON or Table 1, the t-tests, the curve types and what was not
    measured."""
    m = outcome.result
    for w in m.warnings:
        err_console.print(f"[yellow]note:[/] {escape(w)}", highlight=False, soft_wrap=True)
    if as_json:
        emit_json(outcome.doc)
        return
    cols = ["group", "property", "mean", "SD", "n"]
    rows = [[g, key_name(p), v["mean"], v["sd"], v["n"]] for g, props in m.groups.items() for p, v in props.items()]
    console.print(rows_table("measured properties (Table 1)", cols, rows))
    if m.ttests:
        trows = [[key_name(p), t["t"], t["p"], "yes" if t["significant"] else "no"] for p, t in m.ttests.items()]
        g = next(iter(m.ttests.values()))["groups"]
        console.print(rows_table(f"Student's t-test, {g[0]} vs {g[1]} (p = 0.05)",
                                 ["property", "t", "p", "significant"], trows))
    types = [[g, *(f"{v:.0%}" for v in t.values())] for g, t in m.curve_types.items()]
    console.print(rows_table("curve types", ["group", "linear-brittle", "polynomial-brittle", "gradual"], types))
    for e in m.errors:
        err_console.print(f"[yellow]not measured:[/] {escape(e)}", highlight=False, soft_wrap=True)
    wrote(outcome.folder, " (samples.csv, summary.json, summary.csv, curves.png)")
