"""Visual features for servoing: image moments of a contour and θu from a homography.

Pure functions, no state. The features are those of Section III of the shape
tracking paper (seed ``000``, corrected by ERRATA items 3-6):

* translation: the normalised area and centroid ``s = (x_n, y_n, a_n)`` with
  ``a_n = Z* sqrt(a*/a)``, ``x_n = a_n x_g``, ``y_n = a_n y_g``, all computed in
  **normalised** image coordinates (``x = (u - c_x)/f_x``, ``y = (v - c_y)/f_y``);
* rotation: θu of the rotation between the desired and the current camera,
  extracted from the Euclidean homography ``H = K^-1 G K`` (desired -> current);
* optionally the 2½-D features of Malis et al.: ``(x, y, log(Z/Z*), θu)`` of a
  reference point.

Conventions
-----------
* Velocity screw ``v = (v_x, v_y, v_z, ω_x, ω_y, ω_z)`` (m/s, rad/s) of the
  **current** camera, expressed in the current camera frame (a body twist: a
  camera pose evolves as ``cam2world(t + dt) = cam2world(t) @ se3.exp(v dt)``).
  Every interaction matrix ``L`` here gives ``ds/dt = L @ v``.
* Rotations are named by direction (``A2B`` maps coordinates in A into B).
  :func:`decompose_homography` returns ``desired2current_R`` (``cRc*``, the
  rotation of ``H = R + t n^T / d*``) and ``current2desired_thetau``: θu of
  ``current2desired_R = desired2current_R.T`` (``c*Rc``, the current camera's
  orientation seen from the desired one). That θu is the servo feature by
  default; its interaction matrix is ``[0 | I + θ/2 [u]x + ...]``
  (:func:`thetau_interaction_matrix`, convention ``"current2desired"``).
* Homographies map the desired view to the current view (CONVENTIONS.md).
"""

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "HomographyDecomposition",
    "MomentFeatures",
    "PolygonMoments",
    "TwoHalfDFeatures",
    "decompose_homography",
    "depth_ratio",
    "features_2half_d",
    "homography_solutions",
    "interaction_matrix_2half_d",
    "moment_interaction_matrix",
    "normalize_euclidean_homography",
    "normalized_area",
    "normalized_features",
    "polygon_moments",
    "thetau_interaction_matrix",
]

THETAU_CONVENTIONS = ("current2desired", "desired2current")

# OpenCV's decomposeHomographyMat treats H as a pure rotation (one solution,
# R = H, not orthonormal) when max |H^T H - I| < 1e-3, i.e. for |t/d| below
# about 5e-4: the closed form below takes over there.
_CV_ROTATION_BRANCH = 1e-3
# Below this gap between the extreme eigenvalues of H^T H (|t/d| ~ 1e-13) the
# motion is a pure rotation to double precision: R is the polar factor of H.
_PURE_ROTATION_GAP = 1e-13


# --------------------------------------------------------------------------- checks


def _array(value, shape, name):
    """``value`` as a finite float64 array of ``shape`` (``None`` = any length) or ValueError."""
    a = np.asarray(value, dtype=np.float64)
    ok = a.ndim == len(shape) and all(
        s is None or s == n for s, n in zip(shape, a.shape, strict=True))
    if not ok:
        dims = ["N" if s is None else str(s) for s in shape]
        want = f"({dims[0]},)" if len(dims) == 1 else "(" + ", ".join(dims) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite values, got non-finite entries")
    return a


def _positive(value, name, unit):
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name}: expected a finite value > 0 {unit}, got {value}")
    return value


# --------------------------------------------------------------------------- moments


@dataclass(frozen=True)
class PolygonMoments:
    """Moments of order 0 to 2 of the region inside a closed polygon.

    All in the units of the polygon's coordinates (``L``): normalised image
    coordinates are unitless, pixels give px, px², px⁴.

    Attributes
    ----------
    a : float
        Area, ``L²``, > 0 (independent of the vertex order).
    x_g, y_g : float
        Centroid, ``L``.
    mu20, mu11, mu02 : float
        Centred second-order moments ``∫∫ (x - x_g)^i (y - y_g)^j dx dy``, ``L⁴``.
    """

    a: float
    x_g: float
    y_g: float
    mu20: float
    mu11: float
    mu02: float


