"""The paper's test: the first balls fixed, the last ones pulled along the axis until a stop rule.

Both grips hold their balls in translation and rotation, as a tester's jaws
hold the fibre. Quasi-static scheme: the grip moves faster than the real
2 mm/min by a speed-up factor S, and the balls start on the static velocity
field of that pull (``static_start``: the series-spring profile of each
straight strand, v_i = v sum_{j<i} 1/k_j / sum_j 1/k_j, the affine one for
a uniform chain; a crimp's affine one; a yarn's helices' own), so no
start-up wave has to die out.

- A single straight strand (``grip_schedule``, speed-up auto): its static
  start is exact, the motion of a pulled chain of linear springs at any
  speed, and its first break is known in closed form (``breaking_forces``,
  ``compliances``). The grip runs fast (``solver.schedule_transits`` axial
  transits) to SWITCH_STEPS fast steps' travel short of the expected break, then, the balls put
  on the static profile of the slow speed, slow (travel per step
  ``solver.break_resolution`` of the expected travel) to the break.
- Else (bundles, crimp, yarns, other stop rules) at one speed: with
  ``speedup: auto`` the test lasts ``quasi_static_ratio`` times the slowest
  time scale (``loading.slowest_transit``) up to the expected first break,
  and at least ``min_steps`` steps, which bounds the resolution of the
  elongation to 1/min_steps.

The measured indicators (``quasi_static_measures``): the imbalance
|F_pulled - F_fixed| / F_pulled at peak force and its largest value over the
loading, the kinetic energy at peak over the grip's work, the grip's travel
per step at the break over the elongation, and a verdict.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field

from ..engine.state import Control, Watch
from ..quantities import Number, Pressure, Velocity
from ..units import display
from .base import Loading, Outcome, Setup, TestKind, finite_or_none
from ..errors import ScenarioError
from ..lab import initial_slope, rise_shape
from ..results import _g
from .. import specimen
from ..yarn import softness, static_velocities, travel


def series_profile(spec, v: float) -> np.ndarray:
    """The static velocity field of straight strands pulled at ``v`` along the axis, each a chain
    of springs in series: every bond of a strand carries the same force, so bond j stretches at
    v (1/k_j) / sum_j (1/k_j) and ball i moves at v sum_{j<i} (1/k_j) / sum_j (1/k_j), k_j =
    kn_bar A of the bond (``bond_prop["kn_area"]``). Per strand (ball i k + s, its bonds laid
    strand by strand, as ``build_chain`` lays them); the first ``strands`` balls at rest. For a
    uniform chain it is the affine profile v s_i / s_last."""
    k = spec.strands
    per = spec.n_balls // k - 1
    compliance = 1.0 / np.asarray(spec.bond_prop["kn_area"][: k * per], dtype=np.float64).reshape(k, per)
    along = np.cumsum(compliance, axis=1)
    share = np.zeros((per + 1, k))
    share[1:] = (along / along[:, -1:]).T  # ball i of strand s is row i, column s
    vel = np.outer(v * share.reshape(-1), spec.axis)
    vel[:k] = 0.0
    return vel


def static_start(scn, spec, v: float, pos: np.ndarray | None = None) -> np.ndarray:
    """The balls' velocities at the start of a pull at ``v`` (and at each change of speed): the
    series-spring profile of straight strands (``series_profile``), the affine one of a crimped
    fibre (``affine_profile``, of ``pos``, the balls now: default the specimen's), which straightens
    by bending first and has no closed-form static path. (A yarn: ``yarn.static_velocities``.)"""
    if scn.fibre.crimp is not None:
        return affine_profile(spec.pos if pos is None else pos, spec.axis, v, spec.strands)
    return series_profile(spec, v)


def strand_bonds(spec) -> np.ndarray:
    """(strands, bonds per strand) the axial bonds of each strand, from the fixed end (not a yarn)."""
    k = spec.strands
    per = spec.n_balls // k - 1
    return np.arange(k * per).reshape(k, per)


# The grip speed schedule of a single straight strand: the slow stage takes the last SWITCH_STEPS fast
# steps' travel before the expected break. A break before the switch is a wrong prediction; it shows as
# the fast stage's travel per step at the break, a resolution the verdict refuses when it is coarser
# than 1/min_steps.
SWITCH_STEPS = 2


@dataclass(frozen=True)
class Schedule:
    """A scheduled pull: fast to ``switch`` [m] of grip travel, then slow to the break (SI)."""

    switch: float          # grip travel at which the slow stage starts [m]
    fast: float            # fast stage's grip velocity [m/s]
    slow: float            # slow stage's grip velocity [m/s]
    fast_steps: int
    slow_steps: int        # expected, to the expected break

    @staticmethod
    def of(scn, kind: str, strands: int, travel: float, transit: float, dt: float) -> "Schedule | None":
        """The schedule of a test whose grip's expected travel to its end is ``travel``, or None
        where the pull runs at one speed.

        Scheduled: a tensile test of one straight strand (no crimp, no twist) on its static start
        (``affine_start``) at speed-up auto, stopping at its first break or a target stress: there
        the static start is the exact motion of the pulled chain at any speed (every bond carries the
        same force, no ball accelerates), so the answer does not depend on the fast stage's speed, and
        the expected travel is exact (the weakest bond's force times the strand's compliance). The
        fast stage's length is then no matter of accuracy: it lasts ``schedule_transits`` (2) axial
        transits so that the quasi-static indicators, which open one transit in (before it a wave
        from the grip has not reached the fixed end), watch the force balance over at least one
        transit before the slow stage: a start that is not static (a stiffness the profile does not
        know) shows there. The slow stage takes the last ``SWITCH_STEPS`` fast steps' travel before
        the expected break, the margin m = SWITCH_STEPS / (fast steps + SWITCH_STEPS) of the travel:
        the watch's level (``switch``) is half a fast step short of the fast stage's end, so the fast
        stage ends on its last step whatever the round-off. The slow stage moves ``break_resolution``
        (r) of the expected travel per step: the resolution of the elongation and of the force at the
        break, or less on a strand so long that this would be faster than the pull at one speed
        (``quasi_static_ratio`` transits to the break): the kinetic energy of the static motion at the
        break, (t_transit / t_slow)^2 / 3 of the grip's work, is then what it would be at one speed.
        A short strand's fast stage lasts at least sqrt(SWITCH_STEPS / r) - SWITCH_STEPS steps (140
        at r = 1e-4), where the steps of both stages, fast + m / r, are fewest. One speed where the
        slow stage would be no slower than the fast one or no faster than the real pull, or coarser
        than 1/``min_steps`` (a resolution the verdict refuses, where a pull at one speed meets it)."""
        solver, test = scn.solver, scn.test
        if not (solver.grip_schedule and solver.speedup == "auto" and solver.affine_start and kind == "tensile"
                and strands == 1 and scn.fibre.crimp is None and scn.fibre.twist is None
                and test.stop in ("first_break", "target_stress") and travel > 0.0):
            return None
        fewest = math.ceil(math.sqrt(SWITCH_STEPS / solver.break_resolution)) - SWITCH_STEPS
        fast_steps = max(math.ceil(solver.schedule_transits * transit / dt), fewest)
        step = travel / (fast_steps + SWITCH_STEPS)  # the fast stage's grip travel per step [m]
        # no faster than the pull at one speed (quasi_static_ratio transits to the break): the kinetic energy
        # of the static motion at the break, (t_transit / t_slow)^2 / 3 of the work, stays within its limit
        slow = min(solver.break_resolution * travel / dt, travel / (solver.quasi_static_ratio * transit))
        if not test.pull_velocity <= slow < step / dt or slow * dt > travel / solver.min_steps:
            return None
        return Schedule((fast_steps - 0.5) * step, step / dt, slow, fast_steps,
                        math.ceil(SWITCH_STEPS * step / (slow * dt)))

    @staticmethod
    def of_plan(scn, plan) -> "Schedule | None":
        """The schedule a plan was made with (the same numbers: a resumed run carries on with it)."""
        return Schedule.of(scn, plan.kind, plan.strands, plan.expected_extension_m, plan.wave_transit_time_s,
                           plan.timestep_s)


def affine_profile(pos: np.ndarray, axis: np.ndarray, v: float, k: int) -> np.ndarray:
    """The steady velocity field of a fibre pulled quasi-statically at ``v`` along ``axis``:
    v_i = v s_i / s_last, s the distance from the fixed end along the axis (the first ``k`` balls at rest)."""
    s = (pos - pos[0]) @ axis
    vel = np.outer(v * s / s[-1], axis)
    vel[:k] = 0.0
    return vel


# Quasi-static verdict: a test is quasi_static when (beside a resolution of the elongation of at least
# 1/solver.min_steps: at least min_steps steps at one speed, the travel per step at the break for a
# scheduled pull) its largest force imbalance over the loading and its kinetic energy at peak stay below these.
IMBALANCE_LIMIT = 0.05    # |F_pull - F_fixed| / F_peak over the loading (one axial transit to the first break)
KINETIC_LIMIT = 0.01      # free kinetic energy at peak / the grip's work up to the peak
# A crimped fibre starts on the affine velocity profile, not its static one (which has no closed form):
# the difference rings as an axial wave of force up to about (EA / c) v, its impedance times the grip's
# speed. Pulled to the earliest force F_e at which it can break in CRIMP_TRANSITS axial transits
# (n-1) sqrt(m / k), that is F_e / CRIMP_TRANSITS: half IMBALANCE_LIMIT of any peak beyond F_e.
CRIMP_TRANSITS = 2.0 / IMBALANCE_LIMIT
GRADUAL_LOAD = 0.2        # a curve is gradual when this much of the peak force is still carried after the first break


def grip_kinetic_energy(spec) -> float:
    """The kinetic energy of the prescribed degrees of freedom (the grips) [J]."""
    held_v = spec.fix_translation
    held_w = spec.fix_rotation
    return float(0.5 * (spec.mass[held_v] * (spec.velocity[held_v] ** 2).sum(axis=1)).sum()
                 + 0.5 * (spec.inertia[held_w] * (spec.spin[held_w] ** 2).sum(axis=1)).sum())


def axial_transit(plan) -> float:
    """The time an axial wave takes along one strand, (n - 1) sqrt(m / k) [s]."""
    return (plan.n_balls // plan.strands - 1) * math.sqrt(plan.ball_mass_kg / plan.bond_axial_stiffness_N_per_m)


def news_steps(prepared) -> float:
    """The steps a break's news takes to cross the fibre: its axial transit; a crimp's bending adds
    compliance a^2 / (2 E I) per length to the axial 1 / (E A), so its transit is sqrt(1 + A a^2 / (2 I))
    times as long."""
    scn, plan = prepared.scenario, prepared.plan
    steps = axial_transit(plan) / plan.timestep_s
    if scn.fibre.crimp is not None:
        prop = prepared.specimen.bond_prop
        steps *= math.sqrt(1.0 + prop["area"][0] * scn.fibre.crimp.amplitude**2 / (2.0 * prop["inertia"][0]))
    return steps


def quasi_static_measures(prepared, reading, records) -> dict:
    """How far from quasi-static the loading was (result keys):

    - ``quasi_static_max_imbalance``: the largest |F_pull - F_fixed| over the
      loading, relative to the peak force: the records (and the peak) after one
      axial transit (before it the load has not crossed the fibre) up to the peak
      or the first break, whichever comes first. Relative to the peak, not to
      the force of the moment, so that the slack start of a crimp, where every
      force is small, weighs what it weighs in the curve (a crimp straightened at
      the auto speed-up is out of balance by 10 to 40 % of its small force early
      on, 2 to 4 % of the peak, while its peak and elongation change by less than
      0.7 % at a 4 times slower pull). After a break the forces are out of balance by nature (its news travels),
      so a peak after the first break (``load_drop``) is not in it: its rate
      effect is what ``check_convergence`` measures. Zero for a uniform chain on
      its affine start at any speed (that motion is exactly static); a start-up
      wave or a crimp straightened too fast shows in it.
    - ``kinetic_energy_fraction_at_peak``: the free balls' kinetic energy at the
      record at (or just before) the peak, over the grip's work up to the peak. It
      does not vanish with the affine start: for a chain pulled steadily it is
      (t_transit / t_test)^2 / 3, so it shows a pull too fast for the fibre's
      slowest time scale even where the forces balance.
    - ``resolution_at_break``: the grip's travel over the step of the first break
      (of the stop, for a target stress) over the elongation: the resolution of
      the elongation and of the force there. At one speed 1/steps or so; for a
      scheduled pull (``Schedule``) the slow stage's, ``break_resolution``,
      unless the break came before the slow stage (a wrong prediction): then the
      fast stage's, tens of times coarser.
    - ``quasi_static``: both at most their limits (IMBALANCE_LIMIT, KINETIC_LIMIT)
      and a resolution of at least 1/``solver.min_steps``: for a scheduled pull
      ``resolution_at_break`` at most 1/min_steps, at one speed no forced
      speed-up below ``solver.min_steps`` steps.
    """
    scn, plan = prepared.scenario, prepared.plan
    steps, force, reaction = records["step"], records["force"], records["reaction"]
    peak = reading.peak_force_N or 0.0
    start = axial_transit(plan) / plan.timestep_s
    end = reading.peak_step if reading.break_step is None else min(reading.peak_step, reading.break_step)
    loading = (steps >= start) & (steps <= end)
    imbalances = list(np.abs(force[loading] - reaction[loading]))
    if start <= reading.peak_step <= end:  # the peak itself, between records or not
        imbalances.append(abs(peak - reading.reaction_at_peak_N))
    imbalance = float(max(imbalances)) / peak if imbalances and peak > 0.0 else None
    schedule = Schedule.of_plan(scn, plan)
    kinetic = None
    # a peak within one axial transit after the first break is the break's (the grip pulls on until its
    # news arrives): the kinetic energy there would be the broken bond's release, so it is read at the break.
    news = news_steps(prepared)
    peak_at = reading.peak_step
    if reading.break_step is not None and 0 < reading.peak_step - reading.break_step <= news:
        peak_at = reading.break_step
    at = np.flatnonzero(steps <= peak_at)
    if len(at) and reading.work_at_peak_J > 0.0:  # the grip's own at its speed then (the specimen holds the first)
        grip = grip_kinetic_energy(prepared.specimen) * (grip_speed(schedule, plan, records, steps[at[-1]])
                                                         / plan.simulated_pull_velocity_m_per_s) ** 2
        kinetic = max(float(records["kinetic"][at[-1]] - grip), 0.0) / reading.work_at_peak_J
    resolution = resolution_at_break(schedule, scn, plan, reading, records)
    if schedule is not None:
        coarse = resolution is None or resolution > 1.0 / scn.solver.min_steps
    else:
        coarse = scn.solver.speedup != "auto" and plan.expected_steps < scn.solver.min_steps  # --force-speedup
    verdict = not coarse and imbalance is not None and kinetic is not None \
        and imbalance <= IMBALANCE_LIMIT and kinetic <= KINETIC_LIMIT
    return {"quasi_static_max_imbalance": finite_or_none(imbalance),
            "kinetic_energy_fraction_at_peak": finite_or_none(kinetic),
            "resolution_at_break": finite_or_none(resolution), "quasi_static": bool(verdict)}


def resolution_at_break(schedule: Schedule | None, scn, plan, reading, records) -> float | None:
    """The grip's travel over the step of the first break (or of the end, without one) over the
    elongation at peak; None before any extension. A scheduled pull's stage at that step is read
    from its records: the switch is recorded (its pause), the first record at or past its travel."""
    end = reading.break_step if reading.break_step is not None else reading.steps
    elongation = reading.crossing_extension_m if scn.test.stop == "target_stress" else reading.extension_at_peak_m
    if not elongation > 0.0:
        return None
    return grip_speed(schedule, plan, records, end) * plan.timestep_s / elongation


def grip_speed(schedule: Schedule | None, plan, records, step: int) -> float:
    """The grip's speed over the step that led to ``step`` [m/s]: a scheduled pull's slow stage's once
    its switch (recorded: its pause, the first record at or past its travel) came before ``step``."""
    if schedule is None:
        return plan.simulated_pull_velocity_m_per_s
    past = np.flatnonzero(records["extension"] >= schedule.switch)
    return schedule.slow if len(past) and records["step"][past[0]] < step else schedule.fast


def quasi_static_line(r) -> str:
    """A result's quasi-static measures in one summary line."""

    verdict = {True: "yes", False: "no", None: "-"}[r.extra.get("quasi_static")]
    fraction = r.extra.get("kinetic_energy_fraction_at_peak")
    line = (f"  quasi-static {verdict}: largest imbalance {_g(r.extra.get('quasi_static_max_imbalance'), 2)}, "
            f"kinetic energy {_g(None if fraction is None else 100 * fraction, 2)} % of the work at peak")
    if "convergence_percent" in r.extra:
        line += f"; {_g(r.extra['convergence_percent'], 2)} % change at half the speed-up"
    return line


