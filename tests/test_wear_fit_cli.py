"""``python -m jaxwear.fit wear``: bad input is one line, exit 2, nothing written; a fit that
does not converge is one line, exit 1, nothing written (slow: it compiles the transient and its
Jacobian)."""

import pytest

from jaxwear import fit


def _csv(path, rows, header="sliding_distance_m,protrusion_um,clearance_um"):
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


@pytest.mark.parametrize("header, rows, message", [
    ("sliding_distance_m,protrusion_um", [(0, 79.2), (490, 100.3), (980, 121.3)],
     "missing column 'clearance_um'"),
    (None, [(0, 79.2, 79.2), (490, 100.3, 89.0), (490, 121.3, 98.8)], "strictly increasing"),
    (None, [(0, 79.2, 79.2), (980, 121.3, 98.8)], "at least 3"),
    (None, [(0, 79.2, 79.2), (490, 79.2, 89.0), (980, 79.2, 98.8)], "does not grow"),
    (None, [(0, 79.2, 79.2), (490, "nan", 89.0), (980, 121.3, 98.8)], "non-finite"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, header, rows,
                                                           message):
    f = _csv(tmp_path / "wear.csv", rows, *(() if header is None else (header,)))
    assert fit.main(["wear", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err and message in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wear.csv"]


@pytest.mark.slow
def test_wear_fit_to_tab_b10_is_reported_as_not_converged(tmp_path, capsys):
    # Tab. B-10's rates from h_c0 - delta_D = 79.2 um, with +-0.3 um scatter. On the command's
    # coarse film the printed law cannot give PWR 0.043 and CWR 0.020 um/m at once (measured:
    # H* runs to 0.5 GPa with PWR still 2.3 sigma low after 20 iterations), so the fit must
    # say so: one line, exit 1, nothing written
    f = _csv(tmp_path / "s1d2.csv", [(0, 79.2, 79.2), (327, 93.5, 85.9), (653, 107.5, 92.0),
                                     (980, 121.6, 98.6)])
    code = fit.main(["wear", str(f), "--reading", "printed", "--max-steps", "20",
                     "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 1 and err.startswith("error:") and "\n" not in err and "converge" in err
    assert not (tmp_path / "o").exists()
