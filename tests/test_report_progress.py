"""The report's progress: a bar over the sections on a terminal (count, time spent, time left),
nothing extra off one; the wear section hands diffrax's meter to its transients."""

import io
import sys

import diffrax as dfx
import pytest

import jaxwear as jw
from jaxwear.report import _run_sections
from jaxwear.report._document import _Report
from jaxwear.report.wear import _section_wear


class _Tty(io.StringIO):
    def isatty(self):
        return True


def _stand_ins(calls):
    # cheap stand-ins for the report's sections: each records that it ran
    def section(name):
        def run(rep):
            calls.append(name)
            rep.md(f"## {name}")
        return run

    return [("first", section("first")), ("second", section("second")),
            ("third", section("third"))]


def test_section_bar_on_a_terminal(tmp_path, capsys):
    calls, tty = [], _Tty()
    rep = _Report(tmp_path)
    timings = _run_sections(rep, _stand_ins(calls), stream=tty)
    assert calls == ["first", "second", "third"] and list(timings) == calls
    assert all(t >= 0 for t in timings.values())
    bar = tty.getvalue()
    # tqdm's bar: label, count over the total, unit, the running section, and the
    # elapsed<remaining time pair
    assert "report" in bar and "3/3" in bar and "section" in bar, bar
    assert "first" in bar and "third" in bar, bar
    assert "00:00<00:00" in bar, bar
    out = capsys.readouterr().out
    assert "[report] first ..." in out and "[report] third: " in out


def test_no_bar_off_a_terminal(tmp_path, capsys):
    calls, plain = [], io.StringIO()
    _run_sections(_Report(tmp_path), _stand_ins(calls), stream=plain)
    assert plain.getvalue() == ""
    # stdout holds the section lines and nothing else
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 6 and all(line.startswith("[report] ") for line in out), out


class _Stop(Exception):
    pass


@pytest.mark.parametrize("terminal, meter", [(True, dfx.TqdmProgressMeter),
                                             (False, dfx.NoProgressMeter)])
def test_wear_section_passes_the_meter(tmp_path, monkeypatch, terminal, meter):
    seen = {}

    def fake_solve_wear(*args, **kwargs):
        seen.update(kwargs)
        raise _Stop

    monkeypatch.setattr(jw, "solve_wear", fake_solve_wear)
    monkeypatch.setattr(sys, "stderr", _Tty() if terminal else io.StringIO())
    with pytest.raises(_Stop):
        _section_wear(_Report(tmp_path))
    assert isinstance(seen["progress_meter"], meter)
