"""Command line calibration: ``python -m jaxwear.fit rheology|scratch|czm|wear FILE.csv ...``.

Fits a flow curve (Herschel–Bulkley, Bingham, power law, Herschel–Bulkley–Papanastasiou) or
the multi-pass scratch hardening law to a CSV file, writes ``fit.json`` and ``fit.png`` into an
output folder and prints a short table. Bad input gives a one-line error and exit code 2, and
nothing is written. See ``python -m jaxwear.fit --help``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from ._calibration.instruments import ExportError, _value, read_flow_curve, read_text

__all__ = ["main"]

_RHEOLOGY_MODELS = ("hb", "bingham", "power", "hbp")
_MODEL_NAMES = {
    "hb": "Herschel-Bulkley  tau = tau_y + C g^n",
    "bingham": "Bingham  tau = tau_y + eta0 g",
    "power": "Ostwald-de Waele  tau = C g^n",
    "hbp": "Herschel-Bulkley-Papanastasiou  tau = C g^n + tau_y (1 - exp(-m g))",
}


class InputError(Exception):
    """Bad input file or option: reported on one line, exit code 2."""


_DESCRIPTION = """\
Calibrate jaxwear's input laws from measured curves. All quantities are SI.

  rheology: fit a flow curve to a CSV with columns shear_rate (1/s) and shear_stress (Pa)
            (extra columns are ignored), or to a rheometer's own export, detected and read
            with its units row: TA Instruments TRIOS text or CSV, Anton Paar RheoCompass
            CSV/TXT (Pa, mPa, kPa, MPa; 1/s, 1/min; a viscosity in Pa s or mPa s gives the
            stress as viscosity x shear rate); --step picks one step or interval.
            Models: hb = Herschel-Bulkley tau_y [Pa], C [Pa s^n], n [-]; bingham = tau_y
            [Pa], eta0 [Pa s]; power = Ostwald-de Waele C [Pa s^n], n [-];
            hbp = Herschel-Bulkley-Papanastasiou tau_y, C, n, m [s]; all = every model.
  scratch:  fit H_s = H_star + delta_H exp(-kappa n) (H_star, delta_H in Pa, kappa [-]) to a CSV
            with columns pass and either residual_depth (m) or scratch_hardness (Pa); the
            hardness is computed from the depth by H_s = F_s / (pi a^2 / 2),
            a = sqrt(2 R h - h^2), with --load F_s and --radius R.
  czm:      fit the cohesive law's p_lim and p_res (Pa; --params adds the indenter's
            cohesion) to a CSV with columns pass and wear_depth_um (h_s - h_1, passes 2..n)
            or residual_depth_um (passes 1..n), optional friction (-) and sigma_um (um),
            through jaxwear's numerical scratch (--scene, a [scratch] scene; default: the
            calibration scene) with its contact laws smoothly relaxed (--temperature) and
            its deactivation smooth (--deactivation-width): Levenberg-Marquardt with a
            forward-mode Jacobian, or optax L-BFGS; the Jacobian is checked against central
            differences at the fit.
  wear:     fit H_star [Pa] and r_d [m] of the multiscale wear law (B.37-B.41) through the
            core-drill wear transient to a CSV with columns sliding_distance_m (m),
            protrusion_um and clearance_um (um, from the diamond tip); the measured PWR and CWR
            are the slopes of straight lines through them (>= 3 rows). Or a rates file (one
            row: pwr_um_per_m, pwr_sigma_um_per_m, cwr_um_per_m, cwr_sigma_um_per_m,
            stage_end_s, sliding_speed_m_per_s; e.g. jaxwear/data/wear_rates_s1d2.csv): a
            misfit map over (H*, r_d*) (wear_map.csv, wear_map.png) through the slurry on the
            report's 80^2 film (JFO on 24^2), and fits from its --starts best points per B.38
            reading and cavitation, with "fits": false where none matches both. PWR is read
            at the crater's bottom, as in the report.

Writes fit.json ({"model", "params", "stderr", "r2", "aic", ...}; with --model all:
{"model": "all", "models": [one such entry per model], "best_by_aic"}; rheology adds
"source": the layout, step, columns and units read) and fit.png into
the output folder, and prints a table. Exit code 2 on bad input or options (one line,
nothing written), 1 if a fit does not converge within --max-steps Levenberg-Marquardt steps
(one line, nothing written).
"""


def _float_option(unit, *, zero=False):
    """An argparse type: a finite number > 0 (``>= 0`` with `zero`), in `unit`."""

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"cannot parse {text!r} as a number ({unit})"
            ) from None
        if not (math.isfinite(v) and (v >= 0 if zero else v > 0)):
            raise argparse.ArgumentTypeError(
                f"{text} must be a finite number {'>=' if zero else '>'} 0 ({unit})")
        return v

    return parse


def _positive_float(unit):
    return _float_option(unit)


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"cannot parse {text!r} as a whole number") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text} must be a whole number >= 1")
    return v


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose option errors are one line (``error: ...``, exit code 2)
    instead of argparse's usage block; ``main`` prints them."""

    def error(self, message):
        raise InputError(f"{message} (see {self.prog} --help)")


_OUT_HELP = (
    "output folder for fit.json and fit.png (created if needed; default: a new folder "
    "FILE-stem_fit beside the input, FILE-stem_fit_2, ... if that exists)"
)
_MAX_STEPS_HELP = (
    "Levenberg-Marquardt step cap of the least-squares fit (default: 2000); a fit that has not "
    "converged within it exits with code 1"
)


def _rheology_arguments(r: argparse.ArgumentParser) -> None:
    r.add_argument("file", type=Path, metavar="FILE",
                   help="CSV with a header row shear_rate,shear_stress, or a TRIOS text/CSV "
                   "or RheoCompass CSV/TXT export (layout detected)")
    r.add_argument("--step", metavar="NAME|INDEX",
                   help="the step (TRIOS) or interval (RheoCompass) to fit, by name or by its "
                   "1-based position in the file (default: the only flow step; a file with "
                   "several lists them)")
    r.add_argument(
        "--model",
        choices=(*_RHEOLOGY_MODELS, "all"),
        default="hb",
        help="hb: tau_y [Pa], C [Pa s^n], n [-]; bingham: tau_y [Pa], eta0 [Pa s]; "
        "power: C [Pa s^n], n [-]; hbp: tau_y [Pa], C [Pa s^n], n [-], m [s]; all: every "
        "model, compared by R^2 and AIC (default: hb)",
    )
    r.add_argument(
        "--residual",
        choices=("linear", "log"),
        default="linear",
        help="least-squares residual: linear = model - data stress [Pa], log = log(model) - "
        "log(data) [-] (default: linear)",
    )
    r.add_argument("--max-steps", type=_positive_int, default=2000, metavar="N",
                   help=_MAX_STEPS_HELP)
    r.add_argument("--out", type=Path, metavar="DIR", help=_OUT_HELP)


