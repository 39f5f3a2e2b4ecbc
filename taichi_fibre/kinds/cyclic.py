"""Cyclic tensile test: load to a rising series of extensions, unload to zero force, reload.

The first balls are fixed and the last ones pulled along the axis at the
tensile test's quasi-static velocity (the same speed-up rule, so each branch
is as quasi-static as a tensile test). At each listed extension the grip
turns round and unloads until the force falls to zero, then reloads to the
next extension; after the last one it pulls on until a bond breaks. The test
stops at the first break, wherever it comes. Every turning point is
recorded; per cycle the result gives the extension reached, the force there,
the loading and unloading slopes (least squares over the middle of each
branch, 20-80 % of the cycle's peak force) and the extension left at zero
force. For linear bonds the unloading slope equals the loading one.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field

from ..engine.state import Control, Watch
from ..quantities import Length
from ..units import display
from .base import Loading, Outcome, Setup, finite_or_none
from .tensile import Tensile, static_start
from ..lab import initial_slope
from .. import specimen

BRANCH_FIT = (0.2, 0.8)
BRANCH_RECORDS = 50      # records at least over the shortest branch  # the part of a branch fitted for its slope, as fractions of the cycle's peak force


class Cyclic(Tensile):
    name = "cyclic"
    title = "cyclic tensile test"
    fields = {"cycle_extensions": (list[Length] | None, Field(
        None, description="cyclic: the extensions [m] at which the grip turns round, rising"))}
    uses = ("pull_velocity", "cycle_extensions")
    extra_keys = ("break_step", "break_time_s", "curve_type", "quasi_static", "cycles", "cycles_completed",
                  "levels_not_reached")

    def check(self, test) -> None:
        levels = test.cycle_extensions
        if not levels:
            raise ValueError("a cyclic test needs test.cycle_extensions, a rising list (e.g. ['0.2 mm', '0.4 mm'])")
        if any(not x > 0 for x in levels) or any(b <= a for a, b in zip(levels, levels[1:])):
            raise ValueError("test.cycle_extensions must be positive and strictly rising")

    def load(self, setup: Setup) -> Loading:
        scn = setup.scenario
        levels = scn.test.cycle_extensions
        breaking = self.travel(setup)  # the monotone pull to the first break, as a tensile test's
        # the grip's whole travel: out to each level and back (to about zero force), then out to the break
        travel = 2.0 * sum(x for x in levels if x < breaking) + breaking
        # the speed-up of a tensile test whose whole pull were the shortest branch: each branch is
        # at least as quasi-static as the paper's test
        v_real, v_sim, speedup, expected_steps = self.pull(setup, min(levels[0], breaking), travel)
        # records: record_points over the test, and at least BRANCH_RECORDS over the shortest branch (to the
        # first level), so every branch's slope has points to fit
        first_branch = min(levels[0], breaking) / (v_sim * setup.timestep)
        record_every = max(1, min(expected_steps // scn.solver.record_points, int(first_branch // BRANCH_RECORDS)))
        max_steps = self.max_steps(setup, expected_steps)
        control = Control(dt=setup.timestep, damping=scn.solver.damping, max_steps=max_steps,
                          record_every=record_every, tdir=setup.tdir, stop_on_break=True,
                          watch=Watch("extension", above=True, level=levels[0], then="pause"))
        return Loading(control, expected_steps, record_every, max_steps, v_real, v_sim, speedup, travel)

    def theory(self, scn, plan) -> dict[str, float]:
        return {}

    def record_capacity(self, scn, plan) -> int:
        turns = 2 * len(scn.test.cycle_extensions)  # each turn is a record of its own
        ceiling = plan.max_steps // plan.record_every + 2 + turns
        return int(min(ceiling, 1.25 * (plan.expected_steps // plan.record_every) + 16 + turns))

    def on_pause(self, batch, f: int, prepared) -> None:
        """At a level: unload (the grip turns round until the force falls below zero). At zero
        force: reload to the next level above the furthest extension so far, or, past the last,
        pull on to the break. (Read from the batch, so a resumed checkpoint carries on.)"""
        scn, axis = prepared.scenario, prepared.specimen.axis
        v = prepared.plan.simulated_pull_velocity_m_per_s
        if batch.watch(f).quantity == "extension":
            v = -v
            batch.set_watch(f, Watch("force", above=False, level=0.0, then="pause"))
        else:
            # the turn just made: the peak force so far is at the furthest extension (the levels rise and
            # the fibre is intact), kept by the kernel whatever the curve records hold
            furthest = batch.reading(f).extension_at_peak_m
            ahead = [x for x in scn.test.cycle_extensions if x > furthest]
            batch.set_watch(f, Watch("extension", above=True, level=ahead[0], then="pause") if ahead else None)
        batch.set_grip_velocity(f, v * axis)
        if scn.solver.affine_start:  # turn the steady quasi-static velocity field round with the grip
            batch.set_velocities(f, static_start(scn, prepared.specimen, v, batch.balls(f).pos))
        batch.resume(f)

    # ---- results -----------------------------------------------------
    @staticmethod
    def branches(extension: np.ndarray) -> list[slice]:
        """The monotone runs of the recorded extension (loading, unloading, ...), each with its end points."""
        d = np.sign(np.diff(extension))
        turns = [i + 1 for i in range(len(d) - 1) if d[i] != 0 and d[i + 1] != 0 and d[i + 1] != d[i]]
        edges = [0, *turns, len(extension) - 1]
        return [slice(a, b + 1) for a, b in zip(edges, edges[1:]) if b > a]

    @staticmethod
    def slope(extension: np.ndarray, force: np.ndarray, peak: float) -> float | None:
        """Least-squares dF/dx [N/m] over the points of a branch between BRANCH_FIT of ``peak``."""
        keep = (force >= BRANCH_FIT[0] * peak) & (force <= BRANCH_FIT[1] * peak)
        if keep.sum() < 3 or np.ptp(extension[keep]) == 0:
            return None
        return float(np.polyfit(extension[keep], force[keep], 1)[0])

    def cycles(self, records) -> list[dict]:
        """Per completed cycle (out to a level and back to zero force): the extension and force at
        the turn, the loading and unloading slopes and the extension left at zero force."""
        ext, force = records["extension"], records["force"]
        runs = self.branches(ext)
        out = []
        for up, down in zip(runs[0::2], runs[1::2]):
            turn = down.start
            peak = float(force[turn])
            x, y = ext[down], force[down]
            residual = None
            if len(y) > 1 and y[-1] <= 0.0 < y[-2]:  # the zero crossing, between the last two records
                residual = float(x[-2] + (x[-1] - x[-2]) * y[-2] / (y[-2] - y[-1]))
            load, unload = self.slope(ext[up], force[up], peak), self.slope(x, y, peak)
            shown = lambda x, q: display(x, q) if x is not None else None  # noqa: E731
            out.append({"turn_extension_mm": display(float(ext[turn]), "length"), "turn_force_N": peak,
                        "loading_slope_N_per_mm": shown(load, "stiffness"),
                        "unloading_slope_N_per_mm": shown(unload, "stiffness"),
                        "residual_extension_mm": shown(residual, "length")})
        return out

    def outcome(self, batch, f: int, prepared, reading, records, curve) -> Outcome:
        scn, plan = prepared.scenario, prepared.plan
        cycles = self.cycles(records)
        extra: dict = {"cycles": cycles, "cycles_completed": len(cycles)}
        if scn.solver.speedup != "auto" and plan.expected_steps < scn.solver.min_steps:  # --force-speedup
            extra["quasi_static"] = False
        first = self.branches(records["extension"])[0] if len(records["extension"]) > 1 else slice(0, 0)
        force = records["force"][first]
        strain = records["extension"][first] / plan.length_m
        modulus = initial_slope(strain, force / specimen.fibre_area(plan.diameter_m, plan.strands), force) if len(force) else None
        runs = self.branches(records["extension"]) if len(records["extension"]) > 1 else []
        rise = np.zeros(len(records["step"]), dtype=bool)
        if runs:  # the last pull, to the break: its shape gives the curve type
            rise[runs[-1]] = True
        rise &= records["step"] <= reading.peak_step
        extra["curve_type"] = self.curve_type(batch, f, prepared, reading, records, curve, rise) \
            if rise.sum() > 2 else None
        # levels beyond the break (or within a step of the one before): no cycle there
        extra["levels_not_reached"] = len(scn.test.cycle_extensions) - len(cycles) if reading.status == "done" else None
        peak = reading.peak_force_N or 0.0
        imbalance = abs(peak - reading.reaction_at_peak_N) / peak if peak > 0 else None
        return Outcome(status=reading.status, elongation_m=reading.extension_at_peak_m, modulus_Pa=modulus,
                       imbalance=finite_or_none(imbalance) if imbalance is not None else None, extra=extra)

    # ---- presentation ------------------------------------------------
    def result_rows(self, r) -> list:
        rows = [row for row in super().result_rows(r) if not row[0].startswith("closed form")]
        for i, c in enumerate(r.extra.get("cycles") or [], 1):
            rows += [(f"cycle {i}: turned at [mm]", c["turn_extension_mm"]),
                     (f"cycle {i}: loading / unloading slope [N/mm]",
                      f"{_fmt(c['loading_slope_N_per_mm'])} / {_fmt(c['unloading_slope_N_per_mm'])}"),
                     (f"cycle {i}: extension left at zero force [mm]", c["residual_extension_mm"])]
        return rows

    def plan_rows(self, p) -> list:
        return [*super().plan_rows(p)[:3], ("grip travel to the expected break, all cycles [mm]",
                                            display(p.expected_extension_m, "length"))]

    def summary_lines(self, r) -> list[str]:
        cycles = r.extra.get("cycles") or []
        slopes = ", ".join(f"{_fmt(c['loading_slope_N_per_mm'])}/{_fmt(c['unloading_slope_N_per_mm'])}" for c in cycles)
        return [*super().summary_lines(r),
                f"  cycles      {len(cycles)} completed; loading/unloading slopes [N/mm]: {slopes or '-'}"]


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.4g}"
