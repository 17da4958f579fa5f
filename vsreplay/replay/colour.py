"""The colour model of a plain target (issue 10): a target of one colour, whatever its
shading, tells its own surface from an occluder's by the colour just inside an edge.

Two colours are "the same surface under another light" when their chromaticities
``c / sum(c)`` are within an L1 distance and their brightness ratio ``sum(c) /
sum(ref)`` is within bounds (1 is added to every channel first, so that black is not a
division by zero). A shadow scales a colour (ratio < 1, chromaticity kept); another
surface changes its chromaticity, or its brightness beyond what a shadow does.
"""

import cv2
import numba
import numpy as np


def colour_match(colour, ref, chroma_tol, ratio_min, ratio_max):
    """Whether each colour is the same surface as ``ref`` under another illumination.

    Parameters
    ----------
    colour : ndarray, shape (N, 3), float
        Colours, 0-255 per channel.
    ref : ndarray, shape (N, 3) or (3,), float
        The reference colours.
    chroma_tol : float
        Largest L1 distance of the chromaticities (unitless, 0-2).
    ratio_min, ratio_max : float
        Bounds of the brightness ratio (unitless).

    Returns
    -------
    ndarray, shape (N,), bool
    """
    c = np.asarray(colour, dtype=np.float64) + 1.0
    r = np.broadcast_to(np.asarray(ref, dtype=np.float64) + 1.0, c.shape)
    bc, br = c.sum(axis=1), r.sum(axis=1)
    d = np.abs(c / bc[:, None] - r / br[:, None]).sum(axis=1)
    ratio = bc / br
    return (d <= chroma_tol) & (ratio >= ratio_min) & (ratio <= ratio_max)


def inside_colour(rgb, points, normals, depths):
    """Mean colour just inside a curve.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3), uint8
    points : ndarray, shape (N, 2), float
        Points of the curve, px (x right, y down; pixel centres at integers).
    normals : ndarray, shape (N, 2), float
        Their outward unit normals.
    depths : sequence of float
        Where to read, px inwards (against the normals); bilinear, clamped to the image.

    Returns
    -------
    ndarray, shape (N, 3), float
        The mean over ``depths``, 0-255 per channel.
    """
    return _inside(rgb, _f64(points), _f64(normals), np.zeros(len(points)),
                   np.asarray(depths, dtype=np.float64))


def edges_match(rgb, points, normals, offset, depths, ref, chroma_tol, ratio_min,
                ratio_max):
    """Which edges ``points + offset * normals`` have ``ref``'s colour just inside them
    (:func:`inside_colour` there, :func:`colour_match` with ``ref``): one compiled pass.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3), uint8
    points, normals : ndarray, shape (N, 2), float
        px; outward unit normals.
    offset : ndarray, shape (N,), float
        px along the normals; NaN reads at the point itself.
    depths : sequence of float
        px inwards from each edge.
    ref : ndarray, shape (N, 3), float
        Reference colour per point.
    chroma_tol, ratio_min, ratio_max : float
        As in :func:`colour_match`.

    Returns
    -------
    ndarray, shape (N,), bool
    """
    return _edges_match(rgb, _f64(points), _f64(normals), _f64(offset),
                        np.asarray(depths, dtype=np.float64), _f64(ref), float(chroma_tol),
                        float(ratio_min), float(ratio_max))


def box_colour(rgb, points, half_px):
    """Mean colour of the ``(2 half_px + 1)`` px square around each of ``points`` (P, 2)
    px (rounded to the pixel; clamped inside the image): (P, 3) float."""
    h, w = rgb.shape[:2]
    i = np.clip(np.round(points).astype(int), half_px, [w - 1 - half_px, h - 1 - half_px])
    out = np.zeros((len(i), 3))
    for k, (x, y) in enumerate(i):
        out[k] = rgb[y - half_px:y + half_px + 1, x - half_px:x + half_px + 1].reshape(
            -1, 3).mean(axis=0)
    return out


def chroma_spread(rgb, contour_px, erode_px):
    """How far from one colour the inside of a contour is.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3), uint8
    contour_px : ndarray, shape (N, 2), float
        The closed outline, px.
    erode_px : int
        px of the outline's inside left out (its blurred rim).

    Returns
    -------
    float
        The 90th percentile of the L1 distance of the inner pixels' chromaticity from
        their median (unitless): near 0 for a target of one colour however shaded; inf
        when nothing is left inside.
    """
    mask = np.zeros(rgb.shape[:2], np.uint8)
    cv2.fillPoly(mask, [np.round(contour_px).astype(np.int32)], 255)
    k = 2 * erode_px + 1
    mask = cv2.erode(mask, np.ones((k, k), np.uint8))
    if not mask.any():
        return float("inf")
    col = rgb[mask > 0].astype(np.float64) + 1.0
    chroma = col / col.sum(axis=1, keepdims=True)
    return float(np.percentile(np.abs(chroma - np.median(chroma, axis=0)).sum(axis=1), 90))


def _f64(a):
    return np.ascontiguousarray(a, dtype=np.float64)


@numba.njit(cache=True)
def _inside(rgb, points, normals, offset, depths):
    """Mean bilinear colour (N, 3) at ``points + (offset - d) * normals`` over ``d`` in
    ``depths`` (a non-finite offset read as 0), clamped to the image."""
    h, w = rgb.shape[0], rgb.shape[1]
    n = len(points)
    out = np.zeros((n, 3))
    for i in range(n):
        nx, ny = normals[i, 0], normals[i, 1]
        if not (np.isfinite(nx) and np.isfinite(ny)):
            nx, ny = 0.0, 0.0
        o = offset[i] if np.isfinite(offset[i]) else 0.0
        for d in depths:
            x = points[i, 0] + (o - d) * nx
            y = points[i, 1] + (o - d) * ny
            if not np.isfinite(x):
                x = 0.0
            if not np.isfinite(y):
                y = 0.0
            x = min(max(x, 0.0), w - 1.001)
            y = min(max(y, 0.0), h - 1.001)
            x0, y0 = int(x), int(y)
            fx, fy = x - x0, y - y0
            for c in range(3):
                out[i, c] += ((1 - fx) * (1 - fy) * rgb[y0, x0, c]
                              + fx * (1 - fy) * rgb[y0, x0 + 1, c]
                              + (1 - fx) * fy * rgb[y0 + 1, x0, c]
                              + fx * fy * rgb[y0 + 1, x0 + 1, c])
    return out / len(depths)


@numba.njit(cache=True)
def _edges_match(rgb, points, normals, offset, depths, ref, chroma_tol, ratio_min,
                 ratio_max):
    """:func:`colour_match` of :func:`_inside`'s colours with ``ref`` (N, 3), compiled."""
    col = _inside(rgb, points, normals, offset, depths)
    out = np.zeros(len(points), dtype=np.bool_)
    for i in range(len(points)):
        bc = col[i, 0] + col[i, 1] + col[i, 2] + 3.0
        br = ref[i, 0] + ref[i, 1] + ref[i, 2] + 3.0
        d = 0.0
        for c in range(3):
            d += abs((col[i, c] + 1.0) / bc - (ref[i, c] + 1.0) / br)
        ratio = bc / br
        out[i] = d <= chroma_tol and ratio_min <= ratio <= ratio_max
    return out
