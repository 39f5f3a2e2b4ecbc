"""`fibre measure` options for odd tester exports: --extension-column, --load-column, --delimiter, --skip-rows."""
import json

import numpy as np
from typer.testing import CliRunner

from taichi_fibre_cli.app import app
from conftest import close

runner = CliRunner()
E = np.linspace(0.0, 0.8, 41)
F = 30.0 * E / 0.8


def export(tmp_path, header, fmt, ids=("u0", "u1", "r0", "r1"), pre="", e=E, f=F):
    (tmp_path / "samples.csv").write_text("id,group,mass (mg),length (mm)\nu0,unretted,6.255,45\nu1,unretted,6.255,45\n"
                                          "r0,retted,4.815,45\nr1,retted,4.815,45\n")
    for sid in ids:
        (tmp_path / f"{sid}.csv").write_text(pre + header + "\n" + "".join(fmt.format(e=a, f=b, s=a / 25 * 100) + "\n"
                                                                           for a, b in zip(e, f)))
    return str(tmp_path / "samples.csv")


def measure(*args):
    return runner.invoke(app, ["measure", *map(str, args), "--json"])


def test_column_options_pick_the_columns(tmp_path):
    samples = export(tmp_path, "Crosshead (mm),Extensometer (mm),Load (N),Load 2 (N)", "{e},{e},{f},{f}")
    r = measure(samples, "--out", tmp_path / "a")
    assert r.exit_code == 2 and "2 extension columns" in r.stderr and "--extension-column" in r.stderr
    assert r.stderr.count("\n") == 1 and not (tmp_path / "a").exists()
    r = measure(samples, "--extension-column", "Extensometer", "--load-column", "3", "--out", tmp_path / "b")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert all(close(s["elongation_mm"], 0.8, rtol=1e-9) and close(s["max_load_N"], 30.0, rtol=1e-9) for s in doc["samples"])


def test_delimiter_and_skip_rows_options(tmp_path):
    """Whole numbers in a CSV need --delimiter ','; a calibration table above the curve needs --skip-rows."""
    whole = np.arange(0, 41)
    samples = export(tmp_path, "", "{e},{f}", pre="load cell calibration\n0,0\n500,1\n1000,2\ncurve\n",
                     e=whole, f=whole * 30 // 40)
    r = measure(samples, "--out", tmp_path / "a")
    assert r.exit_code == 2 and "two blocks of numbers (lines 2-4 and 7-47)" in r.stderr, r.output
    r = measure(samples, "--skip-rows", "5", "--out", tmp_path / "a")
    assert r.exit_code == 2 and "whole numbers only" in r.stderr, r.output
    r = measure(samples, "--delimiter", ",", "--skip-rows", "5", "--out", tmp_path / "b")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)  # stdout stays JSON; the assumed units are a note on stderr
    assert close(doc["samples"][0]["max_load_N"], 30.0, rtol=1e-9) and close(doc["samples"][0]["elongation_mm"], 40.0, rtol=1e-9)
    assert "read as mm and N" in r.stderr and len(doc["warnings"]) == 4
    r = measure(samples, "--delimiter", "|", "--out", tmp_path / "c")
    assert r.exit_code == 2 and r.stderr.count("\n") == 1 and "--delimiter: '|'" in r.stderr


def test_strain_percent_curves_use_the_gauge_length(tmp_path):
    samples = export(tmp_path, "Tensile strain (%);Load (N)", "{s:.8g};{f}")
    r = measure(samples, "--gauge-length", "25 mm", "--out", tmp_path / "a")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)["samples"][0]
    assert close(s["elongation_mm"], 0.8, rtol=1e-6) and close(s["max_strain_percent"], 3.2, rtol=1e-6)
    assert "gauge length 25 mm" in r.stderr


def test_a_bluehill_strain_column_with_its_unit_in_the_units_row(tmp_path):
    """Bluehill names the column 'Tensile strain (Extension)' and puts '(%)' in the units row: a strain
    (the bracket names what it is measured from), converted with the gauge length."""
    samples = export(tmp_path, '"Time","Tensile strain (Extension)","Load"\n"(s)","(%)","(N)"', "{e},{s:.8g},{f}")
    r = measure(samples, "--gauge-length", "25 mm", "--out", tmp_path / "a")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)["samples"][0]
    assert close(s["elongation_mm"], 0.8, rtol=1e-6) and close(s["max_strain_percent"], 3.2, rtol=1e-6)


