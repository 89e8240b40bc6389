"""Write the rheometer-export fixtures of ``tests/test_instrument_exports.py``.

Every good fixture holds the same 50 points, the reconstructed SF 32 % flow curve
(``jaxwear._calibration.data.generate_flow_curves``, two repeats), printed to 6 significant
digits; ``flow_sf32_plain.csv`` is the plain CSV of those printed digits. The layouts follow
the exports as the instruments write them (TRIOS: key-value header, ``[step]`` blocks of a name
line, a column-name row, a units row and the data; RheoCompass: ``Interval and data points:``
blocks, ``Interval data:`` column names, units in brackets, ``Point No.`` and ``Status``).
The bad fixtures each carry one fault.

Run ``python tests/data/make_instrument_exports.py [FOLDER]`` (default: this folder);
``test_fixtures_are_generated`` checks the committed files equal its output.
"""

from __future__ import annotations

import sys
from pathlib import Path

from jaxwear._calibration.data import generate_flow_curves


def _points():
    d = generate_flow_curves()[32]
    g = [f"{v:.6g}" for v in d["shear_rate"]]
    t = [f"{v:.6g}" for v in d["shear_stress"]]
    return g, t


def _viscosity(g, t, scale=1.0):
    return [repr(float(b) / float(a) * scale) for a, b in zip(g, t, strict=True)]


_TRIOS_HEAD = [
    ("Filename", "SF32 slurry flow curve"),
    ("Instrument name", "DHR-2 5332-0000"),
    ("Operator", "jaxwear"),
    ("rundate", "20/12/2026"),
    ("Sample name", "SF 32 % slurry"),
    ("Geometry name", "40 mm parallel plate"),
    ("Procedure name", "Flow sweep"),
    ("", "Amplitude sweep"),
    ("proceduresegments", "Flow sweep#Amplitude sweep"),
    ("[File Parameters]", None),
    ("Name", "SF32 slurry flow curve"),
    ("Instrument type", "Discovery HR-2"),
    ("Trios version", "5.1.0.46403"),
    ("[Geometry Parameters]", None),
    ("Geometry Type", "Parallel plate"),
    ("Diameter", "40.0 mm"),
    ("Gap", "1000 µm"),
    ("Stress constant", "79577.5 Pa/N.m"),
]


def _trios(sep, steps):
    out = [k if v is None else f"{k}{sep}{v}" for k, v in _TRIOS_HEAD]
    for name, names, units, rows in steps:
        out += ["[step]", name, sep.join(names), sep.join(units)]
        out += [sep.join(r) for r in rows]
        out.append("")
    return "\r\n".join(out) + "\r\n"


def _flow_rows(g, t, reverse=False):
    idx = list(range(len(g)))[::-1] if reverse else list(range(len(g)))
    v = _viscosity(g, t)
    return [[t[i], g[i], f"{float(v[i]):.6g}", f"{6.0 * (k + 1):.6g}", "25.00", "1.23"]
            for k, i in enumerate(idx)]


_FLOW_NAMES = ["Stress", "Shear rate", "Viscosity", "Step time", "Temperature", "Normal stress"]
_FLOW_UNITS = ["Pa", "1/s", "Pa.s", "s", "°C", "Pa"]
_OSC = ("Amplitude sweep - 3",
        ["Oscillation strain", "Oscillation stress", "Storage modulus", "Loss modulus"],
        ["%", "Pa", "Pa", "Pa"],
        [["0.1", "5.2", "5200", "310"], ["1", "51.7", "5170", "330"], ["10", "440", "4400",
                                                                        "900"]])


