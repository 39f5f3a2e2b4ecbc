"""What each ``fibre`` command does, one function per command, for the command line and for scripts.

Each function takes plain Python values: a scenario (a Scenario, or a file
with ``overrides``, ``--set`` texts), paths, flags and quantities (a number
is SI; a text needs its unit, ``"24 h"``). Without ``out`` it computes and
returns the result, as the study's own function does (``run`` a Result,
``sweep`` a SweepResult, ...). With ``out`` (a folder; True: the command's
default, ``results/<name>/``) it writes that results folder exactly as the
command does, under the rules of ``folders`` (manifest, lock, staging,
``force``, ``resume``), and returns an ``Outcome``.

The caller shows progress and notices: ``display(total, label, steps=None)``
is a context manager giving a callback that is called with the batch between
kernel launches (or None), ``total`` the fibres to run (None: not known in
advance), ``steps`` a single test's expected steps (its plan's: a bar over
steps); ``notify(message)`` is told what was found in the folder (a lock
taken over, staging removed) when it is found. Ctrl-C keeps the finished
work of a study in the folder, marked partial, and raises
``errors.Interrupted`` saying so.
"""
from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from . import folders, output, reference, units
from .errors import DivergedError, FibreError, Interrupted, ScenarioError, Unfinished, WriteError
from .engine import runtime
from .kinds.tensile import IMBALANCE_LIMIT, KINETIC_LIMIT
from .loading import SECTION_ABOVE_BALLS, check_memory, check_size, memory_limit_bytes, refuse_unfinishable
from .results import UNFINISHED, atomic_write
from .runner import check_wall_time, derive_plans, plan_of, prepare_all, run_batch
from .scenario import Scenario, get_path, load_scenario, require_units, resolved, validate

RESULTS = Path("results")
DUMP_FILE = "dump.lammpstrj"
INIT_MARK = "# written by fibre init"


@dataclass
class Outcome:
    """What a command did, for its caller to show.

    ``result``: what it computed (a Result, SweepResult, Calibration,
    PopulationFit, Population, Reproduction, Measurement; ``show`` the Plan;
    ``init`` the scenario file written). ``doc``: the result as the JSON
    document ``--json`` prints. ``folder`` and ``files``: the results folder
    and every file it now holds from this command. ``problem``: an error to
    raise once the result is shown (a test that did not reach its stop rule:
    exit 4, a diverged one: 3).
    """

    result: Any
    doc: dict[str, Any] | None = None
    folder: Path | None = None
    files: list[str] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)
    problem: Exception | None = None
    scenario: Any = None
    frames: int = 0  # animate: the frames rendered


