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
from . import readout


# The named inputs a specimen gives the engine (``Batch`` packs them into its columns).
BOND_INPUTS = ("kn_area", "ks_area", "ks_polar", "kn_inertia", "area", "inertia", "polar", "radius", "length0",
               "tensile_strength", "shear_strength")
CONTACT_INPUTS = ("kn", "ks", "friction", "reach")  # reach: ra + rb, the distance below which the pair touches
_BOND_COLUMNS = {"kn_area": L.BD_KNA, "ks_area": L.BD_KSA, "ks_polar": L.BD_KSJ, "kn_inertia": L.BD_KNI,
                 "area": L.BD_AREA, "inertia": L.BD_INERTIA, "polar": L.BD_POLAR, "radius": L.BD_RADIUS,
                 "length0": L.BD_LENGTH0}


@dataclass(frozen=True)
class Watch:
    """A stop rule on the grip: ``quantity`` ("extension" [m] or "force" [N]) reaching ``level``
    from below (``above``) or falling below it; then the fibre stops ("done") or pauses
    ("pause": its controller sets the next rule and resumes it). ``relative_to_peak``: the
    level is that fraction of the peak force so far."""

    quantity: str
    above: bool
    level: float
    relative_to_peak: bool = False
    then: str = "done"


@dataclass(frozen=True)
class Control:
    """Per-fibre settings of the loading controller, SI units."""

    dt: float                   # time step [s]
    damping: float              # local damping alpha
    max_steps: int
    record_every: int           # steps between curve records
    tdir: np.ndarray            # transverse direction for tip deflection
    stop_on_break: bool = False  # done at the first broken bond
    after_break: int = 0        # with stop_on_break: done this many steps after the first break
    watch: Watch | None = None
    static: str | None = None   # done when this ("tip" or "twist") is at rest: static_tol, three records running
    static_tol: float = 1e-7
    energy_check: bool = True   # diverged when free kinetic energy exceeds 100 x (initial + grip work)
    # the step up to which the specimen's load rates act (force + rate * t, t = min(step, ramp_steps) dt);
    # the loads hold from then on, and a static rule counts only from then on. None: they rise to the end.
    ramp_steps: int | None = None
    damping_from: int = 0       # local damping acts from this step on (before it, none)


def _watch_columns(fi: np.ndarray, ff: np.ndarray, watch: Watch | None) -> None:
    """Write ``watch`` into one fibre's rows."""
    if watch is None:
        fi[L.FI_WATCH] = L.Q_NONE
        return
    if watch.quantity not in ("extension", "force") or watch.then not in ("done", "pause"):
        raise ValueError(f"a watch is on 'extension' or 'force' and then 'done' or 'pause', not {watch}")
    fi[L.FI_WATCH] = L.QUANTITIES[watch.quantity]
    fi[L.FI_WATCH_SENSE] = 1 if watch.above else -1
    fi[L.FI_WATCH_PEAK] = int(watch.relative_to_peak)
    fi[L.FI_WATCH_THEN] = L.DONE if watch.then == "done" else L.PAUSED
    ff[L.FF_WATCH_LEVEL] = watch.level


def _step_count(n: int, name: str) -> int:
    """A count of steps for an int32 column."""
    if not 0 <= int(n) < 2**31:
        raise ValueError(f"Control.{name} must be a step count from 0 to 2^31 - 1, got {n}")
    return int(n)


def _offsets(counts: Sequence[int]) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)


