"""Shared helpers for the benchmarks: Markdown/JSON tables in bench/results/."""
from __future__ import annotations

import json
import platform
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def fmt(v) -> str:
    if isinstance(v, float):
        if v != v:
            return "-"
        if abs(v) >= 100:
            return f"{v:.0f}"
        if abs(v) >= 1:
            return f"{v:.2f}"
        return f"{v:.3g}"
    return str(v)


def markdown(rows: list[dict], columns: list[str]) -> str:
    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(c, "")) for c in columns) + " |")
    return "\n".join(out)


def write(name: str, title: str, rows: list[dict], columns: list[str], notes: str = "") -> str:
    RESULTS.mkdir(parents=True, exist_ok=True)
    md = f"# {title}\n\nMeasured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} on {platform.node() or 'this machine'} " \
         f"({platform.processor() or platform.machine()}, 2 cores).\n\n" + markdown(rows, columns) + "\n"
    if notes:
        md += "\n" + notes.strip() + "\n"
    for path, text in ((RESULTS / f"{name}.md", md), (RESULTS / f"{name}.json", json.dumps(rows, indent=2, default=str))):
        part = path.with_name(path.name + ".part")     # whole files only: an interrupted sweep resumes from them
        part.write_text(text)
        part.replace(path)
    return md