def _scratch_arguments(s: argparse.ArgumentParser) -> None:
    s.add_argument("file", type=Path, metavar="FILE.csv", help="CSV with a header row")
    s.add_argument("--load", type=_positive_float("N"), required=True, metavar="N",
                   help="normal load F_s of the scratch, N (thesis: 10)")
    s.add_argument("--radius", type=_positive_float("m"), required=True, metavar="M",
                   help="indenter tip radius R_s, m (thesis: 100e-6)")
    s.add_argument("--keep-first", action="store_true",
                   help="also fit pass 1 (default: ignored, as in the thesis)")
    s.add_argument("--max-steps", type=_positive_int, default=2000, metavar="N",
                   help=_MAX_STEPS_HELP)
    s.add_argument("--out", type=Path, metavar="DIR", help=_OUT_HELP)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m jaxwear.fit",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="{" + ",".join(_COMMANDS) + "}")
    for name, cmd in _COMMANDS.items():
        cmd.arguments(sub.add_parser(name, help=cmd.help, description=cmd.description))
    return p


# ----------------------------------------------------------------------------------------------
# CSV reading and validation
# ----------------------------------------------------------------------------------------------


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    try:
        text, _ = read_text(path)
    except ExportError as exc:
        raise InputError(str(exc)) from None
    reader = csv.DictReader(text.splitlines())
    header = [h.strip() for h in (reader.fieldnames or [])]
    reader.fieldnames = header
    rows = list(reader)
    if not rows:
        raise InputError(f"{path}: no data rows below the header")
    return header, rows


def _column(path, header, rows, name, unit, *, positive=True):
    if name not in header:
        raise InputError(f"{path}: missing column {name!r} (found: {', '.join(header) or 'none'})")
    try:
        return np.asarray([_value(path, i, name, row.get(name), unit, positive=positive)
                           for i, row in enumerate(rows, start=2)], dtype=float)
    except ExportError as exc:
        raise InputError(str(exc)) from None


# ----------------------------------------------------------------------------------------------
# Output folder and files
# ----------------------------------------------------------------------------------------------


def _output_dir(inp: Path, out: Path | None) -> Path:
    if out is not None:
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {out}: exists and is not a folder")
        target = out
    else:
        base = inp.parent / f"{inp.stem}_fit"
        target, k = base, 2
        while target.exists():
            target = inp.parent / f"{inp.stem}_fit_{k}"
            k += 1
    for name in ("fit.json", "fit.png"):
        if (target / name).resolve() == inp.resolve():
            raise InputError(f"--out {target}: would overwrite the input file {inp}")
    return target


def _finite_or_none(x: float):
    return float(x) if math.isfinite(float(x)) else None


def _entry(model, params, stderr, units, r2, aic, **extra):
    return {
        "model": model,
        "params": {k: float(v) for k, v in params.items()},
        "stderr": {k: _finite_or_none(v) for k, v in stderr.items()},
        "r2": float(r2),
        "aic": float(aic),
        "units": units,
        **extra,
    }


def _print_table(entries):
    w = max(7, *(len(e["model"]) for e in entries)) + 2
    print(f"{'model':<{w}}{'parameter':<11}{'value':>14}{'stderr':>14}  unit")
    for e in entries:
        if "error" in e:
            print(f"{e['model']:<{w}}{'-':<11}{'not converged':>14}")
            continue
        for k, v in e["params"].items():
            se = e["stderr"][k]
            se_txt = f"{se:14.5g}" if se is not None else f"{'inf':>14}"
            print(f"{e['model']:<{w}}{k:<11}{v:14.6g}{se_txt}  {e['units'][k]}")
        print(f"{'':<{w}}{'R^2':<11}{e['r2']:14.6f}")
        print(f"{'':<{w}}{'AIC':<11}{e['aic']:14.4f}")


