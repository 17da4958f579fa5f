"""Statistics of a sampled servo sweep: success rates with intervals, outcomes, law pairs.

A trial counts when its initial pose was a valid start (reachable, every feature in view:
not one of :data:`~vsreplay.servo.domain.NOT_TRIALS`) and its unit ran (not "failed"). The
success rate of a law is the fraction of its counted trials that converged, with an exact
Clopper-Pearson interval. Each condition (a law, or a law on one of several sources: its
results' ``condition`` column) is one of the ``laws`` here. Conditions are compared on
the trials both could run (the same initial
poses): McNemar's exact test on success, Wilcoxon's signed-rank test on the path-length
ratio of the trials both converged on.
"""

import itertools

import numpy as np

from vsreplay.servo.domain import NOT_TRIALS, OUTCOMES
from vsreplay.sweeps.proportions import mcnemar_exact, success_rate

#: Bins per sampled quantity in :func:`binned_rates`.
BINS = 6
#: What a report bins by besides the numeric draws (the initial pose's offsets).
OFFSETS = ("initial_rotation_deg", "initial_distance_m")
_NOT_COUNTED = (*NOT_TRIALS, "failed")


def counted(df):
    """The trials that count (see the module docstring)."""
    return df[~df["outcome"].isin(_NOT_COUNTED)]


def law_summary(g, level=0.95):
    """One law's trials ``g``: counts per outcome, the success rate and the rate of each
    failing outcome with their intervals (fractions of the counted trials), the medians
    of the converged trials' path ratio and time to converge."""
    c = counted(g)
    ok = c[c["outcome"] == "converged"]
    rates = {o: success_rate((c["outcome"] == o).to_numpy(bool), level)
             for o in OUTCOMES if o not in NOT_TRIALS}
    return {"trials": len(g), "counted": len(c),
            "outcomes": {o: int((g["outcome"] == o).sum()) for o in (*OUTCOMES, "failed")},
            "success": rates.pop("converged"), "rates": rates,
            "path_length_ratio_median": _median(ok["path_length_ratio"]),
            "time_to_converge_s_median": _median(ok["time_to_converge_s"])}


def _median(x):
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else None


def bin_edges(values, bins=BINS):
    """``bins`` equal-width bins over the finite range of ``values`` (bins + 1 edges; one
    bin of width 0 when every value is the same); None when none is finite."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if not len(v):
        return None
    lo, hi = float(v.min()), float(v.max())
    return [lo, hi] if lo == hi else np.linspace(lo, hi, bins + 1).tolist()


def binned_rates(df, column, laws, level=0.95, bins=BINS):
    """Per law and per bin of ``column`` (the last bin closed), the success rate of the
    counted trials with its interval: ``{"edges", "laws": {law: [rate dict per bin]}}``."""
    c = counted(df)
    edges = bin_edges(c[column], bins)
    if edges is None:
        return None
    x = c[column].to_numpy(np.float64)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    out = {}
    for law in laws:
        m = (c["condition"] == law).to_numpy()
        ok = (c["outcome"] == "converged").to_numpy()
        out[law] = [success_rate(ok[m & (idx == b)], level) for b in range(len(edges) - 1)]
    return {"edges": edges, "laws": out}


def paired_trials(df, a, b):
    """The trials of conditions ``a`` and ``b`` from the same initial poses, both counted:
    one row per (sequence, sample), their columns suffixed ``_a`` and ``_b``."""
    ca, cb = counted(df[df["condition"] == a]), counted(df[df["condition"] == b])
    return ca.merge(cb, on=["sequence", "sample"], suffixes=("_a", "_b"))


def paired_success(m):
    """Each side's success (bool arrays) of :func:`paired_trials`' rows."""
    return ((m["outcome_a"] == "converged").to_numpy(bool),
            (m["outcome_b"] == "converged").to_numpy(bool))


def law_pair(df, a, b, level=0.95):
    """Law ``a`` against ``b`` on the same trials (by sequence and sample, both counted):
    McNemar's exact test on success and the Wilcoxon signed-rank test of the path-length
    ratio (a - b) where both converged."""
    from vsreplay.sweeps.stats import paired_comparison

    m = paired_trials(df, a, b)
    test = mcnemar_exact(*paired_success(m))
    both = m[(m["outcome_a"] == "converged") & (m["outcome_b"] == "converged")]
    path = None
    if len(both) >= 2:
        r = paired_comparison(both["path_length_ratio_a"].to_numpy(np.float64),
                              both["path_length_ratio_b"].to_numpy(np.float64),
                              level=level, rng=np.random.default_rng(0))
        path = {k: r[k] for k in ("n", "mean_diff", "median_diff", "low", "high", "p_value",
                                  "test", "effect_size")}
    return {"a": a, "b": b, "success": test, "path_length_ratio": path}


def domain_statistics(df, spec, level=0.95):
    """What sweep.json says of a sampled sweep's trials (``domain_results.parquet``).

    Parameters
    ----------
    df : DataFrame
        One row per trial (law, sequence, sample, outcome, figures, ``sample:`` draws).
    spec : SweepSpec

    Returns
    -------
    dict
        ``level``, ``outcomes`` (their order), ``laws`` (:func:`law_summary` per law),
        ``bins`` (:func:`binned_rates` per binned column) and ``pairs`` (:func:`law_pair`
        for every pair of laws, in the spec's order).
    """
    from vsreplay.sweeps.spec import conditions

    laws = [c for c, _, _ in conditions(spec) if (df["condition"] == c).any()]
    columns = [c for c in (*OFFSETS, *(c for c in df.columns if c.startswith("sample:")))
               if c in df.columns and df[c].dtype.kind in "fiu"]
    return {"level": level, "outcomes": list(OUTCOMES),
            "laws": {law: law_summary(df[df["condition"] == law], level) for law in laws},
            "bins": {c: binned_rates(df, c, laws, level) for c in columns},
            "pairs": [law_pair(df, a, b, level) for a, b in itertools.combinations(laws, 2)]}
