import copy
from pathlib import Path

import pytest

from taichi_fibre.scenario import validate

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

UNRETTED = {
    "name": "unretted",
    "fibre": {"length": "25 mm", "diameter": "0.34 mm", "density": "1480 kg/m^3"},
    "ball": {"modulus": "1.25e7 Pa", "stiffness_ratio": 1.0, "friction": 1.0},
    "bond": {"modulus": "1.02e10 Pa", "stiffness_ratio": 1.0, "tensile_strength": "358 MPa",
             "shear_strength": "358 MPa", "radius_multiplier": 1.0},
    "test": {"kind": "tensile", "pull_velocity": "2 mm/min", "stop": "first_break"},
    "solver": {"damping": 0.7, "timestep_safety": 0.8},
}


@pytest.fixture(scope="session", autouse=True)
def taichi_runtime():
    """The one explicit Taichi init for the whole test session (CPU, f64)."""
    from taichi_fibre.engine import runtime

    return runtime.init(arch="cpu", precision="f64")


@pytest.fixture
def jit_runtime():
    """Taichi's Python front end (for kernels written in a test, or to compare backends); the session's after."""
    from taichi_fibre.engine import runtime

    yield runtime.init(arch="cpu", precision="f64", backend="jit")
    runtime.init(arch="cpu", precision="f64")


def scenario(**sections):
    """The unretted scenario with sections updated, e.g. scenario(fibre={"length": "10 mm"})."""
    raw = copy.deepcopy(UNRETTED)
    for key, value in sections.items():
        if isinstance(value, dict):
            raw.setdefault(key, {}).update(value)
        else:
            raw[key] = value
    return validate(raw, "<test>")


def close(actual, expected, rtol, atol=0.0):
    """Mixed tolerance: |a - e| <= max(atol, rtol |e|)."""
    return abs(actual - expected) <= max(atol, rtol * abs(expected))


def refused_in_one_line(tmp_path, raw: dict, field: str, words: str) -> None:
    """``fibre run`` of the scenario ``raw`` (a dict, written to bad.yaml) exits 2 with one line naming the
    file, the field and the problem, no traceback, and writes nothing."""
    import yaml
    from typer.testing import CliRunner

    from taichi_fibre_cli.app import app

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln]
    assert len(lines) == 1 and "bad.yaml" in lines[0] and field in lines[0] and words in lines[0], r.output
    assert "Traceback" not in r.output and not (tmp_path / "out").exists()
