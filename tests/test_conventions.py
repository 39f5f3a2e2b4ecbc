"""What users of DEM and command-line tools expect: --version, -h, completion, defaults in --help,
provenance, a LAMMPS dump for OVITO, the bonds' rim stresses in ParaView, DataFrames and short
reprs in a notebook, a licence and a citation, a wizard that asks again, output at any width."""
import io
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import ROOT, SCENARIOS, scenario

runner = CliRunner()
RETTED = SCENARIOS / "retted.yaml"


def invoke(*args, **kw):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False, prog_name="fibre", **kw)


def fibre(*args, env=None, **kw):
    """The real entry point in a child process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    return subprocess.run([sys.executable, "-c", "import taichi_fibre_cli; taichi_fibre_cli.main()", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=300, **kw)


def commands():
    import typer

    group = typer.main.get_command(app)
    return group, [group.commands[name] for name in group.commands]


# ------------------------------------------------------------------ --version, -h, completion, defaults
def test_version_from_the_entry_point():
    from taichi_fibre import __version__

    for flag in ("--version", "-V"):
        out = fibre(flag)
        assert out.returncode == 0, out.stderr
        assert re.fullmatch(rf"fibre \(taichi-fibre\) {re.escape(__version__)}( \(git [0-9a-f]{{12}}(, modified)?\))?\n",
                            out.stdout), out.stdout


def test_dash_h_is_help_on_every_command():
    _, cmds = commands()
    for args in [[]] + [[c.name] for c in cmds]:
        short, long = invoke(*args, "-h"), invoke(*args, "--help")
        assert short.exit_code == 0 and "Usage: fibre" in short.stdout, (args, short.output)
        assert short.stdout == long.stdout


def test_every_option_taking_a_value_shows_its_default():
    group, cmds = commands()
    for cmd in [group, *cmds]:
        shown = 0
        for p in cmd.params:
            if p.name in ("help", "install_completion", "show_completion") or getattr(p, "is_flag", False) \
                    or p.required:
                continue
            assert isinstance(p.show_default, str) or p.default is not None, f"{cmd.name} {p.opts}: no default shown"
            assert p.show_default is not False, f"{cmd.name} {p.opts}"
            shown += p.param_type_name == "option" or p.default is not None or isinstance(p.show_default, str)
        text = invoke(*([cmd.name] if cmd is not group else []), "--help", env={"COLUMNS": "400"}).stdout
        assert text.count("[default:") >= shown, (cmd.name, shown, text)
    run_help = invoke("run", "--help", env={"COLUMNS": "400"}).stdout
    for default in ("[default: (all cores)]", "[default: (results/<name>/)]", "[default: cpu]", "[default: 24 h]",
                    "[default: (about 40 frames, or --vtk-every)]"):
        assert default in run_help, default


def test_shell_completion_through_the_entry_point():
    # the shell named, not detected from the parent processes (which need not include a shell)
    script = fibre("--show-completion", "bash", env={"_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION": "1"})
    assert script.returncode == 0 and "_FIBRE_COMPLETE=complete_bash" in script.stdout
    assert "--install-completion" in invoke("--help").stdout
    env = {"_FIBRE_COMPLETE": "complete_bash", "COMP_WORDS": "fibre ru", "COMP_CWORD": "1"}
    assert fibre(env=env).stdout.split() == ["run"]
    env.update(COMP_WORDS="fibre run --dump", COMP_CWORD="2")
    assert fibre(env=env).stdout.split() == ["--dump", "--dump-every"]


def test_help_and_version_stay_light():
    """--help and --version import neither Taichi nor the engine (the CLI is imported lazily)."""
    probe = ("import atexit, sys; atexit.register(lambda: sys.stderr.write("
             "'HEAVY' if {'taichi', 'taichi_fibre.engine.runtime'} & set(sys.modules) else 'LIGHT')); "
             "import taichi_fibre_cli; taichi_fibre_cli.main()")
    for args in (["--help"], ["run", "--help"], ["--version"]):
        out = subprocess.run([sys.executable, "-c", probe, *args], capture_output=True, text=True, timeout=120,
                             env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert out.returncode == 0 and out.stderr.endswith("LIGHT"), (args, out.stderr)


# ------------------------------------------------------------------ provenance
def test_result_json_carries_provenance(tmp_path):
    import datetime
    from importlib import metadata

    from taichi_fibre import __version__

    r = invoke("run", RETTED, "--out", tmp_path / "o", "--no-plot")
    assert r.exit_code == 0, r.output
    prov = json.loads((tmp_path / "o" / "result.json").read_text())["provenance"]
    assert prov["command"] == sys.argv  # the command line as the process got it
    date = datetime.datetime.fromisoformat(prov["date"])
    assert date.tzinfo is not None and abs((datetime.datetime.now(datetime.timezone.utc) - date).total_seconds()) < 600
    assert prov["version"] == __version__ and prov["taichi"] == metadata.version("taichi")
    assert prov["numpy"] == np.__version__ and prov["python"] == ".".join(map(str, sys.version_info[:3]))
    assert prov["backend"] == "x64" and prov["threads"] == os.cpu_count() and prov["kernels"] in ("aot", "jit")
    assert prov["seed"] == 0
    resolved = yaml.safe_load((tmp_path / "o" / "scenario.resolved.yaml").read_text())["provenance"]
    assert resolved["version"] == __version__ and resolved["date"]
    git = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    if (ROOT / ".git").exists() and git.returncode == 0:
        assert prov["git"]["commit"] == git.stdout.strip() and isinstance(prov["git"]["dirty"], bool)


def test_git_revision_from_the_files_and_without_a_checkout(tmp_path):
    from taichi_fibre.output import _git_revision, _read_head

    sha = "0123456789abcdef0123456789abcdef01234567"
    assert _git_revision(tmp_path) is None  # no .git: nothing claimed
    repo = tmp_path / "repo" / ".git"
    (repo / "refs" / "heads").mkdir(parents=True)
    (repo / "HEAD").write_text("ref: refs/heads/main\n")
    (repo / "packed-refs").write_text(f"# pack-refs with: peeled\n{sha} refs/heads/main\n")
    assert _read_head(repo) == sha
    (repo / "refs" / "heads" / "main").write_text("f" * 40 + "\n")
    assert _read_head(repo) == "f" * 40
    wt = repo / "worktrees" / "w"  # a worktree: .git is a file, its refs are the main repository's
    wt.mkdir(parents=True)
    (wt / "HEAD").write_text("ref: refs/heads/main\n")
    (wt / "commondir").write_text("../..\n")
    (tmp_path / "w").mkdir()
    (tmp_path / "w" / ".git").write_text(f"gitdir: {wt}\n")
    assert _read_head(tmp_path / "w" / ".git") == "f" * 40
    (repo / "HEAD").write_text(sha + "\n")  # detached
    assert _read_head(repo) == sha


def test_provenance_does_not_import_taichi_and_the_report_shows_it():
    code = ("import sys; from taichi_fibre import output; p = output.provenance(5); "
            "assert 'taichi' not in sys.modules, 'taichi imported'; print(p['taichi'], p['seed'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr
    from importlib import metadata

    assert out.stdout.split() == [metadata.version("taichi"), "5"]
    from taichi_fibre.output import provenance, provenance_markdown

    md = "\n".join(provenance_markdown(provenance(7)))
    assert md.startswith("## Provenance") and "- seed: 7" in md and "- date: " in md and "Python, NumPy, Taichi" in md


# ------------------------------------------------------------------ LAMMPS dump for OVITO
def parse_dump(path: Path) -> list[dict]:
    """The frames of a LAMMPS text dump, read with plain NumPy (independent of taichi_fibre.dump.read)."""
    text = path.read_text()
    assert text.startswith("ITEM: UNITS\nsi\n")
    frames = []
    for block in text.split("ITEM: TIME\n")[1:]:
        lines = block.splitlines()
        assert lines[1] == "ITEM: TIMESTEP" and lines[3] == "ITEM: NUMBER OF ATOMS"
        n = int(lines[4])
        assert lines[5] == "ITEM: BOX BOUNDS ff ff ff"
        assert lines[9] == "ITEM: ATOMS id type x y z vx vy vz fx fy fz radius"
        atoms = np.loadtxt(lines[10:], ndmin=2)
        assert atoms.shape == (n, 12)
        frames.append({"time": float(lines[0]), "step": int(lines[2]), "box": np.loadtxt(lines[6:9]), "atoms": atoms})
    return frames


def test_run_dump_is_a_lammps_text_dump_in_si(tmp_path):
    out = tmp_path / "o"
    # at one speed: a scheduled pull also gets a frame at its switch (a pause), off the multiples
    r = invoke("run", RETTED, "--out", out, "--no-plot", "--dump", "--dump-every", "500", "--json",
               "--set", "solver.grip_schedule=false")
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)["result"]
    frames = parse_dump(out / "dump.lammpstrj")
    steps = [f["step"] for f in frames]
    assert steps[:-1] == list(range(500, 500 * len(steps[:-1]) + 1, 500)) and steps[-1] == res["steps"]
    for f in frames:
        a = f["atoms"]
        assert math.isclose(f["time"], f["step"] * res["timestep_s"], rel_tol=1e-12)
        assert list(a[:, 0]) == list(range(1, res["n_balls"] + 1))
        assert list(a[[0, -1], 1]) == [2, 2] and set(a[1:-1, 1]) == {1}  # the grips, the free balls
        assert np.allclose(a[:, 11], 0.15e-3)  # radius [m] = D/2
        assert np.all(f["box"][:, 0] <= a[:, 2:5].min(axis=0) - 0.15e-3 + 1e-11)  # 10 digits in the ATOMS table
        assert np.all(f["box"][:, 1] >= a[:, 2:5].max(axis=0) + 0.15e-3 - 1e-11)
    first, last = frames[0]["atoms"], frames[-1]["atoms"]
    assert math.isclose(first[-1, 5], res["simulated_pull_velocity_m_per_s"], rel_tol=1e-9)  # vx [m/s] of the pulled ball
    span = last[-1, 2] - last[0, 2] - (res["n_balls"] - 1) * 0.3e-3  # extension [m] at the last frame
    assert math.isclose(span * 1e3, res["extension_at_break_mm"], rel_tol=1e-6)
    ase_io = pytest.importorskip("ase.io")
    read = ase_io.read(out / "dump.lammpstrj", index=":", format="lammps-dump-text")
    assert len(read) == len(frames)
    assert np.allclose(read[-1].get_positions(), last[:, 2:5], rtol=1e-9, atol=0)  # metal units: numbers as written


def test_dump_and_vtk_share_the_launches(tmp_path):
    r = invoke("run", RETTED, "--out", tmp_path / "a", "--no-plot", "--dump", "--vtk", "--vtk-every", "1000",
               "--dump-every", "500", "--quiet", "--set", "solver.grip_schedule=false")  # at one speed: no pause frame
    assert r.exit_code == 0, r.output
    n_vtk = (tmp_path / "a" / "vtk" / "balls.pvd").read_text().count("<DataSet")
    dump = parse_dump(tmp_path / "a" / "dump.lammpstrj")
    assert len(dump) > n_vtk >= 3 and all(f["step"] % 500 == 0 for f in dump[:-1])
    bad = invoke("run", RETTED, "--out", tmp_path / "b", "--dump", "--vtk", "--vtk-every", "300", "--dump-every", "500")
    assert bad.exit_code == 2 and "multiple" in bad.stderr and not (tmp_path / "b").exists()
    both = invoke("run", RETTED, "--out", tmp_path / "c", "--dump", "--checkpoint-every", "100")
    assert both.exit_code == 2 and "--checkpoint-every" in both.stderr


# ------------------------------------------------------------------ ParaView bonds: the rim stresses
def test_bond_stresses_by_hand(tmp_path):
    from taichi_fibre.engine.readout import Bonds
    from taichi_fibre.runner import build_batch, prepare_all
    from taichi_fibre.vtk import VtkSeries, bond_stresses

    scn = scenario(fibre={"length": "3 mm"}, bond={"radius_multiplier": 0.8})
    batch = build_batch(prepare_all([scn]))
    section = batch.bonds(0)  # the section the engine holds
    k = 4
    fn, mt, fs, mb = 2.0, 3e-6, np.array([0.0, 0.3, -0.4]), np.array([0.0, 6e-5, 8e-5])
    m = len(section.pairs)
    normal, twist = np.zeros(m), np.zeros(m)
    shear, bending = np.zeros((m, 3)), np.zeros((m, 3))
    normal[k], twist[k], shear[k], bending[k] = fn, -mt, fs, mb
    bonds = Bonds(pairs=section.pairs, broken=section.broken, normal_force=normal, shear_force=shear,
                  twisting_moment=twist, bending_moment=bending, area=section.area, radius=section.radius,
                  inertia=section.inertia, polar=section.polar)
    R = 0.8 * 0.34e-3 / 2  # lambda times the ball radius
    A, I, J = math.pi * R**2, math.pi * R**4 / 4, math.pi * R**4 / 2
    assert np.allclose(section.area, A, rtol=1e-12) and np.allclose(section.polar, J, rtol=1e-12)
    s = {key: v[k] for key, v in bond_stresses(bonds).items()}
    assert math.isclose(s["normal_stress"], fn / A, rel_tol=1e-12)
    assert math.isclose(s["shear_stress"], 0.5 / A, rel_tol=1e-12)
    assert math.isclose(s["bending_moment"], 1e-4, rel_tol=1e-12)
    assert math.isclose(s["max_normal_stress"], fn / A + 1e-4 * R / I, rel_tol=1e-12)  # P&C Eq. 15
    assert math.isclose(s["max_shear_stress"], 0.5 / A + mt * R / J, rel_tol=1e-12)
    series = VtkSeries(tmp_path / "vtk")
    series.snapshot(batch)
    series.close()
    text = (tmp_path / "vtk" / "bonds_00000.vtu").read_bytes()
    for name in (b"max_normal_stress", b"max_shear_stress", b"bending_moment", b"normal_stress", b"broken"):
        assert b'Name="' + name + b'"' in text


# ------------------------------------------------------------------ DataFrames and reprs
@pytest.fixture(scope="module")
def retted_result():
    import taichi_fibre as tf

    return tf.run(tf.load_scenario(RETTED))


def test_curve_to_frame(retted_result):
    pd = pytest.importorskip("pandas")
    from taichi_fibre.results import CURVE_COLUMNS

    df = retted_result.curve.to_frame()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == CURVE_COLUMNS
    assert np.array_equal(df["force_N"].to_numpy(), retted_result.curve.force_N)
    assert df["step"].dtype.kind == "i"


def test_to_frame_without_pandas_says_how_to_get_it(retted_result, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(ImportError, match=r"taichi-fibre\[pandas\]"):
        retted_result.curve.to_frame()


def short(text: str, lines: int = 16) -> None:
    rows = text.splitlines()
    assert 2 <= len(rows) <= lines and all(len(r) <= 130 for r in rows), text
    assert "array(" not in text and "Scenario(" not in text, text


def test_result_and_curve_reprs(retted_result):
    from taichi_fibre.results import Result

    text = repr(retted_result)
    short(text, 10)
    for bit in ("Result 'retted': tensile test, done", f"{retted_result.max_force_N:.4g} N",
                f"{retted_result.max_stress_MPa:.4g} MPa", f"{retted_result.elongation_mm:.4g} mm", "GPa", "s wall"):
        assert bit in text, bit
    short(repr(Result.from_dict(retted_result.as_dict())), 10)
    c = repr(retted_result.curve)
    short(c, 6)
    assert f"{len(retted_result.curve.step)} records" in c and "MPa" in c and ".to_frame()" in c


def test_population_to_frame_and_repr(tmp_path):
    from taichi_fibre.population import population_rows
    from taichi_fibre.population import run_population
    from taichi_fibre.scenario import load_scenario

    pop = run_population(load_scenario(SCENARIOS / "population_unretted.yaml", ["fibre.length=3 mm"]), 6, 3)
    text = repr(pop)
    short(text, 16)
    assert "6 virtual fibres, seed 3" in text and "max_stress_MPa" in text and "curve types" in text
    pd = pytest.importorskip("pandas")
    df = pop.to_frame()
    cols, rows = population_rows(pop.drawn, dict(enumerate(pop.results)))
    assert isinstance(df, pd.DataFrame) and list(df.columns) == cols and len(df) == 6
    assert df["max_stress_MPa"].tolist() == [r[cols.index("max_stress_MPa")] for r in rows]


def test_sweep_and_calibration_reprs(retted_result):
    from taichi_fibre.calibration import Calibration, Row
    from taichi_fibre.sweep import Fit, Point, SweepResult

    scn = scenario()
    sw = SweepResult(["fibre.length"], [Point({"fibre.length": v}, scn) for v in (0.02, 0.025)],
                     [retted_result, retted_result], fits={"elongation_mm": Fit(0.035, 0.0, 0.999)})
    text = repr(sw)
    short(text, 10)
    assert "fibre.length [mm]: 20, 25" in text and "R^2 0.999" in text
    rows = [Row({"bond.modulus": 1.02e10}, 0.879e-3, 358e6, 0.11), Row({"bond.modulus": 1.05e10}, 0.85e-3, 358e6, 3.4)]
    cal = Calibration(["bond.modulus"], 0.88e-3, 358e6, "grid", rows, [rows], rows[0], 0.1)
    text = repr(cal)
    short(text, 6)
    assert "bond.modulus = 1.02e+10 Pa" in text and "0.11 %" in text and "0.88 mm" in text


# ------------------------------------------------------------------ licence and citation
def test_license_and_citation_match_the_package():
    try:
        import tomllib
    except ImportError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")

    from taichi_fibre import __version__

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and (ROOT / "LICENSE").read_text().startswith("MIT License")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software" and cff["license"] == "MIT"
    assert str(cff["version"]) == project["version"] == __version__
    paper = next(r for r in cff["references"] if "hemp" in r["title"])
    assert [a["family-names"] for a in paper["authors"]] == ["Sadek", "Guzman", "Chen", "Laguë", "Landry"]
    assert (paper["journal"], paper["volume"], str(paper["issue"]), paper["start"], paper["end"], paper["year"]) == \
        ("Agricultural Engineering International: CIGR Journal", 16, "2", 126, 135, 2014)
    assert "pandas" in project["optional-dependencies"]


# ------------------------------------------------------------------ fibre init asks again
def test_init_asks_again_on_bad_answers(tmp_path):
    from taichi_fibre.scenario import load_scenario

    target = tmp_path / "s.yaml"
    answers = "hemp\nretted\nBad Name!\nmine\n25\n2 5 mm\n30 mm\n-1 mm\n\n\nsnap\nload_drop\n"
    r = runner.invoke(app, ["init", str(target)], input=answers)
    assert r.exit_code == 0, r.output
    errors = [line for line in r.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 6 and all(e.endswith("; try again") for e in errors), r.stderr
    assert "'hemp'" in errors[0] and errors[1].startswith("error: name:") and "25 mm?" in errors[2]
    assert "'2 5 mm'" in errors[3] and errors[4].startswith("error: fibre.diameter: must be positive")
    assert errors[5].startswith("error: stop rule:")
    scn = load_scenario(target)
    assert (scn.name, scn.fibre.length, scn.fibre.diameter, scn.test.stop) == ("mine", 0.03, 0.3e-3, "load_drop")


def test_init_name_taken_asks_again_and_path_taken_refuses_first(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "mine.yaml").write_text("mine\n")
    r = runner.invoke(app, ["init"], input="unretted\nmine\nmine2\n\n\n\n\n")
    assert r.exit_code == 0, r.output
    assert "scenarios/mine.yaml: exists" in r.stderr and (tmp_path / "scenarios" / "mine2.yaml").is_file()
    again = runner.invoke(app, ["init", "scenarios/mine.yaml"], input="")
    assert again.exit_code == 2 and "exists" in again.stderr and "fibre type" not in again.stdout


def test_init_fails_in_one_line_at_the_end_of_input(tmp_path):
    for stdin in (subprocess.DEVNULL, None):
        kw = {"stdin": stdin} if stdin is not None else {"input": "retted\n25\n"}
        out = fibre("init", tmp_path / "x.yaml", **kw)
        assert out.returncode == 2, out.stderr
        assert out.stderr.splitlines()[-1] == "error: no answer: the input ended at a prompt"
        assert "Traceback" not in out.stderr and not (tmp_path / "x.yaml").exists()
    d = invoke("init", tmp_path / "d.yaml", "--defaults")
    assert d.exit_code == 0 and invoke("init", tmp_path / "d.yaml", "--defaults").exit_code == 2


# ------------------------------------------------------------------ progress, show, animate
class FakeBatch:
    def __init__(self, n=1000, done=400):
        self.running = np.arange(n) >= done
        self.steps = np.full(n, 12345)


@pytest.mark.parametrize("width", [40, 60, 80, 120])
@pytest.mark.parametrize("label,total", [("unretted-population-with-a-long-name population", 100000),
                                         ("retted", 1), ("calibrate_unretted calibration", None)])
def test_progress_keeps_its_times_at_any_width(width, label, total):
    from rich.console import Console

    from taichi_fibre_cli import render

    buf = io.StringIO()
    console = Console(file=buf, width=width, force_terminal=True, color_system=None)
    with render.progress(True, total, label, console=console) as update:
        n = total or 1000
        update(FakeBatch(n, n * 2 // 5))  # completed <= total, as in a real run
    line = [ln for ln in re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", buf.getvalue()).replace("\r", "\n").split("\n")
            if "fibres" in ln][-1]
    if width >= 60:
        assert len(line.rstrip()) < width, line
    assert re.search(r"\d:\d\d:\d\d", line), line  # elapsed
    if total is not None:
        assert re.search(r"(\d|-):(\d\d|--):(\d\d|--)$", line.rstrip()), line  # remaining
    if width >= 80:
        assert "steps/s" in line, line


class FakeRun(FakeBatch):
    """One test, ``done`` steps in, its grip at 0.123 mm and 4.56 N."""

    def __init__(self, done):
        super().__init__(1, 0)
        self.steps = np.array([done])

    def reading(self, f):
        return type("Reading", (), {"extension_m": 0.123e-3, "force_N": 4.56})()


@pytest.mark.parametrize("width", [60, 80, 120])
def test_a_single_run_shows_its_steps_extension_and_force(width):
    """A single test's bar counts its steps against the plan's expected steps (the time left is theirs),
    beside the extension and force now; a run past its expected steps raises the total, not the bar."""
    from rich.console import Console

    from taichi_fibre_cli import render

    buf = io.StringIO()
    console = Console(file=buf, width=width, force_terminal=True, color_system=None)
    with render.progress(True, 1, "unretted", console=console, steps=451) as update:
        update(FakeRun(200))
        update(FakeRun(300))
    lines = [ln for ln in re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", buf.getvalue()).replace("\r", "\n").split("\n")
             if "steps" in ln]
    assert "300/451 steps" in lines[-1] and "0.123 mm, 4.56 N" in lines[-1], lines
    assert re.search(r"\d:\d\d:\d\d", lines[-1]) and len(lines[-1].rstrip()) < width
    buf = io.StringIO()
    with render.progress(True, 1, "unretted", console=Console(file=buf, width=80, force_terminal=True), steps=451) as up:
        up(FakeRun(600))
    assert "600/600 steps" in re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", buf.getvalue())
    with render.progress(True, 1, "unretted", console=Console(file=io.StringIO(), force_terminal=False), steps=451) as up:
        assert up is None  # no terminal: quiet


def test_run_gives_the_display_its_plans_steps_unless_quiet(tmp_path, monkeypatch):
    from contextlib import contextmanager

    from taichi_fibre_cli import render

    calls = []

    @contextmanager
    def progress(enabled, total, label, console=None, steps=None):
        calls.append((enabled, total, steps))
        yield (lambda batch: None) if enabled else None

    monkeypatch.setattr(render, "progress", progress)
    for k, extra in enumerate(([], ["--quiet"])):
        r = invoke("run", SCENARIOS / "unretted.yaml", "--out", tmp_path / f"r{k}", "--no-plot", *extra)
        assert r.exit_code == 0, r.output
    steps = json.loads((tmp_path / "r0" / "result.json").read_text())["plan"]["expected_steps"]
    assert calls == [(True, 1, steps), (False, 1, steps)]


def test_show_prints_yaml_that_parses_at_40_columns():
    from taichi_fibre.scenario import load_scenario, resolved

    long = "a description far longer than forty columns, " * 4
    out = fibre("show", RETTED, "--set", f"description={long}", env={"COLUMNS": "40"})
    assert out.returncode == 0, out.stderr
    head = out.stdout.split("retted: derived quantities")[0]
    assert yaml.safe_load(head) == json.loads(json.dumps(resolved(load_scenario(RETTED, [f"description={long}"]))))


def test_animate_shows_progress_unless_quiet(tmp_path, monkeypatch):
    from contextlib import contextmanager

    from taichi_fibre_cli import render

    calls = []

    @contextmanager
    def progress(enabled, total, label, console=None, steps=None):
        calls.append({"enabled": enabled, "label": label, "updates": 0})

        def update(batch):
            calls[-1]["updates"] += 1

        yield update if enabled else None

    monkeypatch.setattr(render, "progress", progress)
    for k, extra in enumerate(([], ["--quiet"])):
        r = invoke("animate", SCENARIOS / "unretted.yaml", "--out", tmp_path / f"a{k}.gif", "--frames", "4",
                   "--set", "fibre.length=2 mm", *extra)
        assert r.exit_code == 0, r.output
    assert [c["enabled"] for c in calls] == [True, False] and calls[0]["updates"] >= 3
    assert calls[0]["label"] == "unretted animation"


def test_provenance_threads_follow_the_runtime(monkeypatch):
    from taichi_fibre.engine import runtime
    from taichi_fibre.output import provenance

    for rt, threads in ((runtime.Runtime("x64", "f64", 3, "jit"), 3), (runtime.Runtime("x64", "f64", None, "aot"), os.cpu_count()),
                        (runtime.Runtime("cuda", "f64", None, "jit"), None), (None, None)):
        monkeypatch.setattr(runtime, "current", lambda rt=rt: rt)
        p = provenance()
        assert p["threads"] == threads and p["backend"] == (rt.arch if rt else None)


@pytest.mark.parametrize("args, expected", [
    (["run", "s.yaml", "--plot-format", "svg"], ["--plot-format", "svg", "run", "s.yaml"]),
    (["run", "s.yaml", "--plot-format=pdf", "--quiet"], ["--plot-format=pdf", "run", "s.yaml", "--quiet"]),
    (["--plot-format", "svg", "sweep", "s.yaml"], ["--plot-format", "svg", "sweep", "s.yaml"]),
    (["run", "s.yaml", "--", "--plot-format"], ["run", "s.yaml", "--", "--plot-format"]),
])
def test_global_options_are_taken_after_the_command_too(args, expected):
    from taichi_fibre_cli import _globals_first

    assert _globals_first(args) == expected


def test_plot_format_after_the_command(tmp_path):
    r = fibre("run", SCENARIOS / "unretted.yaml", "--set", "fibre.length=3 mm", "--out", tmp_path / "o", "--quiet",
              "--plot-format", "svg")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o" / "curve.svg").is_file() and not (tmp_path / "o" / "curve.png").exists()
