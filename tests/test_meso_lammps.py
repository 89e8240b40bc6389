"""The mesoscale engine against LAMMPS (optional: skipped without a LAMMPS install).

A bonded strip of square grains pulled at a constant velocity: jaxwear's rigid blocks on CZM node
pairs and LAMMPS's point masses on bpm/spring bonds (k = k0 a, eps_c = p_lim / (k0 a),
gamma = eta a) integrate the same linear system from rest, so their drive forces agree step by
step until the first bond reaches its peak (``benchmarks/bench_meso_lammps.py``).
"""

import os
import subprocess
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks"))
import bench_meso_lammps as bench  # noqa: E402


def _lammps_python():
    py = bench.find_lammps_python()
    if py is None:
        return None
    r = subprocess.run([py, "-c", "import lammps"], env=bench._lammps_env(py), capture_output=True)
    return py if r.returncode == 0 else None


@pytest.mark.slow  # a LAMMPS subprocess and a compile: ~15 s
def test_strip_in_tension_matches_lammps():
    py = _lammps_python()
    if py is None:
        pytest.skip("LAMMPS not installed (pip install lammps mpich)")
    nx, ny = 8, 2
    ans = bench.answer_case(nx, ny, n_peak=1000)
    f_lmp = np.asarray(bench.run_lammps(py, [ans["case"]])[0]["force"])[: ans["steps"]]
    f_jw = ans["f_jw"]
    r_jw = bench.analyse(f_jw, ans["v"], ans["dt"], nx, ny)
    r_lmp = bench.analyse(f_lmp, ans["v"], ans["dt"], nx, ny)
    peak = ny * bench.P_LIM * bench.A
    pre = slice(0, min(r_jw["i_peak"], r_lmp["i_peak"]) + 1)
    np.testing.assert_allclose(f_jw[pre], f_lmp[pre], rtol=0, atol=1e-6 * peak)
    np.testing.assert_allclose(r_jw["peak"], r_lmp["peak"], rtol=1e-3)
    np.testing.assert_allclose(r_jw["stiffness"], r_lmp["stiffness"], rtol=1e-3)
    np.testing.assert_allclose(r_jw["peak"], peak, rtol=1e-2)
