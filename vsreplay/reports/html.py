"""The HTML report: one self-contained offline file comparing trackers on datasets.

:func:`write_report` reads run folders (see :mod:`vsreplay.replay.scoring`) and writes
one HTML file with no external resource: figures are inline SVG drawn by matplotlib
(text kept as text), frames are base64 JPEG. It holds

* a scorecard (rows: trackers, columns grouped by dataset) of the key metrics;
* per dataset: contour error against frame with the occluded fraction shaded and the
  failures marked, precision curves, median time per stage, a strip of frames with the
  true contour and every tracker's contour drawn on them, and (collapsed) every summary
  metric and the error by occlusion bin;
* the metric spec version, the datasets' scenario and seed and the tracker
  configurations.

Every string read from the runs (tracker names, scenario names, paths, configuration
values) is escaped by jinja2's autoescaping; a Content-Security-Policy forbids any
script and any network fetch.
"""

import base64
import datetime as _dt
import io
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import jinja2
import matplotlib as mpl
import numpy as np
from markupsafe import Markup
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from vsreplay.dataset import OCCLUDED, OUTSIDE
from vsreplay.errors import InputError, VsreplayError
from vsreplay.fileio import sha256_file
from vsreplay.outputs import DestinationLock, check_destination, write_file_atomic
from vsreplay.replay import metrics
from vsreplay.replay.scoring import read_run

__all__ = ["SCORECARD", "build_report", "format_metric", "write_report"]

#: The scorecard columns: (summary metric, header, unit shown, format, better).
#: ``format`` turns the run.json value into the printed text; ``better`` is "low"
#: or "high" (the best value of a dataset is shown in bold).
SCORECARD = (
    ("contour_error_mean_px", "contour error mean", "px", "{:.3f}", "low"),
    ("corner_rms_mean_px", "corner RMS mean", "px", "{:.3f}", "low"),
    ("precision_at_2px", "P@2 px", "% of scored frames", "pct", "high"),
    ("precision_at_5px", "P@5 px", "% of scored frames", "pct", "high"),
    ("failures_per_100_frames", "failures", "per 100 frames", "{:.2f}", "low"),
    ("time_median_ms", "median time", "ms/frame", "{:.2f}", "low"),
    ("fps", "throughput", "frames/s", "{:.1f}", "high"),
)
_FORMATS = {m: fmt for m, _, _, fmt, _ in SCORECARD}
MISSING = "—"

# Tracker colours: no green and no red (the truth is drawn green, its hidden part red).
# Cyan is late: next to the green truth it is the hardest to tell apart.
_PALETTE = ("#1f77b4", "#ff7f0e", "#9467bd", "#e377c2", "#8c564b", "#bcbd22",
            "#17becf", "#7f7f7f", "#393b79", "#ad494a", "#637939", "#7b4173")
def _builtin_colors():
    """Each built-in contour tracker's own colour (the registry's order)."""
    from vsreplay.replay.registry import BUILTINS

    names = [n for n, e in BUILTINS.items() if e.capabilities.output != "points"]
    return dict(zip(names, _PALETTE, strict=False))


#: Each built-in tracker has its own colour in every report (a label "seed [folder]" takes
#: its tracker's).
TRACKER_COLORS = _builtin_colors()


def tracker_colors(labels):
    """Colour of each tracker label, the same for a name in every report: fixed for the
    built-in trackers; any other name takes the spare colour its name's hash picks (the
    next free one where two names of one report pick the same)."""
    import hashlib

    spare = [c for c in _PALETTE if c not in TRACKER_COLORS.values()]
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


_STAGE_COLORS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860",
                 "#da8bc3", "#8c8c8c", "#ccb974", "#64b5cd", "#1b9e77", "#d95f02",
                 "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#386cb0",
                 "#bf5b17", "#666666")
_TRUTH_VISIBLE = "#28e63c"
_TRUTH_HIDDEN = "#f02828"
_STRIP_FRAMES = 6
_THUMB_WIDTH = 480  # px: width of the frame crops
_PRECISION_MAX_PX = 20.0
_TEMPLATE = "report.html.j2"  # package data: vsreplay/reports/templates/


def format_metric(name, value):
    """The text the report prints for summary metric ``name`` of value ``value``.

    Scorecard metrics use their column's format (precisions as percentages with one
    decimal); others 4 significant digits; None or NaN prints as an em dash.
    """
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return MISSING if value is None or not isinstance(value, str) else value
    if not math.isfinite(value):
        return MISSING
    fmt = _FORMATS.get(name)
    if fmt == "pct":
        return f"{100.0 * value:.1f}"
    if fmt is not None:
        return fmt.format(value)
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}"


