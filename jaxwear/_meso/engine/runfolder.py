"""The folder of a mesoscale run: what it holds, written so that an interrupted run loses nothing.

``python -m jaxwear.meso`` writes, into a folder of its own:

- ``scene.json``: the resolved scene (every value, defaults filled in) and its digest
  (:func:`jaxwear._meso.engine.scene.scene_digest`), written first;
- ``initial.npz``: the state at t = 0 (the reference surface of the wear and damage levels);
- ``frames/NNNNNNNNN.npz``: one file per saved frame (N the step), each written once, atomically,
  as its chunk ends;
- ``history.csv``: rewritten atomically (a temporary file, then a rename) after every chunk,
  from the initial frame and every frame so far;
- ``checkpoint.npz``: the state after the last chunk, written after that chunk's frame and
  history, with the scene's digest;
- at the end: ``trajectory.npz`` (the frames stacked), ``summary.json``, ``wear.png``,
  ``frames.png`` (and ``vtk/`` with ``--vtk``).

A run killed at any point therefore leaves a checkpoint no later than its frames and history;
``--restart FOLDER`` continues it in the same folder from the checkpoint (frames past the
checkpoint, written just before a kill, are dropped and computed again, bit for bit the same) and
reports from ``initial.npz``, so that every output equals the uninterrupted run's.
"""

from __future__ import annotations

import json
import os

import numpy as np

from .run import Frame

__all__ = [
    "MANIFEST",
    "FORMAT",
    "write_atomic",
    "write_manifest",
    "read_manifest",
    "frame_path",
    "save_frame",
    "load_frame",
    "saved_frame_steps",
    "scene_differences",
]

MANIFEST = "scene.json"
FORMAT = "jaxwear.meso run 1"
_FIELDS = [f.name for f in Frame.__dataclass_fields__.values()]


def write_atomic(path: str, write) -> None:
    """Call ``write(fh)`` on a temporary file beside `path` (binary), then rename it to `path`:
    a reader (or a run killed meanwhile) sees the old file or the new one, never half of it."""
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as fh:
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_manifest(folder: str, values: dict, digest: str, source: str, vtk: bool) -> None:
    """Write ``scene.json`` of a run folder (the resolved scene, its digest, the options)."""
    doc = {"format": FORMAT, "digest": digest, "source": source, "vtk": bool(vtk), "scene": values}
    write_atomic(
        os.path.join(folder, MANIFEST), lambda fh: fh.write(json.dumps(doc, indent=1).encode())
    )


def read_manifest(folder: str) -> dict:
    """``scene.json`` of a run folder; ``ValueError`` (one line) if it is missing or foreign."""
    path = os.path.join(folder, MANIFEST)
    if not os.path.isfile(path):
        raise ValueError(f"{folder} is not the folder of a jaxwear.meso run (no {MANIFEST})")
    try:
        with open(path) as fh:
            doc = json.load(fh)
    except (OSError, ValueError) as e:
        raise ValueError(f"{path} is not readable ({type(e).__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT!r} manifest")
    return doc


def scene_differences(old: dict, new: dict) -> list[str]:
    """``[section] key: old -> new`` for every value (but ``[scene] steps``) that differs."""
    out = []
    for sec in sorted(set(old) | set(new)):
        a, b = old.get(sec, {}), new.get(sec, {})
        for k in sorted(set(a) | set(b)):
            if (sec, k) == ("scene", "steps"):
                continue
            va, vb = a.get(k), b.get(k)
            if va is None or vb is None or float(va) != float(vb):
                out.append(f"[{sec}] {k}: {va!r} -> {vb!r}")
    return out


def frame_path(folder: str, step: int) -> str:
    return os.path.join(folder, "frames", f"{int(step):09d}.npz")


def save_frame(folder: str, frame: Frame) -> None:
    """Write a frame to ``frames/`` (atomically)."""
    os.makedirs(os.path.join(folder, "frames"), exist_ok=True)
    arrays = {k: np.asarray(getattr(frame, k)) for k in _FIELDS}
    write_atomic(frame_path(folder, frame.step), lambda fh: np.savez(fh, **arrays))


def load_frame(path: str) -> Frame:
    """A frame written by :func:`save_frame`; ``ValueError`` (one line) if unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in _FIELDS}
    except Exception as e:
        raise ValueError(f"frame {path} is not readable ({type(e).__name__})") from None
    scalars = {"step": int, "time": float, "work": float, "n_contacts": int, "n_builds": int}
    return Frame(**{k: (scalars[k](v) if k in scalars else v) for k, v in d.items()})


def saved_frame_steps(folder: str) -> list[int]:
    """Steps of the frames in ``frames/`` (sorted)."""
    d = os.path.join(folder, "frames")
    if not os.path.isdir(d):
        return []
    return sorted(int(f[:-4]) for f in os.listdir(d) if f.endswith(".npz") and f[:-4].isdigit())
