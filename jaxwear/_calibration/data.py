"""Reference data shipped with jaxwear (``jaxwear/data/``) and the generators of the reconstructed
sets.

The thesis prints fits, not raw data, so the slurry flow curves and the scratch series are
*reconstructed*, not measured: they are generated from the thesis's own fitted laws with a
documented multiplicative noise and a fixed seed (see ``jaxwear/data/README.md``).
:func:`generate_flow_curves` and :func:`generate_scratch_series` regenerate the shipped CSVs
exactly. The Dinkgreve et al. (2015) emulsion flow curves are real, digitised measurements.
"""

from __future__ import annotations

import csv
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = [
    "TAB_B2",
    "FIG_B9",
    "SCRATCH_LOAD",
    "SCRATCH_RADIUS",
    "FLOW_CURVE_SEED",
    "FLOW_CURVE_NOISE",
    "SCRATCH_SEED",
    "SCRATCH_NOISE",
    "data_dir",
    "load_flow_curve",
    "load_scratch_series",
    "load_real_flow_curves",
    "generate_flow_curves",
    "generate_scratch_series",
    "write_reference_data",
]

#: Tab. B-2 of the thesis, keyed by solid fraction in % (27.4 % is printed as 0.28 there).
TAB_B2 = {
    32: {
        "hb": {"tau_y": 61.01, "C": 5.26, "n": 0.48, "r2": 0.9988},
        "power": {"C": 48.96, "n": 0.20, "r2": 0.9299},
        "bingham": {"tau_y": 82.84, "eta0": 0.11, "r2": 0.8987},
    },
    30: {
        "hb": {"tau_y": 19.79, "C": 2.09, "n": 0.53, "r2": 0.998},
        "power": {"C": 10.81, "n": 0.32, "r2": 0.9725},
        "bingham": {"tau_y": 32.64, "eta0": 0.06, "r2": 0.933},
    },
    27: {
        "hb": {"tau_y": 13.23, "C": 1.12, "n": 0.58, "r2": 0.9975},
        "power": {"C": 6.03, "n": 0.36, "r2": 0.9718},
        "bingham": {"tau_y": 21.33, "eta0": 0.05, "r2": 0.9477},
    },
}
#: Fig. B-9 / B.7 fit of the scratch hardness (Pa, Pa, -) and its R².
FIG_B9 = {"H_star": 6.39e9, "delta_H": 4.906e9, "kappa": 0.227, "r2": 0.9965}
SCRATCH_LOAD = 10.0  # N, B.1.2
SCRATCH_RADIUS = 100e-6  # m, B.1.2

FLOW_CURVE_SEED = 0
FLOW_CURVE_NOISE = 0.02  # standard deviation of the log of the multiplicative noise
FLOW_CURVE_POINTS = 25  # per repeat, log-spaced over 0.1 .. 2000 1/s
FLOW_CURVE_REPEATS = 2
SCRATCH_SEED = 0
SCRATCH_NOISE = 0.001  # standard deviation of the log of the noise on the residual depth
SCRATCH_PASSES = 10

_REAL_FILE = "Dinkgreve2015_fig2.csv"


def data_dir() -> Path:
    """Folder of the packaged data files (``jaxwear/data``)."""
    return Path(str(resources.files("jaxwear") / "data"))


def _flow_file(sf: int) -> str:
    return f"flow_curve_sf{sf}.csv"


def generate_flow_curves(seed: int = FLOW_CURVE_SEED) -> dict[int, dict[str, np.ndarray]]:
    """Reconstructed flow curves of the three slurries of Tab. B-2.

    ``tau = (tau_y + C g^n) exp(sigma z)``, z standard normal (numpy ``default_rng(seed)``,
    drawn slurry by slurry in the order 32, 30, 27 %, repeat by repeat), sigma =
    ``FLOW_CURVE_NOISE``; g = 25 log-spaced rates from 0.1 to 2000 1/s, two repeats.

    **Returns:** dict SF (%) -> {"shear_rate" (1/s), "shear_stress" (Pa), "repeat"}.
    """
    rng = np.random.default_rng(seed)
    g = np.logspace(-1.0, np.log10(2000.0), FLOW_CURVE_POINTS)
    out = {}
    for sf in (32, 30, 27):
        p = TAB_B2[sf]["hb"]
        rates, stresses, reps = [], [], []
        for rep in range(1, FLOW_CURVE_REPEATS + 1):
            tau = (p["tau_y"] + p["C"] * g ** p["n"]) * np.exp(
                FLOW_CURVE_NOISE * rng.standard_normal(g.size)
            )
            rates.append(g)
            stresses.append(tau)
            reps.append(np.full(g.size, rep))
        out[sf] = {
            "shear_rate": np.concatenate(rates),
            "shear_stress": np.concatenate(stresses),
            "repeat": np.concatenate(reps),
        }
    return out


