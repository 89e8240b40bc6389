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
    # csv.DictReader keeps the last of two equal names silently: refused
    ("sliding_distance_m,protrusion_um,clearance_um,protrusion_um",
     [(0, 79.2, 79.2, 1), (490, 100.3, 89.0, 2), (980, 121.3, 98.8, 3)],
     "column 'protrusion_um' appears 2 times in the header (columns 2, 4)"),
    # an absurd curve (1 mm of protrusion over 980 m) once ran the fit for > 20 min: refused
    # before any transient, the diamond would be pulled out (187.5 - 79.2 = 108.3 um)
    (None, [(0, 79.2, 79.2), (490, 579.2, 89.0), (980, 1079.2, 98.8)],
     "more than the 108.3 um that expose half of the Tab. B-4 diamond"),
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


@pytest.mark.slow  # compiles the transient's reverse-mode Jacobian
def test_a_transient_that_fails_at_the_start_is_reported_by_its_cause():
    # Archard at k_w = 1e-6 1/Pa wears ~1 mm in the first seconds: the diamond is exposed
    # beyond max_protrusion at once; the fit says so (parameters and cause) instead of JAX's
    # "Above is the stack outside of JIT"
    import jaxwear as jw
    from jaxwear._macro.wear.calibration import WearFitError, fit_wear_law

    half = 6 * 187.5e-6
    grid = jw.Grid.graded(-half, half, -half, half, h_min=8e-6, growth=1.4, h_max=half / 5,
                          multiple=8)
    pr = jw.ReynoldsProblem(grid, jw.thesis_gap(), jw.Newtonian(0.0163), 0.0, 2.67)
    with pytest.raises(WearFitError, match=r"k_w = 1e-06 \(SI\): the matrix receded beyond "
                                           "max_protrusion"):
        fit_wear_law(pr, jw.ArchardWearLaw(1e-6), 0.043e-6, 0.020e-6, sigma_pwr=3e-9,
                     sigma_cwr=2e-9, names=("k_w",))
