"""The statistics of a sweep's results table, as JSON-ready data (sweep.json, the report,
the gate).

Every interval is a 95 % bootstrap interval over sequences (BCa, scipy), every paired
comparison a two-sided Wilcoxon signed-rank test on the sequences both trackers ran, with
the matched-pairs rank-biserial correlation as its effect size (see :mod:`.stats`). The
bootstrap draws come from a generator seeded by :data:`SEED`, so the same results give
the same statistics.
"""

import math

import numpy as np

from vsreplay.sweeps import stats

SEED = 20261215
#: The headline metrics summarised (score run summary names) and whether lower is better.
HEADLINE = {"contour_error_mean_px": "lower", "corner_rms_mean_px": "lower",
            "precision_at_2px": "higher", "failures_per_100_frames": "lower"}


def _clean(x):
    """JSON-ready: NaN and inf to None, numpy scalars to Python ones."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _records(df):
    return _clean(df.to_dict(orient="records"))


def _rng():
    return np.random.default_rng(SEED)


def sweep_statistics(res, spec):
    """Statistics of a results table (see the module docstring).

    Returns
    -------
    dict with ``metrics`` (per tracker: n, mean and interval of each headline metric),
    ``by_axis`` (the same per value of each axis), ``robustness`` (failures per 100
    frames against each axis, with intervals), ``paired`` (each tracker against the first
    of the spec on each headline metric), ``heatmap`` (the first two axes' grid of the
    mean contour error per tracker).
    """
    ok = res[res["frames"].notna()] if "frames" in res.columns else res
    if ok.empty:
        return None
    axes = [f"axis:{a.label}" for a in spec.axes]
    out = {"level": 0.95, "method": "BCa bootstrap over sequences (scipy.stats.bootstrap); "
           "paired: Wilcoxon signed-rank (scipy.stats.wilcoxon), rank-biserial effect size",
           "metrics": [], "by_axis": {}, "robustness": {}, "paired": [], "heatmap": None}
    for metric in HEADLINE:
        if metric not in ok.columns:
            continue
        g = stats.group_summary(ok, metric, ["tracker"], rng=_rng())
        out["metrics"] += [dict(r, metric=metric) for r in _records(g)]
        for ax in axes:
            ga = stats.group_summary(ok, metric, ["tracker", ax], rng=_rng())
            out["by_axis"].setdefault(ax, []).extend(
                dict(r, metric=metric) for r in _records(ga))
    for ax in axes:
        out["robustness"][ax] = _records(stats.robustness_curve(ok, ax, rng=_rng()))
    trackers = list(spec.trackers)
    for other in trackers[1:]:
        for metric, direction in HEADLINE.items():
            if metric not in ok.columns:
                continue
            a, b = paired_values(ok, trackers[0], other, metric)
            if len(a) < 2:
                continue
            cmp = stats.paired_comparison(a, b, rng=_rng())
            out["paired"].append(_clean(dict(cmp, a=trackers[0], b=other, metric=metric,
                                             better=direction)))
    if len(axes) >= 2 and "contour_error_mean_px" in ok.columns:
        out["heatmap"] = {"metric": "contour_error_mean_px", "x": axes[0], "y": axes[1],
                          "trackers": {t: _grid(ok, t, axes[0], axes[1]) for t in trackers}}
    return _clean(out)


def paired_values(df, a, b, metric):
    """Values of ``metric`` for trackers ``a`` and ``b`` on the sequences both have."""
    wide = df.pivot_table(index="sequence", columns="tracker", values=metric, aggfunc="first")
    if a not in wide.columns or b not in wide.columns:
        return np.array([]), np.array([])
    both = wide[[a, b]].dropna()
    return both[a].to_numpy(dtype=float), both[b].to_numpy(dtype=float)


def _grid(df, tracker, x, y):
    table = stats.heatmap_table(df, "contour_error_mean_px", x, y, tracker)
    return {"x": _clean(list(table.columns)), "y": _clean(list(table.index)),
            "values": _clean(table.to_numpy(dtype=float).tolist())}


#: The servo trials' metrics summarised, and whether lower is better.
SERVO_HEADLINE = {"converged": "higher", "final_position_error_mm": "lower",
                  "final_orientation_error_deg": "lower", "path_length_ratio": "lower"}


def servo_statistics(res, spec):
    """Per law (and per law and axis value): the convergence rate and the means of the
    final errors and the path ratio, with 95 % bootstrap intervals over sequences."""
    axes = [f"axis:{a.label}" for a in spec.axes]
    out = {"level": 0.95, "metrics": [], "by_axis": {}}
    for metric in SERVO_HEADLINE:
        if metric not in res.columns:
            continue
        g = stats.group_summary(res, metric, ["law"], rng=_rng())
        out["metrics"] += [dict(r, metric=metric) for r in _records(g)]
        for ax in axes:
            ga = stats.group_summary(res, metric, ["law", ax], rng=_rng())
            out["by_axis"].setdefault(ax, []).extend(dict(r, metric=metric)
                                                     for r in _records(ga))
    return _clean(out)
