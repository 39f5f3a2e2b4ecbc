"""The documentation: it builds strictly, its references cover the code, its commands run as written,
its gallery is as fresh as the code that draws it, and the README is a first screen."""
import importlib.util
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

DOCS = ROOT / "docs"
FIBRE = Path(sys.executable).with_name("fibre")


def hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_docs_build_strictly(tmp_path):
    """mkdocs build --strict: a broken link, a page missing from the nav or a docstring reference that
    does not resolve fails it."""
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "site" / "reference" / "scenario" / "index.html").exists()
    api = (tmp_path / "site" / "reference" / "api" / "index.html").read_text()
    assert "load_scenario" in api and "doc-object" in api  # rendered from the docstrings


def _resolved_paths(doc, prefix=""):
    for key, value in doc.items():
        path = f"{prefix}{key}"
        yield path
        if isinstance(value, dict):
            yield from _resolved_paths(value, path + ".")


def test_every_scenario_field_has_a_reference_entry():
    """Every path of every shipped scenario resolved, and every test: field a kind declares or reads."""
    from taichi_fibre import kinds
    from taichi_fibre.scenario import load_scenario, resolved

    page = hooks().scenario_page()
    listed = set(re.findall(r"^\| `([^`]+)` \|", page, re.M))
    wanted = {"name", "seed"}
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        doc = resolved(load_scenario(path))
        doc.pop("provenance", None)
        wanted |= {p for p in _resolved_paths(doc) if not re.search(r"\.\d+$", p)}
    for kind in kinds.KINDS.values():
        wanted |= {f"test.{name}" for name in (*kind.fields, *kind.uses)}
    missing = sorted(p for p in wanted if p not in listed and not p.startswith(("sweep.", "calibrate.grid")))
    assert not missing, missing


def test_every_command_option_has_a_reference_entry():
    """Every option `fibre COMMAND --help` prints is in the commands reference, under its command."""
    from typer.testing import CliRunner

    from taichi_fibre_cli.app import app

    page = hooks().commands_page()
    sections = dict(re.findall(r"^## `(fibre(?: \w+)?)`\n(.*?)(?=^## |\Z)", page, re.M | re.S))
    top = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "200"}).output
    names = re.findall(r"^│ (\w+)\s", top.split("Commands")[-1], re.M)
    assert {"run", "calibrate", "sweep", "population"} <= set(names)
    for name in ["", *names]:
        out = CliRunner().invoke(app, [*([name] if name else []), "--help"], env={"COLUMNS": "200"}).output
        options = set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", out))
        section = sections[f"fibre {name}".strip()]
        missing = sorted(o for o in options if o not in section and o != "--help")
        assert not missing, (name, missing)


def test_every_result_key_has_a_reference_entry():
    """The keys of real results of every kind's shipped scenario, and every key a kind declares."""
    from taichi_fibre import kinds
    from taichi_fibre.results import CURVE_COLUMNS
    from taichi_fibre.runner import run_batch
    from taichi_fibre.scenario import load_scenario

    page = hooks().results_page()
    listed = set(re.findall(r"^\| `([^`]+)` \|", page, re.M))
    [r] = run_batch([load_scenario(ROOT / "scenarios" / "retted.yaml", ["fibre.length=3 mm"])])
    wanted = set(r.as_dict()) | set(CURVE_COLUMNS)
    for kind in kinds.KINDS.values():
        wanted |= set(kind.extra_keys)
    assert not sorted(wanted - listed), sorted(wanted - listed)


def test_the_readme_is_a_first_screen():
    text = (ROOT / "README.md").read_text()
    lines = text.splitlines()
    assert len(lines) <= 250, len(lines)
    first = "\n".join(lines[:40])
    assert "discrete element method" in first and "![" in first  # what it is, and a result
    assert "fibre run scenarios/unretted.yaml" in "\n".join(lines[:60])  # the command that produces it


def _shell_lines(path: Path) -> list[str]:
    """The commands of the ```bash blocks of a Markdown file, a command a line."""
    blocks = re.findall(r"```bash\n(.*?)```", path.read_text(), re.S)
    return [ln.strip() for b in blocks for ln in b.splitlines() if ln.strip() and not ln.startswith("#")]


def _workspace(tmp_path: Path) -> Path:
    """A folder with the repository's scenarios, where relative results folders land."""
    work = tmp_path / "work"
    work.mkdir()
    shutil.copytree(ROOT / "scenarios", work / "scenarios")
    return work


