"""The full model in plain NumPy, vectorised over fibres of equal ball count.

An independent second implementation of the engine's step (parallel bonds,
ball contacts, local damping, central differences) used by the benchmarks
as a baseline and by tests/test_numpy_reference.py as a cross-check of the
Taichi kernels. Arrays are (F, n, 3) for balls and (F, m, 3) for pairs. It
reads a batch's arrays as they lie, so it lives in the engine beside them.
"""
from __future__ import annotations

import numpy as np

from . import layout as L

_SIGMA_C, _TAU_C = L.N_BOND_SHARED + L.SG_TENSION, L.N_BOND_SHARED + L.SG_SHEAR  # strengths after the shared columns


def _loads(batch) -> tuple[np.ndarray, np.ndarray]:
    """Per ball: the mask of prescribed degrees of freedom (N,) and the loads (N, N_EXT, 3)."""
    bc = np.zeros(len(batch.ball_load), dtype=np.int32)
    ext = np.zeros((len(batch.ball_load), L.N_EXT, 3))
    has = batch.ball_load >= 0
    bc[has], ext[has] = batch.load_bc[batch.ball_load[has]], batch.load_ext[batch.ball_load[has]]
    return bc, ext


def _rows_dot(a, b):
    return np.einsum("...k,...k->...", a, b)


def _carry(v, n_old, n_new, angle):
    k = np.cross(n_old, n_new)
    c = _rows_dot(n_old, n_new)[..., None]
    w = v + np.cross(k, v) + np.cross(k, np.cross(k, v)) / (1.0 + c)
    w = w - _rows_dot(w, n_new)[..., None] * n_new
    return w * np.cos(angle)[..., None] + np.cross(n_new, w) * np.sin(angle)[..., None]


