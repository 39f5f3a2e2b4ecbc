"""The kernel cache is verified before the C API sees it, and repaired when it is not whole.

Each test has its own cache folder (TAICHI_FIBRE_CACHE), filled from one
module built for the session; the ones where the C API could crash run
the real command line in a child process.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from taichi_fibre.engine import aot

ROOT = Path(__file__).resolve().parents[1]
NOTICE = "taichi-fibre: kernel cache {path} was corrupt ("


@pytest.fixture(scope="session")
def pristine(tmp_path_factory):
    """One module of this key, built once for the session (in a child process, like every build)."""
    root = tmp_path_factory.mktemp("pristine")
    env = {**os.environ, "TAICHI_FIBRE_CACHE": str(root), "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", "from taichi_fibre.engine import aot; print(aot.ensure_built())"],
                         env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    folder = Path(out.stdout.strip())
    assert aot.verify(folder)[0] is None
    return folder


@pytest.fixture
def cache(tmp_path, monkeypatch, pristine):
    """A private cache holding a copy of the pristine module; (module folder, env for a child)."""
    monkeypatch.setenv("TAICHI_FIBRE_CACHE", str(tmp_path))
    folder = aot.cache_dir() / aot.module_key()
    folder.parent.mkdir(parents=True)
    shutil.copytree(pristine, folder)
    env = {**os.environ, "TAICHI_FIBRE_CACHE": str(tmp_path), "PYTHONPATH": str(ROOT)}
    return folder, env


def fibre(env, *args, timeout=600):
    return subprocess.run([sys.executable, "-c", "import taichi_fibre_cli; taichi_fibre_cli.main()", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=timeout)


def rewrite_manifest(folder: Path) -> None:
    """Make a damaged module's manifest match it again (what no build writes: for a module that verifies yet fails)."""
    aot._write_manifest(folder, folder.name)


def test_a_build_writes_a_manifest_of_every_file_last(pristine):
    doc = json.loads((pristine / aot.MANIFEST).read_text())
    files = {p.name for p in pristine.iterdir() if p.name != aot.MANIFEST}
    assert set(doc["files"]) == files and {"signature.json", "metadata.tcb"} <= files
    assert doc["key"] == pristine.name
    newest = max(p.stat().st_mtime_ns for p in pristine.iterdir() if p.name != aot.MANIFEST)
    assert (pristine / aot.MANIFEST).stat().st_mtime_ns >= newest


def _truncate(folder, name):
    f = folder / name
    f.write_bytes(f.read_bytes()[:10])


def _flip(folder, name):
    f = folder / name
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0xFF
    f.write_bytes(bytes(data))


CORRUPTIONS = {
    "truncated metadata.tcb": (lambda d: _truncate(d, "metadata.tcb"), "metadata.tcb is truncated"),
    "truncated advance.ll": (lambda d: _truncate(d, "advance.ll"), "advance.ll is truncated"),
    "missing metadata.tcb": (lambda d: (d / "metadata.tcb").unlink(), "metadata.tcb is missing"),
    "garbage signature.json": (lambda d: (d / "signature.json").write_text("garbage"), "signature.json is"),
    "checksum mismatch": (lambda d: _flip(d, "metadata.json"), "metadata.json fails its checksum"),
    "no manifest": (lambda d: (d / aot.MANIFEST).unlink(), "no manifest.json"),
    "garbage manifest": (lambda d: (d / aot.MANIFEST).write_text('{"format": 1'), "manifest.json is garbage"),
    "empty folder": (lambda d: [p.unlink() for p in d.iterdir()], "empty folder"),
    "a file instead": (lambda d: (shutil.rmtree(d), d.write_text("x")), "not a folder"),
}


@pytest.mark.parametrize("name", CORRUPTIONS)
def test_verify_names_what_is_wrong(cache, name):
    folder, _ = cache
    damage, why = CORRUPTIONS[name]
    damage(folder)
    reason, signature = aot.verify(folder)
    assert reason is not None and reason.startswith(why) and signature is None


def test_verify_refuses_a_signature_that_would_mislead_the_c_api(cache):
    folder, _ = cache
    sig = json.loads((folder / "signature.json").read_text())
    sig["advance"][0]["ndim"] = 99  # beyond the C API's 16 dimensions
    (folder / "signature.json").write_text(json.dumps(sig))
    rewrite_manifest(folder)
    assert aot.verify(folder)[0].startswith("signature.json is garbage")


