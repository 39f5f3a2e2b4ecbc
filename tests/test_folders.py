"""A user's files are sacred: manifests, --force, --resume, the lock, staging, interruption,
checkpoints, write failures and the umask. Every test puts a foreign file in harm's way first."""
import errno
import json
import os
import signal
import shutil
import subprocess
import sys
import time

import pytest
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import ROOT, SCENARIOS
from taichi_fibre import folders, signals
from taichi_fibre.engine import state

runner = CliRunner()
UNRETTED = str(SCENARIOS / "unretted.yaml")


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def manifest(folder):
    return json.loads((folder / folders.MANIFEST).read_text())


def result_numbers(folder):
    doc = json.loads((folder / "result.json").read_text())["result"]
    doc.pop("wall_time_s")
    return doc


@pytest.fixture
def interrupt_after(monkeypatch):
    """Interrupt (Ctrl-C, or SIGTERM with signum=15) on the n-th kernel launch, each launch at most 500 steps."""
    monkeypatch.setitem(signals._STATE, "signal", None)
    calls = {"n": 0, "limit": None, "signum": signal.SIGINT}
    real = state.Batch.advance

    def advance(self, n_steps):
        calls["n"] += 1
        if calls["limit"] is not None and calls["n"] > calls["limit"]:
            signals._handler(calls["signum"], None)  # what the installed handler does
        real(self, min(n_steps, 500))

    monkeypatch.setattr(state.Batch, "advance", advance)

    def arm(limit, signum=signal.SIGINT):
        calls.update(n=0, limit=limit, signum=signum)

    return arm


# ---------------------------------------------------------------- what --out may be
def test_out_may_not_be_or_contain_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text((SCENARIOS / "unretted.yaml").read_text())
    (tmp_path / "thesis.tex").write_text("years of work")
    for out in (".", "..", str(tmp_path)):
        r = invoke("run", "s.yaml", "--out", out, "--force")
        assert r.exit_code == 2 and "current folder" in r.stderr, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml", "thesis.tex"]


def test_out_may_not_contain_an_input_file(tmp_path):
    scn = tmp_path / "lab" / "s.yaml"
    scn.parent.mkdir()
    scn.write_text((SCENARIOS / "unretted.yaml").read_text())
    r = invoke("run", scn, "--out", tmp_path / "lab", "--force")
    assert r.exit_code == 2 and "contains the input file" in r.stderr
    assert scn.read_text() == (SCENARIOS / "unretted.yaml").read_text()


def test_measure_refuses_to_write_over_its_raw_data(tmp_path):
    lab = tmp_path / "lab"
    lab.mkdir()
    (lab / "samples.csv").write_text("id,group,mass (mg),length (mm)\na,g,6,45\n")
    (lab / "a.csv").write_text("extension (mm),force (N)\n0,0\n0.5,10\n1,20\n")
    r = invoke("measure", lab / "samples.csv", "--out", lab, "--force")
    assert r.exit_code == 2 and "contains the input file" in r.stderr
    assert sorted(p.name for p in lab.iterdir()) == ["a.csv", "samples.csv"]


def test_a_folder_fibre_did_not_write_is_never_written_into(tmp_path):
    out = tmp_path / "mydata"
    out.mkdir()
    (out / "raw.csv").write_text("precious")
    for flags in ([], ["--force"], ["--resume"]):
        r = invoke("run", UNRETTED, "--out", out, *flags)
        assert r.exit_code == 2 and "fibre did not write it" in r.stderr, r.output
        r = invoke("sweep", UNRETTED, "--vary", "fibre.length=3mm,4mm", "--out", out, *flags)
        assert r.exit_code == 2
    assert [p.name for p in out.iterdir()] == ["raw.csv"] and (out / "raw.csv").read_text() == "precious"


