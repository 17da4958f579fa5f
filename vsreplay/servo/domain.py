"""Servo trials of one task from many initial poses: each trial's outcome and figures.

A trial is the servo spec with its ``initial`` pose (and any sampled fields) replaced; it
runs in the twin like any servo run but keeps one row, not a folder. Its outcome is one of
:data:`OUTCOMES` (defined in docs/domains.md): the loop's stop reason, with a rank-deficient
interaction matrix counted as a singularity of the image, and "unreachable" for an initial
pose the robot cannot take inside its joint limits, "starts_out_of_view" for one whose
view already lacks a feature (neither a trial of the law: see :data:`NOT_TRIALS`).
"""

import numpy as np

from vsreplay.errors import InputError
from vsreplay.servo import metrics, twin
from vsreplay.servo import spec as servo_spec

#: A trial's outcomes, in the order reports list them.
OUTCOMES = ("converged", "out_of_view", "joint_limit", "singularity", "local_minimum",
            "diverged", "lost", "step_cap", "unreachable", "starts_out_of_view")

#: Outcomes of initial poses that are not trials of the law (no step was taken from a
#: valid start): left out of the success rates.
NOT_TRIALS = ("unreachable", "starts_out_of_view")

#: Stop reasons reported under another outcome (the interaction matrix's rank too low is a
#: singularity of the features, as a robot's is of its Jacobian).
_OUTCOME_OF = {"degenerate": "singularity"}

#: Figures of a trial row besides its outcome (units in :data:`UNITS`).
UNITS = {"steps": "steps", "time_to_converge_s": "s", "path_length_ratio": "ratio",
         "peak_linear_speed_mm_s": "mm/s", "peak_angular_speed_deg_s": "deg/s",
         "min_border_margin_px": "px", "out_of_view_step": "steps",
         "out_of_view_feature": "index", "min_joint_margin": "fraction of range",
         "min_manipulability": "Jacobian units", "final_position_error_mm": "mm",
         "final_orientation_error_deg": "deg", "tracking_error_median_px": "px",
         "steps_lost": "steps"}

_SIDES = ("left", "right", "top", "bottom")


def outcome_of(stop_reason):
    """The outcome (one of :data:`OUTCOMES`) of a run's stop reason."""
    out = _OUTCOME_OF.get(stop_reason, stop_reason)
    if out not in OUTCOMES:
        raise ValueError(f"stop_reason: expected one of {twin.STOP_REASONS}, got "
                         f"{stop_reason!r}")
    return out


def _out_of_view(result, width, height):
    """``(step, feature index, border side)`` where a feature first leaves the image (its
    image position past a border; -1 and "behind" for a point behind the camera), or
    ``(None, None, None)`` when none does. The feature index is that of the recorded image
    positions (the points; 8 samples of an outline)."""
    out = np.flatnonzero(result.border_margin_px < 0)
    if len(out) == 0:
        return None, None, None
    k = int(out[0])
    uv = result.image_px[k]
    if not np.isfinite(result.border_margin_px[k]):
        return k, -1, "behind"
    d = np.stack([uv[:, 0] + 0.5, width - 0.5 - uv[:, 0], uv[:, 1] + 0.5,
                  height - 0.5 - uv[:, 1]], axis=1)
    i, side = np.unravel_index(int(np.nanargmin(d)), d.shape)
    return k, int(i), _SIDES[side]


def _closest_joint(result, robot):
    """``(joint name, its smallest margin)`` of the joint that came closest to a limit."""
    if robot is None or result.q is None:
        return None, None
    span = robot.q_max - robot.q_min
    m = np.minimum(result.q - robot.q_min, robot.q_max - result.q) / span
    worst = m.min(axis=0)
    j = int(np.argmin(worst))
    return robot.joint_names[j], float(worst[j])


