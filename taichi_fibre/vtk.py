"""ParaView output: balls and bonds every K steps as two .pvd time series (pyevtk).

balls.pvd: points at the ball centres (vertex cells) with velocity [m/s],
spin [rad/s], force [N] and radius [m]; bonds.pvd: one line per bond with,
in Pa, the axial stress Fn/A, the mean shear stress |Fs|/A, and the maximum
normal and shear stresses on the bond's rim that its strength is checked
against (Potyondy & Cundall 2004, Eq. 15: sigma_max = Fn/A + |Mb| R/I,
tau_max = |Fs|/A + |Mt| R/J, with the bending moment Mb and the twisting
moment Mt), the bending moment |Mb| [N m] and a broken flag; contacts.pvd: one
line per pair of balls touching (between their centres) with the normal force
kn x overlap [N] (compression +), the shear force [N] (a vector, on the second
ball) and its magnitude, the overlap [m] and a bonded flag (a bonded pair's
contact acts beside its bond).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np



def bond_stresses(bonds) -> dict[str, np.ndarray]:
    """The stresses of ``bonds`` (``batch.bonds(f)``) from their stored forces and moments [Pa]:
    ``normal_stress`` Fn/A (tension +), ``shear_stress`` |Fs|/A, ``max_normal_stress``
    Fn/A + |Mb| R/I and ``max_shear_stress`` |Fs|/A + |Mt| R/J (the kernel's failure check,
    laws.bond_failure), and ``bending_moment`` |Mb| [N m]."""
    area, r_over_i, r_over_j = bonds.area, bonds.radius / bonds.inertia, bonds.radius / bonds.polar
    fn, mt = bonds.normal_force, bonds.twisting_moment
    fs = np.linalg.norm(bonds.shear_force, axis=1)
    mb = np.linalg.norm(bonds.bending_moment, axis=1)
    return {"normal_stress": fn / area, "shear_stress": fs / area,
            "max_normal_stress": fn / area + mb * r_over_i, "max_shear_stress": fs / area + np.abs(mt) * r_over_j,
            "bending_moment": mb}


def write_grid(path: Path, pos: np.ndarray, cells: np.ndarray, cell_type: int, cell_data: dict | None = None,
               point_data: dict | None = None) -> None:
    """``path``.vtu: an unstructured grid of the points ``pos`` (n, 3) and the cells ``cells`` (k, m), each
    of m points, of VTK type ``cell_type``, with data per cell and per point (arrays, or tuples of three
    for vectors). As pyevtk's ``unstructuredGridToVTK`` writes it, but a grid without cells (a frame
    without contacts) is one too: pyevtk gives that piece no NumberOfCells, and VTK will not read it."""
    from pyevtk.vtk import VtkFile, VtkUnstructuredGrid

    k, m = cells.shape
    x, y, z = (np.ascontiguousarray(pos[:, i], dtype=np.float64) for i in range(3))
    arrays = [("connectivity", np.ascontiguousarray(cells.reshape(-1), dtype=np.int64)),
              ("offsets", np.arange(m, m * k + 1, m, dtype=np.int64)), ("types", np.full(k, cell_type, dtype=np.uint8))]
    data = {"Point": point_data or {}, "Cell": cell_data or {}}
    w = VtkFile(str(path), VtkUnstructuredGrid)
    w.openGrid()
    w.openPiece(npoints=len(x), ncells=str(k))  # a string: pyevtk takes a count of 0 for "none given"
    w.openElement("Points")
    w.addData("points", (x, y, z))
    w.closeElement("Points")
    w.openElement("Cells")
    for name, a in arrays:
        w.addData(name, a)
    w.closeElement("Cells")
    for where, fields in data.items():
        if fields:
            w.openData(where, scalars=next((n for n, a in fields.items() if isinstance(a, np.ndarray)), None),
                       vectors=next((n for n, a in fields.items() if isinstance(a, tuple)), None))
            for name, a in fields.items():
                w.addData(name, a)
            w.closeData(where)
    w.closePiece()
    w.closeGrid()
    w.appendData((x, y, z))
    for _, a in arrays:
        w.appendData(a)
    for fields in data.values():
        for a in fields.values():
            w.appendData(a)
    w.save()


class VtkSeries:
    def __init__(self, folder: Path, fibre: int = 0):
        from pyevtk.vtk import VtkGroup

        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.fibre = fibre
        self.balls = VtkGroup(str(self.folder / "balls"))
        self.bonds = VtkGroup(str(self.folder / "bonds"))
        self.contacts = VtkGroup(str(self.folder / "contacts"))
        self.count = 0

    def snapshot(self, batch) -> None:
        from pyevtk.vtk import VtkLine, VtkVertex

        balls, bonds = batch.balls(self.fibre), batch.bonds(self.fibre)
        pos = balls.pos
        column = np.ascontiguousarray
        vec = lambda a: tuple(column(a[:, i]) for i in range(3))  # noqa: E731
        t = balls.time_s
        frames = []
        name = f"balls_{self.count:05d}"
        write_grid(self.folder / name, pos, np.arange(len(pos)).reshape(-1, 1), VtkVertex.tid,
                   point_data={"velocity": vec(balls.vel), "spin": vec(balls.spin), "force": vec(balls.force),
                               "radius": column(balls.radius)})
        frames.append((self.balls, name))
        cells = {k: column(v) for k, v in bond_stresses(bonds).items()}
        cells["broken"] = column(bonds.broken.astype(np.float64))
        name = f"bonds_{self.count:05d}"
        write_grid(self.folder / name, pos, bonds.pairs, VtkLine.tid, cell_data=cells)
        frames.append((self.bonds, name))
        touching = batch.contacts(self.fibre)
        fs = touching.shear_force
        name = f"contacts_{self.count:05d}"
        write_grid(self.folder / name, pos, touching.pairs.reshape(-1, 2), VtkLine.tid,
                   cell_data={"normal_force": column(touching.normal_force), "shear_force": vec(fs),
                              "shear_force_magnitude": column(np.linalg.norm(fs, axis=1)),
                              "overlap": column(touching.overlap), "bonded": column(touching.bonded.astype(np.float64))})
        frames.append((self.contacts, name))
        for group, name in frames:
            group.addFile(filepath=str(self.folder / f"{name}.vtu"), sim_time=t)
        self.count += 1

    def close(self) -> None:
        self.balls.save()
        self.bonds.save()
        self.contacts.save()