# ---------------------------------------------------------------- --force replaces only what fibre wrote
def test_force_replaces_only_the_listed_files(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", UNRETTED, "--out", out, "--vtk", "--vtk-every", "1000").exit_code == 0
    listed = manifest(out)["files"]
    assert "result.json" in listed and any(f.startswith("vtk/") for f in listed)
    (out / "notes.txt").write_text("mine")
    (out / "vtk" / "my.pvsm").write_text("my ParaView state")
    r = invoke("run", UNRETTED, "--out", out)
    assert r.exit_code == 2 and "--force" in r.stderr
    r = invoke("run", UNRETTED, "--out", out, "--force", "--set", "fibre.length=10 mm")
    assert r.exit_code == 0, r.output
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "vtk" / "my.pvsm").read_text() == "my ParaView state"
    assert sorted(p.name for p in (out / "vtk").iterdir()) == ["my.pvsm"]  # the old series is gone
    assert result_numbers(out)["length_mm"] == pytest.approx(10.0)
    assert not any(f.startswith("vtk/") for f in manifest(out)["files"])


def test_a_tampered_manifest_deletes_nothing_outside(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", UNRETTED, "--out", out).exit_code == 0
    victim = tmp_path / "victim.txt"
    victim.write_text("outside")
    doc = manifest(out)
    doc["files"].append("../victim.txt")
    (out / folders.MANIFEST).write_text(json.dumps(doc))
    r = invoke("run", UNRETTED, "--out", out, "--force")
    assert r.exit_code == 2 and "files" in r.stderr
    assert victim.read_text() == "outside"
    (out / folders.MANIFEST).write_text("{not json")
    r = invoke("run", UNRETTED, "--out", out, "--force")
    assert r.exit_code == 2 and folders.MANIFEST in r.stderr


def test_a_foreign_file_with_a_result_name_is_not_replaced(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", UNRETTED, "--out", out, "--no-plot").exit_code == 0
    (out / "curve.png").write_bytes(b"my own figure")
    r = invoke("run", UNRETTED, "--out", out, "--force")  # now writes curve.png, which fibre did not write
    assert r.exit_code == 4 and "was not written by fibre" in r.stderr
    assert (out / "curve.png").read_bytes() == b"my own figure"
    assert manifest(out)["state"] == "complete" and (out / "result.json").is_file()


# ---------------------------------------------------------------- --resume continues only what is the same
def test_resume_only_with_the_same_inputs(interrupt_after, tmp_path):
    out = tmp_path / "s"
    args = ["sweep", UNRETTED, "--vary", "fibre.length=3mm,400mm", "--out", out]
    interrupt_after(6)
    assert invoke(*args).exit_code == 130
    assert manifest(out)["state"] == "partial"
    saved = (out / "sweep.json").read_text()
    (out / "mine.txt").write_text("mine")
    interrupt_after(None)
    r = invoke(*args, "--resume", "--set", "bond.modulus=1.1e10 Pa")
    assert r.exit_code == 2 and "bond.modulus" in r.stderr and "1.02e+10" in r.stderr, r.output
    r = invoke("sweep", UNRETTED, "--vary", "fibre.length=3mm,41mm", "--out", out, "--resume")
    assert r.exit_code == 2 and "points" in r.stderr
    r = invoke("run", UNRETTED, "--out", out, "--resume")
    assert r.exit_code == 2 and "fibre sweep" in r.stderr
    assert (out / "sweep.json").read_text() == saved
    r = invoke(*args, "--resume")
    assert r.exit_code == 0, r.output
    assert manifest(out)["state"] == "complete" and (out / "mine.txt").read_text() == "mine"


@pytest.mark.parametrize("bad", ["{broken", '{"points": [{"name": 3}]}', '{"points": "x"}',
                                 '{"points": [{"name": "a", "elongation_mm": NaN}]}'])
def test_malformed_resume_state_is_refused(interrupt_after, tmp_path, bad):
    out = tmp_path / "s"
    args = ["sweep", UNRETTED, "--vary", "fibre.length=3mm,400mm", "--out", out]
    interrupt_after(6)
    assert invoke(*args).exit_code == 130
    (out / "sweep.json").write_text(bad)
    interrupt_after(None)
    r = invoke(*args, "--resume")
    assert r.exit_code == 2, r.output
    assert "sweep.json" in r.stderr and r.exception is None or isinstance(r.exception, SystemExit)
    assert len(r.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------- interruption at any moment
def test_sigterm_during_a_sweep_keeps_finished_points(interrupt_after, tmp_path):
    out = tmp_path / "s"
    interrupt_after(6, signal.SIGTERM)
    r = invoke("sweep", UNRETTED, "--vary", "fibre.length=3mm,400mm", "--out", out)
    assert r.exit_code == 143, r.output
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["partial"] is True and len(doc["points"]) == 1


def test_a_signal_while_writing_waits_for_the_results(tmp_path, monkeypatch):
    from taichi_fibre import output

    real = output.write_run

    def write_run(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # arrives while the files are being written
        time.sleep(0.05)
        real(*args, **kwargs)

    monkeypatch.setattr(output, "write_run", write_run)
    monkeypatch.setitem(signals._STATE, "signal", None)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    signals.install()
    try:
        r = invoke("run", UNRETTED, "--out", tmp_path / "o")
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])
    assert r.exit_code == 143 and "results were written" in r.stderr, r.output
    assert manifest(tmp_path / "o")["state"] == "complete"
    assert result_numbers(tmp_path / "o")["elongation_mm"] == pytest.approx(0.871, abs=1e-3)


def test_a_signal_while_a_figure_is_drawn_ends_the_command_at_once_without_it(tmp_path, monkeypatch):
    """The results' data are written and the command ends within a moment; the figure being drawn (any
    figure: here one that would take 30 s) is left out and named, nothing of it is left on disk."""
    from taichi_fibre import plots

    sent = []

    def slow_figure(*args, **kwargs):
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(30)

    monkeypatch.setitem(plots.RUN_FIGURES, "load_extension", slow_figure)
    monkeypatch.setitem(signals._STATE, "signal", None)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    signals.install()
    try:
        r = invoke("run", UNRETTED, "--out", tmp_path / "o")
        took = time.monotonic() - sent[0]
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])
        signals.reset()
    assert r.exit_code == 130 and "results were written" in r.stderr and "not drawn: curve.png" in r.stderr, r.output
    assert took < 1.0
    assert manifest(tmp_path / "o")["state"] == "complete" and "curve.png" not in manifest(tmp_path / "o")["files"]
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == sorted(manifest(tmp_path / "o")["files"]
                                                                        + ["fibre-manifest.json"])


