"""Set-up and entry points for jaxwear: ``python3 tasks.py report``, ``python3 tasks.py test``
and ``python3 tasks.py lint``.

Each command creates a local virtual environment in ``.venv`` (once), installs jaxwear into it
with its test extras, and runs the job inside it. Only Python >= 3.11 with ``venv`` and ``pip``
is needed on the machine. ``test`` runs pytest (on up to 4 workers, the tests of a file, or of an
``xdist_group``, kept on one since they share compiled programs: ``--dist loadgroup``, the groups
made in ``tests/conftest.py``); ``lint`` runs ``ruff check`` on the package, the tests and the
benchmarks; extra arguments go to pytest or ruff.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PY = BIN / ("python.exe" if os.name == "nt" else "python")
STAMP = VENV / ".jaxwear-installed"


def _requirements_digest() -> str:
    return hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()


def ensure_env() -> None:
    """Create ``.venv`` and install jaxwear[test] editable, unless already up to date."""
    if sys.version_info < (3, 11):
        sys.exit(f"jaxwear needs Python >= 3.11, this is {sys.version.split()[0]}")
    if not PY.exists():
        print(f"[tasks] creating virtual environment in {VENV}", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    digest = _requirements_digest()
    if STAMP.exists() and STAMP.read_text() == digest:
        return
    print("[tasks] installing jaxwear and its dependencies into .venv", flush=True)
    subprocess.run([str(PY), "-m", "pip", "install", "--quiet", "--upgrade", "pip"], check=True)
    subprocess.run(
        [str(PY), "-m", "pip", "install", "--quiet", "-e", f"{ROOT}[test]"], check=True
    )
    STAMP.write_text(digest)


LINT_PATHS = ("jaxwear", "tests", "benchmarks")
COMMANDS = ("report", "test", "lint")


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in COMMANDS:
        print(__doc__)
        print("usage: python3 tasks.py report [--out DIR] | python3 tasks.py test [pytest args]"
              " | python3 tasks.py lint [ruff args]")
        return 2
    ensure_env()
    cmd, rest = argv[0], argv[1:]
    env = dict(os.environ)
    if cmd == "report":
        return subprocess.call([str(PY), "-m", "jaxwear.report", *rest], cwd=ROOT, env=env)
    if cmd == "lint":
        return subprocess.call([str(PY), "-m", "ruff", "check", *LINT_PATHS, *rest], cwd=ROOT,
                               env=env)
    ncpu = os.cpu_count() or 1
    chosen = any(a.startswith(("-n", "--numprocesses")) or a == "no:xdist" for a in rest)
    workers = [] if ncpu == 1 or chosen else ["-n", str(min(ncpu, 4)), "--dist", "loadgroup"]
    return subprocess.call([str(PY), "-m", "pytest", *workers, *rest], cwd=ROOT, env=env)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
