"""The report as a document: markdown lines, tables, figures and the numbers behind them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import json

import matplotlib.pyplot as plt  # noqa: E402

MARKER = ".jaxwear-report"


class _Report:
    """Collects markdown, figures and numbers; writes them into ``out``."""

    def __init__(self, out: Path):
        self.out = out
        self.figures = out / "figures"
        self.lines: list[str] = []
        self.results: dict[str, Any] = {}

    def md(self, *lines: str) -> None:
        self.lines.extend(lines)

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        self.lines.append("| " + " | ".join(header) + " |")
        self.lines.append("|" + "---|" * len(header))
        for r in rows:
            self.lines.append("| " + " | ".join(r) + " |")
        self.lines.append("")

    def figure(self, fig, name: str, caption: str) -> None:
        self.figures.mkdir(parents=True, exist_ok=True)
        fig.savefig(self.figures / name, dpi=130, bbox_inches="tight")
        plt.close(fig)
        self.lines.append(f"![{caption}](figures/{name})")
        self.lines.append(f"*{caption}*")
        self.lines.append("")

    def write(self) -> None:
        (self.out / "report.md").write_text("\n".join(self.lines) + "\n")
        (self.out / "results.json").write_text(json.dumps(self.results, indent=2, default=float))


def _prepare_out(out: Path) -> None:
    if out.exists():
        if not out.is_dir():
            raise FileExistsError(f"--out {out} exists and is not a folder; choose another path")
        if any(out.iterdir()) and not (out / MARKER).exists():
            raise FileExistsError(
                f"--out {out} exists, is not empty and was not written by jaxwear.report; "
                "refusing to write into it (choose a new or empty folder)"
            )
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text("written by python -m jaxwear.report; safe to overwrite\n")


def _g(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"
