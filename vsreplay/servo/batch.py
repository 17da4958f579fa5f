"""Many trials of one servo task in one NumPy loop (truth features; free camera or robot).

The laws that can be evaluated on a batch of poses (:data:`BATCH_LAWS`) give the features
and interaction matrices of ``B`` trials at once, a robot's poses and Jacobians come from
:mod:`vsreplay.servo.chain`; each step then costs a few array operations whatever ``B``
is. The rules and arithmetic are those of :func:`vsreplay.servo.twin.run_servo` (tested
equal to it trial by trial, Pinocchio's kinematics against the chain's); what a batch does
not record is the per-step table: it returns, per trial, the stop reason, the steps, the
final state and the running figures a domain needs
(:func:`vsreplay.servo.domain.batch_rows`).
"""

from dataclasses import dataclass

import numpy as np

from vsreplay.features.points import image_points, point_interaction_matrix
from vsreplay.geometry import se3
from vsreplay.servo import chain as CH
from vsreplay.servo.laws import check_fits, get_law, interaction_estimate

#: Singular values below this fraction of the largest are dropped (LAPACK gelsd's rcond,
#: as :func:`vsreplay.servo.laws.screw`).
_RCOND = 1e-10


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
    initial_cam2world : ndarray, shape (B, 4, 4)
    out_of_view_step, out_of_view_feature : ndarray of int, shape (B,)
        The first step with a feature outside the image and that feature's index (-1:
        none; the feature -1 with the side "behind": a point behind the camera).
    out_of_view_side : ndarray of str, shape (B,) ("" where none)
    final_q : ndarray, shape (B, n), or None (free camera)
    min_joint_margin : ndarray, shape (B, n), or None
        Each joint's smallest normalised limit margin over the steps.
    min_manipulability : ndarray, shape (B,) (NaN: free camera)
    dt_s : float
        The control period, s.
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
    initial_cam2world: np.ndarray = None
    out_of_view_step: np.ndarray = None
    out_of_view_feature: np.ndarray = None
    out_of_view_side: np.ndarray = None
    final_q: np.ndarray | None = None
    min_joint_margin: np.ndarray | None = None
    min_manipulability: np.ndarray = None
    dt_s: float = None


_SIDES = np.array(["left", "right", "top", "bottom"])


def _margins(cam, pts):
    """Smallest border margin (px) per trial of the points ``pts`` (b, N, 3) in the camera
    (-inf with a point behind it), and per trial the point and side that is the closest
    to (or the farthest past) a border."""
    uv = pts[..., :2] / pts[..., 2:3] * (cam.fx, cam.fy) + (cam.cx, cam.cy)
    d = np.stack([uv[..., 0] + 0.5, cam.width - 0.5 - uv[..., 0],
                  uv[..., 1] + 0.5, cam.height - 0.5 - uv[..., 1]], axis=-1)
    flat = d.reshape(len(d), -1)
    worst = np.argmin(flat, axis=1)
    m = flat[np.arange(len(d)), worst]
    m = np.where(np.all(pts[..., 2] > 0, axis=1), m, -np.inf)
    return m, worst // 4, worst % 4


def _gains(cfg, en):
    """λ of each trial at its ``‖e‖`` (:meth:`ServoConfig.gain_at`), 1/s."""
    if cfg.adaptive_gain is None:
        return np.full(len(en), cfg.gain)
    l0, linf, slope = cfg.adaptive_gain
    return (l0 - linf) * np.exp(-slope * en / (l0 - linf)) + linf


def _screws(L_hat, e, gain):
    """``v = -λ L̂⁺ e`` (b, 6) by the SVD (minimum norm; singular values below
    :data:`_RCOND` of the largest dropped) and the rank of each ``L̂`` (b, k, 6)."""
    U, S, Vt = np.linalg.svd(L_hat, full_matrices=False)
    keep = S > _RCOND * S[:, :1]
    inv = np.where(keep, 1.0 / np.where(keep, S, 1.0), 0.0)
    sol = np.einsum("bji,bj,bkj,bk->bi", Vt, inv, U, e)
    return -gain[:, None] * sol, keep.sum(axis=1)


def _saturate(V, cfg):
    """Each screw (b, 6) scaled as a whole to the configured speed caps."""
    scale = np.ones(len(V))
    lin, ang = np.linalg.norm(V[:, :3], axis=1), np.linalg.norm(V[:, 3:], axis=1)
    if cfg.max_linear_speed_m_s is not None:
        over = lin > cfg.max_linear_speed_m_s
        scale[over] = np.minimum(scale[over], cfg.max_linear_speed_m_s / lin[over])
    if cfg.max_angular_speed_rad_s is not None:
        over = ang > cfg.max_angular_speed_rad_s
        scale[over] = np.minimum(scale[over], cfg.max_angular_speed_rad_s / ang[over])
    return V * scale[:, None]


