"""``python -m jaxwear.fit``: outputs, JSON keys, output folders, and every bad-input case."""

import hashlib
import json
import subprocess
import sys

import pytest

from jaxwear._calibration.data import FIG_B9, data_dir
from jaxwear.fit import main

FLOW = (data_dir() / "flow_curve_sf32.csv").read_text()
SCRATCH = (data_dir() / "scratch_co6102.csv").read_text()


def _files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*"))


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_rheology_hb_default_output_folder(tmp_path, capsys):
    inp = tmp_path / "curve.csv"
    inp.write_text(FLOW)
    before = _digest(inp)
    assert main(["rheology", str(inp)]) == 0
    out = tmp_path / "curve_fit"
    data = json.loads((out / "fit.json").read_text())
    assert set(data) >= {"model", "params", "stderr", "r2", "aic"}
    assert data["model"] == "hb" and set(data["params"]) == {"tau_y", "C", "n"}
    assert data["r2"] >= 0.99
    assert (out / "fit.png").stat().st_size > 1000
    assert _digest(inp) == before  # input untouched
    table = capsys.readouterr().out
    assert "tau_y" in table and "R^2" in table
    # a second run never overwrites: it picks a fresh folder
    assert main(["rheology", str(inp)]) == 0
    assert (tmp_path / "curve_fit_2" / "fit.json").exists()
    assert json.loads((out / "fit.json").read_text()) == data


def test_rheology_all_models_and_out_dir(tmp_path):
    inp = tmp_path / "curve.csv"
    # an extra column is ignored
    lines = FLOW.splitlines()
    inp.write_text("\n".join([lines[0] + ",note"] + [ln + ",x" for ln in lines[1:]]) + "\n")
    out = tmp_path / "res"
    assert main(["rheology", str(inp), "--model", "all", "--out", str(out)]) == 0
    data = json.loads((out / "fit.json").read_text())
    assert data["model"] == "all"
    assert [e["model"] for e in data["models"]] == ["hb", "bingham", "power", "hbp"]
    assert data["best_by_aic"] == "hb"
    assert set(data["models"][1]["params"]) == {"tau_y", "eta0"}


def test_scratch_from_depth_and_from_hardness(tmp_path):
    inp = tmp_path / "s.csv"
    inp.write_text(SCRATCH)
    assert main(["scratch", str(inp), "--load", "10", "--radius", "100e-6"]) == 0
    data = json.loads((tmp_path / "s_fit" / "fit.json").read_text())
    assert data["source_column"] == "residual_depth"
    assert set(data["params"]) == {"H_star", "delta_H", "kappa"}
    for k in ("H_star", "delta_H", "kappa"):
        assert abs(data["params"][k] - FIG_B9[k]) <= 3 * data["stderr"][k]
    # only the hardness column: same fit (the shipped columns are the same measurement)
    rows = [ln.split(",") for ln in SCRATCH.splitlines()]
    inp2 = tmp_path / "h.csv"
    inp2.write_text("\n".join(f"{r[0]},{r[2]}" for r in rows) + "\n")
    assert main(["scratch", str(inp2), "--load", "10", "--radius", "100e-6"]) == 0
    data2 = json.loads((tmp_path / "h_fit" / "fit.json").read_text())
    assert data2["source_column"] == "scratch_hardness"
    for k in data["params"]:
        assert data2["params"][k] == pytest.approx(data["params"][k], rel=1e-6)


BAD_RHEOLOGY = {
    "missing column": ("shear_rate,stress\n1,2\n2,3\n3,4\n4,5\n", "missing column 'shear_stress'"),
    "non-positive": ("shear_rate,shear_stress\n1,2\n2,-3\n3,4\n4,5\n", "non-positive"),
    "zero rate": ("shear_rate,shear_stress\n0,2\n2,3\n3,4\n4,5\n", "non-positive"),
    "nan": ("shear_rate,shear_stress\n1,2\n2,nan\n3,4\n4,5\n", "non-finite"),
    "inf": ("shear_rate,shear_stress\n1,2\ninf,3\n3,4\n4,5\n", "non-finite"),
    "too few": ("shear_rate,shear_stress\n1,2\n2,3\n", "fewer than the 3 parameters"),
    "unparseable": ("shear_rate,shear_stress\n1,2\n2,abc\n3,4\n4,5\n", "cannot parse 'abc'"),
    "empty value": ("shear_rate,shear_stress\n1,2\n2,\n3,4\n4,5\n", "empty value"),
    "empty file": ("", "file is empty"),
    "header only": ("shear_rate,shear_stress\n", "no data rows"),
}


