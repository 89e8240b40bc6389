"""The progress bars: quiet off a terminal, counting on one."""

import io

import diffrax as dfx

from jaxwear._progress import is_terminal, progress_bar, wear_progress_meter


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_quiet_when_not_a_terminal():
    out = io.StringIO()
    assert not is_terminal(out)
    with progress_bar(5, "work", stream=out) as bar:
        bar.update(5)
    assert out.getvalue() == ""
    assert isinstance(wear_progress_meter(enabled=False), dfx.NoProgressMeter)


def test_shows_count_and_time_left_on_a_terminal():
    out = _Tty()
    assert is_terminal(out)
    with progress_bar(4, "film solves", unit="solve", stream=out) as bar:
        bar.update(1)
        bar.update(3)
    text = out.getvalue()
    assert "film solves" in text and "4/4" in text and "solve" in text
    assert isinstance(wear_progress_meter(enabled=True), dfx.TqdmProgressMeter)
