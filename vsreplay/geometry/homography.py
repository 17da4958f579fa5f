"""Homographies induced by a plane between two views.

Convention (CONVENTIONS.md): a homography maps the **desired** (reference)
view to the **current** view; it is in pixels unless its name says
``euclidean`` (normalised image coordinates, ``H = K^-1 G K``); it is scaled so
that ``G[2, 2] = 1``. Decomposition into ``(R, t/d*, n)`` follows ERRATA item 5:
:func:`decompose_homography` returns ``desired2current_R`` (``cRc*``) and θu of
``current2desired_R`` (``c*Rc``), the servo feature by default.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from vsreplay.geometry import _check, se3


def plane_homography_euclidean(desired2current, normal_desired, distance_desired):
    """Euclidean homography of the plane ``n^T X = d`` (desired frame).

    Parameters
    ----------
    desired2current : array_like, shape (4, 4)
        Pose of the desired camera frame in the current camera frame.
    normal_desired : array_like, shape (3,)
        Unit normal of the plane in the desired camera frame.
    distance_desired : float
        ``d`` in ``n^T X = d`` for points ``X`` of the plane, m (non-zero).

    Returns
    -------
    H : ndarray, shape (3, 3), float64
        ``H = R + t n^T / d``, mapping homogeneous normalised coordinates of
        the desired view to those of the current view (not rescaled).
    """
    T = _check.pose(desired2current, "desired2current")
    n = _check.matrix(normal_desired, (3,), "normal_desired")
    if not np.isfinite(distance_desired) or abs(distance_desired) < 1e-12:
        raise ValueError(f"distance_desired: expected a non-zero distance, got {distance_desired}")
    return T[:3, :3] + np.outer(T[:3, 3], n) / distance_desired


def plane_homography_px(K_desired, K_current, desired2current, normal_desired, distance_desired):
    """Pixel homography ``G = K_c H K_d^-1`` of a plane, normalised to ``G[2, 2] = 1``.

    Parameters as :func:`plane_homography_euclidean`, plus the 3x3 intrinsic
    matrices (px) of the desired and current cameras.
    """
    H = plane_homography_euclidean(desired2current, normal_desired, distance_desired)
    Kd = _check.matrix(K_desired, (3, 3), "K_desired")
    Kc = _check.matrix(K_current, (3, 3), "K_current")
    return normalize(Kc @ H @ np.linalg.inv(Kd))


def plane_in_camera(plane2cam):
    """Normal and distance of the plane ``z = 0`` of a frame, seen from a camera.

    Parameters
    ----------
    plane2cam : array_like, shape (4, 4)
        Pose of the plane's frame (the plane is its ``z = 0``) in the camera frame.

    Returns
    -------
    normal : ndarray, shape (3,)
        Unit normal in the camera frame.
    distance : float
        ``d`` with ``n^T X = d`` on the plane, m.
    """
    T = _check.pose(plane2cam, "plane2cam")
    n = T[:3, 2].copy()
    return n, float(n @ T[:3, 3])


def normalize(G):
    """Scale a homography so that ``G[2, 2] = 1``; raises ``ValueError`` if it is ~0."""
    G = _check.matrix(G, (3, 3), "G")
    if abs(G[2, 2]) < 1e-12 * np.abs(G).max():
        raise ValueError("G: G[2, 2] is zero; the homography cannot be normalised")
    return G / G[2, 2]


def apply_homography(G, uv):
    """Map points through a homography (any unit: px, or normalised coordinates).

    Parameters
    ----------
    G : array_like, shape (3, 3)
    uv : array_like, shape (N, 2), px

    Returns
    -------
    uv_mapped : ndarray, shape (N, 2), float64, px
    """
    G = _check.matrix(G, (3, 3), "G")
    uv = _check.points(uv, 2, "uv")
    h = uv @ G[:, :2].T + G[:, 2]
    return h[:, :2] / h[:, 2:3]


# --------------------------------------------------------------------------- decomposition

# OpenCV's decomposeHomographyMat treats H as a pure rotation (one solution,
# R = H, not orthonormal) when max |H^T H - I| < 1e-3, i.e. for |t/d| below
# about 5e-4: the closed form below takes over there.
_CV_ROTATION_BRANCH = 1e-3
# Below this gap between the extreme eigenvalues of H^T H (|t/d| ~ 1e-13) the
# motion is a pure rotation to double precision: R is the polar factor of H.
_PURE_ROTATION_GAP = 1e-13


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
    H = _check.finite(H, (3, 3), "H")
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
    below about 5e-4, where it returns ``R = H``, not a rotation), or returns
    non-finite values, the closed form of Ma et al. is used instead.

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
        # OpenCV 4 can return NaN (seen for a plane parallel to the desired image, its
        # normal e3 to rounding, in perspective-strong): the closed form then
        if k == 4 and all(np.all(np.isfinite(a)) for a in (*Rs, *ts, *ns)):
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
    camera : vsreplay.geometry.camera.PinholeCamera
    points_desired_px : array_like, shape (N, 2), float, px

    Returns
    -------
    ratio : ndarray, shape (N,), float64, unitless
    """
    H = normalize_euclidean_homography(H_euclidean)
    pts = _check.finite(points_desired_px, (None, 2), "points_desired_px")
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
        return se3.thetau(self.desired2current_R)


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
    camera : vsreplay.geometry.camera.PinholeCamera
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
    G = _check.finite(G_px, (3, 3), "G_px")
    hint = _check.finite(normal_hint, (3,), "normal_hint")
    if not np.linalg.norm(hint) > 0:
        raise ValueError("normal_hint: expected a non-zero vector, got zeros")
    hint = hint / np.linalg.norm(hint)
    K = camera.K
    H = normalize_euclidean_homography(np.linalg.solve(K, G @ K))
    solutions = homography_solutions(H)

    ratios, in_front = None, None
    candidates = list(range(len(solutions)))
    if desired_points_px is not None:
        pts = _check.finite(desired_points_px, (None, 2), "desired_points_px")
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
        current2desired_thetau=se3.thetau(R.T),
        distance_ratio=float(np.linalg.det(H)),
        depth_ratio=ratios,
        points_in_front=in_front,
        n_solutions=len(solutions),
    )


def hartley_normalizer(points):
    """Hartley normalisation: a similarity T with the points centred, mean distance sqrt 2."""
    c = points.mean(axis=0)
    d = np.mean(np.linalg.norm(points - c, axis=1))
    s = np.sqrt(2.0) / max(d, 1e-12)
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def homography_from_points(src, dst):
    """Least-squares homography ``dst ~ H src`` (DLT on Hartley-normalised points), H[2,2]=1."""
    Ts, Td = hartley_normalizer(src), hartley_normalizer(dst)
    s = apply_homography(Ts, src)
    d = apply_homography(Td, dst)
    n = len(s)
    A = np.zeros((2 * n, 9))
    A[0::2, 0:2], A[0::2, 2] = s, 1.0
    A[0::2, 6:8], A[0::2, 8] = -d[:, :1] * s, -d[:, 0]
    A[1::2, 3:5], A[1::2, 5] = s, 1.0
    A[1::2, 6:8], A[1::2, 8] = -d[:, 1:] * s, -d[:, 1]
    h = np.linalg.eigh(A.T @ A)[1][:, 0].reshape(3, 3)  # the smallest right singular vector
    H = np.linalg.inv(Td) @ h @ Ts
    return H / H[2, 2]
