"""Tracking metrics against exact ground truth (pure numerics; units in the names).

Metric spec version :data:`METRIC_SPEC_VERSION`; every summary value carries its
unit in :data:`UNITS`.
"""

import itertools

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import chi2

METRIC_SPEC_VERSION = "1.0"
PRECISION_PX = (1.0, 2.0, 5.0, 15.0)
OCCLUSION_BINS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 1.0001)

UNITS = {
    "frames": "frames", "scored_frames": "frames",
    "contour_error_mean_px": "px", "contour_error_median_px": "px",
    "contour_error_p95_px": "px",
    "corner_rms_mean_px": "px", "corner_mean_mean_px": "px",
    "homography_error_mean_px": "px",
    **{f"precision_at_{int(t)}px": "fraction of scored frames" for t in PRECISION_PX},
    "failures": "count", "failures_per_100_frames": "per 100 frames",
    "s_x_error_mean": "m", "s_y_error_mean": "m", "s_a_error_mean": "m",
    "thetau_error_mean_deg": "deg",
    "loss_detection_precision": "fraction", "loss_detection_recall": "fraction",
    "nis_mean_per_dof": "1", "nis_in_95_bounds": "fraction of updates",
    "nees_mean_per_dof": "1", "nees_in_95_bounds": "fraction of frames",
    "recovery_frames_mean": "frames",
    "time_median_ms": "ms", "time_p95_ms": "ms", "fps": "frames/s",
    "realtime_dropped_frames": "frames", "realtime_dropped_fraction": "fraction",
}


def alignment_error(contour, truth_uv, flags, symmetric=False):
    """Mean distance (px) of each visible tracked sample to the true position of the same
    sample (``flags == 0``: visible); with ``symmetric`` (a disc, whose images do not show
    which point of its rim is which: the homographies that map a conic onto itself are a
    3-parameter family), to the true curve instead, hidden parts included (a sample that
    slid along the rim behind an occluder is still on it; :func:`contour_to_curve_error`).

    Returns inf without a usable contour (None, of another shape, not finite) or with
    fewer than 2 visible samples (the replay protocol counts that as a failure)."""
    vis = np.asarray(flags) == 0
    if contour is None or np.shape(contour) != np.shape(truth_uv) \
            or not np.all(np.isfinite(contour)) or vis.sum() < 2:
        return np.inf
    contour = np.asarray(contour, dtype=np.float64)
    truth_uv = np.asarray(truth_uv, dtype=np.float64)
    if symmetric:  # the whole true curve: a sample may slide along it behind an occluder
        return contour_to_curve_error(contour[vis], truth_uv)
    return float(np.mean(np.linalg.norm(contour[vis] - truth_uv[vis], axis=1)))


def contour_to_curve_error(points, curve, flags=None):
    """Mean distance (px) from ``points`` (M, 2) to the closed polyline ``curve`` (N, 2).

    Only segments between two visible curve samples count when ``flags`` (N,) is
    given (0 = visible): the distance is to the visible true contour.
    """
    curve = np.asarray(curve, dtype=np.float64)
    a, b = curve, np.roll(curve, -1, axis=0)
    ok = np.ones(len(curve), bool) if flags is None else (flags == 0) & (np.roll(flags, -1) == 0)
    if ok.sum() == 0:
        return np.nan
    a, b = a[ok], b[ok]
    mid = 0.5 * (a + b)
    tree = cKDTree(mid)
    k = min(4, len(mid))
    _, idx = tree.query(points, k=k)
    idx = np.atleast_2d(idx.reshape(len(points), k))
    pa, pb = a[idx], b[idx]  # (M, k, 2)
    d = pb - pa
    t = np.clip(np.einsum("mkj,mkj->mk", points[:, None] - pa, d)
                / np.maximum(np.einsum("mkj,mkj->mk", d, d), 1e-12), 0.0, 1.0)
    closest = pa + t[..., None] * d
    dist = np.linalg.norm(points[:, None] - closest, axis=2).min(axis=1)
    return float(dist.mean())


def corner_errors(corners_est, corners_true):
    """(RMS, mean) distance in px of estimated to true corners, both (4, 2)."""
    d = np.linalg.norm(np.asarray(corners_est) - np.asarray(corners_true), axis=1)
    return float(np.sqrt(np.mean(d**2))), float(d.mean())


def precision_curve(errors_px, thresholds=PRECISION_PX):
    """Fraction of frames with error <= each threshold (NaN errors count as misses)."""
    e = np.asarray(errors_px, dtype=np.float64)
    if len(e) == 0:
        return {t: np.nan for t in thresholds}
    return {t: float(np.mean(np.nan_to_num(e, nan=np.inf) <= t)) for t in thresholds}


def chi2_fraction_inside(values, dofs, level=0.95):
    """Fraction of ``values`` inside the two-sided ``level`` chi^2 interval of their dof."""
    v, d = np.asarray(values, float), np.asarray(dofs, float)
    ok = np.isfinite(v) & (d > 0)
    if not ok.any():
        return np.nan
    lo = chi2.ppf((1 - level) / 2, d[ok])
    hi = chi2.ppf(1 - (1 - level) / 2, d[ok])
    return float(np.mean((v[ok] >= lo) & (v[ok] <= hi)))


def binned_by_occlusion(errors, occluded, failures, bins=OCCLUSION_BINS):
    """Mean error (px) and failure rate per occlusion-fraction bin: list of dicts."""
    e, o, f = (np.asarray(x) for x in (errors, occluded, failures))
    out = []
    for lo, hi in itertools.pairwise(bins):
        m = (o >= lo) & (o < hi)
        fin = m & np.isfinite(e)
        out.append({"occluded_from": lo, "occluded_to": min(hi, 1.0), "frames": int(m.sum()),
                    "contour_error_mean_px": float(np.mean(e[fin])) if fin.any() else None,
                    "failure_rate": float(np.mean(f[m])) if m.any() else None})
    return out


def recovery_frames(occluded, errors, occluded_above=0.2, recovered_px=2.0):
    """Frames from the end of each occlusion episode until the error is back under
    ``recovered_px`` (list; an episode never recovered counts its remaining frames)."""
    o = np.asarray(occluded) > occluded_above
    e = np.nan_to_num(np.asarray(errors, float), nan=np.inf)
    out, k = [], 0
    while k < len(o):
        if o[k]:
            while k < len(o) and o[k]:
                k += 1
            j = k
            while j < len(e) and e[j] > recovered_px:
                j += 1
            if k < len(o):
                out.append(j - k)
        k += 1
    return out


def realtime_drops(step_ms, fps):
    """Frames dropped when the tracker runs live at ``fps``: frames arrive every
    ``1/fps`` s; a frame that arrives while the tracker is busy is dropped (the tracker
    then takes the newest frame). Simulated from the measured step times (ms)."""
    period = 1000.0 / fps
    busy_until, dropped = 0.0, 0
    for k, ms in enumerate(step_ms):
        arrival = k * period
        if arrival < busy_until:
            dropped += 1
            continue
        busy_until = arrival + float(ms)
    return dropped


def loss_detection(reported_lost, truly_failed):
    """(precision, recall) of the tracker's own "lost" flag against the truth."""
    r, t = np.asarray(reported_lost, bool), np.asarray(truly_failed, bool)
    tp = np.sum(r & t)
    precision = float(tp / r.sum()) if r.sum() else np.nan
    recall = float(tp / t.sum()) if t.sum() else np.nan
    return precision, recall
