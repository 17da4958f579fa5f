"""The run report's figures: contour error against frame, precision curves, step timing."""

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from vsreplay.reports.figures import STAGE_COLORS, inline_svg, mpl_text, style_axes
from vsreplay.reports.runs import is_recording

#: The precision curve's x range, px.
PRECISION_MAX_PX = 20.0


def _col(df, name):
    if name not in df:
        return np.full(len(df), np.nan)
    return np.asarray(df[name].to_numpy(dtype=np.float64, na_value=np.nan))


def _bool(df, name):
    if name not in df:
        return np.zeros(len(df), bool)
    return np.asarray(df[name].fillna(False).to_numpy(dtype=bool))


def error_figure(d, prefix):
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
        if not is_recording(d):  # (a recording has no truth of either)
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
    column = "corner_rms_px" if is_recording(d) else "alignment_error_px"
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
        labels.append(mpl_text(r.label))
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
                if is_recording(d) else "no contour error to show", transform=ax.transAxes,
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
    style_axes(ax)
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.07, 1.0), frameon=False,
              fontsize=9)
    return inline_svg(fig, prefix)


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


def precision_figure(d, prefix):
    fig = Figure(figsize=(5.6, 3.6), layout="constrained")
    ax = fig.add_subplot()
    t = np.linspace(0.0, PRECISION_MAX_PX, 401)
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
        labels.append(mpl_text(r.label) + ("" if len(kinds) == 1 and kind == "corner RMS"
                                       else f" ({kind})"))
    for th in (2.0, 5.0):
        ax.axvline(th, color="0.6", ls=":", lw=1)
    ax.set_xscale("function", functions=(_sqrt, np.square))
    ticks = [t for t in (0, 0.5, 1, 2, 3, 5, 10, 15, 20) if t <= PRECISION_MAX_PX]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xlim(0, PRECISION_MAX_PX)
    ax.set_ylim(-0.02, 1.02)
    what = "corner RMS error" if kinds == {"corner RMS"} else "error"
    ax.set_xlabel(f"threshold on {what} (px, square-root scale)")
    ax.set_ylabel("scored frames within threshold\n(fraction, 0–1)")
    style_axes(ax)
    ax.legend(handles, labels, loc="lower right", frameon=True, framealpha=0.9, fontsize=9)
    return inline_svg(fig, prefix)


def _stage_name(name):
    return name[:-3] if name.endswith("_ms") else name


def timing_figure(d, prefix):
    """Stacked bars of the median time of each stage, one bar per tracker."""
    runs = d.runs
    fig = Figure(figsize=(5.6, 1.5 + 0.55 * len(runs)), layout="constrained")
    ax = fig.add_subplot()
    stages = []  # display names; "match_ms" and "match" are one stage
    for r in runs:
        for s in (r.run.get("stage_timing_ms") or {}):
            if _stage_name(s) != "total" and _stage_name(s) not in stages:
                stages.append(_stage_name(s))
    colors = {s: STAGE_COLORS[i % len(STAGE_COLORS)] for i, s in enumerate(stages)}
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
        name = mpl_text(s)
        if v >= xmax * (0.022 * len(name) + 0.02):
            ax.text(left + v / 2, yi, name, ha="center", va="center", fontsize=8,
                    color="white")
    ax.set_xlim(0, xmax * 1.05)
    ax.set_yticks(y, [mpl_text(r.label) for r in runs])
    ax.set_xlabel("median time per tracked frame (ms)")
    ax.set_ylim(-0.6, len(runs) - 0.4)
    style_axes(ax)
    ax.grid(False, axis="y")
    handles = [Patch(color=colors[s]) for s in stages]
    labels = [mpl_text(s) for s in stages]
    handles.append(Line2D([], [], marker="D", color="black", ms=5, ls="none"))
    labels.append("median whole step")
    ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.28),
              frameon=False, fontsize=8.5, ncol=4, columnspacing=1.2, handlelength=1.2)
    return inline_svg(fig, prefix)
