"""The ``replay:RUN_DIR`` feature source: a tracker's error model fitted from a replay run.

A replay run folder (:mod:`vsreplay.replay.scoring`) holds, frame by frame, the contour a
tracker reported on a dataset whose true contour is known. :func:`fit_error_model` turns
the difference into a small stochastic model of that tracker's image error
(:class:`ErrorModel`); :class:`ReplayErrorSource` applies it to the servo twin's exact
features, frame after frame, as that tracker would have measured them.

The model, per frame ``k`` (details in :class:`ErrorModel`)::

    e_ik = t_k + A_k q_ik + p(q_ik; g_k) + n_ik        the error of sample i, px
    q_ik = (c_ik - centroid_k) / radius_k              the true sample, normalised
    x_k  = (t_k, A_k, g_k)                             8 numbers (6 with basis "affine")
    x_k  = mu + Phi (x_{k-1} - mu) + w_k,  w_k ~ N(0, Q),  Phi diagonal
    n_ik ~ N(0, sigma^2 I_2), white over samples and frames

and a two-state Markov chain tracked / lost per frame (lost: no measurement at all).

Why 8 components and not the 6 of an affine map: on 60-frame runs of the catalogue
(``book-clutter-shadows``, ``leaf-clutter-shadows``, ``occlusion-sweep``,
``perspective-strong``, ``fast-motion``; seed and ECC trackers), the affine part explains
52 to 97 % of the error energy and leaves 0.04 to 0.8 px per sample that is no white
noise (adjacent samples correlate at 0.9999, frames at 0.5 to 0.96 lag-1): it is the
perspective part of a homography error, which these trackers make. With the two
first-order perspective terms the basis explains 99.8 to 99.99998 % and leaves 2e-5 to
0.05 px. ``basis="affine"`` remains available.

The basis and the projection on it are in :mod:`~vsreplay.servo.errorbasis`, the model's
parameters in :mod:`~vsreplay.servo.errorparams`, the fit in
:mod:`~vsreplay.servo.errorfit`; this module simulates the model and is the source.
"""

from dataclasses import dataclass, replace

import numpy as np

from vsreplay.errors import InputError
from vsreplay.servo.errorbasis import (
    BASES,
    COMPONENT_UNITS,
    basis_fields,
    component_units,
    error_field,
    frame_geometry,
    project_frame,
)
from vsreplay.servo.errorfit import (
    MIN_PAIRS,
    MIN_TRACKED_FRAMES,
    PHI_MAX,
    fit_error_model,
    fit_from_errors,
    run_frame_masks,
)
from vsreplay.servo.errorparams import FORMAT, FORMAT_VERSION, ErrorModel

__all__ = [
    "BASES",
    "COMPONENT_UNITS",
    "FORMAT",
    "FORMAT_VERSION",
    "MIN_PAIRS",
    "MIN_TRACKED_FRAMES",
    "PHI_MAX",
    "ErrorModel",
    "ErrorProcess",
    "ReplayErrorSource",
    "Simulation",
    "basis_fields",
    "check_compatible",
    "component_units",
    "error_field",
    "fit_error_model",
    "fit_from_errors",
    "frame_geometry",
    "project_frame",
    "run_frame_masks",
    "simulate",
]


# --------------------------------------------------------------------------- simulation


def _sqrt_psd(C):
    """A square root ``L`` (k, k) of the PSD matrix ``C``: ``L @ L.T == C``."""
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    return V * np.sqrt(np.maximum(w, 0.0))


class ErrorProcess:
    """The model's frame-by-frame state: one :meth:`step` per frame, from one generator.

    Parameters
    ----------
    model : ErrorModel
    rng : numpy.random.Generator
        The only source of randomness (two uniforms for the chain and ``k`` normals for
        the state each step, whatever the mode, so that a stream stays aligned).
    """

    def __init__(self, model, rng):
        self.model, self.rng = model, rng
        self.mode, self.x = None, None
        self._sqrt_P = _sqrt_psd(model.stationary_cov)
        self._sqrt_Q = _sqrt_psd(model.innovation_cov)

    def _next_mode(self, u_lose, u_recover):
        m, prev = self.model, self.mode
        if prev is None:
            return "init"  # the tracker starts on the true contour
        if prev == "lost":
            if u_recover < m.p_recover:
                return "init" if m.reinit else "track"
            return "lost"
        return "lost" if u_lose < m.p_lose else "track"

    def step(self):
        """Advance one frame.

        Returns
        -------
        mode : {"init", "track", "lost"}
            ``init``: exact (the tracker initialised on the truth); ``lost``: no
            measurement; ``track``: the state applies.
        x : ndarray, shape (k,), or None
            The state of a ``track`` frame (units of :func:`component_units`).
        """
        m = self.model
        u_lose, u_recover = self.rng.random(2)
        z = self.rng.standard_normal(m.dim)
        prev, mode = self.mode, self._next_mode(u_lose, u_recover)
        x = None
        if mode == "track":
            if prev == "track":
                x = m.mean + m.phi * (self.x - m.mean) + self._sqrt_Q @ z
            else:  # a new stretch: a draw from the stationary distribution
                x = m.mean + self._sqrt_P @ z
        self.mode, self.x = mode, x
        return mode, x


