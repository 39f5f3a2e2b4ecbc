"""The house rules of the code: the front end installs under its own name and stays thin."""
import json
import os
import subprocess
import sys

import pytest

INSTALLED = """
import importlib.util, json
from importlib import metadata
dist = metadata.distribution("taichi-fibre")
print(json.dumps({"top_level": (dist.read_text("top_level.txt") or "").split(),
                  "files": sorted({f.parts[0] for f in dist.files or []}),
                  "fibre": [ep.value for ep in dist.entry_points if ep.name == "fibre"],
                  "cli": importlib.util.find_spec("cli") is not None,
                  "taichi_fibre_cli": importlib.util.find_spec("taichi_fibre_cli") is not None}))
"""


def test_the_distribution_installs_no_top_level_cli(tmp_path):
    """The folder cli/ installs as taichi_fibre_cli: a top-level 'cli' would collide with other distributions.

    Asked of the installed environment, away from the checkout (neither its folder, whose egg-info lists
    the sources, nor PYTHONPATH).
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", INSTALLED], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert "cli" not in got["top_level"] and {"taichi_fibre", "taichi_fibre_cli"} <= set(got["top_level"]), got
    assert "cli" not in got["files"], got
    assert got["fibre"] == ["taichi_fibre_cli:main"]
    assert got["taichi_fibre_cli"] and not got["cli"], got


# ------------------------------------------------------------------ a thin command line
import ast  # noqa: E402
import re  # noqa: E402
from pathlib import Path  # noqa: E402

CLI = Path(__file__).resolve().parents[1] / "cli"
READERS = {"open", "load", "loads", "safe_load", "full_load", "unsafe_load", "read_text", "read_bytes", "read_saved",
           "read_json", "read_manifest", "read_checkpoint", "load_summary", "fromfile", "loadtxt", "genfromtxt"}


def _tree(name):
    return ast.parse((CLI / name).read_text(), filename=name)


def _called(node) -> str | None:
    f = node.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None


def test_the_command_line_never_imports_the_engine():
    for path in sorted(CLI.glob("*.py")):
        text = path.read_text()
        assert not re.search(r"taichi_fibre\.engine|from\s+taichi_fibre\s+import\s+[^\n]*\bengine\b|from\s+\.+engine",
                             text), path.name
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                assert not any("engine" in n for n in names), (path.name, node.lineno)


def test_the_command_line_reads_no_results_file():
    """The study that writes a format reads it back; the front end only shows what the library returns."""
    for path in sorted(CLI.glob("*.py")):
        for node in ast.walk(_tree(path.name)):
            if isinstance(node, ast.Call):
                assert _called(node) not in READERS, (path.name, node.lineno, _called(node))
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                modules = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                assert not {"json", "pickle", "csv", "numpy", "np"} & {m.split(".")[0] for m in modules}, \
                    (path.name, node.lineno)


def _library_calls(fn, module_names: set[str]) -> list[tuple[str, str]]:
    """The calls in ``fn`` of what it (or its module) imported from taichi_fibre, as (name, attribute)."""
    names = set(module_names)
    for node in ast.walk(fn):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("taichi_fibre"):
            names |= {a.asname or a.name for a in node.names}
    calls = []
    for node in ast.walk(fn):
        if isinstance(node, ast.Call):
            root, attr = node.func, None
            while isinstance(root, ast.Attribute):
                attr, root = root.attr, root.value
            if isinstance(root, ast.Name) and root.id in names:
                calls.append((root.id, attr))
    return calls


def test_each_command_calls_one_use_case_of_the_library():
    """A command parses its options, calls its function of taichi_fibre.commands and shows the outcome:
    a use case written in the front end (a folder check, a resume, a figure) would call more of the library."""
    tree = _tree("app.py")
    imported = {a.asname or a.name for node in tree.body if isinstance(node, ast.ImportFrom)
                and (node.module or "").startswith("taichi_fibre") for a in node.names}
    commands = [fn for fn in tree.body if isinstance(fn, ast.FunctionDef)
                and any("app.command" in ast.unparse(d) for d in fn.decorator_list)]
    assert {fn.name for fn in commands} >= {"run", "show", "calibrate", "sweep", "population", "reproduce",
                                             "measure", "init", "animate"}
    for fn in commands:
        assert _library_calls(fn, imported) == [("commands", fn.name)], fn.name
    # nor do the module's other functions hold a use case: only the signals, the version and --plot-format
    others = [fn for fn in tree.body if isinstance(fn, ast.FunctionDef) and fn not in commands]
    allowed = {("signals", "reset"), ("signals", "exit_code"), ("git_revision", None)}
    for fn in others:
        assert set(_library_calls(fn, imported)) <= allowed, fn.name



@pytest.mark.parametrize("args, preloaded", [
    (["run", "s.yaml"], True), (["--plot-format", "svg", "run", "s.yaml"], True), (["show", "s.yaml"], False),
    (["run", "--help"], False), (["run", "s.yaml", "--threads", "1"], False), (["run", "s.yaml", "--arch", "cuda"], False)])
def test_the_kernels_preload_for_engine_commands_only(monkeypatch, args, preloaded):
    """An engine command on the CPU with all cores (whatever global option comes first) starts
    loading the kernels before Typer is imported; others load nothing."""
    import taichi_fibre_cli as cli_main
    from taichi_fibre import preload

    started = []
    monkeypatch.setattr(preload, "start", lambda: started.append(True))
    cli_main._preload(args)
    assert bool(started) == preloaded
