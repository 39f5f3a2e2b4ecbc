"""Bad input: exit code 2, one line naming the file and the field, no traceback, no files."""
import copy

import pytest
import yaml
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import SCENARIOS, UNRETTED
from taichi_fibre.scenario import load_scenario

runner = CliRunner()


def variant(edit):
    raw = copy.deepcopy(UNRETTED)
    edit(raw)
    return raw


def setitem(section, key, value):
    def edit(raw):
        raw[section][key] = value
    return edit


def delitem(section, key):
    def edit(raw):
        del raw[section][key]
    return edit


def yarn_variant(twist, strands=7, interface="none", **fibre):
    def edit(raw):
        raw["fibre"].update(strands=strands, twist=twist, **fibre)
        if interface is None:
            raw.pop("interface", None)
        else:
            raw["interface"] = interface
    return variant(edit)


# (id, document text or dict, text the error must contain)
CASES = [
    ("yaml-syntax", "name: x\nfibre: {length: 25 mm\n", "invalid YAML"),
    ("not-a-mapping", "- 1\n- 2\n", "mapping"),
    ("unknown-key", variant(setitem("fibre", "lenght", "25 mm")), "fibre.lenght: unknown key (did you mean 'length'?)"),
    ("unknown-section", variant(lambda r: r.update(solvr={})), "solvr: unknown key (did you mean 'solver'?)"),
    ("missing-field", variant(delitem("bond", "modulus")), "bond.modulus: required field is missing"),
    ("missing-section", variant(lambda r: r.pop("fibre")), "fibre: required field is missing"),
    ("wrong-unit", variant(setitem("fibre", "diameter", "0.34 kg")), "fibre.diameter"),
    ("unknown-unit", variant(setitem("fibre", "length", "25 furlongz")), "fibre.length"),
    ("zero-length", variant(setitem("fibre", "length", "0 mm")), "fibre.length"),
    ("negative-diameter", variant(setitem("fibre", "diameter", "-0.34 mm")), "fibre.diameter"),
    ("diameter-over-length", variant(setitem("fibre", "diameter", "30 mm")), "must be smaller than length"),
    ("damping-one", variant(setitem("solver", "damping", 1.0)), "solver.damping"),
    ("damping-negative", variant(setitem("solver", "damping", -0.1)), "solver.damping"),
    ("modulus-word", variant(setitem("bond", "modulus", "stiff")), "bond.modulus"),
    ("nan-strength", variant(setitem("bond", "tensile_strength", ".nan")), "bond.tensile_strength"),
    ("bad-stop", variant(setitem("test", "stop", "whenever")), "test.stop"),
    ("target-missing", variant(setitem("test", "stop", "target_stress")), "target_stress"),
    ("timestep-too-long", variant(setitem("solver", "timestep", "1e-5 s")), "solver.timestep"),
    ("timestep-negative", variant(setitem("solver", "timestep", "-1e-8 s")), "solver.timestep"),
    ("timestep-wrong-unit", variant(setitem("solver", "timestep", "1e-8 m")), "solver.timestep"),
    ("length-list", variant(setitem("fibre", "length", [1, 2])), "fibre.length"),
    ("length-bool", variant(setitem("fibre", "length", True)), "fibre.length"),
    ("length-infinite", variant(setitem("fibre", "length", ".inf")), "fibre.length"),
    ("direction-two-components", variant(setitem("fibre", "direction", [1, 0])), "fibre.direction"),
    ("direction-zero", variant(setitem("fibre", "direction", [0, 0, 0])), "fibre.direction"),
    ("density-wrong-unit", variant(setitem("fibre", "density", "1480 kg")), "fibre.density"),
    ("pull-velocity-zero", variant(setitem("test", "pull_velocity", "0 mm/min")), "test.pull_velocity"),
    ("pull-velocity-wrong-unit", variant(setitem("test", "pull_velocity", "2 mm")), "test.pull_velocity"),
    ("strength-infinite", variant(setitem("bond", "shear_strength", ".inf")), "bond.shear_strength"),
    ("strength-negative", variant(setitem("bond", "tensile_strength", "-358 MPa")), "bond.tensile_strength"),
    ("stiffness-ratio-zero", variant(setitem("bond", "stiffness_ratio", 0)), "bond.stiffness_ratio"),
    ("friction-negative", variant(setitem("ball", "friction", -1)), "ball.friction"),
    ("radius-multiplier-negative", variant(setitem("bond", "radius_multiplier", -1)), "bond.radius_multiplier"),
    ("record-points-too-few", variant(setitem("solver", "record_points", 5)), "solver.record_points"),
    ("speedup-below-one", variant(setitem("solver", "speedup", 0.5)), "solver"),
    ("safety-over-one", variant(setitem("solver", "timestep_safety", 1.5)), "solver.timestep_safety"),
    ("static-tolerance-zero", variant(setitem("solver", "static_tolerance", 0)), "solver.static_tolerance"),
    ("max-steps-zero", variant(setitem("solver", "max_steps", 0)), "solver.max_steps"),
    ("unknown-test-kind", variant(setitem("test", "kind", "bending")), "test.kind"),
    ("cantilever-without-force", variant(setitem("test", "kind", "cantilever")), "tip_force"),
    ("torsion-without-torque", variant(setitem("test", "kind", "torsion")), "end_torque"),
    ("tip-force-on-tensile", variant(setitem("test", "tip_force", "1e-4 N")), "tip_force"),
    ("target-with-first-break", variant(setitem("test", "target_stress", "300 MPa")), "target_stress"),
    # beams: the load mode and the stop rule
    ("beam-unknown-load", variant(lambda r: r["test"].update(kind="cantilever", tip_force="1e-4 N", load="sideways")),
     "test.load: Input should be 'static' or 'ramp_to_failure'"),
    ("static-load-without-force", variant(lambda r: r["test"].update(kind="cantilever", load="static")),
     "a cantilever test with test.load: static needs a non-zero test.tip_force"),
    ("static-load-zero-torque", variant(lambda r: r["test"].update(kind="torsion", end_torque="0 N m")),
     "a torsion test with test.load: static needs a non-zero test.end_torque"),
    ("ramp-to-failure-with-force", variant(lambda r: r["test"].update(kind="cantilever", load="ramp_to_failure",
                                                                      tip_force="1e-4 N")),
     "test.tip_force is given but test.load is ramp_to_failure"),
    ("ramp-to-failure-at-rest", variant(lambda r: r["test"].update(kind="torsion", load="ramp_to_failure", stop="at_rest")),
     "a ramp_to_failure test ends at the first break, its result; use stop: first_break"),
    ("at-rest-on-tensile", variant(setitem("test", "stop", "at_rest")), "stop 'at_rest' is not for tensile tests"),
    ("ramp-to-failure-on-tensile", variant(setitem("test", "load", "ramp_to_failure")),
     "load belongs to cantilever and torsion tests, not tensile"),
    ("pull-velocity-on-a-beam", variant(lambda r: r["test"].update(kind="torsion", end_torque="1e-7 N m",
                                                                   pull_velocity="5 mm/min")),
     "pull_velocity belongs to tensile, cyclic and capstan tests, not torsion"),
    ("target-stress-on-a-beam", variant(lambda r: r["test"].update(kind="torsion", end_torque="1e-7 N m",
                                                                   stop="target_stress")),
     "stop 'target_stress' is not for torsion tests; choose first_break or at_rest"),
    ("ramp-periods-zero", variant(setitem("solver", "ramp_periods", 0)), "solver.ramp_periods"),
    ("load-drop-one", variant(setitem("test", "load_drop", 1.0)), "test.load_drop"),
    ("name-empty", variant(lambda r: r.update(name="")), "name"),
    ("name-with-slash", variant(lambda r: r.update(name="a/b")), "name"),
    ("fibre-too-large", variant(setitem("fibre", "length", "1e5 m")), "fibre.length: 2.94e+08 balls would need"),
    ("empty-file", "", "mapping"),
    ("yaml-tab-indent", "name: x\nfibre:\n\tlength: 25 mm\n", "invalid YAML"),
    ("yaml-duplicate-colon", "name: x: y\n", "invalid YAML"),
    # duplicate keys, at any depth (PyYAML would keep the last silently)
    ("duplicate-key-top", yaml.safe_dump(UNRETTED) + "name: other\n", "name: duplicate key (line"),
    ("duplicate-key-nested", yaml.safe_dump(UNRETTED).replace("  length: 25 mm\n", "  length: 25 mm\n  length: 30 mm\n"),
     "fibre.length: duplicate key (line"),
    ("duplicate-key-flow", "name: x\nfibre: {diameter: {distribution: normal, mean: 1 mm, mean: 2 mm}}\n",
     "fibre.diameter.mean: duplicate key"),
    # YAML aliases: refused before expanding
    ("billion-laughs", "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n"
     + "".join(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 10)), "aliases would expand"),
    ("recursive-alias", "name: &n [*n]\n", "recursive YAML alias"),
    # booleans are no numbers
    ("damping-bool", variant(setitem("solver", "damping", True)), "solver.damping: expected a number, got a boolean"),
    ("strands-yes", "strands-yes", "fibre.strands: expected a number, got a boolean"),
    ("record-points-bool", variant(setitem("solver", "record_points", False)), "solver.record_points: expected a number"),
    ("seed-bool", variant(lambda r: r.update(seed=True)), "seed: expected a number"),
    # quantities: a dimensionless value, malformed text, magnitudes out of reach
    ("length-percent", variant(setitem("fibre", "length", "25 percent")), "fibre.length: '25 percent' is dimensionless"),
    ("length-two-numbers", variant(setitem("fibre", "length", "2 5 mm")), "fibre.length: cannot read '2 5 mm'"),
    ("length-unit-only", variant(setitem("fibre", "length", "mm")), "fibre.length: cannot read 'mm'"),
    ("distribution-unknown-key", variant(setitem("fibre", "diameter", {"distribution": "normal", "mean": "0.3 mm",
                                                                        "sd": "0.01 mm", "sigma": 1})),
     "fibre.diameter.sigma: unknown key"),
    ("density-tiny", variant(setitem("fibre", "density", "1e-300 kg/m^3")), "fibre.density: '1e-300 kg/m^3' is outside"),
    ("modulus-huge", variant(setitem("bond", "modulus", "1e300 Pa")), "bond.modulus: '1e300 Pa' is outside"),
    ("crimp-amplitude-over-wavelength", variant(setitem("fibre", "crimp", {"amplitude": "2 mm", "wavelength": "1 mm"})),
     "fibre.crimp: the amplitude (2 mm) must not exceed the wavelength"),
    ("crimp-wavelength-too-short", variant(setitem("fibre", "crimp", {"amplitude": "1 um", "wavelength": "10 um"})),
     "fibre.crimp: the wavelength (0.01 mm) must be at least a thousandth"),
    ("crimp-folded", variant(setitem("fibre", "crimp", {"amplitude": "0.6 mm", "wavelength": "0.7 mm"})),
     "fibre.crimp: too tight for balls of 0.34 mm"),
    # materials outside the model: bonds that stretch past their length before they break, or break at once
    ("strain-at-break-over-100-percent", variant(setitem("bond", "modulus", "1e6 Pa")),
     "bond.tensile_strength: 358 MPa over bond.modulus 1 MPa is a strain at break of 3.58e+04 %"),
    ("strength-beyond-the-model", variant(setitem("bond", "tensile_strength", "1e15 Pa")),
     "bond.tensile_strength: 1e+09 MPa over bond.modulus"),
    ("bonds-without-strength", variant(setitem("bond", "tensile_strength", "1 Pa")),
     "test.pull_velocity: even at the real pull velocity the test ends after 2 steps"),
    ("weibull-strengths-near-zero", variant(setitem("bond", "weibull_modulus", 0.1)),
     "test.pull_velocity: even at the real pull velocity"),
    # plain numbers in range (past them a run divides by zero or overflows)
    ("interface-stiffness-ratio-tiny", variant(lambda r: r.update(fibre={**r["fibre"], "strands": 2}, interface={
        "modulus": "2 GPa", "tensile_strength": "40 MPa", "shear_strength": "40 MPa", "stiffness_ratio": 1e-300})),
     "interface.stiffness_ratio: Input should be greater than or equal to 0.001"),
    ("ball-stiffness-ratio-huge", variant(setitem("ball", "stiffness_ratio", 1e300)), "ball.stiffness_ratio"),
    ("friction-huge", variant(setitem("ball", "friction", 1e300)), "ball.friction"),
    ("bond-radius-multiplier-tiny", variant(setitem("bond", "radius_multiplier", 1e-300)), "bond.radius_multiplier"),
    ("weibull-modulus-tiny", variant(setitem("bond", "weibull_modulus", 1e-300)), "bond.weibull_modulus"),
    ("timestep-safety-tiny", variant(setitem("solver", "timestep_safety", 1e-300)), "solver.timestep_safety"),
    ("quasi-static-ratio-huge", variant(setitem("solver", "quasi_static_ratio", 1e300)), "solver.quasi_static_ratio"),
    ("speedup-huge", variant(setitem("solver", "speedup", 1e300)), "solver.speedup: must be 'auto' or a number from 1"),
    ("direction-huge", variant(setitem("fibre", "direction", [1e300, 1e300, 0])), "fibre.direction"),
    # integers in range: numpy seeds, int32 step counters
    ("seed-negative", variant(lambda r: r.update(seed=-1)), "seed: Input should be greater than or equal to 0"),
    ("seed-too-large", variant(lambda r: r.update(seed=2**32)), "seed: Input should be less than or equal to 4294967295"),
    ("strands-too-many", variant(setitem("fibre", "strands", 62)), "fibre.strands: Input should be less than or equal to 61"),
    ("record-points-too-many", variant(setitem("solver", "record_points", 100_001)), "solver.record_points"),
    ("min-steps-too-many", variant(setitem("solver", "min_steps", 2_000_000_001)), "solver.min_steps: Input should be less"),
    ("max-steps-past-int32", variant(setitem("solver", "max_steps", 2**31)), "solver.max_steps: Input should be less"),
    # dimensional numbers without a unit (plain SI numbers are for the Python API only)
    ("length-no-unit", variant(setitem("fibre", "length", 25)), "fibre.length: 25 has no unit; a length needs one: 25 mm?"),
    ("diameter-no-unit-float", variant(setitem("fibre", "diameter", 0.34)), "fibre.diameter: 0.34 has no unit; a length needs one: 0.34 mm?"),
    ("modulus-no-unit", "modulus-no-unit", "bond.modulus: 1.02e10 has no unit; a pressure needs one: 1.02e10 Pa?"),
    ("strength-no-unit", variant(setitem("bond", "tensile_strength", 358)), "bond.tensile_strength: 358 has no unit; a pressure needs one: 358 MPa?"),
    ("velocity-no-unit", variant(setitem("test", "pull_velocity", 2)), "test.pull_velocity: 2 has no unit; a velocity needs one: 2 mm/min?"),
    ("density-no-unit", variant(setitem("fibre", "density", 1480)), "fibre.density: 1480 has no unit; a density needs one: 1480 kg/m^3?"),
    ("tip-force-no-unit", variant(lambda r: r["test"].update(kind="cantilever", stop="first_break", tip_force=1e-4)),
     "test.tip_force: 0.0001 has no unit; a force needs one: 0.0001 N?"),
    ("end-torque-no-unit", variant(lambda r: r["test"].update(kind="torsion", end_torque="1e-7")),
     "test.end_torque: 1e-7 has no unit; a torque needs one: 1e-7 N m?"),
    ("timestep-no-unit", variant(setitem("solver", "timestep", "5e-8")), "solver.timestep: 5e-8 has no unit; a time needs one: 5e-8 s?"),
    ("distribution-no-unit", variant(setitem("fibre", "diameter", {"distribution": "normal", "mean": "0.34 mm", "sd": 0.07})),
     "fibre.diameter.sd: 0.07 has no unit; a length needs one: 0.07 mm?"),
    ("values-no-unit", variant(setitem("fibre", "diameter", {"distribution": "values", "values": ["0.3 mm", 0.4]})),
     "fibre.diameter.values.1: 0.4 has no unit"),
    ("crimp-no-unit", variant(setitem("fibre", "crimp", {"amplitude": 0.2, "wavelength": "5 mm"})), "fibre.crimp.amplitude: 0.2 has no unit"),
    ("interface-no-unit", variant(lambda r: r.update(interface={"modulus": 2e9, "tensile_strength": "40 MPa",
                                                                 "shear_strength": "40 MPa"})),
     "interface.modulus: 2000000000.0 has no unit; a pressure needs one: 2000000000.0 Pa?"),
    ("sweep-no-unit", variant(lambda r: r.update(sweep={"vary": {"fibre.length": ["20 mm", 25]}})),
     "sweep.vary.fibre.length[1]: 25 has no unit; a length needs one: 25 mm?"),
    ("calibrate-grid-no-unit", variant(lambda r: r.update(calibrate={
        "measured": {"max_stress": "358 MPa", "elongation": "0.88 mm"}, "grid": ["9e9 Pa", "1.02e10"]})),
     "calibrate.grid.1: 1.02e10 has no unit; a pressure needs one: 1.02e10 Pa?"),
    ("calibrate-bracket-no-unit", variant(lambda r: r.update(calibrate={
        "parameter": "fibre.diameter", "measured": {"max_stress": "358 MPa", "elongation": "0.88 mm"},
        "bracket": [0.2, "0.4 mm"]})), "calibrate.bracket.0: 0.2 has no unit; a length needs one: 0.2 mm?"),
    ("measured-no-unit", variant(lambda r: r.update(calibrate={"measured": {"max_stress": 358, "elongation": "0.88 mm"}})),
     "calibrate.measured.max_stress: 358 has no unit"),
    # twisted yarns: fibre.twist, the strand count, the packing, interface: none
    ("twist-negative", yarn_variant("-100 turns/m"), "fibre.twist: must be zero or positive"),
    ("twist-word", yarn_variant("lots"), "fibre.twist: cannot read 'lots' as a twist"),
    ("twist-wrong-unit", yarn_variant("10 kg"), "fibre.twist: '10 kg': the unit 'kg' is neither a twist"),
    ("twist-no-unit", yarn_variant(200), "fibre.twist: 200 has no unit; a twist needs one: 200 turns/m?"),
    ("twist-bool", yarn_variant(True), "fibre.twist: expected a twist such as '200 turns/m'"),
    ("twist-single-strand", yarn_variant("10 deg", strands=1), "fibre.twist: a twist needs a yarn of several strands"),
    ("twist-angle-90", yarn_variant("90 deg"), "fibre.twist: a helix angle must be below 90 deg"),
    ("twist-angle-negative", yarn_variant("-5 deg"), "fibre.twist: must be zero or positive"),
    ("twist-too-much", yarn_variant("600 turns/m"), "fibre.twist: 600 turns/m is too much twist: 6 strands of 0.34 mm"),
    ("twist-strand-count", yarn_variant("10 deg", strands=10), "fibre.twist: a twisted yarn takes 2 to 6 strands"),
    ("twist-with-crimp", yarn_variant("10 deg", crimp={"amplitude": "0.2 mm", "wavelength": "5 mm"}),
     "fibre.twist: a twisted yarn's strands are helices; fibre.crimp is not supported"),
    ("twist-ring-off-its-bonds", yarn_variant("45 deg", interface={"modulus": "2 GPa", "tensile_strength": "40 MPa",
                                                                  "shear_strength": "40 MPa"}),
     "fibre.twist: at 344.6 turns/m a ring lies 0.359 D off the one inside, beyond 0.2 D, the gap that interface bonds"),
    ("twist-ring-floats-off", yarn_variant("80 deg"),
     "fibre.twist: at 482.7 turns/m a ring lies 4.5 D off the one inside, beyond 0.5 D, as far as the strands"),
    ("packing-word", yarn_variant("10 deg", packing="tight"), "fibre.packing: Input should be 'clear' or 'compact'"),
    ("packing-without-twist", yarn_variant(None, packing="compact"), "fibre.packing: compact lays a twisted yarn's rings"),
    ("packing-compact-overlap", yarn_variant("35 deg", packing="compact"),
     "fibre.twist: packing: compact at 327.8 turns/m (35 deg): balls of neighbouring strands would overlap"),
    ("interface-word", yarn_variant("10 deg", interface="nothing"), "interface: Input should be a valid dictionary"),
    ("strands-without-interface", yarn_variant("10 deg", interface=None), "or interface: none for strands held"),
    # names: file-name-safe slugs (the results folder is results/<name>/)
    ("name-dot-dot", variant(lambda r: r.update(name="..")), "name: must be a file-name-safe name"),
    ("name-dot", variant(lambda r: r.update(name=".")), "name: must be a file-name-safe name"),
    ("name-hidden", variant(lambda r: r.update(name=".hidden")), "name: must be a file-name-safe name"),
    ("name-inner-dot-dot", variant(lambda r: r.update(name="a..b")), "name: must be a file-name-safe name"),
    ("name-trailing-dot", variant(lambda r: r.update(name="x.")), "name: must be a file-name-safe name"),
    ("name-backslash", variant(lambda r: r.update(name="a\\b")), "name: must be a file-name-safe name"),
    ("name-too-long", variant(lambda r: r.update(name="x" * 201)), "name"),
]