def test_interrupted_before_any_result_leaves_nothing(interrupt_after, tmp_path):
    interrupt_after(0)
    r = invoke("run", UNRETTED, "--out", tmp_path / "a" / "b")
    assert r.exit_code == 130
    assert list(tmp_path.iterdir()) == []  # the folders it made are gone again, no lock, no staging


def test_checkpointed_run_resumes_bitwise(interrupt_after, tmp_path):
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert invoke("run", UNRETTED, "--out", full, "--no-plot").exit_code == 0
    interrupt_after(4)  # checkpoints of 100 steps are written first (in the fast stage: the run ends at step 637)
    r = invoke("run", UNRETTED, "--out", cut, "--no-plot", "--checkpoint-every", "100")
    assert r.exit_code == 130 and "--resume" in r.stderr, r.output
    assert manifest(cut)["state"] == "partial" and "checkpoint.npz" in manifest(cut)["files"]
    (cut / "lab-notes.txt").write_text("mine")
    interrupt_after(None)
    assert invoke("run", UNRETTED, "--out", cut, "--no-plot").exit_code == 2  # partial: no silent replace
    r = invoke("run", UNRETTED, "--out", cut, "--no-plot", "--checkpoint-every", "100", "--resume")
    assert r.exit_code == 0, r.output
    assert result_numbers(cut) == result_numbers(full)
    assert (cut / "curve.csv").read_bytes() == (full / "curve.csv").read_bytes()
    assert not (cut / "checkpoint.npz").exists() and manifest(cut)["state"] == "complete"
    assert (cut / "lab-notes.txt").read_text() == "mine"