def trial_row(result, scene, robot=None):
    """One trial's outcome and figures (:data:`UNITS`), from its run.

    Parameters
    ----------
    result : ServoResult
    scene : ServoScene
    robot : Robot or None

    Returns
    -------
    dict
        ``outcome``, ``stop_reason``, the figures of :data:`UNITS`, ``out_of_view_side``
        and ``closest_joint`` (None where they do not apply).
    """
    s = metrics.servo_summary(result, scene.desired_cam2world)
    step, feature, side = _out_of_view(result, scene.camera.width, scene.camera.height)
    joint, margin = _closest_joint(result, robot)
    outcome = outcome_of(result.stop_reason)
    if outcome == "out_of_view" and step == 0:
        outcome = "starts_out_of_view"
    return {"outcome": outcome, "stop_reason": result.stop_reason,
            "steps": s["steps"], "time_to_converge_s": s["time_to_converge_s"],
            "path_length_ratio": s["path_length_ratio"],
            "peak_linear_speed_mm_s": s["peak_linear_speed_mm_s"],
            "peak_angular_speed_deg_s": s["peak_angular_speed_deg_s"],
            "min_border_margin_px": s["min_border_margin_px"],
            "out_of_view_step": step, "out_of_view_feature": feature,
            "out_of_view_side": side, "min_joint_margin": margin, "closest_joint": joint,
            "min_manipulability": s["min_manipulability"],
            "final_position_error_mm": s["final_position_error_mm"],
            "final_orientation_error_deg": s["final_orientation_error_deg"],
            "tracking_error_median_px": s["tracking_error_median_px"],
            "steps_lost": s["steps_lost"]}


def batch_rows(res, scene, robot=None):
    """Each trial of a :class:`~vsreplay.servo.batch.BatchResult` as a row of
    :func:`trial_row` (the same figures and units)."""
    from vsreplay.servo.metrics import pose_error

    D = scene.desired_cam2world
    rows = []
    for i in range(len(res.steps)):
        reason = str(res.stop_reason[i])
        outcome = outcome_of(reason)
        oov = int(res.out_of_view_step[i])
        if outcome == "out_of_view" and oov == 0:
            outcome = "starts_out_of_view"
        straight = float(np.linalg.norm(D[:3, 3] - res.initial_cam2world[i, :3, 3]))
        pos, rot = pose_error(res.final_cam2world[i], D)
        joint, margin = None, None
        if robot is not None:
            j = int(np.argmin(res.min_joint_margin[i]))
            joint, margin = robot.joint_names[j], float(res.min_joint_margin[i, j])
        converged = reason == "converged"
        rows.append({
            "outcome": outcome, "stop_reason": reason, "steps": int(res.steps[i]),
            "time_to_converge_s": float(res.converged_at[i] * res.dt_s) if converged
            else None,
            "path_length_ratio": float(res.path_length_m[i]) / straight
            if straight > 1e-12 else None,
            "peak_linear_speed_mm_s": 1e3 * float(res.peak_linear_speed_m_s[i]),
            "peak_angular_speed_deg_s": float(np.rad2deg(res.peak_angular_speed_rad_s[i])),
            "min_border_margin_px": float(res.min_border_margin_px[i]),
            "out_of_view_step": None if oov < 0 else oov,
            "out_of_view_feature": None if oov < 0 else int(res.out_of_view_feature[i]),
            "out_of_view_side": None if oov < 0 else str(res.out_of_view_side[i]),
            "min_joint_margin": margin, "closest_joint": joint,
            "min_manipulability": None if robot is None else float(res.min_manipulability[i]),
            "final_position_error_mm": 1e3 * pos,
            "final_orientation_error_deg": float(np.rad2deg(rot)),
            "tracking_error_median_px": None, "steps_lost": None, "message": ""})
    return rows


def unreachable_row(message):
    """The row of a trial whose initial pose the robot cannot take (no steps run)."""
    row = dict.fromkeys(["stop_reason", *UNITS, "out_of_view_side", "closest_joint"])
    return {**row, "outcome": "unreachable", "message": message[:300]}