def _rheocompass(g, t, sep, comma, *, viscosity_only=False, na_rows=(), declared=None,
                 non_numeric=None, units=True):
    def num(s):
        return s.replace(".", ",") if comma else s

    rows = ["Project:" + sep + "jaxwear fixtures", "Test:" + sep + "SF32 flow curve",
            "Result:" + sep + "SF32 flow curve 1", "",
            "Interval and data points:" + sep + "1" + sep + "3",
            sep.join(["Interval data:", "Point No.", "Interval Time", "Temperature", "Status"]),
            sep.join(["", "", "[s]", "[°C]", "[]"])]
    rows += [sep.join(["", str(i), num(f"{10.0 * i:.6g}"), num("25"), "Dy_auto"])
             for i in (1, 2, 3)]
    rows.append("")
    n = len(g) + len(na_rows)
    rows.append("Interval and data points:" + sep + "2" + sep + str(declared or n))
    if viscosity_only:
        names = ["Interval data:", "Point No.", "Interval Time", "Shear Rate", "Viscosity",
                 "Status"]
        unit_row = ["", "", "[s]", "[1/s]", "[mPa·s]", "[]"]
        col = _viscosity(g, t, 1e3)
    else:
        names = ["Interval data:", "Point No.", "Interval Time", "Shear Rate", "Shear Stress",
                 "Viscosity", "Status"]
        unit_row = ["", "", "[s]", "[1/s]", "[Pa]", "[Pa·s]", "[]"]
        col = t
    rows.append(sep.join(names))
    rows.append(sep.join([""] * len(names)))  # RheoCompass leaves a row for long names
    if units:
        rows.append(sep.join(unit_row))
    k = 0
    for i in range(n):
        p = str(i + 1)
        time = num(f"{6.0 * (i + 1):.6g}")
        if i in na_rows:
            cells = ["", p, time, "n.a.", "n.a."] + ([] if viscosity_only else ["n.a."])
        else:
            rate, value = num(g[k]), num(col[k])
            if non_numeric is not None and k == non_numeric:
                value = value + "x"
            extra = [] if viscosity_only else [num(f"{float(t[k]) / float(g[k]):.6g}")]
            cells = ["", p, time, rate, value, *extra]
            k += 1
        rows.append(sep.join([*cells, "Dy_auto"]))
    return "\r\n".join(rows) + "\r\n"


def fixtures() -> dict[str, bytes]:
    """File name -> bytes of every fixture."""
    g, t = _points()
    out = {}
    plain = ["shear_rate,shear_stress"] + [f"{a},{b}" for a, b in zip(g, t, strict=True)]
    out["flow_sf32_plain.csv"] = ("\n".join(plain) + "\n").encode()
    flow = ("Flow sweep - 2", _FLOW_NAMES, _FLOW_UNITS, _flow_rows(g, t))
    out["flow_sf32_trios.txt"] = _trios("\t", [
        ("Conditioning - 1", ["Temperature", "Step time"], ["°C", "s"], [["25.00", "10"]]),
        flow, _OSC]).encode()
    # TRIOS CSV: an up and a down sweep, so --step is needed
    down = ("Flow sweep - 3", _FLOW_NAMES, _FLOW_UNITS, _flow_rows(g, t, reverse=True))
    out["flow_sf32_trios_two_sweeps.csv"] = _trios(",", [
        ("Conditioning - 1", ["Temperature", "Step time"], ["°C", "s"], [["25.00", "10"]]),
        flow, down]).encode()
    # RheoCompass TXT: UTF-16 with BOM, tabs, decimal commas, n.a. rows
    out["flow_sf32_rheocompass.txt"] = b"\xff\xfe" + _rheocompass(
        g, t, "\t", True, na_rows=(0, 13)).encode("utf-16-le")
    # RheoCompass CSV: UTF-8 with BOM, semicolons, decimal commas, viscosity only (mPa s)
    out["flow_sf32_rheocompass_viscosity.csv"] = b"\xef\xbb\xbf" + _rheocompass(
        g, t, ";", True, viscosity_only=True).encode()

    # one fault each
    rows = _flow_rows(g, t)
    trunc = _trios("\t", [("Flow sweep - 1", _FLOW_NAMES, _FLOW_UNITS, rows)])
    out["bad_trios_truncated.txt"] = trunc[: trunc.rindex("\t" + rows[-1][1])].encode()
    out["bad_trios_no_units.txt"] = _trios("\t", [
        ("Flow sweep - 1", _FLOW_NAMES, _FLOW_UNITS, rows)]).replace(
        "\t".join(_FLOW_UNITS) + "\r\n", "").encode()
    out["bad_trios_unknown_unit.txt"] = _trios("\t", [
        ("Flow sweep - 1", _FLOW_NAMES, ["psi", *_FLOW_UNITS[1:]], rows)]).encode()
    out["bad_trios_empty_step.txt"] = _trios("\t", [
        ("Flow sweep - 1", _FLOW_NAMES, _FLOW_UNITS, []), _OSC]).encode()
    out["bad_rheocompass_truncated.txt"] = _rheocompass(
        g, t, "\t", True, declared=len(g) + 5).encode()
    out["bad_rheocompass_no_units.csv"] = _rheocompass(g, t, ";", True, units=False).encode()
    out["bad_rheocompass_non_numeric.txt"] = _rheocompass(
        g, t, "\t", True, non_numeric=7).encode()
    return out


def main(folder: str | Path | None = None) -> list[Path]:
    folder = Path(folder) if folder is not None else Path(__file__).parent
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, data in fixtures().items():
        (folder / name).write_bytes(data)
        written.append(folder / name)
    return written


if __name__ == "__main__":
    for p in main(sys.argv[1] if len(sys.argv) > 1 else None):
        print(p)