# --------------------------------------------------------------------------- loading


@dataclass
class _Run:
    path: Path
    run: dict
    df: object
    contours: np.ndarray | None
    contours_note: str | None
    tracker: str
    dataset_key: tuple
    label: str = ""
    color: str = ""


@dataclass
class _Dataset:
    key: tuple
    label: str
    info: dict
    runs: list = field(default_factory=list)


def _need(run, path, *keys, typ=None):
    """``run[k0][k1]...``; InputError naming ``run.json`` and the field when missing."""
    x = run
    for i, k in enumerate(keys):
        if not isinstance(x, dict) or k not in x:
            where = ".".join(keys[: i + 1])
            raise InputError(f"{path / 'run.json'}: field '{where}' missing")
        x = x[k]
    if typ is not None and not isinstance(x, typ):
        raise InputError(f"{path / 'run.json'}: field '{'.'.join(keys)}': expected "
                         f"{typ.__name__ if isinstance(typ, type) else 'a value'}, found "
                         f"{type(x).__name__}")
    return x


def _load_run(path):
    path = Path(path)
    run, df = read_run(path)
    if not isinstance(run, dict):
        raise InputError(f"{path / 'run.json'}: expected a JSON object, found "
                         f"{type(run).__name__}")
    tracker = _need(run, path, "tracker", "name", typ=str)
    ds = _need(run, path, "dataset", typ=dict)
    summary = _need(run, path, "summary", typ=dict)
    for k, v in summary.items():
        if not isinstance(v, dict) or "value" not in v:
            raise InputError(f"{path / 'run.json'}: field 'summary.{k}': expected an object "
                             f"with 'value' and 'unit', found {json.dumps(v)[:60]}")
    for col in ("frame", "event"):
        if col not in df:
            raise InputError(f"{path / 'frames.parquet'}: column {col!r} missing; found "
                             f"{', '.join(map(str, df.columns))}")
    contours, note = None, None
    cpath = path / "contours.npy"
    if cpath.is_file():
        try:
            contours = np.load(cpath, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as e:
            note = f"{cpath}: cannot read: {e}"
        else:
            if contours.ndim != 3 or contours.shape[2] != 2:
                note = f"{cpath}: expected shape (T, N, 2), found {contours.shape}"
                contours = None
    else:
        note = f"{cpath}: missing"
    key = (str(ds.get("path", "")), str(ds.get("manifest_sha256", "")),
           str(ds.get("scenario", "")), str(ds.get("seed", "")))
    return _Run(path, run, df, contours, note, tracker, key)


def _group(runs):
    """Datasets in order of first appearance, with labels and tracker labels/colours."""
    datasets = {}
    for r in runs:
        if r.dataset_key not in datasets:
            info = r.run["dataset"]
            datasets[r.dataset_key] = _Dataset(r.dataset_key, "", info)
        datasets[r.dataset_key].runs.append(r)
    labels = {}
    for d in datasets.values():
        base = f"{d.info.get('scenario', '?')} " + (
            "(recording)" if _is_recording(d) else f"(seed {d.info.get('seed', '?')})")
        labels[base] = labels.get(base, 0) + 1
        d.label = base if labels[base] == 1 else f"{base} #{labels[base]}"
    # a tracker run twice on one dataset (two configurations): name its folders
    for d in datasets.values():
        names = [r.tracker for r in d.runs]
        for r in d.runs:
            r.label = r.tracker if names.count(r.tracker) == 1 else f"{r.tracker} [{r.path.name}]"
    order = []
    for r in runs:
        if r.label not in order:
            order.append(r.label)
    colors = tracker_colors(order)
    for r in runs:
        r.color = colors[r.label]
    return list(datasets.values()), order, colors


def _is_recording(d):
    """Whether the runs of ``d`` were scored on an image folder (a recording: no truth but
    its corner file, no failure check, no re-initialisation)."""
    return d.info.get("kind") == "image folder"


# --------------------------------------------------------------------------- figures


def _mpl(text):
    """A string safe to show as matplotlib text (no mathtext, no hidden legend label)."""
    text = str(text).replace("$", r"\$")
    return " " + text if text.startswith("_") else text


def _svg(fig, prefix):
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


def _col(df, name):
    if name not in df:
        return np.full(len(df), np.nan)
    return np.asarray(df[name].to_numpy(dtype=np.float64, na_value=np.nan))


def _bool(df, name):
    if name not in df:
        return np.zeros(len(df), bool)
    return np.asarray(df[name].fillna(False).to_numpy(dtype=bool))


def _style(ax):
    ax.grid(True, which="major", color="0.88", lw=0.7)
    ax.set_axisbelow(True)
    for s in ("top", "right"):
        ax.spines[s].set_visible(False)


def _error_figure(d, prefix):
    """Contour error against frame, occluded fraction shaded, failures marked."""
    fig = Figure(figsize=(11.5, 3.6), layout="constrained")
    ax = fig.add_subplot()
    ax2 = ax.twinx()
    ref = d.runs[0].df
    x = _col(ref, "frame")
    occ = _col(ref, "occluded_fraction")
    outside = 1.0 - _col(ref, "inview_fraction")
    handles, labels = [], []
    if np.nanmax(np.nan_to_num(occ), initial=0) > 0:
        ax2.fill_between(x, 0, np.nan_to_num(occ), step="mid", color="0.55", alpha=0.22, lw=0)
        handles.append(Patch(color="0.55", alpha=0.35))
        labels.append("occluded fraction (right axis)")
    if np.nanmax(np.nan_to_num(outside), initial=0) > 0:
        ax2.fill_between(x, 0, np.nan_to_num(outside), step="mid", facecolor="none",
                         edgecolor="0.45", hatch="///", lw=0)
        handles.append(Patch(facecolor="none", edgecolor="0.45", hatch="///"))
        labels.append("outside the image (right axis)")
    if not handles:
        ax2.set_visible(False)
        if not _is_recording(d):  # (a recording has no truth of either)
            handles.append(Patch(color="none"))
            labels.append("no occlusion, all in view")
    ax2.set_ylim(0, 1)
    ax2.set_ylabel("fraction of contour (0–1)", color="0.35")
    ax2.tick_params(colors="0.35")
    for s in ("top",):
        ax2.spines[s].set_visible(False)
    ax.set_zorder(ax2.get_zorder() + 1)
    ax.patch.set_visible(False)
    fail_px = d.runs[0].run.get("protocol", {}).get("fail_px")
    # a recording has no contour truth: its corner file's RMS error, where it has one
    column = "corner_rms_px" if _is_recording(d) else "alignment_error_px"
    positive = []
    any_failure = False
    for r in d.runs:
        fx = _col(r.df, "frame")
        err = _col(r.df, column)  # what the failure threshold applies to
        err = np.where(_event(r.df) == "skip", np.nan, err)
        err = np.where(err > 0, err, np.nan)
        positive.append(err[np.isfinite(err)])
        ax.plot(fx, err, color=r.color, lw=1.4)
        fin = np.isfinite(err)
        alone = fin & ~np.r_[False, fin[:-1]] & ~np.r_[fin[1:], False]
        if alone.any():  # a point between gaps draws no line: show it as a dot
            ax.plot(fx[alone], err[alone], ls="none", marker="o", ms=3.5, color=r.color)
        handles.append(Line2D([], [], color=r.color, lw=1.6))
        labels.append(_mpl(r.label))
        fail = _bool(r.df, "failure")
        if fail.any():
            any_failure = True
            y = err[fail]
            y = np.where(np.isfinite(y), y, fail_px if fail_px else 1.0)
            ax.plot(fx[fail], y, ls="none", marker="X", ms=8, mfc=r.color, mec="black",
                    mew=0.8, zorder=5)
    vals = np.concatenate(positive) if positive else np.array([])
    ax.set_yscale("log")
    if len(vals):
        lo, hi = float(vals.min()), float(vals.max())
        if fail_px:
            hi = max(hi, float(fail_px))
        ax.set_ylim(lo / 1.8, hi * 1.8)
    else:
        ax.set_ylim(1e-3, 10.0)
        ax.text(0.5, 0.5, "no error to show: a recording without a corner file has no truth"
                if _is_recording(d) else "no contour error to show", transform=ax.transAxes,
                ha="center", va="center", color="0.4")
    if fail_px:
        ax.axhline(float(fail_px), color="#c0392b", ls="--", lw=1)
        handles.append(Line2D([], [], color="#c0392b", ls="--", lw=1))
        labels.append(f"failure threshold {float(fail_px):g} px")
    if any_failure:
        handles.append(Line2D([], [], ls="none", marker="X", ms=8, mfc="white", mec="black"))
        labels.append("failure")
    if len(x):
        ax.set_xlim(float(np.nanmin(x)) - 0.5, float(np.nanmax(x)) + 0.5)
    ax.set_xlabel("frame (index)")
    ax.set_ylabel("corner RMS error (px, log scale)" if column == "corner_rms_px"
                  else "alignment error (px, log scale)")
    _style(ax)
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.07, 1.0), frameon=False,
              fontsize=9)
    return _svg(fig, prefix)


