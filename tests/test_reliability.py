"""Numerical faults, interruption and resume, and a fuzzed loader."""
import json
import math

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS, UNRETTED, scenario
from taichi_fibre.engine import state
from taichi_fibre.errors import DivergedError, FibreError
from taichi_fibre.runner import run_batch
from taichi_fibre.scenario import load_scenario

runner = CliRunner()


@pytest.fixture
def unstable_timestep(monkeypatch):
    """Make the 'critical' step 20 times too long, as a wrong override would."""
    import taichi_fibre.loading as loading

    real = loading.critical_timesteps
    monkeypatch.setattr(loading, "critical_timesteps", lambda *a, **k: [20.0 * dt for dt in real(*a, **k)])


# At one speed: under the grip schedule the oscillation of a step 20 times too long breaks a bond before the
# forces turn non-finite, and the result says not quasi-static (tests/test_schedule.py).
def test_divergence_is_detected_and_diagnosed(unstable_timestep):
    with pytest.raises(DivergedError, match=r"diverged .* at step \d+ of fibre 0"):
        run_batch([scenario(fibre={"length": "5 mm"}, solver={"grip_schedule": False})])


def test_divergence_exit_code_3_and_no_files(unstable_timestep, tmp_path):
    r = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), "--out", str(tmp_path / "o"),
                            "--set", "solver.grip_schedule=false"])
    assert r.exit_code == 3, r.output
    assert "diverged" in r.stderr
    assert not (tmp_path / "o").exists()


@pytest.fixture
def ctrl_c_after(monkeypatch):
    """Ctrl-C on the n-th kernel launch, each launch advancing 500 steps."""
    calls = {"n": 0, "limit": None}
    real = state.Batch.advance

    def advance(self, n_steps):
        calls["n"] += 1
        if calls["limit"] is not None and calls["n"] > calls["limit"]:
            raise KeyboardInterrupt
        real(self, min(n_steps, 500))

    monkeypatch.setattr(state.Batch, "advance", advance)

    def arm(limit):
        calls["n"], calls["limit"] = 0, limit

    return arm


def test_interrupted_sweep_keeps_finished_points_and_resumes(ctrl_c_after, tmp_path, monkeypatch):
    out = tmp_path / "s"
    args = ["sweep", str(SCENARIOS / "unretted.yaml"), "--vary", "fibre.length=3mm,400mm", "--out", str(out)]
    ctrl_c_after(6)  # 3000 steps: the 3 mm fibre is done (281 steps), the 400 mm one is not (6 475)
    r = runner.invoke(app, args)
    assert r.exit_code == 130, r.output
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["partial"] is True
    assert len(doc["points"]) == 1 and len(doc["missing"]) == 1
    first = doc["points"][0]["elongation_mm"]

    ctrl_c_after(None)
    assert runner.invoke(app, args).exit_code == 2  # no silent overwrite
    r = runner.invoke(app, args + ["--resume", "--json"])
    assert r.exit_code == 0, r.output
    done = json.loads((out / "sweep.json").read_text())
    assert done["partial"] is False and len(done["points"]) == 2
    assert done["points"][0]["elongation_mm"] == first
    fresh = run_batch([load_scenario(SCENARIOS / "unretted.yaml", ["fibre.length=400mm"])])[0]
    assert done["points"][1]["elongation_mm"] == fresh.elongation_mm


def test_interrupted_calibration_resumes_from_saved_candidates(ctrl_c_after, tmp_path):
    out = tmp_path / "c"
    args = ["calibrate", str(SCENARIOS / "calibrate_unretted.yaml"), "--solve", "--out", str(out)]
    ctrl_c_after(5)  # a few rounds in (two launches a round: to the schedule's switch, on to the break)
    r = runner.invoke(app, args)
    assert r.exit_code == 130, r.output
    saved = json.loads((out / "calibration.json").read_text())
    assert saved["partial"] is True and saved["evaluated"]
    ctrl_c_after(None)
    r = runner.invoke(app, args + ["--resume", "--json"])
    assert r.exit_code == 0, r.output
    resumed = json.loads(r.stdout)
    r2 = runner.invoke(app, ["calibrate", str(SCENARIOS / "calibrate_unretted.yaml"), "--solve", "--json",
                             "--out", str(tmp_path / "fresh")])
    fresh = json.loads(r2.stdout)
    assert resumed["calibrated"] == fresh["calibrated"]
    assert resumed["rounds"] == fresh["rounds"]  # bitwise: every candidate's numbers, read back or run again


