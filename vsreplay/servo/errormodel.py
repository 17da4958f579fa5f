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
"""

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from vsreplay.errors import DatasetError, InputError

BASES = {
    "projective": ("t_u", "t_v", "a_uu", "a_uv", "a_vu", "a_vv", "g_u", "g_v"),
    "affine": ("t_u", "t_v", "a_uu", "a_uv", "a_vu", "a_vv"),
}
"""The error bases: component names of the per-frame state ``x`` (see :class:`ErrorModel`)."""

COMPONENT_UNITS = {"t": "px", "a": "px/radius", "g": "px/radius^2"}
"""Unit of each kind of component: translation (px), linear part (px of displacement per
RMS radius of the contour from its centroid), projective part (px per radius squared)."""

PHI_MAX = 0.999
"""Largest lag-1 autocorrelation kept: the AR(1) must be stationary (``|phi| < 1``)."""

MIN_TRACKED_FRAMES = 10
"""Fewest tracked frames (neither initialisation nor lost) a fit needs."""

MIN_PAIRS = 8
"""Fewest pairs of consecutive tracked frames (within one stretch) a fit needs."""

FORMAT = "vsreplay-error-model"
FORMAT_VERSION = 1


def component_units(basis):
    """Units of the components of ``basis`` (a list of str, one per component)."""
    return [COMPONENT_UNITS[name[0]] for name in BASES[basis]]


# --------------------------------------------------------------------------- the basis


def frame_geometry(true_px):
    """Centroid (2,) px and RMS radius (px) of a true contour or point set ``(N, 2)`` px.

    The centroid is the mean of the samples; the RMS radius ``sqrt(mean |c_i - centroid|^2)``.
    """
    p = np.asarray(true_px, dtype=np.float64)
    centroid = p.mean(axis=0)
    radius = float(np.sqrt(np.mean(np.sum((p - centroid) ** 2, axis=1))))
    return centroid, radius


def basis_fields(q, basis="projective"):
    """Displacement fields of the basis at normalised positions ``q``.

    Parameters
    ----------
    q : ndarray, shape (N, 2)
        Positions relative to the centroid, divided by the RMS radius (unitless).
    basis : {"projective", "affine"}

    Returns
    -------
    ndarray, shape (N, 2, k)
        ``B[i, :, j]``: the displacement (px) of sample ``i`` for a unit of component ``j``:
        ``t_u``, ``t_v`` (1 px along u, v), ``a_uu`` ``a_uv`` ``a_vu`` ``a_vv`` (the
        linear map ``A q``, px per radius), and for ``projective`` ``g_u``, ``g_v``
        (``-(g . q) q``: the first-order perspective terms of a homography, px per radius
        squared).
    """
    q = np.asarray(q, dtype=np.float64)
    k = len(BASES[basis])
    B = np.zeros((len(q), 2, k))
    B[:, 0, 0] = B[:, 1, 1] = 1.0
    B[:, 0, 2], B[:, 0, 3] = q[:, 0], q[:, 1]
    B[:, 1, 4], B[:, 1, 5] = q[:, 0], q[:, 1]
    if basis == "projective":
        B[:, :, 6] = -q * q[:, :1]
        B[:, :, 7] = -q * q[:, 1:]
    return B


def error_field(x, true_px, basis="projective", geometry=None):
    """The displacement (px) of the basis state ``x`` at the true positions ``true_px``.

    Parameters
    ----------
    x : ndarray, shape (k,)
        Components in the units of :func:`component_units`.
    true_px : ndarray, shape (N, 2), px
        Where the field is evaluated (contour samples or points of one frame).
    basis : {"projective", "affine"}
    geometry : tuple (centroid (2,), radius) or None
        The frame the field is expressed in; by default that of ``true_px``.

    Returns
    -------
    ndarray, shape (N, 2), px
    """
    centroid, radius = frame_geometry(true_px) if geometry is None else geometry
    q = (np.asarray(true_px, dtype=np.float64) - centroid) / radius
    return basis_fields(q, basis) @ np.asarray(x, dtype=np.float64)


def project_frame(true_px, error_px, basis="projective"):
    """Least-squares projection of one frame's error field on the basis.

    Parameters
    ----------
    true_px : ndarray, shape (N, 2), px
        The true contour samples of the frame.
    error_px : ndarray, shape (N, 2), px
        Tracked minus true, per sample; NaN rows are left out.
    basis : {"projective", "affine"}

    Returns
    -------
    x : ndarray, shape (k,)
        The components (units of :func:`component_units`).
    residual_sq : float
        Sum of squared residuals over the samples and both axes, px².
    dof : int
        ``2 N_finite - k``: the residual's degrees of freedom.
    energy_sq : float
        Sum of squared errors, px² (the residual's share of it is what the basis misses).
    radius : float
        RMS radius of the true contour, px.
    noise_gain : ndarray, shape (k,)
        ``diag((B^T B)^-1)``: the variance of ``x`` per unit variance (px²) of a white
        residual (the share of the residual the projection takes into ``x``).
    """
    true_px = np.asarray(true_px, dtype=np.float64)
    error_px = np.asarray(error_px, dtype=np.float64)
    ok = np.all(np.isfinite(error_px), axis=1) & np.all(np.isfinite(true_px), axis=1)
    k = len(BASES[basis])
    if 2 * ok.sum() <= k:
        raise ValueError(f"{ok.sum()} finite error samples; the {basis} basis needs more "
                         f"than {k // 2}")
    centroid, radius = frame_geometry(true_px[ok])
    if not radius > 0:
        raise ValueError("the true contour has zero radius")
    B = basis_fields((true_px[ok] - centroid) / radius, basis).reshape(-1, k)
    e = error_px[ok].reshape(-1)
    x = np.linalg.lstsq(B, e, rcond=None)[0]
    r = e - B @ x
    return x, float(r @ r), int(2 * ok.sum() - k), float(e @ e), radius, \
        np.diag(np.linalg.inv(B.T @ B))


# --------------------------------------------------------------------------- the model


def _array(value, shape, name):
    a = np.array(value, dtype=np.float64)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite numbers of shape {shape}, found "
                         f"shape {a.shape}")
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class ErrorModel:
    """A tracker's image error, fitted from a replay run (:func:`fit_error_model`).

    How it is fitted (:func:`fit_from_errors`):

    1. Frames. A frame is *lost* when the tracker failed on it (the scorer's ``failure``:
       no contour, or a mean error to the visible truth above the protocol's ``fail_px``),
       said it was lost (``status == "lost"``) or was skipped after a failure (the
       protocol's ``skip`` frames: no tracker ran). A frame where the tracker was
       (re)initialised on the true contour (``event == "init"``) has zero error by
       construction and is left out of the error series. The others are *tracked*.
    2. Projection. In each tracked frame the error field ``e_i = tracked_i - true_i``
       (N samples x 2, px, every sample of the contour the tracker reported, occluded
       ones included: the servo uses the whole contour) is projected by least squares on
       the basis of :func:`basis_fields`, about the true contour's sample centroid and in
       units of its RMS radius, so that the model transfers to another image size of the
       target. ``projective`` (default): translation ``t`` (px), linear part ``A``
       (px/radius) and first-order perspective terms ``g`` (px/radius²), 8 numbers;
       ``affine``: the first 6.
    3. Residual. ``sigma`` (px, per axis, isotropic and white) pools the squared
       residuals of all tracked frames over their degrees of freedom
       ``sum_k (2 N_k - k)``.
    4. Dynamics, over the stretches of consecutive tracked frames only (no pair spans a
       lost spell or a re-initialisation): ``mu`` the mean of the states, ``P``
       (stationary covariance) their covariance (moments, divided by the frame count),
       ``Phi = diag(phi)`` with ``phi_j`` the correlation of ``x_k,j - mu_j`` with
       ``x_{k-1},j - mu_j`` over the pairs (clipped to ``±PHI_MAX``) and
       ``Q = P - Phi P Phi`` (the innovation covariance that keeps ``P`` stationary).
       The residual's projection on the basis adds ``sigma² diag((BᵀB)⁻¹)`` of white
       variance to each frame's projected state; it is taken off the variances in ``P``
       and ``phi`` (without it ``P`` comes out inflated and ``phi`` pulled towards 0).
       Negative eigenvalues of ``P`` and ``Q``, if any, are set to 0.
    5. Lost spells: a two-state Markov chain fitted by its transition counts over
       consecutive frames: ``p_lose`` (tracked -> lost, per frame) and ``p_recover``
       (lost -> tracked; a spell lasts ``1 / p_recover`` frames on average). Without a
       lost frame ``p_lose = 0`` and ``p_recover = 1`` by convention.

    How it is applied (:class:`ErrorProcess`): the first frame is the tracker's
    initialisation on the true contour (exact); each stretch of tracked frames starts
    from ``x ~ N(mu, P)`` and goes on by the AR(1); after a lost spell the tracker is
    re-initialised on the true contour (one exact frame) when ``reinit``, as the replay
    protocol does.

    Attributes
    ----------
    basis : {"projective", "affine"}
    mean : ndarray, shape (k,)
        ``mu``, the bias, in :func:`component_units`.
    phi : ndarray, shape (k,)
        Diagonal of ``Phi``: lag-1 autocorrelation per frame (unitless).
    innovation_cov : ndarray, shape (k, k)
        ``Q``, units ``unit_i * unit_j``.
    stationary_cov : ndarray, shape (k, k)
        ``P``, units ``unit_i * unit_j``.
    residual_sigma_px : float
        Per-sample, per-axis standard deviation of the residual, px.
    p_lose : float
        Probability per frame to go from tracked to lost.
    p_recover : float
        Probability per frame to leave a lost spell.
    reinit : bool
        After a lost spell, one exact frame (re-initialisation on the truth).
    target_kind, source, tracker, dataset, scenario : str
        What was fitted: the dataset's ``target.kind``, the run folder, the tracker's name,
        the dataset folder and its scenario.
    radius_px : float
        Mean RMS radius of the true contour over the tracked frames, px.
    explained_fraction : float
        Share of the error energy (sum of squares) the basis explains.
    counts : dict
        ``frames``, ``tracked_frames``, ``pairs``, ``init_frames``, ``lost_frames``,
        ``lost_spells``.
    """

    basis: str
    mean: np.ndarray
    phi: np.ndarray
    innovation_cov: np.ndarray
    stationary_cov: np.ndarray
    residual_sigma_px: float
    p_lose: float
    p_recover: float
    reinit: bool = True
    target_kind: str = ""
    source: str = ""
    tracker: str = ""
    dataset: str = ""
    scenario: str = ""
    radius_px: float = float("nan")
    explained_fraction: float = float("nan")
    counts: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.basis not in BASES:
            raise ValueError(f"basis: expected one of {list(BASES)}, found {self.basis!r}")
        k = len(BASES[self.basis])
        for name, shape in (("mean", (k,)), ("phi", (k,)), ("innovation_cov", (k, k)),
                            ("stationary_cov", (k, k))):
            object.__setattr__(self, name, _array(getattr(self, name), shape, name))
        if np.any(np.abs(self.phi) >= 1.0):
            raise ValueError(f"phi: expected |phi| < 1 (a stationary AR(1)), found "
                             f"{self.phi.tolist()}")
        for name in ("innovation_cov", "stationary_cov"):
            _check_covariance(getattr(self, name), name)
        if not (np.isfinite(self.residual_sigma_px) and self.residual_sigma_px >= 0):
            raise ValueError(f"residual_sigma_px: expected a finite number >= 0, found "
                             f"{self.residual_sigma_px!r}")
        for name in ("p_lose", "p_recover"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name}: expected a probability in [0, 1], found {p!r}")

    @property
    def dim(self):
        """Number of components ``k`` of the state."""
        return len(BASES[self.basis])

    @property
    def lost_mean_frames(self):
        """Mean length of a lost spell, frames (``1 / p_recover``; inf: never recovers)."""
        return 1.0 / self.p_recover if self.p_recover > 0 else float("inf")

    @property
    def is_zero(self):
        """Whether the model never perturbs anything (no error, no lost frame)."""
        return (self.p_lose == 0 and self.residual_sigma_px == 0 and not np.any(self.mean)
                and not np.any(self.stationary_cov) and not np.any(self.innovation_cov))

    @classmethod
    def zero(cls, basis="projective", **meta):
        """The model of a perfect tracker (returns the truth unchanged)."""
        k = len(BASES[basis])
        return cls(basis, np.zeros(k), np.zeros(k), np.zeros((k, k)), np.zeros((k, k)),
                   0.0, 0.0, 1.0, **meta)

    def to_json(self):
        """A JSON-ready dict of the model, every parameter with its unit."""
        units = component_units(self.basis)
        cov_unit = "unit_i * unit_j (components' units, see 'components')"
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION,
            "fitted_from": {"run": self.source, "tracker": self.tracker,
                            "dataset": self.dataset, "scenario": self.scenario,
                            "target_kind": self.target_kind},
            "basis": self.basis,
            "components": [{"name": n, "unit": u} for n, u in zip(BASES[self.basis], units,
                                                                    strict=True)],
            "mean": {"value": self.mean.tolist(), "unit": units},
            "phi": {"value": self.phi.tolist(),
                    "unit": "1 (lag-1 autocorrelation per frame, diagonal Phi)"},
            "innovation_cov": {"value": self.innovation_cov.tolist(), "unit": cov_unit},
            "stationary_cov": {"value": self.stationary_cov.tolist(), "unit": cov_unit},
            "residual_sigma": {"value": self.residual_sigma_px, "unit": "px"},
            "lost_enter_prob": {"value": self.p_lose, "unit": "1/frame"},
            "lost_recover_prob": {"value": self.p_recover, "unit": "1/frame"},
            "lost_mean_frames": {"value": self.lost_mean_frames
                                 if self.p_recover > 0 else None, "unit": "frames",
                                 "note": "1 / lost_recover_prob (null: never recovers)"},
            "reinit_after_lost": self.reinit,
            "radius": {"value": _finite_or_none(self.radius_px), "unit": "px",
                       "note": "mean RMS radius of the fitted true contours"},
            "explained_fraction": {"value": _finite_or_none(self.explained_fraction),
                                   "unit": "1",
                                   "note": "share of the error energy the basis explains"},
            "counts": {k: int(v) for k, v in self.counts.items()},
        }

    @classmethod
    def from_json(cls, d):
        """The model of a :meth:`to_json` dict; InputError naming the field if malformed."""
        try:
            if not isinstance(d, dict) or d.get("format") != FORMAT:
                raise ValueError(f"format: expected {FORMAT!r}")
            if d.get("format_version") != FORMAT_VERSION:
                raise ValueError(f"format_version: expected {FORMAT_VERSION}, found "
                                 f"{d.get('format_version')!r}")
            src = d.get("fitted_from", {})

            def value(key):
                v = d[key]["value"]
                return float("nan") if v is None else v

            return cls(
                basis=d["basis"], mean=value("mean"), phi=value("phi"),
                innovation_cov=value("innovation_cov"), stationary_cov=value("stationary_cov"),
                residual_sigma_px=float(value("residual_sigma")),
                p_lose=float(value("lost_enter_prob")),
                p_recover=float(value("lost_recover_prob")),
                reinit=bool(d.get("reinit_after_lost", True)),
                target_kind=str(src.get("target_kind", "")), source=str(src.get("run", "")),
                tracker=str(src.get("tracker", "")), dataset=str(src.get("dataset", "")),
                scenario=str(src.get("scenario", "")),
                radius_px=float(value("radius")),
                explained_fraction=float(value("explained_fraction")),
                counts={k: int(v) for k, v in d.get("counts", {}).items()})
        except (KeyError, TypeError) as e:
            raise InputError(f"error model: field {e} missing or of the wrong type") from None
        except ValueError as e:
            raise InputError(f"error model: {e}") from None


def _finite_or_none(x):
    return float(x) if np.isfinite(x) else None


def _check_covariance(C, name):
    if not np.allclose(C, C.T, rtol=1e-9, atol=1e-15):
        raise ValueError(f"{name}: expected a symmetric matrix")
    w = np.linalg.eigvalsh(C)
    if w.min(initial=0.0) < -1e-9 * max(w.max(initial=0.0), 1e-300):
        raise ValueError(f"{name}: expected a positive semi-definite matrix, found an "
                         f"eigenvalue {w.min():.3g}")


# --------------------------------------------------------------------------- fitting


def _frame_states(lost, init):
    """Per frame: tracked (bool), and paired (bool: tracked with a tracked predecessor)."""
    tracked = ~lost & ~init
    paired = np.zeros_like(tracked)
    paired[1:] = tracked[1:] & tracked[:-1]
    return tracked, paired


def _markov(lost):
    """``(p_lose, p_recover, spells)`` of a lost/tracked sequence by transition counts."""
    a, b = lost[:-1], lost[1:]
    n_t, n_l = int((~a).sum()), int(a.sum())
    to_lost, to_tracked = int((~a & b).sum()), int((a & ~b).sum())
    p_lose = to_lost / n_t if n_t else 0.0
    p_recover = to_tracked / n_l if n_l else 1.0
    spells = int(lost[0]) + to_lost
    return p_lose, p_recover, spells


def _dynamics(X, paired_prev, noise_var):
    """``(mu, P, phi, Q)`` of the states ``X`` (n, k) of the tracked frames in order.

    ``paired_prev[i]``: state ``i`` follows state ``i - 1`` within a stretch;
    ``noise_var`` (n, k): the variance the white residual adds to each projected state
    (``sigma^2 diag((B^T B)^-1)``), white in time: it is taken off the variances (it would
    inflate ``P`` and pull ``phi`` towards 0), not off the lag-1 products.
    """
    mu = X.mean(axis=0)
    D = X - mu
    P = D.T @ D / len(X)
    P = _psd(P - np.diag(noise_var.mean(axis=0)))
    pair = paired_prev[1:]
    cur, prev = D[1:][pair], D[:-1][pair]
    num = np.sum(cur * prev, axis=0)
    den2 = (np.sum(cur**2, axis=0) - noise_var[1:][pair].sum(axis=0)) \
        * (np.sum(prev**2, axis=0) - noise_var[:-1][pair].sum(axis=0))
    phi = np.divide(num, np.sqrt(np.maximum(den2, 0.0)), out=np.zeros_like(num),
                    where=den2 > 0)
    phi = np.clip(phi, -PHI_MAX, PHI_MAX)
    Q = P - phi[:, None] * P * phi[None, :]
    return mu, P, phi, _psd(Q)


def _psd(C):
    """The symmetric matrix ``C`` with its negative eigenvalues set to 0."""
    C = 0.5 * (C + C.T)
    w, V = np.linalg.eigh(C)
    if w.min(initial=0.0) >= 0:
        return C
    C = (V * np.maximum(w, 0.0)) @ V.T
    return 0.5 * (C + C.T)


def _fit(frames, lost, init, basis, where, **meta):
    """Fit from ``frames``: an iterable of ``(true_px (N, 2), error_px (N, 2))`` for the
    tracked frames only (in order); ``lost``, ``init`` (T,) bool over all frames."""
    lost, init = np.asarray(lost, dtype=bool), np.asarray(init, dtype=bool) & ~np.asarray(
        lost, dtype=bool)
    tracked, paired = _frame_states(lost, init)
    n_tracked, n_pairs = int(tracked.sum()), int(paired.sum())
    for n, need, what in ((n_tracked, MIN_TRACKED_FRAMES, "tracked frames (neither an "
                           "initialisation nor lost)"),
                          (n_pairs, MIN_PAIRS, "pairs of consecutive tracked frames")):
        if n < need:
            raise InputError(f"{where}: {n} {what}; fitting an error model needs at least "
                             f"{need}")
    X, gains, res, dof, energy, radii = [], [], 0.0, 0, 0.0, []
    for true_px, error_px in frames:
        x, r, d, e, rad, gain = project_frame(true_px, error_px, basis)
        X.append(x)
        gains.append(gain)
        res, dof, energy = res + r, dof + d, energy + e
        radii.append(rad)
    X = np.array(X)
    if len(X) != n_tracked:
        raise ValueError(f"{len(X)} projected frames for {n_tracked} tracked ones")
    sigma = float(np.sqrt(res / dof)) if dof else 0.0
    mu, P, phi, Q = _dynamics(X, paired[tracked], sigma**2 * np.array(gains))
    p_lose, p_recover, spells = _markov(lost)
    counts = {"frames": len(lost), "tracked_frames": n_tracked, "pairs": n_pairs,
              "init_frames": int(init.sum()), "lost_frames": int(lost.sum()),
              "lost_spells": spells}
    return ErrorModel(basis, mu, phi, Q, P, sigma,
                      p_lose, p_recover, radius_px=float(np.mean(radii)),
                      explained_fraction=1.0 - res / energy if energy > 0 else 1.0,
                      counts=counts, **meta)


def fit_from_errors(true_contours, errors, lost, init=None, *, basis="projective",
                    where="errors", **meta):
    """Fit an :class:`ErrorModel` to per-frame contour errors (the pure fitting function).

    Parameters
    ----------
    true_contours : ndarray, shape (T, N, 2), px
        The true contour samples of each frame.
    errors : ndarray, shape (T, N, 2), px
        Tracked minus true contour per sample and frame (read on tracked frames only; NaN
        elsewhere is fine).
    lost : array_like of bool, shape (T,)
        Frames without a measurement (failed, lost or skipped).
    init : array_like of bool, shape (T,), optional
        Frames where the tracker was (re)initialised on the true contour: left out of the
        error series, they start a new stretch. None: none.
    basis : {"projective", "affine"}
    where : str
        Names the data in error messages.
    **meta
        ``reinit``, ``target_kind``, ``source``, ``tracker``, ``dataset``, ``scenario``:
        stored in the model.

    Returns
    -------
    ErrorModel

    Raises
    ------
    InputError
        Fewer than :data:`MIN_TRACKED_FRAMES` tracked frames or :data:`MIN_PAIRS` pairs.
    """
    lost = np.asarray(lost, dtype=bool)
    init = np.zeros_like(lost) if init is None else np.asarray(init, dtype=bool)
    if lost.shape != (len(true_contours),) or init.shape != lost.shape \
            or np.shape(errors) != np.shape(true_contours):
        raise ValueError(f"expected true_contours and errors of one shape (T, N, 2) and "
                         f"lost, init (T,); found {np.shape(true_contours)}, "
                         f"{np.shape(errors)}, {lost.shape}, {init.shape}")
    tracked, _ = _frame_states(lost, init & ~lost)
    frames = ((true_contours[k], errors[k]) for k in np.flatnonzero(tracked))
    return _fit(frames, lost, init, basis, where, **meta)


# --------------------------------------------------------------------------- run folders


def _read_run_folder(run_dir):
    from vsreplay.replay.scoring import is_run_folder, read_run

    if not is_run_folder(run_dir):
        raise InputError(f"{run_dir}: not a vsreplay replay run folder (run.json with a "
                         f"metric_spec_version, beside frames.parquet)")
    run, df = read_run(run_dir)
    for col in ("event", "status", "failure"):
        if col not in df:
            raise InputError(f"{Path(run_dir) / 'frames.parquet'}: column '{col}' missing")
    return run, df


def _open_run_dataset(run_dir, run):
    from vsreplay.dataset import open_dataset
    from vsreplay.fileio import sha256_file

    d = run.get("dataset") if isinstance(run.get("dataset"), dict) else {}
    if d.get("kind") == "image folder":
        raise InputError(f"replay run {run_dir}: scored on an image folder without truth "
                         f"({d.get('path')}); an error model needs a dataset's true contours")
    path = d.get("path")
    if not isinstance(path, str) or not (Path(path) / "manifest.json").is_file():
        raise InputError(f"replay run {run_dir}: its dataset {path} is missing (run.json "
                         f"field 'dataset.path')")
    try:
        ds = open_dataset(path)
    except DatasetError as e:
        raise InputError(f"replay run {run_dir}: its dataset cannot be read: {e}") from None
    want = d.get("manifest_sha256")
    if want is not None and sha256_file(Path(path) / "manifest.json") != want:
        raise InputError(f"replay run {run_dir}: its dataset {path} changed since the run "
                         f"(the sha256 of manifest.json differs from run.json's "
                         f"'dataset.manifest_sha256'): score it again")
    if not ds.manifest["target"]["planar"]:
        raise InputError(f"replay run {run_dir}: the dataset's target "
                         f"'{ds.manifest['target']['kind']}' has no contour")
    from vsreplay.dataset import validate_dataset

    try:
        validate_dataset(ds)  # its truth is what the errors are measured against
    except DatasetError as e:
        raise InputError(f"replay run {run_dir}: its dataset does not validate: {e}") \
            from None
    return ds


def run_frame_masks(df):
    """``(lost, init)`` (T,) bool of a run's frame table (see :class:`ErrorModel`, 1.)."""
    event = df["event"].to_numpy()
    lost = df["failure"].to_numpy(dtype=bool) | (df["status"].to_numpy() == "lost") \
        | (event == "skip")
    return lost, (event == "init") & ~lost


def fit_error_model(run_dir, basis="projective"):
    """Fit the :class:`ErrorModel` of a replay run folder against its dataset's truth.

    Parameters
    ----------
    run_dir : str or Path
        A replay run folder (``run.json``, ``frames.parquet``, ``contours.npy``).
    basis : {"projective", "affine"}

    Returns
    -------
    ErrorModel

    Raises
    ------
    InputError
        Naming the folder: not a replay run folder, a run without truth (an image folder),
        its dataset missing, changed since the run or without a contour, contours of
        another shape, or too few tracked frames to fit.
    """
    from vsreplay.dataset.reader import open_npy, release_pages

    run_dir = Path(run_dir)
    run, df = _read_run_folder(run_dir)
    ds = _open_run_dataset(run_dir, run)
    T, N = ds.n_frames, ds.n_samples
    if len(df) != T:
        raise InputError(f"{run_dir / 'frames.parquet'}: {len(df)} rows for the dataset's "
                         f"{T} frames")
    try:
        tracked_px = open_npy(run_dir / "contours.npy", "<f8", (T, N, 2))
    except DatasetError as e:
        raise InputError(f"replay run {run_dir}: {e}") from None
    uv, _ = ds.contours()
    lost, init = run_frame_masks(df)
    tracked, _ = _frame_states(lost, init)

    reach = 10.0 * float(np.hypot(ds.camera.width, ds.camera.height))  # px

    def frames():
        for i, k in enumerate(np.flatnonzero(tracked)):
            if i % 32 == 31:
                release_pages(uv, tracked_px)
            true_px, seen = np.array(uv[k]), np.array(tracked_px[k])
            if not np.all(np.abs(seen) <= reach):  # NaN, inf or absurd: not what was scored
                raise InputError(f"replay run {run_dir}: contours.npy: frame {k} is tracked "
                                 f"(frames.parquet) but its contour is not finite or lies "
                                 f"more than {reach:.0f} px from the image")
            yield true_px, seen - true_px

    reinit = not str(run.get("protocol", {}).get("reinit", "")).startswith("none")
    return _fit(frames(), lost, init, basis, f"replay run {run_dir}", reinit=reinit,
                target_kind=ds.manifest["target"]["kind"], source=str(run_dir.resolve()),
                tracker=str(run["tracker"]["name"]), dataset=str(ds.path.resolve()),
                scenario=str(ds.manifest["scenario"]))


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
