"""The convergence-domain part of a sweep report: each condition's trials on a map of
their initial pose's rotation and distance, coloured by outcome; the success rate against
the initial rotation with its exact 95 % band; each outcome's rate with its interval; the
numbers from ``sweep.json``'s domain statistics, the map from ``domain_results.parquet``."""

import numpy as np
from matplotlib.figure import Figure

from vsreplay.reports.figures import MISSING, PALETTE, inline_svg, mpl_text, style_axes
from vsreplay.servo.domain import NOT_TRIALS, OUTCOMES

#: One colour per outcome in every domain figure (the invalid starts in greys).
OUTCOME_COLORS = {"converged": "#1f77b4", "out_of_view": "#ff7f0e", "joint_limit": "#9467bd",
                  "singularity": "#e377c2", "local_minimum": "#bcbd22", "diverged": "#393b79",
                  "lost": "#17becf", "step_cap": "#8c564b", "unreachable": "#b0b0b0",
                  "starts_out_of_view": "#d9c8a9"}

_X, _Y = "initial_rotation_deg", "initial_distance_m"


def _pct(r):
    if r is None or r.get("rate") is None:
        return MISSING
    return f"{100 * r['rate']:.0f} % [{100 * r['low']:.0f}, {100 * r['high']:.0f}]"


def _map_figure(df, conditions, prefix):
    """One panel per condition: each trial at its initial rotation (deg) and distance (m),
    coloured by outcome; every panel on the same axes."""
    n = len(conditions)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig = Figure(figsize=(3.6 * cols + 1.9, 3.0 * rows), layout="constrained")
    panels = np.atleast_1d(fig.subplots(rows, cols, sharex=True, sharey=True)).ravel()
    seen = set()
    for ax, cond in zip(panels, conditions, strict=False):
        g = df[df["condition"] == cond]
        for outcome in OUTCOMES:
            h = g[g["outcome"] == outcome]
            if len(h):
                invalid = outcome in NOT_TRIALS
                ax.scatter(h[_X], h[_Y], s=10 if invalid else 16,
                           marker="x" if invalid else "o", lw=0.8 if invalid else 0,
                           color=OUTCOME_COLORS[outcome],
                           label=outcome.replace("_", " ") if outcome not in seen else None)
                seen.add(outcome)
        ax.set(title=mpl_text(cond), xlabel="initial rotation (deg)",
               ylabel="initial distance (m)")
        style_axes(ax)
    for ax in panels[n:]:
        ax.set_visible(False)
    fig.legend(loc="outside right upper", fontsize=8, markerscale=1.6, frameon=False)
    return inline_svg(fig, prefix)


def _rate_panel(ax, bins, conditions, colors):
    """The success rate against the initial rotation, per condition, with its band."""
    edges = np.asarray(bins["edges"])
    mids = 0.5 * (edges[:-1] + edges[1:]) if len(edges) > 2 else edges[:1]
    for cond in conditions:
        rates = bins["laws"].get(cond, [])
        pts = [(x, r) for x, r in zip(mids, rates, strict=False) if r["rate"] is not None]
        if not pts:
            continue
        xs = [x for x, _ in pts]
        ax.plot(xs, [r["rate"] for _, r in pts], "o-", ms=4, lw=1.4, color=colors[cond],
                label=mpl_text(cond))
        ax.fill_between(xs, [r["low"] for _, r in pts], [r["high"] for _, r in pts],
                        color=colors[cond], alpha=0.12, lw=0)
    ax.set(xlabel="initial rotation (deg), bin centre", ylabel="success rate",
           ylim=(-0.03, 1.03), title="success against the initial rotation")
    ax.legend(fontsize=8)
    style_axes(ax)


def _outcome_panel(ax, stats, conditions, colors):
    """Each failing outcome's rate per condition with its exact 95 % interval."""
    shown = [o for o in OUTCOMES if o not in NOT_TRIALS and o != "converged"
             and any(stats["laws"][c]["outcomes"][o] for c in conditions)]
    if not shown:
        ax.text(0.5, 0.5, "every counted trial converged", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
        return
    width = 0.8 / len(conditions)
    for i, cond in enumerate(conditions):
        rates = [stats["laws"][cond]["rates"][o] for o in shown]
        y = np.array([r["rate"] or 0.0 for r in rates])
        lo = y - np.array([r["low"] for r in rates])
        hi = np.array([r["high"] for r in rates]) - y
        x = np.arange(len(shown)) + (i - (len(conditions) - 1) / 2) * width
        ax.bar(x, y, width * 0.92, color=colors[cond], label=mpl_text(cond))
        ax.errorbar(x, y, yerr=[lo, hi], fmt="none", ecolor="0.25", lw=0.9, capsize=2)
    ax.set_xticks(range(len(shown)), [o.replace("_", " ") for o in shown])
    ax.set(ylabel="fraction of counted trials", ylim=(0, 1.02), title="the other outcomes")
    style_axes(ax)


def _rates_figure(stats, conditions, colors, prefix):
    """The success-rate curves and the outcome bars side by side."""
    bins = stats["bins"].get(_X)
    fig = Figure(figsize=(12.0, 3.6), layout="constrained")
    left, right = fig.subplots(1, 2)
    if bins:
        _rate_panel(left, bins, conditions, colors)
    else:
        left.set_axis_off()
    _outcome_panel(right, stats, conditions, colors)
    return inline_svg(fig, prefix)


def _path_text(r):
    if not r or r.get("median_diff") is None:
        return MISSING
    p = r.get("p_value")
    return f"{r['median_diff']:.3g}" + ("" if p is None else f" (p {p:.2g})")


def domain_context(doc, df, prefix):
    """Template variables of a sampled sweep's domain part (None without one).

    Parameters
    ----------
    doc : dict
        The sweep's ``sweep.json``.
    df : DataFrame or None
        Its ``domain_results.parquet``.
    prefix : str
        Unique id prefix of the figures.
    """
    stats = doc.get("domain_statistics")
    if not stats or df is None:
        return None
    conditions = list(stats["laws"])
    colors = {c: PALETTE[i % len(PALETTE)] for i, c in enumerate(conditions)}
    rows = []
    for c in conditions:
        s = stats["laws"][c]
        rows.append({"condition": c, "color": colors[c], "trials": s["trials"],
                     "counted": s["counted"], "success": _pct(s["success"]),
                     "outcomes": ", ".join(f"{o} {n}" for o, n in s["outcomes"].items()
                                           if n and o != "converged") or MISSING,
                     "path": MISSING if s["path_length_ratio_median"] is None
                     else f"{s['path_length_ratio_median']:.3g}"})
    pairs = [{"a": p["a"], "b": p["b"], "n": p["success"]["n"],
              "a_only": p["success"]["a_only"], "b_only": p["success"]["b_only"],
              "p": f"{p['success']['p']:.2g}", "path": _path_text(p["path_length_ratio"])}
             for p in stats["pairs"]]
    samples = doc.get("spec", {}).get("samples")
    return {"rows": rows, "pairs": pairs, "samples": samples,
            "map_svg": _map_figure(df, conditions, f"{prefix}m"),
            "rates_svg": _rates_figure(stats, conditions, colors, f"{prefix}s")}
