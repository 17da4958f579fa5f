"""Mutation tests of the sweep statistics (vsreplay/sweeps/stats.py;
docs/mutation-testing.md): whole result dicts and tables by hand, each test's null
distribution by enumeration or its normal approximation by hand, the seeds."""

import itertools
import re

import numpy as np
import pandas as pd
import pytest
import scipy.stats
from scipy.stats import norm

from vsreplay.sweeps import stats as S


def _enumerated_signed_rank_p(d):
    """Two-sided p of the signed-rank sum W+ over all 2**n sign assignments of the
    non-zero |d| (average ranks), as a conditional exact test."""
    d = np.asarray(d, float)
    d = d[d != 0]
    r = scipy.stats.rankdata(np.abs(d))
    w = r[d > 0].sum()
    flips = np.array(list(itertools.product([0.0, 1.0], repeat=len(d))))
    null = flips @ r
    mid = r.sum() / 2
    return min(1.0, float(np.mean(np.abs(null - mid) >= abs(w - mid) - 1e-9)))


# --------------------------------------------------------------------------- paired tests


def test_paired_comparison_of_no_pairs_is_all_none():
    out = S.paired_comparison([np.nan, 1.0], [2.0, np.nan])
    assert out == {"n": 0, "n_nan": 2, "n_zero": 0, "mean_diff": None, "median_diff": None,
                   "low": None, "high": None, "level": 0.95, "ci_method": "BCa",
                   "method": "wilcoxon", "test": None, "p_value": None, "w_plus": None,
                   "w_minus": None, "effect_size": None, "effect_size_name": S.RANK_BISERIAL}


def test_paired_comparison_of_a_constant_difference_by_hand():
    # d = 1, 1, 1: ranks 2, 2, 2; W+ = 6 in 1 of the 8 sign assignments, W- = 6 in another
    out = S.paired_comparison([2.0, 3.0, 4.0], [1.0, 2.0, 3.0], method="wilcoxon")
    assert out == {"n": 3, "n_nan": 0, "n_zero": 0, "mean_diff": 1.0, "median_diff": 1.0,
                   "low": 1.0, "high": 1.0, "level": 0.95, "ci_method": "BCa",
                   "method": "wilcoxon",
                   "test": "wilcoxon signed-rank (all 2**n sign flips enumerated (ties or "
                           "zeros))",
                   "p_value": pytest.approx(0.25, abs=1e-12), "w_plus": 6.0, "w_minus": 0.0,
                   "effect_size": 1.0, "effect_size_name": S.RANK_BISERIAL}


def test_wilcoxon_null_distribution_per_case():
    # no difference at all: p = 1
    p, test = S._wilcoxon(np.zeros(4), np.random.default_rng(0))
    assert (p, test) == (1.0, "wilcoxon signed-rank (no non-zero difference: p = 1)")
    # one non-zero difference among zeros: enumerated, p = 1
    p, test = S._wilcoxon(np.array([0.0, 0.0, 2.0]), np.random.default_rng(0))
    assert p == pytest.approx(1.0, abs=1e-12)
    assert test == "wilcoxon signed-rank (all 2**n sign flips enumerated (ties or zeros))"
    # ties and no zero (n = 6): enumerated, against the enumeration here
    d = np.array([1.0, 1.0, 2.0, -3.0, 4.0, 5.0])
    p, test = S._wilcoxon(d, np.random.default_rng(0))
    assert p == pytest.approx(_enumerated_signed_rank_p(d), abs=1e-12)
    assert test == "wilcoxon signed-rank (all 2**n sign flips enumerated (ties or zeros))"
    # 13 pairs with a tie are still enumerated; 14 take the normal approximation
    d13 = np.arange(1.0, 14.0)
    d13[[2, 7]] *= -1
    d13[5] = d13[4]
    assert "enumerated" in S._wilcoxon(d13, np.random.default_rng(0))[1]
    # 50 distinct non-zero differences: the exact null; 51: the normal approximation
    d50 = np.arange(1.0, 51.0) * np.where(np.arange(50) % 3 == 0, -1.0, 1.0)
    assert S._wilcoxon(d50, None)[1] == "wilcoxon signed-rank (exact null distribution)"
    assert S._wilcoxon(d50, None)[0] == pytest.approx(
        scipy.stats.wilcoxon(d50, method="exact").pvalue, abs=1e-15)


