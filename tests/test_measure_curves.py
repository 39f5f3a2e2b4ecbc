"""Tester exports read right or refused: units, strain columns, metadata, separators, decimal commas, names."""
import numpy as np
import pytest

from conftest import close
from taichi_fibre import lab as M

E = np.linspace(0.0, 0.8, 41)           # mm
F = 30.0 * E / 0.8                      # N, a linear rise to 30 N at 0.8 mm
GAUGE = 25e-3


def rows(fmt="{e:.6g},{f:.6g}", e=E, f=F, **cols):
    return "".join(fmt.format(e=a, f=b, i=i, s=a / 25.0 * 100.0, **cols) + "\n" for i, (a, b) in enumerate(zip(e, f)))


def read(tmp_path, text, fmt=None, gauge=GAUGE, name="c.csv"):
    p = tmp_path / name
    p.write_text(text)
    return M.read_curve(p, fmt, gauge)


def assert_curve(c, ext_mm=E, load_N=F):
    np.testing.assert_allclose(c.extension_m, ext_mm * 1e-3, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(c.load_N, load_N, rtol=1e-5, atol=1e-9)


# ---- units
@pytest.mark.parametrize("header,expected", [
    ("Extension (mm),Load (lbf)", "unknown load unit 'lbf'"),
    ("Extension (in),Load (N)", "unknown extension unit 'in'"),
    ("Extension (mm),Load (MN)", "unknown load unit 'MN'"),         # not mN: case matters
    ("Extension [mm],Load [kgf]", "unknown load unit 'kgf'"),
    ("Extension (mm),Load / gf", "unknown load unit 'gf'"),
])
def test_unknown_unit_in_a_column_name_is_refused(header, expected, tmp_path):
    with pytest.raises(M.CurveError, match=expected.replace("(", r"\(")):
        read(tmp_path, header + "\n" + rows())


@pytest.mark.parametrize("header,scale_e,scale_f", [
    ("Extension (mm),Load (cN)", 1.0, 100.0), ("Extension [um],Load [mN]", 1e3, 1e3),
    ("Extension / m,Force / kN", 1e-3, 1e-3), ("Extension (µm),Load (N)", 1e3, 1.0),
])
def test_units_in_names_are_converted(header, scale_e, scale_f, tmp_path):
    assert_curve(read(tmp_path, header + "\n" + rows(e=E * scale_e, f=F * scale_f)))


def test_unit_in_the_name_and_a_different_one_in_the_units_row_is_refused(tmp_path):
    with pytest.raises(M.CurveError, match="unit 'N' in the name but 'cN' in the units row"):
        read(tmp_path, "Extension (mm),Load (N)\nmm,cN\n" + rows())


def test_a_file_without_units_is_read_in_mm_and_N_and_says_so(tmp_path):
    c = read(tmp_path, "Extension,Load\n" + rows())
    assert_curve(c)
    assert c.notes == ["no unit stated for the extension and load: read as mm and N"]


# ---- strain columns
@pytest.mark.parametrize("header,fmt", [
    ("Tensile strain (%),Load (N)", "{s:.8g},{f:.6g}"),
    ("Elongation (%),Load (N)", "{s:.8g},{f:.6g}"),                    # a % elongation is a strain
    ("Strain [mm/mm];Force [N]", "{s_frac:.8g};{f:.6g}"),
])
def test_a_strain_column_is_converted_with_the_gauge_length(header, fmt, tmp_path):
    text = header + "\n" + "".join(fmt.format(s=a / 25 * 100, s_frac=a / 25, f=b) + "\n" for a, b in zip(E, F))
    c = read(tmp_path, text)
    assert_curve(c)
    assert "gauge length 25 mm" in c.notes[0]
    r = M.properties(M.Sample("s", "g", 139e-6 * 0.045, 0.045, GAUGE), c)
    assert close(r.max_strain_percent, 0.8 / 25 * 100, rtol=1e-6) and close(r.elongation_mm, 0.8, rtol=1e-6)


def test_a_strain_column_without_a_gauge_length_or_a_unit_is_refused(tmp_path):
    with pytest.raises(M.CurveError, match="is a strain; a gauge length is needed"):
        read(tmp_path, "Tensile strain (%),Load (N)\n" + rows(), gauge=None)
    with pytest.raises(M.CurveError, match="a strain with no unit"):
        read(tmp_path, "Tensile strain,Load (N)\n" + rows())


def test_extension_is_preferred_to_strain_bluehill_style(tmp_path):
    text = "Time (s),Extension (mm),Load (N),Tensile strain (Extension) (%)\n" + rows("{i},{e:.6g},{f:.6g},{s:.6g}")
    c = read(tmp_path, text)
    assert_curve(c)
    assert c.notes == []


# ---- metadata, comments, separators
def test_metadata_lines_above_the_header(tmp_path):
    """The names row is the one right above the numbers, whatever the lines above it hold
    (the old reader took the line two above the data as the names and read Time as extension)."""
    text = ("Test report\n1\nDate,2014-05-01\nOperator,Smith\nSpeed,2,mm/min\n"
            "Time (s),Extension (mm),Load (N)\n" + rows("{i},{e:.6g},{f:.6g}"))
    assert_curve(read(tmp_path, text))


def test_semicolons_in_comments_do_not_make_a_csv_semicolon_separated(tmp_path):
    text = ("# operator: Smith; machine: Instron 5566; cell 100 N\n"
            "; exported by the tester\nExtension (mm),Load (N)\n" + rows())
    assert_curve(read(tmp_path, text))


def test_comment_lines_among_the_rows_are_skipped_and_a_second_block_refused(tmp_path):
    half = len(E) // 2
    text = "Extension (mm),Load (N)\n" + rows(e=E[:half], f=F[:half]) + "# pause\n" + rows(e=E[half:], f=F[half:])
    assert_curve(read(tmp_path, text))
    broken = text.replace("# pause", "Pause")
    with pytest.raises(M.CurveError, match="two blocks of numbers .* split by 'Pause'"):
        read(tmp_path, broken)


@pytest.mark.parametrize("sep", ["\t", ";", " "])
def test_decimal_commas_where_the_separator_is_not_a_comma(sep, tmp_path):
    text = f"Extension (mm){sep}Load (N)\n" + rows("{e:.6g}" + sep + "{f:.6g}").replace(".", ",")
    assert_curve(read(tmp_path, text))


@pytest.mark.parametrize("text,expected", [
    ("Extension (mm),Load (N)\n" + rows().replace(",", ";").replace(".", ",").replace(";", ","),
     "header names 2 columns but the rows have"),                                  # 0,02,0,75 ...
    (rows("{e:.2f};{f:.2f}").replace(",", "").replace(".", ",").replace(";", ","),
     "decimal commas in a comma-separated file"),                                  # 0,02,0,75: a leading zero
    ("".join(f"{k},{k * 3}\n" for k in range(1, 20)).replace(",", ",", 1),
     "whole numbers only"),                                                        # 1,3: 1.3 or (1, 3)?
    ("Extension (mm);Load (N)\n" + rows("{e:.4f};{f:.4f}").replace(".", ",", 5),
     "both '.' and ',' used as decimal marks"),
])
def test_decimal_commas_in_a_comma_separated_file_are_refused(text, expected, tmp_path):
    with pytest.raises(M.CurveError, match=expected):
        read(tmp_path, text)


def test_quoted_decimal_commas_in_a_csv_are_read(tmp_path):
    text = "Extension (mm),Load (N)\n" + rows('"{e:.6g}","{f:.6g}"').replace(".", ",")
    assert_curve(read(tmp_path, text))


def test_space_separated_header_with_units(tmp_path):
    text = "Tensile extension (mm) Tensile load (N)\n" + rows("{e:.6g} {f:.6g}")
    assert_curve(read(tmp_path, text))


# ---- column names
@pytest.mark.parametrize("header", [
    "Displacement (mm),Force (N)", "Position (mm),Load (N)", "Force (N),Extension (mm)",
    "Standardkraft / N,Standardweg / mm", "Elongation (mm),Tensile load (N)", "x (mm),y (N)",
])
def test_tester_column_names(header, tmp_path):
    swapped = header.split(",")[0].startswith(("Force", "Standardkraft"))
    text = header + "\n" + rows("{f:.6g},{e:.6g}" if swapped else "{e:.6g},{f:.6g}")
    assert_curve(read(tmp_path, text))


def test_ambiguous_or_missing_columns_are_refused(tmp_path):
    with pytest.raises(M.CurveError, match=r"2 extension columns .*--extension-column"):
        read(tmp_path, "Extension (mm),Displacement (mm),Load (N)\n" + rows("{e},{e},{f}"))
    with pytest.raises(M.CurveError, match=r"no load column .*--load-column"):
        read(tmp_path, "Extension (mm),Stress (MPa)\n" + rows())
    with pytest.raises(M.CurveError, match="3 columns and no header row"):
        read(tmp_path, rows("{e} {f} {i}"))


def test_column_delimiter_and_skip_rows_options(tmp_path):
    text = "Extension (mm),Displacement (mm),Load (N)\n" + rows("{i},{e},{f}")
    c = read(tmp_path, text, M.CurveFormat(extension_column="displacement"))
    assert_curve(c)
    assert_curve(read(tmp_path, text, M.CurveFormat(extension_column="2", load_column="Load (N)")))
    with pytest.raises(M.CurveError, match="no such extension column; the columns are"):
        read(tmp_path, text, M.CurveFormat(extension_column="Strain"))
    with pytest.raises(M.CurveError, match="the file has columns 1 to 3"):
        read(tmp_path, text, M.CurveFormat(extension_column="4"))
    # whole numbers in a CSV: refused unless the separator is stated
    whole = "".join(f"{k},{k * 3}\n" for k in range(1, 20))
    c = read(tmp_path, whole, M.CurveFormat(delimiter=","))
    assert close(c.load_N[-1], 57.0, rtol=1e-12) and close(c.extension_m[-1], 19e-3, rtol=1e-12)
    # a header that looks like data to the reader, skipped
    text = "Machine 5566 serial 1234\n99 98\n97 96\n95 94\nExtension (mm) Load (N)\n" + rows("{e} {f}")
    with pytest.raises(M.CurveError, match="two blocks of numbers"):
        read(tmp_path, text)
    assert_curve(read(tmp_path, text, M.CurveFormat(skip_rows=4)))
    with pytest.raises(M.CurveError, match="skips the whole file"):
        read(tmp_path, text, M.CurveFormat(skip_rows=100))
    with pytest.raises(M.FibreError, match="--delimiter"):
        M.CurveFormat(delimiter="|")


def test_empty_cells_in_a_column_not_used_are_fine_in_a_column_used_refused(tmp_path):
    text = "Extension (mm);Load (N);Comment\n" + rows("{e};{f};")
    assert_curve(read(tmp_path, text))
    gap = "Extension (mm);Note;Load (N)\n" + rows("{e};;{f}").replace(";;7.5\n", ";;\n", 1)
    with pytest.raises(M.CurveError, match=r"line \d+: no load value"):
        read(tmp_path, gap)


# ---- values no tester writes
@pytest.mark.parametrize("change,expected", [
    (lambda t: t.replace("0.4,15\n", "0.4,1e999\n"), "not a finite number"),
    (lambda t: t.replace("0.4,15\n", "1e999,15\n"), "not a finite number"),
    (lambda t: "Extension (mm),Load (N)\n" + rows(e=-E), "does not grow"),
    (lambda t: "Extension (mm),Load (N)\n" + rows(e=E[::-1]), "does not grow"),
])
def test_non_physical_curves_are_refused(tmp_path, change, expected):
    text = change("Extension (mm),Load (N)\n" + rows())
    with pytest.raises(M.CurveError, match=expected):
        read(tmp_path, text)
