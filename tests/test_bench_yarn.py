"""The yarn benchmark's LAMMPS peer runs our specimen: the data file holds its balls, bonds and
start, and after the same steps LAMMPS finds the same strand-on-strand contacts as the engine."""
from pathlib import Path

import numpy as np
import pytest

from benchmarks import lammps
from benchmarks.engine_throughput import YARN, full_model_batch

ROOT = Path(__file__).resolve().parents[1]


def yarn_specimen():
    from taichi_fibre.runner import prepare_all
    from taichi_fibre.scenario import load_scenario

    scn = load_scenario(YARN)
    p = prepare_all([scn])[0]
    for name in ("tensile_strength", "shear_strength"):
        p.specimen.bond_prop[name][:] = np.inf
    return scn, p


def section(lines, title):
    start = next(i for i, line in enumerate(lines) if line.startswith(title)) + 2
    end = next((i for i in range(start, len(lines)) if not lines[i].strip()), len(lines))
    return np.array([[float(x) for x in line.split()] for line in lines[start:end]])


def test_the_data_file_holds_the_specimen(tmp_path):
    scn, p = yarn_specimen()
    spec = p.specimen
    var = lammps.write_yarn(spec, scn, tmp_path)
    lines = Path(var["DATA"]).read_text().splitlines()
    atoms = section(lines, "Atoms")
    assert len(atoms) == spec.n_balls == int(var["N"]) and int(var["K"]) == spec.strands == 7
    assert np.array_equal(atoms[:, 0], np.arange(1, spec.n_balls + 1))
    assert np.allclose(atoms[:, 5:8], spec.pos, rtol=0, atol=1e-18)
    assert np.allclose(atoms[:, 4] * np.pi / 6 * atoms[:, 3] ** 3, spec.mass, rtol=1e-14)  # density x volume
    vel = section(lines, "Velocities")
    assert np.allclose(vel[-7:, 1:4], spec.velocity[-7:], rtol=1e-15) and np.abs(vel[-7:, 1:4]).max() > 0
    bonds = section(lines, "Bonds").astype(int)
    assert np.array_equal(bonds[:, 2:] - 1, spec.bonds)
    coeffs = np.array([[float(x) for x in line.split()[2:6]] for line in Path(var["COEFFS"]).read_text().splitlines()])
    rows = np.column_stack([spec.bond_prop[c] for c in lammps.BOND_COEFFS])
    assert np.allclose(coeffs[bonds[:, 1] - 1], rows, rtol=1e-15)


def test_lammps_finds_the_contacts_the_engine_finds():
    """1000 steps of the pull: the same pairs in contact (strand on strand) in both codes."""
    if lammps.find_lmp() is None:
        pytest.skip("LAMMPS not installed (pip install -e '.[bench]')")
    scn, p = yarn_specimen()
    steps = 1000
    peer = lammps.run_yarn(p.specimen, scn, p.plan.timestep_s, steps)
    b, _ = full_model_batch(1, YARN)
    b.advance(steps)
    touching = b.contacts(0)
    ours = int((~touching.bonded).sum())
    assert ours > 300  # the ring's strands press on each other and on the core
    assert peer["steps"] == steps and peer["atoms"] == p.plan.n_balls
    assert abs(peer["contacts"] - ours) <= 0.01 * ours