def test_wilcoxon_normal_approximation_by_hand():
    """n = 15 with a tie: z = (W+ - n(n+1)/4) / σ, σ² = n(n+1)(2n+1)/24 - Σ(t³ - t)/48,
    two-sided, no continuity correction."""
    d = np.arange(1.0, 16.0)
    d[3] = -d[3]
    d[5] = d[4]  # one tie of two
    p, test = S._wilcoxon(d, np.random.default_rng(0))
    assert test == ("wilcoxon signed-rank (normal approximation, tie-corrected, no "
                    "continuity correction)")
    r = scipy.stats.rankdata(np.abs(d))
    n = len(d)
    w = r[d > 0].sum()
    sigma = np.sqrt(n * (n + 1) * (2 * n + 1) / 24 - (2**3 - 2) / 48)
    assert p == pytest.approx(2 * norm.sf(abs(w - n * (n + 1) / 4) / sigma), rel=1e-12)


def test_signed_rank_sums_by_hand():
    # d = 0.5, -2: ranks 1, 2 -> W+ = 1, W- = 2 (a positive difference below 1 is positive)
    assert S.signed_rank_sums([0.5, -2.0]) == (1.0, 2.0)
    assert S.signed_rank_sums([0.0, 0.25, -0.25, 3.0]) == (1.5 + 3.0, 1.5)
    # values are compared as float64: 2**53 + 1 and 2**53 are one value there (a tie)
    assert S.signed_rank_sums(np.array([2**53 + 1, -(2**53)])) == (1.5, 1.5)