def test_an_interrupted_force_run_leaves_no_old_result_under_its_inputs(interrupt_after, tmp_path):
    """--force over other inputs, cut short after its first checkpoint: the earlier results are gone (they
    were replaced), never listed beside the new inputs; a user's file stays."""
    out = tmp_path / "o"
    assert invoke("run", UNRETTED, "--out", out, "--no-plot").exit_code == 0
    (out / "mine.txt").write_text("mine")
    interrupt_after(4)
    r = invoke("run", UNRETTED, "--out", out, "--no-plot", "--force", "--set", "bond.modulus=1.1e10 Pa",
               "--checkpoint-every", "100")
    assert r.exit_code == 130, r.output
    m = manifest(out)
    assert m["state"] == "partial" and m["files"] == ["checkpoint.npz"]
    assert "1.1e+10" in json.dumps(m["inputs"])
    assert not (out / "result.json").exists() and not (out / "curve.csv").exists()
    assert (out / "mine.txt").read_text() == "mine"


def test_a_killed_command_is_recognised_and_cleaned(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", UNRETTED, "--out", out).exit_code == 0
    (out / f"{folders.STAGING}99999").mkdir()
    (out / f"{folders.STAGING}99999" / "result.json").write_text("half")
    (out / folders.LOCK).write_text("99999 somewhere 2026-01-01T00:00:00\n")
    (out / ".my-hidden").write_text("mine")
    r = invoke("run", UNRETTED, "--out", out, "--force")
    assert r.exit_code == 0, r.output
    assert "took over the lock" in r.stderr and "removed .fibre-staging-99999" in r.stderr
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".my-hidden"]


# ---------------------------------------------------------------- one writer per folder
HOLDER = """
import sys, time
from taichi_fibre import folders
with folders.check(sys.argv[1], "run", {}, force=True).locked():
    print("locked", flush=True)
    time.sleep(120)
"""


def test_one_writer_per_folder_and_a_dead_owner_is_taken_over(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / folders.MANIFEST).write_text(json.dumps({"tool": "taichi-fibre", "command": "run", "state": "complete",
                                                    "files": [], "inputs": {}, "fingerprint": "0"}))
    (out / "mine.txt").write_text("mine")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert holder.stdout.readline().strip() == "locked"
        r = invoke("run", UNRETTED, "--out", out, "--force")
        assert r.exit_code == 2 and f"pid {holder.pid}" in r.stderr, r.output
    finally:
        holder.kill()  # kill -9: the lock file stays, the kernel releases the lock
        holder.wait()
    r = invoke("run", UNRETTED, "--out", out, "--force")
    assert r.exit_code == 0 and "took over the lock" in r.stderr, r.output
    assert not (out / folders.LOCK).exists() and (out / "mine.txt").read_text() == "mine"


# ---------------------------------------------------------------- writing
def test_output_location_is_checked_before_computing(tmp_path, monkeypatch):
    import taichi_fibre.runner as runner_module

    monkeypatch.setattr(runner_module, "run_batch", lambda *a, **k: pytest.fail("computed before the check"))
    (tmp_path / "file").write_text("x")
    r = invoke("run", UNRETTED, "--out", tmp_path / "file" / "o")
    assert r.exit_code == 2 and str(tmp_path / "file") in r.stderr, r.output


