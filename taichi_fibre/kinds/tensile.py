"""The paper's test: the first balls fixed, the last ones pulled along the axis until a stop rule.

Both grips hold their balls in translation and rotation, as a tester's jaws
hold the fibre. Quasi-static scheme: the grip moves faster than the real
2 mm/min by a speed-up factor S. With ``speedup: auto`` the test is made to
last ``quasi_static_ratio`` times the slowest time scale (``loading.
slowest_transit``) up to the expected first break (each fibre's own weakest
bond, less a crimp's crest bending, plus its straightening), and at least
``min_steps`` steps, which bounds the resolution of the elongation to
1/min_steps; the balls start on the steady affine velocity profile (v_i = v
s_i / s_last), so no start-up wave has to die out. The measured indicators
(``quasi_static_measures``): the imbalance |F_pulled - F_fixed| / F_pulled
at peak force and its largest value over the loading, the kinetic energy
at peak over the grip's work, and a verdict.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from ..engine.state import Control, Watch
from ..quantities import Number, Pressure, Velocity
from ..units import display
from .base import Loading, Outcome, Setup, TestKind, finite_or_none


def affine_profile(pos: np.ndarray, axis: np.ndarray, v: float, k: int) -> np.ndarray:
    """The steady velocity field of a fibre pulled quasi-statically at ``v`` along ``axis``:
    v_i = v s_i / s_last, s the distance from the fixed end along the axis (the first ``k`` balls at rest)."""
    s = (pos - pos[0]) @ axis
    vel = np.outer(v * s / s[-1], axis)
    vel[:k] = 0.0
    return vel


# Quasi-static verdict: a test is quasi_static when (beside running at least solver.min_steps
# steps) its largest force imbalance over the loading and its kinetic energy at peak stay below these.
IMBALANCE_LIMIT = 0.05    # |F_pull - F_fixed| / F_peak over the loading (one axial transit to the first break)
KINETIC_LIMIT = 0.01      # free kinetic energy at peak / the grip's work up to the peak
GRADUAL_LOAD = 0.2        # a curve is gradual when this much of the peak force is still carried after the first break


def grip_kinetic_energy(spec) -> float:
    """The kinetic energy of the prescribed degrees of freedom (the grips) [J]."""
    held_v = spec.fix_translation
    held_w = spec.fix_rotation
    return float(0.5 * (spec.mass[held_v] * (spec.velocity[held_v] ** 2).sum(axis=1)).sum()
                 + 0.5 * (spec.inertia[held_w] * (spec.spin[held_w] ** 2).sum(axis=1)).sum())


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
    - ``quasi_static``: both at most their limits (IMBALANCE_LIMIT, KINETIC_LIMIT)
      and no forced speed-up below ``solver.min_steps``.
    """
    scn, plan = prepared.scenario, prepared.plan
    steps, force, reaction = records["step"], records["force"], records["reaction"]
    peak = reading.peak_force_N or 0.0
    axial = (plan.n_balls // plan.strands - 1) * math.sqrt(plan.ball_mass_kg / plan.bond_axial_stiffness_N_per_m)
    start = axial / plan.timestep_s
    end = reading.peak_step if reading.break_step is None else min(reading.peak_step, reading.break_step)
    loading = (steps >= start) & (steps <= end)
    imbalances = list(np.abs(force[loading] - reaction[loading]))
    if start <= reading.peak_step <= end:  # the peak itself, between records or not
        imbalances.append(abs(peak - reading.reaction_at_peak_N))
    imbalance = float(max(imbalances)) / peak if imbalances and peak > 0.0 else None
    kinetic = None
    at = np.flatnonzero(steps <= reading.peak_step)
    if len(at) and reading.work_at_peak_J > 0.0:
        free = records["kinetic"][at[-1]] - grip_kinetic_energy(prepared.specimen)
        kinetic = max(float(free), 0.0) / reading.work_at_peak_J
    forced = scn.solver.speedup != "auto" and plan.expected_steps < scn.solver.min_steps  # --force-speedup
    verdict = not forced and imbalance is not None and kinetic is not None \
        and imbalance <= IMBALANCE_LIMIT and kinetic <= KINETIC_LIMIT
    return {"quasi_static_max_imbalance": finite_or_none(imbalance),
            "kinetic_energy_fraction_at_peak": finite_or_none(kinetic), "quasi_static": bool(verdict)}


def quasi_static_line(r) -> str:
    """A result's quasi-static measures in one summary line."""
    from ..results import _g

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
        "stop": (Literal["first_break", "target_stress", "load_drop"], "first_break"),
        "target_stress": (Pressure | None, Field(None, gt=0, description="stress that ends a target_stress test [Pa]")),
        "load_drop": (Number, Field(0.1, gt=0, lt=1, description="relative drop from the peak that ends a load_drop test")),
    }
    uses = ("pull_velocity", "stop", "target_stress", "load_drop")
    bundles = True
    extra_keys = ("break_step", "break_time_s", "curve_type", "quasi_static", "quasi_static_max_imbalance",
                  "kinetic_energy_fraction_at_peak", "target_stress_MPa", "theory_elongation_mm")
    plots_curve = True
    paced = True

    def check(self, test) -> None:
        if test.stop == "target_stress" and test.target_stress is None:
            raise ValueError("stop is target_stress but test.target_stress is not given")
        if test.stop != "target_stress" and test.target_stress is not None:
            raise ValueError(f"target_stress is given but stop is {test.stop!r}; use stop: target_stress")

    # ---- loads -------------------------------------------------------
    @staticmethod
    def breaking_stresses(setup: Setup) -> np.ndarray:
        """Each strand's expected axial stress at its first break [Pa]: that of its weakest bond
        (with Weibull strengths, its own draws), less the bending stress E_bar R kappa_0 that a
        crimp's sharpest crest takes when pulled straight (never below zero)."""
        from ..specimen import crimp_peak_curvature, weakest_links

        scn, spec = setup.scenario, setup.specimen
        weakest = weakest_links(scn, spec, setup.balls_per_strand)
        if scn.fibre.crimp is not None:
            bend = scn.bond.modulus * spec.bond_prop["radius"][0] * crimp_peak_curvature(scn)
            weakest = np.maximum(weakest - bend, 0.0)
        return weakest

    def travel(self, setup: Setup, stress: float | None = None) -> float:
        """The grip's travel until the fibre carries the axial ``stress`` [m] (default: the first
        break's, or the target stress): a crimped strand straightens first."""
        scn = setup.scenario
        target = stress is None and scn.test.stop == "target_stress"
        if stress is None:
            stress = scn.test.target_stress if scn.test.stop == "target_stress" else \
                float(self.breaking_stresses(setup).min())
        if scn.fibre.twist is not None:  # a twisted yarn, at its stiffest (yarn.travel); no crimp
            from ..yarn import travel

            return travel(scn, stress, yarn_stress=target)
        arc = (setup.balls_per_strand - 1) * setup.diameter
        return setup.gauge_length * stress / scn.bond.modulus + (arc - setup.gauge_length)

    def pull(self, setup: Setup, expected_ext: float, travel: float) -> tuple[float, float, float, int]:
        """Pull the last balls (one per strand) along the axis, held in rotation as a grip holds
        them: (real velocity, simulated velocity, speed-up, expected steps) for a test whose
        monotone pull reaches ``expected_ext`` and whose grip travels ``travel`` in all."""
        scn, spec, dt = setup.scenario, setup.specimen, setup.timestep
        solver, k = scn.solver, setup.strands
        v_real = scn.test.pull_velocity
        if solver.speedup == "auto":
            duration = max(solver.quasi_static_ratio * setup.transit, solver.min_steps * dt)
            speedup = max(1.0, expected_ext / duration / v_real)
        else:
            speedup = float(solver.speedup)
        v_sim = v_real * speedup
        expected_steps = max(1, math.ceil(travel / (v_sim * dt)))
        spec.fix_translation[-k:] = True
        spec.fix_rotation[-k:] = True
        spec.velocity[-k:] = v_sim * spec.axis
        if solver.affine_start and scn.fibre.twist is not None:  # a yarn: its helices' static response
            from ..yarn import static_velocities

            spec.vel0[:], spec.spin0[:] = static_velocities(scn, spec, v_sim)
        elif solver.affine_start:
            spec.vel0[:] = affine_profile(spec.pos, spec.axis, v_sim, k)
        return v_real, v_sim, speedup, expected_steps

    def slower(self, scn, plan):
        """The same pull at half the speed-up (at least the real speed); None at the real speed already."""
        if plan.speedup <= 1.0:
            return None
        return scn.with_overrides({"solver.speedup": max(1.0, plan.speedup / 2.0)})

    def max_steps(self, setup: Setup, expected_steps: int) -> int:
        if setup.scenario.fibre.twist is not None:  # a yarn may be softer than its pacing assumed
            from ..yarn import softness

            expected_steps = math.ceil(expected_steps * softness(setup.scenario))
        return min(setup.scenario.solver.max_steps,
                   4 * expected_steps + 200 * max(1, int(setup.transit / setup.timestep)))

    def load(self, setup: Setup) -> Loading:
        scn = setup.scenario
        expected_ext = self.travel(setup)  # to the first break (or the target): the quasi-static part
        end = max(expected_ext, self.travel(setup, float(self.breaking_stresses(setup).max()))) \
            if scn.test.stop == "load_drop" else expected_ext  # a bundle's last strand breaks last
        v_real, v_sim, speedup, expected_steps = self.pull(setup, expected_ext, end)
        record_every = max(1, expected_steps // scn.solver.record_points)
        max_steps = self.max_steps(setup, expected_steps)
        test = scn.test
        watch = None
        if test.stop == "target_stress":
            watch = Watch("force", above=True, level=test.target_stress * setup.area)
        elif test.stop == "load_drop":
            watch = Watch("force", above=False, level=1.0 - test.load_drop, relative_to_peak=True)
        control = Control(dt=setup.timestep, damping=scn.solver.damping, max_steps=max_steps,
                          record_every=record_every, tdir=setup.tdir, stop_on_break=test.stop != "load_drop",
                          watch=watch)
        return Loading(control, expected_steps, record_every, max_steps, v_real, v_sim, speedup, end)

    def refuse(self, plan, scn, source: str) -> None:
        from ..errors import ScenarioError

        solver = scn.solver
        if solver.speedup != "auto" and plan.expected_steps < solver.min_steps and not solver.force_speedup:
            raise ScenarioError(source, "solver.speedup",
                                f"{solver.speedup:g} leaves {plan.expected_steps:,} steps to the expected end of the "
                                f"test, fewer than solver.min_steps ({solver.min_steps:,}): too fast to be "
                                f"quasi-static; lower it, or pass --force-speedup to run it anyway")

    def theory(self, scn, plan) -> dict[str, float]:
        """Elongation at failure of a straight uniform chain: (n-1) D sigma_c / E_bar."""
        return {"elongation_m": plan.gauge_length_m * scn.bond.tensile_strength / scn.bond.modulus}

    def record_capacity(self, scn, plan) -> int:
        if scn.test.stop == "load_drop":
            return super().record_capacity(scn, plan)
        ceiling = plan.max_steps // plan.record_every + 2
        return int(min(ceiling, 1.25 * (plan.expected_steps // plan.record_every) + 16))

    # ---- results -----------------------------------------------------
    def outcome(self, batch, f: int, prepared, reading, records, curve) -> Outcome:
        from ..lab import initial_slope
        from ..specimen import fibre_area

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
        strain, stress = records["extension"] / plan.length_m, force / fibre_area(plan.diameter_m, plan.strands)
        modulus = initial_slope(strain[rise], stress[rise], force[rise])
        extra["curve_type"] = self.curve_type(batch, f, prepared, reading, records, curve, rise) \
            if len(curve.step) > 2 else None
        extra.update(quasi_static_measures(prepared, reading, records))
        peak = reading.peak_force_N or 0.0
        imbalance = abs(peak - reading.reaction_at_peak_N) / peak if peak > 0 else None
        if scn.fibre.strands == 1 and scn.fibre.crimp is None and not scn.bond.weibull_modulus:
            extra["theory_elongation_mm"] = display(prepared.theory["elongation_m"], "length")  # a straight uniform chain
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

    @staticmethod
    def load_carried_after_first_break(prepared, reading, records) -> bool | None:
        """For a test that ran on past its first break: whether the fibre still carried at least
        ``GRADUAL_LOAD`` of the peak force one slowest transit after the first break's step (its
        last record before then, if the test ended sooner), once the break's news had reached the
        grip: something besides the broken strand held the clamps together."""
        if reading.break_step is None:
            return None
        after = reading.break_step + prepared.plan.wave_transit_time_s / prepared.plan.timestep_s
        steps, force = records["step"], records["force"]
        later = np.flatnonzero(steps >= after)
        at = later[0] if len(later) else len(steps) - 1
        return bool(force[at] >= GRADUAL_LOAD * (reading.peak_force_N or 0.0))

    def curve_type(self, batch, f: int, prepared, reading, records, curve, rise: np.ndarray) -> str:
        """The paper's three curve types for a virtual fibre, from what carries load after the first break.

        gradual when something still holds the clamps together after the first
        break: for a test that stopped there, intact bonds joining the clamps once
        every bond broken in that step is removed (strands that all broke in the
        same step leave none); for a test that ran on (``load_drop``), at least
        ``GRADUAL_LOAD`` of the peak force one slowest transit after that step.
        Else brittle, linear or polynomial by the shape of the rise
        (lab.rise_shape). The load path and the force once the break's
        aftermath reached the grip decide, rather than the first records after
        it: there local damping acts on fragments in motion.
        """
        from ..lab import rise_shape

        stopped_at_break = reading.break_step is not None and reading.steps <= reading.break_step
        survives = self.load_path_survives_first_break(batch, f, reading) if stopped_at_break \
            else self.load_carried_after_first_break(prepared, reading, records)
        if survives:
            return "gradual"
        return f"{rise_shape(curve.extension_mm[rise], curve.force_N[rise])}-brittle"

    # ---- presentation ------------------------------------------------
    def result_rows(self, r) -> list:
        return [
            ("maximum force [N]", r.max_force_N),
            ("maximum stress [MPa]", r.max_stress_MPa),
            ("elongation at maximum force [mm]", r.elongation_mm),
            ("closed form (n-1)D σc/Ē [mm]", r.extra.get("theory_elongation_mm")),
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
            ("quasi-static", r.extra.get("quasi_static")),
            *([("change at half the speed-up [%]", r.extra["convergence_percent"])]
              if "convergence_percent" in r.extra else []),
            ("speed-up of the pull", r.speedup),
        ]

    def plan_rows(self, p) -> list:
        return [
            ("pull velocity [mm/min]", display(p.pull_velocity_m_per_s, "velocity")),
            ("quasi-static speed-up", p.speedup),
            ("simulated pull velocity [m/s]", p.simulated_pull_velocity_m_per_s),
            ("expected extension at the end [mm]", display(p.expected_extension_m, "length")),
        ]

    def summary_lines(self, r) -> list[str]:
        from ..results import _g

        failure = "no bond broke" if r.failed_bond is None else \
            f"{r.failure_mode} failure of bond {r.failed_bond} (0 at the fixed end), {r.broken_bonds} broken"
        return [f"  maximum     {_g(r.max_force_N)} N, {_g(r.max_stress_MPa)} MPa",
                f"  elongation  {_g(r.elongation_mm)} mm at maximum force ({_g(r.strain_percent)} % strain); "
                f"extension at break {_g(r.extension_at_break_mm)} mm",
                f"  modulus     {_g(r.modulus_GPa)} GPa ({_g(r.modulus_cN_per_tex)} cN/tex); "
                f"work of rupture {_g(r.work_of_rupture_mJ)} mJ",
                f"  failure     {failure}; curve type {r.extra.get('curve_type') or '-'}",
                quasi_static_line(r)]
