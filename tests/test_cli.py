"""Every command through typer's CliRunner; every scenario file runs."""
import json
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def test_run_writes_outputs_and_prints_table(tmp_path):
    out = tmp_path / "res"
    r = invoke("run", SCENARIOS / "unretted.yaml", "--out", out)
    assert r.exit_code == 0, r.output
    assert "elongation at maximum force [mm]" in r.stdout
    for name in ("result.json", "curve.csv", "curve.png", "scenario.resolved.yaml"):
        assert (out / name).is_file()
    doc = json.loads((out / "result.json").read_text())
    assert abs(doc["result"]["elongation_mm"] - 0.871) < 1e-3
    header = (out / "curve.csv").read_text().splitlines()[0].split(",")
    for col in ("extension_mm", "force_N", "reaction_N", "stress_MPa", "strain_percent"):
        assert col in header
    resolved = yaml.safe_load((out / "scenario.resolved.yaml").read_text())
    assert resolved["provenance"]["version"]
    assert resolved["bond"]["modulus"] == "1.02e+10 Pa"


def test_run_json_prints_only_json(tmp_path):
    r = invoke("run", SCENARIOS / "unretted.yaml", "--out", tmp_path / "o", "--json")
    assert r.exit_code == 0
    doc = json.loads(r.stdout)["result"]
    for key in ("n_balls", "gauge_length_mm", "max_force_N", "max_stress_MPa", "elongation_mm", "strain_percent",
                "work_of_rupture_mJ", "modulus_GPa", "failure_mode", "failed_bond", "steps", "wall_time_s"):
        assert key in doc
    assert doc["n_balls"] == 74
    # the shape of result.json: the same document
    assert json.loads(r.stdout) == json.loads((tmp_path / "o" / "result.json").read_text())


def test_set_overrides_by_dotted_path(tmp_path):
    r = invoke("run", SCENARIOS / "unretted.yaml", "--out", tmp_path / "o", "--json",
               "--set", "bond.modulus=1.05e10 Pa", "--set", "fibre.length=30 mm")
    doc = json.loads(r.stdout)["result"]
    assert doc["n_balls"] == 89
    assert abs(doc["elongation_mm"] - 88 * 0.34 * 358e6 / 1.05e10) < 2e-3