class _Trials:
    """The running state and figures of ``B`` trials."""

    def __init__(self, B, cfg, n_joints, trace=False):
        K = cfg.max_steps + 1
        self.trace_T = np.full((K, B, 4, 4), np.nan) if trace else None
        self.trace_q = np.full((K, B, n_joints), np.nan) if trace and n_joints else None
        self.reason = np.full(B, "step_cap", dtype=object)
        self.steps = np.zeros(B, int)
        self.below = np.zeros(B, int)
        self.conv_at = np.full(B, -1)
        self.e0 = np.full(B, np.nan)
        self.path = np.zeros(B)
        self.peak_v, self.peak_w = np.zeros(B), np.zeros(B)
        self.margin = np.full(B, np.inf)
        self.oov_step, self.oov_feature = np.full(B, -1), np.full(B, -1)
        self.oov_side = np.full(B, "", dtype=object)
        self.en = np.zeros(B)
        self.slow = np.zeros(B, int)  # applied screws in a row slower than the stall speeds
        self.norms = np.full((cfg.max_steps + 1, B), np.nan)  # ‖e‖ per step (stall rule)
        self.final = np.zeros((B, 4, 4))
        self.centre = np.full((B, 3), np.nan)
        self.joint_margin = None if n_joints is None else np.full((B, n_joints), np.inf)
        self.manip = np.full(B, np.nan if n_joints is None else np.inf)


def _stop_reasons(t, idx, k, en, margin, manip, cfg):
    """The stop reason of each active trial at step ``k`` ("" to go on), in the twin's
    order of precedence."""
    stop = np.full(len(idx), "", dtype=object)
    finite = np.isfinite(en)
    stop[~finite] = "diverged"
    b = np.where(finite & (en < cfg.tolerance), t.below[idx] + 1, 0)
    t.below[idx] = b
    t.conv_at[idx] = np.where(b == 1, k, t.conv_at[idx])
    free = stop == ""
    stop[free & (b >= cfg.converge_steps)] = "converged"
    stop[(stop == "") & (en > cfg.diverge_factor * t.e0[idx])] = "diverged"
    if cfg.stop_out_of_view:
        stop[(stop == "") & (margin < 0)] = "out_of_view"
    if manip is not None:
        stop[(stop == "") & (manip < cfg.min_manipulability)] = "singularity"
    w = cfg.stall_steps
    if w and k >= w:
        stalled = (en >= cfg.tolerance) & (t.slow[idx] >= w) & (
            en >= (1.0 - cfg.stall_decrease) * t.norms[k - w, idx])
        stop[(stop == "") & stalled] = "local_minimum"
    if k == cfg.max_steps:
        stop[stop == ""] = "step_cap"
    return stop


def _record(t, idx, k, T, en, margin, worst, side, q=None):
    """The figures of step ``k`` of the active trials ``idx`` (joint positions ``q``)."""
    if t.trace_T is not None:
        t.trace_T[k, idx] = T
        if q is not None:
            t.trace_q[k, idx] = q
    t.en[idx] = en
    t.norms[k, idx] = en
    t.final[idx] = T
    c = T[:, :3, 3]
    if k > 0:
        t.path[idx] += np.linalg.norm(c - t.centre[idx], axis=1)
    t.centre[idx] = c
    t.margin[idx] = np.minimum(t.margin[idx], margin)
    first = (margin < 0) & (t.oov_step[idx] < 0)
    j = idx[first]
    t.oov_step[j] = k
    behind = ~np.isfinite(margin[first])
    t.oov_feature[j] = np.where(behind, -1, worst[first])
    t.oov_side[j] = np.where(behind, "behind", _SIDES[side[first]])
    t.e0[idx] = np.where(np.isnan(t.e0[idx]), np.maximum(en, 1e-300), t.e0[idx])


