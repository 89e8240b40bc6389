"""The main job: it refuses foreign folders and its sections write what they promise."""

import json

import numpy as np
import pytest

from jaxwear import report


def test_refuses_a_foreign_non_empty_folder(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("a user's file")
    assert report.main(["--out", str(tmp_path)]) == 2
    assert "refusing to write" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]  # nothing written


def test_refuses_a_file_as_output_folder(tmp_path):
    f = tmp_path / "report"
    f.write_text("x")
    with pytest.raises(FileExistsError, match="not a folder"):
        report.build_report(f, sections=["scratch"])


def test_unknown_section_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match="sections"):
        report.build_report(tmp_path / "r", sections=["nope"])
    assert not (tmp_path / "r").exists()


def test_round_trip_calibration_sections(tmp_path):
    """The calibration sections end to end. The flow-curve and scratch checks are round trips
    (the shipped curves are generated from Tab. B-2 and Fig. B-9); eta_N from Tab. B-2's
    parameters and the agreement with scipy on the measured emulsion curves are not."""
    out = tmp_path / "r"
    md = report.build_report(out, quick=True, sections=["rheology", "scratch", "real flow curves"])
    res = json.loads((out / "results.json").read_text())
    # Tab. B-2 parameters give B.30's eta_N = 0.0163 Pa s (printed to 3 digits)
    assert res["rheology"]["eta_N_sf32_thesis_params"] == pytest.approx(0.0163, abs=5e-5)
    # the HB fit of the reconstructed SF 32 % curve returns Tab. B-2 within its noise (2 %)
    hb = res["rheology"]["sf32"]["hb"]["params"]
    assert hb["tau_y"] == pytest.approx(61.01, rel=0.02)
    assert hb["n"] == pytest.approx(0.48, rel=0.03)
    # Fig. B-9 within the reconstruction noise (0.1 % on depth -> ~0.3 % on H*)
    assert res["scratch"]["params"]["H_star"] == pytest.approx(6.39e9, rel=0.01)
    # jaxwear and scipy agree on real data (both converged tightly)
    for entry in res["real_flow_curves"].values():
        assert entry["max_rel_diff"] < 1e-6
    text = md.read_text()
    for fig in ("flow_curves.png", "scratch_hardness.png", "real_flow_curves.png"):
        assert (out / "figures" / fig).stat().st_size > 10_000
        assert f"figures/{fig}" in text
    # a second run may overwrite its own earlier output
    report.build_report(out, quick=True, sections=["scratch"])


@pytest.mark.slow
def test_numerical_scratch_section(tmp_path):
    """Section 8 end to end (about a minute): it re-runs the shipped calibration's first
    scratch, which must give the fit's wear depths (the fit averaged windows of 200-step
    blocks, the report the records of each pass: measured 0.5 nm apart), and the hardening law of
    section 2 gives the experiment's depths (the series it fits is generated from that law)."""
    out = tmp_path / "r"
    md = report.build_report(out, sections=["scratch", "numerical scratch"])
    res = json.loads((out / "results.json").read_text())["numerical_scratch"]
    np.testing.assert_allclose(res["rerun"]["wear_m"], res["fits"][0]["wear_m"], rtol=0.01)
    np.testing.assert_allclose(res["law_wear_m"], res["target_wear_m"], rtol=0.03)
    assert res["seeds"]["p_res_interval"][0] < res["seeds"]["p_res_mean"]
    text = md.read_text()
    for fig in ("numerical_scratch.png", "numerical_scratch_maps.png"):
        assert (out / "figures" / fig).stat().st_size > 10_000
        assert f"figures/{fig}" in text