def polygon_moments(xy):
    """Area, centroid and centred second-order moments of a polygon (Green's theorem).

    Exact for the region bounded by the straight edges between consecutive
    vertices (the last vertex joins the first). The result does not depend on
    the orientation (clockwise or not) nor on the starting vertex. For a
    self-intersecting polygon the region is counted with its winding number
    (sign fixed so that the total area is positive).

    Parameters
    ----------
    xy : array_like, shape (N, 2), float, N >= 3
        Vertices, any length unit ``L`` (normalised coordinates or px). A
        repeated closing vertex is allowed (it adds a zero-length edge).

    Returns
    -------
    PolygonMoments

    Raises
    ------
    ValueError
        Bad shape, fewer than 3 vertices, non-finite values, or zero area.
    """
    p = _array(xy, (None, 2), "xy")
    if p.shape[0] < 3:
        raise ValueError(f"xy: expected at least 3 vertices, got {p.shape[0]}")
    # Moments about the vertex mean, then shifted: avoids the cancellation of
    # raw moments far from the origin (centred moments do not depend on it).
    origin = p.mean(axis=0)
    x, y = (p - origin).T
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    c = x * y1 - x1 * y
    m00 = c.sum() / 2.0
    scale = np.abs(c).sum() / 2.0
    if scale == 0.0 or abs(m00) <= 1e-14 * scale:
        raise ValueError(f"xy: expected a polygon of non-zero area, got area {m00}")
    m10 = ((x + x1) * c).sum() / 6.0
    m01 = ((y + y1) * c).sum() / 6.0
    m20 = ((x * x + x * x1 + x1 * x1) * c).sum() / 12.0
    m02 = ((y * y + y * y1 + y1 * y1) * c).sum() / 12.0
    m11 = ((x * y1 + 2.0 * x * y + 2.0 * x1 * y1 + x1 * y) * c).sum() / 24.0
    xg, yg = m10 / m00, m01 / m00
    # Dividing by m00 makes x_g, y_g orientation-free; the sign of m00 is that
    # of every raw moment, so multiplying by sign(m00) makes them positive-area.
    sgn = np.sign(m00)
    return PolygonMoments(
        a=float(abs(m00)),
        x_g=float(xg + origin[0]),
        y_g=float(yg + origin[1]),
        mu20=float(sgn * (m20 - m00 * xg * xg)),
        mu11=float(sgn * (m11 - m00 * xg * yg)),
        mu02=float(sgn * (m02 - m00 * yg * yg)),
    )


@dataclass(frozen=True)
class MomentFeatures:
    """Normalised area and centroid features of a contour, with its moments.

    Attributes
    ----------
    s : ndarray, shape (3,), float64, m
        ``(x_n, y_n, a_n)``: ``a_n = Z* sqrt(a*/a)``, ``x_n = a_n x_g``,
        ``y_n = a_n y_g`` (the paper's ``s_x, s_y, s_a``, Eq. (11)). For a
        target plane parallel to the image, ``a_n`` is the depth ``Z`` and
        ``(x_n, y_n, a_n)`` the 3-D centroid of the target in the camera frame.
    a : float
        Area in normalised image coordinates (unitless).
    x_g, y_g : float
        Centroid, normalised image coordinates (unitless).
    mu20, mu11, mu02 : float
        Centred second-order moments, normalised coordinates (unitless).
    n20, n11, n02 : float
        ``n_ij = mu_ij / a`` (unitless), as in ERRATA item 3.
    """

    s: np.ndarray
    a: float
    x_g: float
    y_g: float
    mu20: float
    mu11: float
    mu02: float
    n20: float
    n11: float
    n02: float

    @property
    def x_n(self):
        """``a_n x_g``, m."""
        return float(self.s[0])

    @property
    def y_n(self):
        """``a_n y_g``, m."""
        return float(self.s[1])

    @property
    def a_n(self):
        """``Z* sqrt(a*/a)``, m."""
        return float(self.s[2])


