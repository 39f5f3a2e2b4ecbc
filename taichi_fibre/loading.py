"""Loading controllers: boundary conditions, quasi-static scheme, stop rules.

A test is a controller around the solver (Yade's UniaxialStrainer,
stopIfDamaged), never code inside it:
- tensile: the first balls (one per strand) fixed, velocity and spin zero;
  the last balls' translation prescribed at the pull velocity along the
  axis, spin free.
- cantilever: first ball clamped, a transverse force on the last ball.
- torsion: first ball clamped, a torque about the axis on the last ball.

Quasi-static scheme (tensile): the grip moves faster than the real
2 mm/min by a speed-up factor S. With ``speedup: auto`` the test is made
to last ``quasi_static_ratio`` times the slowest transit time (see
``slowest_transit``) up to the expected end of the test, and at least
``min_steps`` steps, which bounds the resolution of the elongation to
1/min_steps; the balls start on the steady affine velocity profile
(v_i = v s_i / s_last), so no start-up wave has to die out. The measured
quasi-static indicator is the imbalance |F_pulled - F_fixed| / F_pulled at
peak force.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .engine import layout as L
from .engine.state import Control
from .errors import ScenarioError
from .scenario import Scenario
from .specimen import (Specimen, ball_count, bond_properties, build_chain, critical_timestep, perpendicular,
                       strand_extent)

STOP_CODES = {"first_break": L.STOP_FIRST_BREAK, "target_stress": L.STOP_TARGET_STRESS, "load_drop": L.STOP_LOAD_DROP}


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

    def as_dict(self) -> dict:
        return asdict(self)


# Memory per ball while a run is set up: the specimen's arrays (about 370 B) and the
# batch's engine arrays (about 340 B; measured on a 250 mm fibre), curve records aside.
BYTES_PER_BALL = 700


def memory_limit_bytes() -> int:
    """Half the machine's physical memory: what one run may plan to use."""
    import os

    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def check_size(scn: Scenario, source: str) -> int:
    """Refuse, before allocating anything, a fibre that cannot fit in memory."""
    n = ball_count(scn.fibre.length, scn.fibre.diameter) * scn.fibre.strands
    need = n * BYTES_PER_BALL
    limit = memory_limit_bytes()
    if n > 2**31 - 1 or need > limit:
        raise ScenarioError(source, "fibre.length",
                            f"{n:.3g} balls would need about {need / 2**30:.3g} GiB, more than the "
                            f"{limit / 2**30:.3g} GiB allowed (half of this machine's memory)")
    return n


def slowest_transit(scn: Scenario, spec: Specimen, n: int, k_axial: float) -> float:
    """The slowest of the fibre's own time scales that a quasi-static pull must outlast [s].

    The axial wave's transit of a strand, (n-1) sqrt(m / kn_bar A); for a bundle
    the transit of shear coupling through the interface bonds, (n-1) sqrt(m / ks A);
    for a crimped fibre the flexural period of one crimp wavelength,
    2 pi / ((2 pi / lambda)^2 sqrt(E_bar I / mu)).
    """
    m = spec.mass[0]
    times = [(n - 1) * math.sqrt(m / k_axial)]
    if spec.strands > 1:
        row = bond_properties(scn.interface, spec.radius[0], spec.radius[0], scn.fibre.diameter)
        times.append((n - 1) * math.sqrt(m / row[L.BD_KSA]))
    if scn.fibre.crimp is not None:
        ei = scn.bond.modulus * spec.bond_prop[0, L.BD_INERTIA]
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


