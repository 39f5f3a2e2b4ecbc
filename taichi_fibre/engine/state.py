"""A batch of specimens in one set of arrays, and the loop that advances it.

Static topology and material (ball and bond properties, pairs), dynamic
state (positions, velocities, spins) and bond history (stored forces and
moments, broken flags) are kept apart. Arrays are built once in NumPy and
handed to the kernels as ndarrays: no per-element Python loops, no re-JIT.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from . import layout as L
from . import readout


# The named inputs a specimen gives the engine (``Batch`` packs them into its columns).
BOND_INPUTS = ("kn_area", "ks_area", "ks_polar", "kn_inertia", "area", "inertia", "polar", "radius", "length0",
               "tensile_strength", "shear_strength")
# per ball: its contact stiffnesses kn, ks [N/m] and friction; a pair's are the two balls' in
# series and the smaller friction (``pair_contacts``); it touches below ra + rb
CONTACT_INPUTS = ("kn", "ks", "friction")
# The broad phase: the list margin, a fraction of the smallest radius; the grid's cells are
# CELL_RADII largest radii wide (two balls in cells that are not neighbours are at least
# CELL_RADII - 2 largest radii apart); each fibre's list starts with room for
# CONTACTS_PER_BALL pairs per ball and grows when it must.
SKIN_RADII = 0.5
# A fibre whose time step leaves its contacts out (Control.uncounted_contacts) is stopped
# (status "uncounted_contact") once a pair overlaps by more than this fraction of ra + rb: the
# laid-out neighbours of a strand touch to within rounding, and a contact that grows
# unstable grows past it.
UNCOUNTED_OVERLAP = 1e-9
CELL_RADII = 4.0
# One launch of ``Batch.run`` is sized to take about LAUNCH_S of wall time [s]; the first is
# sized for FIRST_LAUNCH_BALL_STEPS_S ball-steps a second (the slow end of one core), the
# others from the launches before.
LAUNCH_S = 0.2
FIRST_LAUNCH_BALL_STEPS_S = 2e6
CONTACTS_PER_BALL = 1
_BOND_COLUMNS = {"kn_area": L.BD_KNA, "ks_area": L.BD_KSA, "ks_polar": L.BD_KSJ, "kn_inertia": L.BD_KNI,
                 "area": L.BD_AREA, "inertia": L.BD_INERTIA, "polar": L.BD_POLAR, "radius": L.BD_RADIUS,
                 "length0": L.BD_LENGTH0}


@dataclass(frozen=True)
class Watch:
    """A stop rule on the grip: ``quantity`` ("extension" [m] or "force" [N]) reaching ``level``
    from below (``above``) or falling below it; then the fibre stops ("done") or pauses
    ("pause": its controller sets the next rule and resumes it). ``relative_to_peak``: the
    level is that fraction of the peak force so far, watched once a bond has broken (a load drop:
    before any break the force can dip only by the fibre's own motion, as a crimp's slack start does)."""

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
    # the time step counts the bonds only: stop the fibre (status "uncounted_contact") if any
    # contact overlaps by more than UNCOUNTED_OVERLAP (ra + rb)
    uncounted_contacts: bool = False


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
    # runs of bitwise-equal rows first (a strand's balls and bonds mostly repeat the last one):
    # np.unique then sorts one row per run, not every row
    bits = np.ascontiguousarray(rows, dtype=np.float64).view(np.uint64)
    new = np.concatenate([[True], (bits[1:] != bits[:-1]).any(axis=1)])
    if new.sum() == 1:  # one run: one row (np.unique's cost on a specimen of equal balls)
        return np.array(rows[:1], dtype=np.float64), np.zeros(len(rows), dtype=np.int32)
    table, index = np.unique(rows[new], axis=0, return_inverse=True)
    return np.ascontiguousarray(table), index.reshape(-1)[np.cumsum(new) - 1].astype(np.int32)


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


def pair_contacts(prop: dict[str, np.ndarray], radius: np.ndarray, pairs: np.ndarray) -> dict[str, np.ndarray]:
    """The linear contact of ball pairs from the balls' named contact inputs (PFC 4.0): kn and ks
    of the two balls in series [N/m], the smaller friction, and reach = ra + rb [m]."""
    a, b = pairs[:, 0], pairs[:, 1]
    ka, kb, sa, sb = prop["kn"][a], prop["kn"][b], prop["ks"][a], prop["ks"][b]
    return {"kn": ka * kb / (ka + kb), "ks": sa * sb / (sa + sb),
            "friction": np.minimum(prop["friction"][a], prop["friction"][b]), "reach": radius[a] + radius[b]}


def pairs_within(pos: np.ndarray, reach: float) -> np.ndarray:
    """(p, 2) every ball pair (a < b) whose centres are closer than ``reach``: balls sorted into
    cubic cells of side ``reach``, each ball against the 27 cells around its own (NumPy only,
    which is cheap to import: this runs in every plan)."""
    n = len(pos)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    cell = np.floor((pos - pos.min(axis=0)) / reach).astype(np.int64) + 1  # a margin of one cell
    dims = cell.max(axis=0) + 2
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    found = []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                near = key + (dx * dims[1] + dy) * dims[2] + dz
                lo = np.searchsorted(sorted_key, near, "left")
                count = np.searchsorted(sorted_key, near, "right") - lo
                a = np.repeat(np.arange(n), count)
                within = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
                b = order[np.repeat(lo, count) + within]
                keep = a < b
                found.append(np.stack([a[keep], b[keep]], axis=1))
    pairs = np.concatenate(found)
    d2 = ((pos[pairs[:, 1]] - pos[pairs[:, 0]]) ** 2).sum(axis=1)
    return pairs[d2 < reach * reach]


def near_pairs(pos: np.ndarray, radius: np.ndarray, bonds: np.ndarray, factor: float) -> np.ndarray:
    """(p, 2) the unbonded ball pairs (a < b) whose centres are within ``factor`` (ra + rb), in order."""
    pairs = pairs_within(pos, 2.0 * factor * float(np.max(radius)))
    dist = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1)
    pairs = pairs[dist <= factor * (radius[pairs[:, 0]] + radius[pairs[:, 1]])]
    if len(bonds):
        n = np.int64(len(pos))
        b = np.sort(np.asarray(bonds, dtype=np.int64), axis=1)
        pairs = pairs[~np.isin(pairs[:, 0] * n + pairs[:, 1], b[:, 0] * n + b[:, 1])]
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _contact_types(s) -> tuple[np.ndarray, np.ndarray]:
    """A specimen's contact types: each ball's (local) type and the (NCT^2, N_CP) pair table, row ta NCT + tb."""
    prop = s.contact_prop
    _require(prop, CONTACT_INPUTS, "contact")
    balls = np.stack([np.asarray(prop[k], dtype=np.float64) for k in CONTACT_INPUTS] + [s.radius], axis=1)
    if len(balls) != s.n_balls:
        raise ValueError(f"a specimen's contact inputs are per ball ({s.n_balls}), got {len(balls)}")
    kinds, ctype = _table(balls)
    nct = len(kinds)
    ta, tb = np.divmod(np.arange(nct * nct), nct)
    per = {k: kinds[:, i] for i, k in enumerate(CONTACT_INPUTS)}
    pc = pair_contacts(per, kinds[:, len(CONTACT_INPUTS)], np.stack([ta, tb], axis=1))
    rows = np.zeros((nct * nct, L.N_CP))
    rows[:, L.CP_KN], rows[:, L.CP_KS], rows[:, L.CP_MU] = pc["kn"], pc["ks"], pc["friction"]
    rows[:, L.CP_REACH2], rows[:, L.CP_REACH] = pc["reach"] ** 2, pc["reach"]
    return ctype, rows


def _partners(bonds: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Each ball's bonded partners: (n + 1,) offsets into the partners, sorted by ball."""
    both = np.concatenate([bonds, bonds[:, ::-1]]) if len(bonds) else np.zeros((0, 2), dtype=np.int64)
    order = np.lexsort((both[:, 1], both[:, 0]))
    both = both[order]
    start = np.searchsorted(both[:, 0], np.arange(n + 1)).astype(np.int32)
    partners = both[:, 1].astype(np.int32)
    return start, partners if len(partners) else np.zeros(1, dtype=np.int32)