# ------------------------------------------------------------------ the commands
def run(scenario, progress: Callable | None = None, *, overrides: Sequence[str] = (), out=None, vtk: bool = False,
        vtk_every: int | None = None, dump: bool = False, dump_every: int | None = None,
        measured: Path | str | None = None, group: str | None = None, checkpoint_every: int | None = None,
        resume: bool = False, force: bool = False, plot: bool = True, force_speedup: bool = False,
        max_time=None, arch: str | None = None, threads: int | None = None, display=None, notify=None,
        check_convergence: bool = False):
    """One virtual test (``fibre run``).

    Without ``out`` and the file options (``vtk``, ``dump``, ``measured``,
    ``checkpoint_every``, ``resume``, ``force``) the Result; with them the
    results folder (result.json, curve.csv, curve.png with the ``measured``
    sample table's curves of ``group``, scenario.resolved.yaml, vtk/ every
    ``vtk_every`` steps, dump.lammpstrj every ``dump_every`` steps, a
    checkpoint every ``checkpoint_every`` steps) and an Outcome. ``progress``
    is called with the batch between kernel launches. ``max_time``: refuse a
    run estimated to take longer (None: no limit). ``arch``, ``threads``: the
    Taichi backend (None: the current runtime, or the default). ``check_convergence``:
    the same test at half the speed-up in the same batch (``convergence_percent``; a result
    that is not ``converged`` is unfinished, exit 4).
    """

    scn, source, inputs = _scenario(scenario, overrides)
    if force_speedup:
        scn = scn.with_overrides({"solver.force_speedup": True}, source)
    if vtk and checkpoint_every:
        raise FibreError("--vtk and --checkpoint-every: choose one (a resumed run cannot continue a VTK series)")
    if dump and checkpoint_every:
        raise FibreError("--dump and --checkpoint-every: choose one (a resumed run cannot continue a dump)")
    if check_convergence and checkpoint_every:
        raise FibreError("--check-convergence and --checkpoint-every: choose one (a checkpoint holds one test)")
    if check_size(scn, source) > SECTION_ABOVE_BALLS:  # refused from its derived plan before it is laid out
        _check_plans(derive_plans([scn], source), max_time, source, threads)
    plan = prepare_all([scn], [source])[0].plan  # validates time step and the like before any work
    frames = _frame_steps(plan, vtk, vtk_every, dump, dump_every)
    _check_plans([plan], max_time, source, threads)
    path = _out(out, RESULTS / scn.name, vtk, dump, measured, checkpoint_every, resume, force)
    if path is None:
        _init(arch, threads)
        with _progress(display, 1, scn.name, plan.expected_steps) as update:
            return run_batch([scn], [source], progress=_both(progress, update), check_convergence=check_convergence)[0]
    folder = folders.check(path, "run", {"scenario": resolved(scn)}, force=force, resume=resume,
                           input_files=[*inputs, measured])
    overlay = None if measured is None else _measured_curves(Path(measured), group)
    _init(arch, threads)
    with _locked(folder, notify), folder.staging(protect=False) as tmp:
        saved = folder.saved(output.CHECKPOINT)
        restore = output.read_checkpoint(saved) if saved else None
        series, trajectory, chunk = None, None, checkpoint_every  # None: the runner's default launch size
        if vtk:
            from .vtk import VtkSeries

            series = VtkSeries(tmp / "vtk")
        if dump:
            from .dump import LammpsDump

            trajectory = LammpsDump(tmp / DUMP_FILE)
        if frames:
            chunk = min(frames.values())
        with _progress(display, 1, scn.name, plan.expected_steps) as update:
            last_frame = {}  # per series ("vtk", "dump"): the step of its last frame

            def due(name, batch):
                """A frame of series ``name`` each time the step passes a multiple of its interval (a paused
                test's launches end off the multiples), at a pause, and the last one. Kept per series, not
                per interval: two series at the same interval each get every frame."""
                every, step = frames[name], int(batch.steps[0])
                before = last_frame.get(name, -1)
                if step == before:
                    return False
                if step // every > before // every or not batch.running[0]:
                    last_frame[name] = step
                    return True
                return False

            def on_chunk(batch):
                if series is not None and due("vtk", batch):
                    series.snapshot(batch)
                if trajectory is not None and due("dump", batch):
                    trajectory.snapshot(batch)
                if checkpoint_every and batch.running.any():
                    folder.keep(output.CHECKPOINT, output.checkpoint_bytes(batch))
                for call in (progress, update):
                    if call is not None:
                        call(batch)

            try:
                result = run_batch([scn], [source], progress=on_chunk, chunk_steps=chunk, restore=restore,
                                   check_convergence=check_convergence)[0]
            except (KeyboardInterrupt, Interrupted):
                if folder.previous and output.CHECKPOINT in folder.previous["files"]:
                    raise Interrupted(message=f"interrupted: the checkpoint in {folder.path}/{output.CHECKPOINT} "
                                              f"is kept; rerun with --resume to continue") from None
                raise
        folder.finishing()
        if series is not None:
            series.close()
        if trajectory is not None:
            trajectory.close()
        doc = output.write_run(tmp, result, scn, plan, plot=plot, measured=overlay)
    return _outcome(folder, result, doc, scn, _unfinished([result], "test"))


def show(scenario, *, overrides: Sequence[str] = ()) -> Outcome:
    """The resolved scenario and its plan, derived without running (``fibre show``): an Outcome whose
    ``result`` is the Plan; a plan that cannot reach its stop rule is its ``problem``."""

    scn, source, _ = _scenario(scenario, overrides)
    plan = plan_of(scn, source, refuse=False)
    problem = None
    try:  # said, as 'fibre run' would, when the test cannot finish or its fibre cannot fit in memory
        refuse_unfinishable(plan, scn, source)
        check_size(scn, source)
    except FibreError as exc:
        problem = exc
    return Outcome(plan, {"scenario": resolved(scn), "derived": plan.as_dict()}, problem=problem, scenario=scn)


