"""The RVE wear scene (thesis C.1-C.2) from a TOML file: geometry, laws, loading, duration, outputs.

Every value is SI (m, Pa, Pa/m, 1/Pa, kg/m^3, m/s, s) and every key optional; the defaults are a
reduced RVE with the thesis's dimensionless groups (``docs/mesoscale_engine.md``): the bonds'
interface is Tab. C-5's (k0 = 1e18 Pa/m, p_lim 800 MPa, ``delta_res = 2.5 p_lim / k0`` =
0.002 um) in series with the grains' spring ``k_e`` that gives the matrix E_m / 100
(``1 / k_e = 1.06 d_m / E - 1 / k0``; ``[bond] k0 = 0``: one spring ``k0 = E / (1.06 d_m)``),
p_n = 3.4 MPa, v_t = 50 m/s, rho_d = 27 kg/m^3, a flat workpiece
(``[workpiece] amplitude = 0``; > 0: a sinusoidal profile of that amplitude and `wavelength`,
:func:`jaxwear._meso.engine.profile.sinusoid_profile`). Unknown sections or keys are
refused (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib

import numpy as np

from ..._validation import check_positive, check_range

__all__ = [
    "SceneConfig",
    "load_scene",
    "build_scene",
    "scene_digest",
    "check_no_overlap",
    "DEFAULTS",
    "THESIS_SCRATCH",
    "CALIBRATION_SCRATCH",
]

DEFAULTS: dict[str, dict[str, float | int]] = {
    "scene": {"seed": 1, "steps": 20000, "save_every": 1000},
    "matrix": {
        "length": 40e-6,
        "thickness": 8e-6,
        "base_thickness": 30e-6,
        "mean_diameter": 2.3e-6,
        "cv": 0.54,
        "node_spacing": 0.25e-6,
        "density": 8900.0,
        "ks_tolerance": 0.1,
    },
    "debris": {
        "n_grains": 10,
        "thickness": 12e-6,
        "mean_diameter": 10e-6,
        "std": 2.7e-6,
        "n_nodes": 64,
        "cutoff": 16,
        "density": 27.0,
        "solid_fraction": 0.5,
        "gap": 0.2e-6,
    },
    "bond": {
        "youngs_modulus": 2.11e9,
        "k0": 1e18,
        "p_lim": 800e6,
        "delta_ratio": 2.5,
        "p_res": 0.0,
        "p_f": 10e6,
        "dD_f": 1e-7,
        "nt_ratio": 1.0,
        "damping_ratio": 0.1,
        "base_fatigue_ratio": 1.0,
    },
    "friction": {"k0": 0.0, "mu_matrix": 0.3, "mu_debris": 0.3, "zeta": 0.1},
    "loading": {"pressure": 3.4e6, "velocity": 50.0, "workpiece_mass": 0.0},
    "workpiece": {"amplitude": 0.0, "wavelength": 10e-6, "points_per_wavelength": 32},
    # the numerical scratch test (C.3.2): passes = 0, a wear scene; > 0, the indenter's passes
    # over a matrix without debris (zeros below: the defaults named in SCRATCH_KEYS)
    "scratch": {
        "passes": 0,
        "radius": 100e-6,
        "load": 0.0,
        "velocity": 200.0,
        "mass": 0.0,
        "k0": 0.0,
        "cohesion": 4.5e9,
        "mu": 0.0,
        "spacing": 0.0,
        "ramp": 0.1,
        "damping_ratio": 1.0,
        "deactivation": 1.0,
        "record_every": 10,
        "skip_first": 0.3,
    },
    "numerics": {
        "dt_safety": 0.2,
        "mass_scale": 1.0,
        "capacity": 24,
        "cell_capacity": 24,
        "cell_capacity_matrix": 64,
    },
}
_UNITS = {
    "length": "m",
    "thickness": "m",
    "base_thickness": "m",
    "mean_diameter": "m",
    "node_spacing": "m",
    "density": "kg/m^3",
    "std": "m",
    "gap": "m",
    "youngs_modulus": "Pa",
    "k0": "Pa/m",
    "p_lim": "Pa",
    "p_res": "Pa",
    "p_f": "Pa",
    "dD_f": "1/Pa",
    "pressure": "Pa",
    "velocity": "m/s",
    "workpiece_mass": "kg/m",
    "amplitude": "m",
    "wavelength": "m",
    "radius": "m",
    "load": "N/m",
    "mass": "kg/m",
    "cohesion": "Pa",
    "spacing": "m",
}
# what a zero means in [scratch]
SCRATCH_KEYS = {
    "load": "the 2D load of equal Hertz peak pressure as the thesis's 10 N experiment "
    "(jaxwear.hertz_equivalent_load_2d(): 4.93e5 N/m)",
    "mass": "a diamond disc, 3520 kg/m^3 x pi R^2",
    "k0": "the bonds' node pair stiffness k_s (the interface in series with the grain)",
    "spacing": "[matrix] node_spacing",
    "damping_ratio": "(not a zero default) 1: the indenter's vertical mode critically damped",
    "deactivation": "no deactivation (l_de = inf); > 0: l_de = deactivation x d_m, vertical",
}
# the thesis's numerical scratch (C.3.2, Tab. C-9, C-11): real modulus, 40 um of matrix; the
# damage monotonic only (dD_f = 0): C.3.2.2 limits the scratch's law to p_lim and p_res, and
# Tab. C-9's 0.003 MPa^-1 at GPa pressures breaks every bond of the matrix as the load rises
# (measured: 3263 of 3263 bond nodes at D = 1 within the first pass, 168 grains)
THESIS_SCRATCH = {
    "matrix": {"length": 200e-6, "thickness": 40e-6},
    "debris": {"n_grains": 0},
    "bond": {"youngs_modulus": 211e9, "k0": 1e20, "p_lim": 12e9, "p_res": 6e9, "p_f": 10e6,
             "dD_f": 0.0, "delta_ratio": 2e-9 / (12e9 / 1e20)},
    "scratch": {"passes": 3},
}


# the scene `python -m jaxwear.fit czm` calibrates on by default: the thesis's scratch on a
# matrix of 40 x 10 um (75 grains) with nodes every 0.5 um, so that a fit's dozen scratches take
# minutes on a CPU (docs/numerical_scratch.md, "Calibration by gradient")
CALIBRATION_SCRATCH = {
    **{k: dict(v) for k, v in THESIS_SCRATCH.items()},
    "matrix": {"length": 40e-6, "thickness": 10e-6, "node_spacing": 0.5e-6},
}


# counts: whole numbers (a TOML float such as 1e4 is accepted when it is one; 2.5 is refused)
_INTEGER_KEYS = {
    "scene": ("seed", "steps", "save_every"),
    "debris": ("n_grains", "n_nodes", "cutoff"),
    "workpiece": ("points_per_wavelength",),
    "scratch": ("passes", "record_every"),
    "numerics": ("capacity", "cell_capacity", "cell_capacity_matrix"),
}


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """A scene: ``values[section][key]`` with every default filled in (SI)."""

    values: dict

    def __getitem__(self, section):
        return self.values[section]


def load_meso_scene(source: str | dict) -> SceneConfig:
    """Read a scene from a TOML file path (or a dict of sections) and validate it.

    Raises ``ValueError`` naming the section, key, value, unit and valid range on bad input.
    """
    if isinstance(source, dict):
        raw = source
    else:
        try:
            with open(source, "rb") as fh:
                raw = tomllib.load(fh)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"scene file {source}: not valid TOML ({e})") from None
    values = {s: dict(d) for s, d in DEFAULTS.items()}
    for sec, d in raw.items():
        if sec not in DEFAULTS or not isinstance(d, dict):
            raise ValueError(
                f"unknown section [{sec}] in the scene: valid sections are {', '.join(DEFAULTS)}"
            )
        for k, v in d.items():
            if k not in DEFAULTS[sec]:
                raise ValueError(
                    f"unknown key {k} in [{sec}]: valid keys are {', '.join(DEFAULTS[sec])}"
                )
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"[{sec}] {k} = {v!r} must be a number")
            if k in _INTEGER_KEYS.get(sec, ()):
                v = _whole(sec, k, v)
            values[sec][k] = v
    _validate(values)
    return SceneConfig(values)


load_scene = load_meso_scene  # the name inside the engine


def _whole(sec, k, v):
    if not math.isfinite(v) or v != math.floor(v):
        raise ValueError(f"[{sec}] {k} = {v!r} must be a whole number (a count)")
    return int(v)


def scene_digest(cfg: SceneConfig | dict) -> str:
    """SHA-256 (hex) of a resolved scene, every value but ``[scene] steps`` (the run's length,
    which a resumed run may extend): a checkpoint carries it, so that a checkpoint of another
    scene (other pressure, density, seed, ...) is refused even when its arrays have the same
    shapes. Numbers enter as ``repr(float(v))`` (3.4e6 and 3400000 are the same scene)."""
    values = cfg.values if isinstance(cfg, SceneConfig) else cfg
    flat = {
        f"{sec}.{k}": repr(float(v))
        for sec, d in values.items()
        for k, v in d.items()
        if (sec, k) != ("scene", "steps")
    }
    return hashlib.sha256(json.dumps(flat, sort_keys=True).encode()).hexdigest()


def _validate(v):
    def name(sec, k):
        return f"[{sec}] {k}"

    for sec, k in [
        ("matrix", "length"),
        ("matrix", "thickness"),
        ("matrix", "base_thickness"),
        ("matrix", "mean_diameter"),
        ("matrix", "node_spacing"),
        ("matrix", "density"),
        ("debris", "thickness"),
        ("debris", "mean_diameter"),
        ("debris", "density"),
        ("bond", "youngs_modulus"),
        ("bond", "p_lim"),
        ("loading", "velocity"),
    ]:
        check_positive(name(sec, k), v[sec][k], _UNITS.get(k, ""))
    check_range(name("scene", "steps"), v["scene"]["steps"], 1, 1e10, unit="steps")
    check_range(
        name("scene", "save_every"), v["scene"]["save_every"], 1, v["scene"]["steps"], unit="steps"
    )
    if v["scene"]["steps"] % v["scene"]["save_every"]:
        raise ValueError(
            f"[scene] steps = {v['scene']['steps']} must be a multiple of [scene] save_every = "
            f"{v['scene']['save_every']} (steps)"
        )
    check_range(name("matrix", "cv"), v["matrix"]["cv"], 0.0, 3.0, unit="-", lo_open=True)
    check_range(name("debris", "n_grains"), v["debris"]["n_grains"], 0, 1e5, unit="grains")
    check_range(
        name("debris", "solid_fraction"),
        v["debris"]["solid_fraction"],
        0.0,
        0.9,
        unit="-",
        lo_open=True,
    )
    check_range(name("debris", "n_nodes"), v["debris"]["n_nodes"], 16, 4096, unit="nodes")
    check_range(
        name("bond", "delta_ratio"), v["bond"]["delta_ratio"], 1.0, 1e6, unit="-", lo_open=True
    )
    for k in ("p_res", "p_f", "dD_f", "k0"):
        check_range(name("bond", k), v["bond"][k], 0.0, math.inf, unit=_UNITS[k])
    check_range(name("bond", "damping_ratio"), v["bond"]["damping_ratio"], 0.0, 10.0, unit="-")
    check_range(
        name("bond", "base_fatigue_ratio"), v["bond"]["base_fatigue_ratio"], 0.0, math.inf, unit="-"
    )
    check_range(name("friction", "zeta"), v["friction"]["zeta"], 0.0, 1.0, unit="-", lo_open=True)
    for k in ("mu_matrix", "mu_debris", "k0"):
        check_range(name("friction", k), v["friction"][k], 0.0, math.inf, unit=_UNITS.get(k, "-"))
    check_range(name("loading", "pressure"), v["loading"]["pressure"], 0.0, 1e10, unit="Pa")
    check_range(
        name("loading", "workpiece_mass"),
        v["loading"]["workpiece_mass"],
        0.0,
        math.inf,
        unit="kg/m",
    )
    for sec, keys in _INTEGER_KEYS.items():
        for k in keys:
            _whole(sec, k, v[sec][k])
    check_range(name("debris", "gap"), v["debris"]["gap"], -math.inf, math.inf, unit="m")
    # dt = dt_safety x 2 / omega_max: the explicit step is stable for dt omega_max < 2 only
    check_range(name("numerics", "dt_safety"), v["numerics"]["dt_safety"], unit="-")
    if not 0.0 < v["numerics"]["dt_safety"] < 1.0:
        raise ValueError(
            f"[numerics] dt_safety = {v['numerics']['dt_safety']!r} is out of range: valid range "
            "is (0, 1), the step's fraction of the stability limit 2 / omega_max"
        )
    check_positive(name("numerics", "mass_scale"), v["numerics"]["mass_scale"], "-")
    sc = v["scratch"]
    check_range(name("scratch", "passes"), sc["passes"], 0, 1e4, unit="passes")
    for k in ("radius", "velocity"):
        check_positive(name("scratch", k), sc[k], _UNITS.get(k, "m/s"))
    for k in ("load", "mass", "k0", "cohesion", "mu", "spacing", "deactivation"):
        check_range(name("scratch", k), sc[k], 0.0, math.inf, unit=_UNITS.get(k, "-"))
    check_range(name("scratch", "ramp"), sc["ramp"], 0.0, 1.0, unit="(fraction of a pass)")
    check_range(name("scratch", "damping_ratio"), sc["damping_ratio"], 0.0, 100.0, unit="-")
    check_range(name("scratch", "record_every"), sc["record_every"], 1, 1e7, unit="steps")
    check_range(name("scratch", "skip_first"), sc["skip_first"], 0.0, 1.0,
                unit="(fraction of a pass)", hi_open=True)
    if sc["passes"] > 0 and v["debris"]["n_grains"] > 0:
        raise ValueError(
            f"[scratch] passes = {sc['passes']} with [debris] n_grains = "
            f"{v['debris']['n_grains']}: the scratch test presses a matrix without debris (set "
            "[debris] n_grains = 0)"
        )
    w = v["workpiece"]
    check_range(name("workpiece", "amplitude"), w["amplitude"], 0.0, 1e-3, unit="m")
    check_positive(name("workpiece", "wavelength"), w["wavelength"], "m")
    check_range(
        name("workpiece", "points_per_wavelength"), w["points_per_wavelength"], 4, 4096, unit="-"
    )
    if w["amplitude"] > 0:
        from .profile import MAX_PROFILE_SLOPE

        periods = v["matrix"]["length"] / w["wavelength"]
        if abs(periods - round(periods)) > 1e-9 * max(periods, 1.0) or round(periods) < 1:
            raise ValueError(
                f"[workpiece] wavelength = {w['wavelength']:.6g} m must divide [matrix] length = "
                f"{v['matrix']['length']:.6g} m a whole number of times (ratio {periods:.6g})"
            )
        slope = 2 * math.pi * w["amplitude"] / w["wavelength"]
        if slope > MAX_PROFILE_SLOPE:
            raise ValueError(
                f"[workpiece] amplitude = {w['amplitude']:.6g} m with wavelength = "
                f"{w['wavelength']:.6g} m gives the slope 2 pi A / lambda = {slope:.6g}: the "
                f"valid range is <= {MAX_PROFILE_SLOPE} (45 degrees)"
            )


def build_meso_scene(cfg: SceneConfig):
    """Microstructure, debris layer and :class:`MesoModel` of a scene.

    **Returns:** ``(micro, debris, model, info)`` with `info` a dict of the derived values
    (the interface's k0, the grains' spring k_e (inf: none) and the node pair's series stiffness
    k_s = k0 k_e / (k0 + k_e), Pa/m; delta_res, m; the C.1.1.4 :class:`SceneChecks`).
    """
    from .. import debris as _debris
    from .. import microstructure as _microstructure
    from ..contact import czm as _czm
    from ..contact import mohr_coulomb as _mc
    from .model import LawSet, build_model
    from .run import MODULUS_COEFFICIENT, scene_checks

    m, d, b, fr, ld, nu, wk = (
        cfg[s] for s in ("matrix", "debris", "bond", "friction", "loading", "numerics", "workpiece")
    )
    seed = int(cfg["scene"]["seed"])
    micro = _microstructure.generate_microstructure(
        seed,
        length=m["length"],
        thickness=m["thickness"],
        base_thickness=m["base_thickness"],
        mean_diameter=m["mean_diameter"],
        cv=m["cv"],
        node_spacing=m["node_spacing"],
        ks_tolerance=m["ks_tolerance"],
    )
    dm = float(np.mean(np.asarray(micro.diameter)))
    # the node pair's stiffness k_s = E / (c d_m) gives the matrix E; with an interface k0 > 0
    # (Tab. C-5: 1e18 Pa/m) the grains' spring k_e in series supplies the rest of the compliance
    # (1 / k_e = 1 / k_s - 1 / k0); k0 = 0: one spring k0 = k_s, no series spring
    k_s = b["youngs_modulus"] / (MODULUS_COEFFICIENT * dm)
    k0 = b["k0"] if b["k0"] > 0 else k_s
    if b["k0"] > 0 and k0 <= k_s:
        raise ValueError(
            f"[bond] k0 = {k0:.6g} Pa/m must exceed the node pair stiffness E / (c d_m) = "
            f"{k_s:.6g} Pa/m that [bond] youngs_modulus = {b['youngs_modulus']:.6g} Pa asks for "
            "(the interface is in series with the grains' spring): raise k0, or set k0 = 0"
        )
    k_e = 1.0 / (1.0 / k_s - 1.0 / k0) if b["k0"] > 0 else math.inf
    d_res = b["delta_ratio"] * b["p_lim"] / k0
    kf = fr["k0"] if fr["k0"] > 0 else k_s

    def czm(dD_f):
        return _czm.CZMParams(
            k0=k0,
            p_lim=b["p_lim"],
            delta_res=d_res,
            p_res=b["p_res"],
            p_f=b["p_f"],
            dD_f_n=dD_f,
            nt_ratio=b["nt_ratio"],
            k_e=k_e,
        )

    # the bonds to the rigid base: the same law, their fatigue rates times base_fatigue_ratio
    # (1, the default: the thesis's one law; 0: a base interface without fatigue)
    ratio = b["base_fatigue_ratio"]
    laws = LawSet(
        bond=czm(b["dD_f"]),
        base_bond=None if ratio == 1.0 else czm(b["dD_f"] * ratio),
        debris_matrix=_mc.ImpactMohrCoulombParams(k0=kf, mu=fr["mu_matrix"], zeta=1.0),
        debris_debris=_mc.ImpactMohrCoulombParams(k0=kf, mu=fr["mu_debris"], zeta=fr["zeta"]),
        debris_workpiece=_mc.ImpactMohrCoulombParams(k0=kf, mu=fr["mu_debris"], zeta=fr["zeta"]),
    )
    debris = None
    if int(d["n_grains"]) > 0:
        debris = _debris.generate_debris_layer(
            seed + 1,
            n_grains=int(d["n_grains"]),
            length=m["length"],
            thickness=d["thickness"],
            bottom=m["thickness"] + d["gap"],
            target_solid_fraction=d["solid_fraction"],
            sizes=_debris.GaussianSizes(d["mean_diameter"], d["std"]),
            spectrum=_debris.FourierSpectrum(n_nodes=int(d["n_nodes"]), cutoff=int(d["cutoff"])),
        )
        if debris.area.shape[0] == 0:
            raise ValueError(
                f"[debris] the packing placed no grain of n_grains = {int(d['n_grains'])} "
                f"(mean_diameter = {d['mean_diameter']:.6g} m in a layer of thickness = "
                f"{d['thickness']:.6g} m over length = {m['length']:.6g} m): thicken the layer, "
                "use smaller grains, or set n_grains = 0"
            )
    wm = ld["workpiece_mass"] if ld["workpiece_mass"] > 0 else None
    if wm is None and debris is not None:
        wm = 10.0 * d["density"] * float(np.sum(np.asarray(debris.area))) * nu["mass_scale"]
    profile = None
    if wk["amplitude"] > 0 and debris is not None:
        from .profile import sinusoid_profile

        profile = sinusoid_profile(
            wk["amplitude"], wk["wavelength"], m["length"], int(wk["points_per_wavelength"])
        )
    sc = cfg["scratch"]
    scratch = None
    if sc["passes"] > 0:
        scratch = _indenter(sc, m, k_s, b["youngs_modulus"])
    model = build_model(
        micro,
        debris,
        laws=laws,
        indenter=scratch,
        ejection_vertical=scratch is not None,
        ejection_length=(
            (sc["deactivation"] * dm if sc["deactivation"] > 0 else math.inf)
            if scratch is not None
            else None
        ),
        matrix_density=m["density"],
        debris_density=d["density"],
        mass_scale=nu["mass_scale"],
        pressure=ld["pressure"],
        velocity=ld["velocity"],
        workpiece_mass=wm,
        bond_damping_ratio=b["damping_ratio"],
        dt_safety=nu["dt_safety"],
        capacity=int(nu["capacity"]),
        cell_capacity=int(nu["cell_capacity"]),
        cell_capacity_matrix=int(nu["cell_capacity_matrix"]),
        fatigue=b["dD_f"] > 0,
        workpiece_profile=profile,
    )
    check_no_overlap(micro, debris)
    dd = float(np.mean(np.asarray(debris.diameter))) if debris is not None else d["mean_diameter"]
    checks = scene_checks(
        model,
        matrix_density=m["density"],
        debris_density=d["density"],
        mean_grain_diameter=dm,
        debris_diameter=dd,
        layer_thickness=d["thickness"],
        mass_scale=nu["mass_scale"],
    )
    return (
        micro,
        debris,
        model,
        {
            "k0": k0,
            "k_e": k_e,
            "k_s": float(laws.bond.series_stiffness),
            "delta_res": d_res,
            "checks": checks,
            "debris_diameter": dd,
            "grain_diameter": dm,
        },
    )


build_scene = build_meso_scene  # the name inside the engine


def _indenter(sc, m, k_s, modulus):
    """The scene's :class:`~.indenter.Indenter` from [scratch] (zeros: SCRATCH_KEYS)."""
    from ..._calibration.hertz import hertz_equivalent_load_2d
    from .indenter import Indenter, critical_damping

    R = sc["radius"]
    load = sc["load"] if sc["load"] > 0 else hertz_equivalent_load_2d(R_s=R).load_2d
    mass = sc["mass"] if sc["mass"] > 0 else 3520.0 * math.pi * R * R
    return Indenter(
        radius=R,
        load=load,
        velocity=sc["velocity"],
        mass=mass,
        damping=critical_damping(sc["damping_ratio"], mass, modulus),
        k0=sc["k0"] if sc["k0"] > 0 else k_s,
        cohesion=sc["cohesion"],
        mu=sc["mu"],
        spacing=sc["spacing"] if sc["spacing"] > 0 else m["node_spacing"],
        ramp_time=sc["ramp"] * m["length"] / sc["velocity"],
    )