@dataclass(frozen=True)
class Simulation:
    """Errors generated by :func:`simulate`.

    Attributes
    ----------
    mode : ndarray of str, shape (T,)
        ``init``, ``track`` or ``lost`` per frame.
    states : ndarray, shape (T, k)
        The basis state per frame (NaN outside ``track`` frames).
    errors : ndarray, shape (T, N, 2), px
        The error field (with the residual) per sample and frame: 0 on ``init`` frames,
        NaN on ``lost`` ones.
    """

    mode: np.ndarray
    states: np.ndarray
    errors: np.ndarray

    @property
    def lost(self):
        return self.mode == "lost"

    @property
    def init(self):
        return self.mode == "init"


def _residual(model, shape, rng):
    if model.residual_sigma_px == 0:
        return 0.0
    return model.residual_sigma_px * rng.standard_normal(shape)


def simulate(model, n_frames, true_px, rng):
    """Generate ``n_frames`` frames of errors of ``model``.

    Parameters
    ----------
    model : ErrorModel
    n_frames : int
    true_px : ndarray, shape (T, N, 2) or (N, 2), px
        The true contour of each frame (or one for all frames) the field is expressed in.
    rng : numpy.random.Generator

    Returns
    -------
    Simulation
    """
    true_px = np.asarray(true_px, dtype=np.float64)
    seq = true_px if true_px.ndim == 3 else np.broadcast_to(true_px, (n_frames, *true_px.shape))
    if len(seq) != n_frames:
        raise ValueError(f"true_px: {len(seq)} frames, expected {n_frames}")
    proc = ErrorProcess(model, rng)
    modes, states = [], np.full((n_frames, model.dim), np.nan)
    errors = np.zeros((n_frames, *seq.shape[1:]))
    for k in range(n_frames):
        mode, x = proc.step()
        modes.append(mode)
        if mode == "lost":
            errors[k] = np.nan
        elif mode == "track":
            states[k] = x
            errors[k] = error_field(x, seq[k], model.basis) + _residual(model, seq[k].shape,
                                                                        rng)
    return Simulation(np.array(modes), states, errors)


# --------------------------------------------------------------------------- the source


def check_compatible(model, scene):
    """InputError unless the run's target kind is the servo scene's (``scene.kind``)."""
    if model.target_kind != scene.kind:
        raise InputError(f"replay run {model.source} tracked a '{model.target_kind}' target; "
                         f"the servo scenario's target is '{scene.kind}'")


class ReplayErrorSource:
    """The ``replay:RUN_DIR`` feature source: the twin's exact features with a replay run's
    fitted tracker error, the geometry re-estimated from them.

    Each :meth:`measure` call is one frame of the model (:class:`ErrorProcess`): the first
    is exact (the tracker's initialisation on the truth); a ``track`` frame displaces the
    outline samples (and the point features, by the same field about the outline's
    centroid and RMS radius) by the state's field plus the white residual; a ``lost``
    frame has every image measurement NaN (and so no homography or pose). The geometry is
    then re-estimated by :func:`vsreplay.servo.measure.estimate`. A frame with no error at
    all returns the exact measurement itself.

    Parameters
    ----------
    scene : ServoScene
        Its ``kind`` must be the run's target kind (:func:`check_compatible`).
    model : ErrorModel
    rng : numpy.random.Generator
        The only source of randomness.
    desired : Measurement
        The exact desired view (for the homography).
    name : str, optional
        ``replay:<run dir>`` by default.

    Notes
    -----
    A stereo rig's right image gets the same displacement as the left one, point by point
    (one tracker's error): the disparities, and so the triangulated depths, stay exact.
    """

    def __init__(self, scene, model, rng, desired, name=None):
        check_compatible(model, scene)
        self.scene, self.model, self.desired = scene, model, desired
        self.name = name or f"replay:{model.source}"
        self.process = ErrorProcess(model, rng)
        self.rng = rng

    def measure(self, true, step=None):
        """The Measurement the tracker gives at this step, from the exact one ``true``
        (``step``, the twin's :class:`~vsreplay.servo.twin.StepState`, is not used: the
        model advances one frame per call)."""
        from vsreplay.servo import measure

        mode, x = self.process.step()
        self.last_info = {"tracker_lost": float(mode == "lost")}
        if mode == "init":
            return true
        if mode == "lost":
            return measure.estimate(self.scene, _lost(true), self.desired)
        if not np.any(x) and self.model.residual_sigma_px == 0:
            return true
        return measure.estimate(self.scene, self._perturb(true, x), self.desired)

    def _perturb(self, true, x):
        basis, rng = self.model.basis, self.rng
        ref = true.contour_px if true.contour_px is not None else true.points_px
        geom = frame_geometry(ref)
        out = {}
        if true.contour_px is not None:
            c = true.contour_px
            out["contour_px"] = c + error_field(x, c, basis, geom) + _residual(
                self.model, c.shape, rng)
        if true.points_px is not None:
            p = true.points_px
            d = error_field(x, p, basis, geom) + _residual(self.model, p.shape, rng)
            out["points_px"] = p + d
            if true.points_right_px is not None:
                out["points_right_px"] = true.points_right_px + d
        return replace(true, **out)


def _lost(true):
    """``true`` with every image measurement NaN (nothing measured)."""
    def nan(a):
        return None if a is None else np.full_like(a, np.nan)
    return replace(true, points_px=nan(true.points_px),
                   points_right_px=nan(true.points_right_px),
                   contour_px=nan(true.contour_px), G=None, obj2cam=None, points_cam=None)