def _event(df):
    return df["event"].astype(str).to_numpy() if "event" in df else np.full(len(df), "track")


def _precision_errors(r):
    """The errors the summary's precisions use: corner RMS, else contour error (scored)."""
    scored = _bool(r.df, "scored")
    corner = _col(r.df, "corner_rms_px")[scored]
    if np.isfinite(corner).any():
        return corner, "corner RMS"
    return _col(r.df, "contour_error_px")[scored], "contour"


def _sqrt(x):
    return np.sqrt(np.maximum(x, 0.0))


def _precision_figure(d, prefix):
    fig = Figure(figsize=(5.6, 3.6), layout="constrained")
    ax = fig.add_subplot()
    t = np.linspace(0.0, _PRECISION_MAX_PX, 401)
    kinds = set()
    handles, labels = [], []
    for r in d.runs:
        e, kind = _precision_errors(r)
        kinds.add(kind)
        e = np.nan_to_num(e, nan=np.inf)
        if len(e):
            p = (e[None, :] <= t[:, None]).mean(axis=1)
            ax.plot(t, p, color=r.color, lw=1.6, drawstyle="steps-post")
        handles.append(Line2D([], [], color=r.color, lw=1.6))
        labels.append(_mpl(r.label) + ("" if len(kinds) == 1 and kind == "corner RMS"
                                       else f" ({kind})"))
    for th in (2.0, 5.0):
        ax.axvline(th, color="0.6", ls=":", lw=1)
    ax.set_xscale("function", functions=(_sqrt, np.square))
    ticks = [t for t in (0, 0.5, 1, 2, 3, 5, 10, 15, 20) if t <= _PRECISION_MAX_PX]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xlim(0, _PRECISION_MAX_PX)
    ax.set_ylim(-0.02, 1.02)
    what = "corner RMS error" if kinds == {"corner RMS"} else "error"
    ax.set_xlabel(f"threshold on {what} (px, square-root scale)")
    ax.set_ylabel("scored frames within threshold\n(fraction, 0–1)")
    _style(ax)
    ax.legend(handles, labels, loc="lower right", frameon=True, framealpha=0.9, fontsize=9)
    return _svg(fig, prefix)


