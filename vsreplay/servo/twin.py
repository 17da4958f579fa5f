"""The closed-loop kinematic twin: measure, compute the screw, move the camera or robot.

One step at time ``t_k = k dt``: the source measures the scene from the current camera
pose; the law gives ``s`` and ``L̂``; ``v = -λ L̂⁺ (s - s*)`` is saturated (the whole screw
scaled, direction kept) and applied over ``dt``: exactly on SE(3) for the free camera
(``cam2world @ exp(v dt)``), in joint space for a robot (``q + dq dt`` with
``dq = J⁺ v`` by a damped pseudo-inverse). The run stops when the error has stayed below
the tolerance for ``converge_steps`` steps, or on divergence, a feature leaving the image,
a joint limit, a singularity, features that cannot be computed, an interaction matrix of
too low a rank ("degenerate"), a stall above the tolerance ("local_minimum", when
``stall_time_s`` is set), or the step cap.
"""

import math
from dataclasses import dataclass

import numba
import numpy as np

from vsreplay.geometry import se3
from vsreplay.servo import kinematics as K
from vsreplay.servo import measure
from vsreplay.servo.laws import (
    INTERACTIONS,
    Context,
    Unavailable,
    check_fits,
    interaction_estimate,
)
from vsreplay.servo.laws import screw as law_screw

STOP_REASONS = ("converged", "diverged", "out_of_view", "joint_limit", "singularity", "lost",
                "degenerate", "local_minimum", "step_cap")


@dataclass(frozen=True)
class ServoConfig:
    """Parameters of the loop (SI units).

    Attributes
    ----------
    gain : float
        λ, 1/s (001: 0.5).
    interaction : {"current", "desired", "mean"} or None
        Where ``L̂`` is evaluated; None: the law's default.
    adaptive_gain : tuple of 3 floats or None
        ``(λ(0), λ(∞), λ'(0))``: ``λ(x) = (λ0 - λ∞) exp(-λ'0 x / (λ0 - λ∞)) + λ∞`` of
        ``x = ‖e‖`` (ViSP's adaptive gain); None: the constant ``gain``.
    dt_s : float
        Control period, s.
    max_steps : int
    tolerance : float
        Convergence threshold on ``‖e‖`` (the features' units).
    converge_steps : int
        Consecutive steps below ``tolerance`` that count as converged.
    diverge_factor : float
        Diverged when ``‖e‖`` exceeds this times its initial value (or is not finite).
    max_linear_speed_m_s, max_angular_speed_rad_s : float or None
        Cartesian saturation of the camera screw.
    joint_limits : {"stop", "clamp"}
        At a joint limit, stop the run or clamp the joints and go on.
    min_manipulability : float
        A robot whose manipulability falls below this stops ("singularity").
    damping : float
        Damping of the robot's pseudo-inverse, in the Jacobian's units.
    stop_out_of_view : bool
        Stop when a feature leaves the image (else count the steps out of view).
    on_lost : {"stop", "hold"}
        When the source measures nothing (a tracker lost): stop with "lost", or hold still
        (zero screw) and wait for the features to come back, until the step cap.
    stall_time_s : float or None
        A local minimum: the run stops ("local_minimum") when, over the last
        ``stall_time_s`` (rounded up to whole steps), ``‖e‖`` (above ``tolerance``) has
        fallen by less than the fraction ``stall_decrease`` and every applied screw was
        slower than ``stall_speed_m_s`` and ``stall_speed_rad_s``: the camera stands still
        away from the goal. None: never.
    stall_decrease : float
        See ``stall_time_s`` (a fraction, 0.01: 1 %).
    stall_speed_m_s, stall_speed_rad_s : float
        See ``stall_time_s`` (m/s and rad/s of the applied screw).
    """

    gain: float = 0.5
    interaction: str | None = None
    adaptive_gain: tuple | None = None
    dt_s: float = 0.04
    max_steps: int = 2000
    tolerance: float = 1e-4
    converge_steps: int = 5
    diverge_factor: float = 1e3
    max_linear_speed_m_s: float | None = None
    max_angular_speed_rad_s: float | None = None
    joint_limits: str = "stop"
    min_manipulability: float = 1e-9
    damping: float = 1e-3
    stop_out_of_view: bool = True
    on_lost: str = "stop"
    stall_time_s: float | None = None
    stall_decrease: float = 0.01
    stall_speed_m_s: float = 1e-3
    stall_speed_rad_s: float = math.radians(0.1)

    @property
    def stall_steps(self):
        """``stall_time_s`` in steps (rounded up; 0: no stall rule)."""
        if self.stall_time_s is None:
            return 0
        return max(1, math.ceil(self.stall_time_s / self.dt_s - 1e-9))

    def gain_at(self, error_norm):
        """λ at ``‖e‖`` (1/s)."""
        if self.adaptive_gain is None:
            return self.gain
        l0, linf, slope = self.adaptive_gain
        return (l0 - linf) * math.exp(-slope * error_norm / (l0 - linf)) + linf


