"""The sample table of `fibre measure`: tester header names, metadata, units, and what is refused."""
import pytest
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import close
from taichi_fibre import lab as M
from test_measure import linear_curve, write_export

runner = CliRunner()
MASS_MG = 139 * 45e-3  # 139 tex over 45 mm


def table(tmp_path, text, ids=("u0", "u1", "r0", "r1")):
    for sid in ids:
        write_export(tmp_path / f"{sid}.csv", *linear_curve(), "csv")
    p = tmp_path / "samples.csv"
    p.write_text(text)
    return p


ROWS = "u0,unretted,{m},45\nu1,unretted,{m},45\nr0,retted,{m},45\nr1,retted,{m},45\n".format(m=MASS_MG)


@pytest.mark.parametrize("id_name", ["Specimen", "Sample", "Specimen label", "Name", "specimen_id"])
@pytest.mark.parametrize("mass_name", ["Weight (mg)", "mass_mg", "Fibre mass [mg]"])
def test_tester_header_names(id_name, mass_name, tmp_path):
    p = table(tmp_path, f"{id_name},Group,{mass_name},Length (mm)\n" + ROWS)
    m = M.measure(p)
    assert [r.id for r in m.samples] == ["u0", "u1", "r0", "r1"]
    assert close(m.groups["retted"]["fineness_tex"]["mean"], 139.0, rtol=1e-9)


def test_metadata_and_semicolon_comments_above_the_header_and_a_units_row(tmp_path):
    """Tester metadata (with ';' and ',' in it) above the header, a units row under it."""
    text = ("# exported by Bluehill; method: hemp.im_tens\nTest date,2014-05-01\nOperator;Smith\n"
            "Specimen label,Group,Weight,Length\n,,(mg),(mm)\n" + ROWS)
    m = M.measure(table(tmp_path, text))
    assert len(m.samples) == 4 and close(m.samples[0].fineness_tex, 139.0, rtol=1e-9)


def test_decimal_commas_in_a_semicolon_table_are_read_in_a_comma_table_refused(tmp_path):
    semi = "id;group;mass (mg);length (mm)\n" + ROWS.replace(",", ";").replace(".", ",")
    m = M.measure(table(tmp_path, semi))
    assert close(m.samples[0].fineness_tex, 139.0, rtol=1e-9)
    comma = "id,group,mass (mg),length (mm)\nu0,unretted,6,255,45\n"
    with pytest.raises(M.FibreError, match=r"row 2: 5 cells for 4 columns \(decimal commas"):
        M.read_samples(table(tmp_path, comma), 25e-3)


@pytest.mark.parametrize("text,expected", [
    ("id,group,mass (mg),length (mm)\nu0,unretted,6,45\nu0,retted,6,45\n",
     r"row 3, id: duplicate sample id 'u0' \(also row 2\)"),
    ("id,group,mass,length (mm)\nu0,unretted,6.255,45\n", r"row 2, mass: '6.255' has no unit"),
    ("id,group,mass (mg),length\nu0,unretted,6.255,45\n", r"row 2, length: '45' has no unit"),
    ("id,group,mass (mg),length (mm),gauge_length\nu0,unretted,6.255,45,25\n", r"row 2, gauge_length: '25' has no unit"),
    ("id,group,mass (mg),length (mm),gauge length (mm)\nu0,unretted,6.255,45,0\n", "gauge length.*must be positive"),
    ("id,group,mass (mg),length (mm)\nu0,unretted,-6.255,45\n", "row 2, mass .*must be positive"),
    ("id,group,mass (furlong),length (mm)\nu0,unretted,6.255,45\n", "column 'mass \\(furlong\\)': unit 'furlong' is not a mass"),
    ("id,group,mass (mg),length (mm)\n,unretted,6.255,45\n", "row 2, id: empty sample id"),
    ("id,group,mass (mg),length (mm)\nu0,,6.255,45\n", "row 2, group: empty group"),
    ("id,group,mass (mg),length (mm),discard\nu0,unretted,6.255,45,maybe\n", "row 2, discard: 'maybe' is not yes/no"),
    ("id,name,group,mass (mg),length (mm)\nu0,a,unretted,6.255,45\n", "two id columns \\('id' and 'name'\\)"),
    ("id,group,mass (mg)\nu0,unretted,6.255\n", "no 'length' column"),
    ("sample,group,length (mm)\nu0,unretted,45\n", "no header row naming an id"),
])
def test_bad_tables_are_refused(text, expected, tmp_path):
    with pytest.raises(M.FibreError, match=expected):
        M.read_samples(table(tmp_path, text), 25e-3)


@pytest.mark.parametrize("kwargs,expected", [
    ({"density": 0.0}, "fibre density must be a positive number"),
    ({"density": -1480.0}, "fibre density must be a positive number"),
    ({"density": float("nan")}, "fibre density must be a positive number"),
    ({"gauge_length": 0.0}, "default gauge length must be a positive number"),
    ({"gauge_length": -25e-3}, "default gauge length must be a positive number"),
])
def test_non_positive_density_and_gauge_length_are_refused(kwargs, expected, tmp_path):
    p = table(tmp_path, "id,group,mass (mg),length (mm)\n" + ROWS)
    with pytest.raises(M.FibreError, match=expected):
        M.measure(p, **kwargs)


@pytest.mark.parametrize("option,value", [("--density", "0 kg/m^3"), ("--density", "-1480 kg/m^3"),
                                          ("--gauge-length", "0 mm"), ("--gauge-length", "-25 mm"),
                                          ("--gauge-length", "25"), ("--density", "1480 g")])
def test_cli_refuses_non_positive_or_unitless_density_and_gauge_length(option, value, tmp_path):
    p = table(tmp_path, "id,group,mass (mg),length (mm)\n" + ROWS)
    r = runner.invoke(app, ["measure", str(p), option, value, "--out", str(tmp_path / "m")])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1 and option in r.stderr, r.output
    assert "Traceback" not in r.output and not (tmp_path / "m").exists()


def test_curve_files_given_twice_or_for_no_sample(tmp_path):
    p = table(tmp_path, "id,group,mass (mg),length (mm)\n" + ROWS)
    (tmp_path / "other").mkdir()
    write_export(tmp_path / "other" / "u0.csv", *linear_curve(), "csv")
    with pytest.raises(M.FibreError, match="a second curve file for sample 'u0'"):
        M.measure(p, [tmp_path / "u0.csv", tmp_path / "other" / "u0.csv"])
    write_export(tmp_path / "other" / "u9.csv", *linear_curve(), "csv")
    m = M.measure(p, [tmp_path / "other" / "u9.csv"])
    assert len(m.samples) == 4 and any("no sample 'u9'" in w for w in m.warnings)


def test_no_t_test_on_rounding_noise():
    """Groups equal but for 1-ulp differences: scipy alone calls that significant (p = 0.013)."""
    a = [139.0, 139.0 * (1 + 2e-16), 139.0]
    b = [139.0 * (1 + 4e-16)] * 2 + [139.0 * (1 + 6e-16)]
    assert M.t_test(a, b) is None
    real = M.t_test([30.0, 31.0, 29.5], [24.0, 25.5, 23.0])
    assert real["significant"] and real["p"] < 0.01
    assert M.t_test([139.0, 139.0, 139.0], [139.0, 139.0]) is None   # no spread at all
