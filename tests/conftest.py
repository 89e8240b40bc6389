"""Test configuration: float64 everywhere (the solvers need it), the backend's optimisation level
for tests (below), one persistent compilation cache per pytest session shared by its xdist
workers, tests kept on one worker per file, and the session's compile accounting.

The compilation cache. Most of the suite's time is XLA compilation, and a compiled program
depends only on its shapes and static settings. Every process of a session (the xdist workers,
the notebook kernels and the ``python -m jaxwear.*`` subprocesses the tests start) reads and
writes one folder: a temporary one made by the session and deleted at its end, or the folder
``$JAXWEAR_TEST_CACHE_DIR`` names (kept; CI points its default and slow runs at one folder, so
the slow run loads what the default run compiled). ``JAXWEAR_TEST_CACHE_DIR=off`` compiles
everything in every process. The cache is keyed by JAX on the program text, the jax and jaxlib
versions and the device: a test can only get the program it would have compiled.

Distribution (``python3 tasks.py test`` runs ``--dist loadgroup``): the tests of one file run
on one worker, since they share module-level grids, settings and so compiled programs; an
explicit ``xdist_group`` mark puts tests of several files together. The groups are handed out
costliest first (``_FILE_SECONDS``), so that the last one to start ends soon.
"""

import os
import shutil
import tempfile
import time

os.environ.setdefault("MPLBACKEND", "Agg")

# The backend's optimisation level. XLA compiles a program in two stages: its own HLO passes
# (fusion, layout, algebraic simplification: what decides which operations run) and LLVM's
# optimisation of the emitted kernels. The tests compile thousands of programs and run most of
# them a few times, so LLVM's passes are most of their time: with level 0 the default run
# compiled 6121 programs in 463 s instead of 1289 s (all processes, 2 cores), and ran in 386 s
# instead of 921 s, every test passing unchanged (two runs 20 minutes apart on a machine whose
# speed drifts; five of the costliest files side by side: 160 s against 249 s, compilation
# 177 s against 346 s). Level 0 keeps IEEE semantics (XLA's CPU backend allows no fast-math
# reassociation at either level); a kernel's rounding may differ in the last bit, which every
# tolerance of the suite is above (tests/test_optimisation_level.py compares the two levels).
# Benchmarks and user runs compile at the default level. JAXWEAR_TEST_XLA_OPT=default compiles
# the tests at the default level too (the XLA_FLAGS of the environment are kept either way; a
# level set there wins).
_OPT_VAR = "JAXWEAR_TEST_XLA_OPT"
if (os.environ.get(_OPT_VAR, "0").strip().lower() != "default"
        and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", "")):
    # set before jax is imported; the workers and the subprocesses the tests start inherit it
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + " --xla_backend_optimization_level=0").strip()

_CACHE_VAR = "JAXWEAR_TEST_CACHE_DIR"
_OWN_CACHE = None  # the folder this process made, and deletes at the end of the session
if "PYTEST_XDIST_WORKER" not in os.environ and not os.environ.get(_CACHE_VAR):
    _OWN_CACHE = tempfile.mkdtemp(prefix="jaxwear-tests-xla-")
    os.environ[_CACHE_VAR] = _OWN_CACHE  # the workers, started later, inherit it
_CACHE = os.environ.get(_CACHE_VAR, "off")
if _CACHE.strip().lower() in {"", "off", "0", "false", "no"}:
    _CACHE = None
else:
    # subprocesses (notebook kernels, the command lines) use it through jaxwear's own switch
    os.environ["JAXWEAR_CACHE_DIR"] = _CACHE

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
if _CACHE is not None:
    jax.config.update("jax_compilation_cache_dir", _CACHE)
    # Programs that compile in less are not worth a disk round trip (s).
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

import pytest  # noqa: E402

# -- compile accounting ---------------------------------------------------------------------
_COUNTS = {"hits": 0, "misses": 0, "compile_s": 0.0, "saved_s": 0.0, "compiles": 0,
           "trace_s": 0.0}


def _on_event(event, **kwargs):
    if event == "/jax/compilation_cache/cache_hits":
        _COUNTS["hits"] += 1
    elif event == "/jax/compilation_cache/cache_misses":
        _COUNTS["misses"] += 1


def _on_duration(event, seconds, **kwargs):
    if event == "/jax/core/compile/backend_compile_duration":
        _COUNTS["compile_s"] += seconds
        _COUNTS["compiles"] += 1
    elif event == "/jax/compilation_cache/compile_time_saved_sec":
        _COUNTS["saved_s"] += seconds
    elif event in (
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
    ):
        _COUNTS["trace_s"] += seconds


jax.monitoring.register_event_listener(_on_event)
jax.monitoring.register_event_duration_secs_listener(_on_duration)

