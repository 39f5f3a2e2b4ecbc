"""A batch of specimens in one set of arrays, and the loop that advances it.

Static topology and material (ball and bond properties, pairs), dynamic
state (positions, velocities, spins) and bond history (stored forces and
moments, broken flags) are kept apart. Arrays are built once in NumPy and
handed to the kernels as ndarrays: no per-element Python loops, no re-JIT.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from . import layout as L


@dataclass(frozen=True)
class Control:
    """Per-fibre settings of the loading controller, SI units."""

    dt: float                   # time step [s]
    damping: float              # local damping alpha
    stop: int                   # layout.STOP_*
    max_steps: int
    record_every: int           # steps between curve records
    tdir: np.ndarray            # transverse direction for tip deflection
    target_stress: float = 0.0  # [Pa], STOP_TARGET_STRESS
    area: float = 1.0           # fibre cross-section for stress [m^2]
    load_drop: float = 0.1      # STOP_LOAD_DROP
    static_tol: float = 1e-7    # STOP_STATIC
    measure: int = L.MEASURE_EXTENSION


def _offsets(counts: Sequence[int]) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)


def _table(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of ``rows`` and, for each row, its index among them (int32)."""
    if len(rows) == 0:
        return np.zeros((1, rows.shape[1])), np.zeros(0, dtype=np.int32)
    table, index = np.unique(rows, axis=0, return_inverse=True)
    return np.ascontiguousarray(table), index.reshape(-1).astype(np.int32)