@pytest.mark.parametrize("name", ["truncated metadata.tcb", "garbage signature.json", "empty folder"])
def test_a_corrupt_cache_is_rebuilt_with_one_notice_and_never_crashes_a_bad_command(cache, name):
    """The preload thread meets the damage before the argument is checked: it verifies, rebuilds, says so."""
    folder, env = cache
    damage, why = CORRUPTIONS[name]
    damage(folder)
    out = fibre(env, "run", "/nonexistent.yaml")
    assert out.returncode == 2, out.stderr  # not -11 (SIGSEGV): a truncated metadata.tcb crashed the C API
    lines = out.stderr.splitlines()
    assert "error: /nonexistent.yaml: file not found" in lines
    notices = [ln for ln in lines if ln.startswith("taichi-fibre:")]
    assert len(notices) == 1, out.stderr
    assert notices[0].startswith(NOTICE.format(path=folder) + why) and notices[0].endswith("); rebuilt")
    assert aot.verify(folder)[0] is None
    again = fibre(env, "run", "/nonexistent.yaml")  # repaired: nothing more to say
    assert again.returncode == 2 and again.stderr.splitlines() == ["error: /nonexistent.yaml: file not found"]


def test_a_module_that_verifies_but_does_not_load_is_rebuilt_not_left_slow(cache):
    """The C API refuses it (a kernel's code is cut short, the manifest matches): rebuilt, then the AOT path."""
    folder, env = cache
    _truncate(folder, "advance.ll")
    rewrite_manifest(folder)
    assert aot.verify(folder)[0] is None
    code = "from taichi_fibre.engine import runtime; print(runtime.init().backend)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["aot"]
    notices = [ln for ln in out.stderr.splitlines() if ln.startswith("taichi-fibre:")]
    assert len(notices) == 1 and notices[0].startswith(f"{NOTICE.format(path=folder)}the C API could not load it")
    assert notices[0].endswith("); rebuilt")
    again = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert again.stdout.split() == ["aot"] and "taichi-fibre:" not in again.stderr


def test_a_module_that_still_does_not_load_after_a_rebuild_says_so_and_is_tried_again_next_time(cache, monkeypatch,
                                                                                                   capsys):
    folder, _ = cache
    attempts = []

    class Refused(aot.Module):
        def __init__(self, path, signature):
            attempts.append(path)
            raise aot._LoadError("Taichi C API error -9 loading kernel advance: refused")

    monkeypatch.setattr(aot, "Module", Refused)
    monkeypatch.setattr(aot, "_LOADED", {})
    with pytest.raises(aot.AotError) as info:
        aot._load_now()
    assert attempts == [folder, folder]  # as found, then rebuilt
    assert "does not load even freshly built" in str(info.value) and "the next run builds it again" in str(info.value)
    assert f"kernel cache {folder} was corrupt (the C API could not load it" in capsys.readouterr().err
    assert not folder.exists()  # so the next process builds it again rather than staying on the slow path
    assert aot.verify(folder)[0] == "missing"


def test_a_c_runtime_that_cannot_start_falls_back_with_one_notice_and_leaves_the_module(cache):
    """Not the module's fault (here: no runtime bitcode): no rebuild, Taichi's front end, one notice."""
    folder, env = cache
    code = "from taichi_fibre.engine import runtime; print(runtime.init().backend)"
    out = subprocess.run([sys.executable, "-c", code], env={**env, "TI_LIB_DIR": "/nonexistent"},
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and out.stdout.split() == ["jit"], out.stderr
    notices = [ln for ln in out.stderr.splitlines() if ln.startswith("taichi-fibre:")]
    assert len(notices) == 1 and notices[0].endswith("; using Taichi's Python front end"), out.stderr
    assert "creating the CPU runtime" in notices[0]
    assert aot.verify(folder)[0] is None


def test_a_killed_build_is_cleaned_up_and_the_module_built(tmp_path, monkeypatch):
    monkeypatch.setenv("TAICHI_FIBRE_CACHE", str(tmp_path))
    parent, key = aot.cache_dir(), aot.module_key()
    parent.mkdir(parents=True)
    stray = parent / f"{aot.BUILD_PREFIX}{key}-killed"  # a build of this key killed before its rename
    (stray / "advance.ll").parent.mkdir()
    (stray / "advance.ll").write_text("half")
    old = parent / f"{aot.BUILD_PREFIX}0123456789abcdef-old"  # another key's, hours old
    old.mkdir()
    os.utime(old, (time.time() - 2 * aot.STALE_BUILD_S,) * 2)
    young = parent / f"{aot.BUILD_PREFIX}0123456789abcdef-young"  # another key's, maybe building now
    young.mkdir()
    mine = parent / "notes"  # not the tool's
    mine.mkdir()
    os.utime(mine, (time.time() - 2 * aot.STALE_BUILD_S,) * 2)
    lookalike = parent / f"{aot.BUILD_PREFIX}backup"  # the prefix, but not a name the tool gives
    lookalike.mkdir()
    os.utime(lookalike, (time.time() - 2 * aot.STALE_BUILD_S,) * 2)
    err = subprocess.run([sys.executable, "-c", "from taichi_fibre.engine import aot; aot.ensure_built()"],
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=600)
    assert err.returncode == 0, err.stderr
    assert err.stderr.strip() == (f"{NOTICE.format(path=parent / key)}an interrupted build left {stray.name}); "
                                  "rebuilt")
    assert aot.verify(parent / key)[0] is None
    assert not stray.exists() and not old.exists()
    assert young.exists() and mine.exists() and lookalike.exists()
    assert not [p for p in parent.iterdir() if p.name.startswith(aot.BUILD_PREFIX) and key in p.name]


def at_once(env, code, n=2):
    """``n`` Python processes running ``code`` at the same time: the processes and their (stdout, stderr)."""
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(n)]
    return procs, [p.communicate(timeout=600) for p in procs]


