"""The sweep part of the HTML report: per tracker the headline metrics with 95 % intervals,
robustness curves (failures per 100 frames against each axis, with confidence bands), the
mean contour error against each axis, the paired-comparison table, and a heat map over the
first two axes; every number from the sweep's ``sweep.json`` statistics."""

import numpy as np
from matplotlib.figure import Figure

from vsreplay.reports.figures import MISSING, inline_svg, mpl_text, style_axes, tracker_colors
from vsreplay.sweeps.summary import HEADLINE

UNITS = {"contour_error_mean_px": "px", "corner_rms_mean_px": "px", "precision_at_2px": "fraction",
         "failures_per_100_frames": "/100 frames"}


def _fmt(v, digits=3):
    return MISSING if v is None else f"{v:.{digits}g}"


def _colors(trackers):
    """Each tracker's colour: the same as in the run reports."""
    return tracker_colors(trackers)


def _positions(labels):
    """x positions of axis labels: the numbers themselves, or 0, 1, ... for names."""
    if all(isinstance(v, int | float) for v in labels):
        return [float(v) for v in labels], None
    return list(range(len(labels))), [str(v) for v in labels]


def _band_figure(rows_by_axis, value, low, high, ylabel, title, colors, prefix):
    """One panel per axis: ``value`` against the axis per tracker, with its band."""
    axes = list(rows_by_axis)
    fig = Figure(figsize=(5.2 * max(len(axes), 1) + 0.4, 3.4), layout="constrained")
    panels = np.atleast_1d(fig.subplots(1, max(len(axes), 1)))
    for ax, name in zip(panels, axes, strict=False):
        rows = rows_by_axis[name]
        for tracker, color in colors.items():
            pts = sorted((r[name], r[value], r[low], r[high]) for r in rows
                         if r.get("tracker") == tracker and r.get(value) is not None)
            if not pts:
                continue
            xs, ticks = _positions([p[0] for p in pts])
            ys = [p[1] for p in pts]
            lo = [p[2] if p[2] is not None else p[1] for p in pts]
            hi = [p[3] if p[3] is not None else p[1] for p in pts]
            ax.plot(xs, ys, "o-", lw=1.4, ms=4, color=color, label=tracker)
            ax.fill_between(xs, lo, hi, color=color, alpha=0.18, lw=0)
            if ticks:
                ax.set_xticks(xs, ticks)
        ax.set(xlabel=mpl_text(name.removeprefix("axis:")), ylabel=ylabel, title=title)
        ax.legend(fontsize=8)
        style_axes(ax)
    return inline_svg(fig, prefix)


def _heatmap_figure(heat, colors, prefix):
    if not heat:
        return None
    trackers = [t for t in colors if t in heat["trackers"]]
    fig = Figure(figsize=(3.9 * len(trackers) + 0.6, 3.3), layout="constrained")
    panels = np.atleast_1d(fig.subplots(1, len(trackers)))
    vmax = max((v for t in trackers for row in heat["trackers"][t]["values"] for v in row
                if v is not None), default=1.0)
    for ax, t in zip(panels, trackers, strict=True):
        g = heat["trackers"][t]
        vals = np.array([[np.nan if v is None else v for v in row] for row in g["values"]],
                        dtype=float)
        im = ax.imshow(vals, cmap="viridis", vmin=0, vmax=vmax, origin="lower",
                       aspect="auto")
        ax.set_xticks(range(len(g["x"])), [str(v) for v in g["x"]])
        ax.set_yticks(range(len(g["y"])), [str(v) for v in g["y"]])
        for (i, j), v in np.ndenumerate(vals):
            if np.isfinite(v):
                ax.text(j, i, f"{v:.2g}", ha="center", va="center", fontsize=8,
                        color="w" if v < 0.6 * vmax else "k")
        ax.set(xlabel=mpl_text(heat["x"].removeprefix("axis:")),
               ylabel=mpl_text(heat["y"].removeprefix("axis:")), title=t)
    fig.colorbar(im, ax=list(panels), label="mean contour error (px)")
    return inline_svg(fig, prefix)