# documents whose text matters (YAML spellings a dict dump would not produce)
TEXT = {
    "strands-yes": yaml.safe_dump(UNRETTED).replace("fibre:\n", "fibre:\n  strands: yes\n"),
    "modulus-no-unit": yaml.safe_dump(UNRETTED).replace("modulus: 1.02e10 Pa", "modulus: 1.02e10"),
}
CASES = [(i, TEXT.get(doc, doc) if isinstance(doc, str) else doc, e) for i, doc, e in CASES]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_scenario_gives_one_line_and_exit_2(case, tmp_path):
    _, doc, expected = case
    path = tmp_path / "bad.yaml"
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out)])
    assert r.exit_code == 2, r.output
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, r.stderr
    assert str(path) in lines[0]
    assert expected in lines[0]
    assert "Traceback" not in r.output
    assert not out.exists()


def test_missing_file(tmp_path):
    r = runner.invoke(app, ["run", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "file not found" in r.stderr


def test_every_case_is_distinct():
    """A repeated id hides a case in the report, a repeated document tests nothing new."""
    ids = [c[0] for c in CASES]
    docs = [repr(c[1]) for c in CASES]
    assert len(set(ids)) == len(ids), sorted(i for i in ids if ids.count(i) > 1)
    assert len(set(docs)) == len(docs), sorted(i for i, d in zip(ids, docs) if docs.count(d) > 1)


@pytest.mark.parametrize("args,expected", [
    (["--set", "novalue"], "expected PATH=VALUE"),
    (["--set", "fibre.length=12 kg"], "fibre.length"),
    (["--set", "solver.damping=2"], "solver.damping"),
    (["--threads", "0"], "--threads"),
    (["--set", "fibre.length=25"], "fibre.length: 25 has no unit; a length needs one: 25 mm?"),
    (["--set", "bond.modulus=1.05e10"], "bond.modulus: 1.05e10 has no unit; a pressure needs one: 1.05e10 Pa?"),
    (["--set", "test.pull_velocity=2"], "test.pull_velocity: 2 has no unit; a velocity needs one: 2 mm/min?"),
    (["--set", "fibre.diameter={distribution: normal, mean: 0.34 mm, sd: 0.07}"], "fibre.diameter.sd: 0.07 has no unit"),
    (["--set", "calibrate.grid=[9e9]"], "calibrate.grid.0: 9e9 has no unit"),
    (["--set", "fibre.diameter={mean: 1 mm, mean: 2 mm}"], "fibre.diameter.mean: duplicate key"),
    (["--set", "name=.."], "name: must be a file-name-safe name"),
    (["--set", "name=../../x"], "name: must be a file-name-safe name"),
    (["--set", "fibre.diameter.sd=0.05 mm"], "fibre.diameter is '0.34 mm', not a section of fields"),
    (["--set", "solver.max_steps=yes"], "solver.max_steps: expected a number, got a boolean"),
    (["--set", "seed=-1"], "seed: Input should be greater than or equal to 0"),
])
def test_bad_command_lines(args, expected, tmp_path):
    from conftest import SCENARIOS

    r = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), *args, "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert expected in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "o").exists()


def test_bad_override_path(tmp_path):
    from conftest import SCENARIOS

    r = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), "--set", "bond.modulos=1e10",
                            "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "bond.modulos: no such parameter (did you mean 'modulus'?)" in r.stderr
    assert not (tmp_path / "o").exists()


