"""Evaluate a run against the truth: per-frame errors, summaries with units, stage timings."""

import numpy as np
import pandas as pd

from vsreplay.dataset.reader import release_pages
from vsreplay.features import normalized_area, normalized_features
from vsreplay.geometry.homography import apply_homography, decompose_homography
from vsreplay.replay import metrics
from vsreplay.replay.truth import RELEASE_EVERY, homography_to_truth, rotation_symmetric


def _G(row):
    return np.array([[row[f"H_{i}{j}"] for j in range(3)] for i in range(3)])


def true_corners(row):
    """The four corners (4, 2) px of a truth row (or the reference's truth), or None."""
    if "corner0_u" not in row:
        return None
    return np.array([[row[f"corner{i}_u"], row[f"corner{i}_v"]] for i in range(4)])


class _FeatureTruth:
    """Features of the truth, and of a tracker's contour and homography (seed paper III)."""

    def __init__(self, ds):
        self.cam = ds.camera
        ref_uv = ds.reference_contour()
        self.ref_uv = ref_uv
        self.area_desired = normalized_area(ref_uv, self.cam)
        self.depth_desired = float(ds.manifest["reference"]["truth"]["obj2cam_23"])
        self.ref_points = ref_uv[:: max(1, len(ref_uv) // 16)]

    def moments(self, contour):
        f = normalized_features(contour, self.cam, self.area_desired, self.depth_desired)
        return np.asarray(f.s)

    def thetau(self, G):
        d = decompose_homography(G, self.cam, self.ref_points)
        return np.asarray(d.current2desired_thetau)


def frame_table(ds, rows, contours):
    """Per-frame metrics of one run.

    Columns: frame, event (init/track/skip), status (tracker's), failure, scored (a
    tracked frame that did not fail), contour_error_px (to the visible true contour),
    alignment_error_px (sample-to-sample), corner_rms_px, corner_mean_px,
    homography_error_px (all contour samples mapped through the estimated reference ->
    current homography, hidden ones too), s_x/s_y/s_a errors (m), thetau_error_deg,
    occluded_fraction, inview_fraction, nis, dof, nees, nees_dof, and the timings
    ``t_<stage>`` (ms) and ``step_ms``.
    """
    truth = ds.truth()
    uv, flags = ds.contours()
    ref_uv = ds.reference_contour()
    feats = _FeatureTruth(ds) if ds.manifest["target"]["planar"] else None
    symmetric = rotation_symmetric(ds)
    out = []
    for r in rows:
        k = r["frame"]
        if k % RELEASE_EVERY == RELEASE_EVERY - 1:
            release_pages(uv, flags, contours)
        t = truth.iloc[k].to_dict()
        rec = {key: v for key, v in r.items() if key not in ("H",)}
        rec["occluded_fraction"] = t.get("occluded_fraction", np.nan)
        rec["inview_fraction"] = t.get("inview_fraction", np.nan)
        rec["scored"] = r["event"] == "track" and not r["failure"]
        c = contours[k]
        if r["event"] != "skip" and np.all(np.isfinite(c)):
            vis = flags[k] == 0
            # (a disc's samples slide along its rim, behind an occluder too: to all of it)
            rec["contour_error_px"] = metrics.contour_to_curve_error(
                c[vis], uv[k], None if symmetric else flags[k]) if vis.sum() > 1 else np.nan
            # a disc's rim carries no correspondence: its alignment is to the curve
            rec["alignment_error_px"] = rec["contour_error_px"] if symmetric else float(
                np.mean(np.linalg.norm(c[vis] - uv[k][vis], axis=1))) if vis.any() else np.nan
        else:
            rec["contour_error_px"] = rec["alignment_error_px"] = np.nan
        if "H" in r and "H_00" in t:
            G_est = homography_to_truth(r["H"], _G(truth.iloc[r["init_frame"]]), _G(t))
            rec["homography_error_px"] = float(np.mean(np.linalg.norm(
                apply_homography(G_est, ref_uv) - uv[k], axis=1)))
            ref_corners = true_corners(ds.manifest["reference"]["truth"])
            if ref_corners is not None:
                rec["corner_rms_px"], rec["corner_mean_px"] = metrics.corner_errors(
                    apply_homography(G_est, ref_corners), true_corners(t))
            if feats is not None and rec["scored"]:
                _feature_errors(rec, feats, c, uv[k], G_est, _G(t))
        out.append(rec)
    return pd.DataFrame(out)


def _feature_errors(rec, feats, contour, true_contour, G_est, G_true):
    try:
        ds_ = feats.moments(contour) - feats.moments(true_contour)
        rec["s_x_error"], rec["s_y_error"], rec["s_a_error"] = (float(abs(x)) for x in ds_)
        d = feats.thetau(G_est) - feats.thetau(G_true)
        rec["thetau_error_deg"] = float(np.rad2deg(np.linalg.norm(d)))
    except (ValueError, np.linalg.LinAlgError):
        rec["thetau_error_deg"] = np.nan


def _col(df, name):
    return df[name].to_numpy(dtype=np.float64) if name in df else np.full(len(df), np.nan)


def _mean(x):
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if len(x) else None


def summarize(df, fps, has_truth=True):
    """Summary metrics (dict of name -> value; units in :data:`metrics.UNITS`).

    ``has_truth`` False (a recording without a corner file): the metrics that need the
    truth (failures, precision, loss detection) are None, not 0."""
    scored = df[df["scored"]] if len(df) else df
    err = _col(scored, "contour_error_px")
    corner = _col(scored, "corner_rms_px")
    prec_on = np.where(np.isfinite(corner), corner, err)  # corners where the target has them
    processed = int((df["event"] != "skip").sum())
    failures = int(df["failure"].sum())
    s = {
        "frames": len(df), "scored_frames": len(scored),
        "contour_error_mean_px": _mean(err),
        "contour_error_median_px": float(np.nanmedian(err)) if np.isfinite(err).any() else None,
        "contour_error_p95_px": float(np.nanpercentile(err, 95)) if np.isfinite(err).any()
        else None,
        "corner_rms_mean_px": _mean(corner),
        "corner_mean_mean_px": _mean(_col(scored, "corner_mean_px")),
        "homography_error_mean_px": _mean(_col(scored, "homography_error_px")),
        "failures": failures,
        "failures_per_100_frames": 100.0 * failures / max(processed, 1),
        "s_x_error_mean": _mean(_col(scored, "s_x_error")),
        "s_y_error_mean": _mean(_col(scored, "s_y_error")),
        "s_a_error_mean": _mean(_col(scored, "s_a_error")),
        "thetau_error_mean_deg": _mean(_col(scored, "thetau_error_deg")),
    }
    for t, v in metrics.precision_curve(prec_on).items():
        s[f"precision_at_{int(t)}px"] = v
    tracked = df[df["event"] == "track"]
    p, r = metrics.loss_detection(tracked["status"] == "lost", tracked["failure"])
    s["loss_detection_precision"], s["loss_detection_recall"] = _none(p), _none(r)
    nis, dof = _col(tracked, "nis"), _col(tracked, "dof")
    ok = np.isfinite(nis) & (dof > 0)
    s["nis_mean_per_dof"] = _mean(nis[ok] / dof[ok]) if ok.any() else None
    s["nis_in_95_bounds"] = _none(metrics.chi2_fraction_inside(nis, dof))
    nees, ndof = _col(tracked, "nees"), _col(tracked, "nees_dof")
    ok = np.isfinite(nees) & (ndof > 0)
    s["nees_mean_per_dof"] = _mean(nees[ok] / ndof[ok]) if ok.any() else None
    s["nees_in_95_bounds"] = _none(metrics.chi2_fraction_inside(nees, ndof))
    rec = metrics.recovery_frames(_col(df, "occluded_fraction"), _col(df, "contour_error_px"))
    s["recovery_frames_mean"] = float(np.mean(rec)) if rec else None
    steps = _col(tracked, "step_ms")
    steps = steps[np.isfinite(steps)]
    s["time_median_ms"] = float(np.median(steps)) if len(steps) else None
    s["time_p95_ms"] = float(np.percentile(steps, 95)) if len(steps) else None
    s["fps"] = 1000.0 / s["time_median_ms"] if s["time_median_ms"] else None
    drops = metrics.realtime_drops(steps, fps) if len(steps) else 0
    s["realtime_dropped_frames"] = int(drops)
    s["realtime_dropped_fraction"] = drops / max(len(steps), 1)
    if not has_truth:
        for k in s:
            if k.startswith(("precision_at_", "loss_detection_")) or k in (
                    "failures", "failures_per_100_frames"):
                s[k] = None
    return s


def _none(x):
    return None if x is None or not np.isfinite(x) else float(x)


def stage_timing(df):
    """Median and p95 (ms) of each ``t_<stage>`` column over tracked frames."""
    tracked = df[df["event"] == "track"]
    out = {}
    for c in sorted(c for c in df.columns if c.startswith("t_")):
        x = tracked[c].to_numpy(dtype=np.float64)
        x = x[np.isfinite(x)]
        if len(x):
            out[c[2:]] = {"median_ms": float(np.median(x)), "p95_ms": float(np.percentile(x, 95))}
    return out