def _table(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of ``rows`` and, for each row, its index among them (int32)."""
    if len(rows) == 0:
        return np.zeros((1, rows.shape[1])), np.zeros(0, dtype=np.int32)
    table, index = np.unique(rows, axis=0, return_inverse=True)
    return np.ascontiguousarray(table), index.reshape(-1).astype(np.int32)


def _require(prop: dict, names: tuple[str, ...], what: str) -> None:
    if set(prop) != set(names):
        raise ValueError(f"a specimen's {what} inputs are {sorted(names)}, got {sorted(prop)}")


def _bond_rows(prop: dict[str, np.ndarray]) -> np.ndarray:
    """(m, N_BOND_SHARED) rows of the bond table from a specimen's named bond inputs."""
    _require(prop, BOND_INPUTS, "bond")
    rows = np.zeros((len(prop["area"]), L.N_BOND_SHARED))
    for name, col in _BOND_COLUMNS.items():
        rows[:, col] = prop[name]
    rows[:, L.BD_INV_AREA] = 1.0 / prop["area"]
    rows[:, L.BD_R_OVER_I] = prop["radius"] / prop["inertia"]
    rows[:, L.BD_R_OVER_J] = prop["radius"] / prop["polar"]
    return rows


def _contact_rows(prop: dict[str, np.ndarray]) -> np.ndarray:
    """(c, N_CP) rows of the contact table from a specimen's named contact inputs."""
    _require(prop, CONTACT_INPUTS, "contact")
    rows = np.zeros((len(prop["kn"]), L.N_CP))
    rows[:, L.CP_KN], rows[:, L.CP_KS], rows[:, L.CP_MU] = prop["kn"], prop["ks"], prop["friction"]
    rows[:, L.CP_REACH2] = prop["reach"] ** 2
    return rows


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
        bc = cat([s.fix_translation * L.BC_TRANSLATION | s.fix_rotation * L.BC_ROTATION
                  for s in specimens]).astype(np.int32)
        ext = cat([np.stack([s.velocity, s.spin, s.force, s.moment, s.force_rate, s.moment_rate], axis=1)
                   for s in specimens]).astype(np.float64)
        loaded = np.flatnonzero((bc != 0) | (ext != 0.0).any(axis=(1, 2)))
        self.ball_load = np.full(len(bc), -1, dtype=np.int32)
        self.ball_load[loaded] = np.arange(len(loaded), dtype=np.int32)
        self.load_bc = bc[loaded]
        self.load_ext = ext[loaded].reshape(-1, L.N_EXT, 3)
        self.bond_balls = cat([s.bonds + o for s, o in zip(specimens, ball0)]).astype(np.int32).reshape(-1, 2)
        self.bond_table, self.bond_type = _table(cat([_bond_rows(s.bond_prop) for s in specimens]))
        self.bond_strength = np.ascontiguousarray(cat([
            np.stack([s.bond_prop["tensile_strength"], s.bond_prop["shear_strength"]], axis=1).reshape(-1, L.N_SG)
            for s in specimens]))
        con_balls = cat([s.contacts + o for s, o in zip(specimens, ball0)]).astype(np.int32).reshape(-1, 2)
        self.con_table, con_type = _table(cat([_contact_rows(s.contact_prop) for s in specimens]))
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
        self.spin = cat([s.spin0 for s in specimens]).astype(np.float64)
        self.force = np.zeros_like(self.pos)
        self.moment = np.zeros_like(self.pos)

        # bond and contact history; normals start along each pair's axis
        def normals(pairs):
            d = self.pos[pairs[:, 1]] - self.pos[pairs[:, 0]]
            return d / np.linalg.norm(d, axis=1, keepdims=True)

        self.bond_vec = np.zeros((len(self.bond_balls), L.N_BV, 3))
        self.bond_vec[:, L.BV_NORMAL] = normals(self.bond_balls) if len(self.bond_balls) else 0.0
        self.bond_scal = np.zeros((len(self.bond_balls), L.N_BS))
        self.bond_broken = np.zeros(len(self.bond_balls), dtype=np.int32)
        self.bond_cshear = np.zeros((len(self.bond_balls), 3))
        self.con_vec = np.zeros((len(self.con_balls), L.N_CV, 3))
        self.con_vec[:, L.CV_NORMAL] = normals(self.con_balls) if len(self.con_balls) else 0.0

        # per-fibre control and running measurements
        nf = len(specimens)
        self.fi = np.zeros((nf, L.N_FI), dtype=np.int32)
        self.ff = np.zeros((nf, L.N_FF))
        self.fi[:, L.FI_BALL0], self.fi[:, L.FI_NBALL] = ball0, nb
        self.fi[:, L.FI_BOND0], self.fi[:, L.FI_NBOND] = bond0, nbond
        self.fi[:, L.FI_CON0], self.fi[:, L.FI_NCON] = con0, ncon
        self.fi[:, L.FI_BROKEN_BOND] = -1
        self.fi[:, L.FI_REC_LAST] = -1
        for f, (s, c) in enumerate(zip(specimens, controls)):
            self.fi[f, L.FI_NGRIP] = s.strands
            self.fi[f, L.FI_STOP_ON_BREAK] = int(c.stop_on_break)
            self.fi[f, L.FI_AFTER_BREAK] = _step_count(c.after_break, "after_break")
            self.fi[f, L.FI_RAMP_END] = -1 if c.ramp_steps is None else _step_count(c.ramp_steps, "ramp_steps")
            self.fi[f, L.FI_DAMP_FROM] = _step_count(c.damping_from, "damping_from")
            _watch_columns(self.fi[f], self.ff[f], c.watch)
            self.fi[f, L.FI_STATIC] = L.QUANTITIES[c.static] if c.static else L.Q_NONE
            self.fi[f, L.FI_ENERGY_CHECK] = int(c.energy_check)
            self.fi[f, L.FI_MAX_STEPS] = c.max_steps
            self.fi[f, L.FI_REC_EVERY] = max(1, int(c.record_every))
            self.ff[f, L.FF_DT] = c.dt
            self.ff[f, L.FF_DAMPING] = c.damping
            self.ff[f, L.FF_STATIC_TOL] = c.static_tol
            self.ff[f, L.FF_DIR_X:L.FF_DIR_Z + 1] = s.axis
            self.ff[f, L.FF_TDIR_X:L.FF_TDIR_Z + 1] = c.tdir
            self.ff[f, L.FF_X0_X:L.FF_X0_Z + 1] = s.pos[-1]
        self.ff[:, L.FF_PEAK_FORCE] = -np.inf
        self.curve_records = np.zeros((nf, record_capacity, L.N_RC))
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

    @property
    def paused(self) -> np.ndarray:
        """(F,) fibres whose watch paused them, waiting for their controller."""
        return self.fi[:, L.FI_STATUS] == L.PAUSED

    # ---- control between launches (a test kind's controller) ----------
    def set_watch(self, f: int, watch: Watch | None) -> None:
        """Replace fibre ``f``'s watch."""
        _watch_columns(self.fi[f], self.ff[f], watch)

    def watch(self, f: int) -> Watch | None:
        """Fibre ``f``'s watch now."""
        fi, ff = self.fi[f], self.ff[f]
        if fi[L.FI_WATCH] == L.Q_NONE:
            return None
        quantity = next(k for k, v in L.QUANTITIES.items() if v == fi[L.FI_WATCH])
        return Watch(quantity, above=bool(fi[L.FI_WATCH_SENSE] > 0), level=float(ff[L.FF_WATCH_LEVEL]),
                     relative_to_peak=bool(fi[L.FI_WATCH_PEAK]), then="done" if fi[L.FI_WATCH_THEN] == L.DONE else "pause")

    def resume(self, f: int) -> None:
        """Let paused fibre ``f`` run on (it re-enters the step it paused at)."""
        if not self.paused[f]:
            raise ValueError(f"fibre {f} is not paused")
        self.fi[f, L.FI_STATUS] = L.RUNNING

    def finish(self, f: int) -> None:
        """End paused fibre ``f``: its test is done."""
        if not self.paused[f]:
            raise ValueError(f"fibre {f} is not paused")
        self.fi[f, L.FI_STATUS] = L.DONE

    def set_grip_velocity(self, f: int, velocity) -> None:
        """Prescribe ``velocity`` [m/s] (a vector) to fibre ``f``'s grip, its last balls (one per strand)."""
        last = self.fi[f, L.FI_BALL0] + self.fi[f, L.FI_NBALL]
        rows = self.ball_load[last - self.fi[f, L.FI_NGRIP]:last]
        if (rows < 0).any() or (self.load_bc[rows] & L.BC_TRANSLATION == 0).any():
            raise ValueError(f"fibre {f}'s grip has no prescribed velocity")
        self.load_ext[rows, L.EXT_VEL] = np.asarray(velocity, dtype=np.float64)

    def set_velocities(self, f: int, vel) -> None:
        """Set fibre ``f``'s ball velocities [m/s] ((n, 3); prescribed ones are kept as prescribed)."""
        self.vel[readout.ball_slice(self, f)] = vel

    # ---- named readings (engine/readout.py) ----------------------------
    def reading(self, f: int) -> "readout.Reading":
        return readout.reading(self, f)

    def records(self, f: int) -> dict[str, np.ndarray]:
        return readout.records(self, f)

    def balls(self, f: int) -> "readout.Balls":
        return readout.balls(self, f)

    def bonds(self, f: int) -> "readout.Bonds":
        return readout.bonds(self, f)

    def advance(self, n_steps: int) -> None:
        """Advance every running fibre by up to ``n_steps`` steps (one kernel launch)."""
        self._launch("advance", n_steps=int(n_steps))

    def _launch(self, name: str, **scalars) -> None:
        """Run kernel ``name`` on this batch's arrays (handed over once per batch, then used in place)."""
        from . import launch

        launch.run(name, {**vars(self), "rec": self.curve_records, "out": self._energy_out}, self._bound, **scalars)

    def run(self, chunk_steps: int = 20_000, progress: Callable[["Batch"], None] | None = None,
            on_pause: Callable[["Batch", int], None] | None = None) -> None:
        """Advance until every fibre has stopped, ``chunk_steps`` per launch.

        A fibre its watch paused is handed to ``on_pause(batch, f)`` between launches, which
        resumes or finishes it (without ``on_pause`` it stays paused).
        """
        while True:
            if on_pause is not None:
                for f in np.flatnonzero(self.paused):
                    on_pause(self, int(f))
            if not self.running.any():
                return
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
