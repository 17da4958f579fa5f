"""Where a benchmark's figures come from, written beside them: the benchmarks write their own
tables (``docs/benchmarks/NAME.md`` and ``NAME.json``) with the commit, the date and the
machine (cores, CPU model, load), so that no figure in the docs is copied by hand."""

import datetime
import json
import os
import platform
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TABLES = ROOT / "docs" / "benchmarks"


def _git(*args):
    try:
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                              check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def _cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


#: The 1-minute load when the benchmark started (this module is imported at its start),
#: not when its tables are written.
START_LOAD_1MIN = os.getloadavg()[0]


def machine():
    """The run's provenance: commit (and whether the tree had changes), UTC date, cores
    usable, CPU model, 1-minute load at the start, Python."""
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return {"commit": _git("rev-parse", "--short=12", "HEAD"),
            "tree_changed": bool(dirty) if dirty is not None else None,
            "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
            "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
            else os.cpu_count(),
            "cpu": _cpu_model(), "load_1min": round(START_LOAD_1MIN, 2),
            "python": platform.python_version()}


def _cell(v):
    if v is None or (isinstance(v, float) and v != v):
        return "—"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def markdown_table(columns, rows):
    """A Markdown table: ``columns`` a list of (key, heading with unit)."""
    head = "| " + " | ".join(h for _, h in columns) + " |"
    rule = "|" + "|".join("---" for _ in columns) + "|"
    body = ["| " + " | ".join(_cell(r.get(k)) for k, _ in columns) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def write_tables(name, title, sections, command, notes=(), out_dir=None):
    """Write ``NAME.md`` (title, provenance, each section's table) and ``NAME.json`` (the same
    numbers) into ``docs/benchmarks`` (or ``out_dir``); returns the Markdown path.

    ``sections``: a list of (heading, columns, rows), ``columns`` as for
    :func:`markdown_table`.
    """
    out = Path(out_dir or TABLES)
    out.mkdir(parents=True, exist_ok=True)
    m = machine()
    lines = [f"# {title}", "",
             f"Written by `{command}` at commit `{m['commit']}`"
             + (" (with uncommitted changes)" if m["tree_changed"] else "")
             + f" on {m['date_utc']} UTC; {m['cores']} cores ({m['cpu']}), load "
             f"{m['load_1min']} at the start, Python {m['python']}. Do not edit: run the "
             f"command again.", ""]
    for heading, columns, rows in sections:
        lines += [f"## {heading}", "", markdown_table(columns, rows), ""]
    lines += [f"- {n}" for n in notes]
    md = out / f"{name}.md"
    md.write_text("\n".join(lines).rstrip() + "\n")
    (out / f"{name}.json").write_text(json.dumps(
        {"machine": m, "command": command,
         "sections": [{"heading": h, "rows": r} for h, _, r in sections]}, indent=1) + "\n")
    return md
