"""Sweep statistics (vsreplay.sweeps.stats) against independent references.

References: exact enumeration of the 2**n sign assignments (Wilcoxon W+ and the mean
difference), np.percentile of resampled means drawn here, pandas groupby / boolean masks,
hand-computed rank sums and failure rates, and binomial bands for the Monte Carlo checks.

Measured on this machine (scipy 1.17.1, numpy 2.4.6): coverage of the 95 % BCa interval
for n = 30 normal samples 93.75 % in the 400 repetitions below (over 10,000 further
repetitions the method's own coverage is 93.0 % +- 0.3 %: the bootstrap undercovers at n = 30,
it uses the plug-in variance and normal quantiles); the Wilcoxon test under a true null
(n = 20, 300 repetitions) gave p < 0.05 in the fraction asserted below.
"""

import itertools
import math
import warnings
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest
import scipy.stats
from scipy.stats import norm

from vsreplay.sweeps.stats import (
    attribute_breakdown,
    group_summary,
    heatmap_table,
    mean_ci,
    not_worse,
    paired_comparison,
    rank_biserial,
    robustness_curve,
)


def _binomial_band(n, p, k_sigma=3.0):
    """[low, high] fraction of n Bernoulli(p) trials within k_sigma standard deviations."""
    sd = math.sqrt(p * (1 - p) / n)
    return p - k_sigma * sd, p + k_sigma * sd


# ----------------------------------------------------------------------------- mean_ci


def test_coverage_of_the_95_interval_on_normal_samples():
    # BCa's own coverage at n = 30 is 93.0 % +- 0.3 % (10,000 repetitions, module
    # docstring: the bootstrap undercovers at small n). The band is centred there: 400
    # repetitions at 93 % have SD sqrt(.93 * .07 / 400) = 1.28 %, and 89-97 % is +-3.1 SD,
    # so any seed passes but for about 1 in 500; a broken interval (the 90 % one: ~88 %,
    # or a one-sided one) falls outside it.
    rng = np.random.default_rng(0)
    true_mean, reps, hits = 3.0, 400, 0
    for _ in range(reps):
        x = rng.normal(true_mean, 2.0, 30)
        res = mean_ci(x, rng=rng)
        assert res["n"] == 30 and res["method"] == "BCa" and res["level"] == 0.95
        hits += res["low"] <= true_mean <= res["high"]
    assert 0.89 <= hits / reps <= 0.97, hits / reps


@pytest.mark.parametrize("c", [0.0, 2.5, -7.125])
def test_constant_sample_has_a_point_interval(c):
    res = mean_ci(np.full(12, c))
    assert (res["mean"], res["low"], res["high"], res["n"]) == (c, c, c, 12)


def test_small_and_missing_samples():
    one = mean_ci([np.nan, 4.0, np.nan])
    assert (one["mean"], one["low"], one["high"], one["n"], one["n_nan"]) == (4.0, None, None,
                                                                             1, 2)
    empty = mean_ci([np.nan])
    assert (empty["mean"], empty["low"], empty["high"], empty["n"]) == (None, None, None, 0)
    x = np.array([1.0, 2.0, np.nan, 4.0, 8.0])
    assert mean_ci(x, rng=3) == {**mean_ci(x[~np.isnan(x)], rng=3), "n_nan": 1}
    with pytest.raises(ValueError, match="infinite"):
        mean_ci([1.0, np.inf])


def test_a_degenerate_bca_falls_back_to_the_percentile_interval(monkeypatch):
    # scipy warns DegenerateDataWarning and returns NaN when BCa cannot be computed; make
    # it do so here (hard to reach with a mean) and expect the percentile interval of the
    # same resamples, without the warning escaping (warnings are errors in this suite)
    real = scipy.stats.bootstrap

    def degenerate(*args, method="BCa", **kwargs):
        res = real(*args, method=method, **kwargs)
        if method == "BCa":
            warnings.warn("degenerate", scipy.stats.DegenerateDataWarning, stacklevel=2)
            res.confidence_interval = type(res.confidence_interval)(np.nan, np.nan)
        return res

    x = _quantile_sample(20, skewed=True)
    reference = mean_ci(x, rng=1, method="percentile")
    monkeypatch.setattr(scipy.stats, "bootstrap", degenerate)
    res = mean_ci(x, rng=1)
    assert res["method"] == "percentile (BCa degenerate)"
    assert (res["low"], res["high"]) == (reference["low"], reference["high"])