def generate_scratch_series(seed: int = SCRATCH_SEED) -> dict[str, np.ndarray]:
    """Reconstructed multi-pass scratch series (passes 1..10) from the Fig. B-9 law.

    ``H(n) = H* + dH exp(-kappa n)`` is converted to a residual depth by inverting B.4/B.6
    (F_s = 10 N, R_s = 100 um), the depth is multiplied by ``exp(sigma z)``, sigma =
    ``SCRATCH_NOISE``, z from ``default_rng(seed)``; the hardness column is recomputed from
    the noisy depth by B.4/B.6, so both columns describe the same measurement.

    **Returns:** {"pass", "residual_depth" (m), "scratch_hardness" (Pa)}.
    """
    rng = np.random.default_rng(seed)
    n = np.arange(1, SCRATCH_PASSES + 1, dtype=float)
    H = FIG_B9["H_star"] + FIG_B9["delta_H"] * np.exp(-FIG_B9["kappa"] * n)
    F, R = SCRATCH_LOAD, SCRATCH_RADIUS
    a2 = 2.0 * F / (np.pi * H)
    h = a2 / (R + np.sqrt(R**2 - a2))
    h = h * np.exp(SCRATCH_NOISE * rng.standard_normal(n.size))
    H_noisy = F / (0.5 * np.pi * h * (2.0 * R - h))
    return {"pass": n.astype(int), "residual_depth": h, "scratch_hardness": H_noisy}


def write_reference_data(folder: str | Path | None = None) -> list[Path]:
    """Write the reconstructed CSVs (17 significant digits) into ``folder`` (default: package)."""
    folder = Path(folder) if folder is not None else data_dir()
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for sf, d in generate_flow_curves().items():
        path = folder / _flow_file(sf)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["shear_rate", "shear_stress", "repeat"])
            for g, t, r in zip(d["shear_rate"], d["shear_stress"], d["repeat"], strict=False):
                w.writerow([repr(float(g)), repr(float(t)), int(r)])
        written.append(path)
    s = generate_scratch_series()
    path = folder / "scratch_co6102.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["pass", "residual_depth", "scratch_hardness"])
        for n, h, H in zip(s["pass"], s["residual_depth"], s["scratch_hardness"], strict=False):
            w.writerow([int(n), repr(float(h)), repr(float(H))])
    written.append(path)
    return written


def _read_columns(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def load_flow_curve(sf: int) -> dict[str, np.ndarray]:
    """Shipped reconstructed flow curve of the slurry with solid fraction ``sf`` % (32, 30, 27).

    **Returns:** {"shear_rate" (1/s), "shear_stress" (Pa), "repeat"}, 50 points each.
    """
    if sf not in TAB_B2:
        raise ValueError(f"sf = {sf!r}: shipped flow curves are for SF {sorted(TAB_B2)} %")
    return _read_columns(data_dir() / _flow_file(sf))


def load_scratch_series() -> dict[str, np.ndarray]:
    """Shipped reconstructed scratch series: {"pass", "residual_depth" (m), "scratch_hardness"
    (Pa)}."""
    return _read_columns(data_dir() / "scratch_co6102.csv")


def load_real_flow_curves(path: str | Path | None = None) -> dict[float, dict[str, np.ndarray]]:
    """Digitised flow curves of concentrated emulsions (Dinkgreve et al. 2015, Fig. 2).

    **Arguments:** ``path``: the CSV (default: the packaged copy). Its first row holds the
    volume fractions, then pairs of columns shear rate (1/s), shear stress (Pa).

    **Returns:** dict volume fraction -> {"shear_rate", "shear_stress"} (empty cells dropped).
    """
    path = Path(path) if path is not None else data_dir() / _REAL_FILE
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    out = {}
    for j in range(0, len(header) - 1, 2):
        phi = float(header[j])
        g, t = [], []
        for r in rows[1:]:
            if j + 1 < len(r) and r[j].strip() and r[j + 1].strip():
                g.append(float(r[j]))
                t.append(float(r[j + 1]))
        out[phi] = {"shear_rate": np.array(g), "shear_stress": np.array(t)}
    return out
