"""The house rules, checked on the source so they cannot quietly erode.

- only engine/ reads or writes the engine's column layout;
- only kinds/ branches on the test kind;
- the kernel cache key covers every engine source, without a hand list;
- both backends bind kernels from one argument table, scalars as declared;
- each formula has one home that every consumer follows.
"""
import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, scenario
from taichi_fibre import kinds

PACKAGE = ROOT / "taichi_fibre"


def python_files(*folders):
    return sorted(p for f in folders for p in (ROOT / f).rglob("*.py") if ".venv" not in p.parts)


def outside(folder: str, files):
    return [p for p in files if not p.is_relative_to(PACKAGE / folder)]


def test_only_the_engine_imports_its_layout():
    offenders = []
    for path in outside("engine", python_files("taichi_fibre", "cli", "benchmarks", "tests")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.ImportFrom):
                names = [f"{node.module}.{a.name}" for a in node.names] + [node.module or ""]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            if any(n.endswith("engine.layout") or n == "layout" or n.endswith(".layout") for n in names):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, offenders


def _kind_names(node) -> set[str]:
    """The test kinds named by string constants in an expression (a tuple, list or set of them too)."""
    if isinstance(node, ast.Constant) and node.value in kinds.KINDS:
        return {node.value}
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return set().union(*(_kind_names(e) for e in node.elts)) if node.elts else set()
    return set()


def test_only_kinds_branch_on_the_test_kind():
    """No comparison against a kind's name outside kinds/ (``r.kind == "tensile"``, ``kind in (...)``)."""
    offenders = []
    for path in outside("kinds", python_files("taichi_fibre", "cli")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Compare) and any(_kind_names(x) for x in [node.left, *node.comparators]):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
            if isinstance(node, ast.Match):
                offenders += [f"{path.relative_to(ROOT)}:{c.pattern.lineno}" for c in node.cases
                              if isinstance(c.pattern, ast.MatchValue) and _kind_names(c.pattern.value)]
    assert not offenders, offenders


def test_the_branch_check_would_catch_a_branch(tmp_path):
    tree = ast.parse('if result.kind == "cantilever":\n    pass\nok = {"kind": "tensile"}\n')
    hits = [n for n in ast.walk(tree) if isinstance(n, ast.Compare) and any(_kind_names(x) for x in [n.left, *n.comparators])]
    assert len(hits) == 1


def test_kernel_cache_key_covers_every_engine_source(monkeypatch):
    from taichi_fibre.engine import aot

    engine = PACKAGE / "engine"
    assert {p.name for p in aot.sources()} == {p.name for p in engine.glob("*.py")}
    key = aot.module_key()
    real = Path.read_bytes
    for source in aot.sources():
        monkeypatch.setattr(Path, "read_bytes", lambda self, s=source: real(self) + (b"#" if self == s else b""))
        assert aot.module_key() != key, source.name
        monkeypatch.setattr(Path, "read_bytes", real)
    assert aot.module_key() == key


@pytest.mark.parametrize("backend", ["aot", "jit"])
def test_both_backends_pass_scalars_as_declared(backend):
    from taichi_fibre.engine import launch, runtime

    try:
        runtime.init(backend=backend)
        assert launch.echo(-123456789, 0.375).tolist() == [-123456789.0, 0.375]
        assert launch.echo(7, 1.0 / 3.0)[1] == np.float32(1.0 / 3.0)  # as an f32, which the kernel declares
        with pytest.raises(TypeError):
            launch.echo(1.5, 0.0)  # an i32 scalar is not silently truncated from a float
        with pytest.raises(TypeError):
            launch.echo(2**31, 0.0)  # nor wrapped
    finally:
        runtime.init()


def test_the_aot_module_saves_the_jit_argument_tables():
    """The AOT module binds by the table the Python front end reads from the kernels."""
    import json

    from taichi_fibre.engine import aot, launch, solver

    saved = json.loads((aot.ensure_built() / "signature.json").read_text())
    for name in launch.KERNELS:
        assert saved[name] == launch.table(getattr(solver, name))


def test_an_argument_table_refuses_scalars_the_c_api_cannot_pass():
    from taichi_fibre.engine import launch

    with pytest.raises(ValueError, match="f64"):
        launch.check([{"name": "x", "kind": "scalar", "dtype": "f64"}], "k")


# ---- one home per formula: change it there, every consumer follows ------------------------------
def _run(scn):
    from taichi_fibre.runner import run

    return run(scn)


