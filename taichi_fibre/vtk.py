"""ParaView output: balls and bonds every K steps as two .pvd time series (pyevtk).

balls.pvd: points at the ball centres (vertex cells) with velocity [m/s],
spin [rad/s], force [N] and radius [m]; bonds.pvd: one line per bond with,
in Pa, the axial stress Fn/A, the mean shear stress |Fs|/A, and the maximum
normal and shear stresses on the bond's rim that its strength is checked
against (Potyondy & Cundall 2004, Eq. 15: sigma_max = Fn/A + |Mb| R/I,
tau_max = |Fs|/A + |Mt| R/J, with the bending moment Mb and the twisting
moment Mt), the bending moment |Mb| [N m] and a broken flag.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .engine import layout as L


def bond_stresses(batch, bonds: slice) -> dict[str, np.ndarray]:
    """The stresses of ``bonds`` (a slice of the batch's bonds) from their stored forces and moments [Pa]:
    ``normal_stress`` Fn/A (tension +), ``shear_stress`` |Fs|/A, ``max_normal_stress``
    Fn/A + |Mb| R/I and ``max_shear_stress`` |Fs|/A + |Mt| R/J (the kernel's failure check,
    laws.bond_failure), and ``bending_moment`` |Mb| [N m]."""
    table = batch.bond_table[batch.bond_type[bonds]]
    area, r_over_i, r_over_j = table[:, L.BD_AREA], table[:, L.BD_R_OVER_I], table[:, L.BD_R_OVER_J]
    fn, mt = batch.bond_scal[bonds, L.BS_NORMAL], batch.bond_scal[bonds, L.BS_TWIST]
    fs = np.linalg.norm(batch.bond_vec[bonds, L.BV_SHEAR], axis=1)
    mb = np.linalg.norm(batch.bond_vec[bonds, L.BV_BENDING], axis=1)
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
        self.count = 0

    def snapshot(self, batch) -> None:
        from pyevtk.hl import unstructuredGridToVTK
        from pyevtk.vtk import VtkLine, VtkVertex

        f = self.fibre
        bs, ks = batch.ball_slice(f), batch.bond_slice(f)
        x, y, z = (np.ascontiguousarray(batch.pos[bs, i]) for i in range(3))
        n = len(x)
        vec = lambda a: tuple(np.ascontiguousarray(a[bs, i]) for i in range(3))  # noqa: E731
        name = f"balls_{self.count:05d}"
        unstructuredGridToVTK(str(self.folder / name), x, y, z, connectivity=np.arange(n), offsets=np.arange(1, n + 1),
                              cell_types=np.full(n, VtkVertex.tid),
                              pointData={"velocity": vec(batch.vel), "spin": vec(batch.spin), "force": vec(batch.force),
                                         "radius": np.ascontiguousarray(batch.ball_table[batch.ball_type[bs], L.BP_RADIUS])})
        t = float(batch.fi[f, L.FI_STEP] * batch.ff[f, L.FF_DT])
        self.balls.addFile(filepath=str(self.folder / f"{name}.vtu"), sim_time=t)
        pairs = batch.bond_balls[ks] - batch.fi[f, L.FI_BALL0]
        m = len(pairs)
        cells = {k: np.ascontiguousarray(v) for k, v in bond_stresses(batch, ks).items()}
        cells["broken"] = np.ascontiguousarray((batch.bond_broken[ks] != 0).astype(np.float64))
        bname = f"bonds_{self.count:05d}"
        unstructuredGridToVTK(str(self.folder / bname), x, y, z, connectivity=pairs.reshape(-1).astype(np.int64),
                              offsets=np.arange(2, 2 * m + 1, 2), cell_types=np.full(m, VtkLine.tid),
                              cellData=cells)
        self.bonds.addFile(filepath=str(self.folder / f"{bname}.vtu"), sim_time=t)
        self.count += 1

    def close(self) -> None:
        self.balls.save()
        self.bonds.save()
