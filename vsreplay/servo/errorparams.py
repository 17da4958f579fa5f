"""A fitted error model's parameters (:class:`ErrorModel`): their checks, their JSON form."""

from dataclasses import dataclass, field

import numpy as np

from vsreplay.errors import InputError
from vsreplay.servo.errorbasis import BASES, component_units

FORMAT = "vsreplay-error-model"
FORMAT_VERSION = 1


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
