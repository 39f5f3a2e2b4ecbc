"""fibre run's files: --vtk and --dump together get every frame, and the "wrote" line names every series."""
import re
import xml.etree.ElementTree as ET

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
              "vtk/contacts.pvd", "dump.lammpstrj", "dump.contacts.lammpstrj"):
        assert f in named
    assert all(f in out.files for f in named)
    assert all((out.folder / f).is_file() for f in named)
    # without the series it names only what was written
    plain = commands.run(scn, out=tmp_path / "p", plot=False)
    assert not [f for f in commands.run_named(plain.files) if re.match(r"(vtk/|dump)", f)]
