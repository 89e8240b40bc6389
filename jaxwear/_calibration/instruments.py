"""Rheometer exports as they come: a flow curve (shear rate, shear stress) in SI, with where it
came from.

:func:`read_flow_curve` detects the layout of a file and reads one flow step of it:

- **plain CSV**: a header row with ``shear_rate`` (1/s) and ``shear_stress`` (Pa), SI values;
- **TA Instruments TRIOS text** ("export to LIMS"/text, tab separated) and **TRIOS CSV**: a
  key–value header, then ``[step]`` blocks, each a name line (``Flow sweep - 3``), a
  column-name row, a units row and the data, up to a blank line;
- **Anton Paar RheoCompass** CSV/TXT: metadata lines (``Project:``, ``Test:``, ``Result:``),
  then per interval an ``Interval and data points:`` line (interval number, number of points),
  an ``Interval data:`` row of column names (``Point No.``, ``Shear Rate``, ..., ``Status``)
  and a units row in brackets (``[1/s]``, ``[Pa]``); tab, semicolon or comma separated,
  UTF-16, UTF-8 (with or without BOM) or Windows-1252, decimal points or decimal commas;
  ``n.a.`` cells.

A flow step is a step (interval) with a shear-rate column and a stress or viscosity column.
The units row is read and converted (:data:`STRESS_UNITS`, :data:`RATE_UNITS`,
:data:`VISCOSITY_UNITS`); where a step has a viscosity but no stress, the stress is derived as
viscosity x shear rate, and the returned curve says so. Bad input raises :class:`ExportError`
with one line naming the file, the line and the column; nothing is guessed: an unknown unit, a
missing units row, a truncated block, a non-numeric cell or an ambiguous step is an error.
Rows whose shear rate or stress (viscosity) is ``n.a.`` are dropped and listed in
:attr:`FlowCurveExport.dropped_lines`.
"""

from __future__ import annotations

import codecs
import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "ExportError",
    "FlowCurveExport",
    "STRESS_UNITS",
    "RATE_UNITS",
    "VISCOSITY_UNITS",
    "read_text",
    "detect_format",
    "read_flow_curve",
]

PLAIN_CSV = "plain CSV"
TRIOS_TEXT = "TA Instruments TRIOS text export"
TRIOS_CSV = "TA Instruments TRIOS CSV export"
RHEOCOMPASS = "Anton Paar RheoCompass export"

#: Stress units of a units row -> factor to Pa.
STRESS_UNITS = {"Pa": 1.0, "mPa": 1e-3, "kPa": 1e3, "MPa": 1e6}
#: Shear-rate units -> factor to 1/s.
RATE_UNITS = {"1/s": 1.0, "1/min": 1.0 / 60.0}
#: Viscosity units -> factor to Pa s (written Pa·s, Pa.s or Pa s in the exports).
VISCOSITY_UNITS = {"Pa·s": 1.0, "mPa·s": 1e-3}

# Column names (compared case-insensitively, blanks collapsed): TRIOS writes "Shear rate",
# "Stress" (or "Shear stress"), "Viscosity"; RheoCompass "Shear Rate", "Shear Stress",
# "Viscosity" (German and French installations: the names below).
_RATE_NAMES = ("shear rate", "scherrate", "gradient de cisaillement")
_STRESS_NAMES = ("shear stress", "stress", "schubspannung", "contrainte de cisaillement")
_VISCOSITY_NAMES = ("viscosity", "viskosität", "viscosité")
_NA = {"n.a.", "n.a", "na", "n/a", "--"}


class ExportError(ValueError):
    """A file that cannot be read as a flow curve; the message is one line naming the file
    (and the line and column where there is one)."""


