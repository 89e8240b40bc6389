"""Rheometer exports (TRIOS text/CSV, RheoCompass CSV/TXT) read to the same numbers as the plain
CSV of the same printed digits; the units rows converted; every malformed file refused on one
line naming the file, the line and the column, with exit code 2 and nothing written."""

import csv
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxwear._calibration.instruments import (
    RATE_UNITS,
    STRESS_UNITS,
    ExportError,
    read_flow_curve,
)
from jaxwear.fit import main

DATA = Path(__file__).parent / "data"
sys.path.insert(0, str(DATA))
import make_instrument_exports  # noqa: E402

sys.path.remove(str(DATA))


def _plain_reference():
    # read independently of jaxwear: float() of the printed digits
    with (DATA / "flow_sf32_plain.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return (np.array([float(r["shear_rate"]) for r in rows]),
            np.array([float(r["shear_stress"]) for r in rows]))


def _files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*"))


def test_fixtures_are_generated(tmp_path):
    """The committed fixtures are what the generator writes (so they can be regenerated)."""
    make_instrument_exports.main(tmp_path)
    for p in sorted(tmp_path.iterdir()):
        assert p.read_bytes() == (DATA / p.name).read_bytes(), p.name


GOOD = {
    "trios text": ("flow_sf32_trios.txt", None, "TA Instruments TRIOS text export", False),
    "trios csv, step by name": ("flow_sf32_trios_two_sweeps.csv", "Flow sweep - 2",
                                "TA Instruments TRIOS CSV export", False),
    "trios csv, step by index (down sweep)": ("flow_sf32_trios_two_sweeps.csv", "3",
                                              "TA Instruments TRIOS CSV export", False),
    "rheocompass utf-16 txt": ("flow_sf32_rheocompass.txt", None,
                               "Anton Paar RheoCompass export", False),
    "rheocompass utf-8-bom csv, viscosity only": ("flow_sf32_rheocompass_viscosity.csv", None,
                                                  "Anton Paar RheoCompass export", True),
}


@pytest.mark.parametrize("case", list(GOOD))
def test_each_layout_reads_the_plain_csv_numbers(case):
    name, step, fmt, derived = GOOD[case]
    g_ref, t_ref = _plain_reference()
    c = read_flow_curve(DATA / name, step=step)
    assert c.format == fmt
    # the down sweep holds the points in reverse: compare the points as sets
    order, ref = np.lexsort((c.shear_stress, c.shear_rate)), np.lexsort((t_ref, g_ref))
    g, t = c.shear_rate[order], c.shear_stress[order]
    g_ref, t_ref = g_ref[ref], t_ref[ref]
    # the same printed digits in 1/s and Pa: the same floats, exactly
    np.testing.assert_array_equal(g, g_ref)
    if derived:
        # stress = (viscosity in mPa s, printed to 17 digits) * 1e-3 * rate: three roundings of
        # 1.1e-16 relative each, so within 4 ulp of the printed stress
        assert c.stress_source == "viscosity x shear rate"
        np.testing.assert_allclose(t, t_ref, rtol=4 * np.finfo(float).eps, atol=0)
    else:
        assert c.stress_source == "column"
        np.testing.assert_array_equal(t, t_ref)


def test_rheocompass_details():
    c = read_flow_curve(DATA / "flow_sf32_rheocompass.txt")
    assert c.encoding == "utf-16" and c.separator == "\t" and c.decimal == ","
    assert (c.step_index, c.step) == (2, "SF32 flow curve 1: interval 2")
    # the two n.a. rows (points 1 and 14 of the interval) are dropped and listed
    assert c.dropped_lines == (16, 29)
    assert "2 rows with n.a. dropped (lines 16, 29)" in c.describe()
    v = read_flow_curve(DATA / "flow_sf32_rheocompass_viscosity.csv")
    assert v.encoding == "utf-8-sig" and v.separator == ";"
    assert v.stress_column == ("Viscosity", "mPa·s")
    assert "derived as viscosity 'Viscosity' [mPa·s] x shear rate" in v.describe()


def _trios_text(rate_unit, stress_name, stress_unit, rates, values):
    rows = "".join(f"{r}\t{v}\t1\n" for r, v in zip(rates, values, strict=True))
    return ("Filename\tunits\n[step]\nFlow ramp - 1\n"
            f"Shear rate\t{stress_name}\tStep time\n{rate_unit}\t{stress_unit}\ts\n{rows}")