@pytest.mark.parametrize("case", list(BAD_RHEOLOGY))
def test_bad_rheology_file(tmp_path, capsys, case):
    text, words = BAD_RHEOLOGY[case]
    inp = tmp_path / "bad.csv"
    inp.write_text(text)
    before = _files(tmp_path)
    assert main(["rheology", str(inp)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert _files(tmp_path) == before  # nothing written


def test_hbp_needs_four_points(tmp_path, capsys):
    inp = tmp_path / "bad.csv"
    inp.write_text("shear_rate,shear_stress\n1,2\n2,3\n3,4\n")
    assert main(["rheology", str(inp), "--model", "hbp"]) == 2
    assert "fewer than the 4 parameters" in capsys.readouterr().err


def test_missing_file(tmp_path, capsys):
    assert main(["rheology", str(tmp_path / "nope.csv")]) == 2
    assert "no such file" in capsys.readouterr().err


BAD_SCRATCH = {
    "missing column": ("pass,depth\n1,1e-6\n2,2e-6\n3,3e-6\n4,4e-6\n", "missing column 'residual_depth' or"),
    "missing pass": ("n,residual_depth\n1,1e-6\n", "missing column 'pass'"),
    "deeper than tip": ("pass,residual_depth\n1,1e-6\n2,2e-4\n3,3e-6\n4,4e-6\n", "not below the tip radius"),
    "non-positive": ("pass,scratch_hardness\n1,1e9\n2,-2e9\n3,3e9\n4,4e9\n", "non-positive"),
    "nan": ("pass,scratch_hardness\n1,1e9\n2,nan\n3,3e9\n4,4e9\n", "non-finite"),
    "too few": ("pass,scratch_hardness\n1,9e9\n2,8e9\n3,7e9\n", "fewer than the 3 parameters"),
    "fractional pass": ("pass,scratch_hardness\n1,9e9\n2.5,8e9\n3,7e9\n4,6e9\n", "whole pass numbers"),
    "unparseable": ("pass,scratch_hardness\n1,9e9\n2,x\n3,7e9\n4,6e9\n", "cannot parse 'x'"),
    "empty file": ("", "file is empty"),
}


@pytest.mark.parametrize("case", list(BAD_SCRATCH))
def test_bad_scratch_file(tmp_path, capsys, case):
    text, words = BAD_SCRATCH[case]
    inp = tmp_path / "bad.csv"
    inp.write_text(text)
    before = _files(tmp_path)
    assert main(["scratch", str(inp), "--load", "10", "--radius", "1e-4"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert _files(tmp_path) == before


@pytest.mark.parametrize("opt", [["--load", "-1", "--radius", "1e-4"], ["--load", "10", "--radius", "abc"]])
def test_bad_options_exit_2(tmp_path, opt):
    inp = tmp_path / "s.csv"
    inp.write_text(SCRATCH)
    with pytest.raises(SystemExit) as exc:
        main(["scratch", str(inp), *opt])
    assert exc.value.code == 2
    assert _files(tmp_path) == [inp.relative_to(tmp_path)]


def test_out_must_not_be_a_file(tmp_path, capsys):
    inp = tmp_path / "c.csv"
    inp.write_text(FLOW)
    assert main(["rheology", str(inp), "--out", str(inp)]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert inp.read_text() == FLOW


@pytest.mark.parametrize(
    "cmd, words",
    [
        (["rheology", "--help"], ("1/s", "Pa s^n", "[s]", "Pa", "log(model)")),
        (["scratch", "--help"], ("N (thesis: 10)", "m (thesis: 100e-6)", "pass 1")),
    ],
)
def test_subcommand_help_documents_units(capsys, cmd, words):
    with pytest.raises(SystemExit) as exc:
        main(cmd)
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for w in words:
        assert w in out


def test_module_entry_point_help_and_error(tmp_path):
    # the real command line: --help documents the columns and units; a bad file exits 2.
    run = [sys.executable, "-m", "jaxwear.fit"]
    top = subprocess.run([*run, "--help"], capture_output=True, text=True, check=True).stdout
    assert "residual_depth (m)" in top and "scratch_hardness (Pa)" in top and "shear_rate (1/s)" in top
    bad = tmp_path / "bad.csv"
    bad.write_text("shear_rate\n1\n")
    proc = subprocess.run([*run, "rheology", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "missing column 'shear_stress'" in proc.stderr
