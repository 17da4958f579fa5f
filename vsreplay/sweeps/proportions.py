"""Success rates of trials: exact and score intervals, and McNemar's exact paired test."""

import math

import numpy as np
from scipy import stats as _st

__all__ = ["clopper_pearson", "mcnemar_exact", "paired_difference_lower_bound", "success_rate",
           "wilson"]


def _check(k, n, level):
    if not (isinstance(n, int | np.integer) and n >= 0):
        raise ValueError(f"trials: expected an integer >= 0, found {n!r}")
    if not (isinstance(k, int | np.integer) and 0 <= k <= n):
        raise ValueError(f"successes: expected an integer in [0, {n}], found {k!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: expected a value in (0, 1), found {level!r}")


def clopper_pearson(k, n, level=0.95):
    """Exact (Clopper-Pearson) interval of a success probability from ``k`` successes in
    ``n`` trials: ``(low, high)``, each the beta quantile that makes the binomial tail
    equal ``(1 - level) / 2``; ``(0, 1)`` for ``n = 0``.

    Parameters
    ----------
    k, n : int
        Successes and trials, ``0 <= k <= n``.
    level : float
        Coverage, in (0, 1).

    Returns
    -------
    tuple of float
        Bounds of the probability (a fraction, not %).
    """
    _check(k, n, level)
    if n == 0:
        return 0.0, 1.0
    alpha = 1.0 - level
    low = 0.0 if k == 0 else float(_st.beta.ppf(alpha / 2, k, n - k + 1))
    high = 1.0 if k == n else float(_st.beta.ppf(1 - alpha / 2, k + 1, n - k))
    return low, high


def wilson(k, n, level=0.95):
    """Wilson's score interval of a success probability (``(low, high)``, fractions;
    ``(0, 1)`` for ``n = 0``): shorter than the exact one, with coverage near ``level``
    on average rather than at least ``level``."""
    _check(k, n, level)
    if n == 0:
        return 0.0, 1.0
    z = float(_st.norm.ppf(0.5 + level / 2))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def success_rate(success, level=0.95, method="clopper-pearson"):
    """The success rate of boolean trials and its interval.

    Parameters
    ----------
    success : array_like of bool, shape (N,)
    level : float
    method : {"clopper-pearson", "wilson"}

    Returns
    -------
    dict
        ``n``, ``successes``, ``rate`` (fraction; None when ``n = 0``), ``low``,
        ``high``, ``method``, ``level``.
    """
    s = np.asarray(success)
    if s.ndim != 1 or (s.size and s.dtype != bool):
        raise ValueError(f"success: expected a 1-D array of booleans, found {s.dtype} of "
                         f"shape {s.shape}")
    k, n = int(s.sum()), int(s.size)
    interval = {"clopper-pearson": clopper_pearson, "wilson": wilson}.get(method)
    if interval is None:
        raise ValueError(f"method: expected 'clopper-pearson' or 'wilson', found {method!r}")
    low, high = interval(k, n, level)
    return {"n": n, "successes": k, "rate": k / n if n else None, "low": low, "high": high,
            "method": method, "level": level}


def mcnemar_exact(a, b):
    """McNemar's exact test of two laws' successes on the same trials.

    Parameters
    ----------
    a, b : array_like of bool, shape (N,)
        Each law's success on trial i (the same initial pose for both).

    Returns
    -------
    dict
        ``n`` (trials), ``a_only`` and ``b_only`` (the discordant pairs), ``p`` (two-sided:
        twice the smaller binomial tail of ``a_only`` in ``a_only + b_only`` trials at 1/2,
        capped at 1; 1 without discordant pairs).
    """
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.ndim != 1 or (a.size and (a.dtype != bool or b.dtype != bool)):
        raise ValueError(f"a, b: expected two 1-D boolean arrays of one length, found "
                         f"{a.dtype} {a.shape} and {b.dtype} {b.shape}")
    a_only, b_only = int(np.sum(a & ~b)), int(np.sum(~a & b))
    m = a_only + b_only
    p = 1.0 if m == 0 else min(1.0, 2.0 * float(_st.binom.cdf(min(a_only, b_only), m, 0.5)))
    return {"n": int(a.size), "a_only": a_only, "b_only": b_only, "p": p}


def paired_difference_lower_bound(a, b, level=0.95):
    """One-sided lower bound of ``P(a) - P(b)`` from paired successes, conditional on the
    discordant pairs: with ``m = a_only + b_only`` of ``n`` pairs, ``a_only`` is binomial in
    ``m`` with probability ``π`` and ``P(a) - P(b) = (2π - 1) m / n``; the bound puts
    ``π`` at its exact one-sided (Clopper-Pearson) lower bound at ``level``.

    Parameters
    ----------
    a, b : array_like of bool, shape (N,)
        Each law's success on trial i (the same initial pose for both).
    level : float

    Returns
    -------
    dict
        ``n``, ``a_only``, ``b_only``, ``difference`` (``(a_only - b_only) / n``, a
        fraction; None for ``n = 0``) and ``bound`` (None for ``n = 0``; 0 without
        discordant pairs).
    """
    test = mcnemar_exact(a, b)
    n, ka, kb = test["n"], test["a_only"], test["b_only"]
    if n == 0:
        return {"n": 0, "a_only": 0, "b_only": 0, "difference": None, "bound": None}
    m = ka + kb
    low = 0.0 if ka == 0 else float(_st.beta.ppf(1.0 - level, ka, m - ka + 1))
    bound = 0.0 if m == 0 else (2.0 * low - 1.0) * m / n
    return {"n": n, "a_only": ka, "b_only": kb, "difference": (ka - kb) / n, "bound": bound}
