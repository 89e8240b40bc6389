"""The persistent compilation cache: a second process loads what the first one compiled."""

import os
import subprocess
import sys
import textwrap

import pytest

import jaxwear as jw

_PROBE = textwrap.dedent(
    """
    import jax
    import jaxwear as jw

    events = []
    jax.monitoring.register_event_listener(lambda event, **kw: events.append(event))
    folder = jw.enable_compilation_cache()
    data = jw.load_flow_curve(32)
    jw.fit_flow_curve(data["shear_rate"], data["shear_stress"], "hb")
    print(folder, events.count("/jax/compilation_cache/cache_hits"),
          events.count("/jax/compilation_cache/cache_misses"))
    """
)


def _run(env):
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                         text=True, check=True)
    folder, hits, misses = out.stdout.split()
    return folder, int(hits), int(misses)


def test_second_process_hits_the_cache(tmp_path):
    env = dict(os.environ, JAXWEAR_CACHE_DIR=str(tmp_path / "xla"))
    folder, hits, misses = _run(env)
    assert folder == str(tmp_path / "xla")
    assert misses >= 1 and hits == 0  # a fresh cache: the fit's program is compiled and stored
    assert any((tmp_path / "xla").iterdir())
    _, hits2, misses2 = _run(env)
    assert hits2 == misses and misses2 == 0  # the same program is loaded, nothing recompiled


@pytest.mark.parametrize("value", ["off", "0", ""])
def test_cache_can_be_turned_off(monkeypatch, value):
    monkeypatch.setenv("JAXWEAR_CACHE_DIR", value)
    assert jw.compilation_cache_dir() is None
    assert jw.enable_compilation_cache() is None


def test_default_location_is_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.delenv("JAXWEAR_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert jw.compilation_cache_dir() == tmp_path / "jaxwear" / "xla"


def test_unwritable_folder_warns_and_turns_caching_off(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.warns(UserWarning, match="cannot be written"):
        assert jw.enable_compilation_cache(blocker / "xla") is None