def calibrate(scenario, *, overrides: Sequence[str] = (), parameter: str | None = None,
              grid: Sequence | None = None, solve: bool = False, measured_stress=None, measured_elongation=None,
              tolerance: float | None = None, two_targets: bool = False, measured: Path | str | None = None,
              group: str | None = None, population: bool = False, count: int = 150, max_evaluations: int = 150,
              reference: str | None = None, scheduler: str | None = None, out=None, force: bool = False,
              resume: bool = False, arch: str | None = None, threads: int | None = None, display=None, notify=None):
    """A calibration (``fibre calibrate``): the scenario's ``calibrate:`` block with these options over
    it (``grid`` candidates, ``measured_stress``/``measured_elongation``, the targets of a ``measured``
    summary.json of ``fibre measure`` for ``group``), a Calibration; with ``population`` a fit of a
    population of ``count`` fibres to Table 1 (``reference``) or to the summary, a PopulationFit.
    With ``out``: calibration.json, .csv, .png (and ``resume`` from a partial one)."""
    from .calibration import FILE, calibration_doc, from_spec, read_saved, write_calibration, write_partial_calibration

    scn, src, inputs = _scenario(scenario, overrides)
    drawn = scn.distributions()
    if drawn and not population:  # one test a candidate: distributions are a population's (--population)
        raise ScenarioError(src, next(iter(drawn)), "is a distribution: calibrate one fibre, or fit the population "
                                                    "with --population")
    if population:
        return _population_fit(scn, src, inputs, count, max_evaluations, reference, measured, group, out, force,
                               arch, threads, display, notify)
    raw_spec = scn.calibrate.model_dump() if scn.calibrate else {}
    for key, value in (("parameter", parameter), ("tolerance_percent", tolerance)):
        if value is not None:
            raw_spec[key] = value
    targets = dict(raw_spec.get("measured") or {})
    if measured is not None:
        from .lab import load_summary, targets_from_summary

        if group is None:
            raise FibreError("--measured needs --group (e.g. --group unretted)")
        targets.update(targets_from_summary(load_summary(measured), group, str(measured)))
    for option, key, value in (("--measured-stress", "max_stress", measured_stress),
                               ("--measured-elongation", "elongation", measured_elongation)):
        if value is not None:  # text from the command line: it needs its unit
            require_units(value, option, f"calibrate.measured.{key}")
            targets[key] = value
    raw_spec["measured"] = targets
    if two_targets:
        raw_spec["targets"] = "stress_and_elongation"
    spec = validate({**scn.model_dump(), "calibrate": raw_spec}, src).calibrate
    grid = None if grid is None else list(grid)

    def compute(cache):
        with _progress(display, None, f"{scn.name} calibration") as update:
            return from_spec(scn, spec, grid, force_solve=solve, progress=update, source=src, cache=cache,
                             scheduler=scheduler)

    path = _out(out, RESULTS / scn.name, resume, force)
    if path is None:
        _init(arch, threads)
        return compute(None)
    folder = folders.check(path, "calibrate", {"scenario": resolved(scn), "calibrate": spec.model_dump(mode="json"),
                                               "grid": grid, "solve": solve},
                           force=force, resume=resume, input_files=[*inputs, measured])
    _init(arch, threads)
    cal = _resumable(folder, notify, FILE, read_saved, compute, lambda tmp, cal: write_calibration(tmp, cal, scn),
                     lambda tmp, rows: write_partial_calibration(tmp, rows, scn),
                     lambda rows: f"{len(rows)} evaluated candidates", "continue")
    return _outcome(folder, cal, calibration_doc(cal), scn)


def _population_fit(scn, src, inputs, count, max_evaluations, reference, measured, group, out, force, arch, threads,
                    display, notify):
    """``fibre calibrate --population``: see ``calibrate``."""
    from .population import fit_doc, fit_parameters, fit_population, reference_for, table1_curve_targets
    from .population import table1_targets, write_fit

    fit_parameters(scn, src)  # refuses what cannot be fitted before any work
    curve_targets = None

    if measured is not None:
        from .lab import load_summary, population_targets

        if group is None:
            raise FibreError("--measured needs --group (e.g. --group unretted)")
        targets = population_targets(load_summary(measured), group, str(measured))
    else:
        fibre = reference or reference_for(scn.name)
        if fibre not in ("unretted", "retted"):
            raise FibreError(f"{src}: --population needs --reference unretted|retted or --measured SUMMARY --group G")
        targets, curve_targets = table1_targets(fibre), table1_curve_targets(fibre)

    def fit():
        with _progress(display, None, f"{scn.name} population fit") as update:
            return fit_population(scn, targets, count=count, seed=scn.seed, max_evaluations=max_evaluations,
                                  progress=update, curve_targets=curve_targets, source=src)

    def missed(result):  # exit 4: the fit ran, but its population is not Table 1's
        from .errors import Unfinished
        from .population import TARGET_PERCENT, TARGET_POINTS

        if not result.missed:
            return None
        return Unfinished(f"{src}: the population fit missed {len(result.missed)} of its targets (means and SDs within "
                          f"{TARGET_PERCENT:g} %, curve types within {TARGET_POINTS:g} points): "
                          + ", ".join(result.missed))

    path = _out(out, RESULTS / f"{scn.name}-population-fit", force)
    if path is None:
        _init(arch, threads)
        return fit()
    inputs_doc = {"scenario": resolved(scn), "population": {"count": count, "max_evaluations": max_evaluations,
                                                            "targets": targets, "curve_targets": curve_targets}}
    folder = folders.check(path, "calibrate", inputs_doc, force=force, input_files=[*inputs, measured])
    _init(arch, threads)
    with _locked(folder, notify):
        result = fit()
        with folder.staging() as tmp:
            write_fit(tmp, result, scn)
    return _outcome(folder, result, fit_doc(result), scn, missed(result))


