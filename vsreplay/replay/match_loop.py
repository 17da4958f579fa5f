"""The seed tracker's perspective matching loop in one compiled call.

:meth:`ShapeTracker._match <vsreplay.replay.shape_tracker.ShapeTracker._match>` runs up
to ``match_iterations`` Gauss-Newton iterations a frame, each a dozen Python-level calls
into compiled kernels (the contour's normals, the edge search, the colour check of a
plain target, the normal equations, the displacement metric, the constrained step, the
homography updates). Their arithmetic is small (~128 lines of ~40 samples, 8x8
systems); the calls are most of the time. :func:`match_loop` gathers a tracker's arrays
once and :func:`_loop` runs the whole for-loop of ``_match`` (and its set-up: the
mapped template, the image's Hartley normalisation) in one call, with the same kernels
(:func:`edges._search`, :func:`colour._edges_match`, :func:`robust.matching_system`,
...) called from compiled code. The completion of the free directions after the loop
(``ShapeTracker._complete_free`` with :func:`robust.similarity_completion`) is
:func:`_complete`, one more compiled call; :func:`match` is the drop-in equivalent of
``_match`` that runs both (the Python forms stay the tests' reference).

:func:`constrained_step` is the compiled form of :func:`robust.constrained_step` (the
same generalised eigen-decomposition; the step vector does not depend on the
eigenvectors' signs).
"""

from typing import NamedTuple

import numba
import numpy as np

from vsreplay.replay import colour, edges, measure_kernel, robust

# bound at import: the compiled loop calls these kernels, whatever later rebinds the
# module attributes (a test's recorder wrapping robust.matching_system, say)
_search = edges._search
_edges_match = colour._edges_match
_curve_normals = robust.curve_normals
_matching_system = robust.matching_system
_displacement_metric = robust.displacement_metric
_generalised_eigh = robust.generalised_eigh
_homography_rows = robust.homography_rows

_EDGE_FLOOR_PX = 0.3  # smallest robust scale of the edge offsets (as _match has it)
_POINT_FLOOR_PX = 0.5  # ... and of the interior points' distances


# --------------------------------------------------------------------------- small kernels


@numba.njit(cache=True)
def apply_homography(G, uv):
    """Points ``uv`` (N, 2) mapped through the homography ``G`` (3, 3): (N, 2) float64,
    in ``uv``'s unit (px or normalised coordinates)."""
    n = uv.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        x, y = uv[i, 0], uv[i, 1]
        hx = x * G[0, 0] + y * G[0, 1] + G[0, 2]
        hy = x * G[1, 0] + y * G[1, 1] + G[1, 2]
        hw = x * G[2, 0] + y * G[2, 1] + G[2, 2]
        out[i, 0] = hx / hw
        out[i, 1] = hy / hw
    return out


@numba.njit(cache=True)
def hartley_normalizer(points):
    """Hartley normalisation (3, 3) of ``points`` (N, 2) px: the similarity that centres
    them with a mean distance of sqrt 2 from the origin (as
    :func:`vsreplay.geometry.homography.hartley_normalizer`)."""
    n = points.shape[0]
    cx = 0.0
    cy = 0.0
    for i in range(n):
        cx += points[i, 0]
        cy += points[i, 1]
    cx /= n
    cy /= n
    d = 0.0
    for i in range(n):
        d += np.sqrt((points[i, 0] - cx) ** 2 + (points[i, 1] - cy) ** 2)
    d /= n
    s = np.sqrt(2.0) / max(d, 1e-12)
    T = np.zeros((3, 3))
    T[0, 0] = s
    T[1, 1] = s
    T[0, 2] = -s * cx
    T[1, 2] = -s * cy
    T[2, 2] = 1.0
    return T


@numba.njit(cache=True)
def _scaled(H):
    """``H`` (3, 3) divided by ``H[2, 2]`` (a copy)."""
    return H / H[2, 2]


@numba.njit(cache=True)
def constrained_step(A, b, metric, scale_px, max_std_px):
    """Gauss-Newton step along the directions the measurements constrain (compiled
    :func:`robust.constrained_step`, whose docstring explains the split).

    Parameters
    ----------
    A : ndarray, (8, 8), float64
        Normal matrix of the weighted rows.
    b : ndarray, (8,), float64
    metric : ndarray, (8, 8), float64
        Displacement metric (:func:`robust.displacement_metric`), symmetric positive
        definite.
    scale_px, max_std_px : float, px
        Standard deviation of one edge measurement; largest standard deviation of RMS
        contour displacement along a direction that counts as constrained.

    Returns
    -------
    step : ndarray, (8,), float64
        ``sum_k v_k (v_k^T b) / lam_k`` over the kept eigenpairs (invariant to the
        eigenvectors' signs).
    constrained : int
        Number of directions kept, 0 to 8.
    free : ndarray, (8, 8), float64
        The directions left at the prediction in its first ``n_free`` columns (in
        ascending order of their eigenvalues, as ``robust.constrained_step``'s
        ``V[:, ~keep]``), zeros beyond.
    n_free : int
        ``8 - constrained``.
    """
    lam, V = _generalised_eigh(A, metric)
    n = len(lam)
    cut = (scale_px / max_std_px) ** 2
    step = np.zeros(n)
    free = np.zeros((n, n))
    kept = 0
    n_free = 0
    for k in range(n):
        if lam[k] > cut:
            proj = 0.0
            for j in range(n):
                proj += V[j, k] * b[j]
            coef = proj / lam[k]
            for j in range(n):
                step[j] += V[j, k] * coef
            kept += 1
        else:
            free[:, n_free] = V[:, k]
            n_free += 1
    return step, kept, free, n_free


@numba.njit(cache=True)
def _reused_offsets(normals, found, pts, half_px):
    """Offsets (M,) px along ``normals`` (M, 2) from ``pts`` (M, 2) px to the edge points
    ``found`` (M, 2) px the measurement step found; NaN where none or beyond
    ``half_px``."""
    m = pts.shape[0]
    offset = np.empty(m)
    for i in range(m):
        o = normals[i, 0] * (found[i, 0] - pts[i, 0]) + normals[i, 1] * (found[i, 1] - pts[i, 1])
        offset[i] = o if abs(o) <= half_px else np.nan
    return offset


@numba.njit(cache=True)
def _count_finite(x):
    """Number of finite entries of ``x`` (M,)."""
    k = 0
    for v in x:
        if np.isfinite(v):
            k += 1
    return k


# --------------------------------------------------------------------------- the loop


@numba.njit(cache=True)
def _loop(gray, H0, template, ps, Ts, Ts_inv, tangent_op, found, reuse,
          t, taps, polarity, profiles, log_ratios, half, search_knobs, side_w,
          rgb, colour_ref, depths, colour_knobs, use_colour,
          pt_template, pt_cur, use_points, iterations, knobs):
    """The whole matching loop of ``ShapeTracker._match`` (with its set-up), compiled.

    ``found`` (M, 2) px are the measurement step's edges (used by the first iteration
    when ``reuse``); ``t, taps, polarity, profiles, log_ratios, half`` and
    ``search_knobs = (threshold, ratio_sigma, step_px, sigma_px)``, ``side_w`` the
    arguments of :func:`edges._search`; ``rgb, colour_ref, depths`` and ``colour_knobs =
    (chroma_tol, ratio_min, ratio_max)`` those of :func:`colour._edges_match` (used when
    ``use_colour``); ``knobs = (match_tol_px, min_valid_fraction, tukey_c, point_weight,
    measurement_sigma_px, match_max_std_px)``. Returns what :func:`match_loop` documents,
    as a tuple in :class:`MatchLoop`'s order.
    """
    tol_px, min_valid, tukey_c, point_weight, scale_px, max_std_px = knobs
    threshold, ratio_sigma, step_px, sigma_px = search_knobs
    chroma_tol, ratio_min, ratio_max = colour_knobs
    m = template.shape[0]
    pts = apply_homography(H0, template)
    Td = hartley_normalizer(pts)
    Td_inv = np.linalg.inv(Td)
    Hn = _scaled(Td @ H0 @ Ts_inv)
    pp = apply_homography(Ts, pt_template) if use_points else np.zeros((0, 2))
    res = np.zeros((0, 2))
    inliers = 0.0
    it = 0
    constrained = 0
    free = np.zeros((8, 8))
    n_free = 0
    A = np.zeros((8, 8))
    b = np.zeros(8)
    support = 0
    for k in range(1, iterations + 1):
        it = k
        normals = _curve_normals(tangent_op, pts)
        if k == 1 and reuse:
            offset = _reused_offsets(normals, found, pts, half[0])
        else:
            offset, _ = _search(gray, pts, normals, half, t, taps, polarity, np.zeros(0),
                                profiles, log_ratios, threshold, ratio_sigma, side_w,
                                step_px, sigma_px)
        if use_colour:
            ok = _edges_match(rgb, pts, normals, offset, depths, colour_ref, chroma_tol,
                              ratio_min, ratio_max)
            for i in range(m):
                if not ok[i]:
                    offset[i] = np.nan
        support = _count_finite(offset)
        if support < min_valid * m:
            return (H0, Hn, Td, it, 0.0, pts, constrained, free, n_free, A, b, support,
                    True)
        if use_points:
            res = pt_cur - apply_homography(H0, pt_template)
        A, b, inliers = _matching_system(Hn, ps, normals, offset, Td[0, 0], tukey_c,
                                         _EDGE_FLOOR_PX, pp, res, point_weight,
                                         _POINT_FLOOR_PX)
        step, constrained, free, n_free = constrained_step(
            A, b, _displacement_metric(Hn, ps), scale_px, max_std_px)
        for j in range(8):
            Hn[j // 3, j % 3] += step[j]
        Hn = _scaled(Hn)
        H0 = _scaled(Td_inv @ Hn @ Ts)
        moved_pts = apply_homography(H0, template)
        moved = np.max(np.abs(moved_pts - pts))
        pts = moved_pts
        if moved < tol_px:
            break
    return H0, Hn, Td, it, inliers, pts, constrained, free, n_free, A, b, support, False


# --------------------------------------------------------------------------- Python side


@numba.njit(cache=True)
def _off_similarity(Q, M):
    """``M`` (2K, F) less its projection on the orthonormal columns of ``Q`` (2K, 4)."""
    return M - Q @ (np.ascontiguousarray(Q.T) @ M)


@numba.njit(cache=True)
def similarity_completion(moved, previous, free_rows, info, gradient, weight):
    """:func:`robust.similarity_completion` compiled (``info`` (F, F) and ``gradient``
    (F,) given; the same minimisation and minimum-norm solution): the coefficients (F,)
    of the free directions that make the motion of ``previous`` (K, 2) to ``moved``
    (K, 2) the most similarity-like, against the data's ``info`` and ``gradient``."""
    k, f = previous.shape[0], free_rows.shape[1]
    cx, cy = np.mean(previous[:, 0]), np.mean(previous[:, 1])
    S = np.zeros((2 * k, 4))
    d0 = np.empty((2 * k, 1))
    for i in range(k):
        S[i, 0] = 1.0
        S[k + i, 1] = 1.0
        S[i, 2], S[k + i, 2] = previous[i, 0] - cx, previous[i, 1] - cy
        S[i, 3], S[k + i, 3] = -(previous[i, 1] - cy), previous[i, 0] - cx
        d0[i, 0], d0[k + i, 0] = moved[i, 0] - previous[i, 0], moved[i, 1] - previous[i, 1]
    Q = np.ascontiguousarray(np.linalg.qr(S)[0])
    norms = np.empty(f)
    for j in range(f):
        norms[j] = max(np.sqrt(np.sum(free_rows[:, j] ** 2)), 1e-300)
    F = _off_similarity(Q, free_rows / norms)
    Ft = np.ascontiguousarray(F.T)
    N = (weight / k) * (Ft @ F) + info / np.outer(norms, norms)
    rhs = -(weight / k) * (Ft @ _off_similarity(Q, d0))[:, 0] + gradient / norms
    lam, V = np.linalg.eigh(N)
    coef = np.zeros(f)
    for j in range(f):
        if lam[j] > 1e-12 * weight / k:  # directions neither sees: left alone
            coef += V[:, j] * ((V[:, j] @ rhs) / lam[j])
    return coef / norms


@numba.njit(cache=True)
def _complete(Hn, free, pts, Td, H_prev, template, ps, Ts, tangent_op, A, b, share,
              weight):
    """The completion of the free directions after the loop, compiled
    (``ShapeTracker._complete_free`` and what ``_match`` does around it): ``Hn`` moved
    along those of ``free`` (8, F) that change the curve where it is not seen (their
    share of displacement across the curve above ``share``) so that the motion since
    ``H_prev`` (3, 3; template px -> image px) is the most similarity-like against the
    loop's last system ``A`` (8, 8), ``b`` (8,) (prior ``weight``). ``pts`` (M, 2) px
    the loop's contour; ``Td``, ``Ts`` the normalisations; ``ps`` (M, 2) the normalised
    template. Returns ``(H (3, 3) px, pts (M, 2) px, completed)``; without a moving
    direction the loop's homography and contour, and False."""
    normals = _curve_normals(tangent_op, pts)
    k = ps.shape[0]
    ex, ey = np.zeros((k, 2)), np.zeros((k, 2))
    ex[:, 0] = 1.0
    ey[:, 1] = 1.0
    rows = np.ascontiguousarray(np.vstack((_homography_rows(Hn, ps, ex),
                                           _homography_rows(Hn, ps, ey))))
    across = _homography_rows(Hn, ps, normals) @ free
    along = rows @ free
    w, U = _generalised_eigh(np.ascontiguousarray(across.T) @ across,
                             np.ascontiguousarray(along.T) @ along)
    moving = np.ascontiguousarray(free @ np.ascontiguousarray(U[:, w > share]))
    Td_inv = np.linalg.inv(Td)
    if moving.shape[1] == 0:
        H = _scaled(Td_inv @ Hn @ Ts)
        return H, apply_homography(H, template), False
    movingT = np.ascontiguousarray(moving.T)
    coef = similarity_completion(apply_homography(Hn, ps), apply_homography(Td @ H_prev, template),
                                 rows @ moving, movingT @ np.ascontiguousarray(A) @ moving,
                                 movingT @ np.ascontiguousarray(b), weight)
    out = Hn.copy()
    step = moving @ coef
    for i in range(8):
        out[i // 3, i % 3] += step[i]
    H = _scaled(Td_inv @ _scaled(out) @ Ts)
    return H, apply_homography(H, template), True


class MatchLoop(NamedTuple):
    """What the matching loop leaves for the rest of ``ShapeTracker._match``.

    Attributes
    ----------
    H0 : ndarray, (3, 3), float64
        The matched homography, template px -> image px (``H0[2, 2] = 1``).
    Hn : ndarray, (3, 3), float64
        The same in Hartley-normalised coordinates: ``Td H0 Ts^-1`` (``Hn[2, 2] = 1``).
    Td : ndarray, (3, 3), float64
        Hartley normalisation of the starting contour (image px -> normalised).
    it : int
        Iterations run (1 to ``match_iterations``; 0 when that is 0).
    inliers : float
        Fraction of the M lines whose edge kept a Tukey weight in the last system;
        0.0 on the early return.
    pts : ndarray, (M, 2), float64, px
        The template mapped by ``H0``.
    constrained : int
        Directions of the 8 the last step could see (0 before any step).
    free : ndarray, (8, 8), float64
        The last step's free directions (``free^T M free = I``, normalised coordinates)
        in the first ``n_free`` columns, zeros beyond.
    n_free : int
        Number of free directions F (``free[:, :F]`` is ``_match``'s ``free`` (8, F)).
    A : ndarray, (8, 8), float64
        The last normal matrix (zeros before any system).
    b : ndarray, (8,), float64
        Its right-hand side (normalised units).
    support : int
        Normals that found an edge in the last iteration (``ShapeTracker._support``).
    early : bool
        Whether the loop returned early: fewer than ``min_valid_fraction`` of the normals
        found an edge (``_match`` then returns ``(H0, it, 0.0, pts, constrained)``).
    """

    H0: np.ndarray
    Hn: np.ndarray
    Td: np.ndarray
    it: int
    inliers: float
    pts: np.ndarray
    constrained: int
    free: np.ndarray
    n_free: int
    A: np.ndarray
    b: np.ndarray
    support: int
    early: bool


_EMPTY1 = np.zeros(0)
_EMPTY2 = np.zeros((0, 0))
_NO_RGB = np.zeros((2, 2, 3), np.uint8)
_NO_POINTS = np.zeros((0, 2))


def _search_args(search, n, half_px, polarity, templates, log_ratios):
    """The arguments of :func:`edges._search` that :meth:`EdgeSearch.search` would pass
    for ``n`` lines of half length ``half_px`` px and no position prior: ``(half (n,),
    t (T,) px, taps, polarity, templates, log_ratios, (threshold, ratio_sigma, step,
    sigma), side_w)``."""
    half = edges._per_line(half_px, n)
    t = search.offsets(float(half.max()) + (search.profile_half_px if templates is not None
                                            else 0.0))
    return (half, np.asarray(t), search._taps,
            _EMPTY1 if polarity is None else edges._per_line(polarity, n),
            _EMPTY2 if templates is None else edges._f64(templates),
            _EMPTY1 if log_ratios is None else edges._per_line(log_ratios, n),
            (float(search.threshold), float(search.ratio_sigma), float(search.step),
             float(search.sigma)), int(search._side_w))


def _colour_args(tracker, n):
    """The colour check's arguments ``(use, rgb (H, W, 3) uint8, ref (n, 3), depths (D,)
    px, (chroma_tol, ratio_min, ratio_max))``, as ``ShapeTracker._colour_ok`` (without
    ``adapt``) passes them to :func:`colour._edges_match`."""
    c = tracker.cfg
    knobs = (float(c.colour_chroma_tol), float(c.colour_ratio_min), float(c.colour_ratio_max))
    depths = np.asarray(c.colour_depths_px, dtype=np.float64)
    if not tracker._colour_active():
        return False, _NO_RGB, np.zeros((n, 3)), depths, knobs
    ref = tracker._colour_ref * tracker._gain
    ref = colour._f64(np.tile(ref, (n // len(ref), 1)))
    return True, np.ascontiguousarray(tracker._rgb), ref, depths, knobs


def match_loop(tracker, gray, H0, edges_px=None):
    """Run ``tracker._match``'s iterations in one compiled call (no completion, and no
    change to ``tracker``).

    Parameters
    ----------
    tracker : ShapeTracker
        An initialised tracker: its template, normalisation, tangent operator, edge
        templates, interior points and colour state are read.
    gray : ndarray, (H, W), uint8 or float32
        The frame in gray.
    H0 : ndarray, (3, 3), float
        The starting homography, template px -> image px.
    edges_px : ndarray, (M, 2), float, px, optional
        The measurement step's edge points (NaN: none), for the first iteration (as
        ``_match``'s ``edges``); None searches there too.

    Returns
    -------
    MatchLoop
        See its attributes (px unless said; normalised coordinates for ``Hn``, ``free``,
        ``A`` and ``b``).
    """
    c = tracker.cfg
    n = len(tracker.template)
    shape, search, knobs = _fixed(tracker)
    use_colour, rgb, ref, depths, colour_knobs = _colour_args(tracker, n)
    use_points = bool(c.points and len(tracker.pt_cur) >= 8)
    reuse = edges_px is not None
    found = edges._f64(edges_px) if reuse else _NO_POINTS
    out = _loop(
        edges._image(gray), edges._f64(H0), *shape, found, reuse, *search,
        rgb, ref, depths, colour_knobs, use_colour,
        edges._f64(tracker.pt_template) if use_points else _NO_POINTS,
        edges._f64(tracker.pt_cur) if use_points else _NO_POINTS, use_points, *knobs)
    return MatchLoop(*out)


def _fixed(tracker):
    """The loop's arguments that stay from one frame to the next, gathered once per
    tracker start (the check: the same objects as then): ``(template, ps, Ts, Ts_inv,
    tangent_op)`` contiguous float64, :func:`_search_args`'s ``(t, taps, polarity,
    templates, log_ratios, half, search_knobs, side_w)`` and ``(match_iterations,
    (match_tol_px, min_valid_fraction, tukey_c, point_weight, measurement_sigma_px,
    match_max_std_px))``."""
    return measure_kernel.per_start(
        tracker, "_match_fixed",
        (tracker.cfg, tracker.match_edges, tracker.template, tracker._ps, tracker._Ts,
         tracker._Ts_inv, tracker._tangent_op, tracker.polarity, tracker.profiles,
         tracker.log_ratios),
        lambda: _gather(tracker))


def _gather(tracker):
    """What :func:`_fixed` keeps (its docstring)."""
    c = tracker.cfg
    f = edges._f64
    half, t, taps, polarity, templates, log_ratios, search_knobs, side_w = _search_args(
        tracker.match_edges, len(tracker.template), c.match_half_length_px,
        tracker.polarity, tracker.profiles, tracker.log_ratios)
    return ((f(tracker.template), f(tracker._ps), f(tracker._Ts), f(tracker._Ts_inv),
             f(tracker._tangent_op)),
            (t, taps, polarity, templates, log_ratios, half, search_knobs, side_w),
            (int(c.match_iterations),
             (float(c.match_tol_px), float(c.min_valid_fraction), float(c.tukey_c),
              float(c.point_weight), float(c.measurement_sigma_px),
              float(c.match_max_std_px))))


def match(tracker, gray, H0, edges_px=None, H_prev=None):
    """Drop-in equivalent of ``tracker._match(gray, H0, edges_px, H_prev)``: the compiled
    loop (:func:`match_loop`), then the completion of the free directions, compiled too
    (:func:`_complete`, ``tracker._complete_free``'s numbers within 1e-9); sets
    ``tracker._support`` and ``tracker._completed`` as ``_match`` does.

    Returns
    -------
    H : ndarray, (3, 3), float64
        Template px -> image px.
    iterations : int
    inliers : float
    matched : ndarray, (M, 2), float64, px
        The template mapped by ``H``.
    constrained : int
    """
    r = match_loop(tracker, gray, H0, edges_px)
    tracker._completed = False
    if r.it:  # no iteration (match_iterations = 0) leaves the last support
        tracker._support = r.support
    if r.early:
        return r.H0, r.it, 0.0, r.pts, r.constrained
    H, pts = r.H0, r.pts
    if r.n_free and H_prev is not None:
        c = tracker.cfg
        H, pts, tracker._completed = _complete(
            r.Hn, np.ascontiguousarray(r.free[:, :r.n_free]), pts, r.Td, edges._f64(H_prev),
            tracker.template, tracker._ps, tracker._Ts, tracker._tangent_op, r.A, r.b,
            float(c.match_free_normal_share),
            float((c.measurement_sigma_px / c.match_max_std_px) ** 2))
    return H, r.it, r.inliers, pts, r.constrained