def _inside_many(points, polys):
    """Points (P, 2) against polygons (M, V, 2) (padded by repeating their last vertex: a
    degenerate edge crosses nothing and adds no nearer point). **Returns:** ``(inside, depth)``,
    (M, P): strictly inside by the even-odd rule, and the distance (m) to the boundary."""
    a = polys[:, None, :, :]  # (M, 1, V, 2)
    b = np.roll(polys, -1, axis=1)[:, None, :, :]
    px, py = points[None, :, None, 0], points[None, :, None, 1]  # (1, P, 1)
    ax, ay, bx, by = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
    crosses = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = ax + (py - ay) * (bx - ax) / (by - ay)
    inside = (np.sum(crosses & (px < xc), axis=-1) % 2) == 1
    ex, ey = bx - ax, by - ay
    ee = np.maximum(ex * ex + ey * ey, 1e-300)
    t = np.clip(((px - ax) * ex + (py - ay) * ey) / ee, 0.0, 1.0)
    dx, dy = px - (ax + t * ex), py - (ay + t * ey)
    return inside, np.sqrt(np.min(dx * dx + dy * dy, axis=-1))


def _padded(vertices, counts):
    """(M, V, 2) polygons with the unused slots set to each polygon's last vertex."""
    v = np.array(vertices, dtype=float, copy=True)
    for i, n in enumerate(counts):
        v[i, n:] = v[i, n - 1]
    return v


