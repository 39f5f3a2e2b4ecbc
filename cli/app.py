"""``fibre``: virtual tensile tests of natural fibres (Typer front end).

Each command parses options, calls one taichi_fibre function and renders
the answer; nothing here computes physics.

No ``from __future__ import annotations`` here: Typer reads every command's
parameters when it builds the command line, and string annotations would be
compiled and evaluated again in each process (about 10 ms of ``fibre show``).
"""
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from taichi_fibre.limits import MAX_COUNT, MAX_SEED, MAX_STEPS

from . import render

app = typer.Typer(add_completion=True, no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode="rich",
                  context_settings={"help_option_names": ["-h", "--help"], "show_default": True},
                  help="Virtual tensile tests of natural fibres with the discrete element method.")

ScenarioArg = Annotated[Path, typer.Argument(help="scenario YAML file", show_default=False)]
SetOpt = Annotated[Optional[list[str]], typer.Option("--set", help="override a value: PATH=VALUE, e.g. bond.modulus='1.05e10 Pa'; repeatable", show_default="none")]
OutOpt = Annotated[Optional[Path], typer.Option("--out", help="results folder", show_default="results/<name>/")]
JsonOpt = Annotated[bool, typer.Option("--json", help="print only JSON on stdout")]
ForceOpt = Annotated[bool, typer.Option("--force", help="replace the results an earlier fibre command wrote in --out (only the files its manifest lists)")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="no progress display")]
ArchOpt = Annotated[str, typer.Option("--arch", help="Taichi backend: cpu, cuda, vulkan, metal, gpu")]
ThreadsOpt = Annotated[Optional[int], typer.Option("--threads", min=1, max=1024, help="CPU threads", show_default="all cores")]
SchedulerOpt = Annotated[Optional[str], typer.Option("--scheduler", help="Dask scheduler address (tcp://HOST:PORT): run the batches on its workers", show_default="in this process")]
ResumeOpt = Annotated[bool, typer.Option("--resume", help="complete an interrupted run in --out, keeping its finished points")]


def _version(value: bool) -> None:
    """``fibre --version``: the package version, and the git commit of a checkout."""
    if not value:
        return
    from taichi_fibre import __version__
    from taichi_fibre.output import git_revision

    git = git_revision()
    commit = f" (git {git['commit'][:12]}{', modified' if git.get('dirty') else ''})" if git else ""
    typer.echo(f"fibre (taichi-fibre) {__version__}{commit}")
    raise typer.Exit(0)


@app.callback()
def _options(
    plot_format: Annotated[str, typer.Option("--plot-format", help="figures as png, svg or pdf")] = "png",
    version: Annotated[Optional[bool], typer.Option("--version", "-V", is_eager=True, callback=_version,
                                                    help="print the version and exit")] = None,
):
    """Virtual tensile tests of natural fibres with the discrete element method."""
    if plot_format not in ("png", "svg", "pdf"):
        _fail(f"--plot-format: choose png, svg or pdf, not {plot_format!r}", 2)
    if plot_format != "png" or "taichi_fibre.plots" in sys.modules:  # png: plots' own default, once imported
        from taichi_fibre import plots

        plots.FORMAT = plot_format