@pytest.mark.parametrize("start", ["empty", "corrupt"])
def test_two_processes_building_at_once_both_end_with_a_valid_module(tmp_path, start, pristine):
    env = {**os.environ, "TAICHI_FIBRE_CACHE": str(tmp_path), "PYTHONPATH": str(ROOT)}
    folder = tmp_path / "kernels" / pristine.name
    if start == "corrupt":
        shutil.copytree(pristine, folder)
        _truncate(folder, "metadata.tcb")
    code = "from taichi_fibre.engine import aot; print(aot.load().kernel('energies') and aot.ensure_built())"
    procs, outs = at_once(env, code)
    for p, (stdout, stderr) in zip(procs, outs):
        assert p.returncode == 0, stderr
        assert stdout.strip() == str(folder)
    assert aot.verify(folder)[0] is None
    notices = [ln for _, e in outs for ln in e.splitlines() if ln.startswith("taichi-fibre:")]
    assert len(notices) == (1 if start == "corrupt" else 0)  # one repairs it, the other finds it whole
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(aot.BUILD_PREFIX)]


# ------------------------------------------------------------------ a fresh install: built in the background
BUILDING = "taichi-fibre: no kernel module for this version yet: this run compiles its kernels with Taichi's Python " \
           "front end, and the module is built in the background when it ends"
# One short test, its numbers as JSON (the wall time and the provenance aside), and the backend that ran it.
RUN = ("import json, taichi_fibre as tf; from taichi_fibre.engine import runtime; "
       "r = tf.run(tf.load_scenario('scenarios/unretted.yaml', ['fibre.length=5 mm'])).as_dict(); "
       "r.pop('wall_time_s'); print(runtime.current().backend); print(json.dumps(r, sort_keys=True))")


def wait_built(folder: Path, timeout: float = 600.0) -> None:
    """Until no process holds the key's build lock and the module verifies (a background build ends)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not aot._busy(folder.parent, folder.name) and aot.verify(folder, folder.name)[0] is None:
            return
        time.sleep(0.2)
    raise AssertionError(f"no module in {folder} after {timeout} s")


def child(env, code, timeout=600):
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


def test_a_fresh_install_runs_on_the_front_end_while_the_module_builds_in_the_background(tmp_path):
    """The first run says so once and runs on Taichi's front end; the next one on the module, with bitwise its numbers."""
    env = {**os.environ, "TAICHI_FIBRE_CACHE": str(tmp_path), "PYTHONPATH": str(ROOT)}
    folder = tmp_path / "kernels" / aot.module_key()
    first = child(env, RUN)
    assert first.returncode == 0, first.stderr
    notices = [ln for ln in first.stderr.splitlines() if ln.startswith("taichi-fibre:")]
    assert len(notices) == 1 and notices[0].startswith(BUILDING), first.stderr
    backend, numbers = first.stdout.splitlines()
    assert backend == "jit"
    wait_built(folder)
    assert not [p.name for p in folder.parent.iterdir() if p.name.startswith((aot.BUILD_PREFIX, aot.FAILED_PREFIX))]
    second = child(env, RUN)
    assert second.returncode == 0 and "taichi-fibre:" not in second.stderr, second.stderr
    assert second.stdout.splitlines() == ["aot", numbers]  # the module built meanwhile gives the same numbers


def test_two_first_runs_at_once_both_run_and_leave_one_whole_module(tmp_path):
    env = {**os.environ, "TAICHI_FIBRE_CACHE": str(tmp_path), "PYTHONPATH": str(ROOT)}
    folder = tmp_path / "kernels" / aot.module_key()
    code = "from taichi_fibre.engine import runtime; print(runtime.init().backend)"
    procs, outs = at_once(env, code)
    for p, (stdout, stderr) in zip(procs, outs):
        assert p.returncode == 0, stderr
        assert stdout.split() == ["jit"] and BUILDING in stderr
    wait_built(folder)
    assert not [p.name for p in folder.parent.iterdir() if p.name.startswith((aot.BUILD_PREFIX, aot.FAILED_PREFIX))]
    assert child(env, code).stdout.split() == ["aot"]


