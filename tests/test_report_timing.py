"""The report's own run time: compilations booked per section (and per thread), and work
started in the background that its section then reads."""

import io
import threading

import jax
import jax.numpy as jnp

from jaxwear.report import _run_sections
from jaxwear.report._document import _Report
from jaxwear.report._timing import CompileMeter


def test_compilations_are_booked_to_the_section_of_the_thread_that_compiles():
    def f(x):
        return jnp.sin(x) * 3.0 + 1.0

    with CompileMeter() as meter:
        meter.section = "a"
        jax.jit(f)(jnp.ones(5)).block_until_ready()
        jax.jit(f)(jnp.ones(5)).block_until_ready()  # the same program: no new compilation

        def other():
            meter.section = "b"
            jax.jit(f)(jnp.ones(7)).block_until_ready()  # a new shape: a new program

        t = threading.Thread(target=other)
        t.start()
        t.join()
        jax.jit(f)(jnp.ones(9)).block_until_ready()  # still "a" in this thread
    names_a = {n for n, p in meter.programs["a"].items() if p.count}
    assert sum(p.count for n, p in meter.programs["a"].items() if "f" in n) == 2, names_a
    assert sum(p.count for n, p in meter.programs["b"].items() if "f" in n) == 1
    s = meter.summary("a")
    assert s["programs_compiled"] >= 2 and s["compile_s"] > 0
    # after the meter is closed nothing is booked
    jax.jit(f)(jnp.ones(11)).block_until_ready()
    assert sum(p.count for n, p in meter.programs["a"].items() if "f" in n) == 2


def test_background_work_starts_after_its_section_and_is_read_by_its_own(tmp_path, capsys):
    order = []

    def compute(rep):
        order.append(("compute", "first" in order))
        return 42

    def first(rep):
        order.append("first")

    def second(rep):
        order.append(("second", rep.background["second"].result()))

    with CompileMeter() as meter:
        t = _run_sections(_Report(tmp_path), [("first", first), ("second", second)],
                          stream=io.StringIO(), meter=meter,
                          background=[("first", "second", compute), ("first", "absent",
                                                                      compute)])
    # started once first had run, read by second; the job of a section not run never starts
    assert order[0] == "first" and ("compute", True) in order and order[-1] == ("second", 42)
    assert list(t) == ["first", "second", "second (background)"]
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 4 and "XLA programs" in out[1]
