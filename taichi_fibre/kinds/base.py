"""What a test kind is: its ``test:`` fields, its loads and stop rule, its theory and its results.

A kind is a controller around the solver (Yade's UniaxialStrainer,
stopIfDamaged), never code inside it: it sets the specimen's boundary
conditions and loads, picks the engine's generic stop rules
(``engine.state.Control``: first break, a watched grip quantity crossing a
level, a static measure) and, where a test changes course (a cyclic test
turning round), acts between kernel launches on the fibres its watch paused.
It then reads the engine's named readings into the result.

Everything that depends on the kind lives in its module here; the rest of
the code asks ``kinds.get(name)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..engine.state import Control


@dataclass(frozen=True)
class Setup:
    """What every kind starts from: the fibre laid out, its time step and its slowest time scale (SI)."""

    scenario: Any
    specimen: Any            # specimen.Specimen (a short section of the fibre when only planning)
    balls_per_strand: int
    strands: int
    gauge_length: float      # clamp to clamp along the axis [m]
    diameter: float
    area: float              # the fibre's cross-section [m^2]
    timestep: float
    critical_timestep: float
    transit: float           # the slowest transit time a quasi-static test must outlast [s]
    tdir: np.ndarray         # the transverse direction of tip deflections
    last: int                # the last ball of the specimen laid out


@dataclass(frozen=True)
class Loading:
    """A kind's loads, as the plan reports them, and the engine control that applies them."""

    control: Control
    expected_steps: int
    record_every: int
    max_steps: int
    pull_velocity: float = 0.0            # the real grip velocity [m/s]
    simulated_pull_velocity: float = 0.0  # the grip velocity simulated [m/s]
    speedup: float = 0.0
    expected_extension: float = 0.0       # the grip's travel to the expected end [m]
    stages: tuple = ()                    # a scheduled pull's stages: ((speed-up, expected steps), ...)


@dataclass
class Outcome:
    """What a kind reads from a finished fibre, beside what every test reports."""

    status: str                           # "done", or one of results.UNFINISHED
    elongation_m: float                   # the extension reported as the elongation
    modulus_Pa: float | None = None
    imbalance: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def finite_or_none(x: float | None) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


class TestKind:
    """The interface of a test kind; subclasses in this package, registered in ``kinds.KINDS``."""

    name: ClassVar[str]
    title: ClassVar[str]                  # "tensile test"
    # the fields this kind adds to the scenario's test: block: name -> (annotation, pydantic Field)
    fields: ClassVar[dict[str, tuple]] = {}
    uses: ClassVar[tuple[str, ...]] = ()  # every test: field it reads (its own and shared ones)
    bundles: ClassVar[bool] = False       # supports fibre.strands > 1
    extra_keys: ClassVar[tuple[str, ...]] = ()  # the keys it adds to a result
    # the tensile measures of a result (results.DERIVED) this kind reports: None, all of them; the
    # others are None in its results (a friction test has no maximum stress, no elongation)
    measures: ClassVar[tuple[str, ...] | None] = None
    plots_curve: ClassVar[bool] = False   # a curve worth a figure (curve.png) ...
    figure: ClassVar[str] = "load_extension"  # ... drawn by this figure of ``plots.RUN_FIGURES``
    paced: ClassVar[bool] = False         # loaded at a pace (a speed-up) that ``slower`` can halve
    whole: ClassVar[bool] = False         # its loads need the whole fibre laid out (never a section of it)
    # its curve's records up to the peak make its results (type, modulus): a test that ended long before its
    # plan expected, with too few of them, is run again recording more often (``runner``)
    resolves_curve: ClassVar[bool] = False

    def specimen_balls(self, fibre_balls: int) -> int:
        """The balls this kind's specimen has for a scenario fibre of ``fibre_balls`` balls (a kind
        whose ``load`` adds balls, as the crossing's second fibre, says so here): what the plan
        counts, its memory check and its work estimate."""
        return fibre_balls

    def check(self, test) -> None:
        """Raise ValueError when the test: block is incomplete or inconsistent for this kind."""

    def load(self, setup: Setup) -> Loading:
        """Set the specimen's loads (its first balls are clamped already) and return the control."""
        raise NotImplementedError

    def refuse(self, plan, scn, source: str) -> None:
        """Raise ScenarioError for a plan this kind cannot run as a valid test."""

    def theory(self, scn, plan) -> dict[str, float]:
        """Closed forms for this test of the chain's own bond stiffnesses (SI)."""
        return {}

    def slower(self, scn, plan):
        """The same test at half the pace (``runner.run_batch(check_convergence=...)``), or None when
        this kind has no pace to halve (static loads)."""
        return None

    def record_capacity(self, scn, plan) -> int:
        ceiling = plan.max_steps // plan.record_every + 2
        return int(min(ceiling, 5 * scn.solver.record_points + 16))

    def on_pause(self, batch, f: int, prepared) -> None:
        """Fibre ``f`` was paused by its watch: resume it with new loads, or finish it."""
        batch.finish(f)

    def outcome(self, batch, f: int, prepared, reading, records, curve) -> Outcome:
        """``reading``: batch.reading(f); ``records``: batch.records(f) (SI); ``curve``: the Curve."""
        raise NotImplementedError

    def result_rows(self, r) -> list[tuple[str, Any]]:
        """(label with unit, value) rows of a result's table, between the fibre and the run."""
        return []

    def plan_rows(self, p) -> list[tuple[str, Any]]:
        """(label with unit, value) rows this kind adds to ``fibre show``."""
        return []

    def summary_lines(self, r) -> list[str]:
        """Lines of a result's repr, between the fibre and the run."""
        return []

    def sweep_theory(self, scn, path: str, output: str, values) -> list[tuple[str, Any, list[float]]]:
        """Closed-form curves (label, parameter values [SI], output values) a sweep of ``path`` draws
        beside its points of ``output``."""
        return []