def test_ctrl_c_during_run_exits_130_and_writes_nothing(ctrl_c_after, tmp_path):
    ctrl_c_after(1)
    r = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 130
    assert not (tmp_path / "o").exists()


values = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                   st.text(max_size=12), st.sampled_from(["25 mm", "0 Pa", "1e10", "-3 mm/min", "nan m", "auto",
                                                          "25 percent", "2 5 mm", "1e300 mm", "yes", "1e-300 Pa"]))
documents = st.recursive(values, lambda c: st.one_of(st.lists(c, max_size=3),
                                                     st.dictionaries(st.text(max_size=8), c, max_size=4)), max_leaves=12)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=documents)
def test_random_documents_never_crash_the_loader(doc, tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    try:
        load_scenario(path)
    except FibreError as exc:
        assert "\n" not in str(exc)


fields = st.sampled_from([("fibre", "length"), ("fibre", "diameter"), ("bond", "modulus"),
                          ("bond", "tensile_strength"), ("solver", "damping"), ("test", "pull_velocity"),
                          ("solver", "timestep"), ("fibre", "direction"), ("test", "stop"), ("fibre", "strands"),
                          ("fibre", "crimp"), ("solver", "max_steps"), ("solver", "record_points"),
                          ("bond", "weibull_modulus"), ("test", "tip_force")])


@settings(max_examples=150, deadline=None)
@given(field=fields, value=values)
def test_random_values_in_a_valid_scenario_never_crash(field, value, tmp_path_factory):
    import copy

    raw = copy.deepcopy(UNRETTED)
    raw[field[0]][field[1]] = value
    path = tmp_path_factory.mktemp("fuzz") / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    try:
        load_scenario(path)
    except FibreError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=100, deadline=None)
@given(text=st.text(alphabet="ab:{}[],&*!<'\"- \n0123456789.mx", max_size=60))
def test_random_yaml_text_never_crashes_the_loader(text, tmp_path_factory):
    """Aliases, anchors, merge keys and duplicate keys in any arrangement: a scenario or one FibreError."""
    path = tmp_path_factory.mktemp("fuzz") / "s.yaml"
    path.write_text(text)
    try:
        load_scenario(path, ["name=x"])
    except FibreError as exc:
        assert "\n" not in str(exc)


def test_interrupted_population_keeps_finished_fibres_and_resumes(tmp_path, monkeypatch):
    out = tmp_path / "p"
    args = ["population", str(SCENARIOS / "population_unretted.yaml"), "--set", "fibre.length=3 mm", "--count", "4",
            "--batch-size", "2", "--out", str(out)]
    batches, real = [], state.Batch.advance

    def advance(self, n_steps):  # Ctrl-C at the second batch's first launch: the first batch's fibres are done
        if self not in batches:
            batches.append(self)
        if len(batches) > 1:
            raise KeyboardInterrupt
        real(self, n_steps)

    monkeypatch.setattr(state.Batch, "advance", advance)
    r = runner.invoke(app, args)
    monkeypatch.setattr(state.Batch, "advance", real)
    saved = json.loads((out / "population.json").read_text())
    kept = len(saved["done"])
    assert r.exit_code == 130 and f"kept {kept} of 4 fibres" in r.stderr and 0 < kept < 4, r.output
    assert saved["partial"] is True and set(saved["done"]) <= {"0", "1"}
    r = runner.invoke(app, args + ["--resume", "--json"])
    assert r.exit_code == 0, r.output
    fresh = runner.invoke(app, args[:-1] + [str(tmp_path / "fresh"), "--json"])
    keep = ("stats", "curve_types", "weibull_strength")
    assert {k: json.loads(r.stdout)[k] for k in keep} == {k: json.loads(fresh.stdout)[k] for k in keep}


