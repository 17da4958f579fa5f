"""The documentation's links: every relative link in README.md and docs/*.md resolves to a
file or folder of the repository, and every ``#anchor`` (in the same page or another)
matches a heading of the target page under GitHub's rules (lowercase, punctuation removed,
spaces to ``-``, ``-1``, ``-2`` ... for repeated headings). The test fails listing every
broken link.

Two kinds of target may be absent: a benchmark table ``docs/benchmarks/NAME.md`` (or
``.json``) that a script in ``bench/`` writes (``write_tables("NAME", ...)``) but that has
not been run yet, and the pages listed in ``PENDING``. Once such a file exists it is checked like
any other.
"""

import re
import unicodedata
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parents[1]

#: Pages linked before they land ({"docs/NAME.md": "why"}); remove an entry once its page
#: exists.
PENDING = {}

FENCE = re.compile(r"^\s{0,3}(`{3,}|~{3,})")
CODE_SPAN = re.compile(r"(`+)(.+?)\1")
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]*)>?(?:\s+\"[^\"]*\")?\s*\)")
REF_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+\"[^\"]*\")?\s*$")
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)(?:\s+#+)?\s*$")
HTML_ID = re.compile(r"<a\s[^>]*(?:name|id)=\"([^\"]+)\"", re.IGNORECASE)
SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def pages():
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _prose_lines(text):
    """(line number, line) of the text outside fenced code blocks."""
    fence = None
    for n, line in enumerate(text.splitlines(), 1):
        m = FENCE.match(line)
        if m:
            mark = m.group(1)
            if fence is None:
                fence = mark
            elif mark[0] == fence[0] and len(mark) >= len(fence):
                fence = None
            continue
        if fence is None:
            yield n, line


def _strip_inline(text):
    """Heading text as GitHub renders it: link and image texts kept, emphasis markers, HTML
    tags and the backticks of code spans removed (the spans' content kept verbatim)."""
    out = []
    for k, part in enumerate(CODE_SPAN.split(text)):
        if k % 3 == 2:  # a code span's content
            out.append(part)
            continue
        if k % 3 == 1:  # the span's backticks
            continue
        part = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", part)
        part = re.sub(r"<[^>]+>", "", part)
        part = re.sub(r"(\*{1,3})(\S.*?\S|\S)\1", r"\2", part)
        part = re.sub(r"(?<![\w])(_{1,3})(\S.*?\S|\S)\1(?![\w])", r"\2", part)
        out.append(part)
    return "".join(out)


def slug(heading):
    """GitHub's anchor of a heading: lowercase, every character that is not a letter, a
    mark, a digit, a connector (``_``), a space or ``-`` removed, spaces to ``-``."""
    kept = []
    for ch in _strip_inline(heading).strip().lower():
        cat = unicodedata.category(ch)
        if ch in " -" or cat[0] in "LM" or cat in ("Nd", "Nl", "Pc"):
            kept.append(ch)
    return "".join(kept).replace(" ", "-")


def anchors(path):
    """Every anchor of a Markdown page: its headings' slugs (repeats numbered) and HTML
    ``name``/``id`` attributes."""
    seen, out = {}, set()
    for _, line in _prose_lines(path.read_text(encoding="utf-8")):
        m = HEADING.match(line)
        if m:
            base = slug(m.group(2))
            n = seen.get(base, 0)
            seen[base] = n + 1
            out.add(base if n == 0 else f"{base}-{n}")
        out.update(HTML_ID.findall(line))
    return out


def links(path):
    """(line number, target) of every link and link definition outside code."""
    for n, line in _prose_lines(path.read_text(encoding="utf-8")):
        line = CODE_SPAN.sub("", line)
        for m in LINK.finditer(line):
            yield n, m.group(1)
        m = REF_DEF.match(line)
        if m:
            yield n, m.group(1)


def generated_tables(root=ROOT):
    """The benchmark tables the scripts in bench/ write (relative paths)."""
    names = set()
    for script in (root / "bench").glob("*.py"):
        names.update(re.findall(r"write_tables\(\s*[\"']([\w.-]+)[\"']",
                                script.read_text(encoding="utf-8")))
    return {f"docs/benchmarks/{n}.{ext}" for n in names for ext in ("md", "json")}


def broken_links(files, root=ROOT, allowed_absent=()):
    """Every broken relative link of ``files``, as ``page:line: target: why``."""
    root = Path(root).resolve()
    allowed = set(allowed_absent)
    cache, broken = {}, []
    for page in (Path(f).resolve() for f in files):
        for n, target in links(page):
            if not target or SCHEME.match(target) or target.startswith("//"):
                continue  # an absolute URL: not checked here
            where = f"{page.relative_to(root)}:{n}: {target}"
            file_part, _, anchor = target.partition("#")
            dest = page if not file_part else (page.parent / unquote(file_part)).resolve()
            try:
                rel = dest.relative_to(root).as_posix()
            except ValueError:
                broken.append(f"{where}: outside the repository")
                continue
            if not dest.exists():
                if rel not in allowed:
                    broken.append(f"{where}: no such file")
                continue
            if anchor and dest.suffix == ".md":
                if dest not in cache:
                    cache[dest] = anchors(dest)
                if unquote(anchor) not in cache[dest]:
                    broken.append(f"{where}: no heading '#{anchor}' in {rel}")
    return broken


def test_every_relative_link_and_anchor_resolves():
    broken = broken_links(pages(), allowed_absent=generated_tables() | set(PENDING))
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_the_pages_are_found():
    names = {p.relative_to(ROOT).as_posix() for p in pages()}
    assert {"README.md", "docs/index.md", "docs/trackers.md"} <= names


def test_github_anchor_rules():
    assert slug("The two commands") == "the-two-commands"
    assert slug("What vsreplay writes, and what it never touches") == (
        "what-vsreplay-writes-and-what-it-never-touches")
    assert slug("The seed paper's servo experiment") == "the-seed-papers-servo-experiment"
    assert slug("bench_tracker") == "bench_tracker"
    assert slug("VOT's formats") == "vots-formats"
    assert slug("Trackers in other processes: TraX") == "trackers-in-other-processes-trax"
    assert slug("The `[sweep]` gate, *briefly*") == "the-sweep-gate-briefly"
    assert slug("A [linked](x.md) _word_ and snake_case") == "a-linked-word-and-snake_case"
    assert slug("Dataset format, version 1") == "dataset-format-version-1"


def test_a_broken_link_or_anchor_is_reported(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "b.md").write_text("# Bee\n\n## Twice\n\n## Twice\n")
    page = tmp_path / "docs" / "a.md"
    page.write_text(
        "# A page\n\n"
        "[ok](b.md) [ok](b.md#bee) [ok](b.md#twice-1) [ok](#a-page) [web](https://x.org/y)\n"
        "[gone](missing.md) [bad anchor](b.md#wasp) [here](#nowhere) [out](../../elsewhere.md)\n"
        "[later](later.md)\n"
        "```\n[in code](nothing.md)\n```\n"
        "`[inline](nothing.md)`\n")
    broken = broken_links([page], root=tmp_path, allowed_absent={"docs/later.md"})
    assert [b.split(": ", 2)[1:] for b in broken] == [
        ["missing.md", "no such file"],
        ["b.md#wasp", "no heading '#wasp' in docs/b.md"],
        ["#nowhere", "no heading '#nowhere' in docs/a.md"],
        ["../../elsewhere.md", "outside the repository"]]
