"""Figure helpers of every report: one palette, matplotlib text, inline SVG, axes style."""

import hashlib
import io
import re

import matplotlib as mpl

#: What a table cell or a label shows for a value that does not exist.
MISSING = "—"

#: The one palette of series (trackers, servo runs, laws): no green and no red (the truth
#: is drawn green, its hidden part red). Cyan is late: next to the green truth it is the
#: hardest to tell apart.
PALETTE = ("#1f77b4", "#ff7f0e", "#9467bd", "#e377c2", "#8c564b", "#bcbd22",
           "#17becf", "#7f7f7f", "#393b79", "#ad494a", "#637939", "#7b4173")


def _builtin_colors():
    """Each built-in contour tracker's own colour (the registry's order)."""
    from vsreplay.replay.registry import BUILTINS

    names = [n for n, e in BUILTINS.items() if e.capabilities.output != "points"]
    return dict(zip(names, PALETTE, strict=False))


#: Each built-in tracker has its own colour in every report (a label "seed [folder]" takes
#: its tracker's).
TRACKER_COLORS = _builtin_colors()


def tracker_colors(labels):
    """Colour of each tracker label, the same for a name in every report: fixed for the
    built-in trackers; any other name takes the spare colour its name's hash picks (the
    next free one where two names of one report pick the same)."""
    spare = [c for c in PALETTE if c not in TRACKER_COLORS.values()]
    out, taken = {}, set()
    for lab in labels:
        base = lab.split(" [", 1)[0]
        c = TRACKER_COLORS.get(base)
        if c is None or c in taken:
            start = int(hashlib.sha256(base.encode()).hexdigest(), 16) % len(spare)
            ring = spare[start:] + spare[:start]
            c = next((x for x in ring if x not in taken), ring[0])
        out[lab] = c
        taken.add(c)
    return out


#: Stages of a tracker's step (a stacked timing bar: neighbours must differ).
STAGE_COLORS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860",
                "#da8bc3", "#8c8c8c", "#ccb974", "#64b5cd", "#1b9e77", "#d95f02",
                "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#386cb0",
                "#bf5b17", "#666666")
#: The truth's visible and hidden parts; a target, limits and references.
TRUTH_VISIBLE = "#28e63c"
TRUTH_HIDDEN = "#f02828"
REFERENCE = "#d62728"


def series_color(i):
    """The ``i``-th series' colour (the palette, round)."""
    return PALETTE[i % len(PALETTE)]


def mpl_text(text):
    """A string safe to show as matplotlib text (no mathtext, no hidden legend label)."""
    text = str(text).replace("$", r"\$")
    return " " + text if text.startswith("_") else text


def inline_svg(fig, prefix):
    """Inline SVG of ``fig``: no XML prolog or metadata, ids unique in the page."""
    buf = io.StringIO()
    with mpl.rc_context({"svg.fonttype": "none", "svg.hashsalt": "vsreplay-report"}):
        fig.savefig(buf, format="svg", metadata={"Date": None}, bbox_inches="tight")
    text = buf.getvalue()
    text = text[text.index("<svg"):]
    text = re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.S)
    ids = set(re.findall(r'\bid="([^"]+)"', text))
    text = re.sub(r'\bid="([^"]+)"', lambda m: f'id="{prefix}-{m[1]}"', text)
    text = re.sub(r'(url\(#|href="#)([^")]+)',
                  lambda m: f"{m[1]}{prefix}-{m[2]}" if m[2] in ids else m[0], text)
    head = re.match(r"<svg[^>]*>", text)[0]
    new_head = re.sub(r'\s(width|height)="[^"]*"', "", head).replace(
        "<svg", '<svg class="fig" role="img"', 1)
    return text.replace(head, new_head, 1)


def style_axes(ax):
    ax.grid(True, which="major", color="0.88", lw=0.7)
    ax.set_axisbelow(True)
    for s in ("top", "right"):
        ax.spines[s].set_visible(False)
