"""summary.json of `fibre measure` read back (calibrate --measured): checked before use, one line when bad."""
import copy
import json

import pytest
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS
from taichi_fibre import lab as M
from taichi_fibre.lab import write_measurement
from test_measure import lab

runner = CliRunner()
FIBRES = [("unretted", 139, 32.5, 0.87e-3), ("unretted", 130, 30.0, 0.80e-3), ("retted", 107, 24, 0.8e-3),
          ("retted", 110, 25, 0.82e-3)]


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A summary.json as `fibre measure` writes it."""
    d = tmp_path_factory.mktemp("lab")
    write_measurement(d / "m", M.measure(lab(d, FIBRES)))
    return json.loads((d / "m" / "summary.json").read_text())


def write(tmp_path, doc, raw=None):
    p = tmp_path / "summary.json"
    p.write_text(raw if raw is not None else json.dumps(doc))
    return p


def edited(doc, path, value):
    doc = copy.deepcopy(doc)
    *keys, last = path
    d = doc
    for k in keys:
        d = d[k]
    if value is KeyError:
        del d[last]
    else:
        d[last] = value
    return doc


def test_a_summary_written_by_measure_loads_as_it_is(good, tmp_path):
    assert M.load_summary(write(tmp_path, good)) == good
    t = M.targets_from_summary(good, "unretted", "s")
    assert t["max_stress"] == good["groups"]["unretted"]["max_stress_MPa"]["mean"] * 1e6
    pt = M.population_targets(good, "retted", "s")
    assert pt["max_force_N"] == {"mean": good["groups"]["retted"]["max_load_N"]["mean"],
                                 "sd": good["groups"]["retted"]["max_load_N"]["sd"]}


@pytest.mark.parametrize("raw,expected", [
    ("{not json", r"not JSON \(Expecting property name .* line 1, column 2\)"),
    ("[1, 2]", "a JSON list, not the object"),
    ("", "not JSON"),
])
def test_not_a_summary_at_all(raw, expected, tmp_path):
    with pytest.raises(M.FibreError, match=expected):
        M.load_summary(write(tmp_path, None, raw))


U = ("groups", "unretted")


@pytest.mark.parametrize("path,value,expected", [
    (("groups",), KeyError, r"groups: Field required"),
    (("groups",), {}, r"groups: Dictionary should have at least 1 item"),
    (("groups",), [], r"groups: Input should be a valid dictionary"),
    ((*U, "elongation_mm"), KeyError, r"groups\.unretted\.elongation_mm: Field required"),
    ((*U, "max_stress_MPa", "mean"), "358", r"groups\.unretted\.max_stress_MPa\.mean: Input should be a valid number \(got '358'\)"),
    ((*U, "max_stress_MPa", "mean"), -358.0, r"groups\.unretted\.max_stress_MPa\.mean: Input should be greater than 0"),
    ((*U, "max_stress_MPa", "mean"), 0.0, r"groups\.unretted\.max_stress_MPa\.mean: Input should be greater than 0"),
    ((*U, "elongation_mm", "mean"), float("nan"), r"groups\.unretted\.elongation_mm\.mean: Input should be a finite number"),
    ((*U, "elongation_mm", "mean"), float("inf"), r"groups\.unretted\.elongation_mm\.mean: Input should be a finite number"),
    ((*U, "elongation_mm", "mean"), None, r"groups\.unretted\.elongation_mm: mean None does not fit n = 2"),
    ((*U, "elongation_mm", "sd"), -0.1, r"groups\.unretted\.elongation_mm\.sd: Input should be greater than or equal to 0"),
    ((*U, "elongation_mm", "n"), True, r"groups\.unretted\.elongation_mm\.n: Input should be a valid integer"),
    ((*U, "elongation_mm", "n"), -1, r"groups\.unretted\.elongation_mm\.n: Input should be greater than or equal to 0"),
    ((*U, "elongation_mm", "median"), 0.8, r"groups\.unretted\.elongation_mm\.median: Extra inputs are not permitted"),
    (("curve_types", "retted", "gradual"), 1.5, r"curve_types\.retted\.gradual: Input should be less than or equal to 1"),
    (("t_tests", "max_load_N", "p"), 2.0, r"t_tests\.max_load_N\.p: Input should be less than or equal to 1"),
])
def test_malformed_summaries_name_the_field(good, path, value, expected, tmp_path):
    p = write(tmp_path, edited(good, path, value))
    with pytest.raises(M.FibreError) as exc:
        M.load_summary(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: ") and "\n" not in msg
    import re

    assert re.search(expected, msg), msg


def test_a_population_fit_needs_positive_sds(good):
    one = edited(good, (*U, "max_load_N"), {"mean": 30.0, "sd": None, "n": 1})
    with pytest.raises(M.FibreError, match=r"groups\.unretted\.max_load_N\.sd: a population fit needs a positive sd, got None \(n = 1\)"):
        M.population_targets(one, "unretted", "s.json")
    flat = edited(good, (*U, "elongation_mm", "sd"), 0.0)
    with pytest.raises(M.FibreError, match=r"elongation_mm\.sd: a population fit needs a positive sd, got 0.0"):
        M.population_targets(flat, "unretted", "s.json")
    with pytest.raises(M.FibreError, match="no group 'hemp'; the summary has unretted, retted"):
        M.population_targets(good, "hemp", "s.json")


@pytest.mark.parametrize("path,value,expected", [
    ((*U, "max_stress_MPa", "mean"), -358.0, "groups.unretted.max_stress_MPa.mean: Input should be greater than 0"),
    (("groups",), KeyError, "groups: Field required"),
    (None, None, "not JSON"),
])
def test_cli_calibrate_refuses_a_bad_summary_in_one_line(good, path, value, expected, tmp_path):
    p = write(tmp_path, edited(good, path, value)) if path else write(tmp_path, None, "{")
    r = runner.invoke(app, ["calibrate", str(SCENARIOS / "calibrate_unretted.yaml"), "--solve", "--measured", str(p),
                            "--group", "unretted", "--out", str(tmp_path / "c")])
    assert r.exit_code == 2, r.output
    assert r.stderr.count("\n") == 1 and expected in r.stderr and str(p) in r.stderr, r.stderr
    assert "Traceback" not in r.output and not (tmp_path / "c").exists()
    r = runner.invoke(app, ["calibrate", str(SCENARIOS / "calibrate_unretted.yaml"), "--measured",
                            str(tmp_path / "absent.json"), "--group", "unretted", "--out", str(tmp_path / "c")])
    assert r.exit_code == 2 and "absent.json: file not found" in r.stderr