def normalized_area(contour_px, camera):
    """Area of a contour in normalised image coordinates (unitless): ``a*`` for the desired view.

    Parameters
    ----------
    contour_px : array_like, shape (N, 2), float, px
    camera : vsreplay.synth.camera.PinholeCamera
    """
    return polygon_moments(camera.pixel_to_normalized(_array(contour_px, (None, 2),
                                                             "contour_px"))).a


def normalized_features(contour_px, camera, area_desired, depth_desired):
    """The translation features ``s = (x_n, y_n, a_n)`` of a closed contour.

    Parameters
    ----------
    contour_px : array_like, shape (N, 2), float, px
        Closed contour (polygon vertices) in the current image, N >= 3.
    camera : vsreplay.synth.camera.PinholeCamera
        Intrinsics used to go to normalised coordinates.
    area_desired : float
        ``a*``, the area of the desired contour in **normalised** image
        coordinates (unitless, > 0); see :func:`normalized_area`.
    depth_desired : float
        ``Z*``, depth of the (parallel) target plane at the desired pose, m (> 0).

    Returns
    -------
    MomentFeatures
        ``s`` in m; moments in normalised coordinates.
    """
    xy = camera.pixel_to_normalized(_array(contour_px, (None, 2), "contour_px"))
    a_star = _positive(area_desired, "area_desired", "(normalised units)")
    z_star = _positive(depth_desired, "depth_desired", "m")
    m = polygon_moments(xy)
    a_n = z_star * np.sqrt(a_star / m.a)
    return MomentFeatures(
        s=np.array([a_n * m.x_g, a_n * m.y_g, a_n]),
        a=m.a, x_g=m.x_g, y_g=m.y_g, mu20=m.mu20, mu11=m.mu11, mu02=m.mu02,
        n20=m.mu20 / m.a, n11=m.mu11 / m.a, n02=m.mu02 / m.a,
    )


def moment_interaction_matrix(features):
    """Interaction matrix of ``(x_n, y_n, a_n)`` (ERRATA item 3), shape (3, 6).

    ``d(x_n, y_n, a_n)/dt = L @ v`` for the velocity screw ``v`` (m/s, rad/s) of
    the current camera in its own frame::

        L_xn = [-1,  0,  0,  a_n e11,       -a_n (1 + e12),  y_n]
        L_yn = [ 0, -1,  0,  a_n (1 + e21), -a_n e11,       -x_n]
        L_an = [ 0,  0, -1, -3 y_n / 2,      3 x_n / 2,       0 ]

        e11 = 4 n11 - x_g y_g / 2,  e12 = 4 n20 - x_g² / 2,  e21 = 4 n02 - y_g² / 2

    **Exact only when the target plane is parallel to the image plane** (any
    depth, any offset, any rotation about the optical axis): the derivation
    uses ``1/Z = const = 1/a_n`` over the region. Elsewhere it is the
    parallel-plane approximation that the control law evaluates at the desired
    pose. The factor 4 follows from ``n_ij = mu_ij / a`` (the seed paper's
    Eq. (12) prints ``n11 - x_c y_c / 2``, ``n02 - y_c²`` and ``-s_y`` in place
    of ``-x_n``).

    Parameters
    ----------
    features : MomentFeatures

    Returns
    -------
    L : ndarray, shape (3, 6), float64
        Columns ``v_x, v_y, v_z`` unitless, ``ω_x, ω_y, ω_z`` in m/rad.
    """
    f = features
    a_n, x_n, y_n = f.a_n, f.x_n, f.y_n
    e11 = 4.0 * f.n11 - f.x_g * f.y_g / 2.0
    e12 = 4.0 * f.n20 - f.x_g**2 / 2.0
    e21 = 4.0 * f.n02 - f.y_g**2 / 2.0
    return np.array([
        [-1.0, 0.0, 0.0, a_n * e11, -a_n * (1.0 + e12), y_n],
        [0.0, -1.0, 0.0, a_n * (1.0 + e21), -a_n * e11, -x_n],
        [0.0, 0.0, -1.0, -1.5 * y_n, 1.5 * x_n, 0.0],
    ])


# --------------------------------------------------------------------------- homography


