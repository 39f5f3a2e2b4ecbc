"""LAMMPS-style text dump of the balls (``fibre run --dump``), for OVITO and the LAMMPS tools.

One snapshot per frame, in the layout of LAMMPS ``dump custom`` with
``dump_modify units yes time yes``::

    ITEM: UNITS                  (once, first frame: si)
    ITEM: TIME                   simulated time [s]
    ITEM: TIMESTEP               the step
    ITEM: NUMBER OF ATOMS
    ITEM: BOX BOUNDS ff ff ff    the balls' bounding box, radii included [m]
    ITEM: ATOMS id type x y z vx vy vz fx fy fz radius

Units are LAMMPS ``units si``: positions and radii in m, velocities in m/s,
forces in N. ``id`` runs from 1 at the fixed end; ``type`` is 1 for a free
ball and 2 for a ball with a prescribed motion or load (the grips). The
force is the resultant of the bonds and contacts on the ball at the frame's
last step (before local damping, without external loads: on a grip ball, the
reaction), as in ParaView's ``force`` field.

Beside it, ``<name>.contacts<suffix>`` (``dump.contacts.lammpstrj``) holds the ball pairs
touching at each frame in the layout of LAMMPS ``dump local``::

    ITEM: TIMESTEP / ITEM: NUMBER OF ENTRIES / ITEM: BOX BOUNDS ff ff ff
    ITEM: ENTRIES index id1 id2 bonded fn fsx fsy fsz overlap

with the ball ids of the main dump, bonded 1 for a bonded pair, the normal force kn x overlap
[N] (compression +), the shear force on the second ball [N] and the overlap [m]; and
``<name>.bonds<suffix>`` (``dump.bonds.lammpstrj``) every bond at each frame, in the same layout
with LAMMPS's label for bonds (``dump_modify label BONDS``: ITEM: NUMBER OF BONDS)::

    ITEM: BONDS index id1 id2 broken normal_stress shear_stress max_normal_stress max_shear_stress bending_moment

broken 1 for a broken bond, its stresses in Pa (Fn/A, |Fs|/A and the rim's maxima that its strength
is checked against, as in ParaView's bonds) and |Mb| [N m]. OVITO reads it as bonds with its LAMMPS
dump local reader, id1 and id2 mapped to the bond's two particle identifiers (docs: Visualising a run).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .vtk import bond_stresses


COLUMNS = ("id", "type", "x", "y", "z", "vx", "vy", "vz", "fx", "fy", "fz", "radius")
CONTACT_COLUMNS = ("index", "id1", "id2", "bonded", "fn", "fsx", "fsy", "fsz", "overlap")
BOND_COLUMNS = ("index", "id1", "id2", "broken", "normal_stress", "shear_stress", "max_normal_stress",
                "max_shear_stress", "bending_moment")


def contacts_path(path: Path) -> Path:
    """Where ``LammpsDump(path)`` writes the contacts: ``dump.lammpstrj`` -> ``dump.contacts.lammpstrj``."""
    return local_path(path, "contacts")


def local_path(path: Path, what: str) -> Path:
    """Where ``LammpsDump(path)`` writes its ``dump local`` files: ``dump.lammpstrj`` -> ``dump.<what>.lammpstrj``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.{what}{path.suffix}")
FREE, HELD = 1, 2


class LammpsDump:
    """Frames of fibre ``fibre`` of a batch appended to ``path`` (a new file)."""

    def __init__(self, path: Path, fibre: int = 0):
        self.path = Path(path)
        self.fibre = fibre
        self._fh = open(self.path, "x", encoding="ascii", newline="\n")  # a new file: never through a link
        self._contacts = open(contacts_path(self.path), "x", encoding="ascii", newline="\n")
        self._bonds = open(local_path(self.path, "bonds"), "x", encoding="ascii", newline="\n")
        self.count = 0
        self.last_step: int | None = None

    def snapshot(self, batch) -> None:
        """Append the current state as one frame (none when the step has not moved since the last)."""
        balls = batch.balls(self.fibre)
        step = balls.step
        if step == self.last_step:
            return
        pos, vel, force, radius = balls.pos, balls.vel, balls.force, balls.radius
        n = len(pos)
        kind = np.where(balls.held, HELD, FREE)
        lo, hi = (pos - radius[:, None]).min(axis=0), (pos + radius[:, None]).max(axis=0)
        head = [] if self.count else ["ITEM: UNITS", "si"]
        head += ["ITEM: TIME", f"{balls.time_s:.16g}", "ITEM: TIMESTEP", str(step),
                 "ITEM: NUMBER OF ATOMS", str(n), "ITEM: BOX BOUNDS ff ff ff",
                 *(f"{a:.16e} {b:.16e}" for a, b in zip(lo, hi)), "ITEM: ATOMS " + " ".join(COLUMNS)]
        self._fh.write("\n".join(head) + "\n")
        table = np.column_stack([np.arange(1, n + 1), kind, pos, vel, force, radius])
        np.savetxt(self._fh, table, fmt=["%d", "%d"] + ["%.10g"] * 10)
        touching = batch.contacts(self.fibre)
        _local(self._contacts, step, (lo, hi), "ENTRIES", CONTACT_COLUMNS, touching.pairs, 1,
               [touching.bonded, touching.normal_force, touching.shear_force, touching.overlap])
        bonds = batch.bonds(self.fibre)
        stresses = bond_stresses(bonds)
        _local(self._bonds, step, (lo, hi), "BONDS", BOND_COLUMNS, bonds.pairs, 1,
               [bonds.broken, *(stresses[c] for c in BOND_COLUMNS[4:])])
        self.count += 1
        self.last_step = step

    def close(self) -> None:
        self._fh.close()
        self._contacts.close()
        self._bonds.close()