def _stage_name(name):
    return name[:-3] if name.endswith("_ms") else name


def _timing_figure(d, prefix):
    """Stacked bars of the median time of each stage, one bar per tracker."""
    runs = d.runs
    fig = Figure(figsize=(5.6, 1.5 + 0.55 * len(runs)), layout="constrained")
    ax = fig.add_subplot()
    stages = []  # display names; "match_ms" and "match" are one stage
    for r in runs:
        for s in (r.run.get("stage_timing_ms") or {}):
            if _stage_name(s) != "total" and _stage_name(s) not in stages:
                stages.append(_stage_name(s))
    colors = {s: _STAGE_COLORS[i % len(_STAGE_COLORS)] for i, s in enumerate(stages)}
    y = np.arange(len(runs))[::-1]
    bars = []
    xmax = 0.0
    for yi, r in zip(y, runs, strict=True):
        left = 0.0
        timing = {_stage_name(k): v for k, v in (r.run.get("stage_timing_ms") or {}).items()}
        for s in stages:
            st = timing.get(s)
            v = st.get("median_ms") if isinstance(st, dict) else None
            if isinstance(v, int | float) and math.isfinite(v) and v > 0:
                ax.barh(yi, v, left=left, color=colors[s], height=0.62, edgecolor="white",
                        lw=0.6)
                bars.append((yi, left, v, s))
                left += v
        step = r.run["summary"].get("time_median_ms", {}).get("value")
        if isinstance(step, int | float) and math.isfinite(step):
            ax.plot([step], [yi], marker="D", color="black", ms=5, ls="none", zorder=4)
            xmax = max(xmax, step)
        xmax = max(xmax, left)
        if left == 0.0:
            ax.text(0, yi, "  no stage timing", va="center", fontsize=8, color="0.4")
    xmax = xmax or 1.0
    for yi, left, v, s in bars:  # name the stages wide enough to hold their name
        name = _mpl(s)
        if v >= xmax * (0.022 * len(name) + 0.02):
            ax.text(left + v / 2, yi, name, ha="center", va="center", fontsize=8,
                    color="white")
    ax.set_xlim(0, xmax * 1.05)
    ax.set_yticks(y, [_mpl(r.label) for r in runs])
    ax.set_xlabel("median time per tracked frame (ms)")
    ax.set_ylim(-0.6, len(runs) - 0.4)
    _style(ax)
    ax.grid(False, axis="y")
    handles = [Patch(color=colors[s]) for s in stages]
    labels = [_mpl(s) for s in stages]
    handles.append(Line2D([], [], marker="D", color="black", ms=5, ls="none"))
    labels.append("median whole step")
    ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.28),
              frameon=False, fontsize=8.5, ncol=4, columnspacing=1.2, handlelength=1.2)
    return _svg(fig, prefix)