def trial_seed(seed, index):
    """A trial's source seed: the spec's ``seed`` and the trial's index mixed by NumPy's
    SeedSequence (independent noise per trial, the same for every law)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, np.uint64)[0]
               >> np.uint64(1))


class TrialRunner:
    """Runs trials of one servo spec from other initial poses, preparing what they share
    (scene, law, robot, the desired pose's joint positions) once.

    Parameters
    ----------
    spec : ServoSpec
        The task; its ``initial`` is replaced by each trial's.
    base_dir : Path
        The servo spec's folder.
    """

    def __init__(self, spec, base_dir):
        from vsreplay.servo.runs import prepare

        self.spec, self.base_dir = spec, base_dir
        scene, law, _, cfg, _, robot, _ = prepare(spec, base_dir)
        self.scene, self.law, self.cfg, self.robot = scene, law, cfg, robot
        self.synth, path = servo_spec.synth_scenario(spec, base_dir)
        self.synth_dir = None if path is None else path.parent
        self.q_desired = None if robot is None else \
            robot.inverse_kinematics(scene.desired_cam2world)

    def run(self, initial_cam2world, index, fields=None):
        """One trial: its row (see :func:`trial_row`; :func:`unreachable_row` for a pose
        out of the robot's reach).

        Parameters
        ----------
        initial_cam2world : ndarray, shape (4, 4), m
        index : int
            The trial's number (its source seed, :func:`trial_seed`).
        fields : dict, optional
            Servo spec paths -> values set for this trial (``control.gain``); a path
            outside ``control`` and ``noise`` prepares the trial's task anew.
        """
        from vsreplay.servo.runs import config_from_spec, make_source, run_loop

        spec = self.spec.model_copy(update={"seed": trial_seed(self.spec.seed, index)})
        if fields:
            spec = _with_fields(spec, fields)
            if any(not p.startswith(("control.", "noise.")) for p in fields):
                return TrialRunner(spec.model_copy(update={"seed": self.spec.seed}),
                                   self.base_dir).run(initial_cam2world, index)
        cfg = config_from_spec(spec) if fields else self.cfg
        state, problem = self._start(initial_cam2world)
        if problem is not None:
            return unreachable_row(problem)
        source = make_source(spec, self.scene, self.synth, self.synth_dir, self.base_dir)
        result = run_loop(self.scene, self.law, source, cfg, state, self.robot,
                          name=spec.name)
        return {**trial_row(result, self.scene, self.robot), "message": ""}


    def batchable(self):
        """Whether the trials can run as one batch (:mod:`vsreplay.servo.batch`): truth
        features of a law with a batched form, a one-camera scene."""
        from vsreplay.servo.batch import BATCH_LAWS

        return (self.spec.source == "truth" and self.spec.law in BATCH_LAWS
                and self.scene.stereo is None)

    def run_many(self, initials, indices, fields=None):
        """Trials from the initial poses ``initials`` (T, 4, 4), m, numbered ``indices``:
        their rows, in order; as one batch where :meth:`batchable` and no field is sampled,
        else one by one (:meth:`run`)."""
        fields = fields or [None] * len(initials)
        if not self.batchable() or any(fields):
            return [self.run(T, i, f) for T, i, f in zip(initials, indices, fields,
                                                         strict=True)]
        from vsreplay.servo.batch import run_batch

        rows, starts = [None] * len(initials), []
        for j, T in enumerate(initials):
            state, problem = self._start(T)
            if problem is None:
                starts.append((j, state))
            else:
                rows[j] = unreachable_row(problem)
        if starts:
            res = run_batch(self.scene, self.spec.law, self.cfg,
                            np.stack([x for _, x in starts]), self.robot)
            for (j, _), row in zip(starts, batch_rows(res, self.scene, self.robot),
                                   strict=True):
                rows[j] = row
        return rows

    def _start(self, initial_cam2world):
        """``(initial state, None)``, or ``(None, why)`` for a pose the robot cannot take."""
        state = np.asarray(initial_cam2world, dtype=np.float64)
        if self.robot is None:
            return state, None
        try:
            q = self.robot.inverse_kinematics(state, q0=self.q_desired)
        except InputError as e:
            return None, str(e)
        if np.any(self.robot.limit_margin(q) < 0):
            return None, "initial pose: outside the joint limits"
        return q, None


def _with_fields(spec, fields):
    """``spec`` with ``fields`` (path -> value) set, validated as a whole."""
    from vsreplay.synth.spec import apply_overrides

    data = apply_overrides(spec.resolved(), [(p.split("."), v) for p, v in fields.items()])
    return servo_spec.parse_servo_spec(data, f"trial of '{spec.name}' with {fields}")