def one_line(r):
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    return lines[0]


def test_set_name_cannot_reach_outside_the_results_folder(tmp_path, monkeypatch):
    """--set name=.. used to pass and the default results folder became results/.. (the working folder)."""
    from conftest import SCENARIOS

    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep.txt").write_text("mine")
    r = runner.invoke(app, ["run", str(SCENARIOS / "unretted.yaml"), "--set", "name=..", "--force"])
    assert r.exit_code == 2
    assert "name: must be a file-name-safe name" in one_line(r)
    assert (tmp_path / "keep.txt").read_text() == "mine" and not (tmp_path / "results").exists()


def test_file_over_10_mb_is_not_read(tmp_path, monkeypatch):
    import taichi_fibre.scenario as S

    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump(UNRETTED) + "#" * (S.MAX_FILE_BYTES + 1) + "\n")
    read = []
    monkeypatch.setattr(S, "load_yaml_text", lambda text: read.append(text))
    r = runner.invoke(app, ["show", str(path)])
    assert r.exit_code == 2
    assert "file is over 10 MB" in one_line(r)
    assert read == []


def test_a_stream_without_size_is_not_read_past_the_limit(tmp_path, monkeypatch):
    """A pipe has no size to check first: it is read up to the limit and refused."""
    import os
    import threading

    import taichi_fibre.scenario as S

    monkeypatch.setattr(S, "MAX_FILE_BYTES", 1000)
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)

    def write():
        try:
            with open(fifo, "w") as fh:
                fh.write("# " + "x" * 3000 + "\n")
        except BrokenPipeError:
            pass

    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    r = runner.invoke(app, ["show", str(fifo)])
    writer.join(timeout=5)
    assert r.exit_code == 2
    assert "file is over" in one_line(r)


