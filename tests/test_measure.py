"""Lab data: synthetic tester exports of known properties come back with those properties."""
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS, close
from taichi_fibre import lab as M

runner = CliRunner()
GAUGE = 25e-3


def test_eq1_diameters_of_table1_fineness():
    assert round(M.diameter_from_fineness(139) * 1e3, 3) == 0.346
    assert round(M.diameter_from_fineness(107) * 1e3, 3) == 0.303


def linear_curve(f_max=30.0, e_max=0.8e-3, n=200, tail=True):
    """Linear rise to f_max at e_max, then a sudden drop: known max load, modulus and work."""
    e = np.linspace(0.0, e_max, n)
    f = f_max * e / e_max
    if tail:
        e = np.append(e, [e_max * 1.001, e_max * 1.002])
        f = np.append(f, [0.5, 0.0])
    return e, f


def write_export(path, e, f, shape):
    """The same curve in several tester export shapes."""
    if shape == "csv":
        text = "Test report\nSpecimen 1\nExtension,Load\n(mm),(N)\n" + "".join(f"{a * 1e3:.9g},{b:.9g}\n" for a, b in zip(e, f))
    elif shape == "tsv-comma-decimal-cN":
        text = "Extension\tLoad\nmm\tcN\n" + "".join(f"{a * 1e3:.9g}\t{b * 100:.9g}\n".replace(".", ",") for a, b in zip(e, f))
    elif shape == "semicolon":
        text = "Time (s);Load [N];Extension [mm]\n" + "".join(f"{i};{b:.9g};{a * 1e3:.9g}\n" for i, (a, b) in enumerate(zip(e, f)))
    elif shape == "bare":
        text = "".join(f"{a * 1e3:.9g} {b:.9g}\n" for a, b in zip(e, f))
    else:
        raise ValueError(shape)
    path.write_text(text)


@pytest.mark.parametrize("shape", ["csv", "tsv-comma-decimal-cN", "semicolon", "bare"])
def test_known_curve_round_trip(shape, tmp_path):
    e, f = linear_curve()
    path = tmp_path / f"s1.{'txt' if shape != 'csv' else 'csv'}"
    write_export(path, e, f, shape)
    curve = M.read_curve(path)
    sample = M.Sample("s1", "g", mass_kg=139e-6 * 0.045, length_m=0.045, gauge_length_m=GAUGE)
    r = M.properties(sample, curve)
    assert close(r.max_load_N, 30.0, rtol=1e-3)
    assert close(r.elongation_mm, 0.8, rtol=1e-3)
    area = math.pi * (M.diameter_from_fineness(139)) ** 2 / 4
    assert close(r.modulus_GPa, 30.0 / area / (0.8e-3 / GAUGE) * 1e-9, rtol=0.01)
    assert close(r.work_of_rupture_mJ, 0.5 * 30.0 * 0.8, rtol=0.01)
    assert close(r.fineness_tex, 139.0, rtol=1e-9)
    assert close(r.specific_stress_cN_per_tex, 3000.0 / 139.0, rtol=1e-3)
    assert r.curve_type == "linear-brittle"


def test_curve_types():
    e = np.linspace(0, 1e-3, 100)
    poly = np.append(30 * (e / 1e-3) ** 2, 0.0)
    assert M.classify(np.append(e, 1.0001e-3), poly) == "polynomial-brittle"
    grad = np.concatenate([30 * e / 1e-3, 30 - 15 * (np.linspace(0, 1, 50))])
    eg = np.concatenate([e, 1e-3 + np.linspace(1e-5, 0.5e-3, 50)])
    assert M.classify(eg, grad) == "gradual"


