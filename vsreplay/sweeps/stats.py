"""Statistics of a sweep's result table: bootstrap intervals, paired tests, curves, tables.

A sweep collects one row per (sequence, tracker): headline metrics (``contour_error_mean_px``,
``corner_rms_px``, ``precision_at_2px``, ``failures_per_100_frames``, ``frames``,
``failures``, ...), the axis values as columns (``occluder.coverage``,
``clutter.density_per_m2``, ...), ``seed``, ``tracker`` and ``sequence`` (an id shared by the
rows of every tracker run on the same rendered dataset). The functions here are pure: numpy
arrays and pandas DataFrames in, dicts and DataFrames out; nothing is printed or written.

Conventions
-----------
* **The resampling unit is the sequence.** Every interval resamples rows of one tracker's
  table, one row per sequence; paired comparisons resample pairs of rows that share a
  sequence. Frames within a sequence are not independent and are never resampled.
* **Bootstraps are scipy's** (:func:`scipy.stats.bootstrap`, BCa by default: second-order
  accurate, and it corrects the bias and skew of the bootstrap distribution that error
  metrics, bounded below by 0 and right-skewed, show). When BCa cannot be computed (scipy
  warns ``DegenerateDataWarning`` and returns NaN) the percentile interval of the same
  resamples is reported instead and ``method`` says so.
* **Determinism.** ``rng`` is a :class:`numpy.random.Generator`, an ``int`` seed or
  ``None`` (the fixed seed :data:`DEFAULT_SEED`). With ``None`` or an ``int`` the same data
  give byte-identical output in every call; a Generator is consumed (two calls with one
  Generator differ, as with any Generator). The table functions draw one base seed from
  ``rng`` and restart every group from it, so a group's interval depends only on its own
  rows (adding a tracker to the sweep does not move the others' intervals).
* **Missing values.** NaN metric values are dropped (a tracker that never produced a
  scoreable frame has no mean error); the number dropped is reported (``n_nan``), ``n``
  counts the values used. Infinite values are an error.
* An interval needs at least 2 values: with ``n == 1`` ``low`` and ``high`` are ``None``
  (NaN in a DataFrame); a constant sample has the interval ``[c, c]``.
"""

import warnings
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd
from scipy import stats

DEFAULT_SEED = 20240917
"""The seed used when ``rng`` is ``None``."""

DEFAULT_RESAMPLES = 9999
"""Bootstrap resamples (and Monte Carlo permutations) when not given."""

EXACT_WILCOXON_MAX_N = 50
"""Largest number of pairs (no ties, no zero differences) for the exact Wilcoxon null."""

PERMUTATION_WILCOXON_MAX_N = 13
"""Largest number of pairs with ties or zeros whose 2**n sign flips are enumerated."""

RANK_BISERIAL = "matched-pairs rank-biserial correlation (Kerby 2014)"

_METHODS = {"bca": "BCa", "percentile": "percentile", "basic": "basic"}


# ---------------------------------------------------------------------------------------------
# helpers


def _generator(rng) -> np.random.Generator:
    if rng is None:
        return np.random.default_rng(DEFAULT_SEED)
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise TypeError(f"rng must be None, an int seed or a numpy Generator, not {type(rng)!r}")


def _base_seed(rng) -> int:
    """One seed for a table function: every group restarts from it."""
    if rng is None:
        return DEFAULT_SEED
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        return int(rng)
    return int(_generator(rng).integers(2**63 - 1))


def _check_level(level: float) -> float:
    level = float(level)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    return level


def _method_name(method: str) -> str:
    try:
        return _METHODS[str(method).lower()]
    except KeyError:
        raise ValueError(f"method must be one of {sorted(_METHODS.values())}, got {method!r}"
                         ) from None


def _vector(values, name: str) -> np.ndarray:
    x = np.asarray(values, dtype=np.float64).ravel()
    if np.isinf(x).any():
        raise ValueError(f"{name} holds infinite values")
    return x


def _float(x) -> float | None:
    return None if x is None else float(x)