def normalize_euclidean_homography(H):
    """Scale a Euclidean homography to ``R + t n^T / d`` exactly.

    Divides by the middle singular value (which is 1 for ``R + t n^T / d``)
    and picks the sign with ``det > 0``: ``det(R + t n^T/d) = d / d*``, the
    ratio of the plane's distances to the current and the desired camera,
    positive when both cameras see the same side of the plane. Depths
    ``Z / Z* = (H m*)_3`` are then positive for points in front of both.

    Parameters
    ----------
    H : array_like, shape (3, 3), float
        Euclidean homography (normalised image coordinates), any scale.

    Returns
    -------
    H : ndarray, shape (3, 3), float64
    """
    H = _array(H, (3, 3), "H")
    sv = np.linalg.svd(H, compute_uv=False)
    if not sv[1] > 1e-12 * sv[0]:
        raise ValueError(f"H: expected a homography of rank >= 2, got singular values {sv}")
    H = H / sv[1]
    return -H if np.linalg.det(H) < 0 else H


def _closed_form_solutions(H):
    """Decompositions of a normalised ``H = R + t n^T`` (Ma, Soatto, Košecká, Sastry, §5.3).

    Accurate to ~1e-15 in R for any translation, including the small ones
    that OpenCV's implementation treats as a pure rotation.
    """
    w, V = np.linalg.eigh(H.T @ H)
    w, V = w[::-1], V[:, ::-1]  # sigma1² >= sigma2² (= 1) >= sigma3²
    if np.linalg.det(V) < 0:
        V = -V
    s1, s3 = w[0], w[2]
    if s1 - s3 < _PURE_ROTATION_GAP:
        U, _, Vt = np.linalg.svd(H)
        return [(U @ Vt, np.zeros(3), np.zeros(3))]
    v1, v2, v3 = V.T
    a, b = np.sqrt(max(1.0 - s3, 0.0)), np.sqrt(max(s1 - 1.0, 0.0))
    out = []
    for sign in (1.0, -1.0):
        u = (a * v1 + sign * b * v3) / np.sqrt(s1 - s3)
        U = np.column_stack([v2, u, np.cross(v2, u)])
        Hv2, Hu = H @ v2, H @ u
        R = np.column_stack([Hv2, Hu, np.cross(Hv2, Hu)]) @ U.T
        n = np.cross(v2, u)
        t = (H - R) @ n
        out += [(R, t, n), (R.copy(), -t, -n)]
    return out


def homography_solutions(H_euclidean):
    """All decompositions ``H = R + (t/d) n^T`` of a Euclidean homography (desired -> current).

    Uses ``cv2.decomposeHomographyMat`` (Malis-Vargas); where OpenCV falls back
    to its pure-rotation branch (``max |H^T H - I| < 1e-3``, i.e. ``|t/d|``
    below about 5e-4, where it returns ``R = H``, not a rotation) the closed
    form of Ma et al. is used instead.

    Parameters
    ----------
    H_euclidean : array_like, shape (3, 3), float
        ``K^-1 G K``, any scale (normalised here by
        :func:`normalize_euclidean_homography`).

    Returns
    -------
    solutions : list of (R, t_over_d, n)
        Up to four tuples: ``R`` (3, 3) ``desired2current`` rotation; ``t_over_d``
        (3,) desired2current translation divided by the plane distance ``d*``
        (unitless, current frame); ``n`` (3,) unit plane normal **in the desired
        camera frame** (``n^T X* = d*``). For a pure rotation a single solution
        with ``t_over_d = n = 0`` (the plane is then unobservable).

    Notes
    -----
    Accuracy is ~1e-15 in R, except near ``t ∥ n`` (e.g. a translation along
    the optical axis from a parallel desired pose), the branch point where the
    two physical solutions merge: rounding ``δ`` in H becomes errors of order
    ``sqrt(δ |t/d|)`` (~1e-9 rad for H computed from a pixel homography).
    Near ``t = 0`` the normal is ill-determined (error ~``δ / |t/d|``) but R
    stays accurate.
    """
    H = normalize_euclidean_homography(H_euclidean)
    S = H.T @ H - np.eye(3)
    if np.abs(S).max() >= 2.0 * _CV_ROTATION_BRANCH:
        k, Rs, ts, ns = cv2.decomposeHomographyMat(H, np.eye(3))
        if k == 4:
            return [(np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64).ravel(),
                     np.asarray(n, dtype=np.float64).ravel())
                    for R, t, n in zip(Rs, ts, ns, strict=True)]
    return _closed_form_solutions(H)


