"""The tests compile with LLVM's optimisation off (``tests/conftest.py``); users and benchmarks
compile at XLA's default level. Here the same programs, compiled both ways, give the same answers
to rounding: a classical Reynolds solve and 200 steps of the mesoscale engine with contacts made
and lost. Each level runs in a process of its own (the level is read once, when JAX starts).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

TESTS = Path(__file__).resolve().parent

# the programs, as one script run at each level
SCRIPT = r"""
import sys
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np

from jaxwear._macro.geometry import InclinedSlider
from jaxwear._macro.grid import Grid, graded_faces
from jaxwear._macro.reynolds.classical import solve_classical_reynolds
from jaxwear._meso.engine.model import build_model
from jaxwear._meso.engine.step import meso_step


def reynolds():
    L = 1e-3
    grid = Grid(np.linspace(0.0, L, 65), graded_faces(-4 * L, 4 * L, (0.0,), L / 16, 1.3, L, 8))
    sol = solve_classical_reynolds(grid, InclinedSlider(20e-6, 10e-6, 0.0, L), 0.02, 0.0, 2.67)
    return np.asarray(sol.pressure), bool(sol.converged)


def meso(n_steps=200):
    from _meso_scene import small_laws, small_matrix_and_layer, thrown_layer_state

    micro, lay = small_matrix_and_layer()
    model = build_model(micro, lay, laws=small_laws(), bond_damping_ratio=0.1)
    s = thrown_layer_state(model)  # contacts made and lost
    x0 = np.asarray(s.position)

    def body(s, _):
        s, info = meso_step(model, s)
        return s, info.n_contacts

    s, n_contacts = jax.jit(lambda s: jax.lax.scan(body, s, None, length=n_steps))(s)
    return (x0, np.asarray(s.position), np.asarray(s.bonds.damage), np.asarray(n_contacts),
            int(s.nlist.n_builds))


def run(out):
    p, ok = reynolds()
    x0, x, d, nc, nb = meso()
    np.savez(out, p=p, ok=ok, x0=x0, x=x, d=d, nc=nc, nb=nb,
             flags=np.asarray(__import__("os").environ.get("XLA_FLAGS", "")))


if __name__ == "__main__":
    run(sys.argv[1])
"""


def _here_and_default(tmp_path):
    """The script at the suite's level 0 and at the default level, each in its own process."""
    script = tmp_path / "programs.py"
    script.write_text(SCRIPT)
    level0 = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(TESTS), os.environ.get("PYTHONPATH", "")]))
    default = dict(level0, XLA_FLAGS=" ".join(
        f for f in level0.get("XLA_FLAGS", "").split()
        if "xla_backend_optimization_level" not in f))
    for name, env in (("o0", level0), ("default", default)):
        subprocess.run([sys.executable, str(script), str(tmp_path / f"{name}.npz")], env=env,
                       check=True, timeout=900)
    return np.load(tmp_path / "o0.npz"), np.load(tmp_path / "default.npz")


def test_level_zero_and_the_default_level_give_the_same_answers(tmp_path):
    assert "xla_backend_optimization_level=0" in os.environ.get("XLA_FLAGS", ""), (
        "the suite is expected to run at level 0 (tests/conftest.py)")
    a, b = _here_and_default(tmp_path)
    assert "xla_backend_optimization_level" in str(a["flags"])
    assert "xla_backend_optimization_level" not in str(b["flags"])
    # Reynolds: both converged; the pressure to 1e-12 of its peak. Two CG runs whose kernels
    # round differently stop at residuals that differ by rounding: the difference is of the
    # order of eps times the system's condition (~1e4 on this 65-column grid), 1e-12 (measured
    # 8.7e-16; the positions below 4.1e-15 of the displacement, the damage equal)
    assert bool(a["ok"]) and bool(b["ok"])
    peak = float(np.max(np.abs(b["p"])))
    assert peak > 1e3
    np.testing.assert_allclose(a["p"], b["p"], rtol=0, atol=1e-12 * peak)
    # the mesoscale run: the same contacts at every step and the same builds (integers), the
    # positions to 1e-10 of the displacement over the run (the bound of
    # test_meso_step_designs for kernels that sum in another order: last-bit differences that
    # 200 steps of colliding grains grow, measured there 1e-13 .. 1e-15) and the damage to 1e-10
    np.testing.assert_array_equal(a["nc"], b["nc"])
    assert int(np.max(a["nc"])) > 0
    assert int(a["nb"]) == int(b["nb"]) >= 2
    disp = float(np.max(np.abs(b["x"] - b["x0"])))
    assert disp > 1e-7
    np.testing.assert_allclose(a["x"], b["x"], rtol=0, atol=1e-10 * disp)
    np.testing.assert_allclose(a["d"], b["d"], rtol=0, atol=1e-10)
    print(json.dumps(dict(
        pressure_max_diff_over_peak=float(np.max(np.abs(a["p"] - b["p"]))) / peak,
        position_max_diff_over_disp=float(np.max(np.abs(a["x"] - b["x"]))) / disp,
        damage_max_diff=float(np.max(np.abs(a["d"] - b["d"]))))))
