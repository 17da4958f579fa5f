"""The edge search of :mod:`vsreplay.replay.edges` as vectorised NumPy/SciPy: the
reference its compiled kernel is tested against.

Independent where it matters: lines are sampled with ``scipy.ndimage.map_coordinates``
(order 1, border ``nearest``) and filtered with ``scipy.ndimage.correlate1d``; the
candidate rule and the centroid are written over whole arrays, not per line.
"""

import numpy as np
from scipy import ndimage

from vsreplay.replay.edges import dog_kernel


def sample_lines(gray, points, normals, offsets):
    """Profiles (N, M) and on-image flags (N, M) along the lines."""
    mx = points[:, 0:1] + offsets[None, :] * normals[:, 0:1]
    my = points[:, 1:2] + offsets[None, :] * normals[:, 1:2]
    prof = ndimage.map_coordinates(gray.astype(np.float64), [my.ravel(), mx.ravel()],
                                   order=1, mode="nearest").reshape(mx.shape)
    h, w = gray.shape
    inside = (mx >= 1) & (mx <= w - 2) & (my >= 1) & (my <= h - 2)
    return prof, inside


def _ncc_at(prof, templates, r, c):
    L = templates.shape[1]
    h = L // 2
    ok = (c - h >= 0) & (c + h < prof.shape[1])
    out = np.zeros(len(r))
    win = np.lib.stride_tricks.sliding_window_view(prof, L, axis=1)[r[ok], c[ok] - h]
    a = win - win.mean(axis=1, keepdims=True)
    b = templates[r[ok]] - templates[r[ok]].mean(axis=1, keepdims=True)
    den = np.sqrt(np.sum(a * a, axis=1) * np.sum(b * b, axis=1))
    out[ok] = np.sum(a * b, axis=1) / np.maximum(den, 1e-6)
    return out


def _log_ratio_at(prof, r, c, w):
    M = prof.shape[1]
    cs = np.concatenate([np.zeros((prof.shape[0], 1)), np.cumsum(prof, axis=1)], axis=1)
    lo_a, lo_b = np.clip(c - w, 0, M), np.clip(c, 0, M)
    hi_a, hi_b = np.clip(c + 1, 0, M), np.clip(c + 1 + w, 0, M)
    before = (cs[r, lo_b] - cs[r, lo_a]) / np.maximum(lo_b - lo_a, 1)
    beyond = (cs[r, hi_b] - cs[r, hi_a]) / np.maximum(hi_b - hi_a, 1)
    return np.log((beyond + 1.0) / (before + 1.0))


def _centroid(p, t, j, step, sigma, iterations=3):
    rows = np.arange(len(p))
    jj = np.clip(j, 1, len(t) - 2)
    a, b, c = p[rows, jj - 1], p[rows, jj], p[rows, jj + 1]
    den = a - 2 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(den < 0, 0.5 * (a - c) / den, 0.0)
    t0 = t[jj] + step * np.clip(frac, -0.5, 0.5)
    radius = 2.5 * sigma
    # the window is fixed around the chosen peak: ceil(radius / step) + 2 samples each
    # side, whatever the iterations do (an edge stays the candidate that was chosen)
    reach = int(np.ceil(radius / step)) + 2
    idx = np.arange(len(t))[None, :]
    near = np.abs(idx - jj[:, None]) <= reach
    pos = np.clip(p, 0.0, None) * near
    for _ in range(iterations):
        w = np.clip((radius - np.abs(t[None, :] - t0[:, None])) / step + 0.5, 0.0, 1.0)
        total = np.sum(pos * w, axis=1)
        t0 = np.where(total > 0, np.sum(pos * w * t, axis=1) / np.maximum(total, 1e-12), t0)
    return t0


def search(es, gray, points, normals, half_length, polarity=None, sigma_prior=None,
           templates=None, log_ratios=None):
    """What ``es.search`` (an :class:`~vsreplay.replay.edges.EdgeSearch`) returns."""
    n = len(points)
    half = np.broadcast_to(np.asarray(half_length, dtype=np.float64), (n,))
    t = es.offsets(float(half.max()) + (es.profile_half_px if templates is not None else 0.0))
    prof, inside = sample_lines(gray, points, normals, t)
    g = ndimage.correlate1d(prof, dog_kernel(es.sigma, es.step), axis=1, mode="nearest")
    p = np.abs(g) if polarity is None else g * polarity[:, None]
    peak = np.zeros_like(p, dtype=bool)
    peak[:, 1:-1] = (p[:, 1:-1] > p[:, :-2]) & (p[:, 1:-1] >= p[:, 2:])
    peak &= (p > es.threshold) & inside & (np.abs(t)[None, :] <= half[:, None])
    r, c = np.nonzero(peak)
    score_k = p[r, c]
    if sigma_prior is not None:
        s = np.broadcast_to(np.asarray(sigma_prior, dtype=np.float64), (n,))
        score_k = score_k * np.exp(-0.5 * (t[c] / s[r]) ** 2)
    if templates is not None:
        score_k = score_k * np.clip(_ncc_at(prof, templates, r, c), 0.0, None) ** 4
    if log_ratios is not None:
        w = max(1, round(es.side_px / es.step))
        score_k = score_k * np.exp(-0.5 * ((_log_ratio_at(prof, r, c, w) - log_ratios[r])
                                           / es.ratio_sigma) ** 2)
    score = np.zeros(p.shape)
    score[r, c] = score_k
    j = np.argmax(score, axis=1)
    rows = np.arange(n)
    found = score[rows, j] > 0
    offset = np.where(found, _centroid(p, t, j, es.step, es.sigma), np.nan)
    return offset, np.where(found, p[rows, j], 0.0)