def _fibre(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "100"}
    return subprocess.run([str(FIBRE), *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=900)


def test_the_readme_commands_run_as_written_and_print_what_it_shows(tmp_path):
    """The README's shell lines: the set-up parts (a virtual environment, pip, pytest: what CI runs) are
    left out; every fibre command runs, and its table has the rows and values the README shows."""
    work = _workspace(tmp_path)
    readme = (ROOT / "README.md").read_text()
    ran = 0
    for line in _shell_lines(ROOT / "README.md"):
        for part in (p.strip() for p in line.split("&&")):
            words = shlex.split(part)
            if Path(words[0]).name != "fibre":
                assert Path(words[0]).name in ("python3", "pip", "python") or words[:3] == [".venv/bin/python", "-m", "pytest"], part
                continue
            r = _fibre(words[1:], work)
            assert r.returncode == 0, (part, r.stdout[-2000:], r.stderr[-2000:])
            ran += 1
            if words[1:] == ["run", "scenarios/unretted.yaml"]:
                shown = re.search(r"```text\n(.*?)```", readme, re.S).group(1)
                rows = re.findall(r"^│ (.+?)\s+│\s+(\S+) │", shown, re.M)
                got = dict(re.findall(r"^│ (.+?)\s+│\s+(\S+) │", r.stdout, re.M))
                assert rows and all(got.get(k) == v for k, v in rows), (rows, got)
                assert (work / "results" / "unretted" / "curve.png").exists()
    assert ran >= 1


def test_the_docs_commands_run_as_written(tmp_path):
    """Every shell line of every docs page (the tutorial's: a first test to a calibrated population)."""
    work = _workspace(tmp_path)
    pages = [p for p in sorted(DOCS.rglob("*.md")) if _shell_lines(p)]
    assert DOCS / "tutorial.md" in pages and len(_shell_lines(DOCS / "tutorial.md")) >= 5
    for page in pages:
        for line in _shell_lines(page):
            words = shlex.split(line)
            assert words[0] == "fibre", (page, line)
            r = _fibre(words[1:], work)
            assert r.returncode == 0, (page, line, r.stdout[-2000:], r.stderr[-2000:])
    assert (work / "results" / "tutorial" / "calibrate" / "calibration.png").exists()
    assert (work / "results" / "tutorial" / "population" / "histograms.png").exists()


def test_the_python_examples_run_as_written():
    for path in (ROOT / "README.md", DOCS / "reference" / "python.md"):
        block = re.search(r"```python\n(.*?)```", path.read_text(), re.S).group(1)
        cwd = os.getcwd()
        os.chdir(ROOT)
        try:
            exec(compile(block, str(path), "exec"), {})
        finally:
            os.chdir(cwd)


def test_the_gallery_is_as_fresh_as_the_scenarios_and_the_code_that_draws_it():
    """Every shipped scenario has its figure, and docs/figures/ its examples, made from the scenarios as
    they are now by the drawing code as it is now; else run `python docs/gallery/make.py NAME` (the test
    names the stale ones, 'figures' for docs/figures/)."""
    h = hooks()
    spec = importlib.util.spec_from_file_location("gallery_make", DOCS / "gallery" / "make.py")
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    entries = h.gallery_entries()
    drawing = make.drawing_digest()
    stale = []
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        e = entries.get(path.stem)
        if (e is None or e["scenario_sha256"] != make.digest([path]) or e["drawing_code_sha256"] != drawing
                or not (DOCS / "gallery" / e["figure"]).exists()):
            stale.append(path.stem)
    examples = json.loads((DOCS / "gallery" / "manifest.json").read_text()).get("figures") or {}
    fm = make.figures_module()
    if (examples.get("inputs_sha256") != make.digest(fm.inputs()) or examples.get("drawing_code_sha256") != drawing
            or not all((DOCS / "figures" / f).exists() for f in examples.get("files", [None]))):
        stale.append("figures")
    assert not stale, f"regenerate: python docs/gallery/make.py {' '.join(stale)}"
    assert set(entries) <= {p.stem for p in (ROOT / "scenarios").glob("*.yaml")}


def test_the_docs_speak_of_the_product():
    """No issue numbers or diaries of how the work was organised in the README, the docs or the contributor pages."""
    texts = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "ARCHITECTURE.md", *DOCS.rglob("*.md")]
    bad = re.compile(r"\bissue #?\d+|(?<![\w&])#\d{1,3}\b|this stop|this phase|Targets of issue|Earlier measurements", re.I)
    found = [f"{p.relative_to(ROOT)}: {m.group(0)}" for p in texts for m in bad.finditer(p.read_text())]
    assert not found, found