def test_sign_flip_cases():
    rng = np.random.default_rng(1)
    a = np.array([1.0, 2.0, 3.0])
    # equal samples: p = 1 without a permutation
    out = S.paired_comparison(a, a, method="bootstrap")
    assert (out["p_value"], out["test"]) == (
        1.0, "sign-flip permutation of the mean difference (all differences zero: p = 1)")
    # d = 1 for all 8 pairs: the observed mean is the largest of 256 flips, p = 2 / 256
    b = np.arange(8.0)
    out = S.paired_comparison(b + 1.0, b, method="bootstrap")
    assert out["p_value"] == pytest.approx(2 / 256, abs=1e-15)
    assert out["test"] == ("sign-flip permutation of the mean difference (all 2**n sign flips "
                           "enumerated)")
    # 2**8 = 256 resamples are enough to enumerate 8 pairs, 255 are not
    d = rng.normal(0.3, 1.0, 8)
    assert "enumerated" in S.paired_comparison(d, 0 * d, method="bootstrap",
                                               n_resamples=256)["test"]
    out = S.paired_comparison(d, 0 * d, method="bootstrap", n_resamples=255, rng=3)
    assert out["test"] == ("sign-flip permutation of the mean difference (255 random sign "
                           "flips, p = (k + 1) / (B + 1))")
    # 9 pairs (512 flips) are enumerated by the default 9999; 14 (16384) are not
    d9 = rng.normal(0.3, 1.0, 9)
    assert "enumerated" in S.paired_comparison(d9, 0 * d9, method="bootstrap")["test"]
    d14 = rng.normal(0.3, 1.0, 14)
    assert "9999 random" in S.paired_comparison(d14, 0 * d14, method="bootstrap",
                                                rng=0)["test"]
    # 12 pairs with 999 resamples: random flips, not all 4096
    d12 = rng.normal(0.3, 1.0, 12)
    res = S.paired_comparison(d12, 0 * d12, method="bootstrap", n_resamples=999, rng=5)
    assert "999 random" in res["test"]
    k = round(res["p_value"] * 1000) - 1  # p = (k + 1) / (B + 1)
    assert res["p_value"] == pytest.approx((k + 1) / 1000, abs=1e-12)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match=re.escape(
            "method must be 'wilcoxon' or 'bootstrap', got 'ttest'")):
        S.paired_comparison([1.0, 2.0], [1.0, 1.0], method="ttest")
    with pytest.raises(ValueError, match=r"^a holds infinite values$"):
        S.paired_comparison([np.inf, 2.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"^b holds infinite values$"):
        S.not_worse([1.0, 2.0], [1.0, -np.inf], 0.1, "lower")
    with pytest.raises(ValueError, match=re.escape(
            "metric_direction must be 'lower' or 'higher', got 'up'")):
        S.not_worse([1.0, 2.0], [1.0, 1.0], 0.1, "up")
    with pytest.raises(ValueError, match=re.escape("margin must be finite and >= 0, got -1.0")):
        S.not_worse([1.0, 2.0], [1.0, 1.0], -1.0, "lower")
    with pytest.raises(KeyError, match=re.escape("columns not in the table: ['nope']")):
        S.group_summary(pd.DataFrame({"x": [1.0]}), "nope", "x")


# --------------------------------------------------------------------------- not_worse


def test_not_worse_of_a_constant_difference_by_hand():
    out = S.not_worse([1.25, 2.25, 3.25, np.nan], [1.0, 2.0, 3.0, 1.0], 0.25, "lower")
    assert out == {"passed": True, "bound": 0.25, "side": "upper", "margin": 0.25,
                   "metric_direction": "lower", "mean_diff": 0.25, "n": 3, "n_nan": 1,
                   "level": 0.95, "method": "BCa",
                   "rule": "upper one-sided 0.95 bound of mean(a - b) <= 0.25"}
    # the bound equal to -margin passes for a higher-is-better metric
    out = S.not_worse([0.75, 1.75], [1.0, 2.0], 0.25, "higher", level=0.9)
    assert out == {"passed": True, "bound": -0.25, "side": "lower", "margin": 0.25,
                   "metric_direction": "higher", "mean_diff": -0.25, "n": 2, "n_nan": 0,
                   "level": 0.9, "method": "BCa",
                   "rule": "lower one-sided 0.9 bound of mean(a - b) >= -0.25"}
    # higher is better and A is better by 0.5: passes (a lower bound above the margin)
    assert S.not_worse([1.5, 2.5], [1.0, 2.0], 0.25, "higher")["passed"]
    assert not S.not_worse([1.5, 2.5], [1.0, 2.0], 0.25, "lower")["passed"]
    # no pair: no mean difference, no bound
    out = S.not_worse([np.nan], [1.0], 0.25, "lower")
    assert (out["mean_diff"], out["bound"], out["passed"], out["n"]) == (None, None, False, 0)


def test_not_worse_bound_is_scipys_one_sided_bootstrap():
    """Two or more pairs: the bound is the one-sided BCa bound of mean(a - b) by
    scipy.stats.bootstrap with the same seed (paired resampling of the differences)."""
    a = np.array([1.0, 1.4, 0.7, 1.9, 1.1])
    b = np.array([0.9, 1.0, 1.0, 1.2, 0.8])
    for direction, alternative, end in (("lower", "less", "high"),
                                        ("higher", "greater", "low")):
        out = S.not_worse(a, b, 0.1, direction, rng=7, n_resamples=999)
        ref = scipy.stats.bootstrap((a, b), lambda x, y, axis=-1: np.mean(x - y, axis=axis),
                                    n_resamples=999, vectorized=True, paired=True,
                                    confidence_level=0.95, method="BCa",
                                    alternative=alternative, rng=np.random.default_rng(7))
        bound = float(getattr(ref.confidence_interval, end))
        assert out["bound"] == pytest.approx(bound, abs=1e-12)
        assert out["passed"] == (bound <= 0.1 if direction == "lower" else bound >= -0.1)
        assert out["method"] == "BCa"
    two = S.not_worse([1.0, 2.0], [0.5, 0.75], 1.0, "lower", n_resamples=99)
    assert two["bound"] is not None and two["n"] == 2


# --------------------------------------------------------------------------- tables


def _table():
    # rows in no particular order; a NaN axis value and a NaN group key form their own group
    return pd.DataFrame({
        "tracker": ["b", "a", "b", "a", "a", "b", "a", "b"],
        "axis": [0.5, 0.5, 0.0, 0.0, np.nan, 0.5, 0.5, 0.0],
        "metric": [2.0, 1.0, 3.0, 4.0, 5.0, 2.5, 1.5, 3.5],
        "failures": [1, 0, 2, 1, 1, 3, 2, 0],
        "frames": [100, 50, 100, 40, 10, 100, 50, 60],
    })


def test_group_summary_groups_sorted_with_nan_keys_and_its_own_level():
    df = _table()
    out = S.group_summary(df, "metric", ["tracker", "axis"], level=0.8, n_resamples=999,
                          rng=3, method="percentile")
    keys = list(zip(out["tracker"], out["axis"], strict=True))
    assert keys[:2] == [("a", 0.0), ("a", 0.5)] and keys[2][0] == "a" and np.isnan(keys[2][1])
    assert keys[3:] == [("b", 0.0), ("b", 0.5)]
    # one row: no interval (NaN); two rows: mean_ci of them at level 0.8, percentile
    assert out.loc[0, "n"] == 1 and np.isnan(out.loc[0, "low"]) and np.isnan(out.loc[0, "high"])
    part = df[(df.tracker == "b") & (df.axis == 0.5)]["metric"]
    ref = S.mean_ci(part, level=0.8, n_resamples=999, rng=3, method="percentile")
    row = out.iloc[4]
    assert (row["mean"], row["low"], row["high"]) == (ref["mean"], ref["low"], ref["high"])
    # the level and the method reach each group's interval
    many = pd.DataFrame({"g": ["k"] * 12, "m": np.linspace(0.0, 1.0, 12) ** 2})
    for level, method in ((0.8, "percentile"), (0.95, "percentile"), (0.8, "basic")):
        row = S.group_summary(many, "m", "g", level=level, n_resamples=999, rng=3,
                              method=method).iloc[0]
        ref = S.mean_ci(many["m"], level=level, n_resamples=999, rng=3, method=method)
        assert (row["low"], row["high"]) == (ref["low"], ref["high"])
    assert S.mean_ci(many["m"], level=0.8, n_resamples=999, rng=3, method="percentile")[
        "low"] != S.mean_ci(many["m"], level=0.95, n_resamples=999, rng=3,
                            method="percentile")["low"]
    assert S.mean_ci(many["m"], level=0.8, n_resamples=999, rng=3, method="basic")[
        "low"] != S.mean_ci(many["m"], level=0.8, n_resamples=999, rng=3, method="BCa")["low"]


def test_table_functions_draw_one_base_seed_from_a_generator():
    df = _table()
    seed = int(np.random.default_rng(42).integers(2**63 - 1))
    by_gen = S.group_summary(df, "metric", "tracker", n_resamples=999,
                             rng=np.random.default_rng(42))
    by_int = S.group_summary(df, "metric", "tracker", n_resamples=999, rng=seed)
    pd.testing.assert_frame_equal(by_gen, by_int)
    curve = S.robustness_curve(df, "axis", n_resamples=999, rng=5)
    part = df[(df.tracker == "b") & (df.axis == 0.0)]
    f, n = part["failures"].to_numpy(float), part["frames"].to_numpy(float)
    ref = scipy.stats.bootstrap((f, n), lambda x, y, axis=-1: 100.0 * np.sum(x, axis=axis)
                                / np.sum(y, axis=axis), n_resamples=999, vectorized=True,
                                paired=True, method="BCa", rng=np.random.default_rng(5))
    row = curve[(curve.tracker == "b") & (curve.axis == 0.0)].iloc[0]
    assert (row["low"], row["high"]) == pytest.approx(
        (ref.confidence_interval.low, ref.confidence_interval.high), abs=1e-12)


def test_robustness_curve_by_hand():
    df = _table()
    out = S.robustness_curve(df, "axis", n_resamples=199, rng=0)
    cells = list(zip(out["tracker"], out["axis"], strict=True))
    assert cells[:2] == [("a", 0.0), ("a", 0.5)] and np.isnan(cells[2][1])
    assert cells[3:] == [("b", 0.0), ("b", 0.5)]
    expected = [  # n, failures, frames, per 100 frames
        (1, 1.0, 40.0, 2.5), (2, 2.0, 100.0, 2.0), (1, 1.0, 10.0, 10.0),
        (2, 2.0, 160.0, 1.25), (2, 4.0, 200.0, 2.0)]
    for (_, row), (n, f, frames, rate) in zip(out.iterrows(), expected, strict=True):
        assert (row["n"], row["failures"], row["frames"]) == (n, f, frames)
        assert row["failures_per_100_frames"] == pytest.approx(rate, abs=1e-15)
    # a 0 and 4 %, 2 % and 1.5 % sequences: bands; b 0.0 has 2 % and 0 %; one sequence: none
    assert out.loc[1, "low"] < out.loc[1, "high"] and out.loc[3, "low"] < out.loc[3, "high"]
    assert np.isnan(out.loc[0, "low"]) and np.isnan(out.loc[2, "high"])


def test_robustness_curve_rows_it_keeps_and_its_point_bands():
    base = {"tracker": ["t"] * 3, "axis": [1.0] * 3}
    # equal failure counts over unequal frames are unequal rates: a band
    out = S.robustness_curve(pd.DataFrame({**base, "failures": [2, 2, 2],
                                           "frames": [100, 200, 400]}), "axis",
                             n_resamples=199, rng=0)
    assert out.loc[0, "low"] < out.loc[0, "high"]
    # 1 failure in 200 frames and 2 in 100 frames (f n equal, rates 0.5 % and 2 %): a band
    out = S.robustness_curve(pd.DataFrame({**base, "failures": [1, 2, 2],
                                           "frames": [200, 100, 100]}), "axis",
                             n_resamples=199, rng=0)
    assert out.loc[0, "low"] < out.loc[0, "high"]
    # equal rates (1 %): the point band [1, 1]
    out = S.robustness_curve(pd.DataFrame({**base, "failures": [1, 2, 3],
                                           "frames": [100, 200, 300]}), "axis",
                             n_resamples=199, rng=0)
    assert (out.loc[0, "low"], out.loc[0, "high"]) == (1.0, 1.0)
    # no frames: the row is left out; one frame is a sequence
    out = S.robustness_curve(pd.DataFrame({**base, "failures": [0, 1, 0],
                                           "frames": [0, 1, 9]}), "axis",
                             n_resamples=199, rng=0)
    assert (out.loc[0, "n"], out.loc[0, "frames"], out.loc[0, "failures_per_100_frames"]) == (
        2, 10.0, 10.0)
    # every row left out: no rate (NaN, a float column)
    out = S.robustness_curve(pd.DataFrame({**base, "failures": [0, 0, 0],
                                           "frames": [0, 0, 0]}), "axis")
    assert out["failures_per_100_frames"].dtype == np.float64
    assert np.isnan(out.loc[0, "failures_per_100_frames"]) and out.loc[0, "n"] == 0
    # float32 columns are taken as float64: 2 / 7 of 100 exactly as in float64
    out = S.robustness_curve(pd.DataFrame({**base, "failures": np.float32([1, 1, 0]),
                                           "frames": np.float32([3, 4, 0])}), "axis",
                             n_resamples=99, rng=0)
    assert out.loc[0, "failures_per_100_frames"] == 100.0 * 2.0 / 7.0
    # an infinite count in either column is refused
    for col in ("failures", "frames"):
        df = pd.DataFrame({**base, "failures": [1.0, 1.0, 1.0], "frames": [9.0, 9.0, 9.0]})
        df.loc[1, col] = np.inf
        with pytest.raises(ValueError, match=re.escape(
                "infinite failures or frames for t at 1.0")):
            S.robustness_curve(df, "axis")


def test_attribute_breakdown_by_hand():
    df = _table()
    df["flag"] = ["x", "y", "x", "y", "y", "y", "x", "x"]
    out = S.attribute_breakdown(df, "metric", ["flag", "axis"])
    assert out.columns.name == "tracker" and list(out.columns) == ["a", "b"]
    assert out.index.names == ["attribute", "value"]
    assert list(out.index) == [("flag", "x"), ("flag", "y"), ("axis", 0.0), ("axis", 0.5)]
    assert isinstance(out.index[0][1], str)
    expected = [[1.5, (2.0 + 3.0 + 3.5) / 3], [(1.0 + 4.0 + 5.0) / 3, 2.5],
                [4.0, 3.25], [1.25, 2.25]]
    np.testing.assert_allclose(out.to_numpy(), expected, rtol=0, atol=1e-15)
    # a tracker without rows for a value is NaN there; no attribute: the empty table
    one = S.attribute_breakdown(df[~((df.tracker == "a") & (df.flag == "x"))], "metric", "flag")
    assert np.isnan(one.loc[("flag", "x"), "a"])
    empty = S.attribute_breakdown(df, "metric", [])
    assert list(empty.columns) == ["a", "b"] and len(empty) == 0
    assert empty.columns.name == "tracker"


def test_heatmap_table_keeps_every_value_of_the_trackers_rows():
    df = pd.DataFrame({"tracker": ["t", "t", "t", "u"], "x": [2.0, 1.0, np.nan, 7.0],
                       "y": [10.0, 10.0, 30.0, 20.0], "m": [1.0, 2.0, 3.0, 4.0]})
    table = S.heatmap_table(df, "m", "x", "y", "t")
    # y = 30 has only a row without x: an all-NaN row of the table, still there
    assert list(table.index) == [10.0, 30.0] and list(table.columns) == [1.0, 2.0]
    assert (table.index.name, table.columns.name) == ("y", "x")
    assert (table.loc[10.0, 1.0], table.loc[10.0, 2.0]) == (2.0, 1.0)
    assert table.loc[30.0].isna().all()


# --------------------------------------------------------------------------- one sample


def test_mean_ci_of_a_constant_sample_and_of_none_values():
    assert S.mean_ci([2.0, np.nan, 2.0, 2.0]) == {
        "mean": 2.0, "low": 2.0, "high": 2.0, "n": 3, "n_nan": 1, "level": 0.95,
        "method": "BCa"}
    # None is a missing value, as NaN
    out = S.mean_ci([1.0, None, 3.0], method="percentile", n_resamples=99)
    assert (out["mean"], out["n"], out["n_nan"]) == (2.0, 2, 1)


def test_mean_ci_is_scipys_bootstrap_with_the_given_seed():
    x = np.exp(np.random.default_rng(2).normal(size=17))
    out = S.mean_ci(x, n_resamples=999, rng=5)
    ref = scipy.stats.bootstrap((x,), lambda v, axis=-1: np.mean(v, axis=axis),
                                n_resamples=999, vectorized=True, method="BCa",
                                rng=np.random.default_rng(5)).confidence_interval
    assert (out["low"], out["high"]) == pytest.approx((ref.low, ref.high), abs=1e-12)


def test_levels_methods_and_seeds_are_checked():
    for level in (0.0, 1.0, 1.5):
        with pytest.raises(ValueError, match=re.escape(f"level must be in (0, 1), got {level}")):
            S.mean_ci([1.0, 2.0], level=level)
    with pytest.raises(ValueError, match=re.escape(
            "method must be one of ['BCa', 'basic', 'percentile'], got 'studentized'")):
        S.mean_ci([1.0, 2.0], method="studentized")
    with pytest.raises(ValueError, match=r"^values holds infinite values$"):
        S.mean_ci([1.0, np.inf])
    for rng, kind in ((1.5, "float"), (True, "bool")):
        with pytest.raises(TypeError, match=re.escape(
                f"rng must be None, an int seed or a numpy Generator, not <class '{kind}'>")):
            S.mean_ci([1.0, 2.0, 4.0], rng=rng)


def _degenerate_bca(monkeypatch, ends):
    """scipy's bootstrap made to report a degenerate BCa (DegenerateDataWarning, NaN at
    ``ends``), as it does when BCa cannot be computed."""
    import warnings

    real = scipy.stats.bootstrap

    def degenerate(*args, method="BCa", **kwargs):
        res = real(*args, method=method, **kwargs)
        if method == "BCa":
            warnings.warn("degenerate", scipy.stats.DegenerateDataWarning, stacklevel=2)
            ci = res.confidence_interval
            res.confidence_interval = type(ci)(np.nan if "low" in ends else ci.low,
                                               np.nan if "high" in ends else ci.high)
        return res

    monkeypatch.setattr(scipy.stats, "bootstrap", degenerate)
    return real


def _mean_diff(x, y, axis=-1):
    return np.mean(x - y, axis=axis)


def test_a_degenerate_one_sided_bca_falls_back_to_its_percentile_bound(monkeypatch):
    """One-sided, BCa's finite end NaN (the other is -inf): the percentile bound of the
    same resamples, one-sided, at the given level."""
    a = np.array([1.0, 1.4, 0.7, 1.9, 1.1, 1.3])
    b = np.array([0.9, 1.0, 1.0, 1.2, 0.8, 1.0])
    real = _degenerate_bca(monkeypatch, ("high",))
    out = S.not_worse(a, b, 0.5, "lower", level=0.9, rng=7, n_resamples=999)
    ref = real((a, b), _mean_diff, n_resamples=999, vectorized=True, paired=True,
               confidence_level=0.9, method="percentile", alternative="less",
               rng=np.random.default_rng(7)).confidence_interval
    assert out["method"] == "percentile (BCa degenerate)"
    assert out["bound"] == pytest.approx(ref.high, abs=1e-12)
    two = real((a, b), _mean_diff, n_resamples=999, vectorized=True, paired=True,
               confidence_level=0.9, method="percentile", rng=np.random.default_rng(7))
    assert abs(two.confidence_interval.high - ref.high) > 1e-3  # one-sided differs


def test_a_degenerate_bca_of_paired_samples_falls_back(monkeypatch):
    a = np.array([1.0, 1.4, 0.7, 1.9, 1.1, 1.3])
    b = np.array([0.9, 1.0, 1.0, 1.2, 0.8, 1.0])
    real = _degenerate_bca(monkeypatch, ("low", "high"))
    out = S.paired_comparison(a, b, level=0.8, rng=7, n_resamples=999)
    ref = real((a, b), _mean_diff, n_resamples=999, vectorized=True, paired=True,
               confidence_level=0.8, method="percentile",
               rng=np.random.default_rng(7)).confidence_interval
    assert out["ci_method"] == "percentile (BCa degenerate)"
    assert (out["low"], out["high"]) == pytest.approx((ref.low, ref.high), abs=1e-12)
    assert "XXci_methodXX" not in out and len(out) == 16


def test_paired_comparison_of_one_and_two_pairs():
    one = S.paired_comparison([3.0], [1.0])
    assert (one["n"], one["mean_diff"], one["median_diff"], one["low"], one["high"]) == (
        1, 2.0, 2.0, None, None)
    assert (one["w_plus"], one["w_minus"], one["effect_size"]) == (1.0, 0.0, 1.0)
    assert one["p_value"] == pytest.approx(1.0, abs=1e-12)
    two = S.paired_comparison([3.0, 5.0], [1.0, 3.0])  # d = 2, 2: the point interval
    assert (two["low"], two["high"], two["ci_method"]) == (2.0, 2.0, "BCa")
    two = S.paired_comparison([3.0, 5.0], [1.0, 2.0], ci_method="percentile", n_resamples=99)
    assert two["low"] is not None and two["low"] < two["high"]


def test_seeds_reach_intervals_of_many_sequences():
    """With 30 distinct values per group the intervals depend on the seed: a Generator
    gives its one base seed, an int is the seed itself, None the default seed."""
    rng = np.random.default_rng(9)
    df = pd.DataFrame({"tracker": ["t"] * 30, "axis": [1.0] * 30,
                       "metric": rng.gamma(2.0, 1.0, 30),
                       "failures": rng.integers(0, 9, 30), "frames": rng.integers(50, 300, 30)})
    seed = int(np.random.default_rng(42).integers(2**63 - 1))
    by_gen = S.group_summary(df, "metric", "tracker", n_resamples=999,
                             rng=np.random.default_rng(42))
    ref = S.mean_ci(df["metric"], n_resamples=999, rng=seed)
    assert (by_gen.loc[0, "low"], by_gen.loc[0, "high"]) == (ref["low"], ref["high"])
    other = S.mean_ci(df["metric"], n_resamples=999, rng=S.DEFAULT_SEED)
    assert (other["low"], other["high"]) != (ref["low"], ref["high"])
    curve = S.robustness_curve(df, "axis", n_resamples=999, rng=5)
    f, n = df["failures"].to_numpy(float), df["frames"].to_numpy(float)
    boot = scipy.stats.bootstrap((f, n), lambda x, y, axis=-1: 100.0 * np.sum(x, axis=axis)
                                 / np.sum(y, axis=axis), n_resamples=999, vectorized=True,
                                 paired=True, method="BCa", rng=np.random.default_rng(5))
    assert (curve.loc[0, "low"], curve.loc[0, "high"]) == pytest.approx(
        (boot.confidence_interval.low, boot.confidence_interval.high), abs=1e-12)
    default = S.robustness_curve(df, "axis", n_resamples=999)
    assert default.loc[0, "low"] != curve.loc[0, "low"]


def test_float32_counts_are_summed_in_float64():
    base = {"tracker": ["t"] * 3, "axis": [1.0] * 3}
    # 100 x 16777215 is not a float32 (24-bit mantissa): 1.6777215 per 100 frames exactly
    out = S.robustness_curve(pd.DataFrame({**base, "failures": np.float32([16777215, 0, 0]),
                                           "frames": np.float32([1e9, 0, 0])}), "axis")
    assert out.loc[0, "failures_per_100_frames"] == 100.0 * 16777215 / 1e9
    # 2**24 + 1 + 1 frames: 16777218 in float64 (float32 would add up to 16777216)
    out = S.robustness_curve(pd.DataFrame({**base, "failures": np.float32([1, 0, 0]),
                                           "frames": np.float32([2**24, 1, 1])}), "axis",
                             n_resamples=99, rng=0)
    assert out.loc[0, "frames"] == 16777218.0
    assert out.loc[0, "failures_per_100_frames"] == 100.0 / 16777218


def test_tables_keep_values_and_trackers_seen_only_beside_a_missing_value():
    df = pd.DataFrame({"tracker": ["t", "t", "t", "u", "v"], "x": [1.0, 2.0, 5.0, 7.0, np.nan],
                       "y": [10.0, 10.0, np.nan, 20.0, 10.0], "m": [1.0, 2.0, 3.0, 4.0, 5.0]})
    # x = 5 has only a row without y: an all-NaN column of the table, still there
    table = S.heatmap_table(df, "m", "x", "y", "t")
    assert list(table.columns) == [1.0, 2.0, 5.0] and list(table.index) == [10.0]
    assert np.isnan(table.loc[10.0, 5.0])
    # tracker v has no x value: its column is all NaN, still there, in sorted order
    out = S.attribute_breakdown(df, "m", "x")
    assert list(out.columns) == ["t", "u", "v"] and out["v"].isna().all()
    assert out.loc[("x", 7.0), "u"] == 4.0