def sweep_context(doc, prefix="sw", domain=None):
    """Template variables of one sweep's section from its ``sweep.json`` content (and a
    sampled sweep's ``domain_results.parquet``, ``domain``)."""
    from vsreplay.reports.domain import domain_context

    st = doc.get("statistics") or {}
    trackers = list(doc.get("spec", {}).get("trackers", []))
    colors = _colors(trackers)
    metric_rows = []
    for t in trackers:
        cells = []
        for m in HEADLINE:
            r = next((x for x in st.get("metrics", []) if x["tracker"] == t
                      and x["metric"] == m), None)
            cells.append(MISSING if r is None else
                         f"{_fmt(r['mean'])} [{_fmt(r['low'])}, {_fmt(r['high'])}]")
        n = next((x["n"] for x in st.get("metrics", []) if x["tracker"] == t), 0)
        metric_rows.append({"tracker": t, "color": colors[t], "n": n, "cells": cells})
    by_axis = {ax: [r for r in rows if r["metric"] == "contour_error_mean_px"]
               for ax, rows in st.get("by_axis", {}).items()}
    paired = [{"a": p["a"], "b": p["b"], "metric": p["metric"], "n": p["n"],
               "diff": f"{_fmt(p['mean_diff'])} [{_fmt(p['low'])}, {_fmt(p['high'])}]",
               "p": _fmt(p["p_value"], 2), "effect": _fmt(p["effect_size"], 2),
               "better": p["better"]} for p in st.get("paired", [])]
    return {
        "id": prefix, "name": doc.get("name", "?"),
        "description": doc.get("spec", {}).get("description", ""),
        "plan": doc.get("plan", {}), "counts": doc.get("counts", {}),
        "executor": doc.get("executor"), "wall_time_s": doc.get("wall_time_s"),
        "axes": doc.get("axes", []), "seeds": doc.get("spec", {}).get("seeds", []),
        "headers": [(m, UNITS[m]) for m in HEADLINE], "metrics": metric_rows,
        "robustness_svg": _band_figure(st.get("robustness", {}), "failures_per_100_frames",
                                       "low", "high", "failures per 100 frames",
                                       "robustness", colors, f"{prefix}r")
        if st.get("robustness") else None,
        "error_svg": _band_figure(by_axis, "mean", "low", "high", "mean contour error (px)",
                                  "accuracy", colors, f"{prefix}e") if by_axis else None,
        "heatmap_svg": _heatmap_figure(st.get("heatmap"), colors, f"{prefix}h"),
        "paired": paired, "failures": doc.get("failures", []),
        "method": st.get("method", ""), "servo": _servo_rows(doc),
        "domain": domain_context(doc, domain, f"{prefix}d"),
    }


SERVO_COLUMNS = (("converged", "convergence rate", "fraction"),
                 ("final_position_error_mm", "final position error", "mm"),
                 ("final_orientation_error_deg", "final orientation error", "deg"),
                 ("path_length_ratio", "camera path ratio", "ratio"))


def _servo_rows(doc):
    """Per law: the servo trials' statistics as table cells (None without trials)."""
    st = doc.get("servo_statistics")
    if not st:
        return None
    laws = list(doc.get("spec", {}).get("laws", []))
    rows = []
    for law in laws:
        cells = []
        for m, _, _ in SERVO_COLUMNS:
            r = next((x for x in st["metrics"] if x["law"] == law and x["metric"] == m), None)
            cells.append(MISSING if r is None else
                         f"{_fmt(r['mean'])} [{_fmt(r['low'])}, {_fmt(r['high'])}]")
        n = next((x["n"] for x in st["metrics"] if x["law"] == law), 0)
        rows.append({"law": law, "n": n, "cells": cells})
    return {"headers": [(h, u) for _, h, u in SERVO_COLUMNS], "rows": rows,
            "source": doc.get("spec", {}).get("servo", {}).get("source", "truth")}