def test_excel_workbooks_are_read_like_their_csv(tmp_path):
    """An .xlsx export (the first sheet) gives the numbers its CSV gives; without openpyxl it is refused in
    one line naming the extra."""
    import sys

    import openpyxl

    samples = export(tmp_path, "Extension (mm),Load (N)", "{e},{f}")
    want = json.loads(measure(samples, "--out", tmp_path / "csv").stdout)["samples"]
    for sid in ("u0", "u1", "r0", "r1"):
        book = openpyxl.Workbook()
        sheet = book.active
        sheet.append(["Extension", "Load"])
        sheet.append(["(mm)", "(N)"])
        for a, b in zip(E, F):
            sheet.append([float(a), float(b)])
        book.save(tmp_path / f"{sid}.xlsx")
        (tmp_path / f"{sid}.csv").unlink()
    r = measure(samples, "--out", tmp_path / "xlsx")
    assert r.exit_code == 0, r.output
    got = json.loads(r.stdout)["samples"]
    assert [s["max_load_N"] for s in got] == [s["max_load_N"] for s in want]
    assert [s["elongation_mm"] for s in got] == [s["elongation_mm"] for s in want]
    sys.modules["openpyxl"] = None  # as without the extra
    try:
        r = measure(samples, "--out", tmp_path / "none")
    finally:
        sys.modules["openpyxl"] = openpyxl
    assert r.exit_code == 2 and "pip install 'taichi-fibre[xlsx]'" in r.stderr, r.output


def test_a_sample_that_cannot_be_measured_exits_4_unless_keep_going(tmp_path):
    samples = export(tmp_path, "Extension (mm),Load (N)", "{e},{f}")
    (tmp_path / "r1.csv").write_text("a\n1\n2\n")
    r = measure(samples, "--out", tmp_path / "a")
    assert r.exit_code == 4 and "1 of 4 samples could not be measured" in r.stderr, r.output
    assert len(json.loads(r.stdout)["samples"]) == 3 and (tmp_path / "a" / "samples.csv").is_file()
    r = measure(samples, "--out", tmp_path / "b", "--keep-going")
    assert r.exit_code == 0 and "not measured" not in r.stdout, r.output


def test_toe_compensation_takes_off_the_slack_before_the_linear_rise(tmp_path):
    """A curve with 0.1 mm of slack and a soft toe before a linear rise of 30 N over 0.8 mm: compensated,
    its elongation and strain are the linear part's (0.8 mm), its modulus unchanged; uncompensated it
    reads the slack as elongation. A curve without a toe is left as it is, with a note."""
    slack, toe = 0.1, np.linspace(0.0, 0.05, 11)
    e = np.concatenate([np.linspace(0.0, slack, 11)[:-1], slack + toe[:-1], slack + 0.05 + E[E >= 0.05] - 0.05])
    f = np.concatenate([np.zeros(10), 30.0 / 0.8 * toe[:-1] ** 2 / 0.1, 30.0 * (E[E >= 0.05]) / 0.8])
    samples = export(tmp_path, "Extension (mm),Load (N)", "{e},{f}", e=e, f=f)
    plain = json.loads(measure(samples, "--out", tmp_path / "a").stdout)["samples"][0]
    r = measure(samples, "--toe-compensation", "--out", tmp_path / "b")
    assert r.exit_code == 0, r.output
    fixed = json.loads(r.stdout)["samples"][0]
    assert close(plain["elongation_mm"], 0.9, rtol=1e-9)
    assert close(fixed["elongation_mm"], 0.8, rtol=1e-6) and close(fixed["modulus_GPa"], plain["modulus_GPa"], rtol=1e-9)
    assert "toe compensated: the linear part meets zero load at 0.1 mm" in r.stderr
    (tmp_path / "s").mkdir()
    straight = export(tmp_path / "s", "Extension (mm),Load (N)", "{e},{f}")
    r = measure(straight, "--toe-compensation", "--out", tmp_path / "c")
    assert r.exit_code == 0 and "no toe to compensate" in r.stderr
    assert close(json.loads(r.stdout)["samples"][0]["elongation_mm"], 0.8, rtol=1e-9)
