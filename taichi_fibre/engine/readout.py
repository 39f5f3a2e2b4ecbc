"""Named readings of a batch: what the layout's columns mean, for everything outside ``engine/``.

Lengths in m, forces in N, moments in N m, times in s, angles in rad.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout as L


@dataclass(frozen=True)
class Reading:
    """One fibre's state of the run and its outcomes."""

    status: str                       # running, done, paused, max_steps, diverged
    steps: int
    timestep_s: float
    broken_bonds: int
    first_broken_bond: int | None     # index among the fibre's bonds (0 at the fixed end)
    failure_mode: str                 # of the first broken bond: none, tension, shear
    break_step: int | None
    extension_at_break_m: float | None
    peak_force_N: float | None        # None before any step
    extension_at_peak_m: float
    work_at_peak_J: float
    reaction_at_peak_N: float         # the fixed end's force at the peak
    peak_step: int
    crossing_extension_m: float       # where the watch's quantity crossed its level (0: never)
    extension_m: float                # now
    force_N: float                    # now
    grip_balls: int                   # the balls of each end (one per strand)


def reading(batch, f: int) -> Reading:
    fi, ff = batch.fi[f], batch.ff[f]
    broken = int(fi[L.FI_N_BROKEN])
    peak = float(ff[L.FF_PEAK_FORCE])
    return Reading(
        status=L.STATUS_NAMES[int(fi[L.FI_STATUS])], steps=int(fi[L.FI_STEP]), timestep_s=float(ff[L.FF_DT]),
        broken_bonds=broken, first_broken_bond=int(fi[L.FI_BROKEN_BOND]) if broken else None,
        failure_mode=L.MODE_NAMES[int(fi[L.FI_BREAK_MODE])], break_step=int(fi[L.FI_BREAK_STEP]) if broken else None,
        extension_at_break_m=float(ff[L.FF_EXT_BREAK]) if broken else None,
        peak_force_N=peak if np.isfinite(peak) else None, extension_at_peak_m=float(ff[L.FF_EXT_PEAK]),
        work_at_peak_J=float(ff[L.FF_WORK_PEAK]), reaction_at_peak_N=float(ff[L.FF_FORCE_FIXED_PEAK]),
        peak_step=int(fi[L.FI_PEAK_STEP]), crossing_extension_m=float(ff[L.FF_EXT_CROSS]),
        extension_m=float(ff[L.FF_EXT]), force_N=float(ff[L.FF_FORCE]), grip_balls=int(fi[L.FI_NGRIP]))


def records(batch, f: int) -> dict[str, np.ndarray]:
    """Fibre ``f``'s curve records by name (``layout.RECORD_NAMES``): step, extension [m], force [N],
    reaction (the fixed end's force) [N], tip (deflection) [m], twist [rad], kinetic (energy) [J]."""
    n = int(min(batch.fi[f, L.FI_REC_COUNT], batch.curve_records.shape[1]))
    rec = batch.curve_records[f, :n]
    return {name: rec[:, col] for col, name in enumerate(L.RECORD_NAMES)}


def ball_slice(batch, f: int) -> slice:
    b0, nb = batch.fi[f, L.FI_BALL0], batch.fi[f, L.FI_NBALL]
    return slice(int(b0), int(b0 + nb))


def bond_slice(batch, f: int) -> slice:
    b0, nb = batch.fi[f, L.FI_BOND0], batch.fi[f, L.FI_NBOND]
    return slice(int(b0), int(b0 + nb))


@dataclass(frozen=True)
class Balls:
    """Fibre ``f``'s balls now (views into the batch: copy to keep)."""

    pos: np.ndarray       # (n, 3) [m]
    vel: np.ndarray       # (n, 3) [m/s]
    spin: np.ndarray      # (n, 3) [rad/s]
    force: np.ndarray     # (n, 3) [N], of the last step
    radius: np.ndarray    # (n,) [m]
    mass: np.ndarray      # (n,) [kg]
    held: np.ndarray      # (n,) bool: some degree of freedom prescribed, or loaded
    time_s: float
    step: int


def balls(batch, f: int) -> Balls:
    bs = ball_slice(batch, f)
    table = batch.ball_table[batch.ball_type[bs]]
    step = int(batch.fi[f, L.FI_STEP])
    return Balls(pos=batch.pos[bs], vel=batch.vel[bs], spin=batch.spin[bs], force=batch.force[bs],
                 radius=table[:, L.BP_RADIUS], mass=table[:, L.BP_MASS], held=batch.ball_load[bs] >= 0,
                 time_s=step * float(batch.ff[f, L.FF_DT]), step=step)


@dataclass(frozen=True)
class Bonds:
    """Fibre ``f``'s bonds now: ball pairs (indices among the fibre's balls), stored forces and section."""

    pairs: np.ndarray           # (m, 2)
    broken: np.ndarray          # (m,) bool
    normal_force: np.ndarray    # (m,) [N], tension +
    shear_force: np.ndarray     # (m, 3) [N]
    twisting_moment: np.ndarray  # (m,) [N m]
    bending_moment: np.ndarray  # (m, 3) [N m]
    area: np.ndarray            # (m,) [m^2]
    radius: np.ndarray          # (m,) [m]
    inertia: np.ndarray         # (m,) [m^4]
    polar: np.ndarray           # (m,) [m^4]


def bonds(batch, f: int) -> Bonds:
    ks = bond_slice(batch, f)
    table = batch.bond_table[batch.bond_type[ks]]
    return Bonds(pairs=batch.bond_balls[ks] - batch.fi[f, L.FI_BALL0], broken=batch.bond_broken[ks] != L.MODE_NONE,
                 normal_force=batch.bond_scal[ks, L.BS_NORMAL], shear_force=batch.bond_vec[ks, L.BV_SHEAR],
                 twisting_moment=batch.bond_scal[ks, L.BS_TWIST], bending_moment=batch.bond_vec[ks, L.BV_BENDING],
                 area=table[:, L.BD_AREA], radius=table[:, L.BD_RADIUS], inertia=table[:, L.BD_INERTIA],
                 polar=table[:, L.BD_POLAR])
