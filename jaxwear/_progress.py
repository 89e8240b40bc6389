"""Progress bars for long work: quiet unless the stream is a terminal.

One place decides how jaxwear shows progress, so that the report's sections, the wear transient,
``python -m jaxwear.fit wear`` and the mesoscale runs look alike:

- :func:`progress_bar` wraps `tqdm <https://tqdm.github.io>`_ (elapsed time, rate and an
  estimate of the time left); it is disabled when the stream is not a terminal (CI, pipes,
  notebooks that capture stderr), unless ``enabled`` says otherwise;
- :func:`wear_progress_meter` gives the diffrax progress meter for a transient: diffrax's own
  ``TqdmProgressMeter`` on a terminal, ``NoProgressMeter`` elsewhere.
"""

from __future__ import annotations

import sys
from typing import IO

import diffrax as dfx
from tqdm.auto import tqdm

__all__ = ["is_terminal", "progress_bar", "wear_progress_meter"]


def is_terminal(stream: IO | None = None) -> bool:
    """Whether `stream` (default ``sys.stderr``) is an interactive terminal."""
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if isatty is not None else False
    except ValueError:  # a closed stream
        return False


def progress_bar(
    total: float | None,
    desc: str,
    *,
    unit: str = "it",
    stream: IO | None = None,
    enabled: bool | None = None,
) -> tqdm:
    """A ``tqdm`` bar of `total` units of `unit`, labelled `desc`, written to `stream`.

    `enabled`: None (default) shows the bar only when `stream` is a terminal; True or False
    force it on or off. Use it as a context manager and call ``bar.update(n)``.
    """
    stream = sys.stderr if stream is None else stream
    show = is_terminal(stream) if enabled is None else bool(enabled)
    return tqdm(total=total, desc=desc, unit=unit, file=stream, disable=not show,
                dynamic_ncols=True, leave=True)


def wear_progress_meter(enabled: bool | None = None) -> dfx.AbstractProgressMeter:
    """The diffrax progress meter for a wear transient: a tqdm bar on a terminal, else none."""
    show = is_terminal() if enabled is None else bool(enabled)
    return dfx.TqdmProgressMeter() if show else dfx.NoProgressMeter()
