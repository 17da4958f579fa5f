"""The VOT toolkit's formats: regions, their pixel convention, sequences and results files.

The toolkit rasterises a polygon by rounding its vertices and filling each integer row's
span, both ends included (``vot/region/raster.py``; the same code in libtrax's
``region.c``): a vertex at integer ``k`` is on pixel ``k``, so pixel centres are at integer
coordinates there as in vsreplay (OpenCV): polygon vertices need no shift
(:data:`VOT_OFFSET_PX` is 0). A rectangle ``x,y,w,h`` covers pixels ``x .. x+w-1`` and
``y .. y+h-1``: its corners, as pixel centres, are ``(x, y)`` and ``(x+w-1, y+h-1)``
(libtrax's conversion; the Python toolkit's own uses ``x+w``, one pixel more).
"""

import math
from pathlib import Path

import numpy as np

from vsreplay.errors import InputError

#: VOT's coordinate of a polygon vertex minus vsreplay's, px (both axes).
VOT_OFFSET_PX = 0.0
#: The results file's special codes: initialisation, failure, skipped (unknown).
CODE_INIT, CODE_FAILURE, CODE_SKIP = 1, 2, 0


def to_vot_px(points_px):
    """vsreplay px (N, 2) -> the VOT toolkit's (N, 2) (plus :data:`VOT_OFFSET_PX`)."""
    return np.asarray(points_px, dtype=np.float64) + VOT_OFFSET_PX


def from_vot_px(points_vot):
    """The VOT toolkit's (N, 2) -> vsreplay px (N, 2)."""
    return np.asarray(points_vot, dtype=np.float64) - VOT_OFFSET_PX


def format_polygon(points_px):
    """One ``groundtruth.txt`` line: the polygon ``x1,y1,...,xn,yn`` in VOT's convention,
    each number written so that it reads back to the same double (17 significant
    digits)."""
    return ",".join(repr(float(v)) for v in to_vot_px(points_px).ravel())


def region_count_ok(n):
    """Whether ``n`` numbers make a VOT record: a special code (1), a rectangle (4) or a
    polygon of at least 3 vertices (an even count from 6)."""
    return n in (1, 4) or (n >= 6 and n % 2 == 0)


def parse_region(text, where):
    """A VOT region line: ``("code", int)``, ``("rectangle", (x, y, w, h))`` or
    ``("polygon", (n, 2) array)``, coordinates in VOT's convention. InputError naming
    ``where`` (file:line) otherwise. Mask regions (``m...``) are refused."""
    body = text.strip()
    if body.startswith("m"):
        raise InputError(f"{where}: a mask region; expected a special code, a rectangle or "
                         f"a polygon")
    try:
        vals = [float(x) for x in body.replace(",", " ").split()]
    except ValueError:
        raise InputError(f"{where}: expected numbers separated by commas") from None
    if not region_count_ok(len(vals)):
        raise InputError(f"{where}: expected a code, 4 numbers (x,y,w,h) or a polygon "
                         f"(x1,y1,...,xn,yn, n >= 3), found {len(vals)} numbers")
    if len(vals) == 1:
        code = vals[0]
        if code not in (CODE_INIT, CODE_FAILURE, CODE_SKIP):
            raise InputError(f"{where}: special code {code:g}: expected 0 (skipped), "
                             f"1 (initialisation) or 2 (failure)")
        return "code", int(code)
    if any(math.isinf(v) for v in vals):
        raise InputError(f"{where}: expected finite numbers")
    if len(vals) == 4:
        return "rectangle", tuple(vals)
    return "polygon", np.array(vals).reshape(-1, 2)


def rectangle_corners(x, y, w, h):
    """The corners (4, 2) of rectangle ``x,y,w,h`` as the centres of its corner pixels:
    ``(x, y), (x+w-1, y), (x+w-1, y+h-1), (x, y+h-1)``."""
    return np.array([[x, y], [x + w - 1, y], [x + w - 1, y + h - 1], [x, y + h - 1]],
                    dtype=np.float64)


def bounding_rectangle(points):
    """``(x, y, w, h)`` of the rectangle whose corner pixels' centres bound ``points``
    (n, 2) (the inverse of :func:`rectangle_corners` for a box)."""
    lo, hi = np.min(points, axis=0), np.max(points, axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0] - lo[0] + 1), float(hi[1] - lo[1] + 1)