def sweep(scenario, *, overrides: Sequence[str] = (), vary: Sequence | None = None, zip_: bool = False,
          outputs: Sequence[str] | None = None, scheduler: str | None = None, out=None, force: bool = False,
          resume: bool = False, max_time=None, arch: str | None = None, threads: int | None = None, display=None,
          notify=None):
    """A parameter sweep (``fibre sweep``): ``vary`` (``"PATH=V1,V2,..."`` texts or (path, values)
    pairs; None: the scenario's ``sweep:`` block), their product or with ``zip_`` their pairing, the
    result keys ``outputs`` fitted; a SweepResult. With ``out``: sweep.csv, sweep.json and the plots
    (and ``resume`` from a partial sweep.json)."""
    from .sweep import (FILE, check_outputs, expand, parse_vary, read_saved, run_sweep, spec_from_scenario,
                        sweep_doc, write_sweep)

    scn, src, inputs = _scenario(scenario, overrides)
    block_vary, block_zip, block_outputs = spec_from_scenario(scn, src)
    pairs = [parse_vary(v) if isinstance(v, str) else tuple(v) for v in vary] if vary else block_vary
    chosen = list(outputs) if outputs else block_outputs
    zip_ = zip_ or block_zip
    points = expand(scn, pairs, zip_, src)  # validates every point before any work
    check_outputs(chosen, src)
    _check_plans(derive_plans([pt.scenario for pt in points], src), max_time, src, threads)
    def compute(done):
        with _progress(display, len(points) - len(done or {}), f"{scn.name} sweep") as update:
            return run_sweep(scn, pairs, zip_, chosen, progress=update, source=src, done=done, scheduler=scheduler)

    def write_partial(tmp, partial):
        kept = {pt.scenario.name for pt in partial.points}
        write_sweep(tmp, partial, scn, missing=[pt.scenario.name for pt in points if pt.scenario.name not in kept])

    path = _out(out, RESULTS / scn.name, resume, force)
    if path is None:
        _init(arch, threads)
        return compute(None)
    paths = [p for p, _ in pairs]
    inputs_doc = {"scenario": resolved(scn), "zip": zip_, "outputs": chosen,
                  "points": [{p: _plain(get_path(pt.scenario, p)) for p in paths} for pt in points]}
    folder = folders.check(path, "sweep", inputs_doc, force=force, resume=resume, input_files=inputs)
    _init(arch, threads)
    sw = _resumable(folder, notify, FILE, read_saved, compute, lambda tmp, sw: write_sweep(tmp, sw, scn), write_partial,
                    lambda partial: f"{len(partial.points)} of {len(points)} points", "complete it")
    return _outcome(folder, sw, sweep_doc(sw), scn, _unfinished(sw.results, "points"))


def population(scenario, *, overrides: Sequence[str] = (), count: int = 1000, seed: int | None = None,
               batch_size: int = 2048, reference: str | None = None, scheduler: str | None = None, out=None,
               force: bool = False, resume: bool = False, max_time=None, arch: str | None = None,
               threads: int | None = None, display=None, notify=None):
    """A population of ``count`` fibres drawn from the scenario's distributions with ``seed`` (None: the
    scenario's), described like Table 1 of ``reference`` (``fibre population``); a Population. With
    ``out``: population.csv, population.json and the figures (and ``resume`` from a partial one)."""
    from .population import BYTES_PER_FIBRE, FILE, draw, population_doc, read_saved, run_population, sources_of
    from .population import write_partial_population
    from .population import write_population

    scn, src, inputs = _scenario(scenario, overrides)
    if reference not in (None, "unretted", "retted"):
        raise FibreError(f"--reference: must be unretted or retted, got {reference!r}")
    seed = scn.seed if seed is None else seed
    if count * BYTES_PER_FIBRE > memory_limit_bytes():  # its drawn fibres and rows, before drawing them
        raise FibreError(f"--count: {count:,} fibres would hold about {count * BYTES_PER_FIBRE / 2**30:.3g} GiB "
                         f"(drawn scenarios and results), more than the {memory_limit_bytes() / 2**30:.3g} GiB "
                         f"this run may use; draw fewer, or several populations with other seeds")
    first = draw(scn, 1, seed, src)[0]  # the work of one drawn fibre, for the estimates of time and memory
    _check_plans(derive_plans(first, sources_of(scn, first, src)[0]), max_time, src, threads, copies=count,
                 at_once=min(count, batch_size))
    def compute(done):
        with _progress(display, count - len(done or {}), f"{scn.name} population") as update:
            return run_population(scn, count, seed, batch_size=batch_size, progress=update, reference=reference,
                                  done=done, scheduler=scheduler, source=src)

    path = _out(out, RESULTS / f"{scn.name}-population", resume, force)
    if path is None:
        _init(arch, threads)
        return compute(None)
    inputs_doc = {"scenario": resolved(scn), "count": count, "seed": seed, "reference": reference}
    folder = folders.check(path, "population", inputs_doc, force=force, resume=resume, input_files=inputs)
    _init(arch, threads)
    pop = _resumable(folder, notify, FILE, read_saved, compute, write_population, write_partial_population,
                     lambda partial: f"{sum(r is not None for r in partial.results)} of {count} fibres", "complete it")
    return _outcome(folder, pop, population_doc(pop), scn, _unfinished(pop.results, "fibres"))


