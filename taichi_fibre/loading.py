"""The plan of a test: the fibre laid out, its time step, its clock, and its kind's loads.

What is generic lives here: the ball count, the gauge length, the critical
time step, the slowest transit time a quasi-static test must outlast, the
clamp of the first balls (one per strand), the memory and wall-time
estimates. Each test kind (``kinds/``) then sets its loads and stop rule on
the specimen and reports its velocities and expected steps; nothing here
depends on the kind.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from . import kinds, specimen
from .errors import FibreError, ScenarioError
from .scenario import Interface, Scenario, typical
from .units import display
from .specimen import (Specimen, ball_count, bond_properties, build_chain, critical_timesteps, perpendicular,
                       strand_extent, weakest_links)
from .yarn import axial_transit, ball_total


@dataclass(frozen=True)
class Plan:
    """Quantities derived from a scenario before running it (SI units)."""

    kind: str
    n_balls: int
    strands: int
    length_m: float
    gauge_length_m: float
    diameter_m: float
    ball_mass_kg: float
    bond_kn_bar_Pa_per_m: float
    bond_ks_bar_Pa_per_m: float
    bond_axial_stiffness_N_per_m: float
    critical_timestep_s: float
    timestep_s: float
    wave_transit_time_s: float
    pull_velocity_m_per_s: float        # the real (scenario) velocity
    simulated_pull_velocity_m_per_s: float
    speedup: float
    expected_extension_m: float
    expected_steps: int
    record_every: int
    max_steps: int
    ball_steps: int                 # balls x expected steps: the work of the test
    estimated_wall_time_s: float    # at BALL_STEPS_PER_SECOND on one thread
    derived_from_section: bool = False  # time step from a short section (fibre show of a long fibre)
    # A diameter profile (fibre.diameter_profile; None without one): the balls' and bonds' ranges. The
    # rows above then are the lightest ball's mass and the softest bond's (smallest kn_bar A) kn_bar,
    # ks_bar and kn_bar A; diameter_m stays the nominal diameter the stress is computed on.
    ball_diameter_min_m: float | None = None
    ball_diameter_max_m: float | None = None
    ball_mass_max_kg: float | None = None
    bond_axial_stiffness_max_N_per_m: float | None = None
    chain_axial_stiffness_N_per_m: float | None = None  # the strand's bonds in series, 1 / sum(1 / (kn_bar A)_j)
    stages: tuple = ()                  # a scheduled pull's (speed-up, expected steps) per stage; () at one speed
    # what the critical step counts: "bonds only" (the engine stops the fibre if a contact touches, and
    # the runner runs it again) or "bonds and contacts" (specimen.step_contacts)
    critical_timestep_from: str = "bonds and contacts"

    def as_dict(self) -> dict:
        return asdict(self)


# Memory per ball at the peak of a run's set-up: the specimen's arrays, the batch's engine arrays (the
# broad phase's grid and a contact list of one pair per ball) and the set-up's temporaries above them
# (the process's peak resident memory grew by 1.46 kB per ball from 294 k to 1.18 M balls of a straight
# strand, to 1.87 GB), curve records aside. A list that grows (a yarn, a packing) takes 116 B more per pair.
BYTES_PER_BALL = 1500


def memory_limit_bytes() -> int:
    """What one run may plan to use: half the machine's physical memory, and no more than the process's
    address-space limit (``ulimit -v``) or its control group's memory limit leave free."""
    import os
    import resource

    try:
        limit = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (ValueError, OSError, AttributeError):
        limit = 8 * 2**30
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        limit = min(limit, soft - _status_kib("VmSize") * 1024)
    try:
        cgroup = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if cgroup.isdigit():
            limit = min(limit, int(cgroup) - _status_kib("VmRSS") * 1024)
    except OSError:
        pass
    return max(limit, 0)


