"""Refusals through the real entry point (``taichi_fibre_cli.main`` in a child): one line ``error: ...``, no box, no traceback."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]
SCN = str(SCENARIOS / "unretted.yaml")


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """The child's environment: this checkout, and a private kernel cache (built by the first test needing it)."""
    return {**os.environ, "PYTHONPATH": str(ROOT), "TAICHI_FIBRE_CACHE": str(tmp_path_factory.mktemp("cache"))}


def fibre(env, *args, **kw):
    return subprocess.run([sys.executable, "-c", "import taichi_fibre_cli; taichi_fibre_cli.main()", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=600, **kw)


def assert_one_line(out, code, *words):
    assert out.returncode == code, (out.returncode, out.stderr)
    lines = out.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    for w in words:
        assert w in lines[0], lines[0]
    for junk in ("Traceback", "╭", "│", "Usage:"):
        assert junk not in out.stderr + out.stdout
    return lines[0]


@pytest.mark.parametrize("args,words", [
    (["run", SCN, "--bogus"], ["--bogus", "fibre run --help"]),              # unknown option
    (["run"], ["missing argument", "scenario"]),                               # missing argument
    (["run", SCN, "--threads", "0"], ["--threads"]),                           # bad value: out of range
    (["run", SCN, "--threads", "abc"], ["--threads"]),                         # bad value: not a number
    (["sweep", SCN, "--vtk-every", "3"], ["--vtk-every"]),                     # an option of another command
    (["frob"], ["frob", "fibre --help"]),                                      # unknown command
    (["--plot-format", "gif", "run", SCN], ["--plot-format"]),                 # the group's own option
    (["run", SCN, "--arch", "nonsense", "--out", "never"], ["--arch", "nonsense"]),
    (["run", SCN, "--arch=", "--out", "never"], ["--arch", "''"]),               # empty: never cpu silently
    (["run", SCN, "--checkpoint-every", "3000000000", "--out", "never"], ["--checkpoint-every"]),  # past 2^31
])
def test_usage_errors_are_one_line_and_exit_2(env, tmp_path, args, words):
    assert_one_line(fibre(env, *args, cwd=tmp_path), 2, *words)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("arch", ["cuda", "vulkan", "gpu"])
def test_an_unavailable_arch_is_one_line_naming_the_option(env, tmp_path, arch):
    """'gpu' probed OpenGL after CUDA and Vulkan, and that crashed the process without a display."""
    out = fibre(env, "run", SCN, "--arch", arch, "--out", tmp_path / "o", "--json")
    assert out.returncode >= 0, out.returncode  # no crash (SIGSEGV was -11)
    if out.returncode == 0:
        pytest.skip(f"this machine has a working {arch} backend")
    assert_one_line(out, 2, "--arch", arch)
    assert not (tmp_path / "o").exists()


def test_help_still_works(env):
    for args in (["--help"], ["run", "--help"]):
        out = fibre(env, *args)
        assert out.returncode == 0 and "Usage" in out.stdout and not out.stderr, out.stderr
    bare = fibre(env)  # no arguments: the help, as before
    assert "Usage" in bare.stdout and "Traceback" not in bare.stderr


def test_a_commands_own_exit_code_passes_through(env, tmp_path):
    line = assert_one_line(fibre(env, "run", tmp_path / "nope.yaml", "--out", tmp_path / "o"), 2)
    assert line == f"error: {tmp_path / 'nope.yaml'}: file not found"
    out = fibre(env, "show", SCN, "--json")
    assert out.returncode == 0 and out.stdout.startswith("{"), out.stderr


def test_ctrl_c_outside_a_command_exits_130_with_one_line(env):
    """SIGINT before the app is even imported (here: as the preload starts)."""
    code = ("import os, signal, taichi_fibre_cli as cli; cli._preload = lambda args: os.kill(os.getpid(), signal.SIGINT); "
            "cli.main()")
    out = subprocess.run([sys.executable, "-c", code, "show", SCN], env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.stderr.splitlines() == ["error: interrupted"]
    assert out.returncode == 130


def test_ctrl_c_at_a_prompt_exits_130_with_one_line(env, tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", "import taichi_fibre_cli; taichi_fibre_cli.main()", "init", str(tmp_path / "x.yaml")],
                            env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = ""
    deadline = time.time() + 120
    while "fibre type" not in seen and time.time() < deadline:
        seen += proc.stdout.read(1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert err.splitlines() == ["error: interrupted"], err
    assert proc.returncode == 130
    assert not (tmp_path / "x.yaml").exists()


def test_the_end_of_input_at_a_prompt_is_one_line(env, tmp_path):
    out = fibre(env, "init", tmp_path / "x.yaml", stdin=subprocess.DEVNULL)
    assert_one_line(out, 2, "input ended")


def test_a_signal_as_the_process_exits_leaves_its_exit_code():
    """A signal that arrives once the command has finished (after it, as the interpreter exits) is
    ignored: the exit code stays the command's, not death by the signal."""
    for when in ("atexit.register(lambda: os.kill(os.getpid(), signal.SIGINT))",  # as the interpreter exits
                 "cli._wait_for_preload = lambda: (os.kill(os.getpid(), signal.SIGTERM), time.sleep(0.2))"):
        code = f"import atexit, os, signal, time, taichi_fibre_cli as cli; cli._run = lambda args: 0; {when}; cli.main()"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
        assert out.returncode == 0 and not out.stderr, (when, out.returncode, out.stderr)


def test_a_warning_is_one_line_once():
    """Python's warnings (a library's, or the tool's) reach stderr as one line each, once."""
    code = ("import warnings, taichi_fibre_cli as cli; "
            "cli._run = lambda args: [warnings.warn('overflow\\n  in square', RuntimeWarning) for _ in range(3)] and 0; "
            "cli.main()")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and out.stderr.splitlines() == ["warning: overflow in square"], out.stderr


@pytest.mark.parametrize("twist", ["1e-300 turns/m", "1e-320 turns/m", "1e-300 deg"])
def test_a_twist_too_small_for_a_float_is_no_noise(env, twist):
    out = fibre(env, "show", SCENARIOS / "sweep_twist.yaml", "--set", f"fibre.twist={twist}", "--json")
    assert out.returncode == 0 and not out.stderr, out.stderr


@pytest.mark.parametrize("args", [["run"], ["show"], ["sweep", "--vary", "fibre.length=10mm,20mm"], ["animate"],
                                  ["calibrate", "--measured-stress", "300 MPa", "--measured-elongation", "0.5 mm"]])
def test_a_population_scenario_given_to_a_one_test_command_is_refused_in_one_line(env, tmp_path, args):
    """A scenario with a distribution is a population's: every command of single tests says so, naming the
    drawn field (a plain `fibre run` of it was a TypeError traceback)."""
    out_args = ["--out", str(tmp_path / ("a.gif" if args[0] == "animate" else "out"))] if args[0] != "show" else []
    out = fibre(env, args[0], SCENARIOS / "population_unretted.yaml", *args[1:], *out_args)
    assert_one_line(out, 2, "fibre.diameter", "is a distribution")
    assert not (tmp_path / "out").exists() and not (tmp_path / "a.gif").exists()
