"""The appearance test's cell search (``integrity._shift``) in one compiled call.

``integrity._shift`` warps the image back into the template's reference, then runs
``cv2.calcOpticalFlowPyrLK``, which rebuilds the pyramid, the Scharr derivatives and the
windows of the *template* at every call although they never change. :func:`prepare`
computes them once (:class:`CellTemplate`); :func:`shift`, the drop-in for ``_shift``,
keeps OpenCV's fast pyramid and warp of the image behind a small compiled geometry
(:func:`_geometry`) and does the rest in one compiled call (:func:`_cells`): the gain
normalisation, the image's level-1 pyramid, the Lucas-Kanade of every cell, the NCC and
the inside-image test. About 2.3x faster on a 640x480 book
(bench/bench_integrity_kernel.py).

The Lucas-Kanade is OpenCV's (``modules/video/src/lkpyramid.cpp``) step by step, so that
shifts and status are ``_shift``'s: forward-additive with the template's gradient fixed
(only the image is resampled; the template's window, gradient and structure matrix stay:
for a translation this is the inverse-compositional algorithm), OpenCV's fixed point
(14-bit bilinear weights, 1/32 gray level, Scharr derivatives), float32 positions,
reflected borders and zero derivatives beyond, its status and its two stopping rules
(:func:`_track_cell`). OpenCV sums the products in float32, the kernel exactly in
integers: the positions differ by float32 rounding (measured: at most 0.006 px). The
normalisation and the NCC are ``integrity._normalised``'s and ``_cell_ncc``'s
arithmetic in the same order, to the bit.
"""

from dataclasses import dataclass

import cv2
import numba
import numpy as np

from vsreplay.replay import integrity

_local_scale = integrity._local_scale  # bound at import (see measure_kernel)
_shifts_found = integrity.shifts_found

CELL_PX = integrity.CELL_PX
"""Side of the NCC's cell, reference px."""
WIN = CELL_PX + 1
"""Side of the Lucas-Kanade window, px (17, as ``_shift`` asks OpenCV)."""
MAX_LEVEL = 1
"""The pyramid's top level (``maxLevel`` of ``_shift``)."""
MAX_ITER = 20
"""Lucas-Kanade iterations per level at most."""
EPS_PX = 0.01
"""A level stops when an iteration moves the cell by at most this, px of the level."""
MIN_EIG = 1e-4
"""OpenCV's default ``minEigThreshold``: the smaller eigenvalue of the window's
structure matrix over its area, at OpenCV's scale (:attr:`CellTemplate.min_eig`), at
least this."""
FLT_EPSILON = np.float32(np.finfo(np.float32).eps)
W_BITS = 14  # the bilinear weights' fixed point (OpenCV's W_BITS)
FLT_SCALE = np.float32(1.0 / (1 << 20))  # OpenCV's scale of the sums of products
HALF_WIN = np.float32(0.5 * (WIN - 1))
MAX_HALVINGS = 40  # of the image at most (the scale of a degenerate homography is ~0)


@dataclass(frozen=True)
class CellTemplate:
    """What the cells' search needs of an :class:`integrity.AppearanceTemplate`,
    computed once (:func:`prepare`).

    ``L`` is the number of pyramid levels (2; 1 when OpenCV's pyramid stops at level 0,
    the reference's halved side at most the window's), ``K`` the number of cells.

    Attributes
    ----------
    levels : int
        ``L``.
    windows : ndarray, shape (L, K, 3, WIN, WIN), int32
        Per level and cell, the template's window (its top left corner at the cell's
        centre minus 8 px, level px, sampled bilinearly as OpenCV does): the intensity
        of ``ref_u8`` (level 1: of its ``cv2.pyrDown``) in 1/32 gray levels, and its x
        and y Scharr derivatives (32 per gray level per px).
    hessian : ndarray, shape (L, K, 4), float32
        ``A11, A12, A22`` of the window's structure matrix (the sums of the derivatives'
        products times 2^-20, OpenCV's scale) and ``1 / det`` (0 where not usable).
    usable : ndarray, shape (L, K), uint8
        1 where the level's iterations run: the window's corner within the level's
        padding (WIN px), :attr:`min_eig` at least :data:`MIN_EIG` and the determinant
        at least FLT_EPSILON. A cell not usable at level 0 is not found; at level 1 it
        starts level 0 at its centre.
    min_eig : ndarray, shape (L, K), float32
        The smaller eigenvalue of the structure matrix over the window's area, OpenCV's
        scale: (gray levels / px)^2 / 1024.
    mask01 : ndarray, shape (h, w), uint8
        ``tmpl.mask`` as 0 and 1 (where the gains are estimated).
    ref_sums : ndarray, shape (K, 2), float64
        The sum and the sum of squares of each cell of ``tmpl.ref`` (CELL_PX square,
        unit: the normalised intensity), as ``integrity._cell_ncc`` adds them.
    T_inv : ndarray, shape (3, 3), float64
        The template's reference px -> template px (``tmpl.T_inv``).
    """

    levels: int
    windows: np.ndarray
    hessian: np.ndarray
    usable: np.ndarray
    min_eig: np.ndarray
    mask01: np.ndarray
    ref_sums: np.ndarray
    T_inv: np.ndarray


