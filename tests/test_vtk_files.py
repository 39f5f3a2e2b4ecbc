"""The ParaView files every run writes read back with VTK's own XML reader: every frame of every
series, frames without contacts included, for a single fibre, a yarn and a crossing."""
import xml.etree.ElementTree as ET

import pytest
from typer.testing import CliRunner

from conftest import SCENARIOS
from taichi_fibre_cli.app import app

vtk = pytest.importorskip("vtk")


def read(path):
    """(points, cells, cell arrays) of a .vtu as VTK reads it; an error VTK reports fails the test."""
    errors = []
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.AddObserver("ErrorEvent", lambda obj, event: errors.append(event))
    reader.GetExecutive().AddObserver("ErrorEvent", lambda obj, event: errors.append(event))
    reader.SetFileName(str(path))
    reader.Update()
    assert not errors, f"VTK could not read {path}"
    grid = reader.GetOutput()
    cells = grid.GetCellData()
    return grid.GetNumberOfPoints(), grid.GetNumberOfCells(), {cells.GetArrayName(i) for i in range(cells.GetNumberOfArrays())}


@pytest.mark.parametrize("scenario, options", [
    ("unretted.yaml", ["--set", "fibre.length=3 mm", "--vtk-every", "100"]),
    ("yarn_7.yaml", ["--set", "fibre.length=2 mm", "--vtk-every", "2000"]),
    ("crossing.yaml", ["--vtk-every", "2000"]),
])
def test_every_vtk_file_opens_in_vtks_reader(tmp_path, scenario, options):
    r = CliRunner().invoke(app, ["run", str(SCENARIOS / scenario), "--out", str(tmp_path / "o"), "--vtk", "--no-plot",
                                 *options])
    assert r.exit_code in (0, 4), r.output  # written whatever the verdict
    folder = tmp_path / "o" / "vtk"
    counts = {}
    for series in ("balls", "bonds", "contacts"):
        files = [d.get("file") for d in ET.parse(folder / f"{series}.pvd").getroot().iter("DataSet")]
        assert len(files) >= 2
        counts[series] = [read(folder / f) for f in files]
    balls = {n for n, _, _ in counts["balls"]}
    assert len(balls) == 1 and all(c == n for n, c, _ in counts["balls"])  # one vertex per ball
    assert all(n in balls and c > 0 and {"broken", "max_normal_stress"} <= names for n, c, names in counts["bonds"])
    assert all(n in balls and "normal_force" in names for n, _, names in counts["contacts"])
    if scenario == "unretted.yaml":  # a single fibre's frames have no contacts at all
        assert all(c == 0 for _, c, _ in counts["contacts"])