def _hash_size(nb: int) -> int:
    """Buckets of a specimen's hashed grid: a power of two, at least twice its balls."""
    return 1 << max(4, int(2 * nb - 1).bit_length())


class Batch:
    """Many independent specimens advanced together by one compiled kernel."""

    def __init__(self, specimens: Sequence, controls: Sequence[Control], record_capacity: int):
        if len(specimens) != len(controls) or not specimens:
            raise ValueError("a batch needs one control per specimen, and at least one specimen")
        nb = [s.n_balls for s in specimens]
        nbond = [len(s.bonds) for s in specimens]
        ball0, bond0 = _offsets(nb), _offsets(nbond)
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
        # contacts: per specimen a block of pair laws; each bonded pair's contact goes with its bond
        ct0, nct, ctypes, con_rows = 0, [], [], []
        self.bond_contact = np.zeros(len(self.bond_balls), dtype=np.int32)
        for s, b in zip(specimens, bond0):
            ctype, rows = _contact_types(s)
            ctypes.append(ctype)
            con_rows.append(rows)
            k = int(round(np.sqrt(len(rows))))
            nct.append(k)
            if len(s.bonds):
                self.bond_contact[b:b + len(s.bonds)] = ct0 + ctype[s.bonds[:, 0]] * k + ctype[s.bonds[:, 1]]
            ct0 += len(rows)
        self.ball_ctype = cat(ctypes).astype(np.int32)
        self.con_table = np.ascontiguousarray(cat(con_rows))
        self.ball_partner0, self.partners = _partners(self.bond_balls.astype(np.int64), int(sum(nb)))
        nhash = [_hash_size(n) for n in nb]
        self.grid_start = np.zeros(sum(h + 1 for h in nhash), dtype=np.int32)
        self.grid_balls = np.zeros(sum(nb), dtype=np.int32)
        self.ball_hash = np.zeros(sum(nb), dtype=np.int32)
        self._contact_arrays([max(8, CONTACTS_PER_BALL * n) for n in nb])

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

        # per-fibre control and running measurements
        nf = len(specimens)
        self.fi = np.zeros((nf, L.N_FI), dtype=np.int32)
        self.ff = np.zeros((nf, L.N_FF))
        self.fi[:, L.FI_BALL0], self.fi[:, L.FI_NBALL] = ball0, nb
        self.fi[:, L.FI_BOND0], self.fi[:, L.FI_NBOND] = bond0, nbond
        self.fi[:, L.FI_CON0], self.fi[:, L.FI_CON_CAP] = _offsets(self._con_caps), self._con_caps
        self.fi[:, L.FI_CT0], self.fi[:, L.FI_NCT] = _offsets([k * k for k in nct]), nct
        self.fi[:, L.FI_HASH0], self.fi[:, L.FI_NHASH] = _offsets([h + 1 for h in nhash]), nhash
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
            self.ff[f, L.FF_UNCOUNTED] = (1.0 - UNCOUNTED_OVERLAP) ** 2 if c.uncounted_contacts else -1.0
            self.ff[f, L.FF_DIR_X:L.FF_DIR_Z + 1] = s.axis
            self.ff[f, L.FF_TDIR_X:L.FF_TDIR_Z + 1] = c.tdir
            self.ff[f, L.FF_X0_X:L.FF_X0_Z + 1] = s.pos[-1]
            self.ff[f, L.FF_SPAN] = np.linalg.norm(s.pos[-1] - s.pos[0])
            r_max, r_min = float(np.max(s.radius)), float(np.min(s.radius))
            self.ff[f, L.FF_CELL] = CELL_RADII * r_max
            self.ff[f, L.FF_SKIN] = SKIN_RADII * r_min
            self.ff[f, L.FF_FAR_GAP] = (CELL_RADII - 2.0) * r_max
        self.ff[:, L.FF_PEAK_FORCE] = -np.inf
        self.curve_records = np.zeros((nf, record_capacity, L.N_RC))
        self._energy_out = np.zeros((nf, 2))
        self._bound: dict = {}  # kernel launches with this batch's arrays bound (AOT backend)

    def _contact_arrays(self, caps, keep: bool = False) -> None:
        """(Re)allocate the fibres' contact lists with room for ``caps`` pairs each; ``keep``: carry
        the pairs in use over."""
        caps = [int(c) for c in caps]
        total = max(1, sum(caps))
        old = (self.con_balls, self.con_type, self.con_vec) if keep else None
        self.con_balls = np.zeros((total, 2), dtype=np.int32)
        self.con_type = np.zeros(total, dtype=np.int32)
        self.con_vec = np.zeros((total, L.N_CV, 3))
        self.new_balls = np.zeros((total, 2), dtype=np.int32)
        self.new_vec = np.zeros((total, L.N_CV, 3))
        if keep:
            start = _offsets(caps)
            for f in range(self.n_fibres):
                a, n = int(self.fi[f, L.FI_CON0]), int(self.fi[f, L.FI_NCON])
                b = int(start[f])
                self.con_balls[b:b + n], self.con_type[b:b + n], self.con_vec[b:b + n] = (x[a:a + n] for x in old)
            self.fi[:, L.FI_CON0], self.fi[:, L.FI_CON_CAP] = start, caps
            self._bound.clear()  # the kernels are bound to the arrays they were handed
        self._con_caps = caps

    def _grow_contacts(self) -> bool:
        """Room for the lists the last launch could not hold (``FI_CON_NEED``); False if none was short."""
        need = self.fi[:, L.FI_CON_NEED]
        if not need.any():
            return False
        caps = [max(int(c), int(1.5 * n) + 8) if n > 0 else int(c) for c, n in zip(self.fi[:, L.FI_CON_CAP], need)]
        self._contact_arrays(caps, keep=True)
        self.fi[:, L.FI_CON_NEED] = 0
        return True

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

    def contacts(self, f: int) -> "readout.Contacts":
        return readout.contacts(self, f)

    def contact_list(self, f: int) -> np.ndarray:
        return readout.contact_list(self, f)

    def advance(self, n_steps: int) -> None:
        """Advance every running fibre by up to ``n_steps`` steps (one kernel launch, and another
        for the fibres whose contact list had to grow)."""
        self.fi[:, L.FI_STOP_AT] = np.minimum(self.fi[:, L.FI_STEP].astype(np.int64) + int(n_steps), 2**31 - 1)
        self._launch("advance", n_steps=int(n_steps))
        while self._grow_contacts():
            self._launch("advance", n_steps=int(n_steps))

    def _launch(self, name: str, **scalars) -> None:
        """Run kernel ``name`` on this batch's arrays (handed over once per batch, then used in place)."""
        from . import launch

        launch.run(name, {**vars(self), "rec": self.curve_records, "out": self._energy_out}, self._bound, **scalars)

    def run(self, chunk_steps: int = 20_000, progress: Callable[["Batch"], None] | None = None,
            on_pause: Callable[["Batch", int], None] | None = None, launch_s: float | None = None) -> None:
        """Advance until every fibre has stopped, ``progress(batch)`` after every ``chunk_steps`` steps.

        A chunk is advanced in launches of about ``launch_s`` of wall time each (sized from the
        launches before; None: ``LAUNCH_S``), so that Ctrl-C, which Python handles between launches, acts at once
        and a fibre its watch paused waits no longer than that. A chunk ends early when a fibre
        pauses or every fibre has stopped; the paused fibre is handed to ``on_pause(batch, f)``,
        which resumes or finishes it (without ``on_pause`` it stays paused). The numbers do not
        depend on the launches' sizes (each fibre advances by its own step count).
        """
        launch_s = LAUNCH_S if launch_s is None else launch_s
        size = max(1, min(chunk_steps, int(launch_s * FIRST_LAUNCH_BALL_STEPS_S / max(1, len(self.pos)))))
        while True:
            if on_pause is not None:
                for f in np.flatnonzero(self.paused):
                    on_pause(self, int(f))
            if not self.running.any():
                return
            done = 0
            while done < chunk_steps:
                n = min(size, chunk_steps - done)
                start = time.perf_counter()
                self.advance(n)
                took = time.perf_counter() - start
                done += n
                # the next launch's size: this one's rate, changed at most fourfold at a time
                size = max(1, min(chunk_steps, 4 * n, max(n // 4, int(n * launch_s / max(took, 1e-9)))))
                if self.paused.any() or not self.running.any():
                    break
            if progress is not None:
                progress(self)

    def state(self) -> dict[str, np.ndarray]:
        """Every array of the batch (inputs, state, history, records): a checkpoint."""
        return {k: v for k, v in vars(self).items() if isinstance(v, np.ndarray)}

    def restore(self, saved: dict[str, np.ndarray]) -> None:
        """Continue from ``state()`` of a batch built from the same specimens (arrays copied in place)."""
        if "fi" in saved and "con_balls" in saved and len(saved["con_balls"]) != len(self.con_balls):
            self._contact_arrays(saved["fi"][:, L.FI_CON_CAP])  # a checkpoint of a batch whose lists grew
            self._bound.clear()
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