def test_sweep_vary_needs_units(tmp_path):
    from conftest import SCENARIOS

    r = runner.invoke(app, ["sweep", str(SCENARIOS / "unretted.yaml"), "--vary", "fibre.length=20,25",
                            "--out", str(tmp_path / "s")])
    assert r.exit_code == 2
    assert "--vary: fibre.length: 20 has no unit; a length needs one: 20 mm?" in one_line(r)
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("block,expected", [
    ({"vary": {1: ["1 mm"]}}, "sweep.vary: 1 is not a dotted parameter path"),
    ({"vary": {"fibre.length": ["1 mm"]}, "zip": "maybe"}, "sweep.zip: must be true or false"),
    ({"vary": {"fibre.length": ["1 mm"]}, "outputs": 5}, "sweep.outputs: must be a non-empty list"),
])
def test_sweep_block_shape(block, expected, tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**UNRETTED, "sweep": block}))
    r = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "s")])
    assert r.exit_code == 2
    assert expected in one_line(r)


def test_calibrate_grid_option_needs_units(tmp_path):
    from conftest import SCENARIOS

    r = runner.invoke(app, ["calibrate", str(SCENARIOS / "calibrate_unretted.yaml"), "--grid", "9.0e9,1.02e10",
                            "--out", str(tmp_path / "c")])
    assert r.exit_code == 2
    assert "calibrate.grid: 9.0e9 has no unit; a pressure needs one: 9.0e9 Pa?" in one_line(r)
    assert not (tmp_path / "c").exists()