def _bootstrap_interval(data: tuple[np.ndarray, ...], statistic: Callable, *, paired: bool,
                        level: float, n_resamples: int, rng: np.random.Generator,
                        method: str, alternative: str = "two-sided"
                        ) -> tuple[float, float, str]:
    """scipy's bootstrap; the percentile interval of the same resamples if BCa degenerates."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        res = stats.bootstrap(data, statistic, n_resamples=n_resamples, vectorized=True,
                              paired=paired, confidence_level=level, method=method,
                              alternative=alternative, rng=rng)
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if np.isnan(low) or np.isnan(high):
        # same resamples (bootstrap_result, n_resamples=0): no further draws from rng
        res = stats.bootstrap(data, statistic, n_resamples=0, vectorized=True, paired=paired,
                              confidence_level=level, method="percentile",
                              alternative=alternative, bootstrap_result=res, rng=rng)
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        method = "percentile (BCa degenerate)"
    return low, high, method


def _mean(x, axis=-1):
    return np.mean(x, axis=axis)


def _mean_difference(a, b, axis=-1):
    return np.mean(a - b, axis=axis)


def _columns(by) -> list[str]:
    return [by] if isinstance(by, str) else list(by)


def _require(df: pd.DataFrame, columns: Sequence[str]) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise KeyError(f"columns not in the table: {missing}")


def _key_tuple(key) -> tuple:
    return key if isinstance(key, tuple) else (key,)


# ---------------------------------------------------------------------------------------------
# one sample


def mean_ci(values, level: float = 0.95, n_resamples: int = DEFAULT_RESAMPLES, rng=None,
            method: str = "BCa") -> dict:
    """Mean of a sample with a bootstrap confidence interval.

    Parameters
    ----------
    values : array_like
        One value per sequence, in the metric's unit (e.g. px for ``contour_error_mean_px``);
        flattened. NaN values are dropped (counted in ``n_nan``); infinite values raise.
    level : float, optional
        Two-sided confidence level, in (0, 1).
    n_resamples : int, optional
        Bootstrap resamples.
    rng : numpy.random.Generator or int or None, optional
        Random source; ``None`` uses :data:`DEFAULT_SEED` (same data, same output).
    method : {"BCa", "percentile", "basic"}, optional
        The interval of :func:`scipy.stats.bootstrap`. If BCa cannot be computed the
        percentile interval of the same resamples is returned and ``method`` says so.

    Returns
    -------
    dict
        ``mean`` (the sample mean, unit of ``values``; ``None`` if ``n == 0``), ``low``,
        ``high`` (interval bounds, same unit; ``None`` if ``n < 2``; ``low == high == c``
        for a constant sample), ``n`` (values used), ``n_nan`` (NaN values dropped),
        ``level``, ``method`` (the interval actually computed).

    Raises
    ------
    ValueError
        On infinite values, a level outside (0, 1) or an unknown method.
    """
    level = _check_level(level)
    method = _method_name(method)
    x = _vector(values, "values")
    nan = np.isnan(x)
    x = x[~nan]
    out = {"mean": None, "low": None, "high": None, "n": int(x.size),
           "n_nan": int(nan.sum()), "level": level, "method": method}
    if x.size == 0:
        return out
    out["mean"] = float(np.mean(x))
    if x.size == 1:
        return out
    if np.all(x == x[0]):
        out["low"] = out["high"] = float(x[0])
        return out
    out["low"], out["high"], out["method"] = _bootstrap_interval(
        (x,), _mean, paired=False, level=level, n_resamples=int(n_resamples),
        rng=_generator(rng), method=method)
    return out


# ---------------------------------------------------------------------------------------------
# two paired samples


def _pairs(a, b) -> tuple[np.ndarray, np.ndarray, int]:
    a, b = _vector(a, "a"), _vector(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"a and b must pair up: {a.size} and {b.size} values")
    keep = ~(np.isnan(a) | np.isnan(b))
    return a[keep], b[keep], int((~keep).sum())


def signed_rank_sums(d) -> tuple[float, float]:
    """W+ and W-: the sums of the ranks of |d| over the positive and negative differences.

    Zero differences are dropped before ranking (Wilcoxon's ``zero_method="wilcox"``); tied
    |d| get their average rank.

    Parameters
    ----------
    d : array_like
        Paired differences a - b (no NaN).

    Returns
    -------
    tuple of float
        (W+, W-), each between 0 and n(n+1)/2 for n non-zero differences.
    """
    d = np.asarray(d, dtype=np.float64).ravel()
    d = d[d != 0]
    ranks = stats.rankdata(np.abs(d), method="average")
    return float(ranks[d > 0].sum()), float(ranks[d < 0].sum())


def rank_biserial(d) -> float | None:
    """Matched-pairs rank-biserial correlation r = (W+ - W-) / (W+ + W-) (Kerby 2014).

    The proportion of the rank sum favouring a - b > 0 minus the proportion favouring
    a - b < 0: +1 when every non-zero difference is positive, -1 when all are negative, 0
    when the two rank sums balance. Zero differences are dropped (as in the test).

    Parameters
    ----------
    d : array_like
        Paired differences a - b (no NaN).

    Returns
    -------
    float or None
        r in [-1, 1]; ``None`` when no difference is non-zero.
    """
    w_plus, w_minus = signed_rank_sums(d)
    total = w_plus + w_minus
    return None if total == 0 else (w_plus - w_minus) / total


def _wilcoxon(d: np.ndarray, rng: np.random.Generator) -> tuple[float, str]:
    nonzero = d[d != 0]
    if nonzero.size == 0:
        return 1.0, "wilcoxon signed-rank (no non-zero difference: p = 1)"
    has_zeros = nonzero.size < d.size
    has_ties = np.unique(np.abs(nonzero)).size < nonzero.size
    if not (has_zeros or has_ties) and d.size <= EXACT_WILCOXON_MAX_N:
        how, name = "exact", "exact null distribution"
    elif d.size <= PERMUTATION_WILCOXON_MAX_N:
        # 2**n <= 8192 < 9999 resamples: scipy enumerates every sign assignment (exact
        # conditional on the ties and zeros)
        how = stats.PermutationMethod(n_resamples=DEFAULT_RESAMPLES, rng=rng)
        name = "all 2**n sign flips enumerated (ties or zeros)"
    else:
        how, name = "asymptotic", "normal approximation, tie-corrected, no continuity correction"
    res = stats.wilcoxon(d, zero_method="wilcox", correction=False, alternative="two-sided",
                         method=how)
    return float(res.pvalue), f"wilcoxon signed-rank ({name})"


def _sign_flip(a: np.ndarray, b: np.ndarray, n_resamples: int,
               rng: np.random.Generator) -> tuple[float, str]:
    d = a - b
    if np.all(d == 0):
        return 1.0, "sign-flip permutation of the mean difference (all differences zero: p = 1)"
    res = stats.permutation_test((a, b), _mean_difference, permutation_type="samples",
                                 vectorized=True, n_resamples=n_resamples,
                                 alternative="two-sided", rng=rng)
    exhaustive = 2 ** a.size <= n_resamples
    how = ("all 2**n sign flips enumerated" if exhaustive
           else f"{n_resamples} random sign flips, p = (k + 1) / (B + 1)")
    return float(res.pvalue), f"sign-flip permutation of the mean difference ({how})"


def paired_comparison(a, b, method: str = "wilcoxon", level: float = 0.95, rng=None, *,
                      n_resamples: int = DEFAULT_RESAMPLES, ci_method: str = "BCa") -> dict:
    """Compare two trackers on the same sequences: difference, interval, p-value, effect size.

    ``a[i]`` and ``b[i]`` are the metric of trackers A and B on sequence i (same unit). Pairs
    with a NaN on either side are dropped (counted in ``n_nan``).

    The interval is the bootstrap interval of the mean difference mean(a - b) with paired
    resampling (:func:`scipy.stats.bootstrap`, ``paired=True``: a resample draws sequences,
    both trackers' values of a drawn sequence come together).

    ``method="wilcoxon"``: two-sided Wilcoxon signed-rank test of d = a - b
    (:func:`scipy.stats.wilcoxon`). Zero differences are dropped before ranking
    (``zero_method="wilcox"``, Wilcoxon's original rule and R's ``wilcox.test``); tied |d|
    get average ranks. The null distribution is chosen here rather than by scipy's
    ``"auto"`` (which changed between scipy releases):

    * no zero differences and no ties, n <= :data:`EXACT_WILCOXON_MAX_N` (50): the exact
      distribution of W+ (``method="exact"``);
    * zeros or ties and n <= :data:`PERMUTATION_WILCOXON_MAX_N` (13): all 2**n sign
      assignments enumerated (:class:`scipy.stats.PermutationMethod`; exact, conditional
      on the ties);
    * otherwise the normal approximation with the tie correction of the variance and no
      continuity correction (``method="asymptotic"``, ``correction=False``).

    ``method="bootstrap"``: the p-value of a paired sign-flip permutation test of the mean
    difference (:func:`scipy.stats.permutation_test`, ``permutation_type="samples"``: under
    H0 the labels A and B are exchangeable within a sequence, so each d_i keeps or flips its
    sign). It was preferred to a bootstrap of the mean difference centred at zero because it
    is exact at the small n of a sweep (every 2**n flip is enumerated when 2**n <=
    ``n_resamples``, i.e. n <= 13 by default) while the centred bootstrap is anti-
    conservative there. With more pairs it draws ``n_resamples`` random flips.

    The effect size of both methods is the matched-pairs rank-biserial correlation
    r = (W+ - W-) / (W+ + W-) (Kerby 2014; zeros dropped): r > 0 when A's values tend to be
    larger. When every difference is zero p = 1 and r = 0.

    Parameters
    ----------
    a, b : array_like
        The two trackers' values, one per sequence, same order and length, metric unit.
    method : {"wilcoxon", "bootstrap"}, optional
        The test.
    level : float, optional
        Two-sided confidence level of the interval of the mean difference.
    rng : numpy.random.Generator or int or None, optional
        Random source (interval, then permutations); ``None``: :data:`DEFAULT_SEED`.
    n_resamples : int, optional
        Bootstrap resamples of the interval and permutations of ``method="bootstrap"``.
    ci_method : {"BCa", "percentile", "basic"}, optional
        The interval (see :func:`mean_ci`).

    Returns
    -------
    dict
        ``n`` (pairs used), ``n_nan`` (pairs dropped), ``n_zero`` (zero differences),
        ``mean_diff``, ``median_diff`` (of a - b, metric unit), ``low``, ``high`` (interval of
        the mean difference; ``None`` if n < 2), ``level``, ``ci_method``, ``method``,
        ``test`` (the test and its null distribution, in words), ``p_value`` (two-sided),
        ``w_plus``, ``w_minus`` (signed-rank sums), ``effect_size`` (r, or ``None`` if
        n == 0), ``effect_size_name``. With n == 0 every value is ``None``.
    """
    if method not in ("wilcoxon", "bootstrap"):
        raise ValueError(f"method must be 'wilcoxon' or 'bootstrap', got {method!r}")
    level = _check_level(level)
    ci_method = _method_name(ci_method)
    a, b, n_nan = _pairs(a, b)
    d = a - b
    out = {"n": int(d.size), "n_nan": n_nan, "n_zero": int((d == 0).sum()),
           "mean_diff": None, "median_diff": None, "low": None, "high": None,
           "level": level, "ci_method": ci_method, "method": method, "test": None,
           "p_value": None, "w_plus": None, "w_minus": None, "effect_size": None,
           "effect_size_name": RANK_BISERIAL}
    if d.size == 0:
        return out
    gen = _generator(rng)
    out["mean_diff"] = float(np.mean(d))
    out["median_diff"] = float(np.median(d))
    if d.size >= 2 and np.all(d == d[0]):
        out["low"] = out["high"] = float(d[0])
    elif d.size >= 2:
        out["low"], out["high"], out["ci_method"] = _bootstrap_interval(
            (a, b), _mean_difference, paired=True, level=level,
            n_resamples=int(n_resamples), rng=gen, method=ci_method)
    if method == "wilcoxon":
        out["p_value"], out["test"] = _wilcoxon(d, gen)
    else:
        out["p_value"], out["test"] = _sign_flip(a, b, int(n_resamples), gen)
    out["w_plus"], out["w_minus"] = signed_rank_sums(d)
    r = rank_biserial(d)
    out["effect_size"] = 0.0 if r is None else float(r)
    return out


def not_worse(a, b, margin: float, metric_direction: str, level: float = 0.95, rng=None, *,
              n_resamples: int = DEFAULT_RESAMPLES, ci_method: str = "BCa") -> dict:
    """One-sided gate: is tracker A not worse than tracker B by more than ``margin``?

    With d = a - b per sequence (pairs with a NaN dropped) and the one-sided paired bootstrap
    bound of mean(d) at ``level`` (:func:`scipy.stats.bootstrap`, ``paired=True``,
    ``alternative="less"`` or ``"greater"``; a one-sided 95 % bound is the end of a
    two-sided 90 % interval):

    * ``metric_direction="lower"`` (lower is better: errors in px, failures per 100
      frames): A passes when the upper bound of mean(a - b) is <= ``margin``;
    * ``metric_direction="higher"`` (higher is better: precision at 2 px): A passes when
      the lower bound of mean(a - b) is >= ``-margin``.

    So A passes only when the data show, at the confidence level, that A is at most
    ``margin`` worse on average; fewer than 2 pairs never pass (no bound).

    Parameters
    ----------
    a, b : array_like
        The metric of trackers A and B on the same sequences, same order, metric unit.
    margin : float
        Tolerated average degradation, >= 0, in the metric's unit.
    metric_direction : {"lower", "higher"}
        Which direction of the metric is better.
    level : float, optional
        One-sided confidence level of the bound.
    rng : numpy.random.Generator or int or None, optional
        Random source; ``None``: :data:`DEFAULT_SEED`.
    n_resamples : int, optional
        Bootstrap resamples.
    ci_method : {"BCa", "percentile", "basic"}, optional
        The bootstrap interval.

    Returns
    -------
    dict
        ``passed`` (bool), ``bound`` (the one-sided bound of mean(a - b), metric unit, or
        ``None``), ``side`` ("upper" or "lower"), ``margin``, ``metric_direction``,
        ``mean_diff``, ``n``, ``n_nan``, ``level``, ``method``, ``rule`` (in words).
    """
    if metric_direction not in ("lower", "higher"):
        raise ValueError(f"metric_direction must be 'lower' or 'higher', got "
                         f"{metric_direction!r}")
    margin = float(margin)
    if not margin >= 0.0 or np.isinf(margin):
        raise ValueError(f"margin must be finite and >= 0, got {margin}")
    level = _check_level(level)
    ci_method = _method_name(ci_method)
    a, b, n_nan = _pairs(a, b)
    d = a - b
    lower_better = metric_direction == "lower"
    side = "upper" if lower_better else "lower"
    rule = (f"{side} one-sided {level:g} bound of mean(a - b) "
            + (f"<= {margin:g}" if lower_better else f">= {-margin:g}"))
    out = {"passed": False, "bound": None, "side": side, "margin": margin,
           "metric_direction": metric_direction,
           "mean_diff": float(np.mean(d)) if d.size else None, "n": int(d.size),
           "n_nan": n_nan, "level": level, "method": ci_method, "rule": rule}
    if d.size < 2:
        return out
    if np.all(d == d[0]):
        bound = float(d[0])
    else:
        low, high, out["method"] = _bootstrap_interval(
            (a, b), _mean_difference, paired=True, level=level,
            n_resamples=int(n_resamples), rng=_generator(rng), method=ci_method,
            alternative="less" if lower_better else "greater")
        bound = high if lower_better else low
    out["bound"] = bound
    out["passed"] = bool(bound <= margin if lower_better else bound >= -margin)
    return out


# ---------------------------------------------------------------------------------------------
# tables


def group_summary(df: pd.DataFrame, metric: str, by, level: float = 0.95,
                  n_resamples: int = DEFAULT_RESAMPLES, rng=None,
                  method: str = "BCa") -> pd.DataFrame:
    """Mean of a metric per group with a bootstrap interval over the group's rows.

    Each row is one sequence (of one tracker), so grouping by the tracker and axis columns
    resamples sequences. NaN metric values are dropped (counted in ``n_nan``); NaN group
    keys form groups of their own. Every group restarts from the same base seed (see the
    module's notes on determinism).

    Parameters
    ----------
    df : pandas.DataFrame
        The sweep's table.
    metric : str
        The metric column (its unit carries over to ``mean``, ``low``, ``high``).
    by : str or sequence of str
        Group columns, e.g. ``["tracker", "occluder.coverage"]``.
    level, n_resamples, rng, method
        As in :func:`mean_ci`.

    Returns
    -------
    pandas.DataFrame
        One row per group, sorted by the group keys: the ``by`` columns, then ``n``,
        ``n_nan``, ``mean``, ``low``, ``high`` (NaN where undefined).
    """
    by = _columns(by)
    _require(df, [*by, metric])
    seed = _base_seed(rng)
    rows = []
    for key, part in df.groupby(by, sort=True, dropna=False):
        res = mean_ci(part[metric].to_numpy(dtype=np.float64), level=level,
                      n_resamples=n_resamples, rng=np.random.default_rng(seed), method=method)
        rows.append((*_key_tuple(key), res["n"], res["n_nan"], _nan(res["mean"]),
                     _nan(res["low"]), _nan(res["high"])))
    return pd.DataFrame(rows, columns=[*by, "n", "n_nan", "mean", "low", "high"])


def _nan(x) -> float:
    return np.nan if x is None else float(x)


def _failure_rate(failures, frames, axis=-1):
    return 100.0 * np.sum(failures, axis=axis) / np.sum(frames, axis=axis)


def robustness_curve(df: pd.DataFrame, axis: str, tracker_col: str = "tracker",
                     failures: str = "failures", frames: str = "frames", level: float = 0.95,
                     n_resamples: int = DEFAULT_RESAMPLES, rng=None,
                     method: str = "BCa") -> pd.DataFrame:
    """Failures per 100 frames against an axis, per tracker, with a bootstrap band.

    The rate of a (tracker, axis value) cell is the ratio of sums over its sequences,
    100 * sum(failures) / sum(frames), not the mean of the per-sequence rates: sequences
    differ in length, and the pooled ratio weighs every frame equally (it is the maximum-
    likelihood estimate of a Poisson failure rate with the frames as exposure) while the mean
    of ratios gives a 20-frame sequence the weight of a 2000-frame one and is the noisier
    estimate. The interval resamples sequences (pairs of failures and frames, ``paired``)
    and recomputes the ratio of sums in each resample.

    Rows with a NaN in either column or with no frames are dropped. A cell where every
    sequence has the same rate (e.g. no failure at all) gets the interval [rate, rate]:
    the bootstrap cannot see beyond the data, so read a 0 with its ``frames`` (with no
    failure in N frames, 300 / N per 100 frames is the one-sided 95 % Poisson bound).

    Parameters
    ----------
    df : pandas.DataFrame
        The sweep's table, one row per (sequence, tracker).
    axis : str
        The axis column (e.g. ``"occluder.coverage"``).
    tracker_col, failures, frames : str, optional
        Column names: the tracker, the failure count, the number of frames.
    level, n_resamples, rng, method
        As in :func:`mean_ci`.

    Returns
    -------
    pandas.DataFrame
        One row per (tracker, axis value), sorted: ``tracker_col``, ``axis``, ``n``
        (sequences), ``failures`` (count), ``frames`` (count), ``failures_per_100_frames``,
        ``low``, ``high`` (per 100 frames; NaN if n < 2 or, for the rate, n == 0).
    """
    _require(df, [tracker_col, axis, failures, frames])
    seed = _base_seed(rng)
    level = _check_level(level)
    method = _method_name(method)
    rows = []
    for (tracker, value), part in df.groupby([tracker_col, axis], sort=True, dropna=False):
        f = part[failures].to_numpy(dtype=np.float64)
        n = part[frames].to_numpy(dtype=np.float64)
        if np.isinf(f).any() or np.isinf(n).any():
            raise ValueError(f"infinite {failures} or {frames} for {tracker} at {value}")
        keep = ~(np.isnan(f) | np.isnan(n)) & (n > 0)
        f, n = f[keep], n[keep]
        rate = low = high = np.nan
        if f.size:
            rate = float(_failure_rate(f, n))
        per_sequence = f / n if f.size else f
        if f.size >= 2 and np.all(per_sequence == per_sequence[0]):
            low = high = rate
        elif f.size >= 2:
            low, high, _ = _bootstrap_interval(
                (f, n), _failure_rate, paired=True, level=level,
                n_resamples=int(n_resamples), rng=np.random.default_rng(seed), method=method)
        rows.append((tracker, value, int(f.size), float(f.sum()), float(n.sum()), rate,
                     low, high))
    return pd.DataFrame(rows, columns=[tracker_col, axis, "n", "failures", "frames",
                                       "failures_per_100_frames", "low", "high"])


def attribute_breakdown(df: pd.DataFrame, metric: str, attributes,
                        tracker_col: str = "tracker") -> pd.DataFrame:
    """Mean metric per attribute value and tracker, as POT and PlanarTrack tabulate.

    Those benchmarks report one score per tracker for each challenge attribute (occlusion,
    motion blur, scale change, ...). Here every attribute is a column of the table (an axis
    such as ``occluder.coverage``, or a 0/1 flag) and each of its values gets a row.

    Parameters
    ----------
    df : pandas.DataFrame
        The sweep's table.
    metric : str
        The metric column (its unit is the unit of the cells).
    attributes : str or sequence of str
        Attribute columns.
    tracker_col : str, optional
        The tracker column.

    Returns
    -------
    pandas.DataFrame
        Index (``attribute``, ``value``), one column per tracker (sorted), cells the mean of
        ``metric`` over the rows with that value (NaN values skipped; NaN when the tracker has
        no row there). Rows are in the order of ``attributes``, values sorted within each.
    """
    attributes = _columns(attributes)
    _require(df, [*attributes, metric, tracker_col])
    trackers = sorted(df[tracker_col].dropna().unique())
    parts = []
    for attribute in attributes:
        means = df.groupby([attribute, tracker_col], sort=True)[metric].mean()
        wide = means.unstack(tracker_col).reindex(columns=trackers)
        wide.index = pd.MultiIndex.from_arrays(
            [[attribute] * len(wide), wide.index.astype(object)], names=["attribute", "value"])
        parts.append(wide)
    out = pd.concat(parts) if parts else pd.DataFrame(columns=trackers)
    out.columns.name = tracker_col
    return out


def heatmap_table(df: pd.DataFrame, metric: str, x_axis: str, y_axis: str, tracker,
                  tracker_col: str = "tracker") -> pd.DataFrame:
    """Mean metric of one tracker over a grid of two axes.

    Parameters
    ----------
    df : pandas.DataFrame
        The sweep's table.
    metric : str
        The metric column (its unit is the unit of the cells).
    x_axis, y_axis : str
        The axis columns of the columns and of the rows.
    tracker : object
        The tracker whose rows are used.
    tracker_col : str, optional
        The tracker column.

    Returns
    -------
    pandas.DataFrame
        Rows: the values of ``y_axis`` (ascending, index named ``y_axis``); columns: the
        values of ``x_axis`` (ascending, named ``x_axis``); cells: the mean of ``metric``
        over the tracker's rows in that cell (NaN values skipped; NaN for an empty cell).
    """
    _require(df, [metric, x_axis, y_axis, tracker_col])
    part = df[df[tracker_col] == tracker]
    table = part.groupby([y_axis, x_axis], sort=True)[metric].mean().unstack(x_axis)
    table = table.reindex(index=sorted(part[y_axis].dropna().unique()),
                          columns=sorted(part[x_axis].dropna().unique()))
    table.index.name, table.columns.name = y_axis, x_axis
    return table