def depth_ratio(H_euclidean, camera, points_desired_px):
    """``Z / Z*`` of points of the plane seen at ``points_desired_px`` in the desired view.

    ``X = H X*`` for the normalised ``H = R + t n^T / d*`` (ERRATA item 5), so
    ``Z / Z* = (H m*)_3`` with ``m* = (x*, y*, 1)``.

    Parameters
    ----------
    H_euclidean : array_like, shape (3, 3), float
        ``K^-1 G K`` (desired -> current), any scale.
    camera : vsreplay.synth.camera.PinholeCamera
    points_desired_px : array_like, shape (N, 2), float, px

    Returns
    -------
    ratio : ndarray, shape (N,), float64, unitless
    """
    H = normalize_euclidean_homography(H_euclidean)
    pts = _array(points_desired_px, (None, 2), "points_desired_px")
    m = np.column_stack([camera.pixel_to_normalized(pts), np.ones(len(pts))])
    return m @ H[2]


@dataclass(frozen=True)
class HomographyDecomposition:
    """The chosen decomposition of a desired -> current homography.

    Attributes
    ----------
    H : ndarray, shape (3, 3), float64
        Euclidean homography ``K^-1 G K`` scaled to ``R + t n^T / d*``
        (middle singular value 1, ``det > 0``).
    desired2current_R : ndarray, shape (3, 3), float64
        Rotation ``cRc*``: maps desired-frame coordinates into the current frame.
    t_over_d : ndarray, shape (3,), float64, unitless
        Translation of ``desired2current`` (current frame) divided by ``d*``.
    normal_desired : ndarray, shape (3,), float64
        Unit normal of the target plane in the desired frame, ``n^T X* = d* > 0``
        (zeros for a pure rotation).
    current2desired_thetau : ndarray, shape (3,), float64, rad
        θu of ``current2desired_R = desired2current_R.T`` (``c*Rc``), angle in
        [0, π]. Its interaction matrix: :func:`thetau_interaction_matrix` with
        ``convention="current2desired"``.
    distance_ratio : float
        ``d / d* = det(H)``: distance of the plane from the current camera over
        that from the desired one.
    depth_ratio : ndarray, shape (N,), float64, or None
        ``Z / Z*`` of the ``desired_points_px`` given (None if none given).
    points_in_front : bool or None
        Whether the chosen solution puts every given desired point in front of
        both cameras (None if no points were given). False means that no
        solution did and the closest normal was taken regardless.
    n_solutions : int
        Number of decompositions found (4, or 1 for a pure rotation).
    """

    H: np.ndarray
    desired2current_R: np.ndarray
    t_over_d: np.ndarray
    normal_desired: np.ndarray
    current2desired_thetau: np.ndarray
    distance_ratio: float
    depth_ratio: np.ndarray | None
    points_in_front: bool | None
    n_solutions: int

    @property
    def current2desired_R(self):
        """Rotation ``c*Rc`` (3, 3): maps current-frame coordinates into the desired frame."""
        return self.desired2current_R.T

    @property
    def desired2current_thetau(self):
        """θu of ``desired2current_R`` (``cRc*``), shape (3,), rad: ``-current2desired_thetau``."""
        return Rotation.from_matrix(self.desired2current_R).as_rotvec()


