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
    reaction (the fixed end's force) [N], tip (deflection) [m], twist [rad], kinetic (energy) [J],
    contacts (the ball pairs touching, bonded or not)."""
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


@dataclass(frozen=True)
class Contacts:
    """Fibre ``f``'s ball pairs touching now (ra + rb above their distance), bonded or not."""

    pairs: np.ndarray         # (k, 2) indices among the fibre's balls, first < second for an unbonded pair
    bonded: np.ndarray        # (k,) bool: the pair is (or was) bonded; its contact acts beside the bond
    overlap: np.ndarray       # (k,) ra + rb - distance [m]
    normal_force: np.ndarray  # (k,) kn x overlap [N], compression +
    shear_force: np.ndarray   # (k, 3) the stored shear force on the second ball [N]
    position: np.ndarray      # (k, 3) the contact point [m]


def contacts(batch, f: int) -> Contacts:
    """The pairs touching at the balls' positions now. The list the kernel keeps was built for the
    positions at the start of the last step; when the balls may since have closed a gap left out
    of it, the unbonded pairs are found again here (``state.near_pairs``), their shear history from
    the list."""
    from .state import near_pairs

    b0 = int(batch.fi[f, L.FI_BALL0])
    c0, nc = int(batch.fi[f, L.FI_CON0]), int(batch.fi[f, L.FI_NCON])
    ks = bond_slice(batch, f)
    radius = batch.ball_table[batch.ball_type, L.BP_RADIUS]
    free, free_shear = batch.con_balls[c0:c0 + nc].astype(np.int64), batch.con_vec[c0:c0 + nc, L.CV_SHEAR]
    if 2.0 * batch.ff[f, L.FF_TRAVEL] >= batch.ff[f, L.FF_CON_GAP]:
        bs = ball_slice(batch, f)
        found = near_pairs(batch.pos[bs], radius[bs], batch.bond_balls[ks] - b0, 1.0) + b0
        n = np.int64(len(batch.pos))
        listed, wanted = free[:, 0] * n + free[:, 1], found[:, 0] * n + found[:, 1]
        order = np.argsort(listed)
        at = order[np.minimum(np.searchsorted(listed[order], wanted), max(len(listed) - 1, 0))] if len(listed) \
            else np.zeros(len(found), dtype=np.int64)
        kept = (listed[at] == wanted) if len(listed) else np.zeros(len(found), dtype=bool)
        shear = np.zeros((len(found), 3))
        shear[kept] = free_shear[at[kept]]
        free, free_shear = found, shear
    ctype, ct0, nct = batch.ball_ctype, batch.fi[f, L.FI_CT0], batch.fi[f, L.FI_NCT]
    free_rows = ct0 + ctype[free[:, 0]] * nct + ctype[free[:, 1]]
    pairs = np.concatenate([batch.bond_balls[ks], free]).astype(np.int64)
    rows = np.concatenate([batch.bond_contact[ks], free_rows]).astype(np.int64)
    shear = np.concatenate([batch.bond_cshear[ks], free_shear])
    bonded = np.arange(len(pairs)) < len(pairs) - len(free)
    xa, xb = batch.pos[pairs[:, 0]], batch.pos[pairs[:, 1]]
    sep = xb - xa
    d2 = sep[:, 0] * sep[:, 0] + sep[:, 1] * sep[:, 1] + sep[:, 2] * sep[:, 2]  # as the kernel sums it
    dist = np.sqrt(d2)
    table = batch.con_table[rows]
    touch = (rows >= 0) & (d2 < table[:, L.CP_REACH2])
    ra, rb = radius[pairs[:, 0]], radius[pairs[:, 1]]
    n = (xb - xa) / np.where(dist > 0, dist, 1.0)[:, None]
    point = xa + n * (ra + 0.5 * (dist - ra - rb))[:, None]
    overlap = table[:, L.CP_REACH] - dist
    return Contacts(pairs=pairs[touch] - b0, bonded=bonded[touch], overlap=overlap[touch],
                    normal_force=(table[:, L.CP_KN] * overlap)[touch], shear_force=shear[touch], position=point[touch])


def contact_list(batch, f: int) -> np.ndarray:
    """(p, 2) the unbonded pairs in fibre ``f``'s contact list (indices among its balls), the
    broad phase's candidates of the last step: closer than ra + rb + skin when it was built."""
    c0, nc = int(batch.fi[f, L.FI_CON0]), int(batch.fi[f, L.FI_NCON])
    return batch.con_balls[c0:c0 + nc].astype(np.int64) - int(batch.fi[f, L.FI_BALL0])
