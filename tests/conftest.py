"""Test configuration: float64 everywhere (the solvers need it)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop the compiled programs after each test module.

    Every XLA CPU executable keeps its own memory mappings, and a process may hold 65530 of them
    (vm.max_map_count); the slow suite's dozens of film, JFO and transient programs on 48^2 grids,
    all kept alive in one pytest process, ended in a crash inside XLA's compiler (a segmentation
    fault, once an abort) about 40 tests in, at a program that compiles fine on its own.
    """
    yield
    jax.clear_caches()