# --------------------------------------------------------------------------- template


def prepare(tmpl):
    """The constant half of the cells' search: each cell's window, gradients and
    structure matrix at each pyramid level of the template (``tmpl.ref_u8`` and its
    ``cv2.pyrDown``, as ``cv2.calcOpticalFlowPyrLK`` builds them), and its NCC sums.

    Parameters
    ----------
    tmpl : integrity.AppearanceTemplate

    Returns
    -------
    CellTemplate
    """
    h, w = tmpl.ref_u8.shape
    levels = 1 if min((w + 1) // 2, (h + 1) // 2) <= WIN else MAX_LEVEL + 1
    centres = np.asarray(tmpl.centres, np.float32)
    k = len(centres)
    windows = np.zeros((levels, k, 3, WIN, WIN), np.int32)
    hessian = np.zeros((levels, k, 4), np.float32)
    usable = np.zeros((levels, k), np.uint8)
    min_eig = np.zeros((levels, k), np.float32)
    img = tmpl.ref_u8
    for level in range(levels):
        if level:
            img = cv2.pyrDown(img)
        I_pad, d_pad = _padded_level(img)
        inv_scale = np.float32(1.0 / (1 << level))
        for i, c in enumerate(centres):
            win = _template_window(I_pad, d_pad, img.shape, c * inv_scale)
            if win is None:  # OpenCV skips the level (at level 0: status 0)
                continue
            windows[level, i] = win
            hessian[level, i], min_eig[level, i], usable[level, i] = _structure(win[1],
                                                                                win[2])
    return CellTemplate(levels, windows, hessian, usable, min_eig,
                        (np.asarray(tmpl.mask) != 0).astype(np.uint8),
                        _ref_sums(tmpl.ref, centres, CELL_PX),
                        np.array(tmpl.T_inv, np.float64))


def _padded_level(img):
    """A pyramid level (h, w) uint8 as OpenCV's Lucas-Kanade reads it, padded by WIN px
    each side: the image reflected (BORDER_REFLECT_101), int64, and its Scharr
    derivatives (h + 2 WIN, w + 2 WIN, 2) int64, zero beyond the image."""
    d = np.stack([cv2.Scharr(img, cv2.CV_16S, 1, 0), cv2.Scharr(img, cv2.CV_16S, 0, 1)],
                 axis=-1).astype(np.int64)
    d_pad = np.zeros((img.shape[0] + 2 * WIN, img.shape[1] + 2 * WIN, 2), np.int64)
    d_pad[WIN:-WIN, WIN:-WIN] = d
    I_pad = cv2.copyMakeBorder(img, WIN, WIN, WIN, WIN, cv2.BORDER_REFLECT_101)
    return I_pad.astype(np.int64), d_pad


def _template_window(I_pad, d_pad, shape, centre):
    """The window (3, WIN, WIN) int64 of a level (of ``shape``) centred at ``centre``
    (2,) float32, level px: the intensity in 1/32 gray levels and the Scharr x and y
    derivatives, bilinear in OpenCV's fixed point; None where OpenCV skips the level
    (the window's corner beyond the padding)."""
    corner = centre - HALF_WIN
    ix, iy = int(np.floor(corner[0])), int(np.floor(corner[1]))
    if ix < -WIN or ix >= shape[1] or iy < -WIN or iy >= shape[0]:
        return None
    wts = _weights(corner[0] - np.float32(ix), corner[1] - np.float32(iy))
    ys, xs = iy + WIN, ix + WIN  # into the padded arrays
    taps = ((0, 0), (0, 1), (1, 0), (1, 1))

    def interpolated(a):
        return sum(int(wt) * a[ys + dy:ys + dy + WIN, xs + dx:xs + dx + WIN]
                   for wt, (dy, dx) in zip(wts, taps, strict=True))

    out = np.empty((3, WIN, WIN), np.int64)
    out[0] = (interpolated(I_pad) + (1 << (W_BITS - 6))) >> (W_BITS - 5)
    for j in (0, 1):
        out[1 + j] = (interpolated(d_pad[..., j]) + (1 << (W_BITS - 1))) >> W_BITS
    return out


def _structure(ix, iy):
    """``(A11, A12, A22, 1/det)`` (4,) float32 of a window's derivatives ``ix``, ``iy``
    (WIN, WIN) int64 (the sums of products times 2^-20, OpenCV's scale), the smaller
    eigenvalue over the window's area (float32, OpenCV's formula), and whether the
    window is usable (uint8: that at least MIN_EIG and the determinant at least
    FLT_EPSILON)."""
    a11, a12, a22 = (np.float32(np.sum(p)) * FLT_SCALE
                     for p in (ix * ix, ix * iy, iy * iy))
    det = a11 * a22 - a12 * a12
    eig = (a22 + a11 - np.sqrt((a11 - a22) * (a11 - a22) + np.float32(4.0) * a12 * a12)) \
        / np.float32(2 * WIN * WIN)
    ok = bool(eig >= np.float32(MIN_EIG) and det >= FLT_EPSILON)
    inv_det = np.float32(1.0) / det if ok else np.float32(0.0)
    return np.array([a11, a12, a22, inv_det], np.float32), eig, np.uint8(ok)


@numba.njit(cache=True)
def _ref_sums(ref, centres, size):
    """Per cell (K,) of ``ref`` (h, w) float32 centred at ``centres`` (K, 2) float32,
    the sum and the sum of squares (K, 2) float64 of its ``size`` square, added as
    ``integrity._cell_ncc`` adds them (the squares in float32)."""
    k = len(centres)
    out = np.zeros((k, 2))
    half = size // 2
    for i in range(k):
        xa = int(centres[i, 0] + 0.5) - half
        ya = int(centres[i, 1] + 0.5) - half
        sa = saa = 0.0
        for dy in range(size):
            for dx in range(size):
                va = ref[ya + dy, xa + dx]
                sa += va
                saa += va * va
        out[i, 0], out[i, 1] = sa, saa
    return out


@numba.njit(cache=True)
def _weights(a, b):
    """OpenCV's bilinear weights ``(w00, w01, w10, w11)`` (int) at the fractions ``a``
    (x) and ``b`` (y), float32: ``(1 - a)(1 - b)`` etc. times 2^14, rounded half to
    even, the last making the sum 2^14."""
    one, s = np.float32(1.0), np.float32(1 << W_BITS)
    w00 = int(np.rint((one - a) * (one - b) * s))
    w01 = int(np.rint(a * (one - b) * s))
    w10 = int(np.rint((one - a) * b * s))
    return w00, w01, w10, (1 << W_BITS) - w00 - w01 - w10


# --------------------------------------------------------------------------- per frame


def shift(ctmpl, tmpl, gray, H, min_ncc=0.7):
    """Where the template's cells are in ``gray`` warped back by ``H``: the drop-in for
    :func:`integrity._shift`, the same outputs.

    Parameters
    ----------
    ctmpl : CellTemplate
        ``prepare(tmpl)``.
    tmpl : integrity.AppearanceTemplate
    gray : ndarray, shape (H, W), uint8
    H : ndarray, shape (3, 3)
        The tracker's homography, template px -> image px.
    min_ncc : float
        A cell is found when its NCC at the shift found is at least this.

    Returns
    -------
    shift : ndarray, shape (K, 2), float64
        Each cell's displacement in the warped image, reference px.
    found : ndarray, shape (K,), bool
        Found: Lucas-Kanade's status 1 (usable at level 0, :class:`CellTemplate`, and
        the window's corner within the padding at every iteration of level 0 and at
        its end), the NCC of the cell there at least ``min_ncc``, and its position
        inside the image.
    scale : float
        The warp's scale, reference px per image px at the reference's centre.
    """
    h, w = tmpl.ref.shape
    if ctmpl.windows.shape[1] != len(tmpl.centres) or ctmpl.mask01.shape != (h, w):
        raise ValueError("ctmpl is not prepare(tmpl): its cells or its size differ")
    to_image, x0, y0, x1, y1, halvings, Mi, scale = _geometry(
        np.ascontiguousarray(H, np.float64), ctmpl.T_inv, w, h, gray.shape[1], gray.shape[0])
    src = gray[y0:y1, x0:x1]
    for _ in range(halvings):
        src = cv2.pyrDown(src)
    cur = cv2.warpPerspective(src, Mi, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_REPLICATE)
    shift, found = _cells(cur, ctmpl.mask01, tmpl.ref, tmpl.centres, ctmpl.ref_sums,
                          ctmpl.windows, ctmpl.hessian, ctmpl.usable, to_image,
                          gray.shape[1], gray.shape[0], min_ncc)
    return shift, found, scale


# --------------------------------------------------------------------------- the warp


@numba.njit(cache=True, error_model="numpy")
def _inv3(A):
    """Inverse (3, 3) float64 of ``A`` (3, 3): the adjugate over the determinant (nan
    when singular)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    out = np.empty((3, 3))
    if det == 0.0:
        out[:] = np.nan
        return out
    out[0, 0] = c00 / det
    out[1, 0] = c01 / det
    out[2, 0] = c02 / det
    out[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) / det
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) / det
    out[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) / det
    out[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) / det
    out[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) / det
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) / det
    return out


@numba.njit(cache=True, error_model="numpy")
def _scale(M, to_image, x, y):
    """:func:`integrity._local_scale` (reference px per image px at the reference
    point (x, y)), nan where it would divide by zero (the point's image at infinity, or
    ``M`` singular) rather than raise."""
    d = to_image[2, 0] * x + to_image[2, 1] * y + to_image[2, 2]
    u = (to_image[0, 0] * x + to_image[0, 1] * y + to_image[0, 2]) / d
    v = (to_image[1, 0] * x + to_image[1, 1] * y + to_image[1, 2]) / d
    q = M[2, 0] * u + M[2, 1] * v + M[2, 2]
    if d == 0.0 or q == 0.0 or not np.isfinite(q):
        return np.nan
    return _local_scale(M, to_image, x, y)


@numba.njit(cache=True)
def _halvings(scale):
    """How many times ``_to_reference`` means to halve the image at the warp's scale
    ``scale`` (reference px per image px): until the scale is above 0.5 (at most
    MAX_HALVINGS; none when ``scale`` is nan)."""
    levels = 0
    while scale * 2.0 ** levels <= 0.5 and levels < MAX_HALVINGS:
        levels += 1
    return levels


@numba.njit(cache=True, error_model="numpy")
def _crop_box(to_image, w, h, gw, gh, margin):
    """``_crop``'s part ``(x0, y0, x1, y1)`` of the image (gh, gw) that the reference
    (w, h) reads through ``to_image`` (reference px -> image px): the bounding box of its
    corners' images ``margin`` px wider, clipped to the image; the whole image when a
    corner's image is not finite or the box is less than 2 px wide."""
    lo_x = lo_y = np.inf
    hi_x = hi_y = -np.inf
    for corner in range(4):
        cx = float(w) if corner == 1 or corner == 2 else 0.0
        cy = float(h) if corner >= 2 else 0.0
        d = to_image[2, 0] * cx + to_image[2, 1] * cy + to_image[2, 2]
        u = (to_image[0, 0] * cx + to_image[0, 1] * cy + to_image[0, 2]) / d
        v = (to_image[1, 0] * cx + to_image[1, 1] * cy + to_image[1, 2]) / d
        if not (np.isfinite(u) and np.isfinite(v)):
            return 0, 0, gw, gh
        lo_x, hi_x = min(lo_x, u), max(hi_x, u)
        lo_y, hi_y = min(lo_y, v), max(hi_y, v)
    x0 = int(min(max(np.floor(lo_x - margin), 0.0), gw - 1.0))
    y0 = int(min(max(np.floor(lo_y - margin), 0.0), gh - 1.0))
    x1 = int(min(max(np.ceil(hi_x + margin) + 1.0, 1.0), float(gw)))
    y1 = int(min(max(np.ceil(hi_y + margin) + 1.0, 1.0), float(gh)))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return 0, 0, gw, gh
    return x0, y0, x1, y1


@numba.njit(cache=True, error_model="numpy")
def _geometry(H, T_inv, w, h, gw, gh):
    """What ``_to_reference`` warps for a reference (w, h) of an image (gh, gw):
    ``to_image`` (3, 3), reference px -> image px (``H @ T_inv``, NumPy's product); the
    crop ``x0, y0, x1, y1`` (px); the number of ``cv2.pyrDown`` of it (as many as the
    scale asks, while the smaller side is above 32 px); the map (3, 3) reference px ->
    px of the halved crop (for WARP_INVERSE_MAP); and the scale (reference px per image
    px at the reference's centre, :func:`integrity._local_scale`)."""
    to_image = H @ T_inv
    M = _inv3(to_image)  # image px -> reference px
    scale = _scale(M, to_image, 0.5 * w, 0.5 * h)
    levels = _halvings(scale)
    x0, y0, x1, y1 = _crop_box(to_image, w, h, gw, gh, 4.0 * 2.0 ** levels)
    sw, sh = x1 - x0, y1 - y0
    done = 0
    while done < levels and min(sw, sh) > 32:  # cv2.pyrDown's size
        sw, sh = (sw + 1) // 2, (sh + 1) // 2
        done += 1
    f = 2.0 ** done
    Mi = np.empty((3, 3))
    for j in range(3):
        Mi[0, j] = (to_image[0, j] - x0 * to_image[2, j]) / f
        Mi[1, j] = (to_image[1, j] - y0 * to_image[2, j]) / f
        Mi[2, j] = to_image[2, j]
    return to_image, x0, y0, x1, y1, done, Mi, scale


# --------------------------------------------------------------------------- the cells


@numba.njit(cache=True)
def _cells(cur, mask01, ref, centres, ref_sums, windows, hessian, usable, to_image, width,
           height, min_ncc):
    """The normalisation, Lucas-Kanade and verification of the cells in the warped image
    ``cur`` (h, w) uint8: ``(shift (K, 2) float64, found (K,) bool)`` as :func:`shift`
    returns them. ``mask01``, ``ref_sums`` and the Lucas-Kanade arrays as
    :class:`CellTemplate` holds them, ``ref`` and ``centres`` the template's,
    ``to_image`` reference px -> image px, the image ``width`` x ``height`` px."""
    lut_u8, lut_n = _gain_tables(cur, mask01)
    cur_u8 = _apply_table(cur, lut_u8)
    p1, status = _lucas_kanade(cur_u8, windows, hessian, usable, centres)
    return _verify(ref, ref_sums, cur, lut_n, centres, p1, status, to_image, width, height,
                   min_ncc)


@numba.njit(cache=True, error_model="numpy")
def _gain_tables(cur, mask01):
    """``integrity._normalised`` of each gray level (256,) for the warped image ``cur``
    (h, w) uint8 inside ``mask01`` (h, w) uint8 0/1, to the bit: uint8 at 128 + 40 per
    unit, and float32. Its sums are of integers below 2^53, exact in any order: they
    are taken in integers."""
    h, w = cur.shape
    s = ss = n = 0
    for y in range(h):
        for x in range(w):
            m = np.int64(mask01[y, x])
            v = np.int64(cur[y, x]) * m
            s += v
            ss += v * v
            n += m
    mean = s / max(n, 1)
    std = np.sqrt(max(ss / max(n, 1) - mean * mean, 1e-12))
    lut_n = np.empty(256, np.float32)
    lut_u8 = np.empty(256, np.uint8)
    for g in range(256):
        v = (np.float32(g) - mean) / std
        lut_n[g] = v
        lut_u8[g] = np.uint8(min(255.0, max(0.0, v * 40.0 + 128.5)))
    return lut_u8, lut_n


@numba.njit(cache=True)
def _apply_table(img, lut):
    """``lut[img]`` (h, w) uint8 of ``img`` (h, w) uint8 and ``lut`` (256,) uint8."""
    h, w = img.shape
    out = np.empty((h, w), np.uint8)
    for y in range(h):
        row, dst = img[y], out[y]
        for x in range(w):
            dst[x] = lut[row[x]]
    return out


@numba.njit(cache=True)
def _reflect101(p, n):
    """Index ``p`` reflected into [0, n) about the end pixels (OpenCV's
    BORDER_REFLECT_101, repeated for a far ``p``)."""
    if n == 1:
        return 0
    while p < 0 or p >= n:
        p = -p if p < 0 else 2 * n - 2 - p
    return p


@numba.njit(cache=True)
def pyr_down(src):
    """``cv2.pyrDown(src)`` of a uint8 image (h, w), to the bit: the 5x5 binomial
    (1 4 6 4 1)^2 / 256 at the even pixels, BORDER_REFLECT_101, rounded half up;
    ((h + 1) // 2, (w + 1) // 2) uint8."""
    h, w = src.shape
    dh, dw = (h + 1) // 2, (w + 1) // 2
    out = np.empty((dh, dw), np.uint8)
    col = np.empty(w + 4, np.int32)  # a row filtered vertically, 2 px reflected each side
    for y in range(dh):
        r0, r1 = src[_reflect101(2 * y - 2, h)], src[_reflect101(2 * y - 1, h)]
        r2, r3, r4 = src[2 * y], src[_reflect101(2 * y + 1, h)], src[_reflect101(2 * y + 2, h)]
        for x in range(w):
            col[x + 2] = (np.int32(r0[x]) + np.int32(r4[x])
                          + 4 * (np.int32(r1[x]) + np.int32(r3[x])) + 6 * np.int32(r2[x]))
        for t in (-2, -1, w, w + 1):
            col[t + 2] = col[_reflect101(t, w) + 2]
        for x in range(dw):
            v = (col[2 * x] + col[2 * x + 4] + 4 * (col[2 * x + 1] + col[2 * x + 3])
                 + 6 * col[2 * x + 2])
            out[y, x] = np.uint8((v + 128) >> 8)
    return out


# --------------------------------------------------------------------------- Lucas-Kanade


@numba.njit(cache=True)
def _lucas_kanade(cur_u8, windows, hessian, usable, centres):
    """The cells' positions (K, 2) float32 in ``cur_u8`` (h, w) uint8, reference px, and
    their status (K,) uint8: OpenCV's pyramidal Lucas-Kanade, from the top level
    (starting at the cells' centres) down, each level starting from twice the last's
    result."""
    levels = windows.shape[0]
    k = len(centres)
    nxt = np.empty((k, 2), np.float32)
    status = np.ones(k, np.uint8)
    J1 = pyr_down(cur_u8) if levels > 1 else cur_u8
    for level in range(levels - 1, -1, -1):
        J = J1 if level == 1 else cur_u8
        inv = np.float32(1.0 / (1 << level))
        for i in range(k):
            if level == levels - 1:
                nxt[i, 0] = centres[i, 0] * inv
                nxt[i, 1] = centres[i, 1] * inv
            else:
                nxt[i, 0] *= np.float32(2.0)
                nxt[i, 1] *= np.float32(2.0)
            if not usable[level, i]:
                if level == 0:
                    status[i] = 0
                continue
            ok = _track_cell(J, windows[level, i], hessian[level, i], nxt[i])
            if level == 0 and not (ok and _in_padding(nxt[i, 0], nxt[i, 1], J.shape)):
                status[i] = 0
    return nxt, status


@numba.njit(cache=True)
def _in_padding(x, y, shape):
    """Whether the window centred at ``(x, y)`` (float32, px) has its corner within
    OpenCV's padding of an image of ``shape`` (h, w): in [-WIN, w) x [-WIN, h)."""
    ix = int(np.floor(x - HALF_WIN))
    iy = int(np.floor(y - HALF_WIN))
    return -WIN <= ix < shape[1] and -WIN <= iy < shape[0]


@numba.njit(cache=True)
def _track_cell(J, win, hess, pt):
    """One level's iterations for one cell in ``J`` (h, w) uint8: ``pt`` (2,) float32,
    the window's centre, updated in place; False when the window's corner left the
    padding (OpenCV's status 0 at level 0). ``win`` (3, WIN, WIN) and ``hess`` (4,) as
    :class:`CellTemplate` holds them.

    Each iteration moves by ``A^-1 b`` (b: :func:`_mismatch`); the level stops after
    MAX_ITER, or when the move is at most EPS_PX, or when it undoes the last one within
    EPS_PX in x and y (an oscillation: then half way back)."""
    a11, a12, a22, inv_det = hess[0], hess[1], hess[2], hess[3]
    nx, ny = pt[0] - HALF_WIN, pt[1] - HALF_WIN
    px = py = np.float32(0.0)
    for j in range(MAX_ITER):
        ix, iy = int(np.floor(nx)), int(np.floor(ny))
        if ix < -WIN or ix >= J.shape[1] or iy < -WIN or iy >= J.shape[0]:
            return False
        ib1, ib2 = _mismatch(J, ix, iy, nx - np.float32(ix), ny - np.float32(iy), win)
        b1 = np.float32(ib1) * FLT_SCALE
        b2 = np.float32(ib2) * FLT_SCALE
        dx = (a12 * b2 - a22 * b1) * inv_det
        dy = (a12 * b1 - a11 * b2) * inv_det
        nx += dx
        ny += dy
        pt[0], pt[1] = nx + HALF_WIN, ny + HALF_WIN
        if np.float64(dx) * np.float64(dx) + np.float64(dy) * np.float64(dy) \
                <= EPS_PX * EPS_PX:
            break
        if j > 0 and abs(dx + px) < EPS_PX and abs(dy + py) < EPS_PX:
            pt[0] -= dx * np.float32(0.5)
            pt[1] -= dy * np.float32(0.5)
            break
        px, py = dx, dy
    return True


@numba.njit(cache=True)
def _mismatch(J, ix, iy, a, b, win):
    """``(ib1, ib2)`` (int): the sums over the window of the image minus the template
    times the template's x and y derivatives, OpenCV's fixed point; the image ``J``
    (h, w) uint8 sampled bilinearly (OpenCV's 14-bit weights at the fractions ``a``,
    ``b`` float32, rounded to 1/32 gray level) with the window's corner at pixel
    ``(ix, iy)``, reflected beyond the image's edges."""
    h, w = J.shape
    w00, w01, w10, w11 = _weights(a, b)
    if 0 <= ix and ix + WIN < w and 0 <= iy and iy + WIN < h:
        return _mismatch_inside(J, ix, iy, np.int32(w00), np.int32(w01), np.int32(w10),
                                np.int32(w11), win)
    rows = np.empty(WIN + 1, np.int64)
    cols = np.empty(WIN + 1, np.int64)
    for t in range(WIN + 1):
        rows[t] = _reflect101(iy + t, h)
        cols[t] = _reflect101(ix + t, w)
    ib1 = ib2 = 0
    for y in range(WIN):
        ra, rb = rows[y], rows[y + 1]
        for x in range(WIN):
            ca, cb = cols[x], cols[x + 1]
            v = (np.int64(J[ra, ca]) * w00 + np.int64(J[ra, cb]) * w01
                 + np.int64(J[rb, ca]) * w10 + np.int64(J[rb, cb]) * w11
                 + (1 << (W_BITS - 6))) >> (W_BITS - 5)
            diff = v - np.int64(win[0, y, x])
            ib1 += diff * np.int64(win[1, y, x])
            ib2 += diff * np.int64(win[2, y, x])
    return ib1, ib2


@numba.njit(cache=True)
def _mismatch_inside(J, ix, iy, w00, w01, w10, w11, win):
    """:func:`_mismatch` of a window whose bilinear reads are all inside ``J``, a row at
    a time in int32 (the compiler vectorises it): a read times its weight is below 2^22,
    a difference times a derivative below 2^25 (8160 x 4080), a row's sum of 17 of them
    below 2^30; the rows are added in int64."""
    rnd = np.int32(1 << (W_BITS - 6))
    shift = np.int32(W_BITS - 5)
    ib1 = ib2 = 0
    for y in range(WIN):
        ra, rb = J[iy + y, ix:ix + WIN + 1], J[iy + y + 1, ix:ix + WIN + 1]
        ti, tx, ty = win[0, y], win[1, y], win[2, y]
        s1 = s2 = np.int32(0)
        for x in range(WIN):
            v = np.int32((np.int32(ra[x]) * w00 + np.int32(ra[x + 1]) * w01
                          + np.int32(rb[x]) * w10 + np.int32(rb[x + 1]) * w11 + rnd) >> shift)
            diff = np.int32(v - ti[x])
            s1 = np.int32(s1 + np.int32(diff * tx[x]))
            s2 = np.int32(s2 + np.int32(diff * ty[x]))
        ib1 += s1
        ib2 += s2
    return ib1, ib2


# --------------------------------------------------------------------------- verification


@numba.njit(cache=True, error_model="numpy")
def _verify(ref, ref_sums, cur, lut_n, c0, c1, status, to_image, width, height, min_ncc):
    """``integrity._verify`` to the bit, its normalised image being ``lut_n[cur]``
    (``cur`` (h, w) uint8, ``lut_n`` (256,) float32): the shifts (K, 2) float64 of the
    cells from ``c0`` to ``c1`` (K, 2) float32 and which were found (K,) bool: the
    flow's ``status`` (K,) uint8 1, the NCC (:func:`_cell_ncc`) at least ``min_ncc``,
    and ``c1`` inside the image (``width`` x ``height``) through ``to_image``."""
    return _shifts_found(c0, c1, status, _cell_ncc(ref, ref_sums, cur, lut_n, c0, c1, CELL_PX),
                         to_image, width, height, min_ncc)


@numba.njit(cache=True, error_model="numpy")
def _cell_ncc(ref, ref_sums, cur, lut_n, c0, c1, size):
    """``integrity._cell_ncc`` to the bit (the same operations in the same order, the
    template's sums ``ref_sums`` (K, 2) taken once, the sample positions once per row
    and column): the NCC (K,) of each cell of ``ref`` centred at ``c0`` (K, 2) with
    ``lut_n[cur]`` sampled bilinearly around ``c1`` (K, 2); -1 where the cell leaves
    it."""
    k = len(c0)
    out = np.full(k, -1.0)
    h, w = cur.shape
    half = size // 2
    xi = np.empty(size, np.int64)
    yi = np.empty(size, np.int64)
    fx = np.empty(size)
    fy = np.empty(size)
    for i in range(k):
        x1, y1 = c1[i, 0], c1[i, 1]
        if not (x1 - half >= 0 and y1 - half >= 0 and x1 + half < w - 1
                and y1 + half < h - 1):
            continue
        xa = int(c0[i, 0] + 0.5) - half
        ya = int(c0[i, 1] + 0.5) - half
        for t in range(size):
            x = x1 - c0[i, 0] + xa + t
            y = y1 - c0[i, 1] + ya + t
            xi[t], yi[t] = int(np.floor(x)), int(np.floor(y))
            fx[t], fy[t] = x - xi[t], y - yi[t]
        sa, saa = ref_sums[i, 0], ref_sums[i, 1]
        sb = sbb = sab = 0.0
        n = size * size
        for dy in range(size):
            ry0, ry1 = cur[yi[dy]], cur[yi[dy] + 1]
            gy = fy[dy]
            for dx in range(size):
                va = ref[ya + dy, xa + dx]
                gx, cx = fx[dx], xi[dx]
                vb = ((1 - gx) * (1 - gy) * lut_n[ry0[cx]] + gx * (1 - gy) * lut_n[ry0[cx + 1]]
                      + (1 - gx) * gy * lut_n[ry1[cx]] + gx * gy * lut_n[ry1[cx + 1]])
                sb += vb
                sbb += vb * vb
                sab += va * vb
        va_ = saa - sa * sa / n
        vb_ = sbb - sb * sb / n
        if va_ > 1e-9 and vb_ > 1e-9:
            out[i] = (sab - sa * sb / n) / np.sqrt(va_ * vb_)
    return out
