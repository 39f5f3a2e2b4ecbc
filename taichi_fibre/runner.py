"""Run scenarios as one batch: prepare, advance, extract."""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

from .engine import layout as L
from .engine.state import Batch
from .errors import DivergedError, Interrupted
from .loading import Plan, prepare, theory
from .results import Result, extract
from .scenario import Scenario


@dataclass
class Prepared:
    scenario: Scenario
    plan: Plan
    specimen: object
    control: object


def prepare_all(scenarios: Sequence[Scenario], sources: Sequence[str] | None = None) -> list[Prepared]:
    sources = sources or [s.name for s in scenarios]
    out = []
    for scn, src in zip(scenarios, sources):
        spec, control, plan = prepare(scn, src)
        out.append(Prepared(scn, plan, spec, control))
    return out


def record_capacity(p: Prepared) -> int:
    """Curve records to allocate: the expected ones with a margin (the kernel keeps the last slot for the end)."""
    plan, scn = p.plan, p.scenario
    ceiling = plan.max_steps // plan.record_every + 2
    if plan.kind == "tensile" and scn.test.stop != "load_drop":
        expected = plan.expected_steps // plan.record_every
        return int(min(ceiling, 1.25 * expected + 16))
    return int(min(ceiling, 5 * scn.solver.record_points + 16))


def build_batch(prepared: Sequence[Prepared]) -> Batch:
    capacity = max(record_capacity(p) for p in prepared)
    return Batch([p.specimen for p in prepared], [p.control for p in prepared], record_capacity=capacity)


def run_batch(
    scenarios: Sequence[Scenario],
    sources: Sequence[str] | None = None,
    progress: Callable[[Batch], None] | None = None,
    chunk_steps: int | None = None,
    raise_on_divergence: bool = True,
) -> list[Result]:
    """Run every scenario as one batch; results in the same order.

    The kernel advances ``chunk_steps`` steps per launch (default: 2 000 when
    ``progress`` is called between launches, else 20 000); the numbers do not
    depend on it. ``wall_time_s`` of each result is the wall time of the whole batch.
    """
    chunk_steps = chunk_steps or (2_000 if progress is not None else 20_000)
    from .engine import runtime

    if runtime.current() is None:
        runtime.init()
    prepared = prepare_all(scenarios, sources)
    batch = build_batch(prepared)
    t0 = time.perf_counter()

    def results_of(done):
        wall = time.perf_counter() - t0
        return [extract(batch, f, p.scenario.name, p.scenario, p.plan, theory(p.scenario, p.plan), wall)
                if done[f] else None for f, p in enumerate(prepared)]

    try:
        batch.run(chunk_steps=chunk_steps, progress=progress)
    except KeyboardInterrupt:
        # kernels return between launches: every fibre that had stopped is complete
        partial = [r if r is None or r.status != "diverged" else None for r in results_of(~batch.running)]
        raise Interrupted(partial) from None
    results = results_of([True] * len(prepared))
    if raise_on_divergence:
        for f, (p, r) in enumerate(zip(prepared, results)):
            if r.status == "diverged":
                raise DivergedError(diagnose(batch, f, p))
    return results


def diagnose(batch: Batch, f: int, p: Prepared) -> str:
    step = int(batch.fi[f, L.FI_STEP])
    cause = "the time step override is above what the model tolerates" if p.scenario.solver.timestep != "auto" \
        else "unstable loading or material values"
    return (f"{p.scenario.name}: the run diverged (non-finite force or energy) at step {step} of fibre {f}; "
            f"likely cause: {cause} (dt = {p.plan.timestep_s:.3g} s, critical {p.plan.critical_timestep_s:.3g} s)")


def run(scenario: Scenario, progress: Callable[[Batch], None] | None = None) -> Result:
    """Run one scenario: a batch of one."""
    return run_batch([scenario], progress=progress)[0]