class NumpyChains:
    """State of F identical-topology chains taken from an engine Batch (copied)."""

    def __init__(self, batch):
        nf = batch.n_fibres
        nb = int(batch.fi[0, L.FI_NBALL])
        self.shape = (nf, nb)
        r = lambda a: a.reshape(nf, -1, *a.shape[1:]).copy()  # noqa: E731
        self.pos, self.vel, self.spin = r(batch.pos), r(batch.vel), r(batch.spin)
        bc, ext = _loads(batch)
        self.prop, self.bc, self.ext = r(batch.ball_table[batch.ball_type]), r(bc), r(ext)
        ball0 = batch.fi[0, L.FI_BALL0]
        self.bonds = batch.bond_balls[: int(batch.fi[0, L.FI_NBOND])] - ball0
        self.bprop = r(np.concatenate([batch.bond_table[batch.bond_type], batch.bond_strength], axis=1))
        self.bvec, self.bscal, self.broken = r(batch.bond_vec), r(batch.bond_scal), r(batch.bond_broken)
        # every contact candidate in one list: the bonded pairs the engine keeps with their bonds, then
        # the unbonded pairs within two contact distances at the start (a fixed list: for short runs)
        from .state import near_pairs

        on_bond = batch.bond_contact[: int(batch.fi[0, L.FI_NBOND])] >= 0
        radius0 = batch.ball_table[batch.ball_type[ball0:ball0 + nb], L.BP_RADIUS]
        free = np.concatenate([near_pairs(self.pos[f], radius0, self.bonds, 2.0) for f in range(nf)])
        free = np.unique(free, axis=0) if len(free) else free.reshape(0, 2)
        self.cons = np.concatenate([self.bonds[on_bond], free]).astype(np.int64)
        bonded = batch.bond_contact >= 0
        cvec = np.zeros((len(batch.bond_balls), L.N_CV, 3))
        cvec[:, L.CV_SHEAR], cvec[:, L.CV_NORMAL] = batch.bond_cshear, batch.bond_vec[:, L.BV_NORMAL]
        rows = np.stack([batch.fi[f, L.FI_CT0] + batch.ball_ctype[batch.fi[f, L.FI_BALL0] + free[:, 0]]
                         * batch.fi[f, L.FI_NCT] + batch.ball_ctype[batch.fi[f, L.FI_BALL0] + free[:, 1]]
                         for f in range(nf)]).astype(np.int64)
        self.cprop = np.concatenate([r(batch.con_table[batch.bond_contact[bonded]]), batch.con_table[rows]], axis=1)
        free_vec = np.zeros((nf, len(free), L.N_CV, 3))
        d = self.pos[:, free[:, 1]] - self.pos[:, free[:, 0]]
        free_vec[:, :, L.CV_NORMAL] = d / np.linalg.norm(d, axis=-1, keepdims=True)
        self.cvec = np.concatenate([r(cvec[bonded]), free_vec], axis=1)
        self.dt = batch.ff[:, L.FF_DT][:, None]
        self.alpha = batch.ff[:, L.FF_DAMPING][:, None, None]
        self.steps = batch.fi[:, L.FI_STEP].astype(np.int64)  # per fibre, for the ramped loads
        self.ramp_end = batch.fi[:, L.FI_RAMP_END].astype(np.int64)
        self.damp_from = batch.fi[:, L.FI_DAMP_FROM].astype(np.int64)

    @property
    def shear_force(self) -> np.ndarray:
        """(F, m, 3) the bonds' stored shear forces [N]."""
        return self.bvec[:, :, L.BV_SHEAR]

    @property
    def bending_moment(self) -> np.ndarray:
        """(F, m, 3) the bonds' stored bending moments [N m]."""
        return self.bvec[:, :, L.BV_BENDING]

    def _pair(self, ia, ib):
        """Geometry and relative motion of ball pairs: centres, normal, distance, contact point,
        spins, relative displacement at the contact point over dt, mean spin angle about the normal."""
        dt = self.dt
        radius = self.prop[..., L.BP_RADIUS]
        xa, xb = self.pos[:, ia], self.pos[:, ib]
        d = xb - xa
        dist = np.linalg.norm(d, axis=-1)
        n = d / dist[..., None]
        ra, rb = radius[:, ia], radius[:, ib]
        xc = xa + n * (ra + 0.5 * (dist - ra - rb))[..., None]
        wa, wb = self.spin[:, ia], self.spin[:, ib]
        vrel = (self.vel[:, ib] + np.cross(wb, xc - xb)) - (self.vel[:, ia] + np.cross(wa, xc - xa))
        return xa, xb, n, dist, xc, wa, wb, vrel * dt[..., None], 0.5 * _rows_dot(wa + wb, n) * dt

    def step(self) -> None:
        dt = self.dt
        force = np.zeros_like(self.pos)
        moment = np.zeros_like(self.pos)
        radius = self.prop[..., L.BP_RADIUS]

        # parallel bonds
        ia, ib = self.bonds[:, 0], self.bonds[:, 1]
        xa, xb, n, dist, xc, wa, wb, du, angle = self._pair(ia, ib)
        p = self.bprop
        fs = _carry(self.bvec[:, :, L.BV_SHEAR], self.bvec[:, :, L.BV_NORMAL], n, angle)
        mb = _carry(self.bvec[:, :, L.BV_BENDING], self.bvec[:, :, L.BV_NORMAL], n, angle)
        fn = p[..., L.BD_KNA] * (dist - p[..., L.BD_LENGTH0])
        dus = du - _rows_dot(du, n)[..., None] * n
        fs = fs - p[..., L.BD_KSA, None] * dus
        dth = (wb - wa) * dt[..., None]
        dtn = _rows_dot(dth, n)
        mt = self.bscal[..., L.BS_TWIST] - p[..., L.BD_KSJ] * dtn
        mb = mb - p[..., L.BD_KNI, None] * (dth - dtn[..., None] * n)
        sigma = fn / p[..., L.BD_AREA] + np.linalg.norm(mb, axis=-1) * p[..., L.BD_RADIUS] / p[..., L.BD_INERTIA]
        tau = np.linalg.norm(fs, axis=-1) / p[..., L.BD_AREA] + np.abs(mt) * p[..., L.BD_RADIUS] / p[..., L.BD_POLAR]
        intact = self.broken == 0
        breaks = intact & ((sigma >= p[..., _SIGMA_C]) | (tau >= p[..., _TAU_C]))
        live = intact[..., None]
        f_b = np.where(live, -fn[..., None] * n + fs, 0.0)
        m_b = np.where(live, mt[..., None] * n + mb, 0.0)
        keep = (intact & ~breaks)[..., None]
        self.bvec[:, :, L.BV_SHEAR] = np.where(keep, fs, 0.0)
        self.bvec[:, :, L.BV_BENDING] = np.where(keep, mb, 0.0)
        self.bvec[:, :, L.BV_NORMAL] = np.where(intact[..., None], n, self.bvec[:, :, L.BV_NORMAL])
        self.bscal[..., L.BS_NORMAL] = np.where(keep[..., 0], fn, 0.0)
        self.bscal[..., L.BS_TWIST] = np.where(keep[..., 0], mt, 0.0)
        self.broken = np.where(breaks, 1, self.broken)
        for arr, idx, val in ((force, ib, f_b), (force, ia, -f_b),
                              (moment, ib, m_b + np.cross(xc - xb, f_b)), (moment, ia, -m_b - np.cross(xc - xa, f_b))):
            np.add.at(arr, (slice(None), idx), val)

        # ball contacts, compression only, Coulomb friction
        ca, cb = self.cons[:, 0], self.cons[:, 1]
        xa, xb, n, dist, xc, wa, wb, du, angle = self._pair(ca, cb)
        overlap = radius[:, ca] + radius[:, cb] - dist
        touch = overlap > 0.0
        fs = self.cvec[:, :, L.CV_SHEAR]
        fs = np.where((_rows_dot(fs, fs) > 0)[..., None], _carry(fs, self.cvec[:, :, L.CV_NORMAL], n, angle), fs)
        fnc = self.cprop[..., L.CP_KN] * overlap
        fs = fs - self.cprop[..., L.CP_KS, None] * (du - _rows_dot(du, n)[..., None] * n)
        limit = self.cprop[..., L.CP_MU] * fnc
        mag = np.linalg.norm(fs, axis=-1)
        fs = np.where((mag > limit)[..., None], fs * (limit / np.where(mag > 0, mag, 1.0))[..., None], fs)
        f_c = np.where(touch[..., None], fnc[..., None] * n + fs, 0.0)
        self.cvec[:, :, L.CV_SHEAR] = np.where(touch[..., None], fs, 0.0)
        self.cvec[:, :, L.CV_NORMAL] = np.where(touch[..., None], n, self.cvec[:, :, L.CV_NORMAL])
        for arr, idx, val in ((force, cb, f_c), (force, ca, -f_c),
                              (moment, cb, np.cross(xc - xb, f_c)), (moment, ca, -np.cross(xc - xa, f_c))):
            np.add.at(arr, (slice(None), idx), val)

        # law of motion with local damping and prescribed dofs; loads rise at their rates up to the ramp's end
        a = np.where((self.steps < self.damp_from)[:, None, None], 0.0, self.alpha)
        ramp = np.where(self.ramp_end >= 0, np.minimum(self.steps, self.ramp_end), self.steps)
        t = (ramp * dt[:, 0])[:, None, None]
        ftot = force + (self.ext[:, :, L.EXT_FORCE] + self.ext[:, :, L.EXT_FORCE_RATE] * t)
        ftot = ftot - a * np.abs(ftot) * np.sign(self.vel)
        mtot = moment + (self.ext[:, :, L.EXT_MOMENT] + self.ext[:, :, L.EXT_MOMENT_RATE] * t)
        mtot = mtot - a * np.abs(mtot) * np.sign(self.spin)
        trans = (self.bc & L.BC_TRANSLATION).astype(bool)[..., None]
        rot = (self.bc & L.BC_ROTATION).astype(bool)[..., None]
        self.vel = np.where(trans, self.ext[:, :, L.EXT_VEL],
                            self.vel + ftot * (dt[..., None] / self.prop[..., L.BP_MASS, None]))
        self.spin = np.where(rot, self.ext[:, :, L.EXT_SPIN],
                             self.spin + mtot * (dt[..., None] / self.prop[..., L.BP_INERTIA, None]))
        self.pos = self.pos + self.vel * dt[..., None]
        self.steps = self.steps + 1