# ---- finished work is kept whatever the launch size --------------------------------------------
def test_an_interrupted_sweep_keeps_the_fibre_that_paused_while_a_long_one_ran(monkeypatch, tmp_path):
    """A 3 mm fibre pauses at its grip's switch (step 140) and a 400 mm one runs 6 475 steps: the
    launches are sized to a fraction of a second, so the short one is resumed and finished long
    before a Ctrl-C 3 000 steps in (one 20 000-step launch held it paused to the end)."""
    real, seen = state.Batch.advance, {"steps": 0}

    def advance(self, n_steps):
        if seen["steps"] >= 3000:
            raise KeyboardInterrupt
        seen["steps"] += n_steps
        real(self, n_steps)

    monkeypatch.setattr(state.Batch, "advance", advance)
    out = tmp_path / "s"
    r = runner.invoke(app, ["sweep", str(SCENARIOS / "unretted.yaml"), "--vary", "fibre.length=3mm,400mm",
                            "--out", str(out)])
    assert r.exit_code == 130, r.output
    doc = json.loads((out / "sweep.json").read_text())
    assert len(doc["points"]) == 1 and len(doc["missing"]) == 1
    seen["steps"] = -math.inf  # no more interrupts
    fresh = run_batch([load_scenario(SCENARIOS / "unretted.yaml", ["fibre.length=3mm"])])[0]
    assert doc["points"][0]["elongation_mm"] == fresh.elongation_mm


def test_the_launches_do_not_change_the_numbers(monkeypatch):
    """Launches of any size (here: of one step) give bitwise the numbers of one launch per chunk."""
    scns = [scenario(fibre={"length": "3 mm"}), scenario(fibre={"length": "10 mm"}, solver={"grip_schedule": False})]
    whole = run_batch(scns)
    monkeypatch.setattr(state, "LAUNCH_S", 1e-12)
    monkeypatch.setattr(state, "FIRST_LAUNCH_BALL_STEPS_S", 1.0)
    real, sizes = state.Batch.advance, []
    monkeypatch.setattr(state.Batch, "advance", lambda self, n: (sizes.append(n), real(self, n))[1])
    tiny = run_batch(scns)
    assert max(sizes) == 1  # a launch sized for 1e-12 s: one step
    for a, b in zip(whole, tiny):
        assert (a.elongation_mm, a.max_force_N, a.steps) == (b.elongation_mm, b.max_force_N, b.steps)


# ---- refusals before anything is built ---------------------------------------------------------
@pytest.fixture
def nothing_big_is_laid_out(monkeypatch):
    """A fibre of more than SECTION_ABOVE_BALLS balls must not be laid out whole."""
    import taichi_fibre.loading as loading

    real = loading.lay_out

    def lay_out(scn, source, build, count_contacts):
        if build and loading.check_size(scn, source) > loading.SECTION_ABOVE_BALLS:
            raise AssertionError(f"{scn.fibre.length} m laid out before its refusal")
        return real(scn, source, build, count_contacts)

    monkeypatch.setattr(loading, "lay_out", lay_out)
    return loading


POPULATION = str(SCENARIOS / "population_unretted.yaml")