def test_existing_results_need_force(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", SCENARIOS / "unretted.yaml", "--out", out, "--json").exit_code == 0
    again = invoke("run", SCENARIOS / "unretted.yaml", "--out", out, "--json")
    assert again.exit_code == 2
    assert "--force" in again.stderr
    assert invoke("run", SCENARIOS / "unretted.yaml", "--out", out, "--json", "--force").exit_code == 0


def test_show_prints_derived_quantities():
    r = invoke("show", SCENARIOS / "unretted.yaml")
    assert r.exit_code == 0
    for text in ("critical time step", "quasi-static speed-up", "expected steps", "ball mass"):
        assert text in r.stdout
    doc = json.loads(invoke("show", SCENARIOS / "retted.yaml", "--json").stdout)
    assert doc["derived"]["n_balls"] == 84


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_scenario_file_runs(path, tmp_path):
    from taichi_fibre.scenario import load_scenario

    if load_scenario(path).distributions():
        r = invoke("population", path, "--count", "4", "--out", tmp_path / "o", "--json")
        assert r.exit_code == 0, r.output
        assert json.loads(r.stdout)["count"] == 4
        return
    # the shipped bundle is paced to settle after each break (614 000 steps, minutes): a 5 mm piece of it here
    short = ["--set", "fibre.length=5 mm"] if path.name == "bundle_retted.yaml" else []
    r = invoke("run", path, "--out", tmp_path / "o", "--json", "--no-plot", *short)
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["result"]["status"] == "done"


def test_init_defaults_writes_a_valid_scenario(tmp_path):
    from taichi_fibre.scenario import load_scenario

    target = tmp_path / "mine.yaml"
    r = invoke("init", target, "--defaults")
    assert r.exit_code == 0, r.output
    scn = load_scenario(target)
    assert scn.fibre.diameter == 0.34e-3 and scn.bond.modulus == 1.02e10
    assert invoke("init", target, "--defaults").exit_code == 2  # no overwrite without --force


def test_init_prompts(tmp_path):
    from taichi_fibre.scenario import load_scenario

    target = tmp_path / "r.yaml"
    answers = "retted\nmy_retted\n30 mm\n\n\nload_drop\n"
    r = runner.invoke(app, ["init", str(target)], input=answers)
    assert r.exit_code == 0, r.output
    scn = load_scenario(target)
    assert scn.name == "my_retted" and scn.fibre.length == 0.03 and scn.fibre.diameter == 0.3e-3
    assert scn.test.stop == "load_drop"
    bad = runner.invoke(app, ["init", str(tmp_path / "x.yaml")], input="custom\nc\n-3 mm\n\n\n\n\n\n\n")
    assert bad.exit_code == 2 and not (tmp_path / "x.yaml").exists()


def test_plot_format_svg(tmp_path):
    r = invoke("--plot-format", "svg", "run", SCENARIOS / "retted.yaml", "--out", tmp_path / "o")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o" / "curve.svg").read_text().lstrip().startswith("<?xml")
    from taichi_fibre import plots

    plots.FORMAT = "png"
    assert invoke("--plot-format", "gif", "run", SCENARIOS / "retted.yaml", "--out", tmp_path / "p").exit_code == 2


def test_vtk_time_series(tmp_path):
    import xml.etree.ElementTree as ET

    r = invoke("run", SCENARIOS / "retted.yaml", "--out", tmp_path / "o", "--vtk", "--vtk-every", "100", "--no-plot")
    assert r.exit_code == 0, r.output
    vtk = tmp_path / "o" / "vtk"
    steps = json.loads((tmp_path / "o" / "result.json").read_text())["result"]["steps"]
    for series in ("balls", "bonds"):
        sets = ET.parse(vtk / f"{series}.pvd").getroot().iter("DataSet")
        files = [d.get("file") for d in sets]
        assert len(files) >= steps // 100 + 1 >= 5  # every 100 steps from step 0, and the end
        assert all((vtk / f).is_file() for f in files)
    text = (vtk / "bonds_00000.vtu").read_bytes()
    for field in (b"normal_stress", b"shear_stress", b"broken"):
        assert field in text


def test_animate_gif(tmp_path):
    from PIL import Image

    gif = tmp_path / "a.gif"
    r = invoke("animate", SCENARIOS / "unretted.yaml", "--out", gif, "--frames", "6", "--set", "fibre.length=3 mm")
    assert r.exit_code == 0, r.output
    assert Image.open(gif).n_frames >= 5
    assert invoke("animate", SCENARIOS / "unretted.yaml", "--out", gif).exit_code == 2  # exists
    bad = invoke("animate", SCENARIOS / "unretted.yaml", "--out", tmp_path / "a.avi")
    assert bad.exit_code == 2 and ".gif or .mp4" in bad.stderr


def test_missing_backend_is_refused_not_replaced(tmp_path):
    """--arch names a backend this machine lacks: one line, exit 2, no silent CPU fallback."""
    import shutil
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("fibre")
    exe = str(exe) if exe.exists() else shutil.which("fibre")
    out = subprocess.run([exe, "run", str(SCENARIOS / "unretted.yaml"), "--arch", "cuda", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    if out.returncode == 0:
        pytest.skip("this machine has CUDA")
    assert out.returncode == 2, out.stderr
    assert "cuda" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv,expected", [
    (["run", "s.yaml", "--json"], True),
    (["sweep", "s.yaml", "--arch", "cpu"], True),
    (["run", "s.yaml", "--threads", "1"], False),   # a thread cap: Taichi's front end, nothing to preload
    (["run", "s.yaml", "--arch=cuda"], False),
    (["show", "s.yaml"], False),                    # runs no engine
    (["run", "--help"], False),
    ([], False),
])
def test_entry_point_preloads_kernels_only_for_engine_commands_on_all_cpu_cores(argv, expected, monkeypatch):
    import inspect

    import taichi_fibre_cli as cli
    from taichi_fibre.engine import runtime

    calls = []
    monkeypatch.setattr(runtime, "preload", lambda *a, **k: calls.append(a))
    cli._preload(argv)
    assert bool(calls) == expected
    # the preloaded list is the commands that take --arch and --threads
    engine = {c.name or c.callback.__name__ for c in app.registered_commands
              if "arch" in inspect.signature(c.callback).parameters}
    assert engine == set(cli.ENGINE_COMMANDS)


def test_check_convergence_from_the_command_line(tmp_path):
    import json

    r = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), "--set", "fibre.length=5 mm", "--check-convergence",
                            "--json", "--quiet", "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)["result"]
    assert out["converged"] is True and out["convergence_percent"] < 1.0
    # the twin at half the pace: travel / (n + 2) per fast step becomes travel / (2n + 2) (tests/test_schedule.py)
    from taichi_fibre.kinds.tensile import SWITCH_STEPS
    from taichi_fibre.runner import prepare_all
    from taichi_fibre.scenario import load_scenario

    n = prepare_all([load_scenario(SCENARIOS / "unretted.yaml", ["fibre.length=5 mm"])])[0].plan.stages[0][1]
    halved = (n + SWITCH_STEPS) / (2 * n + SWITCH_STEPS)
    assert out["convergence_speedup"] == pytest.approx(out["speedup"] * halved, rel=1e-12)
    both = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), "--check-convergence", "--checkpoint-every",
                               "100", "--out", str(tmp_path / "b")])
    assert both.exit_code == 2 and "--check-convergence" in both.stderr and not (tmp_path / "b").exists()


def test_brackets_in_paths_and_messages_are_printed_as_they_are(tmp_path):
    """Rich markup is never read in a path or a message: '[x]' stays '[x]'."""
    out = tmp_path / "a[b]" / "o"
    r = invoke("run", SCENARIOS / "unretted.yaml", "--set", "fibre.length=3 mm", "--out", out, "--no-plot")
    assert r.exit_code == 0 and f"wrote {out}/" in r.stdout, r.output
    r = invoke("run", tmp_path / "[red]missing.yaml")
    assert r.exit_code == 2 and "[red]missing.yaml" in r.stderr, r.output
