"""The main job's wear section (--quick): it runs end to end and writes summary.json."""

import json

import pytest

from jaxwear import report


@pytest.mark.slow  # compile-bound (20-100 s); runs in CI's slow suite
def test_wear_section_writes_the_summary(tmp_path):
    out = tmp_path / "r"
    md = report.build_report(out, quick=True, sections=["wear"])
    s = json.loads((out / "results" / "core_drill" / "summary.json").read_text())
    for key in ("PWR_um_per_m", "CWR_um_per_m", "PWR_over_CWR", "peak_pressure_Pa", "grid",
                "domain_m", "attack_angle_law", "wall_time_s"):
        assert key in s
    assert s["attack_angle_law"] == "consistent"
    assert s["domain_m"] == pytest.approx([-1.5e-3, 1.5e-3, -1.5e-3, 1.5e-3], rel=1e-12)
    assert s["PWR_over_CWR"] == pytest.approx(s["PWR_um_per_m"] / s["CWR_um_per_m"], rel=1e-12)
    runs = s["runs"]
    c, p = runs["consistent/NoCavitation"], runs["printed/NoCavitation"]
    # the printed B.38 saturates above 713 Pa (k_w = 1/H*), the consistent one above 134 kPa:
    # the printed reading wears faster everywhere, by an order of magnitude on this case
    assert p["saturation_pressure_Pa"] == pytest.approx(713.2, rel=1e-3)
    assert c["saturated_fraction_t0"] == 0.0 < p["saturated_fraction_t0"]
    assert p["PWR_um_per_m"] > 5 * c["PWR_um_per_m"] > 0
    # the crater in front of the diamond wears faster than the clearance, for both readings,
    # and its bottom lies deeper than the centre line's deepest point (which crosses its flank)
    assert s["protrusion_measure"] == "crater"
    for r in (c, p):
        assert r["PWR_over_CWR"] > 1
        assert r["PWR_um_per_m"] > r["PWR_centre_line_um_per_m"] > 0
        # the centre-line reading never decreases (to rounding: 1e-9 um)
        line = r["h_p_centre_line_um"]
        assert all(b >= a - 1e-9 for a, b in zip(line, line[1:], strict=False))
        # the crater's bottom is off the centre line, upstream, within one diamond length
        x, y = r["crater_bottom_367s_m"]
        assert -2 * 187.5e-6 <= x < 0 and abs(y) > 0
    text = md.read_text()
    assert "Tab. B-10" in text
    for fig in ("wear_maps.png", "wear_heights.png"):
        assert (out / "figures" / fig).stat().st_size > 10_000
