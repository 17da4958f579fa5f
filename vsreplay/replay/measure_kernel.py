"""The seed tracker's edge measurement and edge support, each in one compiled call.

:meth:`ShapeTracker._measure <vsreplay.replay.shape_tracker.ShapeTracker._measure>`
runs per frame a chain of small Python-level steps: the predicted contour (the affine
map of the shape vector and the carried perspective remainder), its normals, the
per-normal standard deviation from the filter's covariance, the search lines' half
lengths, the edge search, the 3-sigma gate, the colour check of a plain target (with
the re-estimate of the camera's gains) and the measurement rows. Their arithmetic is
small (~128 lines); the calls are most of the time. :func:`_measure_kernel` does all of
it in one call on the tracker's arrays, calling the same compiled kernels
(:func:`edges._search`, :func:`colour._edges_match`, :func:`colour._inside`,
:func:`robust.curve_normals`) from compiled code; :func:`measure` is the drop-in
equivalent of ``_measure`` (it sets ``tracker._gain`` as ``_colour_ok`` does).

:meth:`_ImageMotion._edge_support <vsreplay.replay.shape_motion._ImageMotion._edge_support>`
(the contours of a few shape vectors, one search over all their lines, the colour
check) is :func:`_support_kernel`, with the drop-in :func:`edge_support`.

The matrix products are NumPy's ``@`` in compiled code (numba calls the same BLAS), so
that the contours and the standard deviations are those of the Python steps to the
bit on this machine; the element-wise steps keep NumPy's order of operations.
"""

import numba
import numpy as np

from vsreplay.replay import colour, edges, robust

# bound at import: the compiled kernels call these, whatever later rebinds the module
# attributes (a test's recorder, say)
_search = edges._search
_edges_match = colour._edges_match
_inside = colour._inside
_curve_normals = robust.curve_normals

_NO_RGB = np.zeros((2, 2, 3), np.uint8)


# --------------------------------------------------------------------------- geometry


@numba.njit(cache=True)
def affine_of(X):
    """The linear part ``A`` (2, 2) float64 of the affine map of shape vector ``X``
    (6,): ``[[1 + X2, X5], [X4, 1 + X3]]`` (as :func:`bspline.affine_of`; its
    translation is ``X[:2]`` px)."""
    A = np.empty((2, 2))
    A[0, 0] = 1.0 + X[2]
    A[0, 1] = X[5]
    A[1, 0] = X[4]
    A[1, 1] = 1.0 + X[3]
    return A


@numba.njit(cache=True)
def inv2(A):
    """Inverse (2, 2) float64 of ``A`` (2, 2) in closed form, as the tracker's ``_inv2``
    (the adjugate divided by the determinant, entry by entry)."""
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    out = np.empty((2, 2))
    out[0, 0] = A[1, 1] / det
    out[0, 1] = -A[0, 1] / det
    out[1, 0] = -A[1, 0] / det
    out[1, 1] = A[0, 0] / det
    return out


@numba.njit(cache=True)
def contour(X, X_prev, centred, centre, residual):
    """Contour of shape vector ``X`` with the last remainder carried (``ShapeTracker.
    _contour``, compiled).

    Parameters
    ----------
    X, X_prev : ndarray, (6,), float64
        The shape vector, and the one the remainder was measured at (px and unitless).
    centred : ndarray, (M, 2), float64, px
        The template less its centroid.
    centre : ndarray, (2,), float64, px
        The template's centroid.
    residual : ndarray, (M, 2), float64, px
        The perspective remainder of the last matched contour.

    Returns
    -------
    points : ndarray, (M, 2), float64, px
        ``centred A^T + centre + t + carried``.
    carried : ndarray, (M, 2), float64, px
        ``residual (A A_prev^-1)^T``.
    """
    A = affine_of(X)
    R = A @ inv2(affine_of(X_prev))
    carried = residual @ np.ascontiguousarray(R.T)
    points = centred @ np.ascontiguousarray(A.T)
    for i in range(points.shape[0]):
        for k in range(2):
            points[i, k] = points[i, k] + centre[k] + X[k] + carried[i, k]
    return points, carried


