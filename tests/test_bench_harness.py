"""The benchmark harness's own logic, without measuring anything or running LAMMPS: the targets'
verdicts (met, not met, a missing figure) and the docs writer (only between its markers,
atomically, refusing when the markers are not right)."""
import json
import os
from pathlib import Path

import pytest

from benchmarks import lammps, table
from benchmarks.__main__ import differences, table_body, targets

PAGE = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"


@pytest.mark.parametrize("x, bound, met", [
    (0.9, "<= 1", True), (1.0, "<= 1", True), (1.01, "<= 1", False),
    (4.0, ">= 4", True), (3.99, ">= 4", False),
    (0.29, "< 0.3", True), (0.3, "< 0.3", False), (2.5, "> 2", True), (2.0, "> 2", False),
    (None, ">= 4", None), (1.0, None, None),
])
def test_judge(x, bound, met):
    assert table.judge(x, bound) is met


def test_a_row_is_judged_on_its_ratio_or_its_value():
    fast = table.target("k", "ours / LAMMPS", 0.5, "s", ">= 2", peer=1.5, ratio_value=3.0, on="ratio")
    slow = table.target("k", "ours / LAMMPS", 0.5, "s", ">= 2", peer=0.6, ratio_value=1.2, on="ratio")
    no_peer = table.target("k", "ours / LAMMPS", 0.5, "s", ">= 2", peer=None, ratio_value=table.ratio(None, 0.5),
                           on="ratio")
    assert (fast["met"], slow["met"], no_peer["met"]) == (True, False, None)
    assert table.target("k", "time", 0.25, "s", "< 0.3")["met"] is True
    assert table.target("k", "time", 0.35, "s", "< 0.3")["met"] is False
    assert table.ratio(3.0, 0.0) is None and table.ratio(None, 2.0) is None and table.ratio(3.0, 2.0) == 1.5


def report(lammps_rows=True):
    """A report as python -m benchmarks writes it (made-up figures, the shape of a run's)."""
    engine = [{"fibres": f, "threads": t, "ball_steps_per_s": bs} for f, t, bs in
              ((1, 1, 10e6), (1, 2, 10e6), (1024, 1, 10e6), (1024, 2, 20e6))]
    lmp = [{"fibres": 1, "ranks": 1, "ball_steps_per_s": 9e6, "loop_time_s": 1.0, "steps": 1000},
           {"fibres": 1024, "ranks": 2, "ball_steps_per_s": 6e6, "loop_time_s": 12.6, "steps": 1000}]
    answer = {"stages": [{"steps": 900}, {"steps": 100}],
              "ours": {"steps": 1000, "median_wall_s": 0.05, "wall_s": [0.05] * 5, "max_force_N": 32.5,
                       "elongation_m": 8.7e-4, "extension_at_break_m": 8.7e-4}}
    if lammps_rows:
        answer["lammps"] = {"steps": 1000, "median_loop_time_s": 0.15, "max_force_N": 32.5, "elongation_m": 8.7e-4,
                            "extension_at_break_m": 8.7e-4}
        answer["ratio_median"] = 3.0
        answer["difference_percent"] = {"largest_percent": 0.01}
    whole = {"fibre_run_median_s": 0.5, "fibre_run_s": [0.5] * 5, "help_median_s": 0.1, "show_median_s": 0.4,
             "cold_first_s": 3.0, "cold_second_s": 0.6, "cold_third_s": 0.5}
    if lammps_rows:
        whole.update(lammps_whole_median_s=0.4, ratio_median=1.25)
    return {"machine": {"cores": 2, "cpu": "test", "commit": "abc1234", "dirty": False, "date": "today"},
            "engine": engine, "minimal": [{"fibres": 1024, "threads": 2, "ball_steps_per_s": 200e6}],
            "lammps": lmp if lammps_rows else [], "answer": answer, "whole": whole,
            "accuracy": {"ours": {"steps": 1000}, "difference_percent": {"largest_percent": 0.02},
                         "closed_form_error_percent": -0.01},
            "batch_answers": {"wall_s": 3.0, "ball_steps_per_s": 25e6, "steps_max": 1000},
            "population": {"count": 2000, "wall_s": 10.0, "wall_s_scaled": 500.0, "scaled": True},
            "growth": [{"n_balls": 74, "ball_steps": 74 * 1000}, {"n_balls": 295, "ball_steps": 295 * 4000}],
            "memory": {"estimate_100000_fibres_GiB": 5.0}, "load": [], "notes": [], "duration_s": 60.0}