def region_points(kind, value):
    """The vertices (n, 2) in VOT's convention of a rectangle or polygon region."""
    if kind == "rectangle":
        return rectangle_corners(*value)
    return np.asarray(value, dtype=np.float64)


def read_lines(path):
    """The lines of a VOT text file (groundtruth, results, tags)."""
    from vsreplay.fileio import read_bounded

    try:
        return read_bounded(path, "VOT file").decode("utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text") from None


def parse_sequence_file(path):
    """The ``sequence`` metadata file: ``key=value`` lines -> dict of str."""
    out = {}
    for i, line in enumerate(read_lines(path), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        key, sep, value = line.partition("=")
        if not sep:
            raise InputError(f"{path}:{i}: expected key=value")
        out[key.strip()] = value.strip()
    return out


def frame_file(index, suffix=".png"):
    """The VOT name of frame ``index`` (0-based here; VOT numbers from 1, 8 digits)."""
    return f"{index + 1:08d}{suffix}"


def write_sequence(out, name, images, polygons_px, tags, fps, size):
    """Write a VOT sequence folder's files into the (new, empty) folder ``out``.

    Parameters
    ----------
    out : Path
    name : str
    images : iterable of (index, PNG bytes)
        The frames, encoded.
    polygons_px : ndarray, shape (T, n, 2), float64, vsreplay px
        The region per frame.
    tags : dict of str to ndarray (T,) bool
        Per-frame tags (``occlusion``, ...), each written as ``NAME.tag``.
    fps : float
    size : (int, int)
        Width and height, px.
    """
    out = Path(out)
    (out / "color").mkdir(parents=True)
    count = 0
    for index, png in images:
        (out / "color" / frame_file(index)).write_bytes(png)
        count += 1
    (out / "groundtruth.txt").write_text("".join(format_polygon(p) + "\n"
                                                 for p in polygons_px))
    for tag, flags in sorted(tags.items()):
        (out / f"{tag}.tag").write_text("".join(f"{int(bool(f))}\n" for f in flags))
    # the toolkit reads fps, width, height and length as integers
    rate = int(fps) if float(fps).is_integer() else round(fps)
    (out / "sequence").write_text(
        f"channels.color=color/%08d.png\nformat=default\nfps={rate}\nname={name}\n"
        f"width={size[0]}\nheight={size[1]}\nlength={count}\n")
    return count


def read_results(path, n_frames, n_samples, corners0=None):
    """A VOT results file: ``(codes, contours, homographies)``.

    Returns
    -------
    codes : list of str or None
        Per frame: "init" (code 1), "skip" (code 0), "lost" (code 2, a failure) or None
        (a region).
    contours : ndarray, shape (T, n_samples, 2), float64, vsreplay px
        A polygon of ``n_samples`` vertices taken sample for sample; any other polygon
        resampled evenly in arc length; NaN where there is no region or it is a
        target's corners (below).
    homographies : ndarray, shape (T, 3, 3), float64
        For a region of 4 vertices (a rectangle too) on a target with corners
        (``corners0``: its corners in frame 0, vsreplay px): the homography frame 0 ->
        that frame of the corners; the contour follows it. NaN elsewhere.
    """
    from vsreplay.geometry.homography import homography_from_points
    from vsreplay.geometry.polygon import resample_closed

    lines = [(i, ln) for i, ln in enumerate(read_lines(path), start=1) if ln.strip()]
    if len(lines) != n_frames:
        raise InputError(f"{path}: {len(lines)} records for {n_frames} frames; expected one "
                         f"per frame, frame 0 included")
    codes = []
    contours = np.full((n_frames, n_samples, 2), np.nan)
    H = np.full((n_frames, 3, 3), np.nan)
    for k, (i, line) in enumerate(lines):
        kind, value = parse_region(line, f"{path}:{i}")
        if kind == "code":
            codes.append({CODE_INIT: "init", CODE_SKIP: "skip", CODE_FAILURE: "lost"}[value])
            continue
        codes.append(None)
        pts = from_vot_px(region_points(kind, value))
        if not np.all(np.isfinite(pts)):
            continue
        if len(pts) == 4 and corners0 is not None and n_samples != 4:
            H[k] = homography_from_points(corners0, pts)
        elif len(pts) == n_samples:
            contours[k] = pts
        else:
            contours[k] = resample_closed(pts, n_samples)
    return codes, contours, H