def reproduce(progress: Callable | None = None, *, out=None, force: bool = False, arch: str | None = None,
              threads: int | None = None, display=None, notify=None):
    """The paper's Table 3 and Figure 8 in one batch (``fibre reproduce``): a Reproduction; with ``out``
    (True: results/reproduce) report.md, reproduce.json and the figures, and an Outcome."""
    from .reproduction import reproduce as compute
    from .reproduction import write_reproduction

    path = _out(out, RESULTS / "reproduce", force)
    if path is None:
        _init(arch, threads)
        with _progress(display, 20, "reproduce") as update:
            return compute(progress=_both(progress, update))
    folder = folders.check(path, "reproduce", {}, force=force)
    _init(arch, threads)
    with _locked(folder, notify):
        with _progress(display, 20, "reproduce") as update:
            rep = compute(progress=_both(progress, update))
        with folder.staging() as tmp:
            write_reproduction(tmp, rep)
    return _outcome(folder, rep, rep.as_dict())


def measure(samples: Path | str, curves: Sequence[Path | str] = (), gauge_length=25e-3, density=1480.0,
            alpha: float = 0.05, fmt=None, *, extension_column: str | None = None, load_column: str | None = None,
            delimiter: str | None = None, skip_rows: int = 0, toe_compensation: bool = False, out=None,
            force: bool = False, keep_going: bool = False, notify=None):
    """Table 1 from lab files (``fibre measure``): every sample of the table measured from its curve
    file (read as ``fmt``, a CurveFormat, or as the column options say), a Measurement; with ``out``
    (True: results/measure) samples.csv, summary.json, summary.csv and curves.png, and an Outcome; with
    ``toe_compensation`` each curve's toe is taken off first (``lab.toe_compensated``). A
    sample that could not be measured is the Outcome's ``problem`` (exit 4; the others are written)
    unless ``keep_going``."""
    from .lab import CurveFormat, samples_rows, write_measurement
    from .lab import measure as compute

    gl = _quantity("--gauge-length", gauge_length, "length", "25 mm")
    rho = _quantity("--density", density, "density", "1480 kg/m^3")
    fmt = fmt or CurveFormat(extension_column=extension_column, load_column=load_column, delimiter=delimiter,
                             skip_rows=skip_rows)
    curves = list(curves or [])
    path = _out(out, RESULTS / "measure", force)
    if path is None:
        return compute(samples, curves, gauge_length=gl, density=rho, alpha=alpha, fmt=fmt,
                       toe_compensation=toe_compensation)
    inputs = {"samples": str(samples), "curves": [str(c) for c in curves], "gauge_length_m": gl,
              "density_kg_per_m3": rho, "toe_compensation": toe_compensation,
              "format": [fmt.extension_column, fmt.load_column, fmt.delimiter, fmt.skip_rows]}
    folder = folders.check(path, "measure", inputs, force=force, input_files=[samples, *curves])
    m = compute(samples, curves, gauge_length=gl, density=rho, alpha=alpha, fmt=fmt, toe_compensation=toe_compensation)
    with _locked(folder, notify), folder.staging() as tmp:
        write_measurement(tmp, m)
    cols, rows = samples_rows(m)
    problem = None
    if m.errors and not keep_going:
        problem = Unfinished(f"{samples}: {len(m.errors)} of {len(m.errors) + len(m.samples)} samples could not be "
                             f"measured (listed above; the others are written); --keep-going exits 0 all the same")
    return _outcome(folder, m, {"samples": [dict(zip(cols, r)) for r in rows], **m.summary()}, problem=problem)