def _write(target: Path, payload: dict, figure) -> None:
    target.mkdir(parents=True, exist_ok=True)
    (target / "fit.json").write_text(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    figure.savefig(target / "fit.png", dpi=120)


def _pyplot():
    """matplotlib's pyplot on the file-only Agg backend (imported when a figure is drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(target: Path, payload: dict, figure) -> None:
    """The end of a command: write fit.json and fit.png, close the figure, say where."""
    _write(target, payload, figure)
    _pyplot().close(figure)
    print(f"wrote {target / 'fit.json'} and {target / 'fit.png'}")


# ----------------------------------------------------------------------------------------------
# Commands
# ----------------------------------------------------------------------------------------------


def _rheology(args) -> int:
    from ._calibration.flow_curve_fit import FLOW_CURVE_MODELS, fit_flow_curve

    try:
        curve = read_flow_curve(args.file, step=args.step)
    except ExportError as exc:
        raise InputError(str(exc)) from None
    g, t = curve.shear_rate, curve.shear_stress
    models = _RHEOLOGY_MODELS if args.model == "all" else (args.model,)
    need = max(len(FLOW_CURVE_MODELS[m][1]) for m in models)
    if g.size < need:
        raise InputError(
            f"{args.file}: {g.size} data rows are fewer than the {need} parameters of "
            f"{'the largest model (hbp)' if args.model == 'all' else args.model}"
        )
    target = _output_dir(args.file, args.out)

    entries, fits = [], {}
    for m in models:
        _, names, _, units = FLOW_CURVE_MODELS[m]
        try:
            f = fit_flow_curve(g, t, m, residual=args.residual, max_steps=args.max_steps)
        except RuntimeError as exc:
            if args.model != "all":
                raise
            entries.append({"model": m, "error": str(exc)})
            continue
        fits[m] = f
        entries.append(
            _entry(m, f.params, f.stderr, dict(zip(names, units, strict=True)), f.r2, f.aic,
                   residual=args.residual, n_data=int(g.size))
        )
    if not fits:
        raise RuntimeError("no model converged")
    if args.model == "all":
        best = min(fits, key=lambda k: fits[k].aic)
        payload = {"model": "all", "models": entries, "best_by_aic": best,
                   "input": str(args.file)}
    else:
        payload = {**entries[0], "input": str(args.file)}
    payload["source"] = curve.provenance()

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.loglog(g, t, "o", ms=4, mfc="none", color="k", label="data")
    gg = np.logspace(np.log10(g.min()), np.log10(g.max()), 200)
    for m, f in fits.items():
        ax.loglog(gg, f.predict(gg), label=f"{m}  R$^2$ = {f.r2:.4f}")
    ax.set_xlabel("shear rate (1/s)")
    ax.set_ylabel("shear stress (Pa)")
    step = "" if curve.step is None else f", {curve.step}"
    ax.set_title(f"{args.file.name}{step}: flow-curve fit ({args.residual} residuals)",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    print(curve.describe())
    _print_table(entries)
    _finish(target, payload, fig)
    return 0


def _scratch(args) -> int:
    from ._calibration.scratch import fit_scratch_hardness, scratch_hardness

    header, rows = _read_csv(args.file)
    n = _column(args.file, header, rows, "pass", "-")
    if np.any(n != np.round(n)):
        raise InputError(f"{args.file}: column 'pass' must hold whole pass numbers 1, 2, ...")
    if "residual_depth" in header:
        h = _column(args.file, header, rows, "residual_depth", "m")
        if np.any(h >= args.radius):
            i = int(np.argmax(h >= args.radius))
            raise InputError(
                f"{args.file}: line {i + 2}, column 'residual_depth': {h[i]:.6g} m is not below "
                f"the tip radius {args.radius:.6g} m"
            )
        H = np.asarray(scratch_hardness(args.load, h, args.radius))
        source = "residual_depth"
    elif "scratch_hardness" in header:
        H = _column(args.file, header, rows, "scratch_hardness", "Pa")
        source = "scratch_hardness"
    else:
        raise InputError(
            f"{args.file}: missing column 'residual_depth' or 'scratch_hardness' "
            f"(found: {', '.join(header) or 'none'})"
        )
    used = n.size if args.keep_first else int(np.sum(n != 1))
    if used < 3:
        raise InputError(
            f"{args.file}: {used} passes to fit"
            f"{' after ignoring pass 1' if not args.keep_first else ''}"
            " are fewer than the 3 parameters (H_star, delta_H, kappa)"
        )
    target = _output_dir(args.file, args.out)
    f = fit_scratch_hardness(n, H, skip_first=not args.keep_first,
                             max_steps=args.max_steps)
    units = {"H_star": "Pa", "delta_H": "Pa", "kappa": "-"}
    payload = {
        **_entry("exponential_hardening", f.params, f.stderr, units, f.r2, f.aic),
        "law": "H_s = H_star + delta_H * exp(-kappa * pass)",
        "source_column": source,
        "load": args.load,
        "radius": args.radius,
        "skip_first": not args.keep_first,
        "n_data": int(f.passes.size),
        "input": str(args.file),
    }

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    used_mask = np.isin(n, f.passes)
    ax.plot(n[used_mask], H[used_mask] / 1e9, "o", color="k", label="fitted passes")
    if np.any(~used_mask):
        ax.plot(n[~used_mask], H[~used_mask] / 1e9, "x", color="gray", label="ignored")
    nn = np.linspace(n.min(), n.max(), 200)
    ax.plot(nn, f.predict(nn) / 1e9, label=(
        f"H* = {f.params['H_star'] / 1e9:.3f} GPa, dH = {f.params['delta_H'] / 1e9:.3f} GPa, "
        f"kappa = {f.params['kappa']:.3f}"))
    ax.set_xlabel("pass number")
    ax.set_ylabel("scratch hardness (GPa)")
    ax.set_title(f"{args.file.name}: scratch hardening fit, R$^2$ = {f.r2:.4f}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _print_table([payload])
    _finish(target, payload, fig)
    return 0


def _czm_arguments(c: argparse.ArgumentParser) -> None:
    c.add_argument("file", type=Path, metavar="FILE.csv",
                   help="CSV with a header row: pass and wear_depth_um (passes 2..n) or "
                   "residual_depth_um (passes 1..n); optional friction (-) and sigma_um (um)")
    c.add_argument("--scene", type=Path, metavar="SCENE.toml",
                   help="the scratch scene ([scratch] section; default: jaxwear's calibration "
                   "scene, the thesis's scratch on a 40 x 10 um matrix, see "
                   "docs/numerical_scratch.md)")
    c.add_argument("--params", default="p_lim,p_res", metavar="LIST",
                   help="the parameters to fit, comma-separated, from p_lim, p_res, cohesion "
                   "(default: p_lim,p_res)")
    c.add_argument("--temperature", type=_positive_float("-"), default=0.1, metavar="T",
                   help="the smooth relaxation's temperature of the contact laws for the "
                   "gradient (default: 0.1)")
    c.add_argument("--deactivation-width", type=_float_option("l_de", zero=True), default=0.25,
                   metavar="W", help="the smooth deactivation's width in units of the scene's "
                   "deactivation length l_de: a grain's forces fade as sigmoid((l_de - |dy|) / "
                   "(W l_de)) instead of its removal at l_de, a jump (default: 0.25; 0: no "
                   "deactivation)")
    c.add_argument("--solver", choices=("lm", "lbfgs"), default="lm",
                   help="lm: Levenberg-Marquardt, Jacobian by forward mode (default); lbfgs: "
                   "optax L-BFGS, gradient by reverse mode")
    c.add_argument("--jacobian", choices=("forward", "central"), default="forward",
                   help="lm's Jacobian: forward, forward-mode differentiation through the "
                   "scratch (the pathwise derivative, default); central, central differences of "
                   "--fd-step (the slope of the runs over that step: for a rough objective, e.g. "
                   "at the wear's cliff in p_res)")
    c.add_argument("--fd-step", type=_positive_float("-"), default=0.01, metavar="H",
                   help="the central differences' step in the fit's logarithmic coordinates, "
                   "for --jacobian central and for the gradient check at the optimum (default: "
                   "0.01; the shipped calibration used 0.03), in (0, 0.5]")
    c.add_argument("--max-steps", type=_positive_int, default=8, metavar="N",
                   help="iteration cap (default: 8); a fit that has not converged within it "
                   "exits with code 1")
    c.add_argument("--out", type=Path, metavar="DIR", help=_OUT_HELP)


def _czm_table(path, header, rows):
    """pass numbers and the targets of a czm file: (passes, wear m (passes 2..n), friction or
    None (passes 1..n), sigma m or None)."""
    n = _column(path, header, rows, "pass", "-")
    if np.any(n != np.round(n)):
        raise InputError(f"{path}: column 'pass' must hold whole pass numbers 1, 2, ...")
    n = n.astype(int)
    if "wear_depth_um" in header and "residual_depth_um" in header:
        raise InputError(f"{path}: give one of the columns 'wear_depth_um', 'residual_depth_um'")
    if "residual_depth_um" in header:
        if not np.array_equal(n, np.arange(1, n.size + 1)):
            raise InputError(f"{path}: with residual_depth_um, column 'pass' must be 1, 2, ..., "
                             f"n in order (found {n.tolist()})")
        h = _column(path, header, rows, "residual_depth_um", "um") * 1e-6
        wear, first = h[1:] - h[0], 1
    elif "wear_depth_um" in header:
        w = _column(path, header, rows, "wear_depth_um", "um", positive=False) * 1e-6
        first = int(n[0])
        if first not in (1, 2) or not np.array_equal(n, np.arange(first, first + n.size)):
            raise InputError(f"{path}: with wear_depth_um, column 'pass' must be 2, 3, ..., n "
                             f"(or 1, 2, ..., n with 0 at pass 1) in order (found {n.tolist()})")
        if first == 1 and w[0] != 0:
            raise InputError(f"{path}: line 2, column 'wear_depth_um': pass 1's wear depth "
                             f"is 0 by definition (C.25), found {w[0]:g}")
        wear = w[1:] if first == 1 else w
    else:
        raise InputError(f"{path}: missing column 'wear_depth_um' or 'residual_depth_um' "
                         f"(found: {', '.join(header) or 'none'})")
    n_passes = wear.size + 1
    if n_passes < 2:
        raise InputError(f"{path}: a wear depth needs a second pass (found passes {n.tolist()})")
    friction = sigma = None
    if "friction" in header:
        f = _column(path, header, rows, "friction", "-")
        if f.size != n_passes:
            raise InputError(f"{path}: column 'friction' needs one value per pass 1..{n_passes}"
                             " (pass 1 included)")
        friction = f
    if "sigma_um" in header:
        sg = _column(path, header, rows, "sigma_um", "um") * 1e-6
        sigma = sg[-wear.size:]
    return n_passes, wear, friction, sigma


def _czm(args) -> int:
    import jax.numpy as jnp  # noqa: F401  (x64 through jaxwear)

    from . import SmoothRelaxation
    from ._meso.engine.scene import CALIBRATION_SCRATCH, build_scene, load_scene, scene_digest
    from ._meso.engine.scratch_fit import (
        SCRATCH_FIT_PARAMETERS,
        fit_scratch_czm,
        scratch_objective,
        smooth_deactivation,
    )
    from ._meso.engine.state import initial_state

    header, rows = _read_csv(args.file)
    n_passes, wear, friction, sigma = _czm_table(args.file, header, rows)
    names = tuple(x.strip() for x in args.params.split(",") if x.strip())
    bad = [x for x in names if x not in SCRATCH_FIT_PARAMETERS]
    if bad or not names or len(set(names)) != len(names):
        raise InputError(f"--params {args.params}: each must be one of "
                         f"{', '.join(SCRATCH_FIT_PARAMETERS)}, once")
    if args.fd_step > 0.5:
        raise InputError(f"--fd-step {args.fd_step:g}: the step must be in (0, 0.5]")
    if args.jacobian == "central" and args.solver != "lm":
        raise InputError("--jacobian central applies to --solver lm (lbfgs takes the "
                         "reverse-mode gradient)")
    if args.scene is not None:
        if not args.scene.is_file():
            raise InputError(f"--scene {args.scene}: no such file")
        try:
            cfg = load_scene(str(args.scene))
        except ValueError as e:
            raise InputError(f"--scene {args.scene}: {str(e).splitlines()[0]}") from None
        source = str(args.scene)
    else:
        cfg = load_scene(CALIBRATION_SCRATCH)
        source = "jaxwear calibration scene (CALIBRATION_SCRATCH)"
    if cfg["debris"]["n_grains"] > 0 or cfg["scratch"]["passes"] == 0:
        raise InputError(f"--scene {args.scene}: not a scratch scene ([scratch] passes > 0 and "
                         "[debris] n_grains = 0)")
    values = {k: dict(v) for k, v in cfg.values.items()}
    deactivation = values["scratch"]["deactivation"]
    if args.deactivation_width == 0:
        values["scratch"]["deactivation"] = 0.0
    values["scratch"].update(passes=n_passes)
    cfg = load_scene(values)
    target = _output_dir(args.file, args.out)
    if deactivation != 0 and args.deactivation_width == 0:
        print(f"note: deactivation = {deactivation:g} d_m is switched off for the fit "
              "(--deactivation-width 0)", file=sys.stderr)
    micro, _, model, info = build_scene(cfg)
    import equinox as eqx

    model = eqx.tree_at(lambda m: m.relaxation, model, SmoothRelaxation(args.temperature))
    l_de = float(model.ejection_length)
    smooth = math.isfinite(l_de) and args.deactivation_width > 0
    if smooth:
        model = smooth_deactivation(model, args.deactivation_width * l_de)
    obj = scratch_objective(model, initial_state(model), n_passes, names,
                            skip_first=cfg["scratch"]["skip_first"])
    print(f"czm: {model.n_matrix} grains, {obj.steps} steps a scratch of {n_passes} passes; "
          f"fitting {', '.join(names)}", file=sys.stderr)
    fit = fit_scratch_czm(
        obj, wear, sigma=sigma, friction=friction, solver=args.solver,
        jacobian=args.jacobian, fd_step=args.fd_step, max_steps=args.max_steps,
        progress=lambda k, p, c: print(
            f"  iteration {k}: " + ", ".join(f"{n} = {v / 1e9:.4g} GPa" for n, v in p.items())
            + f", cost {c:.4g}", file=sys.stderr),
    )
    if not fit.converged:
        raise RuntimeError(f"the czm fit did not converge: {fit.message}")
    units = {n: "Pa" for n in names}
    start = {n: float(v) for n, v in zip(names, np.asarray(obj.x0), strict=True)}
    payload = {
        "model": "czm_scratch",
        "params": fit.params,
        "stderr": {k: (None if v is None else _finite_or_none(v)) for k, v in fit.stderr.items()},
        "units": units,
        "start": start,
        "wear_depth_m": {"model": fit.wear.tolist(), "data": fit.target_wear.tolist(),
                         "passes": list(range(2, n_passes + 1))},
        "friction": (None if friction is None else
                     {"model": fit.friction.tolist(), "data": friction.tolist()}),
        "residual": fit.residual.tolist(),
        "weighted": sigma is not None,
        "cost": fit.cost,
        "gradient_check": fit.gradient_check,
        "scratch_runs": {"forward": fit.n_forward, "tangent": fit.n_tangent,
                         "reverse": fit.n_reverse},
        "cpu_seconds": fit.seconds,
        "solver": fit.solver,
        "jacobian": args.jacobian if fit.solver == "lm" else "reverse-mode gradient",
        "message": fit.message,
        "history": fit.history,
        "temperature": args.temperature,
        "scene": source,
        "scene_digest": scene_digest(cfg),
        "deactivation": ({"length_m": l_de, "smooth_width_m": args.deactivation_width * l_de}
                         if smooth else "off"),
        "n_grains": int(model.n_matrix),
        "input": str(args.file),
    }
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    k = np.arange(2, n_passes + 1)
    a1.plot(k, wear * 1e6, "o", color="k", label="data")
    a1.plot(k, fit.wear * 1e6, "s-", label="jaxwear at the fit")
    a1.set_xlabel("pass")
    a1.set_ylabel("wear depth h_s - h_1 (um)")
    a1.set_xticks(k)
    a1.set_title(", ".join(f"{n} = {fit.params[n] / 1e9:.3g} GPa" for n in names), fontsize=9)
    a1.legend(fontsize=8)
    a2.semilogy([h["cost"] for h in fit.history], "o-")
    a2.set_xlabel("accepted iterate")
    a2.set_ylabel("cost (half the sum of squared residuals)")
    a2.set_title(f"{fit.solver}: {fit.n_forward} forward + {fit.n_tangent} tangent runs",
                 fontsize=9)
    fig.tight_layout()
    print(f"{'parameter':<11}{'value':>14}{'stderr':>14}  unit")
    for n in names:
        se = payload["stderr"][n]
        print(f"{n:<11}{fit.params[n]:14.6g}{se if se is not None else 'none':>14}  Pa")
    for k, (a, b) in enumerate(zip(fit.wear, wear, strict=True)):
        print(f"h{k + 2} - h1: {a * 1e6:.4f} um (data {b * 1e6:.4f} um)")
    _finish(target, payload, fig)
    return 0


def _wear_arguments(w: argparse.ArgumentParser) -> None:
    w.add_argument("file", type=Path, metavar="FILE.csv", help="CSV with a header row")
    w.add_argument("--reading", choices=("consistent", "printed", "both"), default="consistent",
                   help="attack-angle reading of B.38: a_d/r_d* (default) or as printed; both "
                   "(rates file only)")
    w.add_argument("--fluid", choices=("newtonian", "slurry"), default=None,
                   help="film: the HBP SF 32 %% slurry itself (generalised film, the report's; "
                   "the default for a rates file) or its Newtonian equivalent (B.30; the "
                   "default for height curves, whose fit compiles the transient's reverse-mode "
                   "Jacobian: minutes more on the slurry)")
    w.add_argument("--max-steps", type=_positive_int, default=30, metavar="N",
                   help="Levenberg-Marquardt iteration cap (default: 30; a rates file's "
                   "refinement from the map takes at most 10)")
    w.add_argument("--out", type=Path, metavar="DIR", help=_OUT_HELP)
    w.add_argument("--cavitation", choices=("none", "jfo", "both"), default="none",
                   help="rates file only: NoCavitation (p+, the thesis's, default), JFO, or both")
    w.add_argument("--grid", choices=_WEAR_GRIDS, default="report",
                   help="rates file only: the film grid of the NoCavitation map and fit: the "
                   "report's 80^2 (default; its rates within 0.8 %% of their grid limits, "
                   "benchmarks/results/wear_convergence.md), the wear study's level 0, 48^2, "
                   "or a coarse 24^2 (seconds)")
    w.add_argument("--starts", type=_positive_int, default=3, metavar="K",
                   help="rates file only: refine from the K best map nodes and keep the best "
                   "fit (default 3; stops at the first that fits)")
    w.add_argument("--jfo-grid", choices=_WEAR_GRIDS, default="coarse",
                   help="rates file only: the film grid of the JFO map and fit (default "
                   "coarse, 24^2: a JFO transient costs 6x a NoCavitation one at the thesis's "
                   "parameters and up to ~100x where the wear is fast, measured: 43 s on 24^2, "
                   "minutes on 48^2)")
    w.add_argument("--map-size", type=_positive_int, default=5, metavar="N",
                   help="rates file only: N x N points of the misfit map over H* in [0.3, 30] "
                   "GPa and r_d* (log-spaced; default 5: 25 transients per cavitation model)")


def _unique_columns(path, header, names) -> None:
    """Refuse a header that names one of `names` twice (csv keeps the last one silently)."""
    for name in names:
        lines = [i + 1 for i, h in enumerate(header) if h == name]
        if len(lines) > 1:
            raise InputError(f"{path}: column {name!r} appears {len(lines)} times in the header "
                             f"(columns {', '.join(map(str, lines))}); keep one")


_RATE_COLUMNS = ("pwr_um_per_m", "pwr_sigma_um_per_m", "cwr_um_per_m", "cwr_sigma_um_per_m",
                 "stage_end_s", "sliding_speed_m_per_s")
#: the map's axes: H* (Pa) and the consistent reading's r_d* (m), log-spaced; the printed
#: reading's r_d* at the same transients is sqrt(r_d* x 1 um) (multiscale.py)
_MAP_H = (0.3e9, 30e9)
_MAP_R = (2e-9, 0.5e-6)


#: the film grids of the rates-file fit: the report's (the wear study's level 1), the study's
#: level 0, and the former coarse grid (2.25 mm square, h_min 8 um: the tip is not resolved)
_WEAR_GRIDS = ("report", "level0", "coarse")
_GRID_TEXT = {"report": "80x80 graded grid (the report's: h_min 2 um, growth 1.15, 3 mm square)",
              "level0": "48x48 graded grid (the wear study's level 0: h_min 4 um, growth 1.3, "
                        "3 mm square)",
              "coarse": "24x24 graded grid (h_min 8 um, growth 1.4, 2.25 mm square)"}


def _wear_film(fluid, speed, quick, grid_name="coarse"):
    import jaxwear as jw

    from .report.wear import _wear_grid

    b = 187.5e-6
    if grid_name in ("report", "level0"):  # the report's grid levels (report/wear.py)
        grid = _wear_grid(1 if grid_name == "report" else 0)
    else:
        half = 6 * b
        grid = jw.Grid.graded(-half, half, -half, half, h_min=8e-6, growth=1.4, h_max=half / 5,
                              multiple=8)
    slurry = jw.Papanastasiou(61.01, 5.26, 0.48, 2.0)
    rheology = slurry if fluid == "slurry" else jw.Newtonian(
        float(jw.newtonian_equivalent_viscosity(slurry, 0.0, speed, 80e-6)))
    n_quad = 2 if quick else 3
    return jw.ReynoldsProblem(grid, jw.thesis_gap(), rheology, 0.0, speed, n_quad=n_quad)


def _reading_radius(reading: str, r_consistent: float) -> float:
    """r_d* (m) of `reading` for the consistent reading's `r_consistent`: the printed B.38 at
    sqrt(r x 1 um) is the consistent one at r (the same law, multiscale.py)."""
    return float(r_consistent) if reading == "consistent" else float(
        np.sqrt(r_consistent * 1e-6))


def _tip_flag(grid, gap) -> dict:
    """Whether the film grid resolves the gap at the diamond tip (``jw.tip_resolution``), for
    fit.json; a grid that does not is said on stderr, one line (a flag, not a refusal: the
    coarse grid is the calibration's choice for speed)."""
    import jaxwear as jw

    res = jw.tip_resolution(grid, gap)
    if not res.resolved:
        print(f"warning: {res.message()}", file=sys.stderr)
    return {"cell_m": float(res.cell[0]), "length_m": float(res.length[0]),
            "ratio": float(res.ratio[0]), "max_ratio": res.max_ratio,
            "resolved": res.resolved}


def _wear_rates(args, header, rows) -> int:
    """Misfit map and fits of (H*, r_d*) to measured PWR, CWR (a rates file, one row)."""
    _unique_columns(args.file, header, _RATE_COLUMNS)
    cols = {c: _column(args.file, header, rows, c, "um/m" if "um" in c else "s or m/s")
            for c in _RATE_COLUMNS}
    if len(rows) != 1:
        raise InputError(f"{args.file}: a rates file holds one row (found {len(rows)})")
    v = {c: float(x[0]) for c, x in cols.items()}
    target = (v["pwr_um_per_m"] * 1e-6, v["cwr_um_per_m"] * 1e-6)
    sigma = (v["pwr_sigma_um_per_m"] * 1e-6, v["cwr_sigma_um_per_m"] * 1e-6)
    t_m, speed = v["stage_end_s"], v["sliding_speed_m_per_s"]
    room = 0.5 * 375e-6 - (80e-6 - 0.8e-6)
    if target[0] * speed * t_m > room:
        raise InputError(f"{args.file}: PWR {target[0] * 1e6:.4g} um/m over {speed * t_m:.4g} m "
                         f"is {target[0] * speed * t_m * 1e6:.4g} um of protrusion, more than the "
                         f"{room * 1e6:.4g} um that expose half of the Tab. B-4 diamond")
    target_dir = _output_dir(args.file, args.out)
    import jaxwear as jw

    from ._macro.wear.calibration import misfit_map, refine_fit

    fluid = args.fluid or "slurry"
    problems = {cav: _wear_film(fluid, speed, quick=True, grid_name=g)
                for cav, g in (("none", args.grid), ("jfo", args.jfo_grid))}
    cavs = {"none": ("none",), "jfo": ("jfo",), "both": ("none", "jfo")}[args.cavitation]
    readings = ("consistent", "printed") if args.reading == "both" else (args.reading,)
    n = args.map_size
    H = np.geomspace(*_MAP_H, n)
    R = np.geomspace(*_MAP_R, n)
    entries, maps = [], []
    for cav in cavs:
        cavitation = jw.JFOCavitation() if cav == "jfo" else jw.NoCavitation()
        law = jw.MultiscaleWearLaw(attack_angle_law="consistent")
        problem = problems[cav]
        t0 = time.perf_counter()
        # one line a stage on stderr (the bars show only on a terminal): the command runs
        # for minutes
        print(f"{cav} cavitation: misfit map, {n * n} transients on the "
              f"{problem.grid.nx}x{problem.grid.ny} film ...", file=sys.stderr, flush=True)
        m, model = misfit_map(problem, law, *target, sigma_pwr=sigma[0], sigma_cwr=sigma[1],
                              H_star=H, r_d=R, t_m=t_m, cavitation=cavitation,
                              desc=f"misfit map ({cav} cavitation)")
        chi2 = np.where(m.ok, m.chi2, np.inf)
        if not np.any(np.isfinite(chi2)):
            raise RuntimeError(f"every transient of the misfit map failed ({cav} "
                               "cavitation): see the map's ranges")
        i, j = np.unravel_index(int(np.argmin(chi2)), chi2.shape)
        print(f"{cav} cavitation: map done in {time.perf_counter() - t0:.0f} s (best chi^2 "
              f"{chi2[i, j]:.3g}); refining ...", file=sys.stderr, flush=True)
        # refinements in the consistent reading's parameters: the printed reading at r is the
        # consistent one at r^2 / 1 um (the same transients), so its fit is this one with
        # r_p = sqrt(r x 1 um) and, by the delta method, se(r_p) / r_p = se(r) / (2 r).
        # From the `--starts` best map nodes (default 3), the best fit kept: the valley is
        # curved and the rates carry the adaptive steps' noise, so a refinement from the best
        # node alone can stall where a fit exists between other nodes (measured on the 80^2
        # film: from the best node, 10 rejected steps at PWR +4.2 sigma)
        flat = np.argsort(chi2, axis=None)
        starts = [np.unravel_index(int(k), chi2.shape) for k in flat[:args.starts]
                  if np.isfinite(chi2.flat[int(k)])]
        tried, best = [], None
        for a, c in starts:
            p_k, se_k, r_k, ok_k, steps_k = refine_fit(
                model, (H[a], R[c]), target, sigma, max_steps=min(args.max_steps, 10),
                desc=f"fit ({cav} cavitation, start {len(tried) + 1} of {len(starts)})")
            tried.append({"start": {"H_star": float(H[a]), "r_d": float(R[c])},
                          "params": {"H_star": float(p_k[0]), "r_d": float(p_k[1])},
                          "chi2": float(r_k @ r_k), "fits": bool(ok_k), "steps": int(steps_k)})
            if best is None or float(r_k @ r_k) < float(best[2] @ best[2]):
                best = (p_k, se_k, r_k, ok_k, steps_k)
            if ok_k:
                break
        p, se, r, ok, steps = best
        wall = time.perf_counter() - t0  # the map and the fit, compilation included
        print(f"{cav} cavitation: fit done, {steps} steps, {wall:.0f} s in all",
              file=sys.stderr, flush=True)
        grid_name = args.grid if cav == "none" else args.jfo_grid
        tip = _tip_flag(problem.grid, problem.gap)
        for reading in readings:
            # the printed reading at r is the consistent one at r^2 / 1 um (same transients)
            r_axis = R if reading == "consistent" else np.sqrt(R * 1e-6)
            maps.append((cav, reading, m, r_axis))
            r_fit = _reading_radius(reading, float(p[1]))
            se_r = float(se[1]) if reading == "consistent" else 0.5 * r_fit * float(se[1] / p[1])
            entry = {"cavitation": cav, "attack_angle_law": reading,
                     "map_best": {"H_star": float(H[i]), "r_d": float(r_axis[j]),
                                  "PWR": float(m.pwr[i, j]), "CWR": float(m.cwr[i, j]),
                                  "chi2": float(chi2[i, j])}}
            entry.update({
                "fits": bool(ok),
                "params": {"H_star": float(p[0]), "r_d": r_fit},
                "stderr": {"H_star": _finite_or_none(float(se[0])),
                           "r_d": _finite_or_none(se_r)},
                "residual_sigma": {"PWR": float(r[0]), "CWR": float(r[1])},
                "fitted_rates": {"PWR": float(target[0] + r[0] * sigma[0]),
                                 "CWR": float(target[1] + r[1] * sigma[1])},
                "steps": int(steps),
                "refinements": [dict(t, **{k: dict(t[k], r_d=_reading_radius(
                    reading, t[k]["r_d"])) for k in ("start", "params")}) for t in tried],
                "grid": _GRID_TEXT[grid_name],
                "tip_resolution": tip,
                "wall_time_s": wall})
            if reading == "printed":
                entry["refined_as"] = ("the consistent reading's fit, r_d mapped to sqrt(r_d x "
                                       "1 um): the same law")
            entries.append(entry)
    payload = {
        "model": "multiscale_wear",
        "units": {"H_star": "Pa", "r_d": "m", "PWR": "m/m", "CWR": "m/m"},
        "measured": {"PWR": {"value": target[0], "stderr": sigma[0]},
                     "CWR": {"value": target[1], "stderr": sigma[1]},
                     "stage_end_s": t_m, "sliding_speed_m_per_s": speed},
        "film": f"{fluid} (Tab. B-2 HBP, m = 2 s), Tab. B-4 geometry; the grid of each "
                "fit under its 'grid'; the report's film settings (2 Gauss points per face, "
                "4 film points, film rtol 1e-7), the step control at rtol 1e-2 (the report's "
                "1e-3 moves PWR by < 1e-4 and CWR by < 1.7 %, a fifth of the rates' sigmas)",
        "protrusion": "read at the crater's bottom (jw.crater_height, the report's PWR)",
        "clearance": "read L_D = 375 um upstream of the tip",
        "fits": entries,
        "map": "wear_map.csv, wear_map.png",
        "input": str(args.file),
    }
    _write_wear_map(target_dir, payload, maps, entries)
    return 0


def _wear_map_figure(panels):
    """The misfit maps as a figure: one panel per (cavitation, reading), log10 chi^2 over
    (r_d*, H*) with the zero contours of the PWR (solid) and CWR (dashed) residuals and the
    fit (star: fits, cross: no fit). `panels`: dicts with `cavitation`, `reading`, `H` (Pa),
    `r` (m), `chi2`, `residual` ``(2, nH, nr)``, `ok`, `fit` ((H*, r_d*) of the fit), `fits`,
    `grid` (its label). Drawn by ``fit wear`` and by the report from the map's CSV."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cavs = list(dict.fromkeys(p["cavitation"] for p in panels))
    readings = list(dict.fromkeys(p["reading"] for p in panels))
    fig, axes = plt.subplots(len(cavs), len(readings), figsize=(5.2 * len(readings),
                                                                4.4 * len(cavs)),
                             squeeze=False)
    for p in panels:
        ax = axes[cavs.index(p["cavitation"]), readings.index(p["reading"])]
        X, Y = np.meshgrid(np.asarray(p["r"]) * 1e6, np.asarray(p["H"]) / 1e9)
        ok = np.asarray(p["ok"], bool)
        # chi^2 floored at 1e-6 (an exact node, e.g. rates generated by the model, is 0)
        c = ax.pcolormesh(X, Y, np.log10(np.maximum(np.where(ok, p["chi2"], np.nan), 1e-6)),
                          shading="nearest", cmap="viridis")
        fig.colorbar(c, ax=ax, label="log10 chi^2 (PWR and CWR, in sigmas)")
        for q, style in ((p["residual"][0], "-"), (p["residual"][1], "--")):
            q = np.where(ok, q, np.nan)
            if np.isfinite(q).sum() >= 4 and np.nanmin(q) < 0 < np.nanmax(q):
                ax.contour(X, Y, q, levels=[0.0], colors="w", linestyles=style)
        ax.plot(p["fit"][1] * 1e6, p["fit"][0] / 1e9, "r*" if p["fits"] else "rx", ms=10)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("r_d* (um)")
        ax.set_ylabel("H* (GPa)")
        label = "p+ (NoCavitation)" if p["cavitation"] == "none" else "JFO cavitation"
        ax.set_title(f"{label}, {p['reading']} B.38: {'fits' if p['fits'] else 'no fit'}, "
                     f"{p['grid']}\n(white: PWR matched -, CWR matched --)", fontsize=9)
    fig.tight_layout()
    return fig


def _write_wear_map(target_dir, payload, maps, entries) -> None:
    """Write fit.json, wear_map.csv and wear_map.png, and print the table (rates file)."""
    import matplotlib.pyplot as plt

    lines = ["cavitation,attack_angle_law,H_star_Pa,r_d_m,PWR_m_per_m,CWR_m_per_m,"
             "residual_PWR_sigma,residual_CWR_sigma,chi2,transient_ok,steps"]
    panels = []
    for k, (cav, reading, m, r_axis) in enumerate(maps):
        res = m.residual
        for i in range(m.H_star.size):
            for j in range(r_axis.size):
                lines.append(f"{cav},{reading},{m.H_star[i]:.6g},{r_axis[j]:.6g},"
                             f"{m.pwr[i, j]:.6g},{m.cwr[i, j]:.6g},{res[0, i, j]:.6g},"
                             f"{res[1, i, j]:.6g},{m.chi2[i, j]:.6g},{int(m.ok[i, j])},"
                             f"{int(m.steps[i, j])}")
        e = entries[k]
        panels.append(dict(cavitation=cav, reading=reading, H=m.H_star, r=r_axis, chi2=m.chi2,
                           residual=res, ok=m.ok, fits=e["fits"],
                           fit=(e["params"]["H_star"], e["params"]["r_d"]),
                           grid=e.get("grid", "").split(" (")[0]))
    fig = _wear_map_figure(panels)
    target_dir.mkdir(parents=True, exist_ok=True)
    (target_dir / "wear_map.csv").write_text("\n".join(lines) + "\n")
    fig.savefig(target_dir / "wear_map.png", dpi=120)
    plt.close(fig)
    (target_dir / "fit.json").write_text(json.dumps(payload, indent=2) + "\n")
    print(f"{'cavitation':<11}{'B.38':<12}{'fits':<6}{'H* (Pa)':>12}{'+-':>10}{'r_d* (m)':>12}"
          f"{'+-':>10}{'PWR (sig)':>10}{'CWR (sig)':>10}")
    for e in entries:
        se = e["stderr"]
        print(f"{e['cavitation']:<11}{e['attack_angle_law']:<12}{str(e['fits']):<6}"
              f"{e['params']['H_star']:12.4g}{se['H_star'] or float('inf'):10.2g}"
              f"{e['params']['r_d']:12.4g}{se['r_d'] or float('inf'):10.2g}"
              f"{e['residual_sigma']['PWR']:10.3g}{e['residual_sigma']['CWR']:10.3g}")
    print(f"wrote {target_dir / 'fit.json'}, {target_dir / 'wear_map.csv'} and "
          f"{target_dir / 'wear_map.png'}")


def _wear(args) -> int:
    """Fit H_star and r_d of the multiscale wear law to measured protrusion and clearance."""
    header, rows = _read_csv(args.file)
    if "pwr_um_per_m" in header:
        return _wear_rates(args, header, rows)
    _unique_columns(args.file, header, ("sliding_distance_m", "protrusion_um", "clearance_um"))
    s = _column(args.file, header, rows, "sliding_distance_m", "m", positive=False)
    hp = _column(args.file, header, rows, "protrusion_um", "um")
    hc = _column(args.file, header, rows, "clearance_um", "um")
    if np.any(s < 0) or np.any(np.diff(s) <= 0):
        raise InputError(f"{args.file}: column 'sliding_distance_m' must be >= 0 and strictly "
                         "increasing (m)")
    if s.size < 3:
        raise InputError(f"{args.file}: {s.size} rows; at least 3 are needed (two rates and "
                         "their standard errors from the straight-line fits)")
    target = _output_dir(args.file, args.out)
    rates = {}
    for name, h in (("PWR", hp * 1e-6), ("CWR", hc * 1e-6)):
        A = np.vstack([s, np.ones_like(s)]).T
        coef, res, *_ = np.linalg.lstsq(A, h, rcond=None)
        r = h - A @ coef
        s2 = float(r @ r) / max(s.size - 2, 1)
        se = math.sqrt(s2 * np.linalg.inv(A.T @ A)[0, 0])
        if not coef[0] > 0:
            raise InputError(f"{args.file}: the {name} column does not grow with the sliding "
                             f"distance (slope {coef[0]:.3g} m/m); nothing to fit")
        rates[name] = (float(coef[0]), max(se, 1e-3 * float(coef[0])))
    room = 0.5 * 375e-6 - (80e-6 - 0.8e-6)  # max_protrusion (L_D / 2) - (h_c0 - delta_D), m
    if rates["PWR"][0] * float(s[-1]) > room:
        raise InputError(
            f"{args.file}: the measured protrusion grows by {rates['PWR'][0] * s[-1] * 1e6:.4g} "
            f"um over {s[-1]:.4g} m (PWR {rates['PWR'][0] * 1e6:.4g} um/m), more than the "
            f"{room * 1e6:.4g} um that expose half of the Tab. B-4 diamond (it would be pulled "
            "out): not a polishing-stage curve; valid range PWR * distance <= "
            f"{room * 1e6:.4g} um")
    import jaxwear as jw

    from ._macro.wear.calibration import fit_wear_law

    b = 187.5e-6
    half = 6 * b
    grid = jw.Grid.graded(-half, half, -half, half, h_min=8e-6, growth=1.4, h_max=half / 5,
                          multiple=8)
    slurry = jw.Papanastasiou(61.01, 5.26, 0.48, 2.0)
    rheology = slurry if (args.fluid or "newtonian") == "slurry" else jw.Newtonian(
        float(jw.newtonian_equivalent_viscosity(slurry, 0.0, 2.67, 80e-6)))
    problem = jw.ReynoldsProblem(grid, jw.thesis_gap(), rheology, 0.0, 2.67)
    t_m = float(s[-1]) / 2.67
    law = jw.MultiscaleWearLaw(attack_angle_law=args.reading)
    f = fit_wear_law(problem, law, rates["PWR"][0], rates["CWR"][0],
                     sigma_pwr=rates["PWR"][1], sigma_cwr=rates["CWR"][1], t_m=t_m,
                     max_steps=args.max_steps)
    if not f.converged:
        raise RuntimeError(f"the wear-law fit did not converge within {args.max_steps} "
                           "Levenberg-Marquardt steps (see --max-steps)")
    sol = jw.solve_wear(problem, f.law, t_m, save_times=np.linspace(0.0, t_m, 9), throw=False)
    if sol.result != jw.RESULTS.successful:
        raise RuntimeError(f"the wear transient at the fitted parameters failed: "
                           f"{jw.RESULTS[sol.result]}")
    ss = np.asarray(sol.sliding_distance)
    payload = {
        "model": "multiscale_wear",
        "params": {k: float(v) for k, v in f.params.items()},
        "stderr": {k: _finite_or_none(v) for k, v in f.stderr.items()},
        "units": {"H_star": "Pa", "r_d": "m"},
        "attack_angle_law": args.reading,
        "measured": {k: {"value": v[0], "stderr": v[1], "unit": "m/m"} for k, v in rates.items()},
        "fitted_rates": f.model,
        "film": f"{args.fluid or 'newtonian'}, {grid.nx}x{grid.ny} graded grid, Tab. B-4 "
                "geometry, 2.67 m/s",
        "tip_resolution": _tip_flag(grid, problem.gap),
        "steps": int(f.steps),
        "input": str(args.file),
    }
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.plot(s, hp, "o", color="C0", label="protrusion (data)")
    ax.plot(s, hc, "s", color="C1", label="clearance (data)")
    h0 = np.interp(0.0, s, hp) if s[0] > 0 else hp[0]
    ax.plot(ss, h0 + (np.asarray(sol.protrusion_height()) - float(sol.protrusion_height()[0]))
            * 1e6, "-", color="C0", label="fitted model")
    h0c = np.interp(0.0, s, hc) if s[0] > 0 else hc[0]
    ax.plot(ss, h0c + (np.asarray(sol.clearance_height()) - float(sol.clearance_height()[0]))
            * 1e6, "-", color="C1")
    ax.set_xlabel("sliding distance (m)")
    ax.set_ylabel("height below the diamond tip (um)")
    ax.set_title(f"{args.file.name}: H* = {f.params['H_star'] / 1e9:.3g} GPa, "
                 f"r_d* = {f.params['r_d'] * 1e6:.3g} um ({args.reading} B.38)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _write(target, payload, fig)
    plt.close(fig)
    for k, v in payload["params"].items():
        se = payload["stderr"][k]
        print(f"{k:<8}{v:14.6g}{se if se is not None else float('inf'):14.5g}  "
              f"{payload['units'][k]}")
    print(f"wrote {target / 'fit.json'} and {target / 'fit.png'}")
    return 0


class _Command(NamedTuple):
    """One subcommand: its one-line help, its description, the function that adds its
    arguments to its parser and the function that runs it (returns the exit code)."""

    help: str
    description: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


#: The subcommands, in the order ``--help`` lists them. A new one is one entry here.
_COMMANDS: dict[str, _Command] = {
    "rheology": _Command(
        help="fit a flow curve: columns shear_rate (1/s), shear_stress (Pa), or a TRIOS or "
        "RheoCompass export",
        description="Fit a flow-curve model to columns shear_rate (1/s) and shear_stress (Pa) "
        "of a CSV, or to the flow step of a TA Instruments TRIOS text/CSV or Anton Paar "
        "RheoCompass CSV/TXT export (layout detected, units converted from its units row).",
        arguments=_rheology_arguments,
        run=_rheology,
    ),
    "scratch": _Command(
        help="fit the multi-pass scratch hardening law: columns pass and residual_depth (m) "
        "or scratch_hardness (Pa)",
        description="Fit H_s = H_star + delta_H exp(-kappa n) to multi-pass scratch data.",
        arguments=_scratch_arguments,
        run=_scratch,
    ),
    "czm": _Command(
        help="fit the cohesive law (p_lim, p_res, optionally the indenter's cohesion) to "
        "multi-pass scratch wear depths through the numerical scratch: columns pass, "
        "wear_depth_um or residual_depth_um",
        description="Fit the cohesive law's p_lim and p_res (Pa; optionally the indenter "
        "contact's cohesion Gamma) to the wear depths h_s - h_1 of a multi-pass scratch "
        "(C.25-C.26) by gradient through jaxwear's numerical scratch.",
        arguments=_czm_arguments,
        run=_czm,
    ),
    "wear": _Command(
        help="fit H_star and r_d of the multiscale wear law through the core-drill transient: "
        "columns sliding_distance_m, protrusion_um, clearance_um",
        description="Fit the wear law's H_star (Pa) and r_d (m) to measured protrusion and "
        "clearance heights (um) against sliding distance (m), through the wear transient.",
        arguments=_wear_arguments,
        run=_wear,
    ),
}


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 no convergence, 2 bad input).

    Every error is one line on stderr, ``error: ...``; ``--help`` exits with code 0.
    """
    try:
        args = _parser().parse_args(argv)
    except InputError as exc:  # an option error, from _Parser.error
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        return _COMMANDS[args.command].run(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # checks inside the fitting functions
        print(f"error: {args.file}: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"error: {args.file}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    from ._compilation_cache import enable_compilation_cache

    enable_compilation_cache()
    sys.exit(main())
