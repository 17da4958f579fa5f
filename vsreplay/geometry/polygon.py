"""Polygons: signed area and the moments of order 0 to 2 of the region inside."""

from dataclasses import dataclass

import numba
import numpy as np

from vsreplay.geometry import _check


def signed_area(xy):
    """Signed area of a closed polygon (shoelace formula), in the square of its unit.

    Parameters
    ----------
    xy : array_like, shape (N, 2), float
        Vertices (the last joins the first), any length unit ``L`` (m, px, normalised).

    Returns
    -------
    float
        ``L²``; positive when the vertices run counter-clockwise in (x, y) axes.
    """
    p = _check.points(xy, 2, "xy")
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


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
    p = _check.finite(xy, (None, 2), "xy")
    if p.shape[0] < 3:
        raise ValueError(f"xy: expected at least 3 vertices, got {p.shape[0]}")
    m00, scale, ox, oy, m10, m01, m20, m02, m11 = _green_sums(p)
    if scale == 0.0 or abs(m00) <= 1e-14 * scale:
        raise ValueError(f"xy: expected a polygon of non-zero area, got area {m00}")
    xg, yg = m10 / m00, m01 / m00
    # Dividing by m00 makes x_g, y_g orientation-free; the sign of m00 is that
    # of every raw moment, so multiplying by sign(m00) makes them positive-area.
    sgn = 1.0 if m00 > 0 else -1.0
    return PolygonMoments(
        a=abs(m00),
        x_g=xg + ox,
        y_g=yg + oy,
        mu20=sgn * (m20 - m00 * xg * xg),
        mu11=sgn * (m11 - m00 * xg * yg),
        mu02=sgn * (m02 - m00 * yg * yg),
    )


@numba.njit(cache=True)
def _green_sums(p):
    """Green's theorem sums of a closed polygon ``p`` (N, 2), compiled.

    Moments about the vertex mean ``(o_x, o_y)``: avoids the cancellation of raw
    moments far from the origin (centred moments do not depend on it). The sums are
    NumPy's: the mean row by row, the edge sums pairwise (:func:`_pairwise`).

    Returns
    -------
    tuple of 9 floats
        ``(m00, scale, o_x, o_y, m10, m01, m20, m02, m11)``: the signed area, the
        sum of the edge terms' absolute values / 2 (the area's rounding scale), the
        vertex mean and the raw moments of order 1 and 2 about it (signed like m00).
    """
    n = p.shape[0]
    terms = np.empty((7, n))
    ox = oy = 0.0
    for i in range(n):  # as NumPy's mean over the rows: one row after the other
        ox += p[i, 0]
        oy += p[i, 1]
    ox, oy = ox / n, oy / n
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        x, y = p[i, 0] - ox, p[i, 1] - oy
        x1, y1 = p[j, 0] - ox, p[j, 1] - oy
        c = x * y1 - x1 * y
        terms[0, i] = c
        terms[1, i] = abs(c)
        terms[2, i] = (x + x1) * c
        terms[3, i] = (y + y1) * c
        terms[4, i] = (x * x + x * x1 + x1 * x1) * c
        terms[5, i] = (y * y + y * y1 + y1 * y1) * c
        terms[6, i] = (x * y1 + 2.0 * x * y + 2.0 * x1 * y1 + x1 * y) * c
    return (_pairwise(terms[0]) / 2.0, _pairwise(terms[1]) / 2.0, ox, oy,
            _pairwise(terms[2]) / 6.0, _pairwise(terms[3]) / 6.0, _pairwise(terms[4]) / 12.0,
            _pairwise(terms[5]) / 12.0, _pairwise(terms[6]) / 24.0)


