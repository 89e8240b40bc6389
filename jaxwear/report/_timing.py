"""Where the report's time goes: wall time per section and the XLA programs each compiles.

Under JAX the first call of a program with new shapes or new static settings traces, lowers and
compiles it; on the 2-core machine the compilations are most of the main job's time. A
:class:`CompileMeter` listens to JAX's own monitoring events (``jax.monitoring``): every backend
compilation (``/jax/core/compile/backend_compile_duration``, one per XLA program, its duration
including a read from the persistent cache when that hits) and every trace and lowering to MLIR
(``jaxpr_trace_duration``, ``jaxpr_to_mlir_module_duration``), with the program's name. The
report writes the counts and seconds per section beside the wall time, and lists the programs
that took longest, so that a change of grid or setting that adds a program shows up at once.
"""

from __future__ import annotations

import collections
import dataclasses
import threading

import jax.monitoring

__all__ = ["CompileMeter", "ProgramTime"]

_BACKEND = "/jax/core/compile/backend_compile_duration"
_TRACE = "/jax/core/compile/jaxpr_trace_duration"
_LOWER = "/jax/core/compile/jaxpr_to_mlir_module_duration"
_CACHE_HIT = "/jax/compilation_cache/cache_hits"


@dataclasses.dataclass
class ProgramTime:
    """One program's compilations in a section: `count` backend compiles, their seconds
    (`compile_s`), and the seconds spent tracing and lowering it (`trace_s`, `lower_s`)."""

    count: int = 0
    compile_s: float = 0.0
    trace_s: float = 0.0
    lower_s: float = 0.0


class CompileMeter:
    """Counts JAX's compilations by section and program (a context manager).

    ``with CompileMeter() as m: m.section = "film"; ...``: events are booked to the section
    named last in the thread that compiles (JAX calls the listeners in that thread, so work
    run in a background thread books to the name that thread set). ``m.programs[section]
    [name]`` is a :class:`ProgramTime`; ``m.summary(section)`` the totals;
    ``m.cache_hits[section]`` the persistent-cache hits.
    """

    def __init__(self):
        self._local = threading.local()
        self._lock = threading.Lock()
        self.programs: dict[str, dict[str, ProgramTime]] = collections.defaultdict(
            lambda: collections.defaultdict(ProgramTime))
        self.cache_hits: dict[str, int] = collections.defaultdict(int)

    @property
    def section(self) -> str:
        """The section this thread's compilations are booked to."""
        return getattr(self._local, "section", "")

    @section.setter
    def section(self, name: str) -> None:
        self._local.section = name

    def _on_duration(self, event: str, duration_secs: float, **kwargs) -> None:
        if event not in (_BACKEND, _TRACE, _LOWER):
            return
        with self._lock:
            p = self.programs[self.section][str(kwargs.get("fun_name", "?"))]
            if event == _BACKEND:
                p.count += 1
                p.compile_s += float(duration_secs)
            elif event == _TRACE:
                p.trace_s += float(duration_secs)
            else:
                p.lower_s += float(duration_secs)

    def _on_event(self, event: str, **kwargs) -> None:
        if event == _CACHE_HIT:
            with self._lock:
                self.cache_hits[self.section] += 1

    def __enter__(self) -> CompileMeter:
        jax.monitoring.register_event_duration_secs_listener(self._on_duration)
        jax.monitoring.register_event_listener(self._on_event)
        return self

    def __exit__(self, *exc) -> None:
        jax.monitoring.unregister_event_duration_listener(self._on_duration)
        jax.monitoring.unregister_event_listener(self._on_event)

    def summary(self, section: str) -> dict:
        """Totals of `section`: programs compiled, their backend seconds, trace and lowering
        seconds, persistent-cache hits."""
        progs = self.programs.get(section, {})
        return {"programs_compiled": sum(p.count for p in progs.values()),
                "programs_over_1s": sum(p.count for p in progs.values() if p.compile_s >= 1.0),
                "compile_s": sum(p.compile_s for p in progs.values()),
                "trace_and_lower_s": sum(p.trace_s + p.lower_s for p in progs.values()),
                "cache_hits": int(self.cache_hits.get(section, 0))}

    def slowest(self, n: int = 12) -> list[tuple[str, str, ProgramTime]]:
        """The `n` programs with the most backend compile time: (section, name, times)."""
        rows = [(s, name, p) for s, progs in self.programs.items() for name, p in progs.items()
                if p.count]
        return sorted(rows, key=lambda r: -r[2].compile_s)[:n]