OVERLAP_TOLERANCE = 1e-9
"""Deepest overlap of two bodies accepted at t = 0 (m): a contour node more than this inside
another body's polygon is refused (the penalty contact would start with a spurious push)."""


def check_no_overlap(micro, debris, tolerance: float = OVERLAP_TOLERANCE) -> None:
    """Refuse (``ValueError``, one line) bodies that overlap at t = 0: a debris contour node
    inside a matrix grain or another debris grain, or a matrix vertex inside a debris grain,
    deeper than `tolerance` (m), periodic in x. The matrix grains share their edges (a Voronoi
    tessellation) and are not checked against each other.

    Vectorised over the grains (numpy): for each debris grain and periodic image, its nodes
    against every matrix grain whose bounding box it reaches and every later debris grain at
    once; the first overlap in the order (debris grain, image -L / 0 / +L, matrix grain, node
    before vertex, then the debris grains) is the one named."""
    if debris is None or debris.area.shape[0] == 0:
        return
    L = float(micro.length)
    dv = np.asarray(debris.vertices, dtype=float)
    nv = np.asarray(micro.n_vertices)
    mv = _padded(np.asarray(micro.vertices), nv)
    # bounding boxes: only bodies whose boxes meet can overlap
    m_lo, m_hi = mv.min(1), mv.max(1)
    d_lo, d_hi = dv.min(1), dv.max(1)
    for j in range(dv.shape[0]):
        for shift in (-L, 0.0, L):
            q = dv[j] + [shift, 0.0]
            q_lo, q_hi = q.min(0), q.max(0)
            near = np.flatnonzero(np.all((m_hi >= q_lo) & (m_lo <= q_hi), axis=1))
            if near.size:
                ins_n, dep_n = _inside_many(q, mv[near])  # debris nodes in matrix grains
                deep_n = ins_n & (dep_n > tolerance)
                # matrix vertices in the debris grain: (1, M V) -> (M, V)
                ins_v, dep_v = _inside_many(mv[near].reshape(-1, 2), q[None])
                deep_v = (ins_v & (dep_v > tolerance)).reshape(near.size, -1)
                dep_v = dep_v.reshape(near.size, -1)
                bad = deep_n.any(1) | deep_v.any(1)
                if bad.any():
                    r = int(np.argmax(bad))
                    what, depth = (
                        ("node", dep_n[r][deep_n[r]]) if deep_n[r].any()
                        else ("vertex", dep_v[r][deep_v[r]])
                    )
                    raise ValueError(
                        f"bodies overlap at t = 0: debris grain {j} and matrix grain "
                        f"{int(near[r])} (a contour {what} {float(depth.max()):.3g} m inside; "
                        f"tolerance {tolerance:.1g} m): raise [debris] gap or thin the layer"
                    )
            later = j + 1 + np.flatnonzero(
                np.all((d_hi[j + 1:] >= q_lo) & (d_lo[j + 1:] <= q_hi), axis=1)
            )
            if later.size:
                ins, dep = _inside_many(q, dv[later])
                deep = ins & (dep > tolerance)
                bad = deep.any(1)
                if bad.any():
                    r = int(np.argmax(bad))
                    raise ValueError(
                        f"bodies overlap at t = 0: debris grains {j} and {int(later[r])} (a "
                        f"contour node {float(dep[r][deep[r]].max()):.3g} m inside; tolerance "
                        f"{tolerance:.1g} m)"
                    )