def test_a_write_failure_keeps_the_older_results(tmp_path, monkeypatch):
    from taichi_fibre import output

    out = tmp_path / "o"
    assert invoke("run", UNRETTED, "--out", out).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = output.write_run

    def full_disk(tmp, *args, **kwargs):
        real(tmp, *args, **kwargs)
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp / "curve.png"))

    monkeypatch.setattr(output, "write_run", full_disk)
    r = invoke("run", UNRETTED, "--out", out, "--force", "--set", "fibre.length=10 mm")
    assert r.exit_code == 4 and "No space left on device" in r.stderr, r.output
    assert len(r.stderr.strip().splitlines()) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no debris, no lock, old results


def test_results_follow_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        assert invoke("run", UNRETTED, "--out", tmp_path / "o").exit_code == 0
    finally:
        os.umask(old)
    assert (tmp_path / "o").stat().st_mode & 0o777 == 0o750
    for p in (tmp_path / "o").iterdir():
        assert p.stat().st_mode & 0o777 == 0o640, p.name


# ---------------------------------------------------------------- an unfinished test is not a result
def test_a_plan_that_cannot_finish_is_refused_before_it_runs(tmp_path):
    from taichi_fibre.runner import prepare_all
    from taichi_fibre.scenario import load_scenario

    steps = prepare_all([load_scenario(UNRETTED)])[0].plan.expected_steps  # the plan's own count, in the message
    for cmd in ("run", "show"):
        extra = ["--out", tmp_path / cmd] if cmd == "run" else []
        r = invoke(cmd, UNRETTED, "--set", "solver.max_steps=100", *extra)
        assert r.exit_code == 2 and "solver.max_steps" in r.stderr and f"{steps:,} steps" in r.stderr, r.output
    assert not (tmp_path / "run").exists()


def test_a_test_that_ends_at_the_step_cap_exits_4_without_derived_properties(tmp_path, monkeypatch):
    import taichi_fibre.loading as loading

    monkeypatch.setattr(loading, "refuse_unfinishable", lambda *a, **k: None)  # past the guard
    r = invoke("run", UNRETTED, "--out", tmp_path / "o", "--set", "solver.max_steps=100")
    assert r.exit_code == 4 and "step cap" in r.stderr, r.output
    doc = json.loads((tmp_path / "o" / "result.json").read_text())["result"]
    assert doc["status"] == "max_steps" and doc["steps"] == 100
    for key in ("curve_type", "elongation_mm", "max_stress_MPa", "modulus_GPa", "work_of_rupture_mJ"):
        assert doc[key] is None, key


def test_a_speedup_too_fast_to_be_quasi_static_needs_force_speedup(tmp_path):
    r = invoke("run", UNRETTED, "--out", tmp_path / "o", "--set", "solver.speedup=1e12")
    assert r.exit_code == 2 and "solver.min_steps" in r.stderr and "--force-speedup" in r.stderr
    r = invoke("run", UNRETTED, "--out", tmp_path / "o", "--set", "solver.speedup=1e7", "--force-speedup", "--json")
    assert r.exit_code == 4 and "not quasi-static" in r.stderr, r.output  # run as asked, and said so
    doc = json.loads(r.stdout)["result"]
    assert doc["steps"] < 2000 and doc["quasi_static"] is False


def test_the_wall_time_is_estimated_before_running(tmp_path):
    r = invoke("run", UNRETTED, "--out", tmp_path / "o", "--max-time", "1 ms")
    assert r.exit_code == 2 and "would take about" in r.stderr and "ball-steps" in r.stderr
    huge = ["--set", "fibre.length=5 km", "--set", "solver.max_steps=2000000000"]
    r = invoke("run", UNRETTED, "--out", tmp_path / "o", *huge)
    # refused in years, or before that as too large for this machine's memory (20.5 GiB)
    assert r.exit_code == 2 and ("years" in r.stderr or "GiB" in r.stderr), r.output
    r = invoke("show", UNRETTED, "--json", *huge)  # derived, not built: answers at once (and says what run would)
    assert r.exit_code == 0 or (r.exit_code == 2 and "GiB" in r.stderr), r.output
    derived = json.loads(r.stdout)["derived"]
    assert derived["derived_from_section"] is True and derived["n_balls"] == 14_705_883
    assert not (tmp_path / "o").exists()