@dataclass
class ServoResult:
    """Per-step records of a servo run (one row a step, the last one the final state).

    Attributes
    ----------
    stop_reason : str
        One of :data:`STOP_REASONS`.
    steps : int
        Screws applied.
    t_s : ndarray, shape (K,), s
    cam2world : ndarray, shape (K, 4, 4)
    screw : ndarray, shape (K, 6), m/s and rad/s (zeros in the last row)
    s, error : ndarray, shape (K, k)
    error_norm : ndarray, shape (K,)
    q : ndarray, shape (K, n), or None (free camera)
    image_px : ndarray, shape (K, P, 2), px: true image positions of the point features
        (or of 8 samples of the outline) in the left image
    centroid_px : ndarray, shape (K, 2), px: true image position of the target's centroid
    border_margin_px : ndarray, shape (K,): smallest distance of a feature to the image
        border (negative: outside)
    joint_margin : ndarray, shape (K,): smallest normalised joint-limit margin (NaN: free)
    manipulability : ndarray, shape (K,) (NaN: free camera)
    events : list of str, one per row
    s_true : ndarray, shape (K, k)
        The features computed from the exact measurement (equal to ``s`` for ``truth``).
    source_info : dict of str to ndarray (K,)
        What the source says of each step (e.g. the tracking error, px); may be empty.
    source_arrays : dict of str to ndarray (K, ...)
        Larger per-step arrays of the source (e.g. the tracked contours); may be empty.
    """

    stop_reason: str
    steps: int
    t_s: np.ndarray
    cam2world: np.ndarray
    screw: np.ndarray
    s: np.ndarray
    s_star: np.ndarray
    error: np.ndarray
    error_norm: np.ndarray
    q: np.ndarray | None
    image_px: np.ndarray
    centroid_px: np.ndarray
    border_margin_px: np.ndarray
    joint_margin: np.ndarray
    manipulability: np.ndarray
    events: list
    converged_at: int | None
    s_true: np.ndarray | None = None
    source_info: dict | None = None
    source_arrays: dict | None = None


@dataclass(frozen=True)
class StepState:
    """What a source may know of the step it measures.

    Attributes
    ----------
    k : int
        Step index.
    t_s : float
        Time, s.
    cam2world : ndarray, shape (4, 4)
        The camera pose of the step.
    screw : ndarray, shape (6,)
        The screw applied over the previous step (m/s, rad/s): the camera's motion during
        the exposure.
    """

    k: int
    t_s: float
    cam2world: np.ndarray
    screw: np.ndarray


class TruthSource:
    """Exact measurements (the ``truth`` feature source)."""

    name = "truth"

    def __init__(self, scene):
        self.scene = scene

    def measure(self, true, step=None):
        """The Measurement the camera gives, from the exact one ``true`` of this step."""
        return true


class NoisySource:
    """Truth with a noise model on the image measurements, geometry re-estimated from
    them (``noise:NAME``); PnP also refines from the previous step's pose, as a tracking
    system would (see :func:`vsreplay.servo.measure.estimate_pose`)."""

    def __init__(self, scene, model, rng, desired):
        self.scene, self.model, self.rng, self.desired = scene, model, rng, desired
        self.name = f"noise:{model.name}"
        self._pose = None

    def measure(self, true, step=None):
        """The Measurement the camera gives, from the exact one ``true`` of this step."""
        meas = measure.estimate(self.scene, self.model.apply(true, self.rng), self.desired,
                                self._pose)
        if meas.obj2cam is not None:
            self._pose = meas.obj2cam
        return meas


