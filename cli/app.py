"""``fibre``: virtual tensile tests of natural fibres (Typer front end).

Each command parses options, calls one taichi_fibre function and renders
the answer; nothing here computes physics.
"""
from __future__ import annotations

import math
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Optional

import typer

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
    from taichi_fibre import plots

    plots.FORMAT = plot_format


def _fail(message: str, code: int) -> None:
    render.err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def guarded(fn):
    """Turn library errors into one line and an exit code; no traceback."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from taichi_fibre import signals

        signals.reset()
        from taichi_fibre.engine.runtime import BackendError
        from taichi_fibre.errors import DivergedError, FibreError, Interrupted

        try:
            return fn(*args, **kwargs)
        except FibreError as exc:
            _fail(str(exc), exc.exit_code)
        except BackendError as exc:  # names the option at fault, e.g. "--arch: ..."
            _fail(f"{exc.option}: {exc}" if getattr(exc, "option", None) else str(exc), 2)
        except DivergedError as exc:
            _fail(str(exc), 3)
        except MemoryError:
            _fail("out of memory: the request is too large for this machine (fewer fibres, balls or points)", 2)
        except (KeyboardInterrupt, Interrupted) as exc:
            from taichi_fibre import signals

            message = str(exc) if isinstance(exc, Interrupted) and str(exc) != "interrupted" else \
                "interrupted; nothing new was written"
            _fail(message, signals.exit_code())

    return wrapper


def _init(arch: str, threads: int | None):
    """The one explicit Taichi init of a command (refuses a missing backend)."""
    from taichi_fibre.engine import runtime

    return runtime.init(arch=arch, threads=threads)


MaxTimeOpt = Annotated[str, typer.Option("--max-time", help="refuse a run estimated to take longer, e.g. '2 h'")]
ForceSpeedupOpt = Annotated[bool, typer.Option("--force-speedup", help="run an explicit solver.speedup that leaves fewer than solver.min_steps steps")]


def _quantity(option: str, text: str, kind: str, example: str) -> float:
    """A positive quantity given on the command line, with its unit (a bare number is refused, never assumed)."""
    from taichi_fibre import units

    try:
        float(text)
    except ValueError:
        pass
    else:
        _fail(f"{option}: {text!r} has no unit (e.g. '{example}')", 2)
    try:
        value = units.to_si(text, kind)
    except units.UnitError as exc:
        _fail(f"{option}: {exc}", 2)
    if not (math.isfinite(value) and value > 0):
        _fail(f"{option}: must be positive, got {text!r}", 2)
    return value


def _max_time(text: str) -> float:
    return _quantity("--max-time", text, "time", "24 h")


@contextmanager
def _locked(folder):
    """Hold the results folder for this command; say what was found there."""
    with folder.locked():
        for note in folder.notices:
            render.err_console.print(f"note: {folder.path}: {note}", highlight=False, soft_wrap=True)
        yield folder


def _interrupted(message: str) -> None:
    from taichi_fibre import signals

    _fail(message, signals.exit_code())


def _unfinished(results, what: str) -> None:
    """Exit 4 (3 when one diverged) when a test did not reach its stop rule: its numbers are no result."""
    from taichi_fibre.results import UNFINISHED

    rows = [r if isinstance(r, dict) else r.as_dict() for r in results]
    fast = [r for r in rows if r.get("quasi_static") is False]
    if fast:
        _fail(f"{len(fast)} of {len(results)} {what} ran with a forced speed-up below solver.min_steps: "
              f"not quasi-static, so the numbers are outside the model's validity", 4)
    status = [r["status"] for r in rows]
    bad = [x for x in status if x != "done"]
    if bad:
        _fail(f"{len(bad)} of {len(results)} {what} {UNFINISHED.get(bad[0], bad[0])} (status {bad[0]}): "
              f"no derived properties for {'it' if len(results) == 1 else 'them'}", 3 if "diverged" in bad else 4)


def _plain(value):
    """A scenario value as plain data (a distribution as its fields)."""
    return value.model_dump(mode="json") if hasattr(value, "model_dump") else value


def _measured_group(measured_file: Path, group: str | None) -> tuple[dict, dict]:
    """The summary.json of `fibre measure` (checked against its schema) and the named group in it."""
    from taichi_fibre.measure import load_summary, targets_from_summary

    if group is None:
        _fail("--measured needs --group (e.g. --group unretted)", 2)
    summary = load_summary(measured_file)
    return targets_from_summary(summary, group, str(measured_file)), summary["groups"][group]


def _emit_json(doc) -> None:
    from taichi_fibre.results import to_json

    sys.stdout.write(to_json(doc))


@app.command()
@guarded
def run(
    scenario: ScenarioArg,
    set_: SetOpt = None,
    out: OutOpt = None,
    as_json: JsonOpt = False,
    force: ForceOpt = False,
    resume: Annotated[bool, typer.Option("--resume", help="continue from the checkpoint in --out (see --checkpoint-every)")] = False,
    checkpoint_every: Annotated[Optional[int], typer.Option("--checkpoint-every", min=1, help="save the whole state every N steps into OUT/checkpoint.npz", show_default="no checkpoint")] = None,
    max_time: MaxTimeOpt = "24 h",
    force_speedup: ForceSpeedupOpt = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
    plot: Annotated[bool, typer.Option("--plot/--no-plot", help="write curve.png")] = True,
    vtk: Annotated[bool, typer.Option("--vtk", help="write balls and bonds as ParaView .pvd time series into OUT/vtk/")] = False,
    vtk_every: Annotated[Optional[int], typer.Option("--vtk-every", min=1, help="steps between VTK snapshots", show_default="about 40 snapshots")] = None,
    dump: Annotated[bool, typer.Option("--dump", help="write the balls as a LAMMPS text dump OUT/dump.lammpstrj (OVITO; SI units)")] = False,
    dump_every: Annotated[Optional[int], typer.Option("--dump-every", min=1, help="steps between dump frames", show_default="about 40 frames, or --vtk-every")] = None,
    measured: Annotated[Optional[Path], typer.Option("--measured", help="a sample table of 'fibre measure': overlay its curves on curve.png", show_default="none")] = None,
    group: Annotated[Optional[str], typer.Option("--group", help="with --measured: only this group's curves", show_default="every group")] = None,
):
    """Run one virtual test and write result.json, curve.csv, curve.png, scenario.resolved.yaml."""
    from taichi_fibre import folders, output
    from taichi_fibre.errors import Interrupted
    from taichi_fibre.runner import check_wall_time, prepare_all, run_batch
    from taichi_fibre.scenario import load_scenario, resolved

    scn = load_scenario(scenario, set_ or [])
    if force_speedup:
        scn = scn.with_overrides({"solver.force_speedup": True}, str(scenario))
    if vtk and checkpoint_every:
        _fail("--vtk and --checkpoint-every: choose one (a resumed run cannot continue a VTK series)", 2)
    if dump and checkpoint_every:
        _fail("--dump and --checkpoint-every: choose one (a resumed run cannot continue a dump)", 2)
    plan = prepare_all([scn], [str(scenario)])[0].plan  # validates time step and the like before any work
    frames = _frame_steps(plan, vtk, vtk_every, dump, dump_every)
    check_wall_time([plan], _max_time(max_time), str(scenario), threads)
    folder = folders.check(out or Path("results") / scn.name, "run", {"scenario": resolved(scn)}, force=force,
                           resume=resume, input_files=[scenario, measured])
    overlay = None
    if measured is not None:
        from taichi_fibre.measure import measure as measure_samples

        m = measure_samples(measured)
        keep = {r.id for r in m.samples if group is None or r.group == group}
        if not keep:
            _fail(f"{measured}: no measured sample in group {group!r}", 2)
        overlay = {sid: c for sid, c in m.curves.items() if sid in keep}
    _init(arch, threads)
    with _locked(folder), folder.staging(protect=False) as tmp:
        saved = folder.saved(output.CHECKPOINT)
        restore = output.read_checkpoint(saved) if saved else None
        series, trajectory, chunk = None, None, checkpoint_every  # None: the runner's default launch size
        if vtk:
            from taichi_fibre.vtk import VtkSeries

            series = VtkSeries(tmp / "vtk")
        if dump:
            from taichi_fibre.dump import LammpsDump

            trajectory = LammpsDump(tmp / DUMP_FILE)
        if frames:
            chunk = min(frames.values())
        with render.progress(not (quiet or as_json), 1, scn.name) as update:
            def due(every, batch):  # a frame every ``every`` steps, and the last one
                return batch.steps[0] % every == 0 or not batch.running[0]

            def on_chunk(batch):
                if series is not None and due(frames["vtk"], batch):
                    series.snapshot(batch)
                if trajectory is not None and due(frames["dump"], batch):
                    trajectory.snapshot(batch)
                if checkpoint_every and batch.running.any():
                    folder.keep(output.CHECKPOINT, output.checkpoint_bytes(batch))
                if update is not None:
                    update(batch)

            try:
                result = run_batch([scn], [str(scenario)], progress=on_chunk, chunk_steps=chunk, restore=restore)[0]
            except (KeyboardInterrupt, Interrupted):
                if folder.previous and output.CHECKPOINT in folder.previous["files"]:
                    _interrupted(f"interrupted: the checkpoint in {folder.path}/{output.CHECKPOINT} is kept; "
                                 f"rerun with --resume to continue")
                raise
        folder.finishing()
        if series is not None:
            series.close()
        if trajectory is not None:
            trajectory.close()
        output.write_run(tmp, result, scn, plan, plot=plot, measured=overlay)
    if as_json:
        _emit_json(result.as_dict())
    else:
        render.console.print(render.result_table(result))
        render.console.print(f"wrote {folder.path}/ (result.json, curve.csv, scenario.resolved.yaml"
                             f"{', curve.png' if plot and result.kind == 'tensile' else ''}"
                             f"{', vtk/balls.pvd, vtk/bonds.pvd' if vtk else ''}{', ' + DUMP_FILE if dump else ''})",
                             highlight=False)
    _unfinished([result], "test")


DUMP_FILE = "dump.lammpstrj"


def _frame_steps(plan, vtk: bool, vtk_every: int | None, dump: bool, dump_every: int | None) -> dict[str, int]:
    """Steps between the frames of --vtk and --dump (they share the kernel launches): about 40 frames
    by default, one option's interval for both when only it is given; two given must divide one another."""
    default = max(1, plan.expected_steps // 40)
    given = vtk_every or dump_every or default
    steps = {"vtk": vtk_every or given, "dump": dump_every or given}
    steps = {k: v for k, v in steps.items() if {"vtk": vtk, "dump": dump}[k]}
    if len(steps) == 2 and max(steps.values()) % min(steps.values()):
        _fail(f"--vtk-every {steps['vtk']} and --dump-every {steps['dump']}: one must be a multiple of the other "
              f"(the frames are taken between the same kernel launches)", 2)
    return steps


@app.command()
@guarded
def show(scenario: ScenarioArg, set_: SetOpt = None, as_json: JsonOpt = False):
    """Print the resolved scenario and the quantities derived from it (no run)."""
    import yaml

    from taichi_fibre.loading import refuse_unfinishable
    from taichi_fibre.runner import plan_of
    from taichi_fibre.scenario import load_scenario, resolved

    scn = load_scenario(scenario, set_ or [])
    plan = plan_of(scn, str(scenario), refuse=False)
    if as_json:
        _emit_json({"scenario": resolved(scn), "derived": plan.as_dict()})
        refuse_unfinishable(plan, scn, str(scenario))
        return
    # the YAML exactly as dumped, never wrapped at the terminal's width: it parses as it is printed
    render.console.print(yaml.safe_dump(resolved(scn), sort_keys=False, width=float("inf")), markup=False,
                         highlight=False, soft_wrap=True)
    p = plan
    rows = [
        ("balls n = floor(l/D) + 1", p.n_balls),
        ("gauge length (n-1)D [mm]", p.gauge_length_m * 1e3),
        ("ball mass [kg]", p.ball_mass_kg),
        ("bond kn_bar [Pa/m]", p.bond_kn_bar_Pa_per_m),
        ("bond ks_bar [Pa/m]", p.bond_ks_bar_Pa_per_m),
        ("bond axial stiffness kn_bar A [N/m]", p.bond_axial_stiffness_N_per_m),
        ("critical time step [s]", p.critical_timestep_s),
        ("time step used [s]", p.timestep_s),
        ("slowest transit time (quasi-static clock) [s]", p.wave_transit_time_s),
    ]
    if p.kind == "tensile":
        rows += [
            ("pull velocity [mm/min]", p.pull_velocity_m_per_s * 6e4),
            ("quasi-static speed-up", p.speedup),
            ("simulated pull velocity [m/s]", p.simulated_pull_velocity_m_per_s),
            ("expected extension at the end [mm]", p.expected_extension_m * 1e3),
        ]
    rows += [("expected steps", p.expected_steps), ("record every [steps]", p.record_every),
             ("work: balls x expected steps", p.ball_steps),
             ("estimated wall time, one thread [s]", p.estimated_wall_time_s)]
    if p.derived_from_section:
        rows.append(("time step derived from", "a short section of the fibre (not laid out)"))
    render.console.print(render.key_value_table(f"{scn.name}: derived quantities", rows))
    refuse_unfinishable(plan, scn, str(scenario))  # says, as 'fibre run' would, when the test cannot finish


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
    population: Annotated[bool, typer.Option("--population", help="fit a population's Weibull strengths, bond modulus and diameter SD to Table 1 means and SDs")] = False,
    count: Annotated[int, typer.Option("--count", min=10, help="--population: fibres per evaluation")] = 150,
    max_evaluations: Annotated[int, typer.Option("--max-evaluations", min=5, help="--population: populations to try")] = 150,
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
    from taichi_fibre import folders
    from taichi_fibre import calibration
    from taichi_fibre.calibration import from_spec
    from taichi_fibre.errors import Interrupted
    from taichi_fibre.scenario import load_scenario, require_units, resolved, validate

    scn = load_scenario(scenario, set_ or [])
    src = str(scenario)
    if population:
        return _calibrate_population(scn, scenario, count, max_evaluations, reference, measured_file, group, out,
                                     as_json, force, arch, threads)
    raw_spec = scn.calibrate.model_dump() if scn.calibrate else {}
    for key, value in (("parameter", parameter), ("tolerance_percent", tolerance)):
        if value is not None:
            raw_spec[key] = value
    measured = dict(raw_spec.get("measured") or {})
    if measured_file is not None:
        measured.update(_measured_group(measured_file, group)[0])
    for option, key, value in (("--measured-stress", "max_stress", measured_stress),
                               ("--measured-elongation", "elongation", measured_elongation)):
        if value is not None:  # text from the command line: it needs its unit
            require_units(value, option, f"calibrate.measured.{key}")
            measured[key] = value
    raw_spec["measured"] = measured
    if two_targets:
        raw_spec["targets"] = "stress_and_elongation"
    spec = validate({**scn.model_dump(), "calibrate": raw_spec}, src).calibrate
    grid_values = [v.strip() for v in grid.split(",") if v.strip()] if grid is not None else None
    inputs = {"scenario": resolved(scn), "calibrate": spec.model_dump(mode="json"), "grid": grid_values,
              "solve": solve}
    folder = folders.check(out or Path("results") / scn.name, "calibrate", inputs, force=force, resume=resume,
                           input_files=[scenario, measured_file])
    _init(arch, threads)
    with _locked(folder):
        saved = folder.saved("calibration.json")
        cache = calibration.read_saved(saved) if saved else None
        try:
            with render.progress(not (quiet or as_json), None, f"{scn.name} calibration") as update:
                cal = from_spec(scn, spec, grid_values, force_solve=solve, progress=update, source=src, cache=cache,
                                scheduler=scheduler)
        except Interrupted as exc:
            with folder.staging("partial") as tmp:
                calibration.write_partial_calibration(tmp, exc.partial, scn)
            _interrupted(f"interrupted: kept {len(exc.partial)} evaluated candidates in {folder.path}/calibration.json "
                         f"(partial); rerun with --resume to continue")
        with folder.staging() as tmp:
            calibration.write_calibration(tmp, cal, scn)
    if as_json:
        _emit_json(calibration.calibration_doc(cal))
        return
    p = cal.parameters
    rows = [[*(r.values[k] for k in p), cal.measured_elongation_m * 1e3, r.simulated_elongation_m * 1e3,
             r.simulated_max_stress_Pa * 1e-6, r.relative_error_percent] for r in cal.rows]
    cols = [*p, "measured elongation [mm]", "simulated elongation [mm]", "max stress [MPa]", "RE [%]"]
    title = f"{scn.name}: {cal.mode} calibration of {', '.join(p)}"
    if cal.mode == "solve":
        title += f" ({len(cal.rounds)} rounds, {len(cal.rows)} runs)"
    render.console.print(render.rows_table(title, cols, rows, highlight=cal.rows.index(cal.best)))
    values = ", ".join(f"{k} = {v:.6g}" for k, v in cal.calibrated.items())
    render.console.print(f"calibrated: {values}; RE = {cal.best.relative_error_percent:.3g} %", highlight=False)
    render.console.print(f"wrote {folder.path}/ (calibration.json, calibration.csv, calibration.png)", highlight=False)


def _calibrate_population(scn, scenario, count, max_evaluations, reference, measured_file, group, out, as_json,
                          force, arch, threads):
    from taichi_fibre import folders
    from taichi_fibre.population import FIT_STATS, fit_doc, fit_population, reference_for, table1_targets, write_fit
    from taichi_fibre.scenario import resolved

    if measured_file is not None:
        from taichi_fibre.measure import load_summary, population_targets

        if group is None:
            _fail("--measured needs --group (e.g. --group unretted)", 2)
        targets = population_targets(load_summary(measured_file), group, str(measured_file))
    else:
        fibre = reference or reference_for(scn.name)
        if fibre not in ("unretted", "retted"):
            _fail(f"{scenario}: --population needs --reference unretted|retted or --measured SUMMARY --group G", 2)
        targets = table1_targets(fibre)
    inputs = {"scenario": resolved(scn), "population": {"count": count, "max_evaluations": max_evaluations,
                                                         "targets": targets}}
    folder = folders.check(out or Path("results") / f"{scn.name}-population-fit", "calibrate", inputs, force=force,
                           input_files=[scenario, measured_file])
    _init(arch, threads)
    with _locked(folder):
        with render.progress(not as_json, None, f"{scn.name} population fit") as update:
            fit = fit_population(scn, targets, count=count, seed=scn.seed, max_evaluations=max_evaluations,
                                 progress=update)
        with folder.staging() as tmp:
            write_fit(tmp, fit, scn)
    if as_json:
        _emit_json(fit_doc(fit))
        return
    rows = [[k, q, fit.targets[k][q], fit.simulated[k][q], fit.errors_percent[k][q]] for k in FIT_STATS for q in ("mean", "sd")]
    render.console.print(render.rows_table(f"{scn.name}: population fit ({fit.evaluations} populations of {count})",
                                           ["statistic", "", "target", "simulated", "error [%]"], rows))
    render.console.print("calibrated: " + ", ".join(f"{k} = {v:.5g}" for k, v in fit.parameters.items()), highlight=False)
    render.console.print(f"wrote {folder.path}/calibration.json", highlight=False)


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
    from taichi_fibre import folders
    from taichi_fibre.runner import check_wall_time, derive_plans
    from taichi_fibre.scenario import get_path, load_scenario, resolved
    from taichi_fibre import sweep as sweep_module
    from taichi_fibre.errors import Interrupted
    from taichi_fibre.sweep import (check_outputs, display, expand, parse_vary, run_sweep,
                                    spec_from_scenario)

    scn = load_scenario(scenario, set_ or [])
    src = str(scenario)
    block_vary, block_zip, block_outputs = spec_from_scenario(scn, src)
    pairs = [parse_vary(v) for v in vary] if vary else block_vary
    chosen = [o.strip() for o in outputs.split(",")] if outputs else block_outputs
    points = expand(scn, pairs, zip_ or block_zip, src)  # validates every point before any work
    check_outputs(chosen, src)
    check_wall_time(derive_plans([pt.scenario for pt in points], src), _max_time(max_time), src, threads)
    paths = [p for p, _ in pairs]
    inputs = {"scenario": resolved(scn), "zip": zip_ or block_zip, "outputs": chosen,
              "points": [{p: _plain(get_path(pt.scenario, p)) for p in paths} for pt in points]}
    folder = folders.check(out or Path("results") / scn.name, "sweep", inputs, force=force, resume=resume,
                           input_files=[scenario])
    _init(arch, threads)
    with _locked(folder):
        saved = folder.saved("sweep.json")
        done = sweep_module.read_saved(saved) if saved else {}
        try:
            with render.progress(not (quiet or as_json), len(points) - len(done), f"{scn.name} sweep") as update:
                sw = run_sweep(scn, pairs, zip_ or block_zip, chosen, progress=update, source=src, done=done,
                               scheduler=scheduler)
        except Interrupted as exc:
            kept = {pt.scenario.name for pt in exc.partial.points}
            missing = [pt.scenario.name for pt in points if pt.scenario.name not in kept]
            with folder.staging("partial") as tmp:
                sweep_module.write_sweep(tmp, exc.partial, scn, missing=missing)
            _interrupted(f"interrupted: kept {len(kept)} of {len(points)} points in {folder.path}/sweep.json "
                         f"(partial); rerun with --resume to complete it")
        with folder.staging() as tmp:
            sweep_module.write_sweep(tmp, sw, scn)
    if as_json:
        _emit_json(sweep_module.sweep_doc(sw))
        return _unfinished(sw.results, "points")
    cols = [f"{p} [{display(p, 0.0)[1]}]" for p in sw.paths] + sw.outputs
    rows = [[display(p, pt.params[p])[0] if p in pt.params else pt.scenario for p in sw.paths]
            + [r.as_dict()[o] for o in sw.outputs] for pt, r in zip(sw.points, sw.results)]
    render.console.print(render.rows_table(f"{scn.name}: {len(rows)} points", cols, rows))
    if sw.fits:
        fit_rows = [[name, f.slope, f.intercept, f.r2] for name, f in sw.fits.items()]
        unit = display(sw.paths[0], 0.0)[1]
        render.console.print(render.rows_table(f"least-squares lines against {sw.paths[0]} [{unit}]",
                                               ["output", "slope", "intercept", "R^2"], fit_rows))
    render.console.print(f"wrote {folder.path}/ (sweep.csv, sweep.json, plots)", highlight=False)
    _unfinished(sw.results, "points")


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
    from taichi_fibre import folders
    from taichi_fibre.reproduce import reproduce as run_reproduce
    from taichi_fibre.reproduce import write_reproduction

    folder = folders.check(out, "reproduce", {}, force=force)
    _init(arch, threads)
    with _locked(folder):
        with render.progress(not (quiet or as_json), 20, "reproduce") as update:
            rep = run_reproduce(progress=update)
        with folder.staging() as tmp:
            write_reproduction(tmp, rep)
    if as_json:
        _emit_json(rep.as_dict())
        return
    for t in rep.tables:
        cols = [*t.columns, "paper", "ours", "difference"]
        render.console.print(render.rows_table(t.title, cols, [[row.get(c) for c in cols] for row in t.rows]))
        for note in t.notes:
            render.console.print(f"  {note}", style="dim", highlight=False)
    checks = [[k, "pass" if v else "FAIL"] for k, v in rep.checks.items()]
    render.console.print(render.rows_table("checks", ["check", "result"], checks))
    render.console.print(f"wrote {folder.path}/report.md", highlight=False)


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
    skip_rows: Annotated[int, typer.Option("--skip-rows", min=0, help="curve files: lines to skip at the top before the header")] = 0,
    out: Annotated[Optional[Path], typer.Option("--out", help="results folder", show_default="results/measure/")] = None,
    as_json: JsonOpt = False,
    force: ForceOpt = False,
):
    """Table 1 from lab files: per-sample properties, group means and SDs, Student's t-tests."""
    from taichi_fibre import folders
    from taichi_fibre import measure as M

    gl = _quantity("--gauge-length", gauge_length, "length", "25 mm")
    rho = _quantity("--density", density, "density", "1480 kg/m^3")
    fmt = M.CurveFormat(extension_column=extension_column, load_column=load_column, delimiter=delimiter,
                        skip_rows=skip_rows)
    inputs = {"samples": str(samples), "curves": [str(c) for c in curves or []], "gauge_length_m": gl,
              "density_kg_per_m3": rho, "format": [extension_column, load_column, delimiter, skip_rows]}
    folder = folders.check(out or Path("results") / "measure", "measure", inputs, force=force,
                           input_files=[samples, *(curves or [])])
    m = M.measure(samples, curves or [], gauge_length=gl, density=rho, fmt=fmt)
    with _locked(folder), folder.staging() as tmp:
        M.write_measurement(tmp, m)
    for w in m.warnings:
        render.err_console.print(f"[yellow]note:[/] {w}", highlight=False, soft_wrap=True)
    if as_json:
        cols, rows = M.samples_rows(m)
        _emit_json({"samples": [dict(zip(cols, r)) for r in rows], **m.summary()})
        return
    cols = ["group", "property", "mean", "SD", "n"]
    rows = [[g, p, v["mean"], v["sd"], v["n"]] for g, props in m.groups.items() for p, v in props.items()]
    render.console.print(render.rows_table("measured properties (Table 1)", cols, rows))
    if m.ttests:
        trows = [[p, t["t"], t["p"], "yes" if t["significant"] else "no"] for p, t in m.ttests.items()]
        g = next(iter(m.ttests.values()))["groups"]
        render.console.print(render.rows_table(f"Student's t-test, {g[0]} vs {g[1]} (p = 0.05)",
                                               ["property", "t", "p", "significant"], trows))
    types = [[g, *(f"{v:.0%}" for v in t.values())] for g, t in m.curve_types.items()]
    render.console.print(render.rows_table("curve types", ["group", "linear-brittle", "polynomial-brittle", "gradual"], types))
    for e in m.errors:
        render.err_console.print(f"[yellow]not measured:[/] {e}", highlight=False, soft_wrap=True)
    render.console.print(f"wrote {folder.path}/ (samples.csv, summary.json, summary.csv, curves.png)", highlight=False)