# --------------------------------------------------------------------------- frame strip


def _hex_rgb(color):
    c = color.lstrip("#")
    return tuple(int(c[i:i + 2], 16) for i in (0, 2, 4))



def _strip(d):
    """``(thumbnails, note)``: frames with the truth and each tracker's contour drawn."""
    from vsreplay.dataset import open_dataset

    path = d.info.get("path")
    if not path:
        return [], "frames not shown: run.json has no dataset path"
    if _is_recording(d):
        return _strip_recording(d, path)
    try:
        ds = open_dataset(path)
        sha = d.info.get("manifest_sha256")
        if sha and sha256_file(Path(path) / "manifest.json") != sha:
            return [], (f"frames not shown: the dataset at {path} is not the one scored "
                        f"(its manifest.json sha256 differs from run.json's)")
        uv, flags = ds.contours()
        T = ds.n_frames
        if T == 0:
            return [], "frames not shown: the dataset has no frames"
        ks = sorted({int(k) for k in np.linspace(0, T - 1, min(_STRIP_FRAMES, T)).round()})
        thumbs = []
        for k in ks:
            frame = next(ds.frames(k, k + 1))
            img, zoom = _thumbnail(frame.image, np.asarray(uv[k]), np.asarray(flags[k]),
                                   d.runs, k)
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, 90])
            if not ok:
                raise VsreplayError("JPEG encoding failed")
            occ = frame.truth.get("occluded_fraction")
            thumbs.append({
                "frame": k, "time_s": frame.time_s, "zoom": zoom,
                "occluded": None if occ is None or not np.isfinite(occ) else 100.0 * occ,
                "src": "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode(),
                "states": [s for r in d.runs if (s := _state(r, k))["state"]],
            })
    except (VsreplayError, OSError, StopIteration, IndexError) as e:
        return [], f"frames not shown: {e}"
    notes = [f"{r.label}: contour not drawn ({r.contours_note})" for r in d.runs
             if r.contours_note]
    return thumbs, "; ".join(notes) or None


def _strip_recording(d, path):
    """The thumbnails of a recording's runs: each tracker's contour, and the corner file's
    quadrilateral (green) where there is one."""
    from vsreplay.dataset import ImageFolder

    corners = d.info.get("corners_file")
    try:
        if corners and d.info.get("corners_sha256") and \
                sha256_file(corners) != d.info["corners_sha256"]:
            corners = None  # changed since the run: not the truth it was scored on
        folder = ImageFolder(path, corners=corners or None)
        T = len(folder)
        ks = sorted({int(k) for k in np.linspace(0, T - 1, min(_STRIP_FRAMES, T)).round()})
        thumbs = []
        for k in ks:
            frame = next(folder.frames(k, k + 1))
            quad = folder.corners[k] if folder.corners is not None else np.zeros((0, 2))
            img, zoom = _thumbnail(frame.image, quad, np.zeros(len(quad), np.uint8),
                                   d.runs, k)
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, 90])
            if not ok:
                raise VsreplayError("JPEG encoding failed")
            thumbs.append({
                "frame": k, "time_s": frame.time_s, "zoom": zoom, "occluded": None,
                "src": "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode(),
                "states": [s for r in d.runs if (s := _state(r, k))["state"]]})
    except (VsreplayError, OSError, StopIteration, IndexError) as e:
        return [], f"frames not shown: {e}"
    note = "the recording's frames: each tracker's contour" + (
        ", the corner file's quadrilateral in green" if folder.corners is not None else
        " (no corner file: no truth drawn)")
    return thumbs, note


def _run_contour(r, k):
    if r.contours is None or k >= len(r.contours):
        return None
    c = np.asarray(r.contours[k], dtype=np.float64)
    c = c[np.all(np.isfinite(c), axis=1)]
    return c if len(c) >= 2 else None