@numba.njit(cache=True)
def normal_rows(normals, J):
    """Measurement rows ``n_i^T dr_i/dX`` (M, 6) float64 (px per unit of X) of the unit
    normals ``normals`` (M, 2) and the point Jacobian ``J`` (M, 2, 6)."""
    m = normals.shape[0]
    rows = np.empty((m, 6))
    for i in range(m):
        for k in range(6):
            rows[i, k] = normals[i, 0] * J[i, 0, k] + normals[i, 1] * J[i, 1, k]
    return rows


@numba.njit(cache=True)
def normal_sigma(rows, P, noise_var):
    """Predicted standard deviation (M,) float64, px, of the contour along each normal:
    ``sqrt(h_i P h_i^T + noise_var)`` for the rows ``rows`` (M, 6), the shape vector's
    covariance ``P`` (6, 6) and the edges' own variance ``noise_var`` px^2."""
    G = rows @ P
    m = rows.shape[0]
    sigma = np.empty(m)
    for i in range(m):
        v = 0.0
        for k in range(6):
            v += G[i, k] * rows[i, k]
        sigma[i] = np.sqrt(v + noise_var)
    return sigma


@numba.njit(cache=True)
def _clip(x, lo, hi):
    """``x`` (M,) clipped to ``[lo, hi]`` (NaN stays NaN, as ``np.clip``)."""
    out = np.empty(len(x))
    for i in range(len(x)):
        v = x[i]
        out[i] = lo if v < lo else (hi if v > hi else v)
    return out


@numba.njit(cache=True)
def line_offsets(half_length, step, pad):
    """Sample positions (T,) float64, px, of lines reaching ``half_length`` px each way
    plus ``pad`` samples (:meth:`EdgeSearch.offsets`)."""
    n = int(np.ceil(half_length / step)) + pad + 1
    return np.arange(-n, n + 1) * step


@numba.njit(cache=True)
def _moved(points, normals, offset):
    """``points + offset * normals`` (M, 2) px, a non-finite offset read as 0."""
    out = np.empty_like(points)
    for i in range(points.shape[0]):
        o = offset[i] if np.isfinite(offset[i]) else 0.0
        for k in range(2):
            out[i, k] = points[i, k] + o * normals[i, k]
    return out


# --------------------------------------------------------------------------- colour


@numba.njit(cache=True)
def colour_match(col, ref, chroma_tol, ratio_min, ratio_max):
    """:func:`colour.colour_match` compiled, in its order of operations (1 added to
    every channel before the sums, unlike :func:`colour._edges_match`).

    Parameters
    ----------
    col, ref : ndarray, (N, 3), float64
        Colours and their references, 0-255 per channel.
    chroma_tol, ratio_min, ratio_max : float
        Largest L1 chromaticity distance; bounds of the brightness ratio (unitless).

    Returns
    -------
    ndarray, (N,), bool
    """
    n = col.shape[0]
    out = np.empty(n, np.bool_)
    for i in range(n):
        c0, c1, c2 = col[i, 0] + 1.0, col[i, 1] + 1.0, col[i, 2] + 1.0
        r0, r1, r2 = ref[i, 0] + 1.0, ref[i, 1] + 1.0, ref[i, 2] + 1.0
        bc = c0 + c1 + c2
        br = r0 + r1 + r2
        d = abs(c0 / bc - r0 / br) + abs(c1 / bc - r1 / br) + abs(c2 / bc - r2 / br)
        ratio = bc / br
        out[i] = (d <= chroma_tol) and (ratio >= ratio_min) and (ratio <= ratio_max)
    return out


@numba.njit(cache=True)
def median(x):
    """Median of ``x`` (K,) float64, as ``np.median``: the middle value, or the mean of
    the two middle ones; NaN when ``x`` is empty or holds a NaN."""
    k = len(x)
    if k == 0:
        return np.nan
    for v in x:
        if np.isnan(v):
            return np.nan
    s = np.sort(x)
    h = k // 2
    return s[h] if k % 2 else (s[h - 1] + s[h]) / 2.0