@numba.njit(cache=True)
def _pairwise(a):
    """Sum of a contiguous float64 array (N,) by NumPy's pairwise summation (blocks of
    8 partial sums below 128 elements, halves above), so that it rounds as ``a.sum()``."""
    n = a.shape[0]
    if n < 8:
        s = 0.0
        for i in range(n):
            s += a[i]
        return s
    if n <= 128:
        r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
        r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
        i = 8
        while i < n - n % 8:
            r0 += a[i]
            r1 += a[i + 1]
            r2 += a[i + 2]
            r3 += a[i + 3]
            r4 += a[i + 4]
            r5 += a[i + 5]
            r6 += a[i + 6]
            r7 += a[i + 7]
            i += 8
        s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            s += a[i]
            i += 1
        return s
    half = n // 2
    half -= half % 8
    return _pairwise(a[:half]) + _pairwise(a[half:])


def resample_closed(xy, n, weights=False):
    """``n`` points evenly spaced in arc length along the closed polyline through ``xy``.

    Parameters
    ----------
    xy : array_like, shape (N, 2), float
        Vertices (the last joins the first), any length unit; repeated consecutive
        vertices are allowed (zero-length sides).
    n : int
        Points wanted (>= 1).
    weights : bool
        Also return where each point lies: vertex indices ``i`` (n,) and fractions ``w``
        (n,), point ``k`` = ``(1 - w) xy[i] + w xy[(i + 1) % N]`` (to sample another
        polyline with the same vertex count at the same places).

    Returns
    -------
    ndarray, shape (n, 2), float64
        The first point is ``xy[0]``; point ``i`` lies at arc length ``i L / n`` from it
        (``L`` the perimeter), in the polyline's direction. With ``weights``: ``(points,
        i, w)``.

    Raises
    ------
    ValueError
        Fewer than 2 vertices, or a perimeter of zero.
    """
    p = _check.finite(xy, (None, 2), "xy")
    if len(p) < 2 or n < 1:
        raise ValueError(f"xy: expected at least 2 vertices and n >= 1, got {len(p)} and {n}")
    closed = np.vstack([p, p[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if not s[-1] > 0:
        raise ValueError("xy: the polyline has no length (all vertices equal)")
    t = np.arange(n) * (s[-1] / n)
    i = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(seg) - 1)
    w = np.where(seg[i] > 0, (t - s[i]) / np.where(seg[i] > 0, seg[i], 1.0), 0.0)
    out = closed[i] + w[:, None] * (closed[i + 1] - closed[i])
    return (out, i, w) if weights else out


def _orient(p0, p1, q):
    return np.sign((p1[..., 0] - p0[..., 0]) * (q[..., 1] - p0[..., 1])
                   - (p1[..., 1] - p0[..., 1]) * (q[..., 0] - p0[..., 0]))


def _boxes_meet(A, B, C, D):
    ok = True
    for k in (0, 1):
        lo1, hi1 = np.minimum(A[..., k], B[..., k]), np.maximum(A[..., k], B[..., k])
        lo2, hi2 = np.minimum(C[..., k], D[..., k]), np.maximum(C[..., k], D[..., k])
        ok = ok & (lo1 <= hi2) & (lo2 <= hi1)
    return ok


def self_intersections(xy, block=256):
    """Pairs ``(i, j)``, ``i < j``, of non-adjacent sides of the closed polyline ``xy``
    (N, 2) that cross or touch (side ``i`` joins vertex ``i`` to ``i + 1``); empty when it
    is simple.

    Exact orientation tests on the vertices (no tolerance); collinear overlapping sides
    count as touching. Sides are compared ``block`` rows at a time (memory ``block x N``).
    """
    p = _check.finite(xy, (None, 2), "xy")
    a, b = p, np.roll(p, -1, axis=0)
    n = len(p)
    out = []
    for r0 in range(0, n, block):
        A, B = a[r0:r0 + block, None], b[r0:r0 + block, None]
        C, D = a[None, :], b[None, :]
        cross = (_orient(A, B, C) * _orient(A, B, D) <= 0) & \
            (_orient(C, D, A) * _orient(C, D, B) <= 0) & _boxes_meet(A, B, C, D)
        i, j = np.nonzero(cross)
        i = i + r0
        keep = (j >= i + 2) & ~((i == 0) & (j == n - 1))  # adjacent sides share a vertex
        out += list(zip(i[keep].tolist(), j[keep].tolist(), strict=True))
    return out