def _status_kib(key: str) -> int:
    """This process's ``key`` line of /proc/self/status [kiB] (0 where there is none)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def check_memory(balls: int, source: str, field: str, what: str = "") -> None:
    """Refuse, before allocating anything, ``balls`` balls (of one batch) that cannot fit in memory."""
    need = balls * BYTES_PER_BALL
    limit = memory_limit_bytes()
    if balls > 2**31 - 1 or need > limit:
        raise ScenarioError(source, field,
                            f"{balls:.3g} balls{what} would need about {need / 2**30:.3g} GiB, more than the "
                            f"{limit / 2**30:.3g} GiB this run may use (half of this machine's memory, within "
                            f"the process's limits)")


def check_size(scn: Scenario, source: str, memory: bool = True) -> int:
    """Refuse, before allocating anything, a specimen that cannot fit in memory (unless not ``memory``:
    only a section of it is laid out); its balls (all of them: a kind may add some to the scenario's
    fibre, as the crossing's second fibre). A scenario with distributions is a population's, not one test's."""
    drawn = scn.distributions()
    if drawn:
        raise ScenarioError(source, next(iter(drawn)), "is a distribution: run the scenario with 'fibre population'")
    n = ball_count(scn.fibre.length, scn.fibre.diameter) * scn.fibre.strands
    field = "fibre.length"
    if scn.fibre.diameter_profile is not None:  # its balls, estimated from the profile before laying them
        n, field = specimen.profile_ball_estimate(scn), "fibre.diameter_profile"
    if scn.fibre.twist is not None:  # a yarn's strands are helices, longer than the yarn

        n = ball_total(scn)
    n = kinds.get(scn.test.kind).specimen_balls(n)
    if memory:
        check_memory(n, source, field)
    return n


# A bundle's peak force exceeds the quasi-static one (its force at the first break) by about
# t_side / t_test, t_side the sideways transit below (measured on scenarios/bundle_retted.yaml:
# 0.99 and 0.97 t_side / t_test at speed-ups 18485 and 4860, 0.88 and 0.95 with interface bonds
# 4 times stiffer at 18485 and 4621; with a 4 times stiffer bond, whose breaking stress stays,
# 0.72). Its clock is
# BUNDLE_SETTLE times t_side, so that the default quasi_static_ratio keeps that excess to
# BUNDLE_PEAK_EXCESS (and a ratio r to 0.3 / r).
BUNDLE_PEAK_EXCESS = 0.02
DEFAULT_QUASI_STATIC_RATIO = 15.0  # Solver.quasi_static_ratio's default
BUNDLE_SETTLE = 1.0 / (DEFAULT_QUASI_STATIC_RATIO * BUNDLE_PEAK_EXCESS)


def sideways_transit(scn: Scenario, spec: Specimen, n: int) -> float:
    """The transit of a transverse wave along a strand under the tension at which its weakest
    bond breaks [s]: (n-1) D / c_t, c_t = sqrt(T / mu), mu = m / D (sqrt(E_bar / sigma) times the
    axial transit: 8.8 times for the retted bundle)."""
    d = scn.fibre.diameter
    tension = float(weakest_links(scn, spec, n).min()) * spec.bond_prop["area"][0]
    return (n - 1) * d * math.sqrt(spec.mass[0] / d / tension)


def slowest_transit(scn: Scenario, spec: Specimen, n: int, k_axial: float) -> float:
    """The slowest of the fibre's own time scales that a quasi-static pull must outlast [s].

    - The axial wave's transit of a strand, (n-1) sqrt(m / kn_bar A).
    - A bundle: the transit of shear coupling through the interface bonds,
      (n-1) sqrt(m / ks A); and its settling after a strand breaks,
      ``BUNDLE_SETTLE`` (3.3) times the sideways transit (``sideways_transit``):
      the load path is then off the grips' line and the bundle moves sideways as
      a string under the tension at which its weakest strand broke, while the
      grip goes on pulling. The peak force exceeds the quasi-static one by about
      that transit over the test's time (without this clock the retted bundle's
      peak was a dynamic spike: 12.99 N, 8.82 N at a 4x slower pull).
    - A twisted yarn: each strand's axial transit at its stiffness as a helix
      clamped at both ends (``yarn.axial_transit``), slower than a straight
      strand's where the helix straightens by bending.
    - A crimped fibre: the flexural period of one crimp wavelength at zero
      tension, 2 pi / ((2 pi / lambda)^2 sqrt(E_bar I / mu)) (tension only
      shortens it).

    A single straight strand pulled along its axis has no sideways force at all:
    its axial transit is its only time scale. Along a diameter profile its balls and
    bonds differ: the transit is then the sum over the bonds of sqrt(m_j / k_j), m_j
    the mean of bond j's two balls' masses (a string's dx / c with the mass per
    length m_j / L_j and the axial stiffness k_j L_j).
    """
    m = spec.mass[0]
    if scn.fibre.diameter_profile is not None:  # one straight strand of its own balls and bonds
        ends = spec.bonds[: len(spec.radius) - 1]
        m_bond = 0.5 * (spec.mass[ends[:, 0]] + spec.mass[ends[:, 1]])
        return float(np.sqrt(m_bond / spec.bond_prop["kn_area"][: len(ends)]).sum())
    times = [(n - 1) * math.sqrt(m / k_axial)]
    if spec.strands > 1:
        if scn.interface != "none":
            row = bond_properties(scn.interface, spec.radius[0], spec.radius[0], scn.fibre.diameter)
            times.append((n - 1) * math.sqrt(m / row["ks_area"]))
        times.append(BUNDLE_SETTLE * sideways_transit(scn, spec, n))
    if scn.fibre.twist is not None:
        times.append(axial_transit(scn, spec))
    if scn.fibre.crimp is not None:
        ei = scn.bond.modulus * spec.bond_prop["inertia"][0]
        mu = m / scn.fibre.diameter
        times.append(2 * math.pi / ((2 * math.pi / scn.fibre.crimp.wavelength) ** 2 * math.sqrt(ei / mu)))
    return max(times)


# Balls above which a plan is derived from a short section of the fibre before the
# full arrays are built (so a test that cannot finish is refused at once).
SECTION_ABOVE_BALLS = 100_000
# Throughput assumed for the wall-time estimate: one fibre on one thread (the
# unretted fibre measured 10.1 M ball-steps/s on this project's 2-core machine).
BALL_STEPS_PER_SECOND = 1.0e7


def section(scn: Scenario) -> Scenario:
    """A short piece of the fibre with the same balls, bonds and crimp (for a derived time step)."""
    d = scn.fibre.diameter
    keep = 6.0 * d if scn.fibre.crimp is None else max(6.0 * d, 2.0 * scn.fibre.crimp.wavelength)
    return scn.with_overrides({"fibre.length": min(scn.fibre.length, keep)}) if keep < scn.fibre.length else scn


# A bond stretched past its own length is outside the model (linear springs, small strains): a bond whose
# tensile strength over its modulus exceeds this never breaks within it.
MAX_STRAIN = 1.0


def refuse_unfinishable(plan: "Plan", scn: Scenario, source: str) -> None:
    """A test whose plan cannot reach its stop rule, whose bonds break only past the model's range of
    strain (``MAX_STRAIN``), or that its kind cannot run as a valid test, is no test."""
    for name, bond in (("bond", scn.bond), ("interface", scn.interface if isinstance(scn.interface, Interface) else None)):
        if bond is None:
            continue
        strength, modulus = typical(bond.tensile_strength), typical(bond.modulus)
        if strength > MAX_STRAIN * modulus:
            raise ScenarioError(source, f"{name}.tensile_strength",
                                f"{display(strength, 'pressure'):.4g} MPa over {name}.modulus {display(modulus, 'pressure'):.4g} "
                                f"MPa is a strain at break of {100 * strength / modulus:.4g} %: the bonds would stretch past "
                                f"{100 * MAX_STRAIN:g} % of their length before breaking, beyond the linear parallel bond's range")
    solver = scn.solver
    if plan.expected_steps > solver.max_steps:
        raise ScenarioError(source, "solver.max_steps",
                            f"the test needs about {plan.expected_steps:,} steps to reach its stop rule, more than "
                            f"solver.max_steps ({solver.max_steps:,}); raise solver.max_steps or shorten the test")
    kinds.get(plan.kind).refuse(plan, scn, source)


def prepare(scn: Scenario, source: str = "<scenario>", build: bool = True,
            refuse: bool = True, count_contacts: bool | None = None) -> tuple[Specimen, "kinds.Loading", Plan]:
    """Build the specimen, its kind's loading and the plan for one scenario.

    Refuses (ScenarioError) a plan that cannot reach its stop rule within
    ``solver.max_steps`` or that its kind refuses (an explicit speed-up below
    ``solver.min_steps``), unless ``refuse`` is False: ``fibre show`` shows such
    a plan, then refuses. ``build=False`` derives the plan without laying out
    the fibre: the time step then comes from a short section of it (the same
    for a straight uniform strand, whose interior balls all look alike), and
    the specimen returned is that section. A diameter profile is always laid out
    whole (its balls differ along it: no section stands for it); ``check_size``
    has refused one too large for memory.

    The critical step counts the bonds and, where ``specimen.step_contacts`` finds a contact
    that can touch from the start (or ``count_contacts`` is True), the contacts; with the
    bonds only, the engine stops the fibre if a contact touches (``Control.uncounted_contacts``)
    and the runner runs it again with ``count_contacts=True``. A kind that adds balls (a
    crossing) gets the step of the whole specimen.
    """
    laid = lay_out(scn, source, build, count_contacts)
    return plan_laid(laid, critical_timesteps([laid.spec], [scn.solver.damping], [laid.counted])[0], refuse)


def prepare_many(scenarios: Sequence[Scenario], sources: Sequence[str],
                 count_contacts: bool | None = None) -> list[tuple[Specimen, "kinds.Loading", Plan]]:
    """``prepare`` of each scenario (each laid out whole), the critical steps in one pass over all of
    them (``specimen.critical_timesteps``: bitwise each one's alone). A scenario refused is refused as
    ``prepare`` one by one would: the refusals of those before it first."""
    laid, refused = [], None
    for scn, src in zip(scenarios, sources):
        try:
            laid.append(lay_out(scn, src, True, count_contacts))
        except FibreError as exc:  # raised below, after the refusals of the plans before it
            refused = exc
            break
    steps = critical_timesteps([x.spec for x in laid], [x.scenario.solver.damping for x in laid],
                               [x.counted for x in laid])
    planned = [plan_laid(x, dt, True) for x, dt in zip(laid, steps)]
    if refused is not None:
        raise refused
    return planned


@dataclass
class Laid:
    """A scenario's specimen laid out, before its time step and loads (``lay_out``)."""

    scenario: Scenario
    source: str
    spec: Specimen
    build: bool       # the whole fibre (else a section of it)
    n: int            # balls per strand
    gauge: float      # clamp to clamp along the axis [m]
    counted: bool     # whether the time step counts the contacts


def lay_out(scn: Scenario, source: str, build: bool, count_contacts: bool | None) -> Laid:
    """``prepare``'s first half: refusals of the input, the specimen (or a section), and whether its time
    step must count the contacts (``specimen.step_contacts``, unless ``count_contacts`` says)."""
    profiled = scn.fibre.diameter_profile is not None
    build = build or profiled or kinds.get(scn.test.kind).whole
    n_total = check_size(scn, source, memory=build)
    if build and n_total > SECTION_ABOVE_BALLS and not profiled:
        prepare(scn, source, build=False)  # refuses before the full arrays exist
    fold = specimen.crimp_fold(scn) if scn.fibre.crimp is not None else None
    if fold:
        raise ScenarioError(source, "fibre.crimp", fold)
    spec = build_chain(scn if build else section(scn))
    k = spec.strands
    if build:
        n = spec.n_balls // k  # balls per strand
        gauge = float((spec.pos[-1] - spec.pos[k - 1]) @ spec.axis)  # clamp to clamp, along the axis
    else:
        n, gauge = strand_extent(scn, scn.fibre.diameter)
    # the time step: the bonds', and the contacts' where one can touch from the start (step_contacts)
    counted = specimen.step_contacts(spec) if count_contacts is None else bool(count_contacts)
    return Laid(scn, source, spec, build, n, gauge, counted)


def plan_laid(laid: Laid, dt_crit: float, refuse: bool) -> tuple[Specimen, "kinds.Loading", Plan]:
    """``prepare``'s second half: the time step from ``dt_crit``, the kind's loads and the plan."""
    scn, source, spec, build, n, gauge, counted = (laid.scenario, laid.source, laid.spec, laid.build, laid.n,
                                                   laid.gauge, laid.counted)
    d = scn.fibre.diameter
    profiled = scn.fibre.diameter_profile is not None
    k = spec.strands
    k_axial = spec.bond_prop["kn_area"][0]
    solver = scn.solver
    laid_balls = spec.n_balls

    def timestep(dt_crit):
        if solver.timestep == "auto":
            return solver.timestep_safety * dt_crit
        dt = float(solver.timestep)
        if dt > dt_crit:
            raise ScenarioError(source, "solver.timestep",
                                f"{dt:.4g} s is above the critical time step {dt_crit:.4g} s")
        return dt

    def load(spec, dt, dt_crit):
        spec.clamp(slice(0, k))  # the first balls (one per strand), in translation and rotation, for every kind
        setup = kinds.Setup(scenario=scn, specimen=spec, balls_per_strand=n, strands=k, gauge_length=gauge,
                            diameter=d, area=specimen.fibre_area(d, k), timestep=dt, critical_timestep=dt_crit,
                            transit=slowest_transit(scn, spec, n, k_axial), tdir=perpendicular(spec.axis),
                            last=spec.n_balls - 1)
        try:
            return setup, kinds.get(scn.test.kind).load(setup)
        except ValueError as exc:  # a kind that finds its loads impossible says why, naming the field
            raise ScenarioError(source, None, str(exc)) from None

    dt = timestep(dt_crit)
    setup, loading = load(spec, dt, dt_crit)
    if spec.n_balls != laid_balls:  # the kind added balls (a crossing's second fibre): the step of the whole
        counted = counted or specimen.step_contacts(spec)
        whole = critical_timesteps([spec], [solver.damping], [counted])[0]
        if whole < dt_crit:  # shorter: lay the fibre out again and load it at the step of the whole
            dt_crit = whole
            dt = timestep(dt_crit)
            spec = build_chain(scn if build else section(scn))
            setup, loading = load(spec, dt, dt_crit)
    loading = replace(loading, control=replace(loading.control, uncounted_contacts=not counted))
    kn_bar, ks_bar = specimen.bond_stiffness(scn.bond.modulus, d, scn.bond.stiffness_ratio)
    ball_mass, ranges = float(spec.mass[-1]), {}  # a fibre ball (a kind may lay others first: a drum)
    if profiled:  # the lightest ball, the softest bond (which the plan's rows name), and their ranges
        bp = spec.bond_prop
        soft = int(np.argmin(bp["kn_area"]))
        kn_bar, k_axial = float(bp["kn_area"][soft] / bp["area"][soft]), float(bp["kn_area"][soft])
        ks_bar, ball_mass = float(bp["ks_area"][soft] / bp["area"][soft]), float(spec.mass.min())
        ranges = {"ball_diameter_min_m": float(2.0 * spec.radius.min()),
                  "ball_diameter_max_m": float(2.0 * spec.radius.max()), "ball_mass_max_kg": float(spec.mass.max()),
                  "bond_axial_stiffness_max_N_per_m": float(bp["kn_area"].max()),
                  "chain_axial_stiffness_N_per_m": float(1.0 / np.sum(1.0 / bp["kn_area"]))}
    # every ball the engine will advance: the specimen after its kind's loads (which may add balls), or,
    # planned from a section, the whole fibre's balls as the kind's specimen holds them
    balls = spec.n_balls if build else kinds.get(scn.test.kind).specimen_balls(n * k)
    plan = Plan(
        kind=scn.test.kind, n_balls=balls, strands=k, length_m=scn.fibre.length,
        gauge_length_m=gauge, diameter_m=d,
        ball_mass_kg=ball_mass, bond_kn_bar_Pa_per_m=kn_bar, bond_ks_bar_Pa_per_m=ks_bar,
        bond_axial_stiffness_N_per_m=float(k_axial),
        critical_timestep_s=dt_crit, timestep_s=dt, wave_transit_time_s=setup.transit,
        critical_timestep_from="bonds and contacts" if counted else "bonds only",
        pull_velocity_m_per_s=loading.pull_velocity, simulated_pull_velocity_m_per_s=loading.simulated_pull_velocity,
        speedup=loading.speedup, expected_extension_m=loading.expected_extension,
        expected_steps=int(loading.expected_steps), record_every=int(loading.record_every),
        max_steps=int(loading.max_steps),
        ball_steps=int(balls) * int(loading.expected_steps),
        estimated_wall_time_s=int(balls) * int(loading.expected_steps) / BALL_STEPS_PER_SECOND,
        derived_from_section=not build and spec.n_balls != balls, **ranges,
        stages=tuple(loading.stages),
    )
    if refuse:
        refuse_unfinishable(plan, scn, source)
    return spec, loading, plan


def theory(scn: Scenario, plan: Plan) -> dict[str, float]:
    """Closed forms for the chain's own bond stiffnesses (SI units), by the test's kind."""
    return kinds.get(plan.kind).theory(scn, plan)