def _percentile_interval(x, seed, n_resamples=9999):
    """The percentile interval by hand: np.percentile of the means of resamples drawn here."""
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, (n_resamples, x.size))].mean(axis=1)
    return np.percentile(means, [2.5, 97.5])


# Monte Carlo SD of the difference of two independent 2.5 % quantile estimates of B = 9999
# resampled means, in units of the bootstrap standard error s / sqrt(n):
# sqrt(2 * p (1 - p) / B) / phi(z_p) = 0.038 (measured spread of BCa - percentile on the
# symmetric sample over 40 seeds: 0.036-0.038). Tolerance: 4 of them.
_MC_SD = math.sqrt(2 * 0.025 * 0.975 / 9999) / norm.pdf(norm.ppf(0.025))
_TOL = 4 * _MC_SD


def _quantile_sample(n, skewed):
    """A sample of normal (or lognormal) quantiles: exactly symmetric (or right-skewed)."""
    q = norm.ppf((np.arange(n) + 0.5) / n)
    return np.exp(q) if skewed else 5.0 + q


def test_bca_equals_the_percentile_interval_on_a_symmetric_sample():
    # sample skewness 0: the acceleration is 0 and the bias correction only MC noise
    x = _quantile_sample(30, skewed=False)
    se = x.std() / math.sqrt(x.size)
    res = mean_ci(x, rng=0)
    low, high = _percentile_interval(x, seed=1)
    assert abs(res["low"] - low) / se < _TOL
    assert abs(res["high"] - high) / se < _TOL
    assert res["method"] == "BCa"
    pct = mean_ci(x, rng=0, method="percentile")
    assert pct["method"] == "percentile"
    assert abs(pct["low"] - low) / se < _TOL and abs(pct["high"] - high) / se < _TOL


def test_bca_moves_right_of_the_percentile_interval_on_a_right_skewed_sample():
    # lognormal quantiles, skewness 2.3: BCa shifts both ends towards the long right tail
    x = _quantile_sample(30, skewed=True)
    se = x.std() / math.sqrt(x.size)
    res = mean_ci(x, rng=0)
    low, high = _percentile_interval(x, seed=1)
    assert (res["low"] - low) / se > _TOL
    assert (res["high"] - high) / se > _TOL


# ----------------------------------------------------------------------------- paired


def _exact_wilcoxon_p(d):
    """Two-sided p of W+ by enumerating all 2**n sign assignments of the ranks of |d|."""
    ranks = np.argsort(np.argsort(np.abs(d))) + 1.0  # no ties, no zeros
    w_obs = ranks[d > 0].sum()
    w_all = np.array([ranks[np.array(s, bool)].sum()
                      for s in itertools.product([0, 1], repeat=d.size)])
    p_low = np.mean(w_all <= w_obs)
    p_high = np.mean(w_all >= w_obs)
    return min(1.0, 2 * min(p_low, p_high))


def test_wilcoxon_p_equals_the_enumerated_exact_p():
    rng = np.random.default_rng(11)
    for shift in (0.0, 0.4, 1.0):
        b = rng.normal(2.0, 1.0, 8)
        a = b + shift + rng.normal(0.0, 0.5, 8)
        res = paired_comparison(a, b, rng=0)
        assert res["n"] == 8 and res["n_zero"] == 0
        assert "exact" in res["test"]
        assert res["p_value"] == pytest.approx(_exact_wilcoxon_p(a - b), abs=1e-12)