@pytest.mark.parametrize(
    "rate_unit, stress_name, stress_unit, rates, values, g_si, t_si",
    [
        # stress units: 61.01 Pa written four ways
        ("1/s", "Stress", "Pa", ["10"], ["61.01"], 10.0, 61.01),
        ("1/s", "Stress", "mPa", ["10"], ["61010"], 10.0, 61.01),
        ("1/s", "Shear stress", "kPa", ["10"], ["0.06101"], 10.0, 61.01),
        ("1/s", "Stress", "MPa", ["10"], ["6.101e-05"], 10.0, 61.01),
        # 1/min: 600 1/min = 10 1/s
        ("1/min", "Stress", "Pa", ["600"], ["61.01"], 10.0, 61.01),
        # viscosity only: 6.101 Pa s or 6101 mPa s at 10 1/s is 61.01 Pa
        ("1/s", "Viscosity", "Pa.s", ["10"], ["6.101"], 10.0, 61.01),
        ("1/s", "Viscosity", "mPa.s", ["10"], ["6101"], 10.0, 61.01),
        ("1/min", "Viscosity", "mPa·s", ["600"], ["6101"], 10.0, 61.01),
    ],
)
def test_unit_conversions(tmp_path, rate_unit, stress_name, stress_unit, rates, values, g_si,
                          t_si):
    p = tmp_path / "u.txt"
    p.write_text(_trios_text(rate_unit, stress_name, stress_unit, rates, values))
    c = read_flow_curve(p)
    # one rounding in the parse, one per factor: a few ulp of the SI value
    np.testing.assert_allclose(c.shear_rate, [g_si], rtol=4e-16 * 2, atol=0)
    np.testing.assert_allclose(c.shear_stress, [t_si], rtol=4e-16 * 2, atol=0)
    assert c.rate_column[1] == rate_unit
    assert (c.stress_source == "column") == (stress_name != "Viscosity")


def test_unit_tables():
    assert STRESS_UNITS == {"Pa": 1.0, "mPa": 1e-3, "kPa": 1e3, "MPa": 1e6}
    assert RATE_UNITS["1/min"] * 60 == 1.0