def test_a_background_build_killed_halfway_leaves_no_module_and_the_next_build_cleans_up(tmp_path, monkeypatch):
    monkeypatch.setenv("TAICHI_FIBRE_CACHE", str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    parent, key = aot.cache_dir(), aot.module_key()
    proc = aot.build_in_background(key, after=None)  # at once (not after this process ends)
    assert proc is not None
    end = time.monotonic() + 300
    while not list(parent.glob(f"{aot.BUILD_PREFIX}{key}-*")):  # its folder made, the compiler started
        assert proc.poll() is None and time.monotonic() < end, "the build ended before it could be killed"
        time.sleep(0.02)
    os.killpg(proc.pid, 9)  # the builder and the compiler it started, halfway
    proc.wait()
    assert list(parent.glob(f"{aot.BUILD_PREFIX}{key}-*"))  # what it left is only its build folder
    assert aot.verify(parent / key)[0] == "missing"  # nothing half-written where a module is looked for
    assert aot.build_in_background(key, after=None) is not None  # the lock is free again: a new build starts
    wait_built(parent / key)
    assert not [p.name for p in parent.iterdir() if p.name.startswith((aot.BUILD_PREFIX, aot.FAILED_PREFIX))]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_background_build_stopped_by_a_signal_leaves_nothing(tmp_path, monkeypatch, signum):
    """SIGTERM (or SIGINT) to the detached builder, halfway: its compiler stopped, its folder removed, no
    failure kept, the lock free, no module."""
    monkeypatch.setenv("TAICHI_FIBRE_CACHE", str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    parent, key = aot.cache_dir(), aot.module_key()
    proc = aot.build_in_background(key, after=None)
    assert proc is not None
    end = time.monotonic() + 300
    while not list(parent.glob(f"{aot.BUILD_PREFIX}{key}-*")):
        assert proc.poll() is None and time.monotonic() < end, "the build ended before it could be stopped"
        time.sleep(0.02)
    time.sleep(0.5)  # the compiler running
    os.kill(proc.pid, signum)
    assert proc.wait(timeout=30) != 0
    time.sleep(0.5)
    left = [p.name for p in parent.iterdir() if p.name.startswith((aot.BUILD_PREFIX, aot.FAILED_PREFIX))]
    assert not left and aot.verify(parent / key)[0] == "missing" and not aot._busy(parent, key)


def test_after_a_failed_background_build_the_next_run_builds_in_the_foreground(cache):
    """A build that failed in the background (its reason kept) is not retried out of sight: built here, said here."""
    folder, env = cache
    shutil.rmtree(folder)
    failed = folder.parent / f"{aot.FAILED_PREFIX}{folder.name}"
    failed.write_text("building the engine's AOT module failed: no compiler\n")
    out = child(env, "from taichi_fibre.engine import runtime; print(runtime.init().backend)")
    assert out.returncode == 0 and out.stdout.split() == ["aot"], out.stderr
    assert BUILDING not in out.stderr
    assert aot.verify(folder)[0] is None and not failed.exists()


@pytest.fixture
def cli_signals():
    """The command line's SIGINT and SIGTERM handlers, and a way to deliver one as if it came now."""
    import signal

    from taichi_fibre import signals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signals.install()
    signals.reset()

    def deliver():
        signals._handler(signal.SIGINT, None)

    yield deliver
    for s, handler in before.items():
        signal.signal(s, handler)
    signals.reset()


@pytest.mark.parametrize("when", ["making its folder", "building", "removing its folder"])
def test_ctrl_c_during_a_foreground_build_leaves_no_build_folder(tmp_path, monkeypatch, cli_signals, when):
    """Whenever Ctrl-C comes during a build, its folder is removed: the signal waits for the folder to be
    known (made) and for its removal to end."""
    monkeypatch.setenv("TAICHI_FIBRE_CACHE", str(tmp_path))
    real_mkdtemp, real_remove = aot.tempfile.mkdtemp, aot._remove

    def mkdtemp(**kw):
        path = real_mkdtemp(**kw)
        if when == "making its folder":
            cli_signals()
        return path

    def build_in(tmp, key):
        (tmp / "advance.ll").write_text("half")
        if when == "building":
            cli_signals()
        raise aot.AotError("the build failed")

    def remove(path):
        if when == "removing its folder":
            cli_signals()
        real_remove(path)

    monkeypatch.setattr(aot.tempfile, "mkdtemp", mkdtemp)
    monkeypatch.setattr(aot, "_build_in", build_in)
    monkeypatch.setattr(aot, "_remove", remove)
    with pytest.raises((KeyboardInterrupt, aot.AotError)):
        aot._ensure()
    assert not [p.name for p in aot.cache_dir().iterdir() if p.name.startswith(aot.BUILD_PREFIX)]