@app.command()
@guarded
def population(
    scenario: ScenarioArg,
    count: Annotated[int, typer.Option("--count", min=1, help="virtual fibres to draw")] = 1000,
    seed: Annotated[Optional[int], typer.Option("--seed", min=0, max=2**32 - 1, help="population seed", show_default="the scenario's seed")] = None,
    batch_size: Annotated[int, typer.Option("--batch-size", min=1, help="fibres per batch (memory)")] = 2048,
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
    from taichi_fibre import folders
    from taichi_fibre import population as population_module
    from taichi_fibre.errors import Interrupted
    from taichi_fibre.population import (draw, paper_curve_fractions, run_population,
                                         table1_comparison)
    from taichi_fibre.runner import check_wall_time, derive_plans
    from taichi_fibre.scenario import load_scenario, resolved

    scn = load_scenario(scenario, set_ or [])
    if reference not in (None, "unretted", "retted"):
        _fail(f"--reference: must be unretted or retted, got {reference!r}", 2)
    seed = scn.seed if seed is None else seed
    first = draw(scn, 1, seed)[0]  # the work of one drawn fibre, for the wall-time estimate
    check_wall_time(derive_plans(first, str(scenario)), _max_time(max_time), str(scenario), threads, copies=count)
    inputs = {"scenario": resolved(scn), "count": count, "seed": seed, "reference": reference}
    folder = folders.check(out or Path("results") / f"{scn.name}-population", "population", inputs, force=force,
                           resume=resume, input_files=[scenario])
    _init(arch, threads)
    with _locked(folder):
        saved = folder.saved("population.json")
        done = population_module.read_saved(saved) if saved else {}
        try:
            with render.progress(not (quiet or as_json), count - len(done), f"{scn.name} population") as update:
                pop = run_population(scn, count, seed, batch_size=batch_size, progress=update, reference=reference,
                                     done=done, scheduler=scheduler)
        except Interrupted as exc:
            with folder.staging("partial") as tmp:
                population_module.write_partial_population(tmp, exc.partial)
            kept = sum(r is not None for r in exc.partial.results)
            _interrupted(f"interrupted: kept {kept} of {count} fibres in {folder.path}/population.json "
                         f"(partial); rerun with --resume to complete it")
        with folder.staging() as tmp:
            population_module.write_population(tmp, pop)
    if as_json:
        _emit_json(population_module.population_doc(pop))
        return _unfinished(pop.results, "fibres")
    rows = [[k, v["mean"], v["sd"], v["p5"], v["p50"], v["p95"]] for k, v in pop.stats.items()]
    render.console.print(render.rows_table(f"{scn.name}: {count} virtual fibres (seed {seed})",
                                           ["property", "mean", "SD", "p5", "p50", "p95"], rows))
    t1 = table1_comparison(pop)
    if t1:
        render.console.print(render.rows_table(f"beside Table 1 of the paper ({pop.reference})",
                                               ["property", "ours mean", "ours SD", "paper mean", "paper SD"],
                                               [[r["property"], r["ours_mean"], r["ours_sd"], r["paper_mean"], r["paper_sd"]] for r in t1]))
    frac = [[t, f"{v:.0%}"] for t, v in pop.curve_fractions.items()]
    paper = paper_curve_fractions(pop)
    title = "curve types" + (f" (paper: {', '.join(f'{k} {v:.0%}' for k, v in paper.items())})" if paper else "")
    render.console.print(render.rows_table(title, ["type", "fraction"], frac))
    w = pop.weibull
    if w:
        render.console.print(f"Weibull fit of the strengths: m = {w['modulus_m']:.3g} "
                             f"[{w['modulus_ci95'][0]:.3g}, {w['modulus_ci95'][1]:.3g}], scale = {w['scale_MPa']:.4g} MPa "
                             f"[{w['scale_ci95_MPa'][0]:.4g}, {w['scale_ci95_MPa'][1]:.4g}] (95 % bootstrap)", highlight=False)
    render.console.print(f"wrote {folder.path}/ (population.csv, population.json, histograms, weibull and curves figures) "
                         f"in {pop.wall_time_s:.1f} s", highlight=False)
    _unfinished(pop.results, "fibres")


@app.command()
@guarded
def init(
    path: Annotated[Optional[Path], typer.Argument(help="scenario file to write", show_default="scenarios/<name>.yaml")] = None,
    defaults: Annotated[bool, typer.Option("--defaults", help="no prompts: the unretted fibre of the paper")] = False,
    force: ForceOpt = False,
):
    """Write a scenario file, asking for the fibre and the test (Table 2 values as defaults).

    A bad answer (an unknown fibre type, a name that is no slug, a value without
    its unit or out of range, a file name already taken) is said on stderr and
    asked again; with --defaults, or when the input ends, it is one line, exit 2.
    """
    import copy

    import yaml
    from rich.markup import escape

    from taichi_fibre import folders, reference
    from taichi_fibre.errors import ScenarioError
    from taichi_fibre.results import atomic_write
    from taichi_fibre.scenario import require_units, validate

    presets = {}
    for fibre in ("unretted", "retted"):
        raw = reference.paper_inputs(fibre)
        t3 = reference.sadek2014()["table3_calibration"][fibre]
        raw["bond"]["modulus"] = f"{t3['selected_E_bar_Pa']:.4g} Pa"
        presets[fibre] = raw

    def taken(target: Path) -> str | None:
        """Why ``target`` cannot be written (None: it can)."""
        if target.exists() or target.is_symlink():
            if not force:
                return f"{target}: exists; use --force to replace it (if fibre init wrote it)"
            if not _written_by_init(target):
                return f"{target}: was not written by fibre init; not replaced (choose another path)"
        return None

    def ask(text: str, default: str, check) -> str:
        """The answer (``default`` with --defaults) once ``check`` finds nothing wrong with it."""
        while True:
            answer = default if defaults else _prompt(text, default).strip()
            why = check(answer)
            if why is None:
                return answer
            if defaults:
                _fail(why, 2)
            render.err_console.print(f"[bold red]error:[/] {escape(why)}; try again", highlight=False,
                                     soft_wrap=True)

    def valid(path: str):
        """A check that puts the answer at ``path`` (section.key) and validates the whole scenario."""
        def check(answer: str) -> str | None:
            trial = copy.deepcopy(raw)
            *section, key = path.split(".")
            (trial[section[0]] if section else trial)[key] = answer
            try:
                require_units(trial, "fibre init")  # typed text: '25' for a length gets the hint '25 mm?'
                validate(trial, "fibre init")
            except ScenarioError as exc:
                return f"{exc.field}: {exc.problem}" if exc.field else exc.problem
            (raw[section[0]] if section else raw)[key] = answer
            return None

        return check

    if path is not None and taken(path):
        _fail(taken(path), 2)  # before any question
    kinds = ("unretted", "retted", "custom")
    kind = ask("fibre type (unretted, retted, custom)", "unretted",
               lambda a: None if a in kinds else f"fibre type: choose unretted, retted or custom, not {a!r}")
    raw = copy.deepcopy(presets["unretted" if kind == "custom" else kind])
    name_ok = valid("name")
    ask("scenario name", kind, lambda a: name_ok(a) or (taken(Path("scenarios") / f"{a}.yaml") if path is None else None))
    ask("fibre length", raw["fibre"]["length"], valid("fibre.length"))
    ask("fibre diameter", raw["fibre"]["diameter"], valid("fibre.diameter"))
    if kind == "custom":
        for key, text in (("modulus", "bond modulus"), ("tensile_strength", "bond tensile strength"),
                          ("shear_strength", "bond shear strength")):
            ask(text, raw["bond"][key], valid(f"bond.{key}"))
    ask("pull velocity", raw["test"]["pull_velocity"], valid("test.pull_velocity"))
    stop_ok = valid("test.stop")
    ask("stop rule (first_break, load_drop)", "first_break",
        lambda a: stop_ok(a) if a in ("first_break", "load_drop") else
        f"stop rule: choose first_break or load_drop, not {a!r}")
    require_units(raw, "fibre init")
    scn = validate(raw, "fibre init")  # every answer was checked; nothing invalid is ever written
    target = path or Path("scenarios") / f"{scn.name}.yaml"
    if taken(target):
        _fail(taken(target), 2)
    folders.check_writable(target)
    text = f"{INIT_MARK} ({kind} fibre)\n" + yaml.safe_dump(raw, sort_keys=False)
    try:
        atomic_write(target, text)
    except OSError as exc:
        _fail(f"{target}: cannot be written: {exc.strerror or exc}", 4)
    render.console.print(f"wrote {target}; run it with: fibre run {target}", highlight=False)


def _prompt(text: str, default: str) -> str:
    """One question on the terminal; the end of the input is one line, exit 2 (Ctrl-C stays an interrupt)."""
    try:
        return typer.prompt(text, default=default)
    except typer.Abort as exc:
        if isinstance(exc.__context__, EOFError):
            _fail("no answer: the input ended at a prompt", 2)
        raise


INIT_MARK = "# written by fibre init"


def _written_by_init(path: Path) -> bool:
    """Whether ``path`` is a plain file that ``fibre init`` wrote (its first line says so)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return path.is_file() and not path.is_symlink() and fh.readline(200).startswith(INIT_MARK)
    except OSError:
        return False


@app.command()
@guarded
def animate(
    scenario: ScenarioArg,
    out: Annotated[Path, typer.Option("--out", help="the animation, .gif (or .mp4 with ffmpeg)")] = Path("results/animation.gif"),
    frames: Annotated[int, typer.Option("--frames", min=2, max=2000, help="about this many frames")] = 60,
    magnify: Annotated[float, typer.Option("--magnify", min=1.0, help="displacement magnification")] = 10.0,
    set_: SetOpt = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
    arch: ArchOpt = "cpu",
    threads: ThreadsOpt = None,
):
    """Render a virtual test: the fibre stretching and breaking, bonds coloured by stress."""
    from taichi_fibre import folders
    from taichi_fibre.animate import Frames, written_by_animate
    from taichi_fibre.animate import render as render_animation
    from taichi_fibre.runner import prepare_all, run_batch
    from taichi_fibre.scenario import load_scenario

    scn = load_scenario(scenario, set_ or [])
    if out.suffix not in (".gif", ".mp4"):
        _fail(f"{out}: the animation must be a .gif or .mp4 file", 2)
    if out.exists() or out.is_symlink():
        if not force:
            _fail(f"{out}: exists; use --force to replace it (if fibre animate wrote it)", 2)
        if not written_by_animate(out):
            _fail(f"{out}: was not written by fibre animate; not replaced (choose another --out)", 2)
    folders.check_writable(out)
    p = prepare_all([scn], [str(scenario)])[0]
    _init(arch, threads)
    shots = Frames(pos0=p.specimen.pos.copy())
    with render.progress(not quiet, 1, f"{scn.name} animation") as update:
        def on_chunk(batch):
            shots(batch)
            if update is not None:
                update(batch)

        result = run_batch([scn], [str(scenario)], progress=on_chunk,
                           chunk_steps=max(1, p.plan.expected_steps // frames))[0]
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        render_animation(shots, p.specimen.axis, scn.bond.tensile_strength, out, magnify=magnify)
    except OSError as exc:
        _fail(f"{exc.filename or out}: cannot write the animation: {exc.strerror or exc}", 4)
    render.console.print(f"wrote {out} ({len(shots.positions)} frames; {result.failure_mode} failure at "
                         f"{result.elongation_mm:.4g} mm)", highlight=False)


if __name__ == "__main__":
    from . import main

    main()