def test_a_derived_plan_equals_the_built_one_for_a_straight_fibre():
    from taichi_fibre.loading import prepare
    from taichi_fibre.scenario import load_scenario

    scn = load_scenario(SCENARIOS / "unretted.yaml")
    built, derived = prepare(scn)[2], prepare(scn, build=False)[2]
    assert derived.derived_from_section and not built.derived_from_section
    assert {k: v for k, v in derived.as_dict().items() if k != "derived_from_section"} == \
        {k: v for k, v in built.as_dict().items() if k != "derived_from_section"}


# ---------------------------------------------------------------- found by an adversarial review
def test_nothing_is_written_through_a_symbolic_link(tmp_path):
    out, outside = tmp_path / "v", tmp_path / "outside"
    assert invoke("run", UNRETTED, "--out", out, "--vtk", "--vtk-every", "1000").exit_code == 0
    outside.mkdir()
    (outside / "balls.pvd").write_text("the user's own")
    shutil.rmtree(out / "vtk")
    (out / "vtk").symlink_to(outside)
    r = invoke("run", UNRETTED, "--out", out, "--vtk", "--vtk-every", "1000", "--force")
    assert r.exit_code == 4 and "symbolic link" in r.stderr, r.output
    assert [p.name for p in outside.iterdir()] == ["balls.pvd"] and (outside / "balls.pvd").read_text() == "the user's own"