def init(path: Path | str | None = None, *, defaults: bool = False, force: bool = False,
         prompt: Callable[[str, str], str] | None = None, refused: Callable[[str], None] | None = None) -> Outcome:
    """Write a scenario file from a few answers (``fibre init``): the fibre type (unretted, retted with
    Table 2's values and Table 3's selected modulus, or custom), its name, sizes, bond values (custom)
    and test. ``prompt(question, default)`` gives each answer (None, or ``defaults``: the defaults);
    an answer that does not validate is told to ``refused(why)`` and asked again (without a prompt: a
    FibreError). ``force`` replaces only a file that ``init`` wrote. The Outcome's ``result`` is the
    file written (``path``, else scenarios/<name>.yaml)."""
    import copy

    import yaml

    ask_user = prompt if not defaults else None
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
            if not written_by_init(target):
                return f"{target}: was not written by fibre init; not replaced (choose another path)"
        return None

    def ask(text: str, default: str, check) -> str:
        """The answer (``default`` without a prompt) once ``check`` finds nothing wrong with it."""
        while True:
            answer = default if ask_user is None else ask_user(text, default).strip()
            why = check(answer)
            if why is None:
                return answer
            if ask_user is None:
                raise FibreError(why)
            if refused is not None:
                refused(why)

    def valid(dotted: str):
        """A check that puts the answer at ``dotted`` (section.key) and validates the whole scenario."""
        def check(answer: str) -> str | None:
            trial = copy.deepcopy(raw)
            *section, key = dotted.split(".")
            (trial[section[0]] if section else trial)[key] = answer
            try:
                require_units(trial, "fibre init")  # typed text: '25' for a length gets the hint '25 mm?'
                validate(trial, "fibre init")
            except ScenarioError as exc:
                return f"{exc.field}: {exc.problem}" if exc.field else exc.problem
            (raw[section[0]] if section else raw)[key] = answer
            return None

        return check

    path = None if path is None else Path(path)
    if path is not None and taken(path):
        raise FibreError(taken(path))  # before any question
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
        raise FibreError(taken(target))
    folders.check_writable(target)
    try:
        atomic_write(target, f"{INIT_MARK} ({kind} fibre)\n" + yaml.safe_dump(raw, sort_keys=False))
    except OSError as exc:
        raise WriteError(f"{target}: cannot be written: {exc.strerror or exc}") from None
    return Outcome(target, files=[str(target)], scenario=scn)