@dataclass(frozen=True)
class FlowCurveExport:
    """One flow curve read from a file, in SI, and where it came from.

    - `shear_rate`: 1/s; `shear_stress`: Pa (both > 0, finite);
    - `format`: the detected layout (e.g. ``"Anton Paar RheoCompass export"``);
    - `step`, `step_index`: the step's (interval's) name and its 1-based position among the
      file's steps (None for a plain CSV);
    - `lines`: first and last file line (1-based) of the data read;
    - `rate_column`, `stress_column`: (name, unit) as written in the file;
    - `stress_source`: ``"column"`` or ``"viscosity x shear rate"`` (derived);
    - `dropped_lines`: lines skipped because the rate or the stress (viscosity) is ``n.a.``;
    - `encoding`, `separator`, `decimal`: how the text was read;
    - `steps`: the names of all the file's steps (intervals), in file order.
    """

    shear_rate: np.ndarray
    shear_stress: np.ndarray
    format: str
    path: str
    step: str | None = None
    step_index: int | None = None
    lines: tuple[int, int] = (0, 0)
    rate_column: tuple[str, str] = ("shear_rate", "1/s")
    stress_column: tuple[str, str] = ("shear_stress", "Pa")
    stress_source: str = "column"
    dropped_lines: tuple[int, ...] = ()
    encoding: str = "utf-8"
    separator: str = ","
    decimal: str = "."
    steps: tuple[str, ...] = ()

    def describe(self) -> str:
        """One line for the command line's output."""
        kind = "interval" if self.format == RHEOCOMPASS else "step"
        where = "" if self.step is None else f", {kind} {self.step_index} {self.step!r}"
        txt = (f"read {self.path}: {self.format}{where}, {self.shear_rate.size} points "
               f"(lines {self.lines[0]}-{self.lines[1]}); shear rate from "
               f"{self.rate_column[0]!r} [{self.rate_column[1]}]")
        if self.stress_source == "column":
            txt += f", shear stress from {self.stress_column[0]!r} [{self.stress_column[1]}]"
        else:
            txt += (f", shear stress derived as viscosity {self.stress_column[0]!r} "
                    f"[{self.stress_column[1]}] x shear rate (no stress column)")
        if self.dropped_lines:
            txt += (f"; {len(self.dropped_lines)} rows with n.a. dropped (lines "
                    f"{', '.join(map(str, self.dropped_lines))})")
        return txt

    def provenance(self) -> dict:
        """The same, as JSON-ready data (for ``fit.json``)."""
        return {
            "format": self.format,
            "step": self.step,
            "step_index": self.step_index,
            "lines": list(self.lines),
            "shear_rate_column": {"name": self.rate_column[0], "unit": self.rate_column[1]},
            "stress_column": {"name": self.stress_column[0], "unit": self.stress_column[1]},
            "stress_source": self.stress_source,
            "dropped_lines": list(self.dropped_lines),
            "encoding": self.encoding,
            "separator": self.separator,
            "decimal": self.decimal,
        }


# ----------------------------------------------------------------------------------------------
# Text, layout, cells
# ----------------------------------------------------------------------------------------------


