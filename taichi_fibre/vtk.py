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
        from pyevtk.hl import unstructuredGridToVTK
        from pyevtk.vtk import VtkLine, VtkVertex

        balls, bonds = batch.balls(self.fibre), batch.bonds(self.fibre)
        x, y, z = (np.ascontiguousarray(balls.pos[:, i]) for i in range(3))
        n = len(x)
        vec = lambda a: tuple(np.ascontiguousarray(a[:, i]) for i in range(3))  # noqa: E731
        name = f"balls_{self.count:05d}"
        unstructuredGridToVTK(str(self.folder / name), x, y, z, connectivity=np.arange(n), offsets=np.arange(1, n + 1),
                              cell_types=np.full(n, VtkVertex.tid),
                              pointData={"velocity": vec(balls.vel), "spin": vec(balls.spin), "force": vec(balls.force),
                                         "radius": np.ascontiguousarray(balls.radius)})
        t = balls.time_s
        self.balls.addFile(filepath=str(self.folder / f"{name}.vtu"), sim_time=t)
        pairs = bonds.pairs
        m = len(pairs)
        cells = {k: np.ascontiguousarray(v) for k, v in bond_stresses(bonds).items()}
        cells["broken"] = np.ascontiguousarray(bonds.broken.astype(np.float64))
        bname = f"bonds_{self.count:05d}"
        unstructuredGridToVTK(str(self.folder / bname), x, y, z, connectivity=pairs.reshape(-1).astype(np.int64),
                              offsets=np.arange(2, 2 * m + 1, 2), cell_types=np.full(m, VtkLine.tid),
                              cellData=cells)
        self.bonds.addFile(filepath=str(self.folder / f"{bname}.vtu"), sim_time=t)
        touching = batch.contacts(self.fibre)
        k = len(touching.pairs)
        fs = touching.shear_force
        cname = f"contacts_{self.count:05d}"
        unstructuredGridToVTK(str(self.folder / cname), x, y, z,
                              connectivity=touching.pairs.reshape(-1).astype(np.int64),
                              offsets=np.arange(2, 2 * k + 1, 2, dtype=np.int64), cell_types=np.full(k, VtkLine.tid),
                              cellData={"normal_force": np.ascontiguousarray(touching.normal_force),
                                        "shear_force": vec(fs),
                                        "shear_force_magnitude": np.ascontiguousarray(np.linalg.norm(fs, axis=1)),
                                        "overlap": np.ascontiguousarray(touching.overlap),
                                        "bonded": np.ascontiguousarray(touching.bonded.astype(np.float64))})
        self.contacts.addFile(filepath=str(self.folder / f"{cname}.vtu"), sim_time=t)
        self.count += 1

    def close(self) -> None:
        self.balls.save()
        self.bonds.save()
        self.contacts.save()
