"""Initial contours of image folders: a ``u v`` file read as a polygon, points or a B-spline."""

from pathlib import Path

import numpy as np

from vsreplay import limits
from vsreplay.errors import InputError
from vsreplay.fileio import numeric_lines, read_bounded
from vsreplay.geometry.polygon import resample_closed, self_intersections, signed_area

INIT_KINDS = {
    "polygon": "the polygon's vertices (straight sides: a 4-corner file is a quadrilateral)",
    "points": "points on a smooth outline (a closed curve through them: periodic cubic "
              "interpolation by chord length)",
    "bspline": "control points of a closed uniform cubic B-spline",
}
#: Without a header or a flag, a file of fewer points than this is polygon vertices.
POLYGON_BELOW = 8
INIT_SAMPLES = 256


def _header_kind(path):
    """The kind a contour file names in a ``# kind: NAME`` comment line, or None."""
    for line in read_bounded(path, "the initial contour",
                             limits.MAX_TEXT_FILE_BYTES).decode("utf-8", "replace").splitlines():
        body = line.strip()
        if body.startswith("#") and body[1:].strip().lower().startswith("kind:"):
            return body[1:].strip()[5:].strip().lower()
    return None


def _outline(pts, kind, samples):
    """Dense samples (``samples`` + the vertices) of the closed outline of ``kind``."""
    if kind == "polygon":
        return resample_closed(pts, samples)
    if kind == "bspline":
        from vsreplay.replay.bspline import ClosedBSpline

        spline = ClosedBSpline(len(pts), samples)
        return spline.B @ pts
    from scipy.interpolate import CubicSpline

    closed = np.vstack([pts, pts[:1]])
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    curve = CubicSpline(t, closed, bc_type="periodic")
    return resample_closed(curve(np.linspace(0.0, t[-1], 8 * samples, endpoint=False)),
                           samples)


def read_init_contour(path, kind=None, samples=INIT_SAMPLES, size=None):
    """An initial contour file as users give it: one ``u v`` line (px) per point.

    Parameters
    ----------
    path : path
    kind : {"polygon", "points", "bspline"} or None
        How to read the points (:data:`INIT_KINDS`); None: the file's ``# kind: NAME``
        line, else "polygon" below :data:`POLYGON_BELOW` points and "points" from there.
    samples : int
        The outline is resampled to this many points evenly in arc length.
    size : (int, int), optional
        ``(width, height)`` of the frames: every point given, and the outline, must lie
        on them.

    Returns
    -------
    ndarray, shape (samples, 2), float64, px

    Raises
    ------
    InputError
        An unknown kind, fewer than 3 distinct points (4 control points for a B-spline),
        an outline without area or one that crosses itself.
    """
    path = Path(path)
    header = _header_kind(path)
    kind = kind or header
    if kind is not None and kind not in INIT_KINDS:
        raise InputError(f"{path}: contour kind {kind!r}: expected one of "
                         f"{', '.join(INIT_KINDS)}")
    records = numeric_lines(path, "the initial contour", 2, "u v")
    pts = np.asarray([v for _, v in records], dtype=np.float64).reshape(-1, 2)
    if size is not None:
        _check_in_image(pts, size, path, [n for n, _ in records])
    keep = np.ones(len(pts), bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)  # consecutive repeats
    pts = pts[keep]
    if len(pts) > 1 and np.all(pts[-1] == pts[0]):
        pts = pts[:-1]  # a closed list that repeats its first point
    distinct = len(np.unique(pts, axis=0))
    kind = kind or ("polygon" if len(pts) < POLYGON_BELOW else "points")
    need = 4 if kind == "bspline" else 3
    if distinct < need:
        raise InputError(f"{path}: expected at least {need} distinct contour points "
                         f"({kind}), found {distinct}")
    outline = _outline(pts, kind, samples)
    centred = pts - pts.mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[-1] <= 1e-9 * max(np.abs(centred).max(), 1):
        raise InputError(f"{path}: expected a contour enclosing an area (at least 1 px²), "
                         f"found collinear points")
    # (a polygon of thousands of vertices, a mask's outline, is checked on 2048 samples of
    # it: the exact test is quadratic in the vertices)
    crossing = self_intersections(outline if kind != "polygon" else
                                  pts if len(pts) <= 2048 else resample_closed(pts, 2048))
    if crossing:
        i, j = crossing[0]
        what = (f"sides {i + 1}-{i + 2} and {j + 1}-{(j + 1) % len(pts) + 1}"
                if kind == "polygon" and len(pts) <= 2048 else "the outline")
        raise InputError(f"{path}: the {kind} contour crosses itself ({what}); expected a "
                         f"simple closed outline")
    area = abs(signed_area(outline))
    if not area >= 1.0:
        raise InputError(f"{path}: expected a contour enclosing an area (at least 1 px²), "
                         f"found {area:.3g} px² (collinear points)")
    if size is not None and not np.all(_inside(outline, size)):
        raise InputError(f"{path}: the {kind} outline through the points leaves the "
                         f"{size[0]}x{size[1]} frames")
    return outline


def _inside(pts, size):
    w, h = size
    return (pts[:, 0] >= -0.5) & (pts[:, 0] < w - 0.5) & (pts[:, 1] >= -0.5) & \
        (pts[:, 1] < h - 0.5)


def _check_in_image(pts, size, path, lines):
    out = ~_inside(pts, size)
    if out.any():
        i = int(np.argmax(out))
        raise InputError(f"{path}:{lines[i]}: point ({pts[i, 0]:g}, {pts[i, 1]:g}) px is "
                         f"outside the {size[0]}x{size[1]} frames")
