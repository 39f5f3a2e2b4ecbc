"""Run scenarios as one batch: plan -> batch -> run (the kinds' controllers between launches) -> results."""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

from . import kinds
from .engine.state import Batch
from .errors import DivergedError, Interrupted
from .loading import SECTION_ABOVE_BALLS, Plan, check_size, prepare, theory
from .results import Result, extract
from .scenario import Scenario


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


def prepare_all(scenarios: Sequence[Scenario], sources: Sequence[str] | None = None) -> list[Prepared]:
    sources = sources or [s.name for s in scenarios]
    out = []
    for scn, src in zip(scenarios, sources):
        spec, loading, plan = prepare(scn, src)
        out.append(Prepared(scn, plan, spec, loading, theory(scn, plan)))
    return out


def plan_of(scn: Scenario, source: str, refuse: bool = True) -> Plan:
    """One scenario's plan: exact (its fibre laid out) up to ``SECTION_ABOVE_BALLS`` balls, derived beyond."""
    build = not scn.distributions() and check_size(scn, source) <= SECTION_ABOVE_BALLS  # prepare refuses a distribution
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
    from .errors import FibreError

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


def run_batch(
    scenarios: Sequence[Scenario],
    sources: Sequence[str] | None = None,
    progress: Callable[[Batch], None] | None = None,
    chunk_steps: int | None = None,
    raise_on_divergence: bool = True,
    restore: dict | None = None,
) -> list[Result]:
    """Run every scenario as one batch; results in the same order.

    The kernel advances ``chunk_steps`` steps per launch (default: 2 000 when
    ``progress`` is called between launches, else 20 000); the numbers do not
    depend on it. ``wall_time_s`` of each result is the wall time of the whole batch.
    ``restore`` continues from a checkpoint (``Batch.state()`` of the same scenarios).
    """
    chunk_steps = chunk_steps or (2_000 if progress is not None else 20_000)
    from .engine import runtime

    if runtime.current() is None:
        runtime.init()
    prepared = prepare_all(scenarios, sources)
    batch = build_batch(prepared)
    if restore is not None:
        try:
            batch.restore(restore)
        except (ValueError, KeyError) as exc:
            from .errors import FibreError

            raise FibreError(f"the checkpoint does not fit this scenario ({exc}); use --force to start again") from None
    t0 = time.perf_counter()

    def results_of(done):
        wall = time.perf_counter() - t0
        return [extract(batch, f, p, wall) if done[f] else None for f, p in enumerate(prepared)]

    def on_pause(batch, f):  # the fibre's kind turns its test round, or ends it
        prepared[f].kind.on_pause(batch, f, prepared[f])

    try:
        batch.run(chunk_steps=chunk_steps, progress=progress, on_pause=on_pause)
    except KeyboardInterrupt:
        # kernels return between launches: every fibre that had stopped is complete
        partial = [r if r is None or r.status != "diverged" else None
                   for r in results_of(~(batch.running | batch.paused))]
        raise Interrupted(partial) from None
    results = results_of([True] * len(prepared))
    if raise_on_divergence:
        for f, (p, r) in enumerate(zip(prepared, results)):
            if r.status == "diverged":
                raise DivergedError(diagnose(batch, f, p))
    return results


def diagnose(batch: Batch, f: int, p: Prepared) -> str:
    step = int(batch.steps[f])
    cause = "the time step override is above what the model tolerates" if p.scenario.solver.timestep != "auto" \
        else "unstable loading or material values"
    return (f"{p.scenario.name}: the run diverged (non-finite force or energy) at step {step} of fibre {f}; "
            f"likely cause: {cause} (dt = {p.plan.timestep_s:.3g} s, critical {p.plan.critical_timestep_s:.3g} s)")


def run(scenario: Scenario, progress: Callable[[Batch], None] | None = None) -> Result:
    """Run one scenario: a batch of one."""
    return run_batch([scenario], progress=progress)[0]