def _crop_box(shape, truth_uv, flags, contours):
    """A crop around the target and the tracked contours, 4:3 where the image allows:
    ``((x0, y0, x1, y1) integer px, (w, h) unrounded size)``."""
    H, W = shape[:2]
    pts = [truth_uv[(flags & OUTSIDE) == 0]] + [c for c in contours if c is not None]
    pts = np.concatenate([p for p in pts if len(p)]) if any(len(p) for p in pts) else None
    if pts is None:
        return (0, 0, W, H), (float(W), float(H))
    pts = np.clip(pts, [0, 0], [W - 1, H - 1])
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    w = max(x1 - x0, 16.0) * 1.3 + 16
    h = max(y1 - y0, 16.0) * 1.3 + 16
    w, h = max(w, h * 4 / 3), max(h, w * 3 / 4)
    w, h = min(w, W), min(h, H)
    x0 = round(min(max(cx - w / 2, 0), W - w))
    y0 = round(min(max(cy - h / 2, 0), H - h))
    return (x0, y0, min(x0 + round(w), W), min(y0 + round(h), H)), (w, h)


def _thumbnail(image, truth_uv, flags, runs, k):
    """The frame cropped around the target: the true contour as a translucent band
    (green visible, red hidden), each tracker's contour as a 2 px line over it."""
    contours = [_run_contour(r, k) for r in runs]
    (x0, y0, x1, y1), (w, h) = _crop_box(image.shape, truth_uv, flags, contours)
    crop = image[y0:y1, x0:x1]
    scale = min(_THUMB_WIDTH / w, 3.0)
    size = (round(w * scale), round(h * scale))  # the aspect ratio of the unrounded box
    img = cv2.resize(crop if crop.ndim == 3 else cv2.cvtColor(crop, cv2.COLOR_GRAY2RGB), size,
                     interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    img = np.ascontiguousarray(img)
    offset = np.array([x0, y0], dtype=np.float64)
    s = np.array([size[0] / crop.shape[1], size[1] / crop.shape[0]])

    def to_px(uv):
        return np.round(((uv - offset + 0.5) * s - 0.5) * 16).astype(np.int32)

    band = img.copy()
    pts = to_px(truth_uv)
    for p, q, f in zip(pts, np.roll(pts, -1, axis=0), flags, strict=True):
        if not f & OUTSIDE:
            cv2.line(band, tuple(map(int, p)), tuple(map(int, q)),
                     _hex_rgb(_TRUTH_HIDDEN if f & OCCLUDED else _TRUTH_VISIBLE), 6,
                     cv2.LINE_AA, shift=4)
    img = cv2.addWeighted(band, 0.6, img, 0.4, 0.0)
    for r, c in zip(runs, contours, strict=True):
        if c is not None:
            cv2.polylines(img, [to_px(c).reshape(-1, 1, 2)], True, _hex_rgb(r.color), 2,
                          cv2.LINE_AA, shift=4)
    full = (x0, y0, x1, y1) == (0, 0, image.shape[1], image.shape[0])
    return img, None if full else scale


def _state(r, k):
    rows = r.df[r.df["frame"] == k]
    state = ""
    if r.contours is None or k >= len(r.contours) or not np.isfinite(r.contours[k]).any():
        state = "no contour"
    if len(rows):
        row = rows.iloc[0]
        if row.get("event") == "skip":
            state = "skipped"
        elif bool(row.get("failure", False)):
            state = "failed"
        elif row.get("status") == "lost":
            state = "reports lost"
        elif row.get("event") == "init":
            state = "re-initialised" if k > 0 else ""
    return {"label": r.label, "color": r.color, "state": state}


# --------------------------------------------------------------------------- tables


def _value(r, metric):
    v = r.run["summary"].get(metric, {}).get("value")
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def _scorecard(datasets, order):
    header = [{"label": d.label, "span": len(SCORECARD)} for d in datasets]
    columns = [{"header": h, "unit": u, "metric": m} for m, h, u, _, _ in SCORECARD]
    best = {}
    for d in datasets:
        for m, _, _, _, better in SCORECARD:
            vals = [v for r in d.runs if (v := _value(r, m)) is not None]
            if len(d.runs) > 1 and vals:
                best[(d.key, m)] = min(vals) if better == "low" else max(vals)
    rows = []
    for label in order:
        cells = []
        color = None
        for d in datasets:
            r = next((r for r in d.runs if r.label == label), None)
            for m, *_ in SCORECARD:
                if r is None:
                    cells.append({"text": "", "best": False, "title": "not run"})
                    continue
                color = r.color
                v = _value(r, m)
                cells.append({"text": format_metric(m, v), "title": f"{m} = {v!r}",
                              "best": v is not None and best.get((d.key, m)) == v})
        rows.append({"label": label, "color": color, "cells": cells})
    return {"datasets": header, "columns": columns, "rows": rows}


def _all_metrics(d):
    names = []
    for r in d.runs:
        for k in r.run["summary"]:
            if k not in names:
                names.append(k)
    known = [k for k in metrics.UNITS if k in names]
    names = known + [k for k in names if k not in metrics.UNITS]
    rows = []
    for k in names:
        unit = next((r.run["summary"][k].get("unit") for r in d.runs
                     if k in r.run["summary"]), "")
        rows.append({"metric": k, "unit": unit or metrics.UNITS.get(k, ""),
                     "cells": [_raw(r.run["summary"].get(k, {}).get("value"))
                               for r in d.runs]})
    return rows


def _occlusion_table(d):
    """Error and failure rate per occluded-fraction bin: ``{"bins": [...], "rows": [...]}``
    (rows: trackers; cells: error mean px, failure %, frames)."""
    bins = []
    for r in d.runs:
        for b in r.run.get("occlusion_bins") or []:
            key = (b.get("occluded_from"), b.get("occluded_to"))
            if key not in bins:
                bins.append(key)
    rows = []
    for r in d.runs:
        by_bin = {(b.get("occluded_from"), b.get("occluded_to")): b
                  for b in r.run.get("occlusion_bins") or []}
        cells = []
        for key in bins:
            b = by_bin.get(key, {})
            fr = b.get("failure_rate")
            cells.append({"frames": b.get("frames", MISSING),
                          "error": _raw(b.get("contour_error_mean_px")),
                          "fail": MISSING if fr is None else f"{100.0 * fr:.0f}"})
        rows.append({"label": r.label, "color": r.color, "cells": cells})
    labels = [f"{100 * lo:.0f}–{100 * hi:.0f}" if isinstance(lo, int | float)
              and isinstance(hi, int | float) else f"{lo}–{hi}" for lo, hi in bins]
    return {"bins": labels, "rows": rows} if bins else None


def _raw(value):
    """A run.json value as the tables of all metrics print it (4 significant digits)."""
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return MISSING if value is None else str(value)
    if not math.isfinite(value):
        return MISSING
    return str(value) if isinstance(value, int) else f"{value:.4g}"


def _configs(runs, datasets):
    """One entry per tracker label and configuration, with the datasets it ran on."""
    out = []
    for r in runs:
        cfg = r.run.get("tracker", {}).get("config", {})
        key = (r.label, json.dumps(cfg, sort_keys=True, default=str))
        ds = next(d.label for d in datasets if d.key == r.dataset_key)
        for c in out:
            if c["key"] == key:
                c["datasets"].append(ds)
                break
        else:
            out.append({"key": key, "label": r.label, "color": r.color, "datasets": [ds],
                        "rows": _config_rows(cfg)})
    return out


def _config_rows(cfg):
    if not isinstance(cfg, dict):
        return [{"key": "(config)", "value": json.dumps(cfg, default=str)}]
    return [{"key": str(k), "value": v if isinstance(v, str) else json.dumps(v, default=str)}
            for k, v in cfg.items()]


# --------------------------------------------------------------------------- page


def build_report(run_dirs, title=None, report_dir=None, progress=None):
    """The report's HTML text (see :func:`write_report`); links are relative to
    ``report_dir`` (default: the working folder). Sweep folders among ``run_dirs`` get a
    sweep section each (alone: a sweep report)."""
    from vsreplay.sweeps.run import is_sweep

    if isinstance(run_dirs, str | os.PathLike):
        run_dirs = [run_dirs]
    run_dirs = list(run_dirs)
    sweeps = [_sweep_section(p, i) for i, p in enumerate(x for x in run_dirs if is_sweep(x))]
    run_dirs = [p for p in run_dirs if not is_sweep(p)]
    if sweeps and not run_dirs:
        return _environment().get_template("sweep.html.j2").render(
            title=title or "vsreplay sweep report: " + ", ".join(s["name"] for s in sweeps),
            generated=_now(), svg=Markup, sweeps=sweeps)
    sweep_html = "".join(_environment().get_template("sweep_section.html.j2").render(
        svg=Markup, s=s) for s in sweeps)
    if not run_dirs:
        raise InputError("report: no run folder given; expected one or more run folders "
                         "written by score_dataset")
    from vsreplay.servo.runs import is_servo_run

    servo_dirs = [p for p in run_dirs if is_servo_run(p)]
    run_dirs = [p for p in run_dirs if not is_servo_run(p)]
    servo = _servo_section(servo_dirs, report_dir, progress) if servo_dirs else None
    if not run_dirs:
        return _environment().get_template("servo.html.j2").render(
            title=title or f"vsreplay servo report: {len(servo['runs'])} run" + (
                "s" if len(servo["runs"]) != 1 else ""), generated=_now(), svg=Markup,
            sweep_sections=sweep_html, **servo)
    runs = [_load_run(p) for p in run_dirs]
    datasets, order, colors = _group(runs)
    versions = sorted({str(r.run.get("metric_spec_version")) for r in runs})
    sections = []
    for i, d in enumerate(datasets):
        if progress is not None:
            progress(len(d.runs))
        thumbs, note = _strip(d)
        sections.append({
            "id": f"ds{i}", "label": d.label, "info": d.info, "recording": _is_recording(d),
            "protocol": d.runs[0].run.get("protocol", {}),
            "trackers": [{"label": r.label, "color": r.color} for r in d.runs],
            "error_svg": _error_figure(d, f"f{i}a"),
            "precision_svg": _precision_figure(d, f"f{i}b"),
            "timing_svg": _timing_figure(d, f"f{i}c"),
            "thumbs": thumbs, "strip_note": note,
            "all_metrics": _all_metrics(d), "occlusion": _occlusion_table(d),
        })
    run_rows = [{
        "label": r.label, "color": r.color, "tracker": r.tracker, "path": str(r.path),
        "dataset": next(d.label for d in datasets if d.key == r.dataset_key),
        "vsreplay_version": r.run.get("vsreplay_version", MISSING),
    } for r in runs]
    if title is None:
        title = "vsreplay report: " + ", ".join(d.label for d in datasets)
    return _environment().get_template(_TEMPLATE).render(
        title=title, generated=_now(),
        metric_spec_versions=versions, n_runs=len(runs), trackers=order,
        colors=colors, datasets=sections, scorecard=_scorecard(datasets, order),
        runs=run_rows, configs=_configs(runs, datasets),
        truth_visible=_TRUTH_VISIBLE, truth_hidden=_TRUTH_HIDDEN,
        precision_max=_PRECISION_MAX_PX, svg=Markup,
        servo_section=None if servo is None else _environment().get_template(
            "servo_section.html.j2").render(svg=Markup, **servo),
        sweep_sections=sweep_html)


def _now():
    return _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")


def _sweep_section(path, i):
    from vsreplay.reports.sweep import sweep_context
    from vsreplay.sweeps.run import read_sweep

    return sweep_context(read_sweep(path)[0], prefix=f"sw{i}")


def _servo_section(paths, report_dir=None, progress=None):
    from vsreplay.reports.servo import servo_context
    from vsreplay.servo.runs import read_servo_run

    return servo_context([read_servo_run(p) for p in paths], [Path(p) for p in paths],
                         report_dir, progress)


def _environment():
    """The jinja2 environment of the package's templates (autoescaping on)."""
    env = jinja2.Environment(loader=jinja2.PackageLoader("vsreplay.reports", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["pct"] = lambda v: MISSING if v is None else f"{v:.0f} %"
    return env


def write_report(run_dirs, out_html, title=None, progress=None):
    """Write one self-contained HTML report of the run folders ``run_dirs``.

    Parameters
    ----------
    run_dirs : path or sequence of paths
        Run folders written by :func:`vsreplay.replay.scoring.score_dataset`; they may
        be of several trackers and several datasets.
    out_html : path
        The HTML file to write (its folder is created); written atomically.
    title : str, optional
        The page title (default: the datasets' names).
    progress : callable, optional
        Called with the number of run folders whose part is being drawn.

    Returns
    -------
    Path
        ``out_html``.

    Raises
    ------
    InputError
        A folder that is not a run folder, a run.json missing a field, an unwritable
        ``out_html``.
    """
    runs = [run_dirs] if isinstance(run_dirs, str | Path) else list(run_dirs)
    out = Path(out_html)
    check_destination(out, runs, "report")
    # locked from the start: a second report to the same file fails at once, instead of
    # building its own and replacing this one
    with DestinationLock(out, "report"):
        return write_file_atomic(out, build_report(runs, title, out.parent, progress),
                                 inputs=runs, what="report", locked=True)