def refuse_unfinishable(plan: "Plan", scn: Scenario, source: str) -> None:
    """A test whose plan cannot reach its stop rule, or is too fast to be quasi-static, is no test."""
    solver = scn.solver
    if plan.expected_steps > solver.max_steps:
        raise ScenarioError(source, "solver.max_steps",
                            f"the test needs about {plan.expected_steps:,} steps to reach its stop rule, more than "
                            f"solver.max_steps ({solver.max_steps:,}); raise solver.max_steps or shorten the test")
    if plan.kind == "tensile" and solver.speedup != "auto" and plan.expected_steps < solver.min_steps \
            and not solver.force_speedup:
        raise ScenarioError(source, "solver.speedup",
                            f"{solver.speedup:g} leaves {plan.expected_steps:,} steps to the expected end of the "
                            f"test, fewer than solver.min_steps ({solver.min_steps:,}): too fast to be "
                            f"quasi-static; lower it, or pass --force-speedup to run it anyway")


def prepare(scn: Scenario, source: str = "<scenario>", build: bool = True,
            refuse: bool = True) -> tuple[Specimen, Control, Plan]:
    """Build the specimen, its loading control and the plan for one scenario.

    Refuses (ScenarioError) a plan that cannot reach its stop rule within
    ``solver.max_steps`` or an explicit speed-up below ``solver.min_steps``
    (unless ``refuse`` is False: ``fibre show`` shows such a plan, then refuses).
    ``build=False`` derives the plan without laying out the fibre: the time
    step then comes from a short section of it (the same for a straight
    uniform strand, whose interior balls all look alike), and the specimen
    returned is that section.
    """
    drawn = scn.distributions()
    if drawn:
        raise ScenarioError(source, next(iter(drawn)), "is a distribution: run the scenario with 'fibre population'")
    n_total = check_size(scn, source)
    d = scn.fibre.diameter
    if build and n_total > SECTION_ABOVE_BALLS:
        prepare(scn, source, build=False)  # refuses before the full arrays exist
    spec = build_chain(scn if build else section(scn))
    k = spec.strands
    if build:
        n = spec.n_balls // k  # balls per strand
        gauge = float((spec.pos[-1] - spec.pos[k - 1]) @ spec.axis)  # clamp to clamp, along the axis
    else:
        n, gauge = strand_extent(scn, d)
    area = k * math.pi * d**2 / 4.0
    bp = spec.bond_prop[0]
    k_axial = bp[L.BD_KNA]
    dt_crit = critical_timestep(spec)
    solver = scn.solver
    if solver.timestep == "auto":
        dt = solver.timestep_safety * dt_crit
    else:
        dt = float(solver.timestep)
        if dt > dt_crit:
            raise ScenarioError(source, "solver.timestep",
                                f"{dt:.4g} s is above the critical time step {dt_crit:.4g} s")
    transit = slowest_transit(scn, spec, n, k_axial)
    tdir = perpendicular(spec.axis)
    last = spec.n_balls - 1  # of the specimen laid out (the section with build=False)

    # clamp the first balls (one per strand) in translation and rotation (all test kinds)
    spec.bc[:k] = L.BC_TRANSLATION | L.BC_ROTATION

    kind = scn.test.kind
    if kind == "tensile":
        end_stress = scn.test.target_stress if scn.test.stop == "target_stress" else scn.bond.tensile_strength
        arc = (n - 1) * d  # a crimped strand straightens first
        expected_ext = gauge * end_stress / scn.bond.modulus + (arc - gauge)
        v_real = scn.test.pull_velocity
        if solver.speedup == "auto":
            duration = max(solver.quasi_static_ratio * transit, solver.min_steps * dt)
            speedup = max(1.0, expected_ext / duration / v_real)
        else:
            speedup = float(solver.speedup)
        v_sim = v_real * speedup
        expected_steps = max(1, math.ceil(expected_ext / (v_sim * dt)))
        spec.bc[-k:] = L.BC_TRANSLATION
        spec.ext[-k:, L.EXT_VEL] = v_sim * spec.axis
        if solver.affine_start:
            s = (spec.pos - spec.pos[0]) @ spec.axis
            spec.vel0[:] = np.outer(v_sim * s / s[-1], spec.axis)
            spec.vel0[:k] = 0.0
        record_every = max(1, expected_steps // solver.record_points)
        max_steps = min(solver.max_steps, 4 * expected_steps + 200 * max(1, int(transit / dt)))
        control = Control(dt=dt, damping=solver.damping, stop=STOP_CODES[scn.test.stop], max_steps=max_steps,
                          record_every=record_every, tdir=tdir, target_stress=scn.test.target_stress or 0.0,
                          area=area, load_drop=scn.test.load_drop)
    else:  # cantilever and torsion: single strands (the scenario refuses bundles)
        v_real = v_sim = speedup = 0.0
        expected_ext = 0.0
        if kind == "cantilever":
            spec.ext[last, L.EXT_FORCE] = scn.test.tip_force * tdir
            ei = scn.bond.modulus * bp[L.BD_INERTIA]
            mu = spec.mass[0] / d
            omega = 1.875**2 * math.sqrt(ei / (mu * gauge**4))
            measure = L.MEASURE_TIP
        else:
            spec.ext[last, L.EXT_MOMENT] = scn.test.end_torque * spec.axis
            c = d * math.sqrt(bp[L.BD_KSJ] / spec.inertia[0])
            omega = 0.5 * math.pi * c / gauge
            measure = L.MEASURE_TWIST
        period = 2.0 * math.pi / omega
        record_every = max(1, int(period / dt / 20))
        expected_steps = int(20 * period / dt)
        max_steps = min(solver.max_steps, 10 * expected_steps)  # 200 periods: a damped beam is static long before
        control = Control(dt=dt, damping=solver.damping, stop=L.STOP_STATIC, max_steps=max_steps,
                          record_every=record_every, tdir=tdir, area=area,
                          static_tol=solver.static_tolerance, measure=measure)

    plan = Plan(
        kind=kind, n_balls=n * k, strands=k, length_m=scn.fibre.length, gauge_length_m=gauge, diameter_m=d,
        ball_mass_kg=float(spec.mass[0]),
        bond_kn_bar_Pa_per_m=scn.bond.modulus / d,
        bond_ks_bar_Pa_per_m=scn.bond.modulus / d / scn.bond.stiffness_ratio,
        bond_axial_stiffness_N_per_m=float(k_axial),
        critical_timestep_s=dt_crit, timestep_s=dt, wave_transit_time_s=transit,
        pull_velocity_m_per_s=v_real, simulated_pull_velocity_m_per_s=v_sim, speedup=speedup,
        expected_extension_m=expected_ext, expected_steps=int(expected_steps),
        record_every=int(record_every), max_steps=int(max_steps),
        ball_steps=int(n * k) * int(expected_steps),
        estimated_wall_time_s=int(n * k) * int(expected_steps) / BALL_STEPS_PER_SECOND,
        derived_from_section=not build and spec.n_balls != n * k,
    )
    if refuse:
        refuse_unfinishable(plan, scn, source)
    return spec, control, plan


def theory(scn: Scenario, plan: Plan) -> dict[str, float]:
    """Closed forms for the chain's own bond stiffnesses (SI units).

    tensile: elongation at failure (n-1) D sigma_c / E_bar;
    cantilever: tip deflection F l^3 / (3 E_bar I) + F l / (G A), G = ks_bar L;
    torsion: twist T l / (G J).
    """
    rb = scn.bond.radius_multiplier * plan.diameter_m / 2.0
    area, inertia, polar = math.pi * rb**2, math.pi * rb**4 / 4.0, math.pi * rb**4 / 2.0
    l = plan.gauge_length_m
    shear_modulus = plan.bond_ks_bar_Pa_per_m * plan.diameter_m
    if plan.kind == "tensile":
        return {"elongation_m": l * scn.bond.tensile_strength / scn.bond.modulus}
    if plan.kind == "cantilever":
        f = scn.test.tip_force
        return {"tip_deflection_m": f * l**3 / (3.0 * scn.bond.modulus * inertia) + f * l / (shear_modulus * area)}
    return {"twist_rad": scn.test.end_torque * l / (shear_modulus * polar)}
