"""Servo metrics: what a servo run did to the camera, the image and the robot.

Pure functions of a :class:`~vsreplay.servo.twin.ServoResult`; every value has its unit in
:data:`UNITS` (reports: mm, deg, px, mm/s, deg/s). Path ratios are path length over the
straight-line distance (camera centre in the world; target centroid in the image); the
smoothness is the sum over steps of the squared change of the screw.
"""

import numpy as np
from scipy.spatial.transform import Rotation

SERVO_METRIC_VERSION = "1.0"

UNITS = {
    "converged": "bool", "steps": "steps", "steps_to_converge": "steps",
    "time_to_converge_s": "s", "final_error_norm": "feature units",
    "final_position_error_mm": "mm", "final_orientation_error_deg": "deg",
    "path_length_ratio": "ratio", "max_path_deviation_mm": "mm",
    "centroid_path_ratio": "ratio", "centroid_max_deviation_px": "px",
    "min_border_margin_px": "px",
    "steps_out_of_view": "steps", "min_joint_margin": "fraction of range",
    "min_manipulability": "Jacobian units", "peak_linear_speed_mm_s": "mm/s",
    "peak_angular_speed_deg_s": "deg/s", "screw_smoothness": "(m/s)² + (rad/s)²",
    "tracking_error_median_px": "px", "tracking_error_max_px": "px",
    "feature_error_rms": "feature units", "steps_lost": "steps",
    "steps_partly_occluded": "steps", "steps_partly_out_of_view": "steps",
}

#: Metrics of a run whose source measures (noise, a tracker); for ``truth`` the feature
#: error is 0 and the others None.
MEASURED = ("tracking_error_median_px", "tracking_error_max_px", "feature_error_rms",
            "steps_lost", "steps_partly_occluded", "steps_partly_out_of_view")


def measured_summary(result):
    """What the measurement did along the path: the tracking error (px; the scorer's
    alignment error, over the steps where it is defined), the RMS over steps of the
    measured-minus-true feature vector, the steps where the source was lost, and the steps
    with the target partly occluded or partly outside the image. None where the source
    does not say."""
    info = result.source_info or {}
    out = dict.fromkeys(MEASURED)
    err = info.get("tracking_error_px")
    if err is not None:
        finite = err[np.isfinite(err)]
        out["tracking_error_median_px"] = float(np.median(finite)) if len(finite) else None
        out["tracking_error_max_px"] = float(np.max(err[~np.isnan(err)])) \
            if np.any(~np.isnan(err)) else None
    if result.s_true is not None:
        d = result.s - result.s_true
        rows = np.all(np.isfinite(d), axis=1)
        if rows.any():
            out["feature_error_rms"] = float(np.sqrt(np.mean(np.sum(d[rows] ** 2, axis=1))))
    if "tracker_lost" in info:
        out["steps_lost"] = int(np.nansum(info["tracker_lost"]))
    if "occluded_fraction" in info:
        out["steps_partly_occluded"] = int(np.sum(info["occluded_fraction"] > 0))
    if "inview_fraction" in info:
        out["steps_partly_out_of_view"] = int(np.sum(info["inview_fraction"] < 1))
    return out


def deviation_from_segment(points, a, b):
    """Distance of each point (N, D) from the segment ``a``-``b`` (D,), in their unit."""
    points = np.asarray(points, dtype=np.float64)
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ab = b - a
    den = float(ab @ ab)
    t = np.zeros(len(points)) if den == 0 else np.clip((points - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def path_length(points):
    """Length of the polyline through ``points`` (N, D)."""
    points = np.asarray(points, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def _ratio(length, straight):
    return length / straight if straight > 1e-12 else None


def pose_error(cam2world, desired_cam2world):
    """Position (m) and orientation (rad) error of a camera pose against the desired one."""
    d = np.linalg.inv(desired_cam2world) @ cam2world
    return float(np.linalg.norm(d[:3, 3])), float(np.linalg.norm(
        Rotation.from_matrix(d[:3, :3]).as_rotvec()))


def servo_summary(result, desired_cam2world, converged_tolerance=None):
    """The metrics of one run: a dict name -> value (units in :data:`UNITS`; None where a
    metric does not apply, e.g. joint margins of a free camera).

    Parameters
    ----------
    result : ServoResult
    desired_cam2world : ndarray, shape (4, 4)
    """
    r = result
    centres = r.cam2world[:, :3, 3]
    pos_err, rot_err = pose_error(r.cam2world[-1], desired_cam2world)
    straight = float(np.linalg.norm(desired_cam2world[:3, 3] - centres[0]))
    dev = deviation_from_segment(centres, centres[0], desired_cam2world[:3, 3])
    cen = r.centroid_px
    cen_straight = float(np.linalg.norm(cen[-1] - cen[0]))
    dt = r.t_s[1] - r.t_s[0] if len(r.t_s) > 1 else None
    v = r.screw[:-1] if len(r.screw) > 1 else r.screw
    converged = r.stop_reason == "converged"
    jm = r.joint_margin[np.isfinite(r.joint_margin)]
    man = r.manipulability[np.isfinite(r.manipulability)]
    return {
        "converged": converged,
        "steps": int(r.steps),
        "steps_to_converge": r.converged_at if converged else None,
        "time_to_converge_s": r.converged_at * dt if converged and dt else None,
        "final_error_norm": float(r.error_norm[-1]) if np.isfinite(r.error_norm[-1]) else None,
        "final_position_error_mm": 1e3 * pos_err,
        "final_orientation_error_deg": float(np.rad2deg(rot_err)),
        "path_length_ratio": _ratio(path_length(centres), straight),
        "max_path_deviation_mm": 1e3 * float(dev.max()),
        "centroid_path_ratio": _ratio(path_length(cen), cen_straight),
        "centroid_max_deviation_px": float(deviation_from_segment(cen, cen[0], cen[-1]).max()),
        "min_border_margin_px": float(np.min(r.border_margin_px)),
        "steps_out_of_view": int(np.sum(r.border_margin_px < 0)),
        "min_joint_margin": float(jm.min()) if len(jm) else None,
        "min_manipulability": float(man.min()) if len(man) else None,
        "peak_linear_speed_mm_s": 1e3 * float(np.max(np.linalg.norm(v[:, :3], axis=1))),
        "peak_angular_speed_deg_s": float(np.rad2deg(np.max(np.linalg.norm(v[:, 3:], axis=1)))),
        "screw_smoothness": float(np.sum(np.diff(v, axis=0) ** 2)) if len(v) > 1 else 0.0,
        **measured_summary(r),
    }
