"""Beam tests of a single strand: the first ball clamped, a load on the last one.

- cantilever: a transverse force at the free end (along the fixed direction
  ``tdir``, perpendicular to the axis); measures the tip deflection.
- torsion: a torque about the axis at the free end; measures the twist.

Loads (``test.load``):

- ``static``: the load rises linearly from zero to ``tip_force`` /
  ``end_torque`` over ``solver.ramp_periods`` times the beam's slowest
  period (an upper bound of it, below), then holds until the measure is at
  rest (it changes by less than ``solver.static_tolerance``, relative, over
  three records running).
- ``ramp_to_failure``: the load rises at the rate that reaches the expected
  failure load (of the specimen's own strengths, small deflections) in that
  time, and on, until the first bond breaks; the result is the load then.

Quasi-static criterion. For a linear system loaded by a ramp from rest, each
mode's dynamic part is at most 1/(omega t) of its static response at time t
(undamped), and after a ramp of duration T_r the free vibration left is at
most 2/(omega T_r) of the static response. With the ramp lasting N periods
of the slowest mode, the dynamic part is at most 1/(2 pi N) at the end of the
ramp and 1/(pi N) after it (0.8 % and 1.6 % for N = 20, undamped; local
damping removes most of that). The slowest period is bounded from above by
Dunkerley's formula, T1^2 <= 4 pi^2 sum_i (m_i c_ii + I_i c^theta_ii), from the
chain's exact flexibilities c_ii (the deflection of ball i under a unit force
on it) and c^theta_ii (its rotation under a unit moment): within 2 % of the
continuum's first bending period for a long chain, and above it always.

Stop rules (``test.stop``): ``first_break`` ends the run at the first broken
bond (a static load that breaks the beam has no static measure: status
``broken``); ``at_rest`` runs on past a break for ``AFTER_BREAK_PERIODS`` of
those periods (the aftermath, for a figure or an animation; the status is
``broken`` all the same). A fragment whose free end flies a hundred fibre
lengths off, in whatever direction, ends the run too (the engine's rule).
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from ..engine.state import Control
from ..quantities import Force, Torque
from ..units import display
from .base import Loading, Outcome, Setup, TestKind
from ..results import _g
from .. import specimen

RECORDS_PER_PERIOD = 20    # curve records per (bounded) slowest period
SETTLE_PERIODS = 20        # a static load is expected at rest within this many periods after its ramp
CAP_FACTOR = 10            # ... and capped at this many times that
FAILURE_CAP = 4            # a ramp to failure is capped when the load reaches 4 x the expected failure load
AFTER_BREAK_PERIODS = 10   # stop: at_rest runs on this many periods past the first break
LARGE_DEFLECTION = 0.05    # tip deflection / length above which small-deflection theory is not reported


def cantilever_compliance(bonds, spacing: float, kn_inertia: float, ks_area: float):
    """Tip deflection per unit tip force of a straight chain of ``bonds`` bonds [m/N] (exact, small
    deflections; ``bonds`` may be an array).

    The chain: balls 0..m spaced L, ball 0 clamped, the force P on ball m's centre, bond k between
    balls k and k+1 with its contact point midway, bending stiffness kn_bar I [N m/rad] and shear
    stiffness ks_bar A [N/m]. Statics give every bond the shear force P and bond k the moment
    P a_k, a_k = (m - k - 1/2) L (its contact point to the load); so the balls' rotations step by
    theta_{k+1} - theta_k = P a_k / (kn_bar I) and the deflections by
    u_{k+1} - u_k = (theta_k + theta_{k+1}) L / 2 + P / (ks_bar A). Summed:

        u_m / P = m (4 m^2 - 1) L^2 / (12 kn_bar I) + m / (ks_bar A)

    which with kn_bar I = E_bar I / L and ks_bar A = G A / L, G = ks_bar L, is the continuum's
    l^3/(3 E I) + l/(G A) less l L^2 / (12 E I) (l = m L): 1/(4 m^2) of the bending part.
    """
    m = np.asarray(bonds, dtype=float)
    return m * (4.0 * m**2 - 1.0) * spacing**2 / (12.0 * kn_inertia) + m / ks_area


def cantilever_shape(bonds: int, spacing: float, kn_inertia: float, ks_area: float) -> tuple[np.ndarray, np.ndarray]:
    """The static response of that chain to a unit tip force: each ball's deflection [m/N] and
    rotation [rad/N] (balls 0..m; ``cantilever_compliance`` is the last deflection)."""
    j = np.arange(bonds + 1, dtype=float)
    theta = spacing / kn_inertia * j * (2.0 * bonds - j) / 2.0
    steps = (theta[:-1] + theta[1:]) * spacing / 2.0 + 1.0 / ks_area
    return np.concatenate([[0.0], np.cumsum(steps)]), theta


def bending_period_bound(bonds: int, spacing: float, kn_inertia: float, ks_area: float, mass: float,
                         inertia: float) -> float:
    """Dunkerley's upper bound of a cantilever chain's first bending period [s], over the bending
    plane's degrees of freedom: T1^2 <= 4 pi^2 sum_i (m c_ii + I_ball c^theta_ii), ball i's deflection
    under a unit force on it being the tip compliance of a chain of i bonds, its rotation under a
    unit moment i / (kn_bar I)."""
    i = np.arange(1, bonds + 1)
    flex = mass * cantilever_compliance(i, spacing, kn_inertia, ks_area).sum() + inertia * (i / kn_inertia).sum()
    return 2.0 * math.pi * math.sqrt(flex)


def twist_period_bound(bonds: int, ks_polar: float, inertia: float) -> float:
    """Dunkerley's upper bound of the chain's first torsion period [s]: ball i twists i / (ks_bar J)
    under a unit torque on it, so T1^2 <= 4 pi^2 I_ball m (m + 1) / (2 ks_bar J)."""
    return 2.0 * math.pi * math.sqrt(inertia * bonds * (bonds + 1) / (2.0 * ks_polar))


class Beam(TestKind):
    measure: str       # "tip" or "twist": what the static rule watches and the result reports
    load_field: str    # "tip_force" or "end_torque"
    quantity: str      # the load's display quantity: "force" or "torque"
    failure_key: str   # the result key of the failure load
    example: str
    bundles = False

    # ---- the beam's mechanics (subclasses) ----------------------------
    def period_bound(self, setup: Setup) -> float:
        """An upper bound of the slowest period the load excites [s] (Dunkerley)."""
        raise NotImplementedError

    def expected_failure(self, setup: Setup) -> float:
        """The load at which the first bond breaks, for the specimen's own strengths (small deflections)."""
        raise NotImplementedError

    def direction(self, setup: Setup) -> np.ndarray:
        raise NotImplementedError

    def set_rate(self, setup: Setup, rate: np.ndarray) -> None:
        raise NotImplementedError

    def start(self, setup: Setup, rate: float) -> None:
        """Start the balls on the rate of the static response to the ramp (``rate`` [SI/s]), so that
        a linear chain follows its static response from the first step, with no transient."""
        raise NotImplementedError

    def ramp(self, setup: Setup, rate: float) -> None:
        """The load rises at ``rate`` (its magnitude per second, along the kind's direction)."""
        self.set_rate(setup, rate * self.direction(setup))
        if setup.scenario.solver.affine_start:
            self.start(setup, rate)

    # ---- scenario checks ----------------------------------------------
    def check(self, test) -> None:
        given = getattr(test, self.load_field)
        if test.load == "static" and not given:
            raise ValueError(f"a {self.title} with test.load: static needs a non-zero test.{self.load_field} "
                             f"(e.g. '{self.example}'), the load its ramp rises to")
        if test.load == "ramp_to_failure":
            if given is not None:
                raise ValueError(f"test.{self.load_field} is given but test.load is ramp_to_failure, which "
                                 f"finds the failure load itself; remove test.{self.load_field}, or use load: static")
            if test.stop != "first_break":
                raise ValueError(f"a ramp_to_failure test ends at the first break, its result; "
                                 f"use stop: first_break, not {test.stop!r}")

    # ---- loads -------------------------------------------------------
    def load(self, setup: Setup) -> Loading:
        scn, dt = setup.scenario, setup.timestep
        test, solver = scn.test, scn.solver
        period = self.period_bound(setup)
        steps_per_period = period / dt
        ramp_steps = max(1, math.ceil(solver.ramp_periods * steps_per_period))
        record_every = max(1, int(steps_per_period / RECORDS_PER_PERIOD))
        after_break = 0 if test.stop == "first_break" else math.ceil(AFTER_BREAK_PERIODS * steps_per_period)
        ramp_time = ramp_steps * dt
        if test.load == "static":
            self.ramp(setup, getattr(test, self.load_field) / ramp_time)
            settle = math.ceil(SETTLE_PERIODS * steps_per_period)
            expected_steps = ramp_steps + settle
            max_steps = min(solver.max_steps, ramp_steps + CAP_FACTOR * settle + after_break)
            control = Control(dt=dt, damping=solver.damping, max_steps=max_steps, record_every=record_every,
                              tdir=setup.tdir, stop_on_break=True, after_break=after_break, static=self.measure,
                              static_tol=solver.static_tolerance, energy_check=False, ramp_steps=ramp_steps,
                              damping_from=ramp_steps if solver.affine_start else 0)
        else:
            self.ramp(setup, self.expected_failure(setup) / ramp_time)
            expected_steps = ramp_steps
            max_steps = min(solver.max_steps, FAILURE_CAP * ramp_steps)
            control = Control(dt=dt, damping=solver.damping, max_steps=max_steps, record_every=record_every,
                              tdir=setup.tdir, stop_on_break=True, energy_check=False,
                              damping_from=max_steps if solver.affine_start else 0)
        return Loading(control, expected_steps, record_every, max_steps)

    def record_capacity(self, scn, plan) -> int:
        ceiling = plan.max_steps // plan.record_every + 2
        return int(min(ceiling, 2 * (plan.expected_steps // plan.record_every) + 16))

    def applied(self, prepared, step: int) -> float:
        """The load's magnitude applied at ``step`` (SI): rate x time, up to the ramp's end."""
        spec, control = prepared.specimen, prepared.loading.control
        rate = self.rate_of(spec)
        held = step if control.ramp_steps is None else min(step, control.ramp_steps)
        return float(np.linalg.norm(rate) * held * control.dt)

    def rate_of(self, spec) -> np.ndarray:
        raise NotImplementedError

    def lead(self, prepared) -> float:
        """The measure's offset from the bonds' stress-free shape [m or rad]. The engine's incremental
        bond law takes each step's velocities as the motion over the step before, so with an initial
        velocity (the quasi-static start) the bonds are stress-free one step behind the start: the
        free end's initial velocity (or spin) times dt, which the measure, read from the start, leaves out."""
        raise NotImplementedError

    # ---- theory ------------------------------------------------------
    def applies(self, scn) -> bool:
        """The closed forms are for a straight chain; the failure loads for uniform strengths too."""
        return scn.fibre.crimp is None

    # ---- results -----------------------------------------------------
    def outcome(self, batch, f: int, prepared, reading, records, curve) -> Outcome:
        scn = prepared.scenario
        status = reading.status
        broken = reading.broken_bonds > 0
        extra: dict = {self.failure_key: None, f"theory_{self.failure_key}": None}
        if scn.test.load == "ramp_to_failure":
            extra.update(self.no_static_measure())
            if status == "done" and broken:
                # the bond broke under the load of the step before (this step's forces come from it)
                extra[self.failure_key] = display(self.applied(prepared, reading.break_step - 1), self.quantity)
                ramp = prepared.loading.expected_steps
                if reading.break_step < 0.5 * ramp:  # failed in under half the planned ramp: less quasi-static
                    extra["quasi_static"] = False
            extra[f"theory_{self.failure_key}"] = self.theory_failure(prepared)
        else:
            if status in ("done", "max_steps") and broken:
                status = "broken"  # a beam that broke: the fragment is no static deflection or twist
            extra.update(self.measured(records, prepared) if not broken else self.no_static_measure())
        return Outcome(status=status, elongation_m=reading.extension_at_peak_m, extra=extra)

    def theory_failure(self, prepared) -> float | None:
        """The failure load of small-deflection theory (display unit), where it applies."""
        scn = prepared.scenario
        if not self.applies(scn) or scn.bond.weibull_modulus:
            return None
        value = prepared.theory.get("failure_load")
        return display(value, self.quantity) if value is not None else None

    def measured(self, records, prepared) -> dict:
        raise NotImplementedError

    def no_static_measure(self) -> dict:
        raise NotImplementedError


class Cantilever(Beam):
    name = "cantilever"
    title = "cantilever test"
    measure = "tip"
    load_field = "tip_force"
    quantity = "force"
    failure_key = "failure_tip_force_N"
    example = "1e-4 N"
    fields = {
        "tip_force": (Force | None, Field(None, description="cantilever: transverse force at the free end [N]")),
        "load": (Literal["static", "ramp_to_failure"], Field(
            "static", description="cantilever/torsion: static (ramp to the given load, then hold until at rest) "
                                  "or ramp_to_failure (ramp until the first break; reports the failure load)")),
        "stop": (Literal["first_break", "at_rest"], "first_break"),
    }
    uses = ("tip_force", "load", "stop")
    extra_keys = ("break_step", "break_time_s", "tip_deflection_mm", "theory_tip_deflection_mm",
                  "failure_tip_force_N", "theory_failure_tip_force_N", "quasi_static")

    def direction(self, setup: Setup) -> np.ndarray:
        return setup.tdir

    def set_rate(self, setup: Setup, rate: np.ndarray) -> None:
        setup.specimen.force_rate[setup.last] = rate

    def rate_of(self, spec) -> np.ndarray:
        return spec.force_rate[-1]

    def start(self, setup: Setup, rate: float) -> None:
        spec = setup.specimen
        u, theta = cantilever_shape(spec.n_balls - 1, setup.diameter, spec.bond_prop["kn_inertia"][0],
                                    spec.bond_prop["ks_area"][0])
        spec.vel0[:] = rate * np.outer(u, setup.tdir)
        spec.spin0[:] = rate * np.outer(theta, np.cross(spec.axis, setup.tdir))

    def period_bound(self, setup: Setup) -> float:
        spec = setup.specimen
        return bending_period_bound(setup.balls_per_strand - 1, setup.diameter, spec.bond_prop["kn_inertia"][0],
                                    spec.bond_prop["ks_area"][0], spec.mass[0], spec.inertia[0])

    def expected_failure(self, setup: Setup) -> float:
        """The least tip force that breaks a bond: bond k carries the moment F a_k (a_k from its contact
        point to the load) and the shear force F; sigma_max = F a_k R / I, tau_max = F / A."""
        spec, m, d = setup.specimen, setup.balls_per_strand - 1, setup.diameter
        bp = spec.bond_prop
        sigma, tau = bp["tensile_strength"][:m], bp["shear_strength"][:m]
        arm = (m - 0.5 - np.arange(len(sigma))) * d
        bending = sigma * bp["inertia"][0] / (bp["radius"][0] * arm)
        return float(min(bending.min(), (tau * bp["area"][0]).min()))

    def theory(self, scn, plan) -> dict[str, float]:
        """The exact small-deflection tip deflection of the discrete chain (``cantilever_compliance``)
        and the failure load of uniform strengths: min(sigma_c I / (R_b (n - 3/2) D), tau_c A), the
        clamp's bond (its contact point the farthest from the load, (n - 3/2) D) breaking in bending,
        unless tau_c A is lower (then every bond at once in shear)."""

        r = plan.diameter_m / 2.0
        sec = specimen.bond_section(scn.bond.radius_multiplier, r, r)
        m, d = plan.n_balls - 1, plan.diameter_m
        compliance = float(cantilever_compliance(m, d, plan.bond_kn_bar_Pa_per_m * sec.inertia,
                                                 plan.bond_ks_bar_Pa_per_m * sec.area))
        failure = min(scn.bond.tensile_strength * sec.inertia / (sec.radius * (m - 0.5) * d),
                      scn.bond.shear_strength * sec.area)
        out = {"compliance_m_per_N": compliance, "failure_load": failure,
               "failure_deflection_m": failure * compliance}
        if scn.test.tip_force is not None:
            out["tip_deflection_m"] = scn.test.tip_force * compliance
        return out

    def small(self, deflection: float, plan) -> bool:
        return abs(deflection) <= LARGE_DEFLECTION * plan.gauge_length_m

    def theory_failure(self, prepared) -> float | None:
        if not self.small(prepared.theory["failure_deflection_m"], prepared.plan):
            return None  # large deflection at failure: the lever arm shortens, the formula does not hold
        return super().theory_failure(prepared)

    def lead(self, prepared) -> float:
        spec = prepared.specimen
        return float(spec.vel0[-1] @ prepared.loading.control.tdir) * prepared.loading.control.dt

    def measured(self, records, prepared) -> dict:
        tip = records["tip"]
        theory = prepared.theory.get("tip_deflection_m")
        shown = theory is not None and self.applies(prepared.scenario) and self.small(theory, prepared.plan)
        return {"tip_deflection_mm": display(float(tip[-1]) + self.lead(prepared), "length") if len(tip) else None,
                "theory_tip_deflection_mm": display(theory, "length") if shown else None}

    def no_static_measure(self) -> dict:
        return {"tip_deflection_mm": None, "theory_tip_deflection_mm": None}

    def result_rows(self, r) -> list:
        rows = [("tip deflection [mm]", r.extra.get("tip_deflection_mm")),
                ("discrete beam theory (bending + shear) [mm]", r.extra.get("theory_tip_deflection_mm"))]
        if r.extra.get("failure_tip_force_N") is not None or r.extra.get("theory_failure_tip_force_N") is not None:
            rows += [("failure tip force [N]", r.extra.get("failure_tip_force_N")),
                     ("theory σc I/(Rb (n-3/2) D) [N]", r.extra.get("theory_failure_tip_force_N")),
                     ("failed bond (0 = at the clamp)", r.failed_bond)]
        return rows

    def summary_lines(self, r) -> list[str]:
        if r.extra.get("failure_tip_force_N") is not None:
            return [f"  failure     {_g(r.extra.get('failure_tip_force_N'))} N tip force, bond {r.failed_bond} "
                    f"(theory {_g(r.extra.get('theory_failure_tip_force_N'))} N)"]
        return [f"  tip         {_g(r.extra.get('tip_deflection_mm'))} mm deflection "
                f"(discrete beam theory {_g(r.extra.get('theory_tip_deflection_mm'))} mm)"]


class Torsion(Beam):
    name = "torsion"
    title = "torsion test"
    measure = "twist"
    load_field = "end_torque"
    quantity = "torque"
    failure_key = "failure_end_torque_N_m"
    example = "1e-7 N m"
    fields = {
        "end_torque": (Torque | None, Field(None, description="torsion: torque about the axis at the free end [N m]")),
        "load": Cantilever.fields["load"],
        "stop": Cantilever.fields["stop"],
    }
    uses = ("end_torque", "load", "stop")
    extra_keys = ("break_step", "break_time_s", "twist_rad", "theory_twist_rad",
                  "failure_end_torque_N_m", "theory_failure_end_torque_N_m", "quasi_static")

    def direction(self, setup: Setup) -> np.ndarray:
        return setup.specimen.axis

    def set_rate(self, setup: Setup, rate: np.ndarray) -> None:
        setup.specimen.moment_rate[setup.last] = rate

    def rate_of(self, spec) -> np.ndarray:
        return spec.moment_rate[-1]

    def start(self, setup: Setup, rate: float) -> None:
        spec = setup.specimen
        twist = np.arange(spec.n_balls) / spec.bond_prop["ks_polar"][0]  # each bond twists T / (ks_bar J)
        spec.spin0[:] = rate * np.outer(twist, spec.axis)

    def period_bound(self, setup: Setup) -> float:
        spec = setup.specimen
        return twist_period_bound(setup.balls_per_strand - 1, spec.bond_prop["ks_polar"][0], spec.inertia[0])

    def expected_failure(self, setup: Setup) -> float:
        """Every bond carries the torque T: tau_max = T R / J; the weakest bond breaks first."""
        bp, m = setup.specimen.bond_prop, setup.balls_per_strand - 1
        return float(bp["shear_strength"][:m].min() * bp["polar"][0] / bp["radius"][0])

    def theory(self, scn, plan) -> dict[str, float]:
        """Twist T l / (G J), G = ks_bar L (exact for the discrete straight chain: each of its n - 1
        bonds twists T / (ks_bar J)); failure torque tau_c J / R_b of uniform strengths."""

        r = plan.diameter_m / 2.0
        sec = specimen.bond_section(scn.bond.radius_multiplier, r, r)
        shear_modulus = plan.bond_ks_bar_Pa_per_m * plan.diameter_m
        out = {"failure_load": scn.bond.shear_strength * sec.polar / sec.radius}
        if scn.test.end_torque is not None:
            out["twist_rad"] = scn.test.end_torque * plan.gauge_length_m / (shear_modulus * sec.polar)
        return out

    def lead(self, prepared) -> float:
        spec = prepared.specimen
        return float(spec.spin0[-1] @ spec.axis) * prepared.loading.control.dt

    def measured(self, records, prepared) -> dict:
        twist = records["twist"]
        theory = prepared.theory.get("twist_rad")
        return {"twist_rad": float(twist[-1]) + self.lead(prepared) if len(twist) else None,
                "theory_twist_rad": theory if theory is not None and self.applies(prepared.scenario) else None}

    def no_static_measure(self) -> dict:
        return {"twist_rad": None, "theory_twist_rad": None}

    def result_rows(self, r) -> list:
        rows = [("twist [rad]", r.extra.get("twist_rad")), ("theory T l/(G J) [rad]", r.extra.get("theory_twist_rad"))]
        if r.extra.get("failure_end_torque_N_m") is not None or r.extra.get("theory_failure_end_torque_N_m") is not None:
            rows += [("failure end torque [N m]", r.extra.get("failure_end_torque_N_m")),
                     ("theory τc J/Rb [N m]", r.extra.get("theory_failure_end_torque_N_m")),
                     ("failed bond (0 = at the clamp)", r.failed_bond)]
        return rows

    def summary_lines(self, r) -> list[str]:
        if r.extra.get("failure_end_torque_N_m") is not None:
            return [f"  failure     {_g(r.extra.get('failure_end_torque_N_m'))} N m end torque, bond "
                    f"{r.failed_bond} (theory {_g(r.extra.get('theory_failure_end_torque_N_m'))} N m)"]
        return [f"  twist       {_g(r.extra.get('twist_rad'))} rad (theory T l/(G J) "
                f"{_g(r.extra.get('theory_twist_rad'))} rad)"]