def written_by_init(path: Path) -> bool:
    """Whether ``path`` is a plain file that ``fibre init`` wrote (its first line says so)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return path.is_file() and not path.is_symlink() and fh.readline(200).startswith(INIT_MARK)
    except OSError:
        return False


def animate(scenario, *, overrides: Sequence[str] = (), out: Path | str = Path("results/animation.gif"),
            frames: int = 60, magnify: float = 10.0, force: bool = False, arch: str | None = None,
            threads: int | None = None, display=None) -> Outcome:
    """The test rendered frame by frame into ``out`` (.gif, or .mp4 with ffmpeg), about ``frames``
    frames, displacements magnified ``magnify`` times (``fibre animate``). ``force`` replaces only an
    animation that ``animate`` wrote. The Outcome's ``result`` is the test's Result."""
    from .animate import Frames, written_by_animate
    from .animate import render as render_animation

    scn, source, _ = _scenario(scenario, overrides)
    out = Path(out)
    if out.suffix not in (".gif", ".mp4"):
        raise FibreError(f"{out}: the animation must be a .gif or .mp4 file")
    if out.exists() or out.is_symlink():
        if not force:
            raise FibreError(f"{out}: exists; use --force to replace it (if fibre animate wrote it)")
        if not written_by_animate(out):
            raise FibreError(f"{out}: was not written by fibre animate; not replaced (choose another --out)")
    folders.check_writable(out)
    p = prepare_all([scn], [source])[0]
    _init(arch, threads)
    shots = Frames(pos0=p.specimen.pos.copy())
    with _progress(display, 1, f"{scn.name} animation") as update:
        result = run_batch([scn], [source], progress=_both(shots, update),
                           chunk_steps=max(1, p.plan.expected_steps // frames))[0]
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        render_animation(shots, p.specimen.axis, scn.bond.tensile_strength, out, magnify=magnify)
    except OSError as exc:
        raise WriteError(f"{exc.filename or out}: cannot write the animation: {exc.strerror or exc}") from None
    return Outcome(result, files=[str(out)], scenario=scn, frames=len(shots.positions))


def wait_for_preload() -> None:
    """Wait for a kernel preload the command did not use (its thread is not a daemon)."""
    import sys

    mod = sys.modules.get("taichi_fibre.engine.aot")
    thread = getattr(mod, "_PRELOAD", {}).get("thread") if mod is not None else None
    if thread is not None:
        thread.join()


# ------------------------------------------------------------------ shared by the commands
def _scenario(scenario, overrides) -> tuple[Any, str, list]:
    """The Scenario, the source its messages name and the input files: a Scenario (``overrides`` a dict
    of dotted paths), or a scenario file read with ``overrides`` (``--set`` texts)."""

    if isinstance(scenario, Scenario):
        return (scenario.with_overrides(dict(overrides), scenario.name) if overrides else scenario), scenario.name, []
    return load_scenario(scenario, list(overrides or [])), str(scenario), [scenario]


def _out(out, default: Path, *asks) -> Path | None:
    """The results folder: ``out``; ``default`` for True, or for None when an option in ``asks`` needs
    one; None: nothing is written."""
    if out is None and any(asks):
        out = True
    if out is None or out is False:
        return None
    return default if out is True else Path(out)


def _init(arch: str | None, threads: int | None) -> None:
    """The one Taichi init of a command: the backend asked for (refused if missing); with neither
    ``arch`` nor ``threads`` the current runtime, or the default one."""

    if arch is not None or threads is not None:
        runtime.init(arch="cpu" if arch is None else arch, threads=threads)
    elif runtime.current() is None:
        runtime.init()


@contextmanager
def _locked(folder, notify):
    """Hold the results folder for this command; say what was found there."""
    with folder.locked():
        for note in folder.notices:
            if notify is not None:
                notify(f"{folder.path}: {note}")
        yield folder


def _resumable(folder, notify, file: str, read_saved, compute, write, write_partial, kept, then: str):
    """A study run into its results folder: ``compute(saved)`` from what a resumed folder's ``file`` holds
    (``read_saved``; None when there is nothing to resume), ``write(tmp, result)`` once it is done. On
    Ctrl-C ``write_partial(tmp, partial)`` keeps the finished work, marked partial, and the Interrupted
    raised says what was kept (``kept(partial)``) and that ``--resume`` will ``then``."""
    with _locked(folder, notify):
        saved = folder.saved(file)
        try:
            result = compute(read_saved(saved) if saved else None)
        except Interrupted as exc:
            with folder.staging("partial") as tmp:
                write_partial(tmp, exc.partial)
            raise Interrupted(message=f"interrupted: kept {kept(exc.partial)} in {folder.path}/{file} (partial); "
                                      f"rerun with --resume to {then}") from None
        with folder.staging() as tmp:
            write(tmp, result)
    return result


@contextmanager
def _progress(display, total: int | None, label: str, steps: int | None = None):
    """The progress callback of ``display`` (see the module's doc) for ``total`` fibres (one test of
    ``steps`` expected steps), or None."""
    if display is None:
        yield None
        return
    with (display(total, label) if steps is None else display(total, label, steps=steps)) as update:
        yield update


def _both(*calls):
    """One callback calling each of ``calls`` that is not None (None if none is)."""
    calls = [c for c in calls if c is not None]
    if len(calls) < 2:
        return calls[0] if calls else None

    def call(batch):
        for c in calls:
            c(batch)

    return call


def _outcome(folder, result, doc, scn=None, problem=None) -> Outcome:
    return Outcome(result, doc, folder.path, list(folder.files), [f"{folder.path}: {n}" for n in folder.notices],
                   problem, scn)


def _quantity(option: str, value, kind: str, example: str) -> float:
    """A positive quantity: a number (SI), or a text with its unit (a bare number in a text is refused,
    never assumed)."""

    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            pass
        else:
            raise FibreError(f"{option}: {value!r} has no unit (e.g. '{example}')")
    try:
        si = units.to_si(value, kind) if isinstance(value, str) else float(value)
    except units.UnitError as exc:
        raise FibreError(f"{option}: {exc}") from None
    if not (math.isfinite(si) and si > 0):
        raise FibreError(f"{option}: must be positive, got {value!r}")
    return si


# What the "wrote" line of ``fibre run`` names, in this order (the figures after the scenario), where written.
RUN_NAMED = ("result.json", "curve.csv", "scenario.resolved.yaml", "vtk/balls.pvd", "vtk/bonds.pvd",
             "vtk/contacts.pvd", DUMP_FILE, "dump.contacts.lammpstrj", "dump.bonds.lammpstrj")


def run_named(files: Sequence[str]) -> list[str]:
    """The files of a ``fibre run`` folder (``Outcome.files``) its "wrote" line names: the results,
    the curve figures, the ParaView series (balls, bonds, contacts) and the dumps (balls, contacts, bonds)."""
    figures = [f for f in files if f.startswith("curve.") and f != "curve.csv"]
    named = [*RUN_NAMED[:3], *figures, *RUN_NAMED[3:]]
    return [f for f in named if f in files]


def _check_plans(plans, max_time, source: str, threads: int | None, copies: int = 1, at_once: int = 1) -> None:
    """Refuse, before anything is built, what would run longer than ``max_time`` (None: no limit) or
    not fit in memory, ``at_once`` copies of ``plans`` in one batch."""

    check_memory(at_once * sum(p.n_balls for p in plans), source, "fibre.length",
                 f" ({len(plans) * at_once} fibres in one batch)" if len(plans) * at_once > 1 else "")
    if max_time is not None:
        check_wall_time(plans, _quantity("--max-time", max_time, "time", "24 h"), source, threads, copies=copies)


def _frame_steps(plan, vtk: bool, vtk_every: int | None, dump: bool, dump_every: int | None) -> dict[str, int]:
    """Steps between the frames of --vtk and --dump (they share the kernel launches): about 40 frames
    by default, one option's interval for both when only it is given; two given must divide one another."""
    default = max(1, plan.expected_steps // 40)
    given = vtk_every or dump_every or default
    steps = {"vtk": vtk_every or given, "dump": dump_every or given}
    steps = {k: v for k, v in steps.items() if {"vtk": vtk, "dump": dump}[k]}
    if len(steps) == 2 and max(steps.values()) % min(steps.values()):
        raise FibreError(f"--vtk-every {steps['vtk']} and --dump-every {steps['dump']}: one must be a multiple of "
                         f"the other (the frames are taken between the same kernel launches)")
    return steps


def _measured_curves(samples: Path, group: str | None) -> dict:
    """The curves of a ``fibre measure`` sample table (those of ``group``), to overlay on curve.png."""
    from .lab import measure as measure_samples

    m = measure_samples(samples)
    keep = {r.id for r in m.samples if group is None or r.group == group}
    if not keep:
        raise FibreError(f"{samples}: no measured sample in group {group!r}")
    return {sid: c for sid, c in m.curves.items() if sid in keep}


def _plain(value):
    """A scenario value as plain data (a distribution as its fields)."""
    return value.model_dump(mode="json") if hasattr(value, "model_dump") else value


def _too_fast(row: dict) -> str:
    """Which of a result's quasi-static indicators failed, each with its value and limit."""

    imbalance, kinetic = row.get("quasi_static_max_imbalance"), row.get("kinetic_energy_fraction_at_peak")
    failed = []
    if imbalance is not None and imbalance > IMBALANCE_LIMIT:
        failed.append(f"largest imbalance {imbalance:.3g} over its limit {IMBALANCE_LIMIT:g}")
    if kinetic is not None and kinetic > KINETIC_LIMIT:
        failed.append(f"kinetic energy fraction at peak {kinetic:.3g} over its limit {KINETIC_LIMIT:g}")
    if imbalance is None or kinetic is None:
        failed.append("no loading to measure its balance on")
    return "; ".join(failed) or "its elongation resolved coarser than 1/solver.min_steps (a forced speed-up " \
                                "below solver.min_steps steps, or a break before a scheduled pull's slow stage)"


def _unfinished(results, what: str) -> Exception | None:
    """Exit 4 (3 when one diverged) when a test did not reach its stop rule: its numbers are no result."""

    rows = [r if isinstance(r, dict) else r.as_dict() for r in results]
    fast = [r for r in rows if r.get("quasi_static") is False]
    if fast:
        r = fast[0]
        why = f"ran too fast: {_too_fast(r)} (docs/theory/quasi-static.md)"
        return Unfinished(f"{len(fast)} of {len(results)} {what} {why}: not quasi-static, so the numbers are "
                          f"outside the model's validity")
    loose = [r for r in rows if r.get("converged") is False]
    if loose:
        return Unfinished(f"{len(loose)} of {len(results)} {what} not converged: at half the speed-up the peak force "
                          f"or elongation changed by {loose[0]['convergence_percent']:.3g} % (more than 1 %); "
                          f"raise solver.quasi_static_ratio (a slower pull) and run again")
    bad = [r["status"] for r in rows if r["status"] != "done"]
    if bad:
        text = (f"{len(bad)} of {len(results)} {what} {UNFINISHED.get(bad[0], bad[0])} (status {bad[0]}): "
                f"no derived properties for {'it' if len(results) == 1 else 'them'}")
        return DivergedError(text) if "diverged" in bad else Unfinished(text)
    return None
