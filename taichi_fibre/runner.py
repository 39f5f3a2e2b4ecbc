"""Run scenarios as one batch: plan -> batch -> run (the kinds' controllers between launches) -> results."""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

from . import kinds
from .engine.state import Batch
from .errors import DivergedError, Interrupted
from .loading import SECTION_ABOVE_BALLS, Plan, check_size, prepare, prepare_many, theory
from .results import Result, extract
from .scenario import Scenario
from .engine import runtime
from .errors import FibreError


@dataclass
class Prepared:
    """One scenario ready to run: its plan, its specimen with loads, its kind's loading and theory."""

    scenario: Scenario
    plan: Plan
    specimen: object
    loading: kinds.Loading
    theory: dict

    @property
    def kind(self) -> kinds.TestKind:
        return kinds.get(self.plan.kind)


def prepare_all(scenarios: Sequence[Scenario], sources: Sequence[str] | None = None,
                count_contacts: bool | None = None) -> list[Prepared]:
    sources = sources or [s.name for s in scenarios]
    return [Prepared(scn, plan, spec, loading, theory(scn, plan))
            for scn, (spec, loading, plan) in zip(scenarios, prepare_many(scenarios, sources, count_contacts))]


def plan_of(scn: Scenario, source: str, refuse: bool = True) -> Plan:
    """One scenario's plan: exact (its fibre laid out) up to ``SECTION_ABOVE_BALLS`` balls, derived beyond."""
    # prepare refuses a distribution, and a fibre laid out whole that does not fit in memory
    build = not scn.distributions() and check_size(scn, source, memory=False) <= SECTION_ABOVE_BALLS
    return prepare(scn, source, build=build, refuse=refuse)[2]


def derive_plans(scenarios: Sequence[Scenario], source: str) -> list[Plan]:
    """The plans of these scenarios without laying out their fibres (refusing any that cannot finish)."""
    return [prepare(scn, source, build=False)[2] for scn in scenarios]


def estimated_wall_time_s(plans: Sequence[Plan], threads: int | None = None, copies: int = 1) -> float:
    """The wall time a batch of ``copies`` times these plans should take: fibres run in parallel,
    one thread each."""
    import os

    cores = threads or os.cpu_count() or 1
    times = [p.estimated_wall_time_s for p in plans]
    return max(max(times, default=0.0), copies * sum(times) / cores)


def check_wall_time(plans: Sequence[Plan], max_time_s: float, source: str, threads: int | None = None,
                    copies: int = 1) -> float:
    """Refuse, before any work, a batch (of ``copies`` times ``plans``) estimated to run longer than ``max_time_s``."""

    estimate = estimated_wall_time_s(plans, threads, copies)
    if estimate > max_time_s:
        work = copies * sum(p.ball_steps for p in plans)
        raise FibreError(f"{source}: the run would take about {_duration(estimate)} ({work:.3g} ball-steps), "
                         f"more than --max-time {_duration(max_time_s)}; raise --max-time to run it anyway")
    return estimate


