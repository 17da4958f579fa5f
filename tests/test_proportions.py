"""Success-rate intervals and McNemar's exact test against scipy, the binomial tails they
are defined by, a direct enumeration, and simulated Bernoulli trials."""

import math

import numpy as np
import pytest
from scipy import stats

from vsreplay.sweeps.proportions import clopper_pearson, mcnemar_exact, success_rate, wilson

GRID = [(k, n) for n in (1, 2, 5, 13, 40, 100, 1000) for k in sorted({0, 1, n // 3, n - 1, n})]


@pytest.mark.parametrize("k, n", GRID)
@pytest.mark.parametrize("level", [0.9, 0.95, 0.99])
def test_clopper_pearson_is_scipys_exact_interval_and_its_tails(k, n, level):
    low, high = clopper_pearson(k, n, level)
    ref = stats.binomtest(k, n).proportion_ci(confidence_level=level, method="exact")
    assert low == pytest.approx(ref.low, abs=1e-12) and high == pytest.approx(ref.high, abs=1e-12)
    alpha = 1 - level
    if k > 0:  # P(X >= k | low) = alpha / 2
        assert stats.binom.sf(k - 1, n, low) == pytest.approx(alpha / 2, abs=1e-9)
    if k < n:  # P(X <= k | high) = alpha / 2
        assert stats.binom.cdf(k, n, high) == pytest.approx(alpha / 2, abs=1e-9)


@pytest.mark.parametrize("k, n", GRID)
def test_wilson_is_scipys_score_interval(k, n):
    ref = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = wilson(k, n)
    assert low == pytest.approx(ref.low, abs=1e-12) and high == pytest.approx(ref.high, abs=1e-12)


def test_no_trials_say_nothing_and_bad_counts_are_refused():
    assert clopper_pearson(0, 0) == (0.0, 1.0) and wilson(0, 0) == (0.0, 1.0)
    for k, n, message in [(3, 2, "successes"), (-1, 4, "successes"), (1, -2, "trials"),
                          (1.5, 4, "successes")]:
        with pytest.raises(ValueError, match=message):
            clopper_pearson(k, n)
    with pytest.raises(ValueError, match="level"):
        wilson(1, 2, 1.0)


def _enumerated_p(a_only, b_only):
    """Two-sided exact p of McNemar by enumeration: the probability, under 1/2 for each
    discordant pair, of a split at least as uneven as the one seen."""
    m = a_only + b_only
    seen = abs(a_only - b_only)
    return sum(math.comb(m, j) for j in range(m + 1) if abs(2 * j - m) >= seen) / 2 ** m


@pytest.mark.parametrize("a_only, b_only, both, neither",
                         [(0, 0, 5, 5), (3, 0, 2, 1), (7, 2, 30, 1), (5, 5, 0, 0),
                          (1, 12, 4, 4), (40, 25, 100, 35)])
def test_mcnemar_exact_p_is_the_enumeration_of_the_discordant_pairs(a_only, b_only, both,
                                                                   neither):
    rng = np.random.default_rng(3)
    pairs = [(True, False)] * a_only + [(False, True)] * b_only + [(True, True)] * both + \
        [(False, False)] * neither
    a, b = (np.array(x, bool) for x in zip(*rng.permutation(pairs), strict=True))
    r = mcnemar_exact(a, b)
    assert (r["n"], r["a_only"], r["b_only"]) == (len(pairs), a_only, b_only)
    assert r["p"] == pytest.approx(_enumerated_p(a_only, b_only), abs=1e-12)
    if a_only + b_only:
        assert r["p"] == pytest.approx(stats.binomtest(a_only, a_only + b_only).pvalue,
                                       abs=1e-12)


def test_the_intervals_cover_the_probability_of_simulated_trials():
    rng = np.random.default_rng(11)
    reps, n = 4000, 40
    slack = 3 * math.sqrt(0.95 * 0.05 / reps)  # three Monte-Carlo standard errors
    for p in (0.1, 0.5, 0.85):
        ks = rng.binomial(n, p, size=reps)
        covers = {k: [lo <= p <= hi for lo, hi in (clopper_pearson(k, n), wilson(k, n))]
                  for k in range(n + 1)}  # the interval of each count, once
        cp, wi = np.mean([covers[int(k)] for k in ks], axis=0)
        assert cp >= 0.95 - slack, (p, cp)  # exact: at least the level
        assert abs(wi - 0.95) <= 0.03, (p, wi)  # score: near the level


def test_success_rate_of_boolean_trials():
    r = success_rate(np.array([True, False, True, True]))
    assert (r["n"], r["successes"], r["rate"]) == (4, 3, 0.75)
    assert (r["low"], r["high"]) == clopper_pearson(3, 4)
    assert success_rate(np.array([], bool), method="wilson")["rate"] is None
    with pytest.raises(ValueError, match="booleans"):
        success_rate(np.array([1, 0, 1]))
    with pytest.raises(ValueError, match="method"):
        success_rate(np.array([True]), method="jeffreys")


def test_the_paired_difference_bound_by_hand_and_its_coverage():
    from scipy.stats import beta

    from vsreplay.sweeps.proportions import paired_difference_lower_bound

    a = np.array([1, 1, 1, 0, 1, 0, 1, 1, 0, 1], bool)
    b = np.array([1, 0, 0, 0, 1, 1, 1, 0, 0, 1], bool)
    r = paired_difference_lower_bound(a, b)
    assert (r["n"], r["a_only"], r["b_only"]) == (10, 3, 1)
    assert r["difference"] == pytest.approx(0.2, abs=1e-15)
    assert r["bound"] == pytest.approx((2 * beta.ppf(0.05, 3, 2) - 1) * 4 / 10, abs=1e-12)
    assert paired_difference_lower_bound(a, a)["bound"] == 0.0
    assert paired_difference_lower_bound(np.zeros(0, bool), np.zeros(0, bool))["bound"] is None
    # coverage: pairs with P(a only) = 0.15, P(b only) = 0.05, so P(a) - P(b) = 0.1; the
    # one-sided 95 % bound lies below 0.1 in at least 95 % of samples (less 3 sd of 4000)
    rng = np.random.default_rng(12)
    hits = 0
    for _ in range(4000):
        u = rng.uniform(size=60)
        a, b = (u < 0.15) | (u > 0.6), (u >= 0.15) & (u < 0.2) | (u > 0.6)
        hits += paired_difference_lower_bound(a, b)["bound"] <= 0.1
    assert hits / 4000 >= 0.95 - 3 * np.sqrt(0.95 * 0.05 / 4000)