def test_sign_flip_p_equals_the_enumerated_permutation_p():
    rng = np.random.default_rng(12)
    b = rng.normal(1.0, 1.0, 8)
    a = b + 0.5 + rng.normal(0.0, 0.7, 8)
    d = a - b
    flips = np.array(list(itertools.product([1.0, -1.0], repeat=8)))
    means = (flips * d).mean(axis=1)
    obs, eps = d.mean(), 1e-12
    ref = min(1.0, 2 * min(np.mean(means <= obs + eps), np.mean(means >= obs - eps)))
    res = paired_comparison(a, b, method="bootstrap", rng=0)
    assert "enumerated" in res["test"]
    assert res["p_value"] == pytest.approx(ref, abs=1e-12)


def test_rank_biserial():
    assert paired_comparison([2, 3, 5, 9], [1, 1, 1, 1])["effect_size"] == 1.0
    assert paired_comparison([0, 1, 2, 3], [1, 3, 3, 7])["effect_size"] == -1.0
    # d = 1, -2, 3, 4: ranks 1..4, W+ = 8, W- = 2 -> r = 6 / 10
    res = paired_comparison([1, -2, 3, 4], [0, 0, 0, 0])
    assert (res["w_plus"], res["w_minus"]) == (8.0, 2.0)
    assert res["effect_size"] == pytest.approx(0.6, abs=1e-15)
    # ties: d = 1, -1, 2, 3: ranks 1.5, 1.5, 3, 4 -> (8.5 - 1.5) / 10
    assert rank_biserial([1, -1, 2, 3]) == pytest.approx(0.7, abs=1e-15)
    # a zero difference is dropped: d = 1, -2, 3 -> (4 - 2) / 6
    assert rank_biserial([0, 1, -2, 3]) == pytest.approx(1 / 3, abs=1e-15)
    assert rank_biserial([0, 0]) is None


def test_wilcoxon_p_under_a_true_null():
    # Binomial band, 3 SD: 300 repetitions at 5 % -> [1.2 %, 8.8 %]; at 50 % -> [41 %, 59 %].
    # (At n = 20 the exact test's attainable size is a little under 5 %.)
    rng = np.random.default_rng(5)
    reps = 300
    p = np.array([paired_comparison(rng.normal(size=20), rng.normal(size=20), rng=rng,
                                    n_resamples=199)["p_value"] for _ in range(reps)])
    lo, hi = _binomial_band(reps, 0.05)
    assert lo <= np.mean(p < 0.05) <= hi, np.mean(p < 0.05)
    lo, hi = _binomial_band(reps, 0.5)
    assert lo <= np.mean(p < 0.5) <= hi, np.mean(p < 0.5)


def test_paired_comparison_bookkeeping():
    a = [1.0, 2.0, np.nan, 4.0, 3.0, 5.0]
    b = [0.5, 2.0, 1.0, np.nan, 1.0, 2.0]
    res = paired_comparison(a, b, rng=0)
    assert (res["n"], res["n_nan"], res["n_zero"]) == (4, 2, 1)
    assert res["mean_diff"] == pytest.approx(np.mean([0.5, 0.0, 2.0, 3.0]), abs=1e-15)
    assert res["median_diff"] == pytest.approx(1.25, abs=1e-15)
    assert res["low"] <= res["mean_diff"] <= res["high"]
    assert "sign flips" in res["test"]  # a zero difference: enumerated permutation null
    same = paired_comparison([1, 2, 3], [1, 2, 3])
    assert (same["p_value"], same["effect_size"], same["low"], same["high"]) == (1.0, 0.0,
                                                                                 0.0, 0.0)
    big = paired_comparison(np.arange(60.0) % 7, np.zeros(60), rng=0, n_resamples=199)
    assert "normal approximation" in big["test"]
    with pytest.raises(ValueError, match="pair"):
        paired_comparison([1, 2], [1, 2, 3])


