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
[N] (compression +), the shear force on the second ball [N] and the overlap [m].
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


COLUMNS = ("id", "type", "x", "y", "z", "vx", "vy", "vz", "fx", "fy", "fz", "radius")
CONTACT_COLUMNS = ("index", "id1", "id2", "bonded", "fn", "fsx", "fsy", "fsz", "overlap")


def contacts_path(path: Path) -> Path:
    """Where ``LammpsDump(path)`` writes the contacts: ``dump.lammpstrj`` -> ``dump.contacts.lammpstrj``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.contacts{path.suffix}")
FREE, HELD = 1, 2


class LammpsDump:
    """Frames of fibre ``fibre`` of a batch appended to ``path`` (a new file)."""

    def __init__(self, path: Path, fibre: int = 0):
        self.path = Path(path)
        self.fibre = fibre
        self._fh = open(self.path, "x", encoding="ascii", newline="\n")  # a new file: never through a link
        self._contacts = open(contacts_path(self.path), "x", encoding="ascii", newline="\n")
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
        k = len(touching.pairs)
        self._contacts.write("\n".join([
            "ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ENTRIES", str(k), "ITEM: BOX BOUNDS ff ff ff",
            *(f"{a:.16e} {b:.16e}" for a, b in zip(lo, hi)), "ITEM: ENTRIES " + " ".join(CONTACT_COLUMNS)]) + "\n")
        if k:
            rows = np.column_stack([np.arange(1, k + 1), touching.pairs + 1, touching.bonded, touching.normal_force,
                                    touching.shear_force, touching.overlap])
            np.savetxt(self._contacts, rows, fmt=["%d"] * 4 + ["%.10g"] * 5)
        self.count += 1
        self.last_step = step

    def close(self) -> None:
        self._fh.close()
        self._contacts.close()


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