def _duration(seconds: float) -> str:
    for unit, size in (("years", 365.25 * 86400), ("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def build_batch(prepared: Sequence[Prepared]) -> Batch:
    capacity = max(p.kind.record_capacity(p.scenario, p.plan) for p in prepared)
    return Batch([p.specimen for p in prepared], [p.loading.control for p in prepared], record_capacity=capacity)


# check_convergence: a result is converged when halving its pace changes its peak force and its
# elongation by at most this much [%] (about 2 % from the quasi-static limit if the error is
# linear in the pull speed).
CONVERGENCE_LIMIT_PERCENT = 1.0


class ConvergenceWarning(UserWarning):
    """A result that changes by more than CONVERGENCE_LIMIT_PERCENT when its test runs at half the pace."""


class TimestepRerunWarning(UserWarning):
    """A test whose time step left its contacts out, in which a contact touched: run again from the
    start with every contact counted (its result says ``timestep_rerun``)."""


UNCOUNTED = "uncounted_contact"  # the engine's status of a fibre stopped by a contact its step left out


def _run_again_counted(batch: Batch, prepared: list[Prepared], sources: list[str], chunk_steps: int,
                       progress) -> dict[int, tuple[Batch, int, Prepared]]:
    """The fibres of ``batch`` that a contact left out of their time step stopped, run again from the
    start in a batch of their own with every contact counted: fibre -> (batch, its index there, prepared)."""
    import warnings

    again = [f for f in range(len(prepared)) if batch.reading(f).status == UNCOUNTED]
    if not again:
        return {}
    redo = prepare_all([prepared[f].scenario for f in again], [sources[f] for f in again], count_contacts=True)
    second = build_batch(redo)
    for f, p in zip(again, redo):
        warnings.warn(f"{p.scenario.name}: a contact the time step left out (bonds only, critical "
                      f"{prepared[f].plan.critical_timestep_s:.4g} s) touched at step {int(batch.steps[f])}: ran it "
                      f"again from the start with every contact counted (critical {p.plan.critical_timestep_s:.4g} s)",
                      TimestepRerunWarning, stacklevel=3)
    second.run(chunk_steps=chunk_steps, progress=progress,
               on_pause=lambda b, j: redo[j].kind.on_pause(b, j, redo[j]))
    return {f: (second, j, p) for j, (f, p) in enumerate(zip(again, redo))}


# A curve's type and initial modulus need its rise resolved: a test whose records up to its peak are
# fewer than this (it ended long before its plan expected: a crimp broken at its earliest) is run
# again from the start recording every (its steps // solver.record_points) steps, to the same end
# (the records are read, never fed back: the run is the same).
MIN_CURVE_RECORDS = 20


def _run_again_recorded(ran: dict[int, tuple[Batch, int, Prepared]], sources: list[str], chunk_steps: int,
                        progress) -> dict[int, tuple[Batch, int, Prepared]]:
    """Of the fibres ``ran`` (fibre -> where it ran), those whose kind ``resolves_curve`` and that finished
    with fewer than MIN_CURVE_RECORDS records up to their peak, run again in a batch of their own recording
    often enough, with the time step they ran with: fibre -> (batch, index, prepared)."""
    from dataclasses import replace

    sparse = []
    for f, (b, j, p) in ran.items():
        rd = b.reading(j)
        if not (p.kind.resolves_curve and rd.status == "done" and rd.peak_step >= MIN_CURVE_RECORDS):
            continue
        every = max(1, rd.steps // p.scenario.solver.record_points)
        if every < p.plan.record_every and (b.records(j)["step"] <= rd.peak_step).sum() < MIN_CURVE_RECORDS:
            sparse.append((f, every, rd.steps))
    if not sparse:
        return {}
    redo = []
    for f, every, _ in sparse:
        p = ran[f][2]
        q = prepare_all([p.scenario], [sources[f]], count_contacts=p.plan.critical_timestep_from != "bonds only")[0]
        redo.append(replace(q, loading=replace(q.loading, control=replace(q.loading.control, record_every=every)),
                            plan=replace(q.plan, record_every=every)))
    capacity = max(steps // every for _, every, steps in sparse) + 16  # the same end: a record every ``every``
    second = Batch([q.specimen for q in redo], [q.loading.control for q in redo], record_capacity=capacity)
    second.run(chunk_steps=chunk_steps, progress=progress,
               on_pause=lambda b, j: redo[j].kind.on_pause(b, j, redo[j]))
    return {f: (second, j, q) for j, ((f, _, _), q) in enumerate(zip(sparse, redo))}


def _checked(check_convergence, count: int) -> list[int]:
    """The indices of the scenarios whose convergence is checked: all (True), none (False), or those given."""
    if check_convergence is True:
        return list(range(count))
    if not check_convergence:
        return []
    chosen = sorted({int(i) for i in check_convergence})
    if chosen and not 0 <= chosen[0] <= chosen[-1] < count:
        raise ValueError(f"check_convergence indices must be within 0..{count - 1}, got {chosen}")
    return chosen


def convergence(result: Result, slower: Result | None) -> dict:
    """The result keys of a convergence check: the change of the peak force and of the elongation
    between the test and the same test at half the pace, relative to the slower one [%], the
    larger of the two as ``convergence_percent``, and ``converged`` (at most CONVERGENCE_LIMIT_PERCENT)."""
    def change(a, b):
        return 100.0 * abs(a - b) / abs(b) if a is not None and b is not None and b != 0.0 else None

    if slower is None:  # at the real speed already: nothing slower to run
        return {"convergence_percent": 0.0, "convergence_force_percent": 0.0,
                "convergence_elongation_percent": 0.0, "convergence_speedup": result.speedup, "converged": True}
    force = change(result.max_force_N, slower.max_force_N)
    elong = change(result.elongation_mm, slower.elongation_mm)
    worst = None if force is None or elong is None else max(force, elong)
    return {"convergence_percent": worst, "convergence_force_percent": force,
            "convergence_elongation_percent": elong, "convergence_speedup": slower.speedup,
            "converged": worst is not None and worst <= CONVERGENCE_LIMIT_PERCENT}


def run_batch(
    scenarios: Sequence[Scenario],
    sources: Sequence[str] | None = None,
    progress: Callable[[Batch], None] | None = None,
    chunk_steps: int | None = None,
    raise_on_divergence: bool = True,
    restore: dict | None = None,
    check_convergence: bool | Sequence[int] = False,
) -> list[Result]:
    """Run every scenario as one batch; results in the same order.

    The kernel advances ``chunk_steps`` steps per launch (default: 2 000 when
    ``progress`` is called between launches, else 20 000); the numbers do not
    depend on it. ``wall_time_s`` of each result is the wall time of the whole batch.
    ``restore`` continues from a checkpoint (``Batch.state()`` of the same scenarios,
    with the same ``check_convergence``).

    A fibre whose time step counts its bonds only (``Plan.critical_timestep_from``) and in which
    a contact touches is stopped by the engine before the step it would take with it; it is
    run again from the start, with every contact counted, in a second batch of such fibres
    after the first: its result says ``timestep_rerun`` and a ``TimestepRerunWarning`` says why.

    ``check_convergence``: True, or the indices of the scenarios to check (a sample of a
    population, say). Each checked test runs a second time at half its pace (its kind's
    ``slower``: half the speed-up for a pull) in the same batch, and its result gets
    ``convergence_percent`` (the larger relative change of the peak force and the
    elongation), ``convergence_force_percent``, ``convergence_elongation_percent``,
    ``convergence_speedup`` (of the slower run) and ``converged`` (at most
    CONVERGENCE_LIMIT_PERCENT); a result that is not converged also raises a
    ``ConvergenceWarning``. A kind with no pace (static loads) is not checked.
    """
    import warnings

    chunk_steps = chunk_steps or (2_000 if progress is not None else 20_000)

    if runtime.current() is None:
        runtime.init()
    sources = list(sources or [s.name for s in scenarios])
    prepared = prepare_all(scenarios, sources)
    n = len(prepared)
    twins: dict[int, int | None] = {}  # checked scenario -> its slower twin's index in the batch (None: none needed)
    slower = []
    for i in _checked(check_convergence, n):
        p = prepared[i]
        if not p.kind.paced:
            continue
        twin = p.kind.slower(p.scenario, p.plan)
        twins[i] = None if twin is None else n + len(slower)
        if twin is not None:
            slower.append(twin)
    sources += [f"{sources[i]} (half pace)" for i, t in twins.items() if t is not None]
    prepared += prepare_all(slower, sources[n:])
    batch = build_batch(prepared)
    if restore is not None:
        try:
            batch.restore(restore)
        except (ValueError, KeyError) as exc:
            raise FibreError(f"the checkpoint does not fit this scenario ({exc}); use --force to start again") from None
    t0 = time.perf_counter()
    rerun: dict[int, tuple[Batch, int, Prepared]] = {}  # fibres run again with every contact counted
    recorded: dict[int, tuple[Batch, int, Prepared]] = {}  # fibres run again recording more often

    def one(f, p, wall):
        b, j, q = recorded.get(f) or rerun.get(f) or (batch, f, p)
        r = extract(b, j, q, wall)
        if f in rerun:
            r.extra["timestep_rerun"] = True
        return r

    def results_of(done):
        wall = time.perf_counter() - t0
        return [one(f, p, wall) if done[f] else None for f, p in enumerate(prepared)]

    def on_pause(batch, f):  # the fibre's kind turns its test round, or ends it
        prepared[f].kind.on_pause(batch, f, prepared[f])

    try:
        batch.run(chunk_steps=chunk_steps, progress=progress, on_pause=on_pause)
        rerun.update(_run_again_counted(batch, prepared, sources, chunk_steps, progress))
        ran = {f: rerun.get(f, (batch, f, p)) for f, p in enumerate(prepared[:n])}
        recorded.update(_run_again_recorded(ran, sources, chunk_steps, progress))
    except KeyboardInterrupt:
        # kernels return between launches: every fibre that had stopped is complete (not one a
        # contact stopped, nor one run again and stopped by the interrupt)
        done = ~(batch.running | batch.paused)
        for f in range(len(prepared)):
            if batch.reading(f).status == UNCOUNTED:
                b, j, _ = rerun.get(f, (None, None, None))
                done[f] = b is not None and not (b.running[j] or b.paused[j])
        partial = [r if r is None or r.status != "diverged" else None for r in results_of(done)[:n]]
        raise Interrupted(partial) from None
    everything = results_of([True] * len(prepared))
    results = everything[:n]
    if raise_on_divergence:
        for f, (p, r) in enumerate(zip(prepared, everything)):
            if r.status == "diverged":
                b, j, q = recorded.get(f) or rerun.get(f) or (batch, f, p)
                raise DivergedError(diagnose(b, j, q))
    for i, t in twins.items():
        r = results[i]
        r.extra.update(convergence(r, None if t is None else everything[t]))
        if not r.extra["converged"]:
            change = r.extra["convergence_percent"]
            warnings.warn(f"{r.name}: not converged: halving the pace (speed-up {r.speedup:.4g} -> "
                          f"{r.extra['convergence_speedup']:.4g}) changes the peak force or the elongation by "
                          + (f"{change:.3g} %" if change is not None else "an unknown amount (no result)")
                          + f", more than {CONVERGENCE_LIMIT_PERCENT:g} %; pull slower (solver.quasi_static_ratio)",
                          ConvergenceWarning, stacklevel=2)
    return results


def diagnose(batch: Batch, f: int, p: Prepared) -> str:
    step = int(batch.steps[f])
    cause = "the time step override is above what the model tolerates" if p.scenario.solver.timestep != "auto" \
        else "unstable loading or material values"
    return (f"{p.scenario.name}: the run diverged (non-finite force or energy) at step {step} of fibre {f}; "
            f"likely cause: {cause} (dt = {p.plan.timestep_s:.3g} s, critical {p.plan.critical_timestep_s:.3g} s)")


def run(scenario: Scenario, progress: Callable[[Batch], None] | None = None,
        check_convergence: bool = False) -> Result:
    """Run one scenario: a batch of one (of two with ``check_convergence``: see ``run_batch``)."""
    return run_batch([scenario], progress=progress, check_convergence=check_convergence)[0]
