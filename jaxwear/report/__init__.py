"""The main job: the thesis's calibration and core-drill inputs end to end, as a report with
figures.

``python -m jaxwear.report [--out DIR] [--quick]`` writes ``DIR/report.md`` (default
``report/``), its figures under ``DIR/figures/`` and every number of the report in
``DIR/results.json``. Sections:

1. slurry rheology: the three reconstructed flow curves of Tab. B-2 fitted by Herschel–Bulkley,
   power law and Bingham (R², AIC, standard errors) next to the thesis's parameters;
2. scratch test: the B.7 hardening law fitted to the reconstructed Fig. B-9 series, and the
   3D -> 2D Hertz equivalence of the numerical scratch (C.19–C.23, corrected);
3. real flow curves: digitised emulsion measurements (Dinkgreve et al. 2015) fitted by jaxwear
   and by ``scipy.optimize.curve_fit`` on the same residual;
4. the core-drill film: pressure around the protruding diamond of Tab. B-4 for the Newtonian fluid
   and the SF 32 % slurry, with the thesis's 10.98 kPa for comparison;
5. cavitation: the thesis's p+ against the mass-conserving JFO condition on the same case;
6. the mesoscale matrix: a Voronoi microstructure and the cohesive-zone law;
7. wear in time: the multiscale wear law integrated with diffrax on the core-drill case, PWR
   and CWR against Tab. B-10 (both readings of B.38), maps at 0, 367 and 761 s; also writes
   ``DIR/results/core_drill/summary.json``. ``--converged`` selects its converged resolution;
8. the numerical scratch (C.3): the cohesive law's p_res calibrated against the experimental
   scratch on three microstructures (the shipped result of
   ``benchmarks/bench_meso_scratch_fit.py``), beside the thesis's Tab. C-13, and one scratch
   re-run at it (depth along x, wear depths, damage and stress maps).

Units inside are SI; the report converts only for display (um, kPa, GPa).
A folder that exists and was not written by this job is never written into.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import IO, Callable

from .._progress import progress_bar
from ._document import MARKER as MARKER
from ._document import _prepare_out, _Report
from ._timing import CompileMeter
from .cavitation import _section_cavitation
from .film import _section_film
from .mesoscale import _section_mesoscale
from .numerical_scratch import _scratch_compute, _section_numerical_scratch
from .real_flow_curves import _section_real
from .rheology import _section_rheology
from .scratch import _section_scratch
from .wear import _section_wear, _wear_compute

__all__ = ["main", "build_report", "SECTIONS"]


SECTIONS: list[tuple[str, Callable[[_Report], None]]] = [
    ("rheology", _section_rheology),
    ("scratch", _section_scratch),
    ("real flow curves", _section_real),
    ("core-drill film", _section_film),
    ("cavitation", _section_cavitation),
    ("mesoscale", _section_mesoscale),
    ("wear", _section_wear),
    ("numerical scratch", _section_numerical_scratch),
]

#: Work started in a background thread: ``(after, key, compute)``: when section `after` has
#: run (at once if it is not run), ``compute(rep)`` starts and section `key` reads its result.
#: The wear section's transients (pure JAX, no figures) need section 1's fitted rheology and
#: nothing else, so on 2 cores they run beside the film sections instead of after them; JAX
#: releases the GIL while it compiles and runs. The numerical scratch's re-run (section 8) needs
#: nothing of the others and queues behind them in the same worker.
BACKGROUND: list[tuple[str, str, Callable[[_Report], object]]] = [
    ("rheology", "wear", _wear_compute),
    ("scratch", "numerical scratch", _scratch_compute),
]


def _run_sections(
    rep: _Report,
    sections: list[tuple[str, Callable[[_Report], None]]],
    *,
    stream: IO | None = None,
    meter: CompileMeter | None = None,
    background: list[tuple[str, str, Callable[[_Report], object]]] = (),
) -> dict[str, float]:
    """Run `sections` in order on `rep`; returns their wall times, s (and, under
    ``"<key> (background)"``, those of the `background` work that ran, see ``BACKGROUND``).

    Each section's start and end are printed on stdout (the end with the XLA programs it
    compiled and their seconds when a `meter` listens); on a terminal `stream` (default
    stderr) a bar over the sections shows the one running, the time spent and an estimate of
    the time left (from the mean time per section so far; the wear section adds diffrax's own
    bar over its transients). Off a terminal the bar is silent. Background work whose section
    is not run is not started; its futures are in ``rep.background``.
    """
    timings: dict[str, float] = {}
    names = [n for n, _ in sections]
    jobs = [(after, key, fn) for after, key, fn in background if key in names]
    rep.background = {}  # type: ignore[attr-defined]
    background_s: dict[str, float] = {}

    def start(key, fn):
        def run():
            if meter is not None:
                meter.section = f"{key} (background)"
            t0 = time.perf_counter()
            try:
                return fn(rep)
            finally:
                background_s[f"{key} (background)"] = time.perf_counter() - t0

        rep.background[key] = pool.submit(run)

    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="report") if jobs else None
    try:
        for after, key, fn in jobs:
            if after not in names:
                start(key, fn)
        with progress_bar(len(sections), "report", unit="section", stream=stream) as bar:
            for name, section in sections:
                bar.set_postfix_str(name, refresh=True)
                if meter is not None:
                    meter.section = name
                t0 = time.perf_counter()
                bar.write(f"[report] {name} ...", file=sys.stdout)
                section(rep)
                timings[name] = time.perf_counter() - t0
                extra = ""
                if meter is not None:
                    c = meter.summary(name)
                    extra = (f" ({c['programs_compiled']} XLA programs, "
                             f"{c['programs_over_1s']} of them >= 1 s, compiled in "
                             f"{c['compile_s']:.1f} s, traced and lowered in "
                             f"{c['trace_and_lower_s']:.1f} s)")
                bar.write(f"[report] {name}: {timings[name]:.1f} s{extra}", file=sys.stdout)
                sys.stdout.flush()
                bar.update(1)
                for after, key, fn in jobs:
                    if after == name:
                        start(key, fn)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    timings.update(background_s)
    return timings


def build_report(
    out: str | Path = "report",
    *,
    quick: bool = False,
    sections: list[str] | None = None,
    converged: bool = False,
) -> Path:
    """Run the sections and write the report.

    **Arguments:** ``out``: output folder (created; an existing non-empty folder is used only if
    an earlier run of this job wrote it); ``quick``: coarser grids for a fast smoke run;
    ``sections``: names of the sections to run (default all: see ``SECTIONS``).

    **Returns:** the path of ``report.md``.
    """
    names = [n for n, _ in SECTIONS]
    chosen = names if sections is None else list(sections)
    unknown = sorted(set(chosen) - set(names))
    if unknown:
        raise ValueError(f"sections = {unknown}: choose among {names}")
    out = Path(out)
    _prepare_out(out)
    rep = _Report(out)
    rep.quick = quick  # type: ignore[attr-defined]
    rep.converged = converged and not quick  # type: ignore[attr-defined]
    rep.md(
        "# jaxwear report: calibration and core-drill inputs of the thesis case",
        "",
        "Generated by `python -m jaxwear.report`. All computations in SI, float64; displayed "
        "units are converted. Thesis: A. Quacquarelli, *A multi-scale modeling approach for "
        "diamond tools wear*, INSA Lyon 2021.",
        "",
    )
    t0 = time.perf_counter()
    with CompileMeter() as meter:
        timings = _run_sections(rep, [(n, f) for n, f in SECTIONS if n in chosen], meter=meter,
                                background=BACKGROUND)
    total = time.perf_counter() - t0
    _run_time(rep, timings, meter, total)
    rep.write()
    return out / "report.md"


def _run_time(rep: _Report, timings: dict[str, float], meter: CompileMeter,
              total: float) -> None:
    """The report's own run time: per section, its wall time and the XLA programs compiled in
    it (count, backend seconds, trace and lowering seconds); then the slowest programs."""
    rep.md("## Run time", "",
           f"Sections in {total:.1f} s (the process's start and imports not counted). Work "
           "marked (background) ran in a second thread beside the sections that precede its "
           "own, which then only waits for it and draws; its wall time overlaps theirs. A "
           "program is one XLA compilation (a new shape or static setting of a jitted "
           "function); its time includes a read from the persistent compilation cache when "
           "that hits (cache hits column).", "")
    rows = []
    for k, v in timings.items():
        c = meter.summary(k)
        rows.append([k, f"{v:.1f}", f"{c['programs_compiled']} ({c['programs_over_1s']})",
                     f"{c['compile_s']:.1f}",
                     f"{c['trace_and_lower_s']:.1f}", str(c["cache_hits"])])
    rep.table(["section", "wall time (s)", "programs compiled (of them >= 1 s)", "compile (s)",
               "trace + lower (s)", "cache hits"], rows)
    slow = meter.slowest(12)
    if slow:
        rep.md("The programs that took longest to compile:", "")
        rep.table(["section", "program", "compiles", "compile (s)", "trace + lower (s)"],
                  [[s, f"`{n}`", str(p.count), f"{p.compile_s:.1f}",
                    f"{p.trace_s + p.lower_s:.1f}"] for s, n, p in slow])
    rep.results["timings_s"] = timings
    rep.results["run_time"] = {
        "total_s": total,
        "sections": {k: {"wall_s": v, **meter.summary(k)} for k, v in timings.items()},
        "programs": [{"section": s, "program": n, "compiles": p.count,
                      "compile_s": p.compile_s, "trace_s": p.trace_s, "lower_s": p.lower_s}
                     for s, progs in meter.programs.items() for n, p in progs.items()],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m jaxwear.report",
        description="Run the thesis case end to end and write a markdown report with figures.",
    )
    parser.add_argument(
        "--out",
        default="report",
        help="output folder (default: report/); never an existing foreign folder",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="coarser grids for a fast smoke run (numbers less converged)",
    )
    parser.add_argument(
        "--converged",
        action="store_true",
        help="the wear section on its converged (finer, slower) resolution",
    )
    args = parser.parse_args(argv)
    try:
        path = build_report(args.out, quick=args.quick, converged=args.converged)
    except FileExistsError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"[report] written {path}")
    return 0