def test_not_worse():
    rng = np.random.default_rng(8)
    b = rng.normal(2.0, 0.5, 25)  # px, lower is better
    a = b + 0.05 + rng.normal(0.0, 0.1, 25)
    ok = not_worse(a, b, margin=0.2, metric_direction="lower", rng=0)
    assert ok["passed"] and ok["side"] == "upper" and ok["bound"] <= 0.2
    assert ok["bound"] > ok["mean_diff"]
    assert not not_worse(a, b, margin=0.0, metric_direction="lower", rng=0)["passed"]
    # precision, higher is better: A a little lower than B
    hi = not_worse(-a, -b, margin=0.2, metric_direction="higher", rng=0)
    assert hi["passed"] and hi["side"] == "lower" and hi["bound"] >= -0.2
    # a one-sided 95 % bound is the end of the two-sided 90 % interval (same resamples)
    two = paired_comparison(a, b, level=0.90, rng=0, ci_method="percentile")
    one = not_worse(a, b, 0.2, "lower", level=0.95, rng=0, ci_method="percentile")
    assert one["bound"] == pytest.approx(two["high"], abs=1e-12)
    assert not not_worse([1.0], [0.0], margin=5.0, metric_direction="lower")["passed"]
    with pytest.raises(ValueError):
        not_worse(a, b, margin=-1.0, metric_direction="lower")


# ----------------------------------------------------------------------------- tables