@pytest.mark.parametrize("args, words", [
    (["run", str(SCENARIOS / "unretted.yaml"), "--set", "fibre.length=2 km", "--set", "solver.max_steps=2000000000"],
     ["--max-time"]),
    (["sweep", str(SCENARIOS / "unretted.yaml"), "--vary", "fibre.length=3 mm,2 km", "--set",
      "solver.max_steps=2000000000"], ["--max-time"]),
    (["population", POPULATION, "--count", "20", "--set", "fibre.length=2 km", "--set", "solver.max_steps=2000000000"],
     ["GiB"]),
    (["run", str(SCENARIOS / "unretted.yaml"), "--set", "fibre.length=2 km", "--set", "solver.max_steps=1000000",
      "--max-time", "1e9 s"], ["solver.max_steps"]),
])
def test_a_test_that_cannot_finish_is_refused_before_it_is_built(nothing_big_is_laid_out, tmp_path, args, words):
    r = runner.invoke(app, [*args, "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert all(w in r.stderr for w in words) and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", [
    ["run", str(SCENARIOS / "unretted.yaml"), "--set", "fibre.length=400 m"],
    ["sweep", str(SCENARIOS / "unretted.yaml"), "--vary", "fibre.length=200 m,300 m"],
    ["population", POPULATION, "--count", "2000", "--set", "fibre.length=400 mm"],
])
def test_what_does_not_fit_in_memory_is_refused_with_its_estimate(nothing_big_is_laid_out, monkeypatch, tmp_path,
                                                                  command):
    """The estimate counts every fibre of one batch (a sweep's points, a population's batch)."""
    monkeypatch.setattr(nothing_big_is_laid_out, "memory_limit_bytes", lambda: 2**30)
    r = runner.invoke(app, [*command, "--set", "solver.max_steps=2000000000", "--max-time", "1e9 s",
                            "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "GiB" in r.stderr and "fibre.length" in r.stderr, r.output
    assert not (tmp_path / "o").exists()


def test_a_drawn_fibre_refused_names_the_file(tmp_path):
    r = runner.invoke(app, ["population", POPULATION, "--count", "5", "--set", "fibre.length=1 mm", "--set",
                            "fibre.diameter={distribution: normal, mean: 0.9 mm, sd: 0.3 mm}", "--out",
                            str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert r.stderr.startswith(f"error: {POPULATION} (a fibre drawn with fibre.diameter = "), r.stderr
    assert not (tmp_path / "o").exists()


# ---- calibration targets ----------------------------------------------------------------------
@pytest.mark.parametrize("elongation", ["1e6 mm", "500 mm", "2 mm", "1e-6 mm"])
@pytest.mark.parametrize("mode", [["--solve"], ["--two-targets"]])
def test_a_calibration_target_the_bracket_cannot_reach_is_refused_before_any_run(monkeypatch, tmp_path, elongation,
                                                                                mode):
    """A 3 mm fibre reaches at most a strain of 100 % (1.5 mm at half the modulus of the last widening that
    stays within it; 3 mm would need bonds stretched past their length): beyond, and below what 2^14 times
    the modulus gives, the target is refused (exit 2) before any candidate runs."""
    import taichi_fibre.calibration as calibration

    monkeypatch.setattr(calibration.Evaluator, "__call__", lambda self, c: pytest.fail("a candidate ran"))
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**UNRETTED, "fibre": {**UNRETTED["fibre"], "length": "3 mm"}}))
    r = runner.invoke(app, ["calibrate", str(path), *mode, "--measured-stress", "358 MPa", "--measured-elongation",
                            elongation, "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert "measured_elongation" in r.stderr and "cannot be reached" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


def test_a_reachable_calibration_target_is_found_at_the_edge_of_the_bracket():
    """A target 10^4 times stiffer than the scenario's value: found by widening the bracket."""
    from taichi_fibre.calibration import solve

    scn = scenario(fibre={"length": "3 mm"})
    e0 = 3e-3 * 358e6 / 1.02e10
    cal = solve(scn, "bond.modulus", e0 / 1e4, 358e6, tolerance_percent=0.5)
    assert cal.best.relative_error_percent <= 0.5
    assert cal.calibrated["bond.modulus"] > 1.02e10 * 2**12


def test_a_population_too_large_to_hold_is_refused_before_it_is_drawn(tmp_path):
    r = runner.invoke(app, ["population", POPULATION, "--count", "2147483647", "--max-time", "1e12 s",
                            "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and r.stderr.startswith("error: --count: 2,147,483,647 fibres would hold"), r.output
    assert not (tmp_path / "o").exists()


def test_a_drawn_fibre_refused_from_its_plan_names_the_file_and_the_values(tmp_path):
    r = runner.invoke(app, ["population", POPULATION, "--count", "20", "--set",
                            "fibre.diameter={distribution: values, values: [0.001 mm, 0.0011 mm]}",
                            "--set", "solver.max_steps=100000", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert r.stderr.startswith(f"error: {POPULATION} (a fibre drawn with fibre.diameter = 0.001"), r.stderr
    assert "solver.max_steps" in r.stderr and not (tmp_path / "o").exists()


@settings(max_examples=40, deadline=None, derandomize=True)
@given(ratio=st.floats(0.01, 100.0), which=st.sampled_from(["bond", "interface"]))
def test_a_bond_that_would_stretch_past_its_length_before_breaking_is_refused(ratio, which):
    """Refused before any run, naming the section's tensile strength, exactly when strength / modulus (the
    bond's strain at break) exceeds 100 %, for the strands' bonds and a bundle's interface alike."""
    from taichi_fibre.errors import ScenarioError
    from taichi_fibre.loading import MAX_STRAIN, prepare

    interface = {"modulus": "2e9 Pa", "tensile_strength": "40 MPa", "shear_strength": "40 MPa"}
    section = {"modulus": "1e9 Pa", "tensile_strength": f"{ratio * 1e9} Pa"}
    scn = scenario(fibre={"length": "3 mm", "diameter": "0.1 mm", "strands": 3}, interface={**interface, **section}) \
        if which == "interface" else scenario(fibre={"length": "3 mm"}, bond=section)
    if ratio > MAX_STRAIN:
        with pytest.raises(ScenarioError, match=f"{which}.tensile_strength: .* is a strain at break of"):
            prepare(scn, "s.yaml", build=False)
    else:
        try:
            prepare(scn, "s.yaml", build=False)
        except ScenarioError as exc:
            assert "strain at break" not in str(exc)