def test_rheocompass_bracket_units_and_comma_separator(tmp_path):
    # an English-locale CSV: comma separated, decimal points, [mPa] stress
    p = tmp_path / "ap.csv"
    p.write_text("Project:,x\nInterval and data points:,1,2\n"
                 "Interval data:,Point No.,Shear Rate,Shear Stress,Status\n"
                 ",,[1/s],[mPa],[]\n,1,0.5,61010,Dy_auto\n,2,2.5,70000,Dy_auto\n")
    c = read_flow_curve(p)
    assert c.separator == "," and c.decimal == "."
    np.testing.assert_allclose(c.shear_stress, [61.01, 70.0], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(c.shear_rate, [0.5, 2.5])


_AP = ("Project:\tx\nInterval and data points:\t1\t2\n"
       "Interval data:\tPoint No.\tShear Rate\tViscosity\tStatus\n"
       "\t\t[1/s]\t[mPa·s]\t[]\n\t1\t0,5\t{a}\tDy_auto\n\t2\t2,5\t{b}\tDy_auto\n")


@pytest.mark.parametrize("encoding", ["utf-16-le", "utf-16-be", "cp1252"])
def test_rheocompass_encodings_without_bom(tmp_path, encoding):
    # UTF-16 without its byte-order mark (told by the zero bytes), and Windows-1252 (the
    # middle dot of [mPa·s] is byte 0xB7, not UTF-8)
    p = tmp_path / "ap.txt"
    p.write_bytes(_AP.format(a="122020", b="28000").encode(encoding))
    c = read_flow_curve(p)
    assert c.encoding == encoding and c.stress_column == ("Viscosity", "mPa·s")
    # 122.02 Pa s x 0.5 1/s and 28 Pa s x 2.5 1/s
    np.testing.assert_allclose(c.shear_stress, [61.01, 70.0], rtol=1e-15, atol=0)


def test_an_interval_of_only_na_rows_is_refused(tmp_path):
    p = tmp_path / "ap.txt"
    p.write_text(_AP.format(a="n.a.", b="n.a."))
    with pytest.raises(ExportError, match=r"line 4: interval 1 'interval 1': every row is n.a."):
        read_flow_curve(p)


BAD = {
    # fixture, --step, words, including the line and the column named
    "truncated trios row": ("bad_trios_truncated.txt", None,
                            "line 72: 1 cell where the column names (line 21) have 6; column "
                            "'Shear rate' missing (truncated row?)"),
    "truncated rheocompass interval": ("bad_rheocompass_truncated.txt", None,
                                       "line 13: interval 'SF32 flow curve 1: interval 2' "
                                       "declares 55 data points, found 50"),
    "trios units row missing": ("bad_trios_no_units.txt", None,
                                "line 22: step 'Flow sweep - 1': units row missing"),
    "rheocompass units row missing": ("bad_rheocompass_no_units.csv", None,
                                      "line 15: interval 'SF32 flow curve 1: interval 2': "
                                      "units row missing"),
    "unknown unit": ("bad_trios_unknown_unit.txt", None,
                     "line 22, column 'Stress': unknown unit 'psi' (stress: one of Pa, mPa, "
                     "kPa, MPa)"),
    "non-numeric cell": ("bad_rheocompass_non_numeric.txt", None,
                         "line 23, column 'Shear Stress': cannot parse '69,2782x' as a number"),
    "empty step": ("bad_trios_empty_step.txt", None,
                   "line 22: step 1 'Flow sweep - 1' has no data rows"),
    "ambiguous step": ("flow_sf32_trios_two_sweeps.csv", None,
                       "2 flow steps: 2 'Flow sweep - 2', 3 'Flow sweep - 3'; choose one with "
                       "--step NAME|INDEX"),
    "unknown step name": ("flow_sf32_trios_two_sweeps.csv", "Flow sweep - 9",
                          "--step 'Flow sweep - 9': no step of that name; the file has: "
                          "1 'Conditioning - 1', 2 'Flow sweep - 2', 3 'Flow sweep - 3'"),
    "step index out of range": ("flow_sf32_trios.txt", "4", "--step 4: the file has 3 steps"),
    "not a flow step": ("flow_sf32_rheocompass.txt", "1",
                        "line 6: interval 1 'SF32 flow curve 1: interval 1' is not a flow "
                        "interval"),
    "--step on a plain csv": ("flow_sf32_plain.csv", "1", "--step is for instrument exports"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_export_one_line_exit_2_nothing_written(tmp_path, capsys, case):
    name, step, words = BAD[case]
    inp = tmp_path / name
    shutil.copy(DATA / name, inp)
    before = _files(tmp_path)
    argv = ["rheology", str(inp)] + ([] if step is None else ["--step", step])
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert err.count("\n") == 0 and err.startswith(f"error: {inp}: "), err
    assert words in err, err
    assert captured.out == ""
    assert _files(tmp_path) == before


def test_library_error_is_a_value_error():
    with pytest.raises(ExportError, match="unknown unit 'psi'") as exc:
        read_flow_curve(DATA / "bad_trios_unknown_unit.txt")
    assert isinstance(exc.value, ValueError)


def test_cli_fits_an_export_like_its_plain_csv(tmp_path, capsys):
    """The command line on the RheoCompass viscosity-only export: the format and the derived
    stress are said (stdout and fit.json) and the fit equals the plain CSV's: the data agree
    to 4 ulp, which moves the least-squares optimum by ~1e-15 relative (1e-10 allowed)."""
    for name in ("flow_sf32_plain.csv", "flow_sf32_rheocompass_viscosity.csv"):
        shutil.copy(DATA / name, tmp_path / name)
    assert main(["rheology", str(tmp_path / "flow_sf32_plain.csv"), "--out",
                 str(tmp_path / "a")]) == 0
    plain = json.loads((tmp_path / "a" / "fit.json").read_text())
    assert plain["source"]["format"] == "plain CSV"
    capsys.readouterr()
    assert main(["rheology", str(tmp_path / "flow_sf32_rheocompass_viscosity.csv"), "--out",
                 str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert "Anton Paar RheoCompass export, interval 2" in out.splitlines()[0]
    assert "derived as viscosity" in out.splitlines()[0]
    data = json.loads((tmp_path / "b" / "fit.json").read_text())
    src = data["source"]
    assert src["format"] == "Anton Paar RheoCompass export"
    assert src["stress_source"] == "viscosity x shear rate"
    assert src["stress_column"] == {"name": "Viscosity", "unit": "mPa·s"}
    for k, v in plain["params"].items():
        assert data["params"][k] == pytest.approx(v, rel=1e-10)


def test_trios_text_with_decimal_commas(tmp_path):
    # a TRIOS text export from a decimal-comma locale reads as the decimal-point one
    p = tmp_path / "t.txt"
    p.write_text(_trios_text("1/s", "Stress", "Pa", ["0,5", "2,5"], ["61,01", "70"]))
    c = read_flow_curve(p)
    assert c.decimal == "," and c.format == "TA Instruments TRIOS text export"
    np.testing.assert_array_equal(c.shear_rate, [0.5, 2.5])
    np.testing.assert_array_equal(c.shear_stress, [61.01, 70.0])
