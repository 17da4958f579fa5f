"""Many trials of one servo task in one NumPy loop (free camera, truth features).

The laws that can be evaluated on a batch of poses (:data:`BATCH_LAWS`) give the features
and interaction matrices of ``B`` trials at once; each step then costs a few array
operations whatever ``B`` is. The arithmetic is that of :func:`vsreplay.servo.twin.run_servo`
(tested equal to it trial by trial); what a batch does not record is the per-step table:
it returns, per trial, the stop reason, the steps, the final pose and the running figures a
sweep needs (path length, peak speeds, smallest border margin).
"""

from dataclasses import dataclass

import numpy as np

from vsreplay.features.points import image_points, point_interaction_matrix
from vsreplay.geometry import se3
from vsreplay.servo.laws import check_fits, get_law, interaction_estimate


def _inv_poses(T):
    R = np.swapaxes(T[:, :3, :3], 1, 2)
    out = np.zeros_like(T)
    out[:, :3, :3] = R
    out[:, :3, 3] = -np.einsum("bij,bj->bi", R, T[:, :3, 3])
    out[:, 3, 3] = 1.0
    return out


def _ibvs(scene, obj2cam):
    pts = np.einsum("bij,nj->bni", obj2cam[:, :3, :3], scene.points_obj) + \
        obj2cam[:, None, :3, 3]
    s = image_points(pts)
    return s, point_interaction_matrix(s, pts[..., 2]), pts


BATCH_LAWS = {"ibvs": _ibvs}


@dataclass
class BatchResult:
    """Per-trial outcome of :func:`run_batch` (arrays of length B).

    Attributes
    ----------
    stop_reason : ndarray of str
    steps : ndarray of int
        Screws applied.
    converged_at : ndarray of int (-1: not converged)
    final_cam2world : ndarray, shape (B, 4, 4)
    final_error_norm : ndarray, shape (B,)
    path_length_m : ndarray, shape (B,)
    peak_linear_speed_m_s, peak_angular_speed_rad_s : ndarray, shape (B,)
    min_border_margin_px : ndarray, shape (B,)
    """

    stop_reason: np.ndarray
    steps: np.ndarray
    converged_at: np.ndarray
    final_cam2world: np.ndarray
    final_error_norm: np.ndarray
    path_length_m: np.ndarray
    peak_linear_speed_m_s: np.ndarray
    peak_angular_speed_rad_s: np.ndarray
    min_border_margin_px: np.ndarray


def run_batch(scene, law_name, cfg, initial_cam2world):
    """Run ``B`` trials of one task with a free camera on truth features.

    Parameters
    ----------
    scene : ServoScene
    law_name : str
        One of :data:`BATCH_LAWS`.
    cfg : ServoConfig
        As for :func:`~vsreplay.servo.twin.run_servo` (constant gain, Cartesian
        saturation, convergence, divergence and out-of-view rules).
    initial_cam2world : array_like, shape (B, 4, 4)

    Returns
    -------
    BatchResult
    """
    if law_name not in BATCH_LAWS:
        raise ValueError(f"law_name: expected one of {sorted(BATCH_LAWS)}, got {law_name!r}")
    law = BATCH_LAWS[law_name]
    check_fits(get_law(law_name), scene)
    T = np.array(initial_cam2world, dtype=np.float64)
    B = len(T)
    s_star, L_star, _ = law(scene, _inv_poses(scene.desired_cam2world[None]))
    which = cfg.interaction or get_law(law_name).default_interaction
    cam = scene.camera
    active = np.ones(B, bool)
    reason = np.full(B, "step_cap", dtype=object)
    steps = np.zeros(B, int)
    below = np.zeros(B, int)
    conv_at = np.full(B, -1)
    e0 = None
    path = np.zeros(B)
    peak_v, peak_w = np.zeros(B), np.zeros(B)
    margin_min = np.full(B, np.inf)
    en = np.zeros(B)
    for k in range(cfg.max_steps + 1):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        Ta = T[idx]
        s, L_cur, pts = law(scene, _inv_poses(Ta))
        e = s - s_star
        en_a = np.linalg.norm(e, axis=1)
        en[idx] = en_a
        uv = pts[..., :2] / pts[..., 2:3] * (cam.fx, cam.fy) + (cam.cx, cam.cy)
        m = np.minimum.reduce([uv[..., 0] + 0.5, cam.width - 0.5 - uv[..., 0],
                               uv[..., 1] + 0.5, cam.height - 0.5 - uv[..., 1]]).min(axis=1)
        m = np.where(np.all(pts[..., 2] > 0, axis=1), m, -np.inf)
        margin_min[idx] = np.minimum(margin_min[idx], m)
        if e0 is None:
            e0 = np.maximum(en_a, 1e-300)
        b = np.where(en_a < cfg.tolerance, below[idx] + 1, 0)
        below[idx] = b
        conv_at[idx] = np.where(b == 1, k, conv_at[idx])
        stop = np.full(len(idx), "", dtype=object)
        stop[(en_a > cfg.diverge_factor * e0[idx]) | ~np.isfinite(en_a)] = "diverged"
        if cfg.stop_out_of_view:
            stop[(stop == "") & (m < 0)] = "out_of_view"
        stop[b >= cfg.converge_steps] = "converged"
        if k == cfg.max_steps:
            stop[stop == ""] = "step_cap"
        done = stop != ""
        reason[idx[done]] = stop[done]
        active[idx[done]] = False
        go = ~done
        if not go.any():
            continue
        ig = idx[go]
        Lh = interaction_estimate(L_cur[go], np.broadcast_to(L_star, L_cur[go].shape), which)
        eg = e[go]
        LtL = np.einsum("bki,bkj->bij", Lh, Lh)
        Lte = np.einsum("bki,bk->bi", Lh, eg)
        v = -cfg.gain * np.linalg.solve(LtL, Lte[..., None])[..., 0]
        scale = np.ones(len(ig))
        lin, ang = np.linalg.norm(v[:, :3], axis=1), np.linalg.norm(v[:, 3:], axis=1)
        if cfg.max_linear_speed_m_s is not None:
            scale = np.minimum(scale, cfg.max_linear_speed_m_s / np.maximum(lin, 1e-300))
        if cfg.max_angular_speed_rad_s is not None:
            scale = np.minimum(scale, cfg.max_angular_speed_rad_s / np.maximum(ang, 1e-300))
        v = v * scale[:, None]
        Tn = T[ig] @ se3.exp_many(v * cfg.dt_s)
        path[ig] += np.linalg.norm(Tn[:, :3, 3] - T[ig][:, :3, 3], axis=1)
        peak_v[ig] = np.maximum(peak_v[ig], lin * scale)
        peak_w[ig] = np.maximum(peak_w[ig], ang * scale)
        T[ig] = Tn
        steps[ig] += 1
    return BatchResult(reason.astype(str), steps, np.where(reason == "converged", conv_at, -1),
                       T, en, path, peak_v, peak_w, margin_min)
