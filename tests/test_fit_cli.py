"""``python -m jaxwear.fit``: outputs, JSON keys, output folders, and every bad-input case."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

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


def test_round_trip_scratch_from_depth_and_from_hardness(tmp_path):
    """Round trip through the command line: the shipped series is generated from Fig. B-9's
    law (``generate_scratch_series``), so recovering it checks the fit, not the thesis."""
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
    "missing column": ("pass,depth\n1,1e-6\n2,2e-6\n3,3e-6\n4,4e-6\n",
                       "missing column 'residual_depth' or"),
    "missing pass": ("n,residual_depth\n1,1e-6\n", "missing column 'pass'"),
    "deeper than tip": ("pass,residual_depth\n1,1e-6\n2,2e-4\n3,3e-6\n4,4e-6\n",
                        "not below the tip radius"),
    "non-positive": ("pass,scratch_hardness\n1,1e9\n2,-2e9\n3,3e9\n4,4e9\n", "non-positive"),
    "nan": ("pass,scratch_hardness\n1,1e9\n2,nan\n3,3e9\n4,4e9\n", "non-finite"),
    "too few": ("pass,scratch_hardness\n1,9e9\n2,8e9\n3,7e9\n", "fewer than the 3 parameters"),
    "fractional pass": ("pass,scratch_hardness\n1,9e9\n2.5,8e9\n3,7e9\n4,6e9\n",
                        "whole pass numbers"),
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


@pytest.mark.parametrize(
    "opt, words",
    [
        (["--load", "-1", "--radius", "1e-4"],
         "argument --load: -1 must be a finite number > 0 (N)"),
        (["--load", "10", "--radius", "abc"],
         "argument --radius: cannot parse 'abc' as a number (m)"),
        (["--radius", "1e-4"], "the following arguments are required: --load"),
        (["--load", "10", "--radius", "1e-4", "--max-steps", "0"], "must be a whole number >= 1"),
        (["--load", "10", "--radius", "1e-4", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_bad_options_one_line_exit_2(tmp_path, capsys, opt, words):
    inp = tmp_path / "s.csv"
    inp.write_text(SCRATCH)
    assert main(["scratch", str(inp), *opt]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    # one line, not argparse's usage block; it points to --help (the subcommand's where the
    # subcommand's parser found the error; unknown options are found by the top-level one)
    assert err.count("\n") == 0 and err.startswith("error: ") and words in err, err
    hint = "" if "--bogus" in opt else " scratch"
    assert err.endswith(f"(see python -m jaxwear.fit{hint} --help)"), err
    assert captured.out == ""
    assert _files(tmp_path) == [inp.relative_to(tmp_path)]


@pytest.mark.parametrize(
    "argv, words",
    [
        ([], "the following arguments are required"),
        (["wearx", "a.csv"], "invalid choice: 'wearx'"),
        (["rheology", "a.csv", "--model", "casson"], "argument --model: invalid choice: 'casson'"),
    ],
)
def test_bad_command_line_one_line_exit_2(capsys, argv, words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: ") and words in err, err


def test_input_folder_is_not_a_regular_file(tmp_path, capsys):
    folder = tmp_path / "curve.csv"
    folder.mkdir()
    assert main(["rheology", str(folder)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {folder}: not a regular file"
    assert _files(tmp_path) == [folder.relative_to(tmp_path)]


def test_unreadable_input(tmp_path, capsys):
    # A file that exists but cannot be read. chmod 000 does not stop root (CI runs as root):
    # there, /proc/self/mem is a regular file whose read fails (offset 0 is not mapped).
    if os.geteuid() != 0:
        inp = tmp_path / "locked.csv"
        inp.write_text(FLOW)
        inp.chmod(0)
    elif Path("/proc/self/mem").is_file():
        inp = Path("/proc/self/mem")
    else:
        pytest.skip("running as root without /proc/self/mem: no file that root cannot read")
    before = _files(tmp_path)
    try:
        assert main(["rheology", str(inp)]) == 2
    finally:
        if inp.parent == tmp_path:
            inp.chmod(0o644)
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"error: {inp}: cannot read as text"), err
    assert _files(tmp_path) == before


def test_input_that_is_not_text(tmp_path, capsys):
    inp = tmp_path / "curve.csv"
    inp.write_bytes(b"shear_rate,shear_stress\n1,\xff\xfe\n")  # not UTF-8
    assert main(["rheology", str(inp)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {inp}: cannot read as text (UnicodeDecodeError)"
    assert _files(tmp_path) == [inp.relative_to(tmp_path)]


@pytest.mark.parametrize("name", ["fit.json", "fit.png"])
def test_output_that_would_overwrite_the_input(tmp_path, capsys, name):
    # the input is named like an output file and --out is its own folder
    inp = tmp_path / name
    inp.write_text(FLOW)
    assert main(["rheology", str(inp), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: --out {tmp_path}: would overwrite the input file {inp}"
    assert inp.read_text() == FLOW
    assert _files(tmp_path) == [Path(name)]


@pytest.mark.parametrize(
    "argv",
    [
        ["rheology", "{inp}", "--max-steps", "2"],
        ["scratch", "{scratch}", "--load", "10", "--radius", "100e-6", "--max-steps", "2"],
    ],
    ids=["rheology", "scratch"],
)
def test_fit_that_does_not_converge_exits_1(tmp_path, capsys, argv):
    # Two Levenberg-Marquardt steps from the closed-form start are far from the gradient
    # tolerance (these fits take 10-20 steps): the failure is reported on one line, nothing is
    # written.
    (tmp_path / "curve.csv").write_text(FLOW)
    (tmp_path / "passes.csv").write_text(SCRATCH)
    before = _files(tmp_path)
    argv = [a.format(inp=tmp_path / "curve.csv", scratch=tmp_path / "passes.csv") for a in argv]
    assert main(argv) == 1
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert err.count("\n") == 0, err
    assert err.startswith(f"error: {argv[1]}: least-squares fit did not converge: "), err
    assert "after 2 Levenberg-Marquardt steps" in err, err
    assert _files(tmp_path) == before


def test_all_models_records_the_ones_that_do_not_converge(tmp_path, capsys):
    # With --model all a model that does not converge is an entry with its error, not a
    # number; the comparison is over the others. Two steps: hb, power and hbp stop short.
    inp = tmp_path / "curve.csv"
    inp.write_text(FLOW)
    assert main(["rheology", str(inp), "--model", "all", "--max-steps", "2",
                 "--out", str(tmp_path / "o")]) == 0
    data = json.loads((tmp_path / "o" / "fit.json").read_text())
    failed = [e["model"] for e in data["models"] if "error" in e]
    done = [e["model"] for e in data["models"] if "error" not in e]
    assert failed and done, data
    for e in data["models"]:
        assert ("did not converge" in e["error"]) if "error" in e else ("params" in e)
    assert data["best_by_aic"] in done
    assert capsys.readouterr().out.count("not converged") == len(failed)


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
    for words in ("residual_depth (m)", "scratch_hardness (Pa)", "shear_rate (1/s)", "--max-steps"):
        assert words in top
    bad = tmp_path / "bad.csv"
    bad.write_text("shear_rate\n1\n")
    proc = subprocess.run([*run, "rheology", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "missing column 'shear_stress'" in proc.stderr
    # an option error from the real command line: one line too, not argparse's usage block
    proc = subprocess.run([*run, "rheology", str(bad), "--model", "x"], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().count("\n") == 0
    assert proc.stderr.startswith("error: argument --model")