_LOG = os.environ.get("JAXWEAR_TEST_COMPILE_LOG")  # a file: one line per test, appended


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    if not _LOG:
        yield
        return
    before = dict(_COUNTS)
    t0, c0 = time.perf_counter(), time.process_time()
    yield
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    d = {k: _COUNTS[k] - before[k] for k in _COUNTS}
    with open(_LOG, "a") as f:
        f.write(
            f"{item.nodeid}\t{wall:.2f}\t{cpu:.2f}\t{d['compile_s']:.2f}\t{d['compiles']}\t{d['hits']}"
            f"\t{d['misses']}\t{d['saved_s']:.2f}\t{d['trace_s']:.2f}"
            f"\t{os.environ.get('PYTEST_XDIST_WORKER', '-')}\n"
        )


_TOTALS = []


def pytest_sessionfinish(session):
    workeroutput = getattr(session.config, "workeroutput", None)
    if workeroutput is not None:  # an xdist worker: report to the controller
        workeroutput["jaxwear_compile"] = dict(_COUNTS)
    else:
        _TOTALS.append(dict(_COUNTS))


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    out = getattr(node, "workeroutput", {}).get("jaxwear_compile")
    if out:
        _TOTALS.append(out)


def pytest_terminal_summary(terminalreporter):
    if not _TOTALS:
        return
    t = {k: sum(c[k] for c in _TOTALS) for k in _COUNTS}
    where = "off" if _CACHE is None else _CACHE
    terminalreporter.write_line(
        f"XLA compilation: {t['compiles']} programs, {t['compile_s']:.0f} s compiling (all "
        f"processes); session cache ({where}): {t['hits']} loaded, {t['misses']} missed, "
        f"{t['saved_s']:.0f} s of compilation saved"
    )


def pytest_unconfigure(config):
    if _OWN_CACHE is not None and not hasattr(config, "workerinput"):
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)


# -- distribution: one worker per file, the costliest groups first ---------------------------
# Seconds of each file's tests among the 40 slowest of a fresh-clone CI run on 2 quiet cores
# (default run, slow run), before the suite was regrouped: only the order of the work matters.
_FILE_SECONDS = {
    "test_meso_engine.py": (135, 0),
    "test_headline_numbers.py": (115, 0),
    "test_cavitation.py": (101, 771),
    "test_default_gradients.py": (99, 193),
    "test_meso_profile.py": (98, 0),
    "test_meso_neighbours.py": (69, 0),
    "test_wear_transient.py": (66, 524),
    "test_meso_runs.py": (65, 0),
    "test_film.py": (64, 116),
    "test_reynolds_classical.py": (57, 0),
    "test_fit_cli.py": (45, 0),
    "test_warm_start.py": (44, 63),
    "test_strategies.py": (40, 85),
    "test_results.py": (24, 86),
    "test_generalised.py": (19, 341),
    "test_meso_elastic.py": (14, 0),
    "test_compilation_cache.py": (14, 0),
    "test_wear_reference.py": (13, 0),
    "test_film_fast_path.py": (13, 134),
    "test_notebooks.py": (0, 234),
    "test_wear_fit_cli.py": (0, 108),
    "test_meso_base_contact.py": (0, 63),
    "test_wear_report.py": (0, 55),
    "test_meso_acceleration.py": (0, 42),
    "test_meso_cli.py": (0, 42),
    "test_contact_fit.py": (0, 36),
    "test_wear_inputs.py": (0, 32),
    "test_meso_resume.py": (0, 30),
}


_GROUP = pytest.StashKey[str]()


def pytest_configure(config):
    if hasattr(config.option, "loadscopereorder"):
        # xdist would hand out the groups with the most tests first; the order below is by time
        config.option.loadscopereorder = False


@pytest.hookimpl(trylast=True)  # after -m and -k have deselected
def pytest_collection_modifyitems(config, items):
    cost = {}
    for item in items:
        mark = item.get_closest_marker("xdist_group")
        if mark is None:
            group = item.nodeid.split("::")[0]
            item.add_marker(pytest.mark.xdist_group(group))
        else:
            group = mark.args[0] if mark.args else mark.kwargs.get("name")
        slow = item.get_closest_marker("slow") is not None
        seconds = _FILE_SECONDS.get(item.path.name, (0, 0))[slow]
        cost.setdefault(group, {})[item.path.name] = seconds
        item.stash[_GROUP] = group
    total = {g: sum(files.values()) for g, files in cost.items()}
    order = {id(it): i for i, it in enumerate(items)}
    # costliest group first, each group's tests in their collection order (xdist hands out a
    # group where its first test stands)
    items.sort(key=lambda it: (-total[it.stash[_GROUP]], order[id(it)]))


# -- memory mappings ------------------------------------------------------------------------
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
