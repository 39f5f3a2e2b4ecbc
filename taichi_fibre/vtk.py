"""ParaView output: balls and bonds every K steps as two .pvd time series (pyevtk).

balls.pvd: points at the ball centres (vertex cells) with velocity [m/s],
spin [rad/s], force [N] and radius [m]; bonds.pvd: one line per bond with
normal stress Fn/A and shear stress |Fs|/A [Pa] and a broken flag.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .engine import layout as L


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
        area = batch.bond_table[batch.bond_type[ks], L.BD_AREA]
        m = len(pairs)
        bname = f"bonds_{self.count:05d}"
        unstructuredGridToVTK(str(self.folder / bname), x, y, z, connectivity=pairs.reshape(-1).astype(np.int64),
                              offsets=np.arange(2, 2 * m + 1, 2), cell_types=np.full(m, VtkLine.tid),
                              cellData={"normal_stress": np.ascontiguousarray(batch.bond_scal[ks, L.BS_NORMAL] / area),
                                        "shear_stress": np.ascontiguousarray(
                                            np.linalg.norm(batch.bond_vec[ks, L.BV_SHEAR], axis=1) / area),
                                        "broken": np.ascontiguousarray((batch.bond_broken[ks] != 0).astype(np.float64))})
        self.bonds.addFile(filepath=str(self.folder / f"{bname}.vtu"), sim_time=t)
        self.count += 1

    def close(self) -> None:
        self.balls.save()
        self.bonds.save()
