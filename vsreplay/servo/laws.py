"""The control laws of both seed papers: ``v = -λ L̂⁺ e`` with ``e = s - s*``.

A law names its features (computed from a :class:`~vsreplay.servo.measure.Measurement`),
their interaction matrix and what the target must offer (points, a stereo rig, a planar
outline). ``L̂`` is the interaction matrix at the current value, at the desired one, or
their mean (:func:`interaction_estimate`). Rows whose error is not finite (a point not
measured) are left out of the screw.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np

from vsreplay.errors import InputError
from vsreplay.features import (
    features_2half_d,
    interaction_matrix_2half_d,
    moment_interaction_matrix,
    normalized_area,
    normalized_features,
    thetau_interaction_matrix,
)
from vsreplay.features.moment_invariants import (
    invariant_pair,
    moment_invariant_features,
    moment_invariant_interaction_matrix,
    orientation,
    plane_coefficients,
    polygon_centred_moments,
)
from vsreplay.features.points import point_interaction_matrix
from vsreplay.features.points3d import (
    depth_point_features,
    depth_point_interaction_matrix,
    point3d_features,
    point3d_interaction_matrix,
)
from vsreplay.features.pose import (
    pbvs_camera_features,
    pbvs_camera_interaction_matrix,
    pbvs_object_features,
    pbvs_object_interaction_matrix,
    pose_fp_features,
    pose_fp_interaction_matrix,
)
from vsreplay.features.stereo import disparity_features, disparity_interaction_matrix
from vsreplay.geometry.homography import decompose_homography
from vsreplay.servo.catalogue import LAW_INFO

INTERACTIONS = ("current", "desired", "mean")


class StepCache:
    """What a law's features computed from one measurement, kept for its interaction
    matrix of the same step (the one mutable part of a :class:`Context`)."""

    def __init__(self):
        self._kept = {}

    def shared(self, key, meas, compute):
        """``compute()`` of the Measurement ``meas``, done once for the features and the
        interaction matrix of one step: kept under ``key`` with ``meas`` itself (the same
        object, not an equal one), recomputed for any other measurement."""
        kept = self._kept.get(key)
        if kept is not None and kept[0] is meas:
            return kept[1]
        value = compute()
        self._kept[key] = (meas, value)
        return value


@dataclass(frozen=True)
class Context:
    """What a law knows besides the current measurement: the scene, the exact desired
    measurement and constants derived from it once (fixed); ``cache`` keeps what a law's
    features computed from the last measurement for its interaction matrix."""

    scene: object
    desired: object
    constants: dict = field(default_factory=dict)
    cache: StepCache = field(default_factory=StepCache, compare=False, repr=False)


def _shared(ctx, key, meas, compute):
    """``ctx.cache.shared(key, meas, compute)``: see :meth:`StepCache.shared`."""
    return ctx.cache.shared(key, meas, compute)


@dataclass(frozen=True)
class Law:
    """One control law.

    Attributes
    ----------
    name, description, reference : str
    needs : {"points", "stereo", "planar"}
        What the target must offer.
    default_interaction : {"current", "desired", "mean"}
    features : callable ``(meas, ctx) -> s`` (k,) or None when it cannot be computed
    interaction : callable ``(meas, s, ctx) -> L`` (k, 6)
    units : str
        Units of the features, for reports.
    feature_names : tuple of str
        The features' names, for reports; with ``per_point`` those of one point, numbered
        for each (``x1, y1, x2, y2, ...``).
    """

    name: str
    description: str
    reference: str
    needs: str
    default_interaction: str
    features: Callable
    interaction: Callable
    units: str
    prepare: Callable | None = None
    error: Callable | None = None
    feature_names: tuple = ()
    per_point: bool = False

    def names_for(self, k):
        """The names of ``k`` features of this law (``e0, e1, ...`` where it has none)."""
        names = list(self.feature_names)
        if self.per_point and names and k % len(names) == 0:
            names = [f"{n}{i + 1}" for i in range(k // len(names)) for n in names]
        return names if len(names) == k else [f"e{i}" for i in range(k)]

    def error_of(self, s, s_star):
        """``e = s - s*`` (or the law's own difference, e.g. an angle wrapped)."""
        return s - s_star if self.error is None else self.error(s, s_star)


# --------------------------------------------------------------------------- IBVS


def _ibvs_features(meas, ctx):
    if meas.points_px is None:
        return None
    return ctx.scene.camera.pixel_to_normalized(meas.points_px).reshape(-1)


def _ibvs_interaction(meas, s, ctx):
    if meas.points_cam is None:
        raise Unavailable("no depth estimate of the points")
    return point_interaction_matrix(s, meas.points_cam[:, 2])


class Unavailable(Exception):
    """A feature or interaction matrix cannot be computed from this measurement."""


# --------------------------------------------------------------------------- seed 000


def _planar_constants(ctx):
    d = ctx.desired
    cam = ctx.scene.camera
    obj2des = d.obj2cam
    # Z* of the target plane at the desired pose (parallel: the depth of every point)
    depth = float(obj2des[2, 3])
    ref_px = d.contour_px
    centroid_obj = ctx.scene.contour_obj.mean(axis=0)
    ref_point_cam = obj2des[:3, :3] @ centroid_obj + obj2des[:3, 3]
    ref_point_px = cam.project(ref_point_cam)[0]
    n_d = obj2des[:3, 2]
    return {"area_desired": normalized_area(ref_px, cam), "depth_desired": depth,
            "plane_distance_desired": float(n_d @ obj2des[:3, 3]),
            "reference_px": ref_point_px, "reference_depth": float(ref_point_cam[2]),
            "reference_points_px": ref_px[:: max(1, len(ref_px) // 16)]}


def _moments(meas, ctx):
    return _shared(ctx, "moments", meas, lambda: _moments_of(meas, ctx))


def _moments_of(meas, ctx):
    c = ctx.constants
    contour = meas.contour_px
    if contour is None:
        return None
    contour = contour[np.all(np.isfinite(contour), axis=1)]
    if len(contour) < 3:
        return None
    return normalized_features(contour, ctx.scene.camera, c["area_desired"], c["depth_desired"])


def _hybrid_features(meas, ctx):
    m = _moments(meas, ctx)
    if m is None or meas.G is None:
        return None
    dec = decompose_homography(meas.G, ctx.scene.camera, ctx.constants["reference_points_px"])
    return np.concatenate([m.s, dec.current2desired_thetau])


def _hybrid_interaction(meas, s, ctx):
    m = _moments(meas, ctx)
    return np.vstack([moment_interaction_matrix(m), thetau_interaction_matrix(s[3:])])


def _twohalf(meas, ctx):
    c = ctx.constants
    return _shared(ctx, "2half-d", meas, lambda: features_2half_d(
        meas.G, ctx.scene.camera, c["reference_px"], c["reference_depth"],
        c["reference_points_px"]))


def _twohalf_features(meas, ctx):
    return None if meas.G is None else _twohalf(meas, ctx).s


def _twohalf_interaction(meas, s, ctx):
    return interaction_matrix_2half_d(_twohalf(meas, ctx))


# --------------------------------------------------------------------------- seed 001


def _depth_features(meas, ctx):
    """(u Z, v Z, Z) per point from the measured pixels and the estimated depths."""
    if meas.points_px is None or meas.points_cam is None:
        return None
    cam = ctx.scene.camera
    p = cam.backproject(meas.points_px, meas.points_cam[:, 2])
    return depth_point_features(p, cam.K)


def _depth_interaction(meas, s, ctx):
    return depth_point_interaction_matrix(s, ctx.scene.camera.K)


def _points3d_features(meas, ctx):
    return None if meas.points_cam is None else point3d_features(meas.points_cam)


def _points3d_interaction(meas, s, ctx):
    return point3d_interaction_matrix(s)


def _disparity_features(meas, ctx):
    if meas.points_px is None or meas.points_right_px is None:
        return None
    return disparity_features(meas.points_px, meas.points_right_px)


def _disparity_interaction(meas, s, ctx):
    return disparity_interaction_matrix(s, ctx.scene.stereo, frame="left")


def _pose_law(features, interaction):
    def f(meas, ctx):
        return None if meas.obj2cam is None else features(meas.obj2cam, ctx.desired.obj2cam)

    def li(meas, s, ctx):
        if meas.obj2cam is None:
            raise Unavailable("no pose estimate")
        return interaction(meas.obj2cam, ctx.desired.obj2cam)
    return f, li


def _pose_fp_features(meas, ctx):
    if meas.obj2cam is None:
        return None
    return pose_fp_features(meas.obj2cam, ctx.desired.obj2cam, ctx.scene.points_obj)


def _pose_fp_interaction(meas, s, ctx):
    if meas.obj2cam is None:
        raise Unavailable("no pose estimate")
    return pose_fp_interaction_matrix(meas.obj2cam, ctx.desired.obj2cam, ctx.scene.points_obj)


_PBVS = _pose_law(pbvs_camera_features, pbvs_camera_interaction_matrix)
_PBVS_CTO = _pose_law(lambda c, d: pbvs_object_features(c, d, rotation="current2desired"),
                      lambda c, d: pbvs_object_interaction_matrix(c, d,
                                                                  rotation="current2desired"))


# --------------------------------------------------------------------------- moments


def _moment_xy(meas, ctx):
    c = meas.contour_px
    if c is None:
        return None
    c = c[np.all(np.isfinite(c), axis=1)]
    return ctx.scene.camera.pixel_to_normalized(c) if len(c) >= 3 else None


def _moment_constants(ctx):
    """:func:`_planar_constants` and the pair of features for ω_x, ω_y, chosen once at the
    desired view (``"c"``: c1, c2; ``"s"``: S_x, S_y for a symmetric view), with the
    desired orientation α* (rad, in (-π/2, π/2]) about which an ``"s"`` α is kept."""
    c = _planar_constants(ctx)
    xy = _moment_xy(ctx.desired, ctx)
    if xy is None:
        raise InputError("law 'moments': the desired view has no contour")
    mu = polygon_centred_moments(xy, 3)
    c["invariant_pair"] = invariant_pair(mu)
    c["alpha_desired"] = orientation(mu)
    return c


def _invariant_features(meas, ctx):
    xy = _moment_xy(meas, ctx)
    if xy is None:
        return None
    c = ctx.constants
    pair = c["invariant_pair"]
    s = moment_invariant_features(xy, c["area_desired"], c["depth_desired"], pair)
    if pair == "c":
        s[5] = _oriented(s[5], polygon_centred_moments(xy, 3))
    else:
        s[5] = _modulo_pi(s[5], c["alpha_desired"])
    return s


def _modulo_pi(alpha, alpha_desired):
    """α (rad) as the one of α + kπ nearest α*, in [α* - π/2, α* + π/2): for a symmetric
    region α and α + π are the same view, so ``s - s*`` is the difference modulo π."""
    return alpha_desired + (alpha - alpha_desired + 0.5 * np.pi) % np.pi - 0.5 * np.pi


def _oriented(alpha, mu):
    """α in (-π, π]: the axis of inertia (defined modulo π) pointed by the sign of the
    third-order moment along it (the region's skewness), as Chaumette 2004 suggests; a
    centro-symmetric region has none, and keeps the ambiguity."""
    c, s = np.cos(alpha), np.sin(alpha)
    mu30 = c**3 * mu[3, 0] + 3 * c * c * s * mu[2, 1] + 3 * c * s * s * mu[1, 2] + s**3 * mu[0, 3]
    return alpha + np.pi if mu30 < 0 else alpha


def _plane(meas, ctx):
    """``1/Z = A x + B y + C`` of the target plane in the current camera: from the pose
    where there is one, else from the homography (normal R n*, distance det(H) d*)."""
    if meas.obj2cam is not None:
        return plane_coefficients(meas.obj2cam)
    if meas.G is None:
        raise Unavailable("no plane estimate")
    dec = decompose_homography(meas.G, ctx.scene.camera, ctx.constants["reference_points_px"])
    n = dec.desired2current_R @ dec.normal_desired
    d = dec.distance_ratio * ctx.constants["plane_distance_desired"]
    return n / d


def _invariant_error(s, s_star):
    """``s - s*`` with the orientation's difference wrapped to (-π, π] (pair ``"s"``: α is
    already within π/2 of α*, :func:`_modulo_pi`, so the difference is modulo π)."""
    e = s - s_star
    e[5] = -((-e[5] + np.pi) % (2 * np.pi) - np.pi)
    return e


def _invariant_interaction(meas, s, ctx):
    c = ctx.constants
    return moment_invariant_interaction_matrix(_moment_xy(meas, ctx), _plane(meas, ctx),
                                               c["area_desired"], c["depth_desired"],
                                               c["invariant_pair"])


# --------------------------------------------------------------------------- registry

LAWS = {}


def register(law):
    """Add a law to :data:`LAWS` (its name must be new)."""
    if law.name in LAWS:
        raise ValueError(f"law {law.name!r} registered twice")
    LAWS[law.name] = law
    return law


def _law(name, *, features, interaction, default_interaction, units, **kw):
    """Register law ``name``: its needs, description, reference and feature names are
    :data:`vsreplay.servo.catalogue.LAW_INFO`'s (what ``servo list`` shows), its numerics
    these."""
    needs, description, reference, names, per_point = LAW_INFO[name]
    return register(Law(name=name, description=description, reference=reference,
                        needs=needs, default_interaction=default_interaction,
                        features=features, interaction=interaction, units=units,
                        feature_names=names, per_point=per_point, **kw))


_law("ibvs", features=_ibvs_features, interaction=_ibvs_interaction,
     default_interaction="current", units="normalised image coordinates")
_law("hybrid", features=_hybrid_features, interaction=_hybrid_interaction,
     default_interaction="desired", units="m, m, m, rad", prepare=_planar_constants)
_law("2half-d", features=_twohalf_features, interaction=_twohalf_interaction,
     default_interaction="current", units="1, 1, 1, rad", prepare=_planar_constants)
_law("points-depth", features=_depth_features, interaction=_depth_interaction,
     default_interaction="current", units="px m, px m, m")
_law("disparity", features=_disparity_features, interaction=_disparity_interaction,
     default_interaction="current", units="1, 1, 1/px")
_law("points3d", features=_points3d_features, interaction=_points3d_interaction,
     default_interaction="current", units="m")
_law("pose-fp", features=_pose_fp_features, interaction=_pose_fp_interaction,
     default_interaction="current", units="m, rad")
_law("pbvs", features=_PBVS[0], interaction=_PBVS[1], default_interaction="current",
     units="m, rad")
_law("pbvs-cto", features=_PBVS_CTO[0], interaction=_PBVS_CTO[1],
     default_interaction="current", units="m, rad")
_law("moments", features=_invariant_features, interaction=_invariant_interaction,
     default_interaction="desired", units="m, m, m, 1, 1, rad", prepare=_moment_constants,
     error=_invariant_error)


def get_law(name):
    """The law called ``name``; InputError listing the known ones."""
    try:
        return LAWS[name]
    except KeyError:
        raise InputError(f"law {name!r}: no such law; known: {', '.join(sorted(LAWS))}") from None


def check_fits(law, scene):
    """InputError unless ``scene`` offers what ``law`` needs."""
    if law.needs == "planar" and not scene.planar:
        raise InputError(f"law {law.name!r} needs a planar target with an outline (moments, "
                         f"homography); the target '{scene.kind}' has none")
    if law.needs in ("points", "stereo") and not scene.has_points:
        raise InputError(f"law {law.name!r} needs point features (dots or corners); the target "
                         f"'{scene.kind}' has none")
    if law.needs == "stereo" and scene.stereo is None:
        raise InputError(f"law {law.name!r} needs a stereo rig ([stereo] in the scenario); "
                         f"'{scene.kind}' is seen by one camera")


# --------------------------------------------------------------------------- the screw


def interaction_estimate(L_current, L_desired, which):
    """``L̂``: the current, the desired or the mean interaction matrix (k, 6)."""
    if which == "current":
        return L_current
    if which == "desired":
        return L_desired
    return 0.5 * (L_current + L_desired)


def screw(L_hat, error, gain):
    """``v = -λ L̂⁺ e`` (6,) over the rows with a finite error.

    Parameters
    ----------
    L_hat : ndarray, shape (k, 6), float64
    error : ndarray, shape (k,), float64
    gain : float
        λ, 1/s.

    Returns
    -------
    v : ndarray, shape (6,), float64, m/s and rad/s
    rank : int
        Rank of ``L̂`` over those rows (< 6: the screw is the minimum-norm one).
    """
    sol, rank = _least_squares(np.asarray(L_hat, dtype=np.float64),
                               np.asarray(error, dtype=np.float64))
    return -gain * sol, rank


#: Above this ratio ``|r_66| / |r_11|`` of a column-pivoted QR of ``L̂`` (k >= 6 rows),
#: ``σ_min / σ_max > 1e-8 / 52.5 > 1e-10``: ``σ_min >= 3 |r_66| / sqrt(4^6 + 35)``
#: (Faddeev, Kublanovskaya and Faddeeva's bound for a pivoted QR) and ``σ_max <= sqrt(6)
#: |r_11|`` (``|r_11|`` is the largest column norm), so gelsd's rank would be 6 and its
#: solution the unique least-squares one, the QR's.
_FULL_RANK_RATIO = 1e-8


@numba.njit(cache=True)
def _least_squares(L, e):
    """Minimum-norm least-squares solution of ``L x = e`` over the rows where ``e`` and
    ``L`` are finite, and the rank of ``L`` there (singular values below 1e-10 of the
    largest dropped, as LAPACK's gelsd with that ``rcond``); ``(zeros(6), 0)`` when no row
    is finite.

    A matrix of 6 or more rows that a column-pivoted QR proves of full rank
    (:data:`_FULL_RANK_RATIO`) is solved by that QR (the unique solution, cheaper than
    an SVD); any other by gelsd (``np.linalg.lstsq``).

    Parameters
    ----------
    L : ndarray, shape (k, 6), float64
    e : ndarray, shape (k,), float64

    Returns
    -------
    x : ndarray, shape (6,), float64
    rank : int
    """
    ok = np.isfinite(e)
    for i in range(len(e)):
        for j in range(6):
            ok[i] = ok[i] and np.isfinite(L[i, j])
    if not ok.any():
        return np.zeros(6), 0
    if ok.sum() >= 6:
        x, full = _pivoted_qr_solve(L[ok], e[ok])  # copies: the QR overwrites them
        if full:
            return x, 6
    x, _, rank, _ = np.linalg.lstsq(L[ok], e[ok], rcond=1e-10)
    return x, rank


@numba.njit(cache=True)
def _pivoted_qr_solve(A, b):
    """Least squares ``A x = b`` by Householder QR with column pivoting (Businger-Golub).

    Parameters
    ----------
    A : ndarray, shape (m, n), float64, m >= n (changed: becomes R and the reflectors)
    b : ndarray, shape (m,), float64 (changed: becomes Q^T b)

    Returns
    -------
    x : ndarray, shape (n,), float64
        The solution, or zeros when not ``full``.
    full : bool
        ``|r_nn| > _FULL_RANK_RATIO |r_11|``: full rank, ``x`` valid.
    """
    m, n = A.shape
    perm = np.arange(n)
    for k in range(n):
        p, best = k, -1.0  # the remaining column of largest norm below row k
        for j in range(k, n):
            s = 0.0
            for i in range(k, m):
                s += A[i, j] * A[i, j]
            if s > best:
                p, best = j, s
        if p != k:
            for i in range(m):
                A[i, k], A[i, p] = A[i, p], A[i, k]
            perm[k], perm[p] = perm[p], perm[k]
        alpha = -math.sqrt(best) if A[k, k] > 0 else math.sqrt(best)
        if alpha == 0.0:
            return np.zeros(n), False
        v0 = A[k, k] - alpha  # the reflector (v0, A[k+1:, k]), H = I - 2 v v^T / v^T v
        vv = v0 * v0
        for i in range(k + 1, m):
            vv += A[i, k] * A[i, k]
        A[k, k] = alpha
        for j in range(k + 1, n):
            _reflect(A[:, j], A[:, k], v0, vv, k)
        _reflect(b, A[:, k], v0, vv, k)
    if not abs(A[n - 1, n - 1]) > _FULL_RANK_RATIO * abs(A[0, 0]):
        return np.zeros(n), False
    z = np.empty(n)
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= A[k, j] * z[j]
        z[k] = s / A[k, k]
    x = np.empty(n)
    for k in range(n):
        x[perm[k]] = z[k]
    return x, True


@numba.njit(cache=True)
def _reflect(y, col, v0, vv, k):
    """``y[k:] -= 2 v (v . y[k:]) / vv`` for the reflector ``v = (v0, col[k+1:])``."""
    d = v0 * y[k]
    for i in range(k + 1, len(y)):
        d += col[i] * y[i]
    f = 2.0 * d / vv
    y[k] -= f * v0
    for i in range(k + 1, len(y)):
        y[i] -= f * col[i]