def _find(keys: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """For each query, the index of the key equal to it, or -1 (keys distinct)."""
    if len(keys) == 0:
        return np.full(len(queries), -1)
    order = np.argsort(keys, kind="stable")
    at = order[np.minimum(np.searchsorted(keys, queries, sorter=order), len(keys) - 1)]
    return np.where(keys[at] == queries, at, -1)


class Batch:
    """Many independent specimens advanced together by one compiled kernel."""

    def __init__(self, specimens: Sequence, controls: Sequence[Control], record_capacity: int):
        if len(specimens) != len(controls) or not specimens:
            raise ValueError("a batch needs one control per specimen, and at least one specimen")
        nb = [s.n_balls for s in specimens]
        nbond = [len(s.bonds) for s in specimens]
        ncon = [len(s.contacts) for s in specimens]
        ball0, bond0, con0 = _offsets(nb), _offsets(nbond), _offsets(ncon)
        cat = np.concatenate

        # static topology and material: shared rows in tables, per-item rows only where items differ
        self.ball_table, self.ball_type = _table(cat([
            np.stack([s.mass, s.inertia, s.radius, 1.0 / s.mass, 1.0 / s.inertia], axis=1) for s in specimens]))
        bc = cat([s.bc for s in specimens]).astype(np.int32)
        ext = cat([s.ext for s in specimens]).astype(np.float64)
        loaded = np.flatnonzero((bc != 0) | (ext != 0.0).any(axis=(1, 2)))
        self.ball_load = np.full(len(bc), -1, dtype=np.int32)
        self.ball_load[loaded] = np.arange(len(loaded), dtype=np.int32)
        self.load_bc = bc[loaded]
        self.load_ext = ext[loaded].reshape(-1, L.N_EXT, 3)
        self.bond_balls = cat([s.bonds + o for s, o in zip(specimens, ball0)]).astype(np.int32).reshape(-1, 2)
        bond_prop = cat([s.bond_prop for s in specimens]).reshape(-1, L.N_BOND_PROP)
        self.bond_table, self.bond_type = _table(bond_prop[:, :L.N_BOND_SHARED])
        self.bond_strength = np.ascontiguousarray(bond_prop[:, L.N_BOND_SHARED:])
        con_balls = cat([s.contacts + o for s, o in zip(specimens, ball0)]).astype(np.int32).reshape(-1, 2)
        self.con_table, con_type = _table(cat([s.contact_prop for s in specimens]).reshape(-1, L.N_CONTACT_PROP))
        # a candidate pair that is also a bond goes with the bond
        nball = np.int64(sum(nb))
        which = _find(self.bond_balls[:, 0].astype(np.int64) * nball + self.bond_balls[:, 1],
                      con_balls[:, 0].astype(np.int64) * nball + con_balls[:, 1])
        on_bond = which >= 0
        self.bond_contact = np.full(len(self.bond_balls), -1, dtype=np.int32)
        self.bond_contact[which[on_bond]] = con_type[on_bond]
        self.con_balls = np.ascontiguousarray(con_balls[~on_bond])
        self.con_type = np.ascontiguousarray(con_type[~on_bond])
        free_counts = [int((~on_bond[o:o + c]).sum()) for o, c in zip(con0, ncon)]
        ncon, con0 = free_counts, _offsets(free_counts)

        # dynamic state
        self.pos = cat([s.pos for s in specimens]).astype(np.float64)
        self.vel = cat([s.vel0 for s in specimens]).astype(np.float64)
        self.spin = np.zeros_like(self.pos)
        self.force = np.zeros_like(self.pos)
        self.moment = np.zeros_like(self.pos)

        # bond and contact history; normals start along each pair's axis
        def normals(pairs):
            d = self.pos[pairs[:, 1]] - self.pos[pairs[:, 0]]
            return d / np.linalg.norm(d, axis=1, keepdims=True)

        self.bond_vec = np.zeros((len(self.bond_balls), L.N_BOND_VEC, 3))
        self.bond_vec[:, L.BV_NORMAL] = normals(self.bond_balls) if len(self.bond_balls) else 0.0
        self.bond_scal = np.zeros((len(self.bond_balls), L.N_BOND_SCAL))
        self.bond_broken = np.zeros(len(self.bond_balls), dtype=np.int32)
        self.bond_cshear = np.zeros((len(self.bond_balls), 3))
        self.con_vec = np.zeros((len(self.con_balls), L.N_CONTACT_VEC, 3))
        self.con_vec[:, L.CV_NORMAL] = normals(self.con_balls) if len(self.con_balls) else 0.0

        # per-fibre control and running measurements
        nf = len(specimens)
        self.fi = np.zeros((nf, L.N_FI), dtype=np.int32)
        self.ff = np.zeros((nf, L.N_FF))
        self.fi[:, L.FI_BALL0], self.fi[:, L.FI_NBALL] = ball0, nb
        self.fi[:, L.FI_BOND0], self.fi[:, L.FI_NBOND] = bond0, nbond
        self.fi[:, L.FI_CON0], self.fi[:, L.FI_NCON] = con0, ncon
        self.fi[:, L.FI_BROKEN_BOND] = -1
        for f, (s, c) in enumerate(zip(specimens, controls)):
            self.fi[f, L.FI_STOP] = c.stop
            self.fi[f, L.FI_MAX_STEPS] = c.max_steps
            self.fi[f, L.FI_REC_EVERY] = max(1, int(c.record_every))
            self.fi[f, L.FI_MEASURE] = c.measure
            self.fi[f, L.FI_NGRIP] = getattr(s, "strands", 1)
            self.ff[f, L.FF_DT] = c.dt
            self.ff[f, L.FF_DAMPING] = c.damping
            self.ff[f, L.FF_TARGET_STRESS] = c.target_stress
            self.ff[f, L.FF_AREA] = c.area
            self.ff[f, L.FF_LOAD_DROP] = c.load_drop
            self.ff[f, L.FF_STATIC_TOL] = c.static_tol
            self.ff[f, L.FF_DIR_X:L.FF_DIR_Z + 1] = s.axis
            self.ff[f, L.FF_TDIR_X:L.FF_TDIR_Z + 1] = c.tdir
            self.ff[f, L.FF_X0_X:L.FF_X0_Z + 1] = s.pos[-1]
        self.ff[:, L.FF_PEAK_FORCE] = -np.inf
        self.records = np.zeros((nf, record_capacity, L.N_REC))
        self._energy_out = np.zeros((nf, 2))
        self._bound: dict = {}  # kernel launches with this batch's arrays bound (AOT backend)

    @property
    def n_fibres(self) -> int:
        return len(self.fi)

    @property
    def steps(self) -> np.ndarray:
        """(F,) steps each fibre has advanced."""
        return self.fi[:, L.FI_STEP]

    @property
    def running(self) -> np.ndarray:
        return self.fi[:, L.FI_STATUS] == L.RUNNING

    def ball_props(self) -> np.ndarray:
        """(N, N_BALL_PROP): each ball's row of the ball table."""
        return self.ball_table[self.ball_type]

    def bond_props(self) -> np.ndarray:
        """(M, N_BOND_PROP): each bond's properties as a specimen lays them out."""
        return np.concatenate([self.bond_table[self.bond_type], self.bond_strength], axis=1)

    def loads(self) -> tuple[np.ndarray, np.ndarray]:
        """Per ball: the mask of prescribed degrees of freedom (N,) and the loads (N, N_EXT, 3)."""
        bc = np.zeros(len(self.ball_load), dtype=np.int32)
        ext = np.zeros((len(self.ball_load), L.N_EXT, 3))
        has = self.ball_load >= 0
        bc[has], ext[has] = self.load_bc[self.ball_load[has]], self.load_ext[self.ball_load[has]]
        return bc, ext

    def advance(self, n_steps: int) -> None:
        """Advance every running fibre by up to ``n_steps`` steps (one kernel launch)."""
        self._launch("advance", int(n_steps))

    def _launch(self, name: str, *scalars: int) -> None:
        """Run kernel ``name`` of ``solver`` on this batch's arrays, by the backend ``runtime`` set up."""
        from . import runtime

        rt = runtime.current() or runtime.init()
        arrays = {**vars(self), "rec": self.records, "out": self._energy_out}
        if rt.backend == "aot":
            if name not in self._bound:  # arrays are handed over once per batch, in place
                from . import aot

                self._bound[name] = aot.load().bind(name, arrays)
            self._bound[name](*scalars)
        else:
            import inspect

            from . import solver

            kernel = getattr(solver, name)
            params = list(inspect.signature(kernel).parameters)
            names = params[:len(params) - len(scalars)]
            kernel(*[arrays[a] for a in names], *scalars)

    def run(self, chunk_steps: int = 20_000, progress: Callable[["Batch"], None] | None = None) -> None:
        """Advance until every fibre has stopped, ``chunk_steps`` per launch."""
        while self.running.any():
            self.advance(chunk_steps)
            if progress is not None:
                progress(self)

    def state(self) -> dict[str, np.ndarray]:
        """Every array of the batch (inputs, state, history, records): a checkpoint."""
        return {k: v for k, v in vars(self).items() if isinstance(v, np.ndarray)}

    def restore(self, saved: dict[str, np.ndarray]) -> None:
        """Continue from ``state()`` of a batch built from the same specimens (arrays copied in place)."""
        mine = self.state()
        if set(saved) != set(mine) or any(saved[k].shape != v.shape or saved[k].dtype != v.dtype
                                          for k, v in mine.items()):
            raise ValueError("the checkpoint was written by another batch layout")
        for k, v in mine.items():
            v[...] = saved[k]

    def energies(self) -> np.ndarray:
        """(F, 2): kinetic and bond strain energy per fibre [J]."""
        self._launch("energies")
        return self._energy_out.copy()

    def ball_slice(self, f: int) -> slice:
        b0, nb = self.fi[f, L.FI_BALL0], self.fi[f, L.FI_NBALL]
        return slice(int(b0), int(b0 + nb))

    def bond_slice(self, f: int) -> slice:
        b0, nb = self.fi[f, L.FI_BOND0], self.fi[f, L.FI_NBOND]
        return slice(int(b0), int(b0 + nb))