def _local(fh, step: int, box, label: str, columns: Sequence[str], pairs: np.ndarray, flags: int,
           values: list) -> None:
    """One frame of a ``dump local`` file whose items are ``label`` (ENTRIES, BONDS): its header, then a row
    per pair (index from 1, the pair's ball ids, ``flags`` integer columns, then the values)."""
    lo, hi = box
    fh.write("\n".join(["ITEM: TIMESTEP", str(step), f"ITEM: NUMBER OF {label}", str(len(pairs)),
                        "ITEM: BOX BOUNDS ff ff ff", *(f"{a:.16e} {b:.16e}" for a, b in zip(lo, hi)),
                        f"ITEM: {label} " + " ".join(columns)]) + "\n")
    if len(pairs):
        rows = np.column_stack([np.arange(1, len(pairs) + 1), pairs + 1, *values])
        np.savetxt(fh, rows, fmt=["%d"] * (3 + flags) + ["%.10g"] * (rows.shape[1] - 3 - flags))


def read_local(path: Path) -> list[dict]:
    """The frames of a ``dump local`` file written by ``LammpsDump`` (contacts, bonds): per frame its
    step, box and the ENTRIES table by column name (NumPy arrays)."""
    lines = Path(path).read_text(encoding="ascii").splitlines()
    frames, i = [], 0
    while i < len(lines):
        head = lines[i:i + 9]
        label = head[2][len("ITEM: NUMBER OF "):] if len(head) > 2 else ""
        if len(head) < 9 or head[0] != "ITEM: TIMESTEP" or not head[2].startswith("ITEM: NUMBER OF ") \
                or not head[4].startswith("ITEM: BOX BOUNDS") or not head[8].startswith(f"ITEM: {label} "):
            raise ValueError(f"{path}: line {i + 1}: not a dump local frame")
        n, names = int(head[3]), head[8].split()[2:]
        table = np.loadtxt(lines[i + 9:i + 9 + n], ndmin=2).reshape(n, len(names))
        frames.append({"step": int(head[1]), "box": np.array([[float(v) for v in row.split()] for row in head[5:8]]),
                       "entries": {c: table[:, k] for k, c in enumerate(names)}})
        i += 9 + n
    return frames


def read(path: Path) -> list[dict]:
    """The frames of a dump written by ``LammpsDump``: per frame its time, step, box and the
    ATOMS table by column name (NumPy arrays). For tests and scripts; OVITO reads the file itself."""
    lines = Path(path).read_text(encoding="ascii").splitlines()
    frames, i, units = [], 0, None
    while i < len(lines):
        item = lines[i]
        if item == "ITEM: UNITS":
            units, i = lines[i + 1], i + 2
        elif item == "ITEM: TIME":
            frames.append({"units": units, "time_s": float(lines[i + 1])})
            i += 2
        elif item == "ITEM: TIMESTEP":
            if not frames or "step" in frames[-1]:
                frames.append({"units": units})
            frames[-1]["step"], i = int(lines[i + 1]), i + 2
        elif item == "ITEM: NUMBER OF ATOMS":
            frames[-1]["n"], i = int(lines[i + 1]), i + 2
        elif item.startswith("ITEM: BOX BOUNDS"):
            frames[-1]["box"] = np.array([[float(v) for v in lines[i + k].split()] for k in (1, 2, 3)])
            i += 4
        elif item.startswith("ITEM: ATOMS"):
            names = item.split()[2:]
            n = frames[-1]["n"]
            table = np.loadtxt(lines[i + 1:i + 1 + n], ndmin=2)
            frames[-1]["atoms"] = {c: table[:, k] for k, c in enumerate(names)}
            i += 1 + n
        else:
            raise ValueError(f"{path}: line {i + 1}: unexpected {item!r}")
    return frames