@numba.njit(cache=True)
def gain_ratio_median(col, colour_ref, ok):
    """Per channel the median (3,) float64 of ``(col + 1) / (colour_ref + 1)`` over the
    rows ``ok`` (M,) bool of the colours ``col`` and references ``colour_ref`` (M, 3)."""
    k = 0
    for v in ok:
        if v:
            k += 1
    gain = np.empty(3)
    vals = np.empty(k)
    for c in range(3):
        j = 0
        for i in range(len(ok)):
            if ok[i]:
                vals[j] = (col[i, c] + 1.0) / (colour_ref[i, c] + 1.0)
                j += 1
        gain[c] = median(vals)
    return gain


@numba.njit(cache=True)
def _reference(colour_ref, gain, copies):
    """``colour_ref * gain`` (M, 3) repeated ``copies`` times: (copies M, 3) float64."""
    m = colour_ref.shape[0]
    ref = np.empty((copies * m, 3))
    for r in range(copies):
        for i in range(m):
            for c in range(3):
                ref[r * m + i, c] = colour_ref[i, c] * gain[c]
    return ref


@numba.njit(cache=True)
def adapted_gain(rgb, points, normals, offset, depths, colour_ref, gain, colour_knobs,
                 min_valid):
    """The camera's gains re-estimated as ``ShapeTracker._colour_ok(adapt=True)`` does.

    Parameters
    ----------
    rgb : ndarray, (H, W, 3), uint8
    points, normals : ndarray, (M, 2), float64
        The contour's samples (px) and their outward unit normals.
    offset : ndarray, (M,), float64, px
        The edges found along the normals (NaN: none).
    depths : ndarray, (D,), float64, px
        Where the colour is read inside an edge.
    colour_ref : ndarray, (M, 3), float64
        The first image's colour just inside each sample, 0-255.
    gain : ndarray, (3,), float64
        The last gains.
    colour_knobs : tuple of float
        ``(chroma_tol, ratio_min, ratio_max)``.
    min_valid : float
        ``min_valid_fraction``.

    Returns
    -------
    gain : ndarray, (3,), float64
        Per channel the median ratio of the colour inside the edges that match with the
        last gains to their reference (the last gains when too few match).
    updated : bool
        Whether at least ``min_valid`` of the M edges matched (the gains were set).
    """
    chroma_tol, ratio_min, ratio_max = colour_knobs
    m = points.shape[0]
    at = _moved(points, normals, offset)
    col = _inside(rgb, at, normals, np.zeros(m), depths)
    ok = colour_match(col, _reference(colour_ref, gain, 1), chroma_tol, ratio_min,
                      ratio_max)
    k = 0
    for i in range(m):
        ok[i] = ok[i] and np.isfinite(offset[i])
        if ok[i]:
            k += 1
    if k >= min_valid * m:
        return gain_ratio_median(col, colour_ref, ok), True
    return gain.copy(), False


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _measure_kernel(gray, X, X_prev, centred, centre, residual, tangent_op, template, J, P,
                    noise_var, half_bounds, taps, polarity, profiles, log_ratios,
                    search_knobs, side_w, rgb, colour_ref, gain, depths, colour_knobs,
                    use_colour, adapt, min_valid):
    """The whole of ``ShapeTracker._measure``, compiled.

    ``X, X_prev`` (6,) the predicted and the last shape vectors; ``centred, centre,
    residual`` (M, 2), (2,), (M, 2) px and ``tangent_op`` (M, M) as :func:`_shape_state`
    gives them; ``template`` (M, 2) px;
    ``J`` (M, 2, 6) the point Jacobian; ``P`` (6, 6) the shape vector's covariance;
    ``noise_var`` px^2 the edges' variance; ``half_bounds = (min, max)`` px of the
    search lines' half lengths; ``taps, polarity, profiles, log_ratios``, ``side_w`` and
    ``search_knobs = (threshold, ratio_sigma, step_px, sigma_px, profile_half_px)`` the
    edge search's; ``rgb, colour_ref (M, 3), gain (3,), depths`` and ``colour_knobs =
    (chroma_tol, ratio_min, ratio_max)`` the colour check's (used when ``use_colour``;
    the gains re-estimated first when ``adapt``); ``min_valid`` the
    ``min_valid_fraction``. Returns ``(z (M,), H (M, 12), valid (M,) bool, edges (M, 2)
    px, gain (3,), updated)``, as :func:`measure` documents.
    """
    threshold, ratio_sigma, step_px, sigma_px, profile_half_px = search_knobs
    chroma_tol, ratio_min, ratio_max = colour_knobs
    m = template.shape[0]
    pts, carried = contour(X, X_prev, centred, centre, residual)
    normals = _curve_normals(tangent_op, pts)
    rows = normal_rows(normals, J)
    sigma = normal_sigma(rows, P, noise_var)
    half = _clip(3.0 * sigma, half_bounds[0], half_bounds[1])
    t = line_offsets(np.max(half) + profile_half_px, step_px, len(taps) // 2)
    offset, _ = _search(gray, pts, normals, half, t, taps, polarity, sigma, profiles,
                        log_ratios, threshold, ratio_sigma, side_w, step_px, sigma_px)
    valid = np.empty(m, np.bool_)
    for i in range(m):
        valid[i] = np.isfinite(offset[i]) and abs(offset[i]) <= 3.0 * sigma[i]
    updated = False
    if use_colour:
        if adapt:
            gain, updated = adapted_gain(rgb, pts, normals, offset, depths, colour_ref,
                                         gain, colour_knobs, min_valid)
        ok = _edges_match(rgb, pts, normals, offset, depths, _reference(colour_ref, gain, 1),
                          chroma_tol, ratio_min, ratio_max)
        for i in range(m):
            valid[i] = valid[i] and ok[i]
    detected = _moved(pts, normals, offset)
    z = np.empty(m)
    H = np.zeros((m, 12))
    found = np.full((m, 2), np.nan)
    for i in range(m):
        z[i] = (normals[i, 0] * (detected[i, 0] - carried[i, 0] - template[i, 0])
                + normals[i, 1] * (detected[i, 1] - carried[i, 1] - template[i, 1]))
        H[i, :6] = rows[i]
        if valid[i]:
            found[i] = detected[i]
    return z, H, valid, found, gain, updated


@numba.njit(cache=True)
def _tiled(x, copies):
    """``x`` (M,) repeated ``copies`` times: (copies M,) float64."""
    m = len(x)
    out = np.empty(copies * m)
    for r in range(copies):
        out[r * m:(r + 1) * m] = x
    return out


@numba.njit(cache=True)
def _tiled_rows(x, copies):
    """``x`` (M, L) repeated ``copies`` times along its rows: (copies M, L) float64."""
    m = x.shape[0]
    out = np.empty((copies * m, x.shape[1]))
    for r in range(copies):
        out[r * m:(r + 1) * m] = x
    return out


@numba.njit(cache=True)
def _support_kernel(gray, shapes, X_prev, centred, centre, residual, tangent_op, half_px,
                    taps, polarity, profiles, log_ratios, search_knobs, side_w, rgb,
                    colour_ref, gain, depths, colour_knobs, use_colour):
    """The whole of ``_ImageMotion._edge_support``, compiled.

    ``shapes`` (K, 6) the shape vectors; ``half_px`` the lines' half length
    (``match_half_length_px``); the other arguments as :func:`_measure_kernel`'s.
    Returns the number (K,) int64 of each contour's M normals that find an edge (of the
    target's colour inside, when ``use_colour``).
    """
    threshold, ratio_sigma, step_px, sigma_px, profile_half_px = search_knobs
    chroma_tol, ratio_min, ratio_max = colour_knobs
    k = shapes.shape[0]
    m = centred.shape[0]
    points = np.empty((k * m, 2))
    normals = np.empty((k * m, 2))
    for s in range(k):
        pts, _ = contour(shapes[s], X_prev, centred, centre, residual)
        points[s * m:(s + 1) * m] = pts
        normals[s * m:(s + 1) * m] = _curve_normals(tangent_op, pts)
    t = line_offsets(half_px + profile_half_px, step_px, len(taps) // 2)
    offset, _ = _search(gray, points, normals, np.full(k * m, half_px), t, taps,
                        _tiled(polarity, k), np.zeros(0), _tiled_rows(profiles, k),
                        _tiled(log_ratios, k), threshold, ratio_sigma, side_w, step_px,
                        sigma_px)
    if use_colour:
        ok = _edges_match(rgb, points, normals, offset, depths, _reference(colour_ref, gain, k),
                          chroma_tol, ratio_min, ratio_max)
    else:
        ok = np.ones(k * m, np.bool_)
    counts = np.zeros(k, np.int64)
    for s in range(k):
        for i in range(s * m, (s + 1) * m):
            if np.isfinite(offset[i]) and ok[i]:
                counts[s] += 1
    return counts


# --------------------------------------------------------------------------- Python side


def _search_state(search):
    """``(taps (T,), (threshold, ratio_sigma, step_px, sigma_px, profile_half_px),
    side_w)`` of an :class:`~vsreplay.replay.edges.EdgeSearch`."""
    return (search._taps, (float(search.threshold), float(search.ratio_sigma),
                           float(search.step), float(search.sigma),
                           float(search.profile_half_px)), int(search._side_w))


def _shape_state(tracker):
    """The tracker's arrays the contours need: ``(centred (M, 2), centre (2,), residual
    (M, 2), tangent_op (M, M))`` float64, contiguous."""
    f = edges._f64
    return f(tracker.centred), f(tracker.centre), f(tracker.residual), f(tracker._tangent_op)


def _edge_state(tracker):
    """The edge templates: ``(polarity (M,), profiles (M, L), log_ratios (M,))``."""
    m = len(tracker.template)
    return (edges._per_line(tracker.polarity, m), edges._f64(tracker.profiles),
            edges._per_line(tracker.log_ratios, m))


def _colour_state(tracker):
    """The colour check's arguments ``(use, rgb (H, W, 3), colour_ref (M, 3), gain (3,),
    depths (D,) px, (chroma_tol, ratio_min, ratio_max))``, as ``ShapeTracker._colour_ok``
    reads them."""
    c = tracker.cfg
    knobs = (float(c.colour_chroma_tol), float(c.colour_ratio_min), float(c.colour_ratio_max))
    depths = np.asarray(c.colour_depths_px, dtype=np.float64)
    if not tracker._colour_active():
        return False, _NO_RGB, np.zeros((len(tracker.template), 3)), np.ones(3), depths, knobs
    return (True, np.ascontiguousarray(tracker._rgb), colour._f64(tracker._colour_ref),
            colour._f64(tracker._gain), depths, knobs)


def _fixed(tracker):
    """The kernels' arguments that stay from one frame to the next, gathered once per
    tracker start (the check: the same objects as then): ``(centred, centre,
    tangent_op, template, J)`` contiguous float64, :func:`_search_state` and
    :func:`_edge_state`."""
    f = edges._f64
    return per_start(
        tracker, "_measure_fixed",
        (tracker.edges, tracker.centred, tracker.centre, tracker._tangent_op, tracker.template,
         tracker.J, tracker.polarity, tracker.profiles, tracker.log_ratios),
        lambda: ((f(tracker.centred), f(tracker.centre), f(tracker._tangent_op),
                  f(tracker.template), f(tracker.J)),
                 _search_state(tracker.edges), _edge_state(tracker)))


def per_start(tracker, name, sources, build):
    """``build()``, kept on ``tracker`` as ``name`` while ``sources`` (a tuple of the
    tracker's objects it reads) are the same objects: the compiled stages' arguments that
    change only when the tracker starts again, gathered once per start. The sources are
    kept with it, so that their ids stay theirs."""
    ids = tuple(map(id, sources))
    cached = tracker.__dict__.get(name)
    if cached is not None and cached[0] == ids:
        return cached[2]
    value = build()
    tracker.__dict__[name] = (ids, sources, value)
    return value


def measure(tracker, gray, x_prev):
    """Drop-in equivalent of ``tracker._measure(gray, x_prev)``, in one compiled call.

    On a plain target with ``colour_adapt``, sets ``tracker._gain`` (a new array) as
    ``_colour_ok`` does: when at least ``min_valid_fraction`` of the edges match with the
    last gains; nothing else of ``tracker`` changes.

    Parameters
    ----------
    tracker : ShapeTracker
        An initialised tracker, its filter predicted: its state vector, covariance,
        remainder, templates and colour state are read.
    gray : ndarray, (H, W), uint8 or float32
        The frame in gray.
    x_prev : ndarray, (6,), float
        The last frame's shape vector (the remainder's).

    Returns
    -------
    z : ndarray, (M,), float64, px
        ``n^T (detected - remainder - r*)`` per normal (a non-found edge at offset 0).
    H : ndarray, (M, 12), float64
        The rows ``n^T dr/dX`` (px per unit of X) in the first 6 columns, zeros beyond.
    valid : ndarray, (M,), bool
        Edges found within 3 predicted sigma (and of the target's colour inside).
    edges : ndarray, (M, 2), float64, px
        The found edge points where valid, NaN elsewhere.
    """
    c = tracker.cfg
    (centred, centre, tangent_op, template, J), (taps, search_knobs, side_w), edge_state = \
        _fixed(tracker)
    use_colour, rgb, colour_ref, gain, depths, colour_knobs = _colour_state(tracker)
    z, H, valid, found, gain, updated = _measure_kernel(
        edges._image(gray), edges._f64(tracker.kf.x[:6]), edges._f64(x_prev),
        centred, centre, edges._f64(tracker.residual), tangent_op, template, J,
        edges._f64(tracker.kf.P[:6, :6]), float(c.measurement_sigma_px ** 2),
        (float(c.min_half_length_px), float(c.max_half_length_px)), taps,
        *edge_state, search_knobs, side_w, rgb, colour_ref, gain, depths,
        colour_knobs, use_colour, bool(c.colour_adapt), float(c.min_valid_fraction))
    if updated:
        tracker._gain = gain
    return z, H, valid, found


def edge_support(tracker, gray, x_prev, *shapes):
    """Drop-in equivalent of ``tracker._edge_support(gray, x_prev, *shapes)``, in one
    compiled call (no change to ``tracker``).

    Parameters
    ----------
    tracker : ShapeTracker
        An initialised tracker.
    gray : ndarray, (H, W), uint8 or float32
        The frame in gray.
    x_prev : ndarray, (6,), float
        The shape vector the carried remainder was measured at.
    *shapes : ndarray, (6,), float
        The shape vectors whose contours are searched (at least one).

    Returns
    -------
    list of int
        Per shape, the normals of its contour that find an edge of the target's
        polarity and profile within ``match_half_length_px`` (and, on a plain target, of
        its colour inside).
    """
    if not shapes:
        raise ValueError("edge_support: expected at least one shape vector")
    (centred, centre, tangent_op, _, _), (taps, search_knobs, side_w), edge_state = \
        _fixed(tracker)
    use_colour, rgb, colour_ref, gain, depths, colour_knobs = _colour_state(tracker)
    counts = _support_kernel(
        edges._image(gray), edges._f64(np.asarray(shapes, dtype=np.float64).reshape(-1, 6)),
        edges._f64(x_prev), centred, centre, edges._f64(tracker.residual), tangent_op,
        float(tracker.cfg.match_half_length_px), taps, *edge_state, search_knobs,
        side_w, rgb, colour_ref, gain, depths, colour_knobs, use_colour)
    return [int(k) for k in counts]