def _true_image(scene, true, centroid_obj):
    """From the exact Measurement ``true``: image positions of the features (the points,
    or 8 samples of a planar outline) and of the centroid ``centroid_obj`` (3,) m in the
    left image, and the smallest margin (px) of any feature (every outline sample; both
    images of a stereo rig) to the image border (-inf when one is behind the camera)."""
    if scene.has_points:
        model, uv = scene.points_obj, true.points_px
    else:
        model, uv = scene.contour_obj, true.contour_px
    cam = scene.camera
    all_uv = uv if true.points_right_px is None else np.vstack([uv, true.points_right_px])
    centroid, margin = _image_figures(model, centroid_obj, true.obj2cam, all_uv, cam.fx,
                                      cam.fy, cam.cx, cam.cy, cam.width, cam.height)
    if not scene.has_points:
        uv = uv[:: max(1, len(uv) // 8)][:8]
    return uv, centroid, margin


@numba.njit(cache=True)
def _image_figures(model, centroid_obj, obj2cam, uv, fx, fy, cx, cy, width, height):
    """The image position (2,) px of ``centroid_obj`` (3,) m and :func:`_border_margin`."""
    c = measure.project_px(measure.to_camera(obj2cam, centroid_obj.reshape(1, 3)), fx, fy,
                           cx, cy)
    return c[0], _border_margin(model, obj2cam, uv, width, height)


@numba.njit(cache=True)
def _border_margin(model, obj2cam, uv, width, height):
    """Smallest distance (px) of the image positions ``uv`` (N, 2) to the image border
    (``-0.5 <= u < width - 0.5``; negative: outside; NaN if any position is NaN), or
    -inf when a point of ``model`` (M, 3), m, is not in front of the camera ``obj2cam``
    (4, 4)."""
    for i in range(model.shape[0]):
        z = (model[i, 0] * obj2cam[2, 0] + model[i, 1] * obj2cam[2, 1]
             + model[i, 2] * obj2cam[2, 2]) + obj2cam[2, 3]
        if z <= 0:
            return -np.inf
    m = np.inf
    for i in range(uv.shape[0]):
        u, v = uv[i, 0], uv[i, 1]
        for d in (u + 0.5, width - 0.5 - u, v + 0.5, height - 0.5 - v):
            if d < m or d != d:  # NaN propagates, as in NumPy's minimum
                m = d
            if m != m:
                return m
    return m


@numba.njit(cache=True)
def _finite_norm(e):
    """``(‖e‖, n)`` over the ``n`` finite entries of ``e`` (k,) (0.0 when none is)."""
    sq, n = 0.0, 0
    for x in e:
        if np.isfinite(x):
            sq += x * x
            n += 1
    return np.sqrt(sq), n


def _saturate(v, cfg):
    """The screw ``v`` (6,) scaled as a whole so that neither its linear (m/s) nor its
    angular (rad/s) speed exceeds the configured maximum."""
    if cfg.max_linear_speed_m_s is None and cfg.max_angular_speed_rad_s is None:
        return v
    scale = 1.0
    lin, ang = np.linalg.norm(v[:3]), np.linalg.norm(v[3:])
    if cfg.max_linear_speed_m_s is not None and lin > cfg.max_linear_speed_m_s:
        scale = min(scale, cfg.max_linear_speed_m_s / lin)
    if cfg.max_angular_speed_rad_s is not None and ang > cfg.max_angular_speed_rad_s:
        scale = min(scale, cfg.max_angular_speed_rad_s / ang)
    return v * scale


class Controller:
    """A law prepared for one task: the desired features ``s*``, ``L*`` and where ``L̂`` is
    evaluated; gives the error and the screw of a measurement.

    Parameters
    ----------
    scene : ServoScene
    law : Law
    cfg : ServoConfig
    """

    def __init__(self, scene, law, cfg):
        check_fits(law, scene)
        self.law, self.cfg = law, cfg
        desired = measure.truth(scene, scene.desired_cam2world)
        self.ctx = Context(scene, desired, law.prepare(
            Context(scene, desired)) if law.prepare else {})
        self.s_star = law.features(desired, self.ctx)
        self.L_star = law.interaction(desired, self.s_star, self.ctx)
        self.which = cfg.interaction or law.default_interaction
        if self.which not in INTERACTIONS:
            raise ValueError(f"interaction: expected one of {INTERACTIONS}, got "
                             f"{self.which!r}")

    def error(self, meas):
        """``(s, e, ‖e‖)`` of a Measurement; ``e`` None when nothing could be computed
        (``‖e‖`` over the finite entries of ``e``; NaN when ``e`` is None)."""
        s = self.law.features(meas, self.ctx)
        if s is None:
            return None, None, np.nan
        e = self.law.error_of(s, self.s_star)
        en, n = _finite_norm(e)
        if n == 0:
            return s, None, np.nan  # nothing measured
        return s, e, en

    def screw(self, meas, s, e, en):
        """``(v, status)``: ``v = -λ L̂⁺ e`` (6,), unsaturated; status "" or the stop
        reason ("lost": no interaction matrix; "degenerate": L̂ of too low a rank)."""
        try:
            L_cur = self.law.interaction(meas, s, self.ctx)
        except (Unavailable, ValueError, np.linalg.LinAlgError):
            return np.zeros(6), "lost"
        v, rank = law_screw(interaction_estimate(L_cur, self.L_star, self.which), e,
                          self.cfg.gain_at(en))
        if rank < min(int(np.count_nonzero(np.isfinite(e))), 6):  # L̂ rank-deficient
            return np.zeros(6), "degenerate"
        return v, ""


def run_servo(scene, law, source, cfg, initial, robot=None, progress=None):
    """Run one servo trial.

    Parameters
    ----------
    scene : ServoScene
    law : Law
    source : TruthSource, NoisySource, RenderedSource, ReplayErrorSource
        Gives the camera's Measurement from the exact one of each step (``measure``); may
        say more of the step in a dict ``last_info`` of floats or of callables without
        arguments giving one (evaluated after the loop), recorded as ``source_info``.
    cfg : ServoConfig
    initial : ndarray, shape (4, 4) (free camera: the initial ``cam2world``) or (n,)
        (a robot: its initial joint positions)
    robot : Robot or None
        None: a free-flying camera.
    progress : callable, optional
        Called with 1 after each step.

    Returns
    -------
    ServoResult
    """
    ctrl = Controller(scene, law, cfg)
    state = np.array(initial, dtype=np.float64)  # never changed in place: recorded as is
    rows = []
    below, e0, reason, converged_at = 0, None, "step_cap", None
    exact = isinstance(source, TruthSource)
    centroid_obj = scene.target_centroid
    v_prev = np.zeros(6)
    norms, stall = [], cfg.stall_steps  # ‖e‖ of every step (NaN: held), the stall window
    slow = 0  # the steps in a row whose applied screw was slower than the stall speeds
    for k in range(cfg.max_steps + 1):
        q_k, cam2world, J, jm, manip = state, state, None, np.nan, np.nan
        if robot is not None:
            cam2world, J = robot.cam2world(state), robot.jacobian(state)
            jm, manip = float(robot.limit_margin(state).min()), K.manipulability_of(J)
        true = measure.truth(scene, cam2world)  # once a step: the record's and the source's
        uv, centroid, margin = _true_image(scene, true, centroid_obj)
        meas = source.measure(true, StepState(k, k * cfg.dt_s, cam2world, v_prev))
        s, e, en = ctrl.error(meas)
        event, v, hold = "", None, False
        if e is None and cfg.on_lost == "hold":
            hold, event = True, "lost_hold"
        elif e is None or not math.isfinite(en):
            reason = "lost" if e is None else "diverged"
        else:
            e0 = max(en, 1e-300) if e0 is None else e0
            below = below + 1 if en < cfg.tolerance else 0
            converged_at = k if below == 1 else converged_at
            if below >= cfg.converge_steps:
                reason = "converged"
            elif en > cfg.diverge_factor * e0:
                reason = "diverged"
            elif margin < 0 and cfg.stop_out_of_view:
                reason = "out_of_view"
            elif robot is not None and manip < cfg.min_manipulability:
                reason = "singularity"
            elif slow >= stall and stalled(norms, en, stall, cfg):
                reason = "local_minimum"
        norms.append(en if e is not None else np.nan)
        stop = reason != "step_cap" or k == cfg.max_steps
        if not stop and not hold:
            v, status = ctrl.screw(meas, s, e, en)
            if status:
                reason, stop, v = status, True, None
        if not stop and not hold:
            v = _saturate(v, cfg)
            if robot is None:
                state = state @ se3.exp(v * cfg.dt_s)
            else:
                state, v, event, hit = _robot_step(robot, state, J, v, cfg)
                if hit:
                    reason, stop, v = "joint_limit", True, None
        if stop:
            event = reason
        v = np.zeros(6) if v is None else v
        slow = slow + 1 if is_slow(v, cfg) else 0
        info = getattr(source, "last_info", None)
        # the true features of a measuring source are computed after the loop, from the
        # exact Measurement kept here: bookkeeping, not control, kept out of the step
        rows.append((k * cfg.dt_s, cam2world, v, s, e, en, q_k, uv, centroid, margin, jm,
                     manip, event, s if exact else true, dict(info) if info else None))
        v_prev = v
        if progress is not None:
            progress(1)
        if stop:
            break
    result = _result(rows, ctrl, reason, robot is not None,
                     converged_at if reason == "converged" else None)
    result.source_arrays = source.arrays() if hasattr(source, "arrays") else {}
    return result


def is_slow(v, cfg):
    """Whether the screw ``v`` (6,) is slower than both stall speeds."""
    return bool(np.linalg.norm(v[:3]) < cfg.stall_speed_m_s
                and np.linalg.norm(v[3:]) < cfg.stall_speed_rad_s)


def stalled(norms, en, window, cfg):
    """Whether ``‖e‖`` = ``en``, above the tolerance, has fallen by less than the fraction
    ``cfg.stall_decrease`` since ``window`` steps ago (``norms``: ``‖e‖`` of the steps
    before this one, NaN where held; a window through a held step never stalls)."""
    if window == 0 or len(norms) < window or en < cfg.tolerance:
        return False
    return en >= (1.0 - cfg.stall_decrease) * norms[-window]


def _robot_step(robot, q, J, v, cfg):
    """Joint velocities for the screw ``v`` by the damped pseudo-inverse of ``J`` (the
    Jacobian at ``q``), saturated as a whole by the joint speed limits; returns the next
    joint positions, the screw actually applied, the event and whether a joint limit
    stops the run."""
    dq = K.damped_least_squares(J, v, cfg.damping)
    q_next, dq, outcome = K.joint_step(q, dq, robot.dq_max, robot.q_min, robot.q_max,
                                       cfg.dt_s, cfg.joint_limits == "clamp")
    if outcome == K.STEP_HIT:
        return q, np.zeros(6), "joint_limit", True
    return q_next, J @ dq, "joint_clamped" if outcome == K.STEP_CLAMPED else "", False


#: Columns of a run's rows (see :func:`run_servo`), in order.
_COLUMNS = ("t", "pose", "v", "s", "e", "en", "q", "img", "cen", "margin", "jm", "manip",
            "event", "s_true", "info")


def _result(rows, ctrl, reason, has_robot, converged_at):
    """The :class:`ServoResult` of a run's rows (one tuple of :data:`_COLUMNS` a step)."""
    r = dict(zip(_COLUMNS, zip(*rows, strict=True), strict=True))
    nan = np.full_like(ctrl.s_star, np.nan)
    return ServoResult(
        stop_reason=reason, steps=len(rows) - 1, t_s=np.array(r["t"]),
        cam2world=np.array(r["pose"]), screw=np.array(r["v"]),
        s=np.array([nan if x is None else x for x in r["s"]]),
        s_star=np.asarray(ctrl.s_star),
        error=np.array([nan if x is None else x for x in r["e"]]),
        error_norm=np.array(r["en"]), q=np.array(r["q"]) if has_robot else None,
        image_px=np.array(r["img"]), centroid_px=np.array(r["cen"]),
        border_margin_px=np.array(r["margin"]), joint_margin=np.array(r["jm"]),
        manipulability=np.array(r["manip"]), events=list(r["event"]),
        converged_at=converged_at, s_true=np.array([_true_features(ctrl, x)
                                                    for x in r["s_true"]]),
        source_info=_info_columns(r["info"]))


def _true_features(ctrl, x):
    """``s`` of a step's record: features already, or the exact Measurement to compute
    them from (NaN where they cannot be computed)."""
    if isinstance(x, measure.Measurement):
        x = ctrl.error(x)[0]
    return np.full_like(ctrl.s_star, np.nan) if x is None else x


def _info_columns(infos):
    """Per-step dicts of the source's record as columns (NaN where a step has none); a
    value may be deferred, a callable without arguments: it is called here, after the
    loop (a source's bookkeeping kept out of the step, e.g. a tracking error)."""
    infos = [d or {} for d in infos]
    keys = sorted({k for d in infos for k in d})
    return {k: np.array([float(_value(d.get(k, np.nan))) for d in infos]) for k in keys}


def _value(x):
    return x() if callable(x) else x