def test_the_targets_of_a_run():
    rows = {r["key"]: r for r in targets(report())}
    assert rows["run"]["met"] is False and rows["run"]["ratio"] == 1.25        # 1.25 x LAMMPS's whole run
    assert rows["help"]["met"] is True and rows["show"]["met"] is False        # 0.1 s and 0.4 s against 0.3 s
    assert rows["cold"]["met"] is False and "second run 0.6 s" in rows["cold"]["note"]
    # LAMMPS 1024 fibres: 1000 steps to the answer at 12.6 ms a step = 12.6 s, against our 3.0 s
    assert rows["batch"]["peer"] == pytest.approx(12.6) and rows["batch"]["ratio"] == pytest.approx(4.2)
    assert rows["batch"]["met"] is True
    assert rows["answer"]["met"] is True and rows["agree"]["met"] is True
    assert rows["population"]["value"] == 500.0 and rows["population"]["met"] is False
    assert "2000 fibres" in rows["population"]["note"]
    assert rows["yarn_threads"]["value"] is None and rows["yarn_threads"]["met"] is None  # not built: "-"
    assert rows["steps"]["met"] is True and rows["slower"]["met"] is True and rows["closed"]["met"] is True
    assert rows["tp1024"]["ratio"] == pytest.approx(20 / 6) and rows["tp1024"]["met"] is True
    assert rows["tp1"]["met"] is False  # 10 / 9 against 2
    assert rows["memory"]["met"] is False


def test_a_missing_peer_is_not_judged():
    rows = {r["key"]: r for r in targets(report(lammps_rows=False))}
    for key in ("run", "batch", "answer", "agree", "tp1024", "tp1"):
        assert rows[key]["met"] is None, key
    assert rows["help"]["met"] is True  # ours alone still judged
    md = table.markdown(list(rows.values()))
    line = next(x for x in md.splitlines() if x.startswith("| 1024 unretted tests"))
    assert line.rstrip().endswith("| - |")


def test_the_growth_exponent():
    rows = {r["key"]: r for r in targets(report())}
    # work 74 000 -> 1 180 000 ball-steps over 74 -> 295 balls: exponent log(15.95) / log(3.986)
    assert rows["growth"]["value"] == pytest.approx(2.0, abs=0.01)


def test_the_differences_of_two_answers():
    d = differences({"max_force_N": 10.01, "elongation_m": 1.0, "extension_at_break_m": 0.999},
                    {"max_force_N": 10.0, "elongation_m": 1.0, "extension_at_break_m": 1.0})
    assert d["max_force_N"] == pytest.approx(0.1) and d["extension_at_break_m"] == pytest.approx(-0.1)
    assert d["largest_percent"] == pytest.approx(0.1)
    assert differences({"max_force_N": 1.0, "elongation_m": None, "extension_at_break_m": 1.0},
                       {"max_force_N": 1.0, "elongation_m": 1.0, "extension_at_break_m": 1.0})["largest_percent"] is None


TEXT = "# Title\n\nbefore the table\n{begin}\nold table\nold line\n{end}\nafter the table\n"


def test_the_writer_replaces_only_between_the_markers(tmp_path):
    path = tmp_path / "README.md"
    path.write_text(TEXT.format(begin=table.BEGIN, end=table.END))
    body = table.markdown(targets(report()), "header line")
    table.write_between(path, body)
    new = path.read_text()
    head, rest = new.split(table.BEGIN)
    middle, tail = rest.split(table.END)
    assert head == "# Title\n\nbefore the table\n" and tail == "\nafter the table\n"
    assert "old table" not in middle and middle.strip() == body.strip()
    assert "| target | ours | peer | ratio | bound | met |" in middle
    table.write_between(path, body)  # again: the same file
    assert path.read_text() == new
    assert [p.name for p in tmp_path.iterdir()] == ["README.md"]  # no temporary file left


