"""Test configuration: float64 everywhere (the solvers need it)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402

_MAPS_LIMIT = 25_000  # of 65530; one slow module's programs took up to ~20000


def _memory_mappings() -> int:
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:  # not Linux
        return 0


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop the compiled programs after a test module once the process holds many mappings.

    Every XLA CPU executable keeps its own memory mappings, and a process may hold 65530 of them
    (vm.max_map_count); the slow suite's dozens of film, JFO and transient programs on 48^2 grids,
    all kept alive in one pytest process, ended in a crash inside XLA's compiler (a segmentation
    fault, once an abort) about 40 tests in, at a program that compiles fine on its own. Clearing
    after every module cost the default suite 1.3 min of recompilation, hence the threshold.
    """
    yield
    if _memory_mappings() > _MAPS_LIMIT:
        jax.clear_caches()