def test_calibrate_grid_from_python_keeps_si_floats():
    from conftest import SCENARIOS
    from taichi_fibre import calibration as C
    from taichi_fibre.scenario import load_scenario

    base = load_scenario(SCENARIOS / "calibrate_unretted.yaml")
    with pytest.raises(Exception, match="positive"):  # SI floats are read (and checked) as such
        C.from_spec(base, base.calibrate, [1e10, -1e9])


@pytest.mark.parametrize("answers,expected", [
    ("custom\n../x\n", "name: must be a file-name-safe name"),
    ("custom\n.hidden\n", "name: must be a file-name-safe name"),
    ("unretted\nok\n25\n", "fibre.length: 25 has no unit; a length needs one: 25 mm?"),
    ("unretted\nok\n\n0.3\n", "fibre.diameter: 0.3 has no unit; a length needs one: 0.3 mm?"),
])
def test_init_refuses_bad_answers_in_one_line(answers, expected, tmp_path, monkeypatch):
    """A bad answer is said in one line and asked again; at the end of the input it is exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["init"], input=answers)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert expected in lines[0] and lines[0].endswith("try again") and "input ended" in lines[-1]
    assert not (tmp_path / "scenarios").exists()
    rest = "\n" * 12  # asked again, the default is taken: a valid scenario is written
    r = runner.invoke(app, ["init"], input=answers + rest)
    assert r.exit_code == 0, r.output
    written = next((tmp_path / "scenarios").glob("*.yaml"))
    assert load_scenario(written).name in ("ok", "custom")


def test_a_parameter_varied_twice_is_refused(tmp_path):
    r = runner.invoke(app, ["sweep", str(SCENARIOS / "unretted.yaml"), "--vary", "fibre.length=20 mm",
                            "--vary", "fibre.length=30 mm", "--out", str(tmp_path / "s")])
    assert r.exit_code == 2 and "fibre.length: varied twice" in r.stderr
    assert not (tmp_path / "s").exists()


def test_a_batch_refuses_its_first_bad_scenario_first():
    """A batch's specimens are laid out before their time steps are taken (in one pass): a refusal at
    planning (a time step too long) still comes before a later scenario's refusal at lay-out (too
    many balls), as scenario by scenario."""
    from taichi_fibre import runner
    from taichi_fibre.errors import ScenarioError

    slow = load_scenario(SCENARIOS / "unretted.yaml", ["solver.timestep=1e-6 s"])
    huge = load_scenario(SCENARIOS / "unretted.yaml", ["fibre.length=1000 km"])
    for batch, field in (((slow, huge), "solver.timestep"), ((huge, slow), "fibre.length")):
        with pytest.raises(ScenarioError) as caught:
            runner.prepare_all(list(batch), ["first.yaml", "second.yaml"])
        assert str(caught.value).startswith(f"first.yaml: {field}:")
