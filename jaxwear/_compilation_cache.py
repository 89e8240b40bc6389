"""JAX's persistent compilation cache for jaxwear's entry points.

The slurry film solve, the fits and the report compile for seconds to tens of seconds; the
compiled programs depend only on shapes and static switches, so a second run of the same
command can load them from disk instead of compiling again. ``python -m jaxwear.fit``,
``python -m jaxwear.report`` and the notebooks call :func:`enable_compilation_cache` first.

Where the cache lives:

- ``$JAXWEAR_CACHE_DIR`` when it is set to a path;
- caching is off when ``$JAXWEAR_CACHE_DIR`` is ``off``, ``0``, ``false``, ``no`` or empty;
- otherwise ``$XDG_CACHE_HOME/jaxwear/xla`` (``~/.cache/jaxwear/xla`` when ``XDG_CACHE_HOME``
  is unset).

The cache holds compiled XLA programs keyed by JAX on the program text, the jax/jaxlib version
and the device: a stale entry is never used for a different program. It can be deleted at any
time.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import jax

__all__ = ["enable_compilation_cache", "compilation_cache_dir"]

ENV_VAR = "JAXWEAR_CACHE_DIR"
_OFF = {"", "off", "0", "false", "no"}
# Programs that compile faster than this are not worth a disk round trip (s).
_MIN_COMPILE_TIME_S = 0.2


def compilation_cache_dir() -> Path | None:
    """The folder :func:`enable_compilation_cache` would use, or None when caching is off."""
    value = os.environ.get(ENV_VAR)
    if value is not None:
        if value.strip().lower() in _OFF:
            return None
        return Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "jaxwear" / "xla"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache (see the module notes for the location).

    **Arguments:** ``path``: cache folder; default from ``$JAXWEAR_CACHE_DIR`` or the user's
    cache directory. Call it before the first compilation of the process.

    **Returns:** the cache folder, or None when caching is turned off by ``$JAXWEAR_CACHE_DIR``
    or when the folder cannot be written (with a warning: the run is then only slower).
    """
    folder = Path(path).expanduser() if path is not None else compilation_cache_dir()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        writable = os.access(folder, os.W_OK)
    except OSError:
        writable = False
    if not writable:
        warnings.warn(
            f"{ENV_VAR}: compilation cache folder {folder} cannot be written; compiling "
            f"without a persistent cache (set {ENV_VAR} to a writable folder, or to 'off')",
            stacklevel=2,
        )
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", _MIN_COMPILE_TIME_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder
