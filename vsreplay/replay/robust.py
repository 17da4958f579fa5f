"""Robust weights and Gauss-Newton normal equations of the contour tracker, compiled.

The tracker's matching loop (seed paper II-C) solves, a few times a frame, an
8-parameter homography from ~128 normal residuals and ~160 point rows. Written with
NumPy arrays, each solve was ~30 calls on small arrays; these kernels do the
arithmetic of one solve in one call (:func:`matching_system`), and the contour's
normals in another (:func:`curve_normals`).
"""

import numba
import numpy as np

MAD_TO_SIGMA = 1.4826  # sigma of a Gaussian per median absolute deviation


@numba.njit(cache=True)
def mad_scale(r, floor):
    """Robust standard deviation ``max(1.4826 * median(|r - median(r)|), floor)`` of
    residuals ``r`` (K,), in their unit."""
    if len(r) == 0:
        return floor
    return max(MAD_TO_SIGMA * np.median(np.abs(r - np.median(r))), floor)


@numba.njit(cache=True)
def tukey(r, cut):
    """Tukey biweight ``(1 - (r/cut)^2)^2`` inside ``|r| < cut``, 0 beyond; (K,)."""
    w = np.zeros(len(r))
    for i in range(len(r)):
        if abs(r[i]) < cut:
            q = r[i] / cut
            w[i] = (1.0 - q * q) ** 2
    return w


@numba.njit(cache=True)
def homography_rows(Hn, ps, normals):
    """Jacobian rows (K, 8) of ``n . h(p)`` with respect to the first eight entries of
    ``Hn`` (row-major, ``Hn[2, 2] = 1`` held), where ``h(p)`` maps the points ``ps``
    (K, 2) through ``Hn`` and ``n`` are the directions ``normals`` (K, 2)."""
    k = len(ps)
    J = np.empty((k, 8))
    for i in range(k):
        x, y = ps[i, 0], ps[i, 1]
        den = Hn[2, 0] * x + Hn[2, 1] * y + 1.0
        u = (Hn[0, 0] * x + Hn[0, 1] * y + Hn[0, 2]) / den
        v = (Hn[1, 0] * x + Hn[1, 1] * y + Hn[1, 2]) / den
        nx, ny = normals[i, 0] / den, normals[i, 1] / den
        nuv = nx * u + ny * v
        J[i, 0], J[i, 1], J[i, 2] = nx * x, nx * y, nx
        J[i, 3], J[i, 4], J[i, 5] = ny * x, ny * y, ny
        J[i, 6], J[i, 7] = -nuv * x, -nuv * y
    return J


@numba.njit(cache=True)
def _accumulate(A, b, J, target, w):
    for i in range(len(target)):
        if w[i] == 0.0:
            continue
        for r in range(8):
            wr = w[i] * J[i, r]
            b[r] += wr * target[i]
            for c in range(r, 8):
                A[r, c] += wr * J[i, c]


@numba.njit(cache=True)
def matching_system(Hn, ps, normals, offset_px, px_to_norm, tukey_c, floor_px,
                    pp, point_res_px, point_weight, point_floor_px):
    """Normal equations of one robust matching step (edge rows and interior points).

    Parameters
    ----------
    Hn : ndarray, (3, 3)
        Current homography in normalised coordinates.
    ps : ndarray, (M, 2)
        Template samples, normalised.
    normals : ndarray, (M, 2)
        Unit normals at the mapped samples.
    offset_px : ndarray, (M,), px
        Edge found along each normal (NaN: none).
    px_to_norm : float
        Scale of the image normalisation (normalised units per px).
    tukey_c : float
        Tukey cut in robust standard deviations.
    floor_px, point_floor_px : float, px
        Smallest robust scale of the edge offsets and of the point distances.
    pp : ndarray, (P, 2)
        Interior points' template positions, normalised (P may be 0).
    point_res_px : ndarray, (P, 2), px
        Tracked minus mapped position of each point.
    point_weight : float
        Weight of a point row relative to an edge row.

    Returns
    -------
    A : ndarray, (8, 8)
    b : ndarray, (8,)
        ``dh = A^-1 b`` is the Gauss-Newton step of ``Hn``'s first eight entries.
    inliers : float
        Fraction of all M lines whose edge kept a weight.
    """
    ok = np.isfinite(offset_px)
    d = offset_px[ok]
    w = tukey(d, tukey_c * mad_scale(d, floor_px))
    A = np.zeros((8, 8))
    b = np.zeros(8)
    _accumulate(A, b, homography_rows(Hn, ps[ok], normals[ok]), d * px_to_norm, w)
    inliers = np.sum(w > 0) / len(offset_px)
    if len(pp):
        dist = np.sqrt(point_res_px[:, 0] ** 2 + point_res_px[:, 1] ** 2)
        scale = max(MAD_TO_SIGMA * np.median(dist), point_floor_px)
        wp = tukey(dist, tukey_c * scale) * point_weight
        for axis in range(2):  # two rows a point: along x and along y
            e = np.zeros((len(pp), 2))
            e[:, axis] = 1.0
            _accumulate(A, b, homography_rows(Hn, pp, e), point_res_px[:, axis] * px_to_norm,
                        wp)
    for r in range(8):
        for c in range(r):
            A[r, c] = A[c, r]
    return A, b, inliers


@numba.njit(cache=True)
def curve_normals(tangent_op, points):
    """Unit normals (M, 2) of a closed curve through ``points`` (M, 2), from its tangents
    ``tangent_op @ points``; oriented outwards (to the left of the tangent when the
    polygon's signed area, image y down, is positive)."""
    t = tangent_op @ points
    m = len(points)
    area2 = 0.0
    for i in range(m):
        j = (i + 1) % m
        area2 += points[i, 0] * points[j, 1] - points[j, 0] * points[i, 1]
    sign = 1.0 if area2 > 0 else -1.0
    n = np.empty((m, 2))
    for i in range(m):
        length = np.sqrt(t[i, 0] ** 2 + t[i, 1] ** 2)
        # a collapsed curve has no normal (tangents under 1e-9 px a sample are roundoff)
        s = sign / length if length > 1e-9 else np.nan
        n[i, 0] = t[i, 1] * s
        n[i, 1] = -t[i, 0] * s
    return n



@numba.njit(cache=True)
def displacement_metric(Hn, ps):
    """Mean squared image displacement of the samples ``ps`` (K, 2) per step of ``Hn``'s
    first eight entries: ``M = (1/K) sum_i J_i^T J_i`` (8, 8), ``J_i`` the (2, 8)
    Jacobian of the mapped sample ``i`` (both image directions, normalised units)."""
    k = len(ps)
    ex = np.zeros((k, 2))
    ex[:, 0] = 1.0
    ey = np.zeros((k, 2))
    ey[:, 1] = 1.0
    jx = homography_rows(Hn, ps, ex)
    jy = homography_rows(Hn, ps, ey)
    return (jx.T @ jx + jy.T @ jy) / max(k, 1)


def constrained_step(A, b, metric, scale_px, max_std_px):
    """Gauss-Newton step restricted to the directions that the measurements constrain.

    The generalised eigenvectors ``v`` of ``A v = lam M v`` (``M`` the displacement
    metric, :func:`displacement_metric`; ``v^T M v = 1``: a unit move along ``v``
    displaces the whole contour by 1 unit RMS) split the step space: along ``v`` the
    least-squares estimate has a standard deviation of ``scale_px / sqrt(lam)`` px of
    RMS contour displacement (``scale_px`` the standard deviation of one edge
    measurement). Directions where
    that exceeds ``max_std_px`` -- a disc turning or bunching its samples along itself,
    a polygon's hidden side -- are what the image does not see: the step leaves them
    where the prediction put them (a truncated, not a damped, solve).

    Parameters
    ----------
    A : ndarray, (8, 8)
        Normal matrix of the weighted rows (unit weight per edge row).
    b : ndarray, (8,)
    metric : ndarray, (8, 8)
        Displacement metric, symmetric positive definite.
    scale_px, max_std_px : float, px

    Returns
    -------
    step : ndarray, (8,)
    constrained : int
        Number of directions kept, 0 to 8.
    free : ndarray, (8, 8 - constrained)
        The directions left at the prediction (``free^T M free = I``).
    """
    lam, V = generalised_eigh(A, metric)
    keep = lam > (scale_px / max_std_px) ** 2
    Vk = V[:, keep]
    return Vk @ ((Vk.T @ b) / lam[keep]), int(keep.sum()), V[:, ~keep]


