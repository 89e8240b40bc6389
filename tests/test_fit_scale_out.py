"""Fast fits and scale-out: Levenberg–Marquardt against the optax L-BFGS reference path, the
compiled start against the numpy one, batch fits under vmap against single fits, and a sweep
sharded over two forced host devices against the unsharded one (in a subprocess: the device
count is fixed when JAX starts)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwear as jw
from jaxwear._calibration.data import load_real_flow_curves
from jaxwear._calibration.flow_curve_fit import _GUESS, _JGUESS, FLOW_CURVE_MODELS

ROOT = Path(__file__).resolve().parents[1]


def _real(phi):
    d = load_real_flow_curves()[phi]
    return np.asarray(d["shear_rate"]), np.asarray(d["shear_stress"])


@pytest.mark.slow  # compile-bound (the L-BFGS reference path compiles in ~5 s)
@pytest.mark.parametrize("residual", ["linear", "log"])
def test_levenberg_marquardt_equals_optax_lbfgs_reference(residual):
    # Both solvers stop on the same gradient test (||grad|| < gtol = 1e-11 of the scaled
    # objective) at the same optimum: measured agreement 5e-12 (parameters) and 2e-10 (standard
    # errors) on this curve; the optimum itself is known to about 1e-9 relative (curvature
    # against gtol), so 1e-9 and 1e-8 are the tolerances.
    g, t = _real(0.8)
    fast = jw.fit_flow_curve(g, t, "hb", residual=residual)
    ref = jw.fit_flow_curve(g, t, "hb", residual=residual, solver=jw.LBFGS())
    assert fast.converged and ref.converged
    for k in ("tau_y", "C", "n"):
        assert fast.params[k] == pytest.approx(ref.params[k], rel=1e-9)
        assert fast.stderr[k] == pytest.approx(ref.stderr[k], rel=1e-8)
    assert fast.r2 == pytest.approx(ref.r2, rel=1e-12)
    assert fast.aic == pytest.approx(ref.aic, rel=1e-9)
    assert int(fast.lsq.steps) < int(ref.lsq.steps)  # 13 against 162 on this curve (linear)


def test_compiled_start_is_the_numpy_start():
    # the closed-form starts inside the compiled fit reproduce the numpy ones to rounding
    # (sums in another order): 1e-12 relative.
    for phi in (0.8, 0.65):
        g, t = _real(phi)
        for model, (_, names, *_) in FLOW_CURVE_MODELS.items():
            ref = _GUESS[model](g, t)
            got = np.asarray(jax.jit(_JGUESS[model])(g, t, np.ones(g.size)))
            np.testing.assert_allclose(got, [ref[k] for k in names], rtol=1e-12)


def test_lm_reports_non_convergence_and_bad_options():
    g, t = _real(0.8)
    with pytest.raises(RuntimeError, match="after 2 Levenberg-Marquardt steps"):
        jw.fit_flow_curve(g, t, "hb", max_steps=2)
    with pytest.raises(ValueError, match="solver"):
        jw.fit_flow_curve(g, t, "hb", solver="lm")
    with pytest.raises(ValueError, match="tau"):
        jw.LevenbergMarquardt(tau=0.0)


def _batch(n_curves=5):
    """Five noisy copies of one real curve and of one reconstructed curve (2 % noise)."""
    rng = np.random.default_rng(3)
    g, t = _real(0.72)
    stress = t[None, :] * np.exp(0.02 * rng.standard_normal((n_curves, t.size)))
    return g, stress


@pytest.mark.slow  # compile-bound (batched fit, ~10 s)
def test_vmap_batch_fit_equals_single_fits():
    g, stress = _batch()
    fits = jw.fit_flow_curves(g, stress, "hb")
    assert fits.params["tau_y"].shape == (stress.shape[0],)
    assert bool(jnp.all(fits.converged))
    for i in range(stress.shape[0]):
        one = jw.fit_flow_curve(g, stress[i], "hb")
        # same compiled start and iteration per curve; vmap changes only the order of some
        # floating-point sums: measured 7e-15 (parameters), 2e-14 (standard errors).
        for k in ("tau_y", "C", "n"):
            assert float(fits.params[k][i]) == pytest.approx(one.params[k], rel=1e-12)
            assert float(fits.stderr[k][i]) == pytest.approx(one.stderr[k], rel=1e-10)
        assert float(fits.r2[i]) == pytest.approx(one.r2, rel=1e-12)
        assert int(fits.steps[i]) == int(one.lsq.steps)
    # the batched rheology evaluates per curve
    tau = jax.vmap(lambda r: r.stress(jnp.asarray(g)))(fits.rheology)
    assert tau.shape == stress.shape


def test_batch_fit_input_checks():
    g, stress = _batch(2)
    with pytest.raises(ValueError, match=r"\(B, N\)"):
        jw.fit_flow_curves(g, stress[0], "hb")
    with pytest.raises(ValueError, match="shear_rate has shape"):
        jw.fit_flow_curves(g[:-1], stress, "hb")
    bad = stress.copy()
    bad[1, 3] = -1.0
    with pytest.raises(ValueError, match="curve 1"):
        jw.fit_flow_curves(g, bad, "hb")


def _doc_examples() -> list[str]:
    text = (ROOT / "docs" / "scale_out.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 2, "docs/scale_out.md should hold two python examples"
    return blocks


def _run_on_two_host_devices(code: str) -> str:
    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    ).strip()
    env["JAX_PLATFORMS"] = "cpu"
    script = "import jax\nassert jax.device_count() == 2, jax.devices()\n" + code
    out = subprocess.run(
        [sys.executable, "-c", script],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_sweep_doc_example_sharded_over_two_forced_host_devices():
    # The documented sweep asserts itself that the batch split over 2 devices (7 entries,
    # padded to 8) equals the plain vmap on one device to 1e-12 relative, and that its output
    # lies on both devices.
    out = _run_on_two_host_devices(_doc_examples()[0])
    assert "sweep: sharded == unsharded on 2 devices" in out, out


@pytest.mark.slow  # compile-bound (two batched fits in a fresh process, ~15 s)
def test_fit_doc_example_sharded_over_two_forced_host_devices():
    out = _run_on_two_host_devices(_doc_examples()[1])
    assert "fits: sharded == unsharded on 2 devices" in out, out


def test_sweep_checks_its_batch():
    with pytest.raises(ValueError, match="same leading"):
        jw.sweep(lambda a, b: a + b, jnp.ones(3), jnp.ones(4))
    with pytest.raises(ValueError, match="at least one"):
        jw.sweep(lambda: 0.0)