def test_a_checkpoint_is_used_only_with_its_recorded_checksum(interrupt_after, tmp_path):
    import numpy as np

    out = tmp_path / "c"
    interrupt_after(3)
    assert invoke("run", UNRETTED, "--out", out, "--no-plot", "--checkpoint-every", "100").exit_code == 130
    interrupt_after(None)
    with np.load(out / "checkpoint.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["bond_balls"][:] = 10**8  # indices far out of range: the kernel would read wild memory
    np.savez(out / "checkpoint.npz", **arrays)
    r = invoke("run", UNRETTED, "--out", out, "--no-plot", "--checkpoint-every", "100", "--resume")
    assert r.exit_code == 2 and "checksum" in r.stderr, r.output


def test_a_command_stopped_while_renaming_leaves_a_folder_force_can_replace(tmp_path, monkeypatch):
    out = tmp_path / "k"
    assert invoke("run", UNRETTED, "--out", out, "--no-plot").exit_code == 0
    real, calls = os.replace, {"n": 0}

    def replace(src, dst):
        if folders.STAGING in str(src) and folders.STAGING not in str(dst):  # a result renamed into place
            calls["n"] += 1
            if calls["n"] == 3:  # two are in place, then the process dies
                raise SystemExit(137)
        real(src, dst)

    monkeypatch.setattr(folders.os, "replace", replace)
    invoke("run", UNRETTED, "--out", out, "--force", "--set", "bond.modulus=1.1e10 Pa")
    monkeypatch.setattr(folders.os, "replace", real)
    doc = manifest(out)
    assert doc["state"] == "writing" and {"curve.png", "result.json", "curve.csv"} <= set(doc["files"])
    for flags in ([], ["--resume"]):
        r = invoke("run", UNRETTED, "--out", out, *flags)
        assert r.exit_code == 2 and "putting" in r.stderr, r.output
    r = invoke("run", UNRETTED, "--out", out, "--force")
    assert r.exit_code == 0, r.output
    assert manifest(out)["state"] == "complete"
    assert sorted(p.name for p in out.iterdir()) == sorted([folders.MANIFEST, *manifest(out)["files"]])


def test_the_tools_own_names_are_not_taken_from_a_user(tmp_path):
    out = tmp_path / "st"
    (out / ".fibre-staging-backup").mkdir(parents=True)
    (out / ".fibre-staging-backup" / "thesis.txt").write_text("data")
    r = invoke("run", UNRETTED, "--out", out)
    assert r.exit_code == 2 and "fibre did not write it" in r.stderr
    shutil.rmtree(out / ".fibre-staging-backup")
    (out / ".fibre-staging-12345").mkdir()  # the tool's own pattern, but no lock of a fibre with that pid
    (out / ".fibre-staging-12345" / "thesis.tex").write_text("data")
    r = invoke("run", UNRETTED, "--out", out)
    assert r.exit_code == 2 and (out / ".fibre-staging-12345" / "thesis.tex").read_text() == "data"
    shutil.rmtree(out / ".fibre-staging-12345")
    (out / folders.LOCK).write_text("my notes about locks")
    r = invoke("run", UNRETTED, "--out", out)
    assert r.exit_code == 2, r.output
    assert (out / folders.LOCK).read_text() == "my notes about locks"


def test_what_another_command_wrote_after_the_check_is_decided_again(tmp_path):
    out = tmp_path / "race"
    late = folders.check(out, "run", {})  # checked while the folder is still empty
    assert invoke("run", UNRETTED, "--out", out).exit_code == 0  # meanwhile another command writes it
    with pytest.raises(folders.FibreError, match="--force"):
        with late.locked():
            pass
    assert manifest(out)["state"] == "complete" and (out / "result.json").is_file()


def test_a_second_signal_does_not_cut_short_the_saving():
    signals.reset()
    with pytest.raises(KeyboardInterrupt):
        signals._handler(signal.SIGINT, None)
    signals._handler(signal.SIGTERM, None)  # soon after: ignored while the first is handled
    assert signals.exit_code() == 130
    signals.reset()


# ---------------------------------------------------------------- found by a second adversarial review
def test_a_beam_that_breaks_is_no_result(tmp_path):
    r = invoke("run", UNRETTED, "--set", "fibre.length=3 mm", "--set", "test.kind=cantilever",
               "--set", "test.tip_force=1 N", "--out", tmp_path / "c", "--json")
    assert r.exit_code == 4 and "broke" in r.stderr, r.output
    doc = json.loads(r.stdout)["result"]
    assert doc["status"] == "broken" and doc["tip_deflection_mm"] is None and doc["broken_bonds"] >= 1


def test_a_target_stress_above_the_strength_is_never_reached(tmp_path):
    r = invoke("run", UNRETTED, "--set", "test.stop=target_stress", "--set", "test.target_stress=1000 MPa",
               "--out", tmp_path / "t", "--json")
    assert r.exit_code == 4 and "target stress" in r.stderr, r.output
    doc = json.loads(r.stdout)["result"]
    assert doc["status"] == "broken_before_target" and doc["elongation_mm"] is None


def test_a_diverged_point_does_not_discard_the_sweep(tmp_path, monkeypatch):
    # With the critical step estimated three times too long, safety 1 diverges and safety 0.3 (0.9 of the
    # real critical step) does not. (A cantilever under 1e9 N used to diverge here: its broken end flew a
    # hundred lengths along the axis, which now ends the test as broken, in whatever direction it flies.)
    from taichi_fibre import loading

    real = loading.critical_timesteps
    monkeypatch.setattr(loading, "critical_timesteps", lambda *a, **k: [3.0 * dt for dt in real(*a, **k)])
    out = tmp_path / "s"
    # (at one speed: under the grip schedule the unstable point breaks a bond before its forces turn non-finite,
    # and says not quasi-static: tests/test_schedule.py)
    r = invoke("sweep", UNRETTED, "--set", "fibre.length=3 mm", "--set", "solver.grip_schedule=false",
               "--vary", "solver.timestep_safety=0.3,1.0", "--out", out)
    assert r.exit_code == 3 and "diverged" in r.stderr, r.output
    points = json.loads((out / "sweep.json").read_text())["points"]
    assert [p["status"] for p in points] == ["done", "diverged"] and points[0]["elongation_mm"] > 0


def test_sweep_outputs_are_checked_first_and_text_ones_tabulated(tmp_path):
    args = ["sweep", UNRETTED, "--vary", "fibre.length=3 mm,4 mm"]
    r = invoke(*args, "--outputs", "elongaton_mm", "--out", tmp_path / "a")
    assert r.exit_code == 2 and "did you mean 'elongation_mm'" in r.stderr and not (tmp_path / "a").exists()
    r = invoke(*args, "--outputs", "failure_mode,curve_type,elongation_mm", "--out", tmp_path / "b", "--json")
    assert r.exit_code == 0, r.output
    assert [p["failure_mode"] for p in json.loads(r.stdout)["points"]] == ["tension", "tension"]
    assert not (tmp_path / "b" / "sweep_failure_mode.png").exists()


def test_a_checkpoint_interrupted_while_saved_falls_back_to_the_one_before(interrupt_after, tmp_path, monkeypatch):
    out = tmp_path / "c"
    real, calls = folders.os.replace, {"n": 0}

    def replace(src, dst):
        if str(dst).endswith("checkpoint.npz"):
            calls["n"] += 1
            if calls["n"] == 3:  # the manifest names the new checkpoint, the process dies before its rename
                raise SystemExit(137)
        real(src, dst)

    monkeypatch.setattr(folders.os, "replace", replace)
    invoke("run", UNRETTED, "--out", out, "--no-plot", "--checkpoint-every", "100")
    monkeypatch.setattr(folders.os, "replace", real)
    r = invoke("run", UNRETTED, "--out", out, "--no-plot", "--checkpoint-every", "100", "--resume")
    assert r.exit_code == 0, r.output
    assert invoke("run", UNRETTED, "--out", tmp_path / "full", "--no-plot").exit_code == 0
    assert result_numbers(out) == result_numbers(tmp_path / "full")


def test_a_folder_with_the_staging_name_of_this_process_is_left_alone(tmp_path):
    out = tmp_path / "o"
    assert invoke("run", UNRETTED, "--out", out).exit_code == 0
    taken = out / f"{folders.STAGING}{os.getpid()}"  # the name this (test) process would stage in
    taken.mkdir()
    (taken / "thesis.tex").write_text("data")
    r = invoke("run", UNRETTED, "--out", out, "--force")
    assert r.exit_code == 4, r.output
    assert (taken / "thesis.tex").read_text() == "data" and manifest(out)["state"] == "complete"


@pytest.mark.parametrize("when", ["open", "write", "rename"])
def test_a_signal_while_a_file_is_written_leaves_no_temporary_file(tmp_path, monkeypatch, when):
    """SIGTERM at any point of ``write_bytes`` (a checkpoint into a results folder): the old file or the
    new one, and no temporary copy beside it."""
    import signal

    from taichi_fibre import folders, signals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signals.install()
    signals.reset()
    real = {"open": os.open, "replace": os.replace, "fdopen": os.fdopen}

    def hit(name):
        if name == when:
            signals._handler(signal.SIGTERM, None)

    def fake_open(*a, **kw):
        fd = real["open"](*a, **kw)
        hit("open")  # the signal comes as the open returns
        return fd

    def fake_fdopen(*a, **kw):
        hit("write")
        return real["fdopen"](*a, **kw)

    def fake_replace(*a, **kw):
        hit("rename")
        return real["replace"](*a, **kw)

    (tmp_path / "checkpoint.npz").write_bytes(b"old")
    monkeypatch.setattr(folders.os, "open", fake_open)
    monkeypatch.setattr(folders.os, "fdopen", fake_fdopen)
    monkeypatch.setattr(folders.os, "replace", fake_replace)
    try:
        with pytest.raises(signals.Terminated):
            folders.write_bytes(tmp_path / "checkpoint.npz", b"new", tmp_path / ".fibre-staging-1.checkpoint.npz.tmp")
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
        signals.reset()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.npz"]
    assert (tmp_path / "checkpoint.npz").read_bytes() == b"old"