@numba.njit(cache=True)
def generalised_eigh(A, M):
    """Eigenvalues (ascending) and eigenvectors of ``A v = lam M v``, ``A`` symmetric,
    ``M`` symmetric positive definite; ``V^T M V = I``. (What ``scipy.linalg.eigh(A, M)``
    returns, through ``M``'s Cholesky factor, in one compiled call: the SciPy call costs
    ~80 us of checks for an 8x8 problem, three a frame.)"""
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    C = Li @ A @ Li.T
    lam, U = np.linalg.eigh(0.5 * (C + C.T))
    return lam, Li.T @ U


def similarity_completion(moved, previous, free_rows, info=None, gradient=None,
                          weight=1.0):
    """Coefficients of the free directions that make a contour's frame-to-frame motion as
    much like a similarity as they can, against what the data still say about them.

    What the image leaves free (a hidden side) has too little measurement; holding it at
    the prediction lets it lag or drift as the target moves (a card's hidden side stays
    put while the card translates, and the velocity the filter then learns carries it
    off). The prior used instead: the unseen part moves the way the seen part does, as
    a rigid scaled motion. The coefficients ``c`` minimise

        c^T info c - 2 gradient^T c + weight / K * |Q (d0 + free_rows c)|^2

    with ``d0`` the samples' displacement since the last frame and ``Q`` the projector
    off the similarities of the last frame's samples (translation, rotation, uniform
    scale about their centroid): the data's weak information (the normal matrix and
    gradient along the free directions; none by default) against the prior, which costs
    ``weight`` per unit of RMS non-similar displacement. Directions that neither sees (a
    disc turning about its centre) are not moved (minimum-norm solution).

    Parameters
    ----------
    moved : ndarray, (K, 2)
        The contour samples where the constrained step put them.
    previous : ndarray, (K, 2)
        The same samples in the last frame (same units).
    free_rows : ndarray, (2K, F)
        Displacement of the samples (x rows, then y rows) per unit of each free direction.
    info : ndarray, (F, F), optional
        The data's normal matrix along the free directions (default: none).
    gradient : ndarray, (F,), optional
        The data's gradient ``free^T b`` along them (default: none).
    weight : float
        The prior's weight per unit of mean squared non-similar displacement.

    Returns
    -------
    ndarray, (F,)
        Coefficients to add along the free directions.
    """
    k, f = len(previous), free_rows.shape[1]
    centred = previous - previous.mean(axis=0)
    ones, zeros = np.ones(k), np.zeros(k)
    S = np.column_stack([np.concatenate([ones, zeros]), np.concatenate([zeros, ones]),
                         np.concatenate([centred[:, 0], centred[:, 1]]),
                         np.concatenate([-centred[:, 1], centred[:, 0]])])  # (2K, 4)
    Q, _ = np.linalg.qr(S)

    def off_similarity(M):
        return M - Q @ (Q.T @ M)

    d0 = (moved - previous).T.ravel()
    norms = np.maximum(np.linalg.norm(free_rows, axis=0), 1e-300)
    F = off_similarity(free_rows / norms)  # unit columns: the scale is each column's own
    N = (weight / k) * (F.T @ F)
    rhs = -(weight / k) * (F.T @ off_similarity(d0))
    if info is not None:
        N = N + info / np.outer(norms, norms)
        rhs = rhs + gradient / norms
    lam, V = np.linalg.eigh(N)
    # directions neither the prior nor the data sees (under 1e-12 of the prior's weight
    # for a unit move): left alone
    keep = lam > 1e-12 * weight / k
    coef = V[:, keep] @ ((V[:, keep].T @ rhs) / lam[keep]) if f else np.zeros(0)
    return coef / norms
