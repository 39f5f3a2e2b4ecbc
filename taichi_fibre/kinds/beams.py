"""Beam tests of a single strand: the first ball clamped, a constant load on the last one, run to rest.

- cantilever: a transverse force at the free end; measures the tip deflection.
- torsion: a torque about the axis at the free end; measures the twist.

The static rule ends the run when the measure changes by less than
``solver.static_tolerance`` (relative) over three records running.
"""
from __future__ import annotations

import math

from pydantic import Field

from ..engine.state import Control
from ..quantities import Force, Torque
from ..units import display
from .base import Loading, Outcome, Setup, TestKind

# A beam's run: records 20 per period of its first mode, expected to rest within 20 periods
# (damped), capped at 10 x that (200 periods: a damped beam is static long before).
RECORDS_PER_PERIOD, EXPECTED_PERIODS, CAP_FACTOR = 20, 20, 10


class Beam(TestKind):
    measure: str       # "tip" or "twist": what the static rule watches and the result reports
    bundles = False

    def first_period(self, setup: Setup) -> float:
        raise NotImplementedError

    def apply(self, setup: Setup) -> None:
        raise NotImplementedError

    def load(self, setup: Setup) -> Loading:
        self.apply(setup)
        dt = setup.timestep
        period = self.first_period(setup)
        record_every = max(1, int(period / dt / RECORDS_PER_PERIOD))
        expected_steps = int(EXPECTED_PERIODS * period / dt)
        max_steps = min(setup.scenario.solver.max_steps, CAP_FACTOR * expected_steps)
        control = Control(dt=dt, damping=setup.scenario.solver.damping, max_steps=max_steps, record_every=record_every,
                          tdir=setup.tdir, static=self.measure, static_tol=setup.scenario.solver.static_tolerance,
                          energy_check=False)
        return Loading(control, expected_steps, record_every, max_steps)

    def outcome(self, batch, f: int, prepared, reading, records, curve) -> Outcome:
        status = reading.status
        if status in ("done", "max_steps") and reading.broken_bonds:
            status = "broken"  # a beam that broke: the fragment is no static deflection or twist
        return Outcome(status=status, elongation_m=reading.extension_at_peak_m, extra=self.measured(records, prepared))

    def measured(self, records, prepared) -> dict:
        raise NotImplementedError


class Cantilever(Beam):
    name = "cantilever"
    title = "cantilever test"
    measure = "tip"
    fields = {"tip_force": (Force | None, Field(None, description="cantilever: transverse force at the free end [N]"))}
    uses = ("tip_force",)
    extra_keys = ("break_step", "break_time_s", "tip_deflection_mm", "theory_tip_deflection_mm")

    def check(self, test) -> None:
        if not test.tip_force:
            raise ValueError("a cantilever test needs a non-zero test.tip_force (e.g. '1e-4 N')")

    def apply(self, setup: Setup) -> None:
        setup.specimen.force[setup.last] = setup.scenario.test.tip_force * setup.tdir

    def first_period(self, setup: Setup) -> float:
        """Of the first bending mode, omega = 1.875^2 sqrt(E I / (mu l^4))."""
        from ..specimen import bond_section

        scn, spec = setup.scenario, setup.specimen
        r = setup.diameter / 2.0
        ei = scn.bond.modulus * bond_section(scn.bond.radius_multiplier, r, r).inertia
        mu = spec.mass[0] / setup.diameter
        return 2.0 * math.pi / (1.875**2 * math.sqrt(ei / (mu * setup.gauge_length**4)))

    def theory(self, scn, plan) -> dict[str, float]:
        """Tip deflection F l^3 / (3 E_bar I) + F l / (G A), G = ks_bar L."""
        from ..specimen import bond_section

        r = plan.diameter_m / 2.0
        sec = bond_section(scn.bond.radius_multiplier, r, r)
        l, f = plan.gauge_length_m, scn.test.tip_force
        shear_modulus = plan.bond_ks_bar_Pa_per_m * plan.diameter_m
        return {"tip_deflection_m": f * l**3 / (3.0 * scn.bond.modulus * sec.inertia) + f * l / (shear_modulus * sec.area)}

    def measured(self, records, prepared) -> dict:
        tip = records["tip"]
        return {"tip_deflection_mm": display(float(tip[-1]), "length") if len(tip) else None,
                "theory_tip_deflection_mm": display(prepared.theory["tip_deflection_m"], "length")}

    def result_rows(self, r) -> list:
        return [("tip deflection [mm]", r.extra["tip_deflection_mm"]),
                ("beam theory (bending + shear) [mm]", r.extra["theory_tip_deflection_mm"])]

    def summary_lines(self, r) -> list[str]:
        from ..results import _g

        return [f"  tip         {_g(r.extra.get('tip_deflection_mm'))} mm deflection "
                f"(beam theory {_g(r.extra.get('theory_tip_deflection_mm'))} mm)"]


class Torsion(Beam):
    name = "torsion"
    title = "torsion test"
    measure = "twist"
    fields = {"end_torque": (Torque | None, Field(None, description="torsion: torque about the axis at the free end [N m]"))}
    uses = ("end_torque",)
    extra_keys = ("break_step", "break_time_s", "twist_rad", "theory_twist_rad")

    def check(self, test) -> None:
        if not test.end_torque:
            raise ValueError("a torsion test needs a non-zero test.end_torque (e.g. '1e-7 N m')")

    def apply(self, setup: Setup) -> None:
        setup.specimen.moment[setup.last] = setup.scenario.test.end_torque * setup.specimen.axis

    def first_period(self, setup: Setup) -> float:
        """Of the first torsion mode, omega = (pi/2) c / l, c = D sqrt(ks_bar J / I_ball)."""
        spec = setup.specimen
        c = setup.diameter * math.sqrt(spec.bond_prop["ks_polar"][0] / spec.inertia[0])
        return 2.0 * math.pi / (0.5 * math.pi * c / setup.gauge_length)

    def theory(self, scn, plan) -> dict[str, float]:
        """Twist T l / (G J), G = ks_bar L."""
        from ..specimen import bond_section

        r = plan.diameter_m / 2.0
        polar = bond_section(scn.bond.radius_multiplier, r, r).polar
        shear_modulus = plan.bond_ks_bar_Pa_per_m * plan.diameter_m
        return {"twist_rad": scn.test.end_torque * plan.gauge_length_m / (shear_modulus * polar)}

    def measured(self, records, prepared) -> dict:
        twist = records["twist"]
        return {"twist_rad": float(twist[-1]) if len(twist) else None,
                "theory_twist_rad": prepared.theory["twist_rad"]}

    def result_rows(self, r) -> list:
        return [("twist [rad]", r.extra["twist_rad"]), ("theory T l/(G J) [rad]", r.extra["theory_twist_rad"])]

    def summary_lines(self, r) -> list[str]:
        from ..results import _g

        return [f"  twist       {_g(r.extra.get('twist_rad'))} rad (theory T l/(G J) "
                f"{_g(r.extra.get('theory_twist_rad'))} rad)"]