def _sweep(seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    sequence = 0
    for coverage in (0.0, 0.2, 0.4):
        for density in (0.5, 2.0):
            for s in range(5):
                for tracker, bias in (("alpha", 0.0), ("beta", 0.3)):
                    frames = int(rng.integers(80, 240))
                    rows.append({
                        "sequence": f"seq{sequence}", "seed": s, "tracker": tracker,
                        "occluder.coverage": coverage, "clutter.density_per_m2": density,
                        "contour_error_mean_px": 1.0 + 3 * coverage + bias
                        + rng.gamma(2.0, 0.2),
                        "frames": frames, "failures": int(rng.poisson(frames * coverage / 40)),
                    })
                sequence += 1
    df = pd.DataFrame(rows)
    df.loc[3, "contour_error_mean_px"] = np.nan  # a tracker without a scoreable frame
    return df


def test_group_summary_against_pandas():
    df = _sweep()
    by = ["tracker", "occluder.coverage"]
    out = group_summary(df, "contour_error_mean_px", by, n_resamples=999, rng=4)
    ref = df.groupby(by)["contour_error_mean_px"].agg(["mean", "count"]).reset_index()
    assert list(out.columns) == [*by, "n", "n_nan", "mean", "low", "high"]
    assert out[by].equals(ref[by])
    np.testing.assert_allclose(out["mean"], ref["mean"], rtol=0, atol=1e-12)
    assert (out["n"] == ref["count"]).all() and out["n_nan"].sum() == 1
    assert ((out["low"] <= out["mean"]) & (out["mean"] <= out["high"])).all()
    # each group is mean_ci of its rows, restarted from the same seed
    part = df[(df.tracker == "beta") & (df["occluder.coverage"] == 0.2)]
    one = mean_ci(part["contour_error_mean_px"], n_resamples=999, rng=4)
    row = out[(out.tracker == "beta") & (out["occluder.coverage"] == 0.2)].iloc[0]
    assert (row["low"], row["high"]) == (one["low"], one["high"])


def test_robustness_curve_hand_made():
    df = pd.DataFrame({
        "tracker": ["a", "a", "a", "a", "a", "b", "b", "b", "b"],
        "coverage": [0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.5, 0.5],
        "failures": [1, 3, 0, 0, 0, 2, 2, 5, np.nan],
        "frames": [100, 200, 50, 120, 80, 100, 100, 1000, 100],
    })
    out = robustness_curve(df, "coverage", n_resamples=999, rng=0).set_index(
        ["tracker", "coverage"])
    expected = {("a", 0.0): (3, 4, 350), ("a", 0.5): (2, 0, 200),
                ("b", 0.0): (2, 4, 200), ("b", 0.5): (1, 5, 1000)}
    for key, (n, failures, frames) in expected.items():
        row = out.loc[key]
        assert (row["n"], row["failures"], row["frames"]) == (n, failures, frames)
        # ratio of sums: a 0.0 is 4 / 350 (the mean of ratios would be 1.5 / 3 = 0.5 %)
        assert row["failures_per_100_frames"] == float(Fraction(100 * failures, frames))
    assert out.loc[("a", 0.0), "low"] < out.loc[("a", 0.0), "high"]
    # every resampled ratio of sums is a weighted mean of the per-sequence rates
    assert 0.0 <= out.loc[("a", 0.0), "low"] and out.loc[("a", 0.0), "high"] <= 1.5
    # no failures, or equal per-sequence rates: a point band; one sequence: no band
    assert (out.loc[("a", 0.5), "low"], out.loc[("a", 0.5), "high"]) == (0.0, 0.0)
    assert (out.loc[("b", 0.0), "low"], out.loc[("b", 0.0), "high"]) == (2.0, 2.0)
    assert np.isnan(out.loc[("b", 0.5), "low"]) and np.isnan(out.loc[("b", 0.5), "high"])


def test_heatmap_table_against_masks():
    df = _sweep()
    x, y, metric = "occluder.coverage", "clutter.density_per_m2", "contour_error_mean_px"
    table = heatmap_table(df, metric, x_axis=x, y_axis=y, tracker="beta")
    assert list(table.index) == [0.5, 2.0] and list(table.columns) == [0.0, 0.2, 0.4]
    assert (table.index.name, table.columns.name) == (y, x)
    for yv in table.index:
        for xv in table.columns:
            mask = (df.tracker == "beta") & (df[x] == xv) & (df[y] == yv)
            assert table.loc[yv, xv] == pytest.approx(np.nanmean(df.loc[mask, metric]),
                                                      abs=1e-12)
    sparse = heatmap_table(df.drop(index=df.index[(df[x] == 0.4) & (df[y] == 2.0)]), metric,
                           x, y, "beta")
    assert np.isnan(sparse.loc[2.0, 0.4]) and not np.isnan(sparse.loc[0.5, 0.4])


def test_attribute_breakdown_against_masks():
    df = _sweep()
    metric, attributes = "contour_error_mean_px", ["occluder.coverage", "clutter.density_per_m2"]
    table = attribute_breakdown(df, metric, attributes)
    assert list(table.columns) == ["alpha", "beta"]
    assert list(table.index) == [(attributes[0], 0.0), (attributes[0], 0.2),
                                 (attributes[0], 0.4), (attributes[1], 0.5),
                                 (attributes[1], 2.0)]
    for attribute, value in table.index:
        for tracker in table.columns:
            mask = (df.tracker == tracker) & (df[attribute] == value)
            assert table.loc[(attribute, value), tracker] == pytest.approx(
                np.nanmean(df.loc[mask, metric]), abs=1e-12)


# ----------------------------------------------------------------------------- determinism


def test_same_inputs_same_seed_same_output():
    df = _sweep()
    a = df[df.tracker == "alpha"]["contour_error_mean_px"].to_numpy()
    b = df[df.tracker == "beta"]["contour_error_mean_px"].to_numpy()

    def run(rng):
        return (
            mean_ci(a, rng=rng), paired_comparison(a, b, rng=rng, n_resamples=999),
            paired_comparison(a, b, method="bootstrap", rng=rng, n_resamples=999),
            not_worse(a, b, 0.1, "lower", rng=rng, n_resamples=999),
            group_summary(df, "contour_error_mean_px", "tracker", n_resamples=999,
                          rng=rng).to_csv(),
            robustness_curve(df, "occluder.coverage", n_resamples=999, rng=rng).to_csv(),
        )

    first = run(None)
    assert repr(first) == repr(run(None))
    assert repr(run(7)) == repr(run(7))
    assert repr(run(np.random.default_rng(3))) == repr(run(np.random.default_rng(3)))
    assert repr(run(7)) != repr(first)
