"""The gate's verdict as text, Markdown (a CI job summary) and JUnit XML."""

import re
import xml.etree.ElementTree as ET
from pathlib import Path

from vsreplay.outputs import write_file_atomic
from vsreplay.reports.gate import _num


def format_text(result):
    """Plain text for a terminal: one line per check and a verdict line."""
    lines = [f"gate: {len(result.runs)} run{'s' if len(result.runs) != 1 else ''}: "
             + ", ".join(result.runs)]
    for c in result.checks:
        how = "" if c.computable else \
            f" (not computable: counted as {'a pass' if c.passed else 'a failure'})"
        lines.append(f"{c.mark:<4}  {c.tracker} on {c.dataset} ({c.run}): {c.message}{how}")
    n, f = len(result.checks), len(result.failed)
    lines.append(f"gate {'passed' if result.passed else 'FAILED'}: {n - f} of {n} checks "
                 f"passed" + (f", {f} failed" if f else ""))
    return "\n".join(lines)


_MD_SPECIAL = re.compile(r"([\\`*_\[\]|#<>!~])")


def _md(text):
    """Text from the input (names, paths) for a Markdown table cell: one line, every
    Markdown special backslash-escaped, ``&`` as an entity."""
    text = " ".join(str(text).split()).replace("&", "&amp;")
    return _MD_SPECIAL.sub(r"\\\1", text)


def _md_code(text):
    """A code span in a table cell (a pipe still needs its backslash in a table)."""
    text = " ".join(str(text).split()).replace("`", "'").replace("|", "\\|")
    return f"`{text}`"


def markdown(result):
    """The gate result as Markdown (a verdict and a table of the checks)."""
    n, f = len(result.checks), len(result.failed)
    verdict = "PASSED" if result.passed else "FAILED"
    out = [f"# Gate {verdict}", "",
           f"{n - f} of {n} checks passed" + (f", **{f} failed**" if f else "") + ".", ""]
    if result.config is not None:
        out += [f"Configuration: {_md_code(result.config)}", ""]
    out += ["| result | tracker | dataset | metric | value | unit | threshold | check |",
            "|---|---|---|---|---:|---|---:|---|"]
    for c in result.checks:
        res = {"PASS": "pass", "FAIL": "**FAIL**"}.get(c.mark, "n/a")
        out.append(f"| {res} | {_md(c.tracker)} | {_md(c.dataset)} | {_md_code(c.metric)} | "
                   f"{_num(c.value) if c.value is not None else '—'} | {_md(c.unit)} | "
                   f"{_md(c.threshold_text)} | {_md(c.message)} |")
    out += ["", "Runs:", ""] + [f"- {_md_code(r)}" for r in result.runs]
    return "\n".join(out) + "\n"


def write_markdown(result, path, inputs=()):
    """Write :func:`markdown` of ``result`` to ``path``; returns the path."""
    return _write(Path(path), markdown(result), inputs)


# XML 1.0 forbids most control characters even escaped: replace them.
_XML_BAD = re.compile("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _x(text):
    return _XML_BAD.sub("\ufffd", str(text))


def junit_tree(result):
    """The gate result as a JUnit XML tree: one testsuite per run, one testcase per
    check, a ``<failure>`` in each failed one."""
    root = ET.Element("testsuites", name="vsreplay gate", tests=str(len(result.checks)),
                      failures=str(len(result.failed)), errors="0")
    for run in result.runs or sorted({c.run for c in result.checks}):
        checks = [c for c in result.checks if c.run == run]
        first = checks[0] if checks else None
        name = f"{first.tracker} on {first.dataset}" if first else run
        suite = ET.SubElement(root, "testsuite", name=_x(f"gate: {name}"),
                              tests=str(len(checks)),
                              failures=str(sum(not c.passed for c in checks)),
                              errors="0", skipped="0", time="0")
        props = ET.SubElement(suite, "properties")
        ET.SubElement(props, "property", name="run", value=_x(run))
        if result.config is not None:
            ET.SubElement(props, "property", name="config", value=_x(result.config))
        for c in checks:
            case = ET.SubElement(suite, "testcase", name=_x(c.name),
                                 classname=_x(f"vsreplay.gate.{c.tracker}.{c.dataset}"),
                                 time="0")
            if not c.passed:
                fail = ET.SubElement(case, "failure", message=_x(c.message),
                                     type="threshold")
                value = "None" if c.value is None else f"{_num(c.value)} {c.unit}".strip()
                fail.text = _x(f"run: {c.run}\nmetric: {c.metric}\nvalue: {value}\n"
                               f"threshold: {c.threshold_text} {c.unit}".rstrip()
                               + (f"\nbaseline: {c.baseline}" if c.baseline else ""))
            else:
                out = ET.SubElement(case, "system-out")
                out.text = _x(c.message)
    ET.indent(root)
    return ET.ElementTree(root)


def write_junit(result, path, inputs=()):
    """Write the JUnit XML of ``result`` (see :func:`junit_tree`); returns the path."""
    path = Path(path)
    buf = ET.tostring(junit_tree(result).getroot(), encoding="unicode", xml_declaration=False)
    return _write(path, '<?xml version="1.0" encoding="UTF-8"?>\n' + buf + "\n", inputs)


def _write(path, text, inputs):
    return write_file_atomic(path, text, inputs=inputs, what="gate result")