@pytest.mark.parametrize("text,expected", [
    ("", "empty"),
    ("a,b\nc,d\n", "no rows of numbers"),
    ("1\n2\n3\n4\n5\n6\n", "only one column"),
    ("ext,load\nmm,N\n0,0\n0.1,-5\n0.2,-10\n0.3,2\n0.4,3\n", "negative loads"),
    ("ext,load\nmm,lbf\n0,0\n0.1,1\n0.2,2\n0.3,3\n0.4,4\n", "unknown load unit"),
])
def test_malformed_curves(text, expected, tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(M.CurveError, match=expected):
        M.read_curve(p)


def lab(tmp_path, fibres, broken=()):
    """A sample table and one export per sample (two groups)."""
    lines = ["id,group,mass (mg),length (mm),notes,discard"]
    for i, (group, tex, f_max, e_max) in enumerate(fibres):
        sid = f"{group[0]}{i}"
        lines.append(f"{sid},{group},{tex * 45e-3:.6g},45,,no")
        path = tmp_path / f"{sid}.csv"
        if sid in broken:
            path.write_text("nothing here\n")
        else:
            write_export(path, *linear_curve(f_max, e_max), "csv")
    (tmp_path / "samples.csv").write_text("\n".join(lines) + "\n")
    return tmp_path / "samples.csv"


def test_groups_means_sds_and_t_test(tmp_path):
    rng = np.random.default_rng(3)
    fibres = [("unretted", rng.uniform(100, 180), rng.uniform(20, 40), rng.uniform(0.6e-3, 1.0e-3)) for _ in range(8)]
    fibres += [("retted", rng.uniform(80, 130), rng.uniform(15, 30), rng.uniform(0.5e-3, 0.9e-3)) for _ in range(6)]
    m = M.measure(lab(tmp_path, fibres))
    loads = [f for g, _, f, _ in fibres if g == "unretted"]
    g = m.groups["unretted"]["max_load_N"]
    assert close(g["mean"], np.mean(loads), rtol=1e-3) and close(g["sd"], np.std(loads, ddof=1), rtol=1e-2)
    from scipy import stats

    a = [f for gr, _, f, _ in fibres if gr == "unretted"]
    b = [f for gr, _, f, _ in fibres if gr == "retted"]
    assert close(m.ttests["max_load_N"]["t"], stats.ttest_ind(a, b).statistic, rtol=1e-2)
    assert m.curve_types["retted"]["linear-brittle"] == 1.0


def test_bad_files_are_reported_and_the_rest_measured(tmp_path):
    fibres = [("unretted", 139, 30, 0.8e-3), ("unretted", 120, 25, 0.7e-3), ("retted", 107, 24, 0.8e-3)]
    m = M.measure(lab(tmp_path, fibres, broken={"u1"}))
    assert [r.id for r in m.samples] == ["u0", "r2"]
    assert len(m.errors) == 1 and "u1" in m.errors[0] and "no rows of numbers" in m.errors[0]


def test_simulated_population_measured_again(tmp_path):
    """Fibres simulated by the tool, exported as tester files and measured, give back their own numbers."""
    from taichi_fibre.runner import run_batch
    from taichi_fibre.scenario import load_scenario

    base = load_scenario(SCENARIOS / "unretted.yaml", ["test.stop=load_drop", "fibre.length=25 mm"])
    texes = [110.0, 139.0, 170.0]
    scns = [base.with_overrides({"fibre.diameter": M.diameter_from_fineness(t)}) for t in texes]
    results = run_batch(scns)
    lines = ["id,group,mass (mg),length (mm),gauge_length (mm)"]
    for i, (t, r) in enumerate(zip(texes, results)):
        lines.append(f"v{i},virtual,{t * 45e-3:.9g},45,{r.length_mm}")
        c = r.curve
        write_export(tmp_path / f"v{i}.csv", c.extension_mm * 1e-3, np.maximum(c.force_N, 0.0), "csv")
    (tmp_path / "samples.csv").write_text("\n".join(lines) + "\n")
    m = M.measure(tmp_path / "samples.csv")
    for meas, r in zip(m.samples, results):
        assert close(meas.max_load_N, r.max_force_N, rtol=1e-6)
        assert close(meas.elongation_mm, r.elongation_mm, rtol=1e-6)
        assert close(meas.max_stress_MPa, r.max_stress_MPa, rtol=1e-5)
        assert close(meas.work_of_rupture_mJ, r.work_of_rupture_mJ, rtol=0.01)
        assert close(meas.modulus_GPa, r.modulus_GPa, rtol=0.01)
        assert meas.curve_type == "linear-brittle"


def test_cli_measure_and_calibrate_from_summary(tmp_path):
    fibres = [("unretted", 139, 32.5, 0.87e-3), ("unretted", 139, 32.6, 0.89e-3), ("retted", 107, 24, 0.8e-3),
              ("retted", 107, 25, 0.82e-3)]
    samples = lab(tmp_path, fibres)
    r = runner.invoke(app, ["measure", str(samples), "--out", str(tmp_path / "m"), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert len(doc["samples"]) == 4 and "t_tests" in doc
    for name in ("samples.csv", "summary.json", "summary.csv", "curves.png"):
        assert (tmp_path / "m" / name).is_file()
    r = runner.invoke(app, ["calibrate", str(SCENARIOS / "calibrate_unretted.yaml"), "--solve",
                            "--measured", str(tmp_path / "m" / "summary.json"), "--group", "unretted",
                            "--out", str(tmp_path / "c"), "--json"])
    assert r.exit_code == 0, r.output
    cal = json.loads(r.stdout)
    s = json.loads((tmp_path / "m" / "summary.json").read_text())["groups"]["unretted"]
    assert close(cal["measured_elongation_mm"], s["elongation_mm"]["mean"], rtol=1e-9)
    assert cal["relative_error_percent"] <= 0.1
    bad = runner.invoke(app, ["calibrate", str(SCENARIOS / "calibrate_unretted.yaml"), "--measured",
                              str(tmp_path / "m" / "summary.json"), "--group", "hemp", "--out", str(tmp_path / "c2")])
    assert bad.exit_code == 2 and "no group 'hemp'" in bad.stderr


def test_run_overlays_measured_curves(tmp_path):
    fibres = [("unretted", 139, 30, 0.8e-3), ("retted", 107, 24, 0.8e-3)]
    samples = lab(tmp_path, fibres)
    r = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), "--measured", str(samples), "--group", "unretted",
                            "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o" / "curve.png").stat().st_size > 10_000
    bad = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), "--measured", str(samples), "--group", "hemp",
                              "--out", str(tmp_path / "p")])
    assert bad.exit_code == 2 and not (tmp_path / "p").exists()