def decompose_homography(G_px, camera, desired_points_px=None, normal_hint=(0.0, 0.0, 1.0)):
    """Relative pose (R, t/d*, n) from a pixel homography, choosing the physical solution.

    ``H = K^-1 G K`` has up to four decompositions (:func:`homography_solutions`).
    The choice (ERRATA item 5): keep the solutions for which every given
    desired point lies in front of both cameras (``n^T m* > 0`` and
    ``(H m*)_3 > 0``), then take the one whose plane normal in the desired
    frame is closest to ``normal_hint`` (default ``(0, 0, 1)``: the plane is
    parallel to the image at the desired pose). If the desired plane is not
    parallel, pass its normal: with a 5-30° tilt the default picks the other
    physical solution in a few per cent of random poses.

    Parameters
    ----------
    G_px : array_like, shape (3, 3), float
        Homography desired -> current in pixels (any scale).
    camera : vsreplay.synth.camera.PinholeCamera
        Intrinsics ``K`` (the same for both views).
    desired_points_px : array_like, shape (N, 2), float, px, optional
        Points of the target plane in the desired image (e.g. the desired
        contour): visibility constraint, and their depth ratios ``Z/Z*``.
    normal_hint : array_like, shape (3,), float
        Expected plane normal in the desired frame (normalised here).

    Returns
    -------
    HomographyDecomposition
    """
    G = _array(G_px, (3, 3), "G_px")
    hint = _array(normal_hint, (3,), "normal_hint")
    if not np.linalg.norm(hint) > 0:
        raise ValueError("normal_hint: expected a non-zero vector, got zeros")
    hint = hint / np.linalg.norm(hint)
    K = camera.K
    H = normalize_euclidean_homography(np.linalg.solve(K, G @ K))
    solutions = homography_solutions(H)

    ratios, in_front = None, None
    candidates = list(range(len(solutions)))
    if desired_points_px is not None:
        pts = _array(desired_points_px, (None, 2), "desired_points_px")
        m = np.column_stack([camera.pixel_to_normalized(pts), np.ones(len(pts))])
        ratios = m @ H[2]
        front_current = bool(np.all(ratios > 0))
        visible = [i for i, (_, t, n) in enumerate(solutions)
                   if front_current and (not np.any(n) or np.all(m @ n > 0))]
        in_front = bool(visible)
        if visible:
            candidates = visible
    best = max(candidates, key=lambda i: float(solutions[i][2] @ hint))
    R, t, n = solutions[best]
    return HomographyDecomposition(
        H=H,
        desired2current_R=R,
        t_over_d=t,
        normal_desired=n,
        current2desired_thetau=Rotation.from_matrix(R.T).as_rotvec(),
        distance_ratio=float(np.linalg.det(H)),
        depth_ratio=ratios,
        points_in_front=in_front,
        n_solutions=len(solutions),
    )


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def thetau_interaction_matrix(thetau, convention="current2desired"):
    """Interaction matrix of θu (ERRATA item 4), shape (3, 6): ``[0_3 | L_ω]``.

    With ω the angular velocity of the current camera in its own frame:

    * ``"current2desired"``: θu of ``c*Rc``
      (:attr:`HomographyDecomposition.current2desired_thetau`),
      ``d(θu)/dt = (I + θ/2 [u]x + (1 - sinc θ / sinc²(θ/2)) [u]x²) ω``;
    * ``"desired2current"``: θu of ``cRc*``,
      ``d(θu)/dt = -(I - θ/2 [u]x + (1 - sinc θ / sinc²(θ/2)) [u]x²) ω``.

    (The seed paper's Eq. (15), ``+(I - θ/2 [u]x + ...)``, matches neither.)
    Both satisfy ``L_ω θu = ±θu``. Translations do not change θu.

    Parameters
    ----------
    thetau : array_like, shape (3,), float, rad
        The rotation vector of the chosen convention, ``θ`` in [0, π].
    convention : {"current2desired", "desired2current"}

    Returns
    -------
    L : ndarray, shape (3, 6), float64
        Columns ``v`` (zeros, rad/m) then ``ω`` (unitless).
    """
    tu = _array(thetau, (3,), "thetau")
    if convention not in THETAU_CONVENTIONS:
        raise ValueError(f"convention: expected one of {THETAU_CONVENTIONS}, got {convention!r}")
    theta = float(np.linalg.norm(tu))
    # (1 - sinc θ / sinc²(θ/2)) / θ² = (1 - (θ/2) cot(θ/2)) / θ², which multiplies [θu]x².
    if theta < 1e-4:
        c = 1.0 / 12.0 + theta**2 / 720.0
    else:
        half = theta / 2.0
        c = (1.0 - half * np.cos(half) / np.sin(half)) / theta**2
    W = _skew(tu)
    if convention == "current2desired":
        Lw = np.eye(3) + 0.5 * W + c * (W @ W)
    else:
        Lw = -(np.eye(3) - 0.5 * W + c * (W @ W))
    return np.hstack([np.zeros((3, 3)), Lw])