def run_batch(scene, law_name, cfg, initial, robot=None, trace=False):
    """Run ``B`` trials of one task on truth features, with a free camera or a robot.

    Parameters
    ----------
    scene : ServoScene
    law_name : str
        One of :data:`BATCH_LAWS`.
    cfg : ServoConfig
        As for :func:`~vsreplay.servo.twin.run_servo` (gain, adaptive gain, Cartesian
        saturation; the convergence, divergence, out-of-view, singularity, stall, rank and
        joint-limit rules).
    initial : array_like, shape (B, 4, 4) (free camera: the initial ``cam2world``) or
        (B, n) (a robot: its initial joint positions)
    robot : Robot or None
    trace : bool
        Also return every step's camera pose and joint positions (``(trace_cam2world,
        trace_q)``, (K, B, 4, 4) and (K, B, n), NaN after a trial's stop): for tests.

    Returns
    -------
    BatchResult, or ``(BatchResult, trace_cam2world, trace_q)`` with ``trace``
    """
    if law_name not in BATCH_LAWS:
        raise ValueError(f"law_name: expected one of {sorted(BATCH_LAWS)}, got {law_name!r}")
    law = BATCH_LAWS[law_name]
    check_fits(get_law(law_name), scene)
    chain = None if robot is None else CH.SerialChain.from_robot(robot)
    state = np.array(initial, dtype=np.float64)
    B = len(state)
    s_star, L_star, _ = law(scene, _inv_poses(scene.desired_cam2world[None]))
    which = cfg.interaction or get_law(law_name).default_interaction
    t = _Trials(B, cfg, None if robot is None else robot.dof, trace)
    initial_T = state.copy() if robot is None else CH.cam2world_many(chain, state)
    active = np.ones(B, bool)
    for k in range(cfg.max_steps + 1):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        manip = J = None
        if robot is None:
            T = state[idx]
        else:
            T, J = CH.kinematics_many(chain, state[idx])
            manip = CH.manipulability_many(J)
            t.manip[idx] = np.minimum(t.manip[idx], manip)
            t.joint_margin[idx] = np.minimum(t.joint_margin[idx], CH.limit_margins_many(
                state[idx], robot.q_min, robot.q_max))
        s, L_cur, pts = law(scene, _inv_poses(T))
        e = s - s_star
        en = np.linalg.norm(e, axis=1)
        margin, worst, side = _margins(scene.camera, pts)
        _record(t, idx, k, T, en, margin, worst, side, None if robot is None else state[idx])
        stop = _stop_reasons(t, idx, k, en, margin, manip, cfg)
        go = stop == ""
        if go.any():
            Lh = interaction_estimate(L_cur[go], np.broadcast_to(L_star, L_cur[go].shape),
                                      which)
            V, rank = _screws(Lh, e[go], _gains(cfg, en[go]))
            g = np.flatnonzero(go)
            stop[g[rank < min(e.shape[1], 6)]] = "degenerate"
            ok = rank >= min(e.shape[1], 6)
            moved = _move(t, state, idx[g[ok]], _saturate(V[ok], cfg), J, g[ok], robot,
                          chain, cfg)
            stop[g[ok][~moved]] = "joint_limit"
        done = stop != ""
        t.reason[idx[done]] = stop[done]
        active[idx[done]] = False
    res = BatchResult(
        t.reason.astype(str), t.steps, np.where(t.reason == "converged", t.conv_at, -1),
        t.final, t.en, t.path, t.peak_v, t.peak_w, t.margin, initial_T, t.oov_step,
        t.oov_feature, t.oov_side.astype(str), None if robot is None else state,
        t.joint_margin, t.manip, cfg.dt_s)
    return (res, t.trace_T, t.trace_q) if trace else res


def _move(t, state, ig, V, J, g, robot, chain, cfg):
    """Apply the screws ``V`` of the trials ``ig`` (rows ``g`` of this step's arrays) over
    ``dt``; returns per trial whether it moved (False: a joint limit stops it)."""
    if robot is None:
        state[ig] = state[ig] @ se3.exp_many(V * cfg.dt_s)
        applied, moved = V, np.ones(len(ig), bool)
    else:
        Jg = J[g]
        dq = CH.damped_least_squares_many(Jg, V, cfg.damping)
        q_next, dq, outcome = CH.joint_step_many(state[ig], dq, robot.dq_max, robot.q_min,
                                                 robot.q_max, cfg.dt_s,
                                                 cfg.joint_limits == "clamp")
        moved = outcome != CH.STEP_HIT
        state[ig[moved]] = q_next[moved]
        applied = np.einsum("bij,bj->bi", Jg[moved], dq[moved])
    m = ig[moved]
    lin, ang = np.linalg.norm(applied[:, :3], axis=1), np.linalg.norm(applied[:, 3:], axis=1)
    t.peak_v[m] = np.maximum(t.peak_v[m], lin)
    t.peak_w[m] = np.maximum(t.peak_w[m], ang)
    slow = (lin < cfg.stall_speed_m_s) & (ang < cfg.stall_speed_rad_s)
    t.slow[m] = np.where(slow, t.slow[m] + 1, 0)
    t.steps[m] += 1
    return moved