def test_the_bond_section_has_one_home(monkeypatch):
    """Double the bond area (and I, J accordingly) in specimen.bond_section: the specimen's bonds, the
    time step, the beam theories and the LAMMPS deck all follow."""
    from benchmarks.lammps import deck_variables
    from taichi_fibre import specimen
    from taichi_fibre.runner import prepare_all

    cant = scenario(fibre={"length": "2 mm"}, test={"kind": "cantilever", "tip_force": "1e-4 N"})
    tors = scenario(fibre={"length": "2 mm"}, test={"kind": "torsion", "end_torque": "1e-7 N*m"})

    def snapshot():
        pc, pt = prepare_all([cant, tors])
        return (pc.specimen.bond_prop["area"][0], pc.specimen.bond_prop["kn_area"][0], pc.plan.critical_timestep_s,
                pc.theory["tip_deflection_m"], pt.theory["twist_rad"], deck_variables(cant, pc.plan, 1, 1.0, 1, False))

    before = snapshot()
    real = specimen.bond_section
    monkeypatch.setattr(specimen, "bond_section", lambda *a: dataclasses.replace(
        real(*a), area=2 * real(*a).area, inertia=4 * real(*a).inertia, polar=4 * real(*a).polar))
    after = snapshot()
    assert after[0] == pytest.approx(2 * before[0]) and after[1] == pytest.approx(2 * before[1])
    assert after[2] < before[2]  # stiffer bonds, shorter critical step
    assert after[3] < 0.6 * before[3] and after[4] == pytest.approx(before[4] / 4)
    assert float(after[5]["KR"]) == pytest.approx(2 * float(before[5]["KR"]))
    assert float(after[5]["KB"]) == pytest.approx(4 * float(before[5]["KB"]))


def test_the_bond_stiffness_has_one_home(monkeypatch):
    from benchmarks.lammps import deck_variables
    from taichi_fibre import specimen
    from taichi_fibre.runner import prepare_all

    scn = scenario(fibre={"length": "2 mm"})

    def snapshot():
        p = prepare_all([scn])[0]
        return (p.specimen.bond_prop["kn_area"][0], p.specimen.bond_prop["ks_area"][0], p.plan.bond_kn_bar_Pa_per_m,
                p.plan.bond_ks_bar_Pa_per_m, p.theory["elongation_m"], float(deck_variables(scn, p.plan, 1, 1.0, 1, False)["KR"]))

    before = snapshot()
    real = specimen.bond_stiffness
    monkeypatch.setattr(specimen, "bond_stiffness", lambda *a: tuple(3.0 * k for k in real(*a)))
    after = snapshot()
    for i in (0, 1, 2, 3, 5):
        assert after[i] == pytest.approx(3 * before[i]), i
    # the closed form (n-1) D sigma_c / E_bar is written in the modulus, not the discretised stiffness:
    # the independent check a change of the stiffness rule would then fail
    assert after[4] == before[4]


def test_the_fibre_area_has_one_home(monkeypatch):
    from taichi_fibre import specimen

    scn = scenario(fibre={"length": "3 mm"}, test={"stop": "target_stress", "target_stress": "100 MPa"})
    before = _run(scn)
    real = specimen.fibre_area
    monkeypatch.setattr(specimen, "fibre_area", lambda d, k=1: 2.0 * real(d, k))
    after = _run(scn)
    # the stress follows (half), so does the target force (double): the fibre is pulled twice as far
    assert after.max_stress_MPa == pytest.approx(100.0, rel=1e-2) and before.max_stress_MPa == pytest.approx(100.0, rel=1e-2)
    assert after.max_force_N == pytest.approx(2 * before.max_force_N, rel=1e-2)
    assert after.modulus_GPa == pytest.approx(before.modulus_GPa / 2, rel=1e-6)
    # and the lab side: a sample's diameter from its fineness (paper Eq. 1) and its stress
    from taichi_fibre import lab as measure

    tex = 0.3
    d_before = measure.diameter_from_fineness(tex)
    monkeypatch.setattr(specimen, "fibre_area", real)
    assert d_before == pytest.approx(measure.diameter_from_fineness(tex) / math.sqrt(2))


def test_display_units_have_one_home(monkeypatch):
    """Scale the length row of units.SHOWN: every length a result and its curve report follows."""
    from taichi_fibre import units

    scn = scenario(fibre={"length": "3 mm"})
    before = _run(scn)
    unit, a, b, c = units.SHOWN["length"]
    monkeypatch.setitem(units.SHOWN, "length", (unit, 2 * a, b, c / 2))
    after = _run(scn)
    for key in ("length_mm", "gauge_length_mm", "diameter_mm", "elongation_mm", "extension_at_break_mm",
                "theory_elongation_mm"):
        assert after.as_dict()[key] == pytest.approx(2 * before.as_dict()[key]), key
    np.testing.assert_allclose(after.curve.extension_mm, 2 * before.curve.extension_mm)
    assert after.max_stress_MPa == before.max_stress_MPa
    assert math.isclose(after.strain_percent, before.strain_percent)


def test_every_package_is_installed():
    """pyproject lists the packages explicitly: a new subpackage left off would be missing from a wheel."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in PACKAGE.rglob("__init__.py")}
    assert found <= listed, found - listed