def _fail(message: str, code: int) -> None:
    render.err_console.print(f"[bold red]error:[/] {render.escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def guarded(fn):
    """Turn library errors into one line and an exit code; no traceback."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from taichi_fibre import signals

        signals.reset()
        from taichi_fibre.errors import DivergedError, FibreError, Interrupted

        out_of_memory = False
        try:
            return fn(*args, **kwargs)
        except MemoryError:  # said below, once its frames (what filled the memory) are let go
            out_of_memory = True
        except FibreError as exc:
            _fail(str(exc), exc.exit_code)
        except RuntimeError as exc:  # a BackendError? (imported here: it loads the engine's runtime module)
            from taichi_fibre.errors import BackendError

            if not isinstance(exc, BackendError):
                raise
            # names the option at fault, e.g. "--arch: ..."
            _fail(f"{exc.option}: {exc}" if getattr(exc, "option", None) else str(exc), 2)
        except DivergedError as exc:
            _fail(str(exc), 3)
        except (KeyboardInterrupt, Interrupted) as exc:
            from taichi_fibre import signals

            message = str(exc) if isinstance(exc, Interrupted) and str(exc) != "interrupted" else \
                "interrupted; nothing new was written"
            _fail(message, signals.exit_code())
        if out_of_memory:
            _fail("out of memory: the request is too large for this machine (fewer fibres, balls or points)", 2)

    return wrapper


def _show(outcome, as_json: bool, shown) -> None:
    """The outcome as JSON (--json), else as ``shown`` renders it; then what went wrong with it (a test
    that did not finish) ends the command."""
    if as_json:
        render.emit_json(outcome.doc)
    else:
        shown(outcome)
    _finish(outcome)


def _finish(outcome) -> None:
    if outcome.problem is not None:
        raise outcome.problem


MaxTimeOpt = Annotated[str, typer.Option("--max-time", help="refuse a run estimated to take longer, e.g. '2 h'")]
ForceSpeedupOpt = Annotated[bool, typer.Option("--force-speedup", help="run an explicit solver.speedup that leaves fewer than solver.min_steps steps")]


@app.command()
@guarded
def run(
    scenario: ScenarioArg,
    set_: SetOpt = None,
    out: OutOpt = None,
    as_json: JsonOpt = False,
    force: ForceOpt = False,
    resume: Annotated[bool, typer.Option("--resume", help="continue from the checkpoint in --out (see --checkpoint-every)")] = False,
    checkpoint_every: Annotated[Optional[int], typer.Option("--checkpoint-every", min=1, max=MAX_STEPS, help="save the whole state every N steps into OUT/checkpoint.npz", show_default="no checkpoint")] = None,
    max_time: MaxTimeOpt = "24 h",
    force_speedup: ForceSpeedupOpt = False,
    check_convergence: Annotated[bool, typer.Option("--check-convergence", help="run the same test at half the speed-up in the same batch and report convergence_percent; exit 4 when above 1 %")] = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="write curve.png")] = True,
    vtk: Annotated[bool, typer.Option("--vtk", help="write balls and bonds as ParaView .pvd time series into OUT/vtk/")] = False,
    vtk_every: Annotated[Optional[int], typer.Option("--vtk-every", min=1, max=MAX_STEPS, help="steps between VTK snapshots", show_default="about 40 snapshots")] = None,
    dump: Annotated[bool, typer.Option("--dump", help="write the balls as a LAMMPS text dump OUT/dump.lammpstrj (OVITO; SI units)")] = False,
    dump_every: Annotated[Optional[int], typer.Option("--dump-every", min=1, max=MAX_STEPS, help="steps between dump frames", show_default="about 40 frames, or --vtk-every")] = None,
    measured: Annotated[Optional[Path], typer.Option("--measured", help="a sample table of 'fibre measure': overlay its curves on curve.png", show_default="none")] = None,
    group: Annotated[Optional[str], typer.Option("--group", help="with --measured: only this group's curves", show_default="every group")] = None,
):
    """Run one virtual test and write result.json, curve.csv, curve.png, scenario.resolved.yaml."""
    from taichi_fibre import commands

    outcome = commands.run(scenario, overrides=set_ or [], out=out or True, vtk=vtk, vtk_every=vtk_every, dump=dump,
                           dump_every=dump_every, measured=measured, group=group, checkpoint_every=checkpoint_every,
                           resume=resume, force=force, plot=plot, force_speedup=force_speedup, max_time=max_time,
                           arch=arch, threads=threads, display=render.display(not (quiet or as_json)),
                           notify=render.note, check_convergence=check_convergence)
    _show(outcome, as_json, render.run)


@app.command()
@guarded
def show(scenario: ScenarioArg, set_: SetOpt = None, as_json: JsonOpt = False):
    """Print the resolved scenario and the quantities derived from it (no run)."""
    import yaml

    from taichi_fibre import commands

    shown = commands.show(scenario, overrides=set_ or [])
    if as_json:
        render.emit_json(shown.doc)
        return _finish(shown)
    # the YAML exactly as dumped, never wrapped at the terminal's width: it parses as it is printed
    render.console.print(yaml.safe_dump(shown.doc["scenario"], sort_keys=False, width=float("inf")), markup=False,
                         highlight=False, soft_wrap=True)
    render.console.print(render.plan_table(shown.result, f"{shown.scenario.name}: derived quantities"))
    _finish(shown)  # says, as 'fibre run' would, when the test cannot finish


@app.command()
@guarded
def calibrate(
    scenario: ScenarioArg,
    parameter: Annotated[Optional[str], typer.Option("--parameter", help="dotted path to calibrate", show_default="the scenario's calibrate.parameter, else bond.modulus")] = None,
    grid: Annotated[Optional[str], typer.Option("--grid", help="comma-separated candidates: grid mode, e.g. 9.0e9,9.5e9,1.02e10", show_default="the scenario's calibrate.grid, else solve mode")] = None,
    solve: Annotated[bool, typer.Option("--solve", help="solve mode even if the scenario lists a grid")] = False,
    measured_stress: Annotated[Optional[str], typer.Option("--measured-stress", help="measured maximum stress, e.g. '358 MPa'", show_default="the scenario's calibrate.measured")] = None,
    measured_elongation: Annotated[Optional[str], typer.Option("--measured-elongation", help="measured elongation, e.g. '0.88 mm'", show_default="the scenario's calibrate.measured")] = None,
    tolerance: Annotated[Optional[float], typer.Option("--tolerance", help="solve mode: relative error to reach [%]", show_default="the scenario's, else 0.1")] = None,
    two_targets: Annotated[bool, typer.Option("--two-targets", help="bond.modulus and bond.tensile_strength from stress and elongation, with breakage")] = False,
    measured_file: Annotated[Optional[Path], typer.Option("--measured", help="summary.json of 'fibre measure': take the targets from it", show_default="none")] = None,
    group: Annotated[Optional[str], typer.Option("--group", help="the group of --measured to calibrate against", show_default="none")] = None,
    population: Annotated[bool, typer.Option("--population", help="fit a population's Weibull strengths, bond modulus (and bundle fraction) to Table 1, the diameter SD held")] = False,
    count: Annotated[int, typer.Option("--count", min=10, max=MAX_COUNT, help="--population: fibres per evaluation")] = 150,
    max_evaluations: Annotated[int, typer.Option("--max-evaluations", min=5, max=MAX_COUNT, help="--population: populations to try")] = 150,
    reference: Annotated[Optional[str], typer.Option("--reference", help="--population: Table 1 column, unretted or retted", show_default="from the scenario's name")] = None,
    scheduler: SchedulerOpt = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    as_json: JsonOpt = False,
    force: ForceOpt = False,
    resume: ResumeOpt = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
):
    """Calibrate a parameter so the simulated elongation matches the measured one (paper Eq. 4)."""
    from taichi_fibre import commands

    grid_values = [v.strip() for v in grid.split(",") if v.strip()] if grid is not None else None
    outcome = commands.calibrate(scenario, overrides=set_ or [], parameter=parameter, grid=grid_values, solve=solve,
                                 measured_stress=measured_stress, measured_elongation=measured_elongation,
                                 tolerance=tolerance, two_targets=two_targets, measured=measured_file, group=group,
                                 population=population, count=count, max_evaluations=max_evaluations,
                                 reference=reference, scheduler=scheduler, out=out or True, force=force,
                                 resume=resume, arch=arch, threads=threads,
                                 display=render.display(not (quiet or as_json)), notify=render.note)
    _show(outcome, as_json, render.population_fit if population else render.calibration)


@app.command()
@guarded
def sweep(
    scenario: ScenarioArg,
    vary: Annotated[Optional[list[str]], typer.Option("--vary", help="PATH=V1,V2,... e.g. fibre.length=20mm,25mm,30mm; repeatable", show_default="the scenario's sweep block")] = None,
    zip_: Annotated[bool, typer.Option("--zip", help="pair the --vary lists instead of their cartesian product")] = False,
    outputs: Annotated[Optional[str], typer.Option("--outputs", help="comma-separated result keys to tabulate and fit", show_default="the sweep block's, else elongation_mm,strain_percent,max_force_N,max_stress_MPa,work_of_rupture_mJ")] = None,
    scheduler: SchedulerOpt = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    as_json: JsonOpt = False,
    force: ForceOpt = False,
    resume: ResumeOpt = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
    max_time: MaxTimeOpt = "24 h",
):
    """Run a parameter sweep as one batch; fit a line when one number varies."""
    from taichi_fibre import commands

    outcome = commands.sweep(scenario, overrides=set_ or [], vary=vary, zip_=zip_,
                             outputs=[o.strip() for o in outputs.split(",")] if outputs else None,
                             scheduler=scheduler, out=out or True, force=force, resume=resume, max_time=max_time,
                             arch=arch, threads=threads, display=render.display(not (quiet or as_json)),
                             notify=render.note)
    _show(outcome, as_json, render.sweep)


@app.command()
@guarded
def reproduce(
    out: Annotated[Path, typer.Option("--out", help="report folder")] = Path("results/reproduce"),
    as_json: JsonOpt = False,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
):
    """Reproduce the paper's Table 3 and Figure 8 in one batch; paper, ours and difference side by side."""
    from taichi_fibre import commands

    outcome = commands.reproduce(out=out, force=force, arch=arch, threads=threads,
                                 display=render.display(not (quiet or as_json)), notify=render.note)
    _show(outcome, as_json, render.reproduction)


@app.command()
@guarded
def measure(
    samples: Annotated[Path, typer.Argument(help="sample table (CSV): id, group, mass and length with units")],
    curves: Annotated[Optional[list[Path]], typer.Argument(help="load-extension files", show_default="<id>.csv or <id>.txt beside the table")] = None,
    gauge_length: Annotated[str, typer.Option("--gauge-length", help="gauge length when the table has none, with its unit")] = "25 mm",
    density: Annotated[str, typer.Option("--density", help="fibre density for Eq. 1, with its unit")] = "1480 kg/m^3",
    extension_column: Annotated[Optional[str], typer.Option("--extension-column", help="curve files: the extension (or strain) column, by name or 1-based number", show_default="found by name")] = None,
    load_column: Annotated[Optional[str], typer.Option("--load-column", help="curve files: the load column, by name or 1-based number", show_default="found by name")] = None,
    delimiter: Annotated[Optional[str], typer.Option("--delimiter", help="curve files: column separator ',', ';', tab or space", show_default="detected")] = None,
    skip_rows: Annotated[int, typer.Option("--skip-rows", min=0, max=MAX_COUNT, help="curve files: lines to skip at the top before the header")] = 0,
    out: Annotated[Optional[Path], typer.Option("--out", help="results folder", show_default="results/measure/")] = None,
    as_json: JsonOpt = False,
    force: ForceOpt = False,
    keep_going: Annotated[bool, typer.Option("--keep-going", help="exit 0 even if a sample could not be measured")] = False,
    toe_compensation: Annotated[bool, typer.Option("--toe-compensation", help="take each curve's toe off first (ASTM D3822, ISO 11566)")] = False,
):
    """Table 1 from lab files: per-sample properties, group means and SDs, Student's t-tests."""
    from taichi_fibre import commands

    outcome = commands.measure(samples, curves or [], gauge_length=gauge_length, density=density,
                               extension_column=extension_column, load_column=load_column, delimiter=delimiter,
                               skip_rows=skip_rows, toe_compensation=toe_compensation, out=out or True, force=force,
                               keep_going=keep_going,
                               notify=render.note)
    render.measurement(outcome, as_json)
    _finish(outcome)


@app.command()
@guarded
def population(
    scenario: ScenarioArg,
    count: Annotated[int, typer.Option("--count", min=1, max=MAX_COUNT, help="virtual fibres to draw")] = 1000,
    seed: Annotated[Optional[int], typer.Option("--seed", min=0, max=MAX_SEED, help="population seed", show_default="the scenario's seed")] = None,
    batch_size: Annotated[int, typer.Option("--batch-size", min=1, max=MAX_COUNT, help="fibres per batch (memory)")] = 2048,
    reference: Annotated[Optional[str], typer.Option("--reference", help="Table 1 column to compare with: unretted or retted", show_default="from the scenario's name")] = None,
    scheduler: SchedulerOpt = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    as_json: JsonOpt = False,
    force: ForceOpt = False,
    resume: ResumeOpt = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
    max_time: MaxTimeOpt = "24 h",
):
    """Draw a population of fibres from the scenario's distributions and describe it like Table 1."""
    from taichi_fibre import commands

    outcome = commands.population(scenario, overrides=set_ or [], count=count, seed=seed, batch_size=batch_size,
                                  reference=reference, scheduler=scheduler, out=out or True, force=force,
                                  resume=resume, max_time=max_time, arch=arch, threads=threads,
                                  display=render.display(not (quiet or as_json)), notify=render.note)
    _show(outcome, as_json, render.population)


@app.command()
@guarded
def init(
    path: Annotated[Optional[Path], typer.Argument(help="scenario file to write", show_default="scenarios/<name>.yaml")] = None,
    defaults: Annotated[bool, typer.Option("--defaults", help="no prompts: the unretted fibre of the paper")] = False,
    force: Annotated[bool, typer.Option("--force", help="replace a scenario file an earlier fibre init wrote at PATH")] = False,
):
    """Write a scenario file, asking for the fibre and the test (Table 2 values as defaults).

    A bad answer (an unknown fibre type, a name that is no slug, a value without
    its unit or out of range, a file name already taken) is said on stderr and
    asked again; with --defaults, or when the input ends, it is one line, exit 2.
    """
    from taichi_fibre import commands

    outcome = commands.init(path, defaults=defaults, force=force, prompt=_prompt, refused=render.try_again)
    render.console.print(render.escape(f"wrote {outcome.result}; run it with: fibre run {outcome.result}"), highlight=False)


def _prompt(text: str, default: str) -> str:
    """One question on the terminal; the end of the input is one line, exit 2 (Ctrl-C stays an interrupt)."""
    try:
        return typer.prompt(text, default=default)
    except typer.Abort as exc:
        if isinstance(exc.__context__, EOFError):
            _fail("no answer: the input ended at a prompt", 2)
        raise


@app.command()
@guarded
def animate(
    scenario: ScenarioArg,
    out: Annotated[Path, typer.Option("--out", help="the animation, .gif (or .mp4 with ffmpeg)")] = Path("results/animation.gif"),
    frames: Annotated[int, typer.Option("--frames", min=2, max=2000, help="about this many frames")] = 60,
    magnify: Annotated[float, typer.Option("--magnify", min=1.0, max=1e6, help="displacement magnification")] = 10.0,
    set_: SetOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
):
    """Render a virtual test: the fibre stretching and breaking, bonds coloured by stress."""
    from taichi_fibre import commands

    outcome = commands.animate(scenario, overrides=set_ or [], out=out, frames=frames, magnify=magnify, force=force,
                               arch=arch, threads=threads, display=render.display(not quiet))
    r = outcome.result
    render.console.print(render.escape(f"wrote {out} ({outcome.frames} frames; {r.failure_mode} failure at "
                                       f"{r.elongation_mm:.4g} mm)"), highlight=False)


if __name__ == "__main__":
    from . import main

    main()