@pytest.mark.parametrize("text", [
    "# no markers at all\n",
    f"only the start {table.BEGIN}\n",
    f"only the end {table.END}\n",
    f"{table.END}\nreversed\n{table.BEGIN}\n",
    f"{table.BEGIN}\n{table.BEGIN}\ntwice\n{table.END}\n",
])
def test_the_writer_refuses_without_the_markers(tmp_path, text):
    path = tmp_path / "README.md"
    path.write_text(text)
    before = os.stat(path).st_mtime_ns
    with pytest.raises(ValueError, match="README.md"):
        table.write_between(path, "| a |\n")
    assert path.read_text() == text and os.stat(path).st_mtime_ns == before
    assert [p.name for p in tmp_path.iterdir()] == ["README.md"]


def test_the_benchmarks_page_has_the_markers_once():
    text = PAGE.read_text()
    assert text.count(table.BEGIN) == 1 and text.count(table.END) == 1
    assert text.index(table.BEGIN) < text.index(table.END)
    assert text.index("# Benchmarks") < text.index(table.BEGIN)


def test_a_written_report_makes_a_table():
    r = report()
    r["targets"] = targets(r)
    body = table_body(json.loads(json.dumps(r)))  # as read back from latest.json
    assert "abc1234" in body and "| target | ours |" in body
    assert "not built: one fibre runs on one thread" in body


def test_the_stages_file(tmp_path):
    """Two stages: the second sets the free balls' velocities and the grip's, and the test ends at
    a halt in the first (the jump past the rest)."""
    import numpy as np

    vel = np.arange(12.0).reshape(4, 3)
    lammps.write_stages([{"steps": 10, "grip_velocity": [1.0, 0, 0], "velocities": None},
                         {"steps": None, "grip_velocity": [0.1, 0, 0], "velocities": vel}],
                        tmp_path / "s.lmp", n_balls=4, grip_k=1, cap_steps=99)
    lines = (tmp_path / "s.lmp").read_text().splitlines()
    assert lines[0] == "velocity last set 1 0 0 units box" and lines[1] == "run 10"
    assert lines[2].startswith('if "$(v_bonds) < ${intact}" then "jump SELF stages_end"')
    assert lines[3:5] == ["set atom 2 vx 3 vy 4 vz 5", "set atom 3 vx 6 vy 7 vz 8"]  # the free balls only
    assert lines[5:] == ["velocity last set 0.10000000000000001 0 0 units box", "run 99", "label stages_end"]


def test_the_data_file_carries_each_bonds_strength(tmp_path):
    """Weibull strengths: the staged deck's bond types carry each bond's tensile force at failure
    sigma_j A_j (the stiffnesses beside it), and the free balls start on our velocities."""
    import numpy as np

    from conftest import scenario
    from taichi_fibre.runner import prepare_all

    scn = scenario(seed=3, bond={"weibull_modulus": 3.0})
    spec = prepare_all([scn])[0].specimen
    data, coeffs = lammps.write_data(spec, tmp_path, strengths=True)
    rows = [line.split() for line in coeffs.read_text().splitlines()]
    fcr = {int(r[1]): float(r[6]) for r in rows}
    lines = data.read_text().splitlines()
    start = lines.index("Bonds") + 2
    bond_type = np.array([int(line.split()[1]) for line in lines[start:start + len(spec.bonds)]])
    expected = spec.bond_prop["tensile_strength"] * spec.bond_prop["area"]
    assert len(set(expected)) > 1  # the strengths differ
    assert np.allclose([fcr[t] for t in bond_type], expected, rtol=1e-15)
    vstart = lines.index("Velocities") + 2
    vel = np.array([[float(x) for x in line.split()[1:4]] for line in lines[vstart:vstart + spec.n_balls]])
    assert np.allclose(vel[1:-1], spec.vel0[1:-1], rtol=1e-15) and np.allclose(vel[-1], spec.velocity[-1])
    unbreakable = [line.split() for line in lammps.write_data(spec, tmp_path, strengths=False)[1].read_text().splitlines()]
    assert all(float(r[6]) == 1e30 for r in unbreakable)
