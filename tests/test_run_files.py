"""fibre run's files: --vtk and --dump together get every frame, and the "wrote" line names every series."""
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from conftest import scenario
from taichi_fibre import commands, dump


def pvd_times(path):
    return [float(d.get("timestep")) for d in ET.parse(path).getroot().iter("DataSet")]


def contact_steps(path):
    lines = path.read_text(encoding="ascii").splitlines()
    return [int(lines[i + 1]) for i, line in enumerate(lines) if line == "ITEM: TIMESTEP"]


@pytest.mark.parametrize("every", [None, (50, 50), (50, 100)], ids=["defaults", "equal", "multiple"])
def test_vtk_and_dump_together_get_all_their_frames(tmp_path, every):
    """Both series at the same interval (the defaults: about 40 frames each) get the same frames; at
    intervals one a multiple of the other, the sparser one gets every other frame of the denser. (At one
    speed: a scheduled pull's pause puts the launches after it off the multiples.)"""
    scn = scenario(fibre={"length": "5 mm"}, solver={"grip_schedule": False})
    vtk_every, dump_every = every or (None, None)
    out = commands.run(scn, out=tmp_path / "o", vtk=True, dump=True, vtk_every=vtk_every, dump_every=dump_every,
                       plot=False)
    folder = out.folder
    frames = dump.read(folder / commands.DUMP_FILE)
    steps = [f["step"] for f in frames]
    times = pvd_times(folder / "vtk" / "balls.pvd")
    assert len(times) >= 10
    assert pvd_times(folder / "vtk" / "contacts.pvd") == times == pvd_times(folder / "vtk" / "bonds.pvd")
    assert contact_steps(folder / "dump.contacts.lammpstrj") == steps
    assert [f["step"] for f in dump.read_local(folder / "dump.bonds.lammpstrj")] == steps
    dt = out.result.timestep_s
    at = [round(t / dt) for t in times]
    if every is None or every[0] == every[1]:
        assert at == steps  # the same frames
    else:
        assert set(steps) <= set(at) and len(at) - 1 <= 2 * (len(steps) - 1) <= len(at) + 1
    assert steps == sorted(set(steps)) and steps[-1] == int(out.result.steps)


def test_the_wrote_line_names_the_contact_series(tmp_path):
    scn = scenario(fibre={"length": "5 mm"})
    out = commands.run(scn, out=tmp_path / "o", vtk=True, dump=True, plot=False)
    named = commands.run_named(out.files)
    for f in ("result.json", "curve.csv", "scenario.resolved.yaml", "vtk/balls.pvd", "vtk/bonds.pvd",
              "vtk/contacts.pvd", "dump.lammpstrj", "dump.contacts.lammpstrj", "dump.bonds.lammpstrj"):
        assert f in named
    assert all(f in out.files for f in named)
    assert all((out.folder / f).is_file() for f in named)
    # without the series it names only what was written
    plain = commands.run(scn, out=tmp_path / "p", plot=False)
    assert not [f for f in commands.run_named(plain.files) if re.match(r"(vtk/|dump)", f)]


def test_the_bonds_dump_holds_every_bond_with_its_ids_broken_flag_and_stresses(tmp_path):
    """dump.bonds.lammpstrj, read back as the LAMMPS dump local format it is (OVITO's bonds): every frame
    lists every bond once by the main dump's ball ids, the last frame the broken bond; its stresses
    are the ParaView bonds' (the same frame), and before the break the axial stress is that of the
    force the grip reads, within the balance of a quasi-static pull."""
    import vtk as _vtk  # the test extra
    from vtk.util.numpy_support import vtk_to_numpy

    scn = scenario(fibre={"length": "5 mm"})
    out = commands.run(scn, out=tmp_path / "o", vtk=True, dump=True, plot=False)
    folder = out.folder
    atoms = dump.read(folder / commands.DUMP_FILE)
    frames = dump.read_local(folder / "dump.bonds.lammpstrj")
    assert len(frames) == len(atoms) >= 2
    n = atoms[0]["n"]
    for f in frames:
        e = f["entries"]
        assert list(e) == list(dump.BOND_COLUMNS) and len(e["index"]) == n - 1
        assert sorted(zip(e["id1"], e["id2"])) == [(i, i + 1) for i in range(1, n)]  # ids of the main dump
    assert frames[0]["entries"]["broken"].sum() == 0
    assert frames[-1]["entries"]["broken"].sum() == out.result.broken_bonds >= 1
    files = [d.get("file") for d in ET.parse(folder / "vtk" / "bonds.pvd").getroot().iter("DataSet")]
    reader = _vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(folder / "vtk" / files[-1]))
    reader.Update()
    paraview = vtk_to_numpy(reader.GetOutput().GetCellData().GetArray("max_normal_stress"))
    np.testing.assert_allclose(frames[-1]["entries"]["max_normal_stress"], paraview, rtol=1e-9, atol=1e-3)
    before = frames[-2]["entries"]["normal_stress"]
    area = np.pi * (scn.fibre.diameter / 2) ** 2
    force = np.interp(frames[-2]["step"], out.result.curve.step, out.result.curve.force_N)
    assert np.all(np.abs(before * area / force - 1) < 0.05)
