"""The Python API: its names, and the commands from Python write what the command line writes
(the documented examples run in tests/test_docs.py)."""
import os
import re

import pytest

from conftest import ROOT, SCENARIOS


def test_lazy_api_names():
    """Each public name resolves to the object its module defines (a wrong mapping fails), is
    documented in the package docstring, and an unknown name is an AttributeError."""
    import importlib

    import pytest

    import taichi_fibre as tf

    for name, (module, attr) in tf._API.items():
        obj = getattr(tf, name)
        home = importlib.import_module(module)
        assert obj is (home if attr is None else getattr(home, attr)), name
        assert (callable(obj) or attr is None) and obj.__doc__, name
        assert f"tf.{name}" in tf.__doc__, f"tf.{name} is not in the package docstring"
    with pytest.raises(AttributeError):
        tf.no_such_function  # noqa: B018


def test_the_api_is_listed_and_python_m_runs_the_command_line():
    import subprocess
    import sys

    import taichi_fibre as tf

    assert {"run", "load_scenario", "run_batch", "Result", "commands"} <= set(dir(tf))
    out = subprocess.run([sys.executable, "-m", "taichi_fibre", "--version"], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0 and tf.__version__ in out.stdout, (out.stdout, out.stderr)


# ------------------------------------------------------------------ the commands from Python
def _written(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _timeless(doc):
    """A document without its provenance and wall times (at any depth)."""
    if isinstance(doc, dict):
        return {k: _timeless(v) for k, v in doc.items() if k not in ("provenance", "wall_time_s")}
    return [_timeless(v) for v in doc] if isinstance(doc, list) else doc


def _numbers(folder, name, key=None):
    import json

    doc = json.loads((folder / name).read_text())
    return _timeless(doc[key] if key else doc)


def test_run_from_python_writes_what_fibre_run_writes(tmp_path):
    from typer.testing import CliRunner

    import taichi_fibre as tf
    from conftest import SCENARIOS
    from taichi_fibre_cli.app import app

    path, short = SCENARIOS / "retted.yaml", ["fibre.length=3 mm"]
    r = CliRunner().invoke(app, ["run", str(path), "--set", short[0], "--vtk", "--dump", "--out", str(tmp_path / "cli")])
    assert r.exit_code == 0, r.output
    done = tf.run(tf.load_scenario(path, short), out=tmp_path / "api", vtk=True, dump=True)
    assert isinstance(done, tf.Outcome) and done.folder == tmp_path / "api" and done.problem is None
    assert _written(tmp_path / "api") == _written(tmp_path / "cli") == sorted(done.files + ["fibre-manifest.json"])
    assert "vtk/balls.pvd" in done.files and "dump.lammpstrj" in done.files
    assert _numbers(tmp_path / "api", "result.json", "result") == _numbers(tmp_path / "cli", "result.json", "result")
    assert (tmp_path / "api" / "curve.csv").read_bytes() == (tmp_path / "cli" / "curve.csv").read_bytes()
    plain = tf.run(tf.load_scenario(path, short))  # no folder: the Result, as before
    assert isinstance(plain, tf.Result) and plain.elongation_mm == done.result.elongation_mm


def test_the_studies_from_python_write_what_their_commands_write(tmp_path):
    from typer.testing import CliRunner

    import json

    import taichi_fibre as tf
    from conftest import SCENARIOS
    from taichi_fibre.results import to_json
    from taichi_fibre_cli.app import app

    scn = str(SCENARIOS / "unretted.yaml")
    short = ["--set", "fibre.length=3 mm"]
    cases = [
        (["sweep", scn, *short, "--vary", "bond.modulus=1e10 Pa,1.1e10 Pa"], "sweep.json",
         lambda out: tf.commands.sweep(scn, overrides=short[1:], vary=["bond.modulus=1e10 Pa,1.1e10 Pa"], out=out)),
        (["calibrate", scn, *short, "--grid", "1e10 Pa,1.1e10 Pa", "--measured-stress", "300 MPa",
          "--measured-elongation", "0.1 mm"], "calibration.json",
         lambda out: tf.calibrate(scn, overrides=short[1:], grid=["1e10 Pa", "1.1e10 Pa"], measured_stress="300 MPa",
                                  measured_elongation="0.1 mm", out=out)),
        (["population", str(SCENARIOS / "population_unretted.yaml"), *short, "--count", "4"], "population.json",
         lambda out: tf.commands.population(SCENARIOS / "population_unretted.yaml", overrides=short[1:], count=4,
                                            out=out)),
    ]
    for args, doc, call in cases:
        r = CliRunner().invoke(app, [*args, "--out", str(tmp_path / f"cli-{args[0]}")])
        assert r.exit_code == 0, (args[0], r.output)
        done = call(tmp_path / f"api-{args[0]}")
        assert _written(tmp_path / f"api-{args[0]}") == _written(tmp_path / f"cli-{args[0]}"), args[0]
        assert _numbers(tmp_path / f"api-{args[0]}", doc) == _numbers(tmp_path / f"cli-{args[0]}", doc), args[0]
        written = _numbers(tmp_path / f"api-{args[0]}", doc)
        assert _timeless(json.loads(to_json(done.doc))) == {k: v for k, v in written.items() if k in done.doc}


def test_one_executor_keeps_what_finished_on_ctrl_c(monkeypatch):
    import pytest

    import taichi_fibre.runner as runner
    from taichi_fibre.errors import Interrupted
    from taichi_fibre.executor import execute

    calls = []

    def run_batch(scenarios, sources, progress=None, raise_on_divergence=True):
        calls.append(list(scenarios))
        if len(calls) == 2:
            raise Interrupted([f"r-{scenarios[0]}", None])  # the first of the batch had finished
        if len(calls) == 3:
            raise KeyboardInterrupt  # between batches
        return [f"r-{s}" for s in scenarios]

    monkeypatch.setattr(runner, "run_batch", run_batch)
    with pytest.raises(Interrupted) as got:
        execute(list("abcde"), ["src"] * 5, batch_size=2, keep=str.upper)
    assert got.value.results == ["R-A", "R-B", "R-C", None, None]
    calls.clear()
    assert execute(list("ab"), ["src"] * 2, keep=str.upper) == ["R-A", "R-B"] and calls == [["a", "b"]]
    calls.clear()
    calls.append("first")  # the next batch is the interrupted one
    with pytest.raises(Interrupted) as got:
        execute(list("abc"), ["src"] * 3, batch_size=1)
    assert got.value.results == ["r-a", None, None]


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_a_scenario_shows_its_values_with_their_units(path):
    """repr(scenario) in a notebook: its values in display units as a scenario file gives them, which
    read back as a scenario showing the same values."""
    import yaml

    from taichi_fibre.scenario import load_scenario, resolved, validate

    scn = load_scenario(path)
    text = repr(scn)
    assert text.startswith("Scenario\n") and "length: " in text and " mm" in text
    raw = yaml.safe_load(text.split("\n", 1)[1])
    assert raw["fibre"]["length"].endswith(" mm") and raw["test"]["kind"] == scn.test.kind
    assert resolved(validate(raw, "repr"), shown=True) == resolved(scn, shown=True)