def read_text(path: Path) -> tuple[str, str]:
    """The text of `path` and the encoding it was read with: UTF-16 (by its byte-order mark,
    or by the zero bytes of ASCII text without one), UTF-8 with or without BOM; an Anton Paar
    export that is not UTF-8 is read as Windows-1252 (its ``·`` in ``[Pa·s]``)."""
    path = Path(path)
    if not path.exists():
        raise ExportError(f"{path}: no such file")
    if not path.is_file():
        raise ExportError(f"{path}: not a regular file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ExportError(f"{path}: cannot read as text ({exc.__class__.__name__})") from None
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        encoding = "utf-16"
    elif len(raw) >= 4 and raw[1] == 0 and raw[3] == 0 and raw[0] != 0:
        encoding = "utf-16-le"
    elif len(raw) >= 4 and raw[0] == 0 and raw[2] == 0 and raw[1] != 0:
        encoding = "utf-16-be"
    elif raw.startswith(codecs.BOM_UTF8):
        encoding = "utf-8-sig"
    else:
        encoding = "utf-8"
    try:
        text = raw.decode(encoding)
    except UnicodeError as exc:
        # Windows-1252 only for what is an Anton Paar export in it (never a plain CSV)
        try:
            alt = raw.decode("cp1252") if encoding == "utf-8" else ""
        except UnicodeError:
            alt = ""
        if "Interval data:" not in alt:
            raise ExportError(f"{path}: cannot read as text ({exc.__class__.__name__})") from None
        text, encoding = alt, "cp1252"
    if encoding == "utf-16" or encoding.startswith("utf-16"):
        text = text.lstrip("\ufeff")
    if not text.strip():
        raise ExportError(f"{path}: file is empty")
    return text, encoding


def detect_format(text: str) -> str:
    """The layout of `text`: one of ``"plain CSV"``, ``"TA Instruments TRIOS text export"``,
    ``"TA Instruments TRIOS CSV export"``, ``"Anton Paar RheoCompass export"``."""
    lines = text.splitlines()
    if any(ln.strip().startswith(("Interval data:", "Interval and data points:"))
           for ln in lines):
        return RHEOCOMPASS
    if lines[0].startswith("Filename") or any(ln.strip() == "[step]" for ln in lines):
        return TRIOS_CSV if _trios_separator(lines) == "," else TRIOS_TEXT
    return PLAIN_CSV


def _trios_separator(lines: list[str]) -> str:
    """The character after ``Filename`` on the first line; else the column-name row's."""
    ch = lines[0][len("Filename"):][:1] if lines[0].startswith("Filename") else ""
    if ch in ("\t", ",", ";"):
        return ch
    i = next((i for i, ln in enumerate(lines) if ln.strip() == "[step]"), None)
    names = lines[i + 2] if i is not None and i + 2 < len(lines) else ""
    return "\t" if "\t" in names else ("," if "," in names else "\t")


def _norm(name: str) -> str:
    return " ".join(name.split()).casefold()


def _unit(text: str) -> str:
    """A units-row cell as a key of the unit tables: brackets off, Pa.s / Pa s / Pa*s -> Pa·s,
    s^-1 / s-1 / s⁻¹ -> 1/s."""
    u = text.strip()
    if u.startswith("[") and u.endswith("]"):
        u = u[1:-1].strip()
    u = re.sub(r"Pa\s*[.*·⋅ ]\s*s$", "Pa·s", u)
    u = re.sub(r"^(1/s|s\^?-1|s⁻¹)$", "1/s", u)
    u = re.sub(r"^(1/min|min\^?-1|min⁻¹)$", "1/min", u)
    return u


def _is_number(cell: str, decimal_comma: bool) -> bool:
    c = cell.strip()
    if decimal_comma:
        c = c.replace(",", ".")
    try:
        float(c)
    except ValueError:
        return False
    return True


def _value(path, line, column, raw, unit, *, positive=True, decimal_comma=False) -> float:
    """One cell as a finite float (> 0 if `positive`), or an :class:`ExportError` naming the
    file, line and column. With `decimal_comma`, ``1,5`` reads 1.5 and a ``.`` is refused (a
    thousands separator is not read)."""
    raw = "" if raw is None else raw.strip()
    where = f"{path}: line {line}, column {column!r}"
    if raw == "":
        raise ExportError(f"{where}: empty value")
    text = raw
    if decimal_comma:
        if "." in raw:
            raise ExportError(f"{where}: cannot parse {raw!r} as a number (the file writes "
                              "decimal commas; a '.' as a thousands separator is not read)")
        text = raw.replace(",", ".")
    try:
        v = float(text)
    except ValueError:
        raise ExportError(f"{where}: cannot parse {raw!r} as a number") from None
    if not math.isfinite(v):
        raise ExportError(f"{where}: non-finite value {raw!r} ({unit})")
    if positive and v <= 0:
        raise ExportError(f"{where}: non-positive value {raw} {unit} (must be > 0)")
    return v


# ----------------------------------------------------------------------------------------------
# Steps of the instrument layouts
# ----------------------------------------------------------------------------------------------


@dataclass
class _Step:
    name: str
    line: int  # line of the step's first line (TRIOS: "[step]"; RheoCompass: names row)
    names: list[str]
    names_line: int
    units: list[str]
    units_line: int
    rows: list[tuple[int, list[str]]]
    declared: int | None = None  # RheoCompass: points the interval declares

    def find(self, candidates) -> int | None:
        normed = [_norm(n) for n in self.names]
        for c in candidates:
            if c in normed:
                return normed.index(c)
        return None

    @property
    def is_flow(self) -> bool:
        return self.find(_RATE_NAMES) is not None and (
            self.find(_STRESS_NAMES) is not None or self.find(_VISCOSITY_NAMES) is not None)


def _split(lines: list[str], sep: str) -> list[list[str]]:
    return [next(csv.reader([ln], delimiter=sep)) if ln else [] for ln in lines]


def _blank(cells: list[str]) -> bool:
    return all(not c.strip() for c in cells)


def _units_row(path, step_label, cells, line, decimal_comma, *, bracketed):
    """Check that `cells` is a units row (not data, and in brackets for RheoCompass)."""
    if cells and not _blank(cells):
        filled = [c.strip() for c in cells if c.strip()]
        if all(_is_number(c, decimal_comma) for c in filled):
            raise ExportError(f"{path}: line {line}: {step_label}: units row missing below the "
                              "column names (found numbers)")
        if bracketed and not all(c.startswith("[") and c.endswith("]") for c in filled):
            raise ExportError(f"{path}: line {line}: {step_label}: units row missing below the "
                              "column names (expected units in brackets, e.g. [1/s] [Pa])")
        return
    raise ExportError(f"{path}: line {line}: {step_label}: units row missing below the column "
                      "names")


def _trios_steps(path, lines, sep, decimal_comma) -> list[_Step]:
    cells = _split(lines, sep)
    starts = [i for i, ln in enumerate(lines) if ln.strip() == "[step]"]
    if not starts:
        raise ExportError(f"{path}: a TRIOS export without a [step] block (no data)")
    steps = []
    for k, i in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(lines)
        block = list(range(i + 1, end))
        label = f"[step] at line {i + 1}"
        if len(block) < 2 or _blank(cells[block[0]]) or _blank(cells[block[1]]):
            raise ExportError(f"{path}: line {i + 1}: {label} is truncated: expected a name "
                              "line and a column-name row below it")
        name = lines[block[0]].strip().strip(sep).strip()
        names = [c.strip() for c in cells[block[1]]]
        if len(block) < 3:
            raise ExportError(f"{path}: line {block[1] + 2}: step {name!r}: units row missing "
                              "below the column names (the file ends)")
        _units_row(path, f"step {name!r}", cells[block[2]], block[2] + 1, decimal_comma,
                   bracketed=False)
        units = [c.strip() for c in cells[block[2]]]
        rows = []
        for j in block[3:]:
            if _blank(cells[j]):
                break
            rows.append((j + 1, cells[j]))
        steps.append(_Step(name, i + 1, names, block[1] + 1, units, block[2] + 1, rows))
    return steps


_AP_MARKERS = ("Interval and data points:", "Interval data:", "Project:", "Test:", "Result:")


def _rheocompass_steps(path, lines, sep, decimal_comma) -> list[_Step]:
    cells = _split(lines, sep)
    steps, result, declared, i = [], None, None, 0
    while i < len(lines):
        first = cells[i][0].strip() if cells[i] else ""
        if first == "Result:":
            result = next((c.strip() for c in cells[i][1:] if c.strip()), None)
        elif first == "Interval and data points:":
            nums = [c.strip() for c in cells[i][1:] if c.strip()]
            try:
                declared = (int(nums[0]), int(nums[1])) if len(nums) >= 2 else None
            except ValueError:
                raise ExportError(f"{path}: line {i + 1}: 'Interval and data points:' is "
                                  f"followed by {nums[:2]!r}, not the interval number and its "
                                  "number of points") from None
        elif first == "Interval data:":
            number = declared[0] if declared else len(steps) + 1
            name = f"{result}: interval {number}" if result else f"interval {number}"
            names = [c.strip() for c in cells[i]]
            j = i + 1
            # rows between the names and the units: continuation of the names, blank cells
            while j < len(lines) and _blank(cells[j]):
                j += 1
            if j >= len(lines) or (cells[j][0].strip() in _AP_MARKERS):
                raise ExportError(f"{path}: line {j + 1}: interval {name!r}: units row missing "
                                  "below the column names")
            _units_row(path, f"interval {name!r}", cells[j], j + 1, decimal_comma,
                       bracketed=True)
            units = [c.strip() for c in cells[j]]
            units_line = j + 1
            rows = []
            j += 1
            while j < len(lines):
                c0 = cells[j][0].strip() if cells[j] else ""
                if not cells[j] or _blank(cells[j]) or c0 in _AP_MARKERS:
                    break
                rows.append((j + 1, cells[j]))
                j += 1
            step = _Step(name, i + 1, names, i + 1, units, units_line, rows,
                         declared[1] if declared else None)
            if step.declared is not None and step.declared != len(rows):
                raise ExportError(
                    f"{path}: line {i + 1}: interval {name!r} declares {step.declared} data "
                    f"points, found {len(rows)} (lines {units_line + 1}-{units_line + len(rows)}"
                    "; truncated or edited block?)")
            steps.append(step)
            declared = None
            i = j
            continue
        i += 1
    if not steps:
        raise ExportError(f"{path}: an Anton Paar export without an 'Interval data:' block "
                          "(no data)")
    return steps


def _choose(path, steps: list[_Step], step: str | int | None, fmt: str) -> tuple[int, _Step]:
    kind = "interval" if fmt == RHEOCOMPASS else "step"

    def listing(idx):
        return ", ".join(f"{k} {steps[k - 1].name!r}" for k in idx)

    if step is not None:
        text = str(step).strip()
        if re.fullmatch(r"\d+", text):
            k = int(text)
            if not 1 <= k <= len(steps):
                raise ExportError(f"{path}: --step {text}: the file has {len(steps)} {kind}s "
                                  f"(1-{len(steps)}): {listing(range(1, len(steps) + 1))}")
        else:
            hits = [k for k, s in enumerate(steps, 1) if _norm(s.name) == _norm(text)]
            if not hits:
                raise ExportError(f"{path}: --step {text!r}: no {kind} of that name; the file "
                                  f"has: {listing(range(1, len(steps) + 1))}")
            if len(hits) > 1:
                raise ExportError(f"{path}: --step {text!r}: {len(hits)} {kind}s of that name "
                                  f"({listing(hits)}); give the index")
            k = hits[0]
        chosen = steps[k - 1]
        if not chosen.is_flow:
            raise ExportError(
                f"{path}: line {chosen.names_line}: {kind} {k} {chosen.name!r} is not a flow "
                f"{kind}: no shear-rate column with a stress or viscosity column (found: "
                f"{', '.join(n for n in chosen.names if n) or 'none'})")
        return k, chosen
    flow = [k for k, s in enumerate(steps, 1) if s.is_flow]
    if not flow:
        raise ExportError(f"{path}: no flow {kind} (a shear-rate column with a stress or "
                          f"viscosity column) among: {listing(range(1, len(steps) + 1))}")
    if len(flow) > 1:
        raise ExportError(f"{path}: {len(flow)} flow {kind}s: {listing(flow)}; choose one with "
                          "--step NAME|INDEX")
    return flow[0], steps[flow[0] - 1]


def _column_unit(path, s: _Step, j: int, table: dict, what: str) -> tuple[str, float]:
    raw = s.units[j] if j < len(s.units) else ""
    if not raw.strip() or raw.strip() == "[]":
        raise ExportError(f"{path}: line {s.units_line}, column {s.names[j]!r}: no unit in the "
                          f"units row ({what}: one of {', '.join(table)})")
    u = _unit(raw)
    if u not in table:
        raise ExportError(f"{path}: line {s.units_line}, column {s.names[j]!r}: unknown unit "
                          f"{raw.strip()!r} ({what}: one of {', '.join(table)})")
    return u, table[u]


def _read_step(path, fmt, k, s: _Step, decimal_comma, encoding, sep, steps):
    kind = "interval" if fmt == RHEOCOMPASS else "step"
    if not s.rows:
        raise ExportError(f"{path}: line {s.units_line}: {kind} {k} {s.name!r} has no data rows "
                          "below its units row")
    jr = s.find(_RATE_NAMES)
    js = s.find(_STRESS_NAMES)
    derived = js is None
    if derived:
        js = s.find(_VISCOSITY_NAMES)
    ur, fr = _column_unit(path, s, jr, RATE_UNITS, "shear rate")
    us, fs = _column_unit(path, s, js, VISCOSITY_UNITS if derived else STRESS_UNITS,
                          "viscosity" if derived else "stress")
    g, t, kept, dropped = [], [], [], []
    for line, cells in s.rows:
        need = max(jr, js)
        if len(cells) <= need:
            n = len(cells)
            raise ExportError(f"{path}: line {line}: {n} cell{'s' * (n != 1)} where the column "
                              f"names (line {s.names_line}) have {len(s.names)}; column "
                              f"{s.names[need]!r} missing (truncated row?)")
        if cells[jr].strip().lower() in _NA or cells[js].strip().lower() in _NA:
            dropped.append(line)
            continue
        g.append(_value(path, line, s.names[jr], cells[jr], ur, decimal_comma=decimal_comma)
                 * fr)
        t.append(_value(path, line, s.names[js], cells[js], us, decimal_comma=decimal_comma)
                 * fs)
        kept.append(line)
    if not kept:
        raise ExportError(f"{path}: line {s.units_line}: {kind} {k} {s.name!r}: every row is "
                          "n.a. in its shear rate or stress; no data")
    g, t = np.asarray(g, float), np.asarray(t, float)
    if derived:
        t = t * g
    return FlowCurveExport(
        shear_rate=g, shear_stress=t, format=fmt, path=str(path), step=s.name, step_index=k,
        lines=(kept[0], kept[-1]), rate_column=(s.names[jr], ur),
        stress_column=(s.names[js], us),
        stress_source="viscosity x shear rate" if derived else "column",
        dropped_lines=tuple(dropped), encoding=encoding, separator=sep,
        decimal="," if decimal_comma else ".", steps=tuple(x.name for x in steps))


def _separator(fmt: str, lines: list[str]) -> str:
    if fmt != RHEOCOMPASS:
        return _trios_separator(lines)
    ln = next(x.strip() for x in lines if x.strip().startswith("Interval data:"))
    ch = ln[len("Interval data:"):][:1]
    return ch if ch in ("\t", ";", ",") else "\t"


_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d*([eE][+-]?\d+)?$")


def _decimal_comma(sep: str, lines: list[str]) -> bool:
    """Decimal commas: never with a comma separator; else if any cell reads like ``1,5``."""
    if sep == ",":
        return False
    return any(_DECIMAL_COMMA.match(c.strip()) for ln in lines for c in ln.split(sep))


def _plain_csv(path, text, encoding) -> FlowCurveExport:
    reader = csv.DictReader(text.splitlines())
    header = [h.strip() for h in (reader.fieldnames or [])]
    reader.fieldnames = header
    rows = list(reader)
    if not rows:
        raise ExportError(f"{path}: no data rows below the header")
    cols = {}
    for name, unit in (("shear_rate", "1/s"), ("shear_stress", "Pa")):
        if name not in header:
            raise ExportError(f"{path}: missing column {name!r} (found: "
                              f"{', '.join(header) or 'none'})")
        cols[name] = np.asarray([_value(path, i, name, row.get(name), unit)
                                 for i, row in enumerate(rows, start=2)], float)
    return FlowCurveExport(shear_rate=cols["shear_rate"], shear_stress=cols["shear_stress"],
                           format=PLAIN_CSV, path=str(path), lines=(2, len(rows) + 1),
                           encoding=encoding)


def read_flow_curve(path: str | Path, step: str | int | None = None) -> FlowCurveExport:
    """Read a flow curve from a rheometer export or a plain CSV (layout detected).

    **Arguments:** `path`: the file; `step`: the step (TRIOS) or interval (RheoCompass) to
    read, by its name or its 1-based index among the file's steps (default: the only flow step;
    a file with several lists them in the error). Not allowed for a plain CSV.

    **Returns:** :class:`FlowCurveExport` (shear rate in 1/s, shear stress in Pa).

    **Raises:** :class:`ExportError` (one line: file, line, column) on bad input.
    """
    path = Path(path)
    text, encoding = read_text(path)
    fmt = detect_format(text)
    if fmt == PLAIN_CSV:
        if step is not None:
            raise ExportError(f"{path}: --step {step}: a plain CSV holds one curve (columns "
                              "shear_rate, shear_stress); --step is for instrument exports")
        return _plain_csv(path, text, encoding)
    lines = text.splitlines()
    sep = _separator(fmt, lines)
    comma = _decimal_comma(sep, lines)
    steps = (_rheocompass_steps if fmt == RHEOCOMPASS else _trios_steps)(path, lines, sep,
                                                                          comma)
    k, s = _choose(path, steps, step, fmt)
    return _read_step(path, fmt, k, s, comma, encoding, sep, steps)