# --------------------------------------------------------------------------- 2½-D


@dataclass(frozen=True)
class TwoHalfDFeatures:
    """2½-D features of Malis et al. (ERRATA item 6).

    Attributes
    ----------
    s : ndarray, shape (6,), float64
        ``(x, y, log(Z/Z*), θu)``: the reference point in the current image
        (normalised, unitless), the log depth ratio (unitless) and θu (rad) of
        the chosen ``thetau_convention``.
    x, y : float
        Reference point in the current image, normalised coordinates.
    depth_ratio : float
        ``Z / Z*`` of the reference point.
    depth : float
        ``Z = depth_ratio Z*``, m.
    thetau_convention : str
        ``"current2desired"`` or ``"desired2current"``.
    decomposition : HomographyDecomposition
    """

    s: np.ndarray
    x: float
    y: float
    depth_ratio: float
    depth: float
    thetau_convention: str
    decomposition: HomographyDecomposition


def features_2half_d(G_px, camera, reference_desired_px, depth_desired,
                     desired_points_px=None, thetau_convention="current2desired"):
    """2½-D features of a reference point of the plane, from the homography.

    Parameters
    ----------
    G_px : array_like, shape (3, 3), float
        Homography desired -> current, px.
    camera : vsreplay.synth.camera.PinholeCamera
    reference_desired_px : array_like, shape (2,), float, px
        The reference point in the desired image; its current position is
        ``H m*`` (so it need not be tracked separately).
    depth_desired : float
        ``Z*``, depth of the reference point in the desired camera frame, m (> 0).
    desired_points_px : array_like, shape (N, 2), float, px, optional
        Passed to :func:`decompose_homography` (visibility constraint).
    thetau_convention : {"current2desired", "desired2current"}

    Returns
    -------
    TwoHalfDFeatures
    """
    ref = _array(reference_desired_px, (2,), "reference_desired_px")
    z_star = _positive(depth_desired, "depth_desired", "m")
    if thetau_convention not in THETAU_CONVENTIONS:
        raise ValueError(f"thetau_convention: expected one of {THETAU_CONVENTIONS}, "
                         f"got {thetau_convention!r}")
    dec = decompose_homography(G_px, camera, desired_points_px)
    m_star = np.append(camera.pixel_to_normalized(ref)[0], 1.0)
    m = dec.H @ m_star
    ratio = float(m[2])
    if not ratio > 0:
        raise ValueError(f"reference_desired_px: expected a point in front of the current "
                         f"camera, got Z/Z* = {ratio}")
    x, y = m[0] / m[2], m[1] / m[2]
    tu = (dec.current2desired_thetau if thetau_convention == "current2desired"
          else dec.desired2current_thetau)
    return TwoHalfDFeatures(s=np.concatenate([[x, y, np.log(ratio)], tu]), x=float(x),
                            y=float(y), depth_ratio=ratio, depth=ratio * z_star,
                            thetau_convention=thetau_convention, decomposition=dec)


def interaction_matrix_2half_d(features):
    """Interaction matrix of ``(x, y, log(Z/Z*), θu)``, shape (6, 6); exact at any pose.

    Rows::

        x:      [-1/Z,  0,    x/Z,  x y,     -(1 + x²),  y]
        y:      [ 0,   -1/Z,  y/Z,  1 + y²,  -x y,      -x]
        log Z:  [ 0,    0,   -1/Z, -y,        x,         0]
        θu:     thetau_interaction_matrix(θu, convention)

    Parameters
    ----------
    features : TwoHalfDFeatures
        ``Z`` is its ``depth`` (m), from ``Z*`` and the homography.

    Returns
    -------
    L : ndarray, shape (6, 6), float64
    """
    f = features
    x, y, iz = f.x, f.y, 1.0 / f.depth
    L_point = np.array([
        [-iz, 0.0, x * iz, x * y, -(1.0 + x * x), y],
        [0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x],
        [0.0, 0.0, -iz, -y, x, 0.0],
    ])
    return np.vstack([L_point, thetau_interaction_matrix(f.s[3:], f.thetau_convention)])