class Tensile(TestKind):
    name = "tensile"
    title = "tensile test"
    fields = {
        "pull_velocity": (Velocity, Field(2.0e-3 / 60.0, gt=0, description="grip velocity [m/s]")),
        "stop": (Literal["first_break", "target_stress", "load_drop"], Field(
            "first_break", description="first_break (the curve ends at the break), target_stress (at "
                                       "test.target_stress: the paper's calibration mode) or load_drop (when the "
                                       "force falls test.load_drop below its peak once a bond broke)")),
        "target_stress": (Pressure | None, Field(None, gt=0, description="stress that ends a target_stress test [Pa]")),
        "load_drop": (Number, Field(0.1, gt=0, lt=1, description="relative drop from the peak that ends a load_drop test")),
    }
    uses = ("pull_velocity", "stop", "target_stress", "load_drop")
    bundles = True
    extra_keys = ("break_step", "break_time_s", "curve_type", "quasi_static", "quasi_static_max_imbalance",
                  "kinetic_energy_fraction_at_peak", "resolution_at_break", "target_stress_MPa",
                  "theory_elongation_mm")
    plots_curve = True
    paced = True
    resolves_curve = True

    def check(self, test) -> None:
        if test.stop == "target_stress" and test.target_stress is None:
            raise ValueError("stop is target_stress but test.target_stress is not given")
        if test.stop != "target_stress" and test.target_stress is not None:
            raise ValueError(f"target_stress is given but stop is {test.stop!r}; use stop: target_stress")

    # ---- loads -------------------------------------------------------
    @staticmethod
    def _full(setup: Setup) -> bool:
        """Whether the specimen is the whole fibre (not a short section that a derived plan lays)."""
        spec = setup.specimen
        return spec.n_balls // spec.strands == setup.balls_per_strand

    @classmethod
    def _strengths(cls, setup: Setup) -> np.ndarray:
        """(strands, bonds per strand) each bond's tensile strength [Pa] (with Weibull strengths, its own
        draw; from a short section of a Weibull fibre, a derived plan, the expected weakest of the whole
        strand's draws, ``weakest_links``)."""

        scn, spec = setup.scenario, setup.specimen
        bonds = strand_bonds(spec)
        strength = spec.bond_prop["tensile_strength"][bonds]
        if scn.bond.weibull_modulus and not cls._full(setup):
            strength = np.broadcast_to(specimen.weakest_links(scn, spec, setup.balls_per_strand)[:, None], bonds.shape)
        return strength

    @classmethod
    def breaking_forces(cls, setup: Setup) -> np.ndarray:
        """(strands,) each strand's axial force at its first break pulled straight [N]: every bond of a
        strand then carries the same force, so the first to break is the one of the least sigma_j A_j,
        each bond its own tensile strength sigma_j (``_strengths``) and area A_j. (A crimp's bonds bend
        as it straightens: ``earliest_breaking_forces``.)"""
        bonds = strand_bonds(setup.specimen)
        return (cls._strengths(setup) * setup.specimen.bond_prop["area"][bonds]).min(axis=1)

    @classmethod
    def earliest_breaking_forces(cls, setup: Setup) -> np.ndarray:
        """(strands,) the least axial force at which a crimped strand's first bond can fail [N]. Held at
        both grips, the strand's line of action lies within the band of its centre line (clamped ends
        turn no net angle), so no bond's moment exceeds F h, h the band's width (at most twice the amplitude),
        nor its shear force F: bond j fails no sooner than at min(sigma_j / (1/A_j + h R_j / I_j),
        tau_j A_j), R_j, I_j its radius and second moment of area, tau_j its shear strength."""
        spec = setup.specimen
        bonds = strand_bonds(spec)
        prop = spec.bond_prop
        area, radius, inertia = prop["area"][bonds], prop["radius"][bonds], prop["inertia"][bonds]
        centres = spec.pos[: setup.balls_per_strand]  # the first strand's (each is crimped alike)
        across = centres - np.outer(centres @ spec.axis, spec.axis)
        band = float(np.linalg.norm(np.ptp(across, axis=0)))
        tension = cls._strengths(setup) / (1.0 / area + band * radius / inertia)
        return np.minimum(tension, prop["shear_strength"][bonds] * area).min(axis=1)

    @classmethod
    def compliances(cls, setup: Setup) -> np.ndarray:
        """(strands,) each strand's axial compliance sum_j 1/k_j [m/N], k_j = kn_bar A of its bonds
        (springs in series; uniform bonds: exactly (n-1)/k). From a short section: its bonds' mean
        compliance times the whole strand's bonds."""
        k = setup.specimen.bond_prop["kn_area"][strand_bonds(setup.specimen)]
        links = setup.balls_per_strand - 1
        uniform = (k == k[:, :1]).all(axis=1)
        return np.where(uniform, links / k[:, 0], (1.0 / k).mean(axis=1) * links if not cls._full(setup)
                        else (1.0 / k).sum(axis=1))

    @classmethod
    def breaking_stresses(cls, setup: Setup) -> np.ndarray:
        """(strands,) each strand's expected axial stress at its first break [Pa]: ``breaking_forces``
        over the strand's least bond area (a yarn: its strands' weakest bonds, ``weakest_links``)."""

        if setup.scenario.fibre.twist is not None:
            return specimen.weakest_links(setup.scenario, setup.specimen, setup.balls_per_strand)
        return cls.breaking_forces(setup) / setup.specimen.bond_prop["area"][strand_bonds(setup.specimen)].min(axis=1)

    def travel(self, setup: Setup, last: bool = False) -> float:
        """The grip's travel to the test's expected end [m]: to the first break, the first strand's
        force at break times its compliance, min_s F_s C_s (``last``: the last strand's, max_s); to a
        target stress, the force sigma A over the strands' parallel stiffness, F / sum_s (1/C_s). A
        crimped strand straightens first ((n-1) D less the gauge length): its travel is the latest its
        end can come (its bonds bend as it straightens, and may break before: ``earliest_travel``); a
        straight one's balls span the gauge already (a diameter profile's too); a twisted yarn at its
        stiffest (``yarn.travel``)."""
        scn = setup.scenario
        target = scn.test.stop == "target_stress" and not last
        if scn.fibre.twist is not None:  # a twisted yarn (no crimp)

            stress = scn.test.target_stress if target else float(self.breaking_stresses(setup).min())
            return travel(scn, stress, yarn_stress=target)
        compliance = self.compliances(setup)
        if target:
            stretch = scn.test.target_stress * setup.area / float((1.0 / compliance).sum())
        else:
            to_break = self.breaking_forces(setup) * compliance
            stretch = float(to_break.max() if last else to_break.min())
        if scn.fibre.crimp is None:  # straight: the balls' rest lengths span the gauge (equal balls or not)
            return stretch
        arc = (setup.balls_per_strand - 1) * setup.diameter
        return stretch + (arc - setup.gauge_length)

    def earliest_travel(self, setup: Setup) -> float:
        """The least grip travel at which the test can end [m]: ``travel`` of a straight strand, whose end
        is known; a crimped one's bonds bend as it straightens, by as much as its bending stiffness and
        the crimp's shape make them (no closed form), and its force is at most its straight chain's at
        the same travel, F <= u / C (bending only adds compliance): so no sooner than at the least force
        at which a bond can fail (``earliest_breaking_forces``; for a target stress, the target's force
        if less) times its compliance C."""
        if setup.scenario.fibre.crimp is None:
            return self.travel(setup)
        compliance = self.compliances(setup)
        earliest = float((self.earliest_breaking_forces(setup) * compliance).min())
        if setup.scenario.test.stop == "target_stress":
            earliest = min(earliest, setup.scenario.test.target_stress * setup.area / float((1.0 / compliance).sum()))
        return earliest

    def pull(self, setup: Setup, expected_ext: float, travel: float) -> tuple[float, float, float, int]:
        """Pull the last balls (one per strand) along the axis, held in rotation as a grip holds
        them, the balls on their static start (``static_start``): (real velocity, simulated velocity,
        speed-up, expected steps) for a test whose monotone pull at one speed reaches ``expected_ext``
        and whose grip travels ``travel`` in all."""
        scn, dt = setup.scenario, setup.timestep
        solver = scn.solver
        v_real = scn.test.pull_velocity
        if solver.speedup == "auto":
            duration = max(solver.quasi_static_ratio * setup.transit, solver.min_steps * dt)
            if scn.fibre.crimp is not None:  # and its start's axial ringing
                spec = setup.specimen
                axial = (setup.balls_per_strand - 1) * math.sqrt(spec.mass[0] / spec.bond_prop["kn_area"][0])
                duration = max(duration, CRIMP_TRANSITS * axial)
            speedup = max(1.0, expected_ext / duration / v_real)
        else:
            speedup = float(solver.speedup)
        v_sim = v_real * speedup
        self.grip(setup, v_sim)
        return v_real, v_sim, speedup, max(1, math.ceil(travel / (v_sim * dt)))

    @staticmethod
    def grip(setup: Setup, v: float) -> None:
        """Hold the last balls (one per strand) at ``v`` along the axis, and start the balls on the static
        velocity field of that pull (``solver.affine_start``)."""
        scn, spec, k = setup.scenario, setup.specimen, setup.strands
        spec.fix_translation[-k:] = True
        spec.fix_rotation[-k:] = True
        spec.velocity[-k:] = v * spec.axis
        if scn.solver.affine_start and scn.fibre.twist is not None:  # a yarn: its helices' static response

            spec.vel0[:], spec.spin0[:] = static_velocities(scn, spec, v)
        elif scn.solver.affine_start:
            spec.vel0[:] = static_start(scn, spec, v)

    def slower(self, scn, plan):
        """The same pull at half the pace: half the speed-up (at least the real speed), a scheduled
        pull's both stages (its fast stage twice as many steps, its slow stage's travel per step
        halved); None at the real speed already."""
        schedule = Schedule.of_plan(scn, plan)
        if schedule is not None:  # twice the fast steps (whatever set them: transits or the floor), in transits
            transits = 2.0 * schedule.fast_steps * plan.timestep_s / plan.wave_transit_time_s * (1.0 - 1e-12)
            return scn.with_overrides({"solver.schedule_transits": transits,
                                       "solver.break_resolution": scn.solver.break_resolution / 2.0,
                                       "solver.quasi_static_ratio": 2.0 * scn.solver.quasi_static_ratio})
        if plan.speedup <= 1.0:
            return None
        return scn.with_overrides({"solver.speedup": max(1.0, plan.speedup / 2.0)})

    def max_steps(self, setup: Setup, expected_steps: int) -> int:
        if setup.scenario.fibre.twist is not None:  # a yarn may be softer than its pacing assumed

            expected_steps = math.ceil(expected_steps * softness(setup.scenario))
        return min(setup.scenario.solver.max_steps,
                   4 * expected_steps + 200 * max(1, int(setup.transit / setup.timestep)))

    def load(self, setup: Setup) -> Loading:
        scn = setup.scenario
        test = scn.test
        expected_ext = self.travel(setup)  # to the first break (or the target): the quasi-static part
        end = max(expected_ext, self.travel(setup, last=True)) \
            if test.stop == "load_drop" else expected_ext  # a bundle's last strand breaks last
        watch = None
        if test.stop == "target_stress":
            watch = Watch("force", above=True, level=test.target_stress * setup.area)
        elif test.stop == "load_drop":
            watch = Watch("force", above=False, level=1.0 - test.load_drop, relative_to_peak=True)
        schedule = Schedule.of(scn, self.name, setup.strands, end, setup.transit, setup.timestep)
        stages = ()
        if schedule is None:  # at one speed, paced for the earliest end the test can have
            v_real, v_sim, speedup, expected_steps = self.pull(setup, self.earliest_travel(setup), end)
        else:  # fast to the switch, where on_pause slows the grip down
            v_real, v_sim = test.pull_velocity, schedule.fast
            speedup = v_sim / v_real
            self.grip(setup, v_sim)
            expected_steps = schedule.fast_steps + schedule.slow_steps
            watch = Watch("extension", above=True, level=schedule.switch, then="pause")
            stages = ((speedup, schedule.fast_steps), (schedule.slow / v_real, schedule.slow_steps))
        record_every = max(1, expected_steps // scn.solver.record_points)
        max_steps = self.max_steps(setup, expected_steps)
        control = Control(dt=setup.timestep, damping=scn.solver.damping, max_steps=max_steps,
                          record_every=record_every, tdir=setup.tdir, stop_on_break=test.stop != "load_drop",
                          watch=watch)
        return Loading(control, expected_steps, record_every, max_steps, v_real, v_sim, speedup, end, stages)

    def on_pause(self, batch, f: int, prepared) -> None:
        """A scheduled pull at its switch: the grip slows down to the slow stage's speed, every free
        ball is put on the static profile of that speed (positions untouched: for a straight strand
        the exact static path, so no wave is launched), and the test's own stop rule takes over (a
        target stress's watch; the first break). Read from the batch and the plan, so a resumed
        checkpoint carries on."""

        scn, spec, plan = prepared.scenario, prepared.specimen, prepared.plan
        schedule = Schedule.of_plan(scn, plan)
        watch = batch.watch(f)
        if schedule is None or watch is None or watch.quantity != "extension":
            batch.finish(f)
            return
        target = scn.test.target_stress * specimen.fibre_area(plan.diameter_m, plan.strands) \
            if scn.test.stop == "target_stress" else None
        batch.set_watch(f, None if target is None else Watch("force", above=True, level=target))
        batch.set_grip_velocity(f, schedule.slow * spec.axis)
        batch.set_velocities(f, static_start(scn, spec, schedule.slow))
        batch.resume(f)

    def refuse(self, plan, scn, source: str) -> None:
        solver = scn.solver
        if solver.speedup != "auto" and plan.expected_steps < solver.min_steps and not solver.force_speedup:
            raise ScenarioError(source, "solver.speedup",
                                f"{solver.speedup:g} leaves {plan.expected_steps:,} steps to the expected end of the "
                                f"test, fewer than solver.min_steps ({solver.min_steps:,}): too fast to be "
                                f"quasi-static; lower it, or pass --force-speedup to run it anyway")
        if solver.speedup == "auto" and plan.speedup <= 1.0 and Schedule.of_plan(scn, plan) is None \
                and plan.expected_steps < solver.min_steps and not solver.force_speedup:
            raise ScenarioError(source, "test.pull_velocity",
                                f"even at the real pull velocity the test ends after {plan.expected_steps:,} steps (at a "
                                f"grip travel of {display(plan.expected_extension_m, 'length'):.3g} mm), fewer than "
                                f"solver.min_steps ({solver.min_steps:,}): too few to resolve its curve; lower it (its "
                                f"bonds are nearly without strength: see bond.tensile_strength and bond.weibull_modulus), "
                                f"or pass --force-speedup to run it anyway")

    def theory(self, scn, plan) -> dict[str, float]:
        """Elongation at failure of a straight uniform chain: (n-1) D sigma_c / E_bar; along a diameter
        profile, its bonds in series up to the force at which the thinnest breaks, sigma_c A_min / k_chain
        (one tensile strength; for any straight single strand the result gives F_break sum_j 1/k_j of its
        own bonds: ``closed_form_elongation``)."""
        if plan.chain_axial_stiffness_N_per_m is not None:  # a diameter profile

            r_min = plan.ball_diameter_min_m / 2.0
            area_min = specimen.bond_section(scn.bond.radius_multiplier, r_min, r_min).area
            return {"elongation_m": scn.bond.tensile_strength * area_min / plan.chain_axial_stiffness_N_per_m}
        return {"elongation_m": plan.gauge_length_m * scn.bond.tensile_strength / scn.bond.modulus}

    @staticmethod
    def closed_form_elongation(spec) -> float:
        """The grip's travel at the first break of one straight strand: its weakest bond's force
        min_j(sigma_j A_j) times its compliance sum_j 1/k_j (springs in series; (n-1) D sigma_c / E_bar
        for uniform bonds)."""
        prop = spec.bond_prop
        k = prop["kn_area"]
        compliance = len(k) / k[0] if (k == k[0]).all() else float((1.0 / k).sum())
        return float((prop["tensile_strength"] * prop["area"]).min()) * compliance

    def record_capacity(self, scn, plan) -> int:
        if scn.test.stop == "load_drop":
            return super().record_capacity(scn, plan)
        ceiling = plan.max_steps // plan.record_every + 2
        return int(min(ceiling, 1.25 * (plan.expected_steps // plan.record_every) + 16))

    # ---- results -----------------------------------------------------
    def outcome(self, batch, f: int, prepared, reading, records, curve) -> Outcome:
        scn, plan = prepared.scenario, prepared.plan
        extra: dict = {}
        elong = reading.extension_at_peak_m
        status = "done" if reading.status == "done" else reading.status
        if scn.test.stop == "target_stress":
            elong = reading.crossing_extension_m
            extra["target_stress_MPa"] = display(scn.test.target_stress, "pressure")
            if status == "done" and not elong > 0.0:
                status = "broken_before_target"
        rise = records["step"] <= reading.peak_step  # the curve up to the maximum force
        force = records["force"]
        strain, stress = records["extension"] / plan.length_m, force / specimen.fibre_area(plan.diameter_m, plan.strands)
        modulus = initial_slope(strain[rise], stress[rise], force[rise])
        extra["curve_type"] = self.curve_type(batch, f, prepared, reading, records, curve, rise) \
            if len(curve.step) > 2 else None
        extra.update(quasi_static_measures(prepared, reading, records))
        peak = reading.peak_force_N or 0.0
        imbalance = abs(peak - reading.reaction_at_peak_N) / peak if peak > 0 else None
        if scn.fibre.strands == 1 and scn.fibre.crimp is None and scn.fibre.twist is None:  # one straight strand
            extra["theory_elongation_mm"] = display(self.closed_form_elongation(prepared.specimen), "length")
        return Outcome(status=status, elongation_m=float(elong), modulus_Pa=modulus,
                       imbalance=finite_or_none(imbalance) if imbalance is not None else None, extra=extra)

    @staticmethod
    def load_path_survives_first_break(batch, f: int, reading) -> bool | None:
        """Whether the clamps are still joined by intact bonds once every bond broken by the end of
        the first break's step is removed (a test that stops at its first break: every broken bond)."""
        if reading.first_broken_bond is None:
            return None
        k = reading.grip_balls
        if k == 1:
            return False  # a single strand: every bond is on the only load path
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        bonds = batch.bonds(f)
        keep = ~bonds.broken
        n = len(batch.balls(f).pos)
        g = coo_matrix((np.ones(keep.sum()), (bonds.pairs[keep, 0], bonds.pairs[keep, 1])), shape=(n, n))
        _, label = connected_components(g, directed=False)
        return bool(set(label[:k]) & set(label[-k:]))

    @classmethod
    def load_carried_after_first_break(cls, batch, f: int, prepared, reading, records) -> bool | None:
        """For a test that ran on past its first break: whether the fibre still carried at least
        ``GRADUAL_LOAD`` of the peak force once the break's news had crossed it (the slowest
        transit, a crimp's slower axial one if longer: ``news_steps``) after the first break's
        step: something besides the broken strand held the clamps together. A test that ended
        sooner (its load drop seen at the fixed end while the grip still pulled on the
        unloading fibre) is judged by its load path instead (``load_path_survives_first_break``)."""
        if reading.break_step is None:
            return None
        plan = prepared.plan
        after = reading.break_step + max(plan.wave_transit_time_s / plan.timestep_s, news_steps(prepared))
        later = np.flatnonzero(records["step"] >= after)
        if not len(later):
            return cls.load_path_survives_first_break(batch, f, reading)
        return bool(records["force"][later[0]] >= GRADUAL_LOAD * (reading.peak_force_N or 0.0))

    def curve_type(self, batch, f: int, prepared, reading, records, curve, rise: np.ndarray) -> str:
        """The paper's three curve types for a virtual fibre, from what carries load after the first break.

        gradual when something still holds the clamps together after the first
        break: for a test that stopped there, intact bonds joining the clamps once
        every bond broken in that step is removed (strands that all broke in the
        same step leave none); for a test that ran on (``load_drop``), at least
        ``GRADUAL_LOAD`` of the peak force once the break's news crossed the fibre
        (or, if it ended sooner, the load path at its end).
        Else brittle, linear or polynomial by the shape of the rise
        (lab.rise_shape). The load path and the force once the break's
        aftermath reached the grip decide, rather than the first records after
        it: there local damping acts on fragments in motion.
        """

        stopped_at_break = reading.break_step is not None and reading.steps <= reading.break_step
        survives = self.load_path_survives_first_break(batch, f, reading) if stopped_at_break \
            else self.load_carried_after_first_break(batch, f, prepared, reading, records)
        if survives:
            return "gradual"
        return f"{rise_shape(curve.extension_mm[rise], curve.force_N[rise])}-brittle"

    # ---- presentation ------------------------------------------------
    def result_rows(self, r) -> list:
        return [
            ("maximum force [N]", r.max_force_N),
            ("maximum stress [MPa]", r.max_stress_MPa),
            ("elongation at maximum force [mm]", r.elongation_mm),
            ("closed form min(σA) Σ1/k [mm]", r.extra.get("theory_elongation_mm")),
            ("extension at break [mm]", r.extension_at_break_mm),
            ("strain (on fibre length) [%]", r.strain_percent),
            ("work of rupture [mJ]", r.work_of_rupture_mJ),
            ("initial modulus [GPa]", r.modulus_GPa),
            ("initial modulus [cN/tex]", r.modulus_cN_per_tex),
            ("failed bond (0 = at the fixed end)", r.failed_bond),
            ("failure mode", r.failure_mode),
            ("quasi-static imbalance |F_pull-F_fixed|/F", r.quasi_static_imbalance),
            ("largest imbalance over the loading", r.extra.get("quasi_static_max_imbalance")),
            ("kinetic energy / grip work at peak", r.extra.get("kinetic_energy_fraction_at_peak")),
            ("grip travel per step at the break / elongation", r.extra.get("resolution_at_break")),
            ("quasi-static", r.extra.get("quasi_static")),
            *([("change at half the speed-up [%]", r.extra["convergence_percent"])]
              if "convergence_percent" in r.extra else []),
            ("speed-up of the pull", r.speedup),
        ]

    def plan_rows(self, p) -> list:
        stages = [row for i, (speedup, steps) in enumerate(p.stages)
                  for row in ((f"{('fast', 'slow')[i]} stage: speed-up", speedup),
                              (f"{('fast', 'slow')[i]} stage: expected steps", steps))]
        return [
            ("pull velocity [mm/min]", display(p.pull_velocity_m_per_s, "velocity")),
            ("quasi-static speed-up" + (" (fast stage)" if stages else ""), p.speedup),
            ("simulated pull velocity [m/s]", p.simulated_pull_velocity_m_per_s),
            *stages,
            ("expected extension at the end [mm]", display(p.expected_extension_m, "length")),
        ]

    def summary_lines(self, r) -> list[str]:
        failure = "no bond broke" if r.failed_bond is None else \
            f"{r.failure_mode} failure of bond {r.failed_bond} (0 at the fixed end), {r.broken_bonds} broken"
        return [f"  maximum     {_g(r.max_force_N)} N, {_g(r.max_stress_MPa)} MPa",
                f"  elongation  {_g(r.elongation_mm)} mm at maximum force ({_g(r.strain_percent)} % strain); "
                f"extension at break {_g(r.extension_at_break_mm)} mm",
                f"  modulus     {_g(r.modulus_GPa)} GPa ({_g(r.modulus_cN_per_tex)} cN/tex); "
                f"work of rupture {_g(r.work_of_rupture_mJ)} mJ",
                f"  failure     {failure}; curve type {r.extra.get('curve_type') or '-'}",
                quasi_static_line(r)]
