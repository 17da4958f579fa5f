"""The seed tracker's integrity tests: is the contour it reports still on the target?

Edges alone cannot tell: a side that slid onto a stronger edge nearby (a box's silhouette
beside the printed face's own edge) is found, has the right polarity and fits a
homography. Two tests look further:

- **appearance** (:func:`appearance_shift`): the image warped back into the template by
  the tracker's homography is compared with the first image there, cell by cell. Each
  textured, distinctive cell of the template (16 px at a reference scale where the
  template is about 160 px long) is found again in the warped image by pyramidal
  Lucas-Kanade (gain and offset removed first: exposure and white balance drift) and
  kept when its NCC there is high; the cells' shifts, fitted by a homography (RANSAC),
  say where the template truly is. An occluded cell matches nowhere and abstains; a
  shifted one is evidence. The test fires when the outline that homography implies is
  more than ``fire_px`` (RMS) from the tracker's.
- **innovation** (:class:`NisWindow`): the filter's NIS summed over a window of frames
  against the chi-square bound of the summed degrees of freedom, at the noise scale the
  first frames of the run showed (the tracker's 1 px measurement noise is a bound, not
  the edges' spread). It is reported beside the appearance test.

Theory and measurements: docs/seed-tracker.md, "Integrity".
"""

import collections
from dataclasses import dataclass

import cv2
import numba
import numpy as np
from scipy import stats

from vsreplay.geometry.homography import apply_homography, homography_from_points


@dataclass(frozen=True)
class AppearanceTemplate:
    """The first image's appearance of a target, cut into cells (:func:`appearance_template`).

    Attributes
    ----------
    T, T_inv : ndarray, shape (3, 3)
        Template px -> reference px (a scale and a shift), and back.
    ref : ndarray, shape (h, w), float32
        The first image in reference px, gain-normalised (zero mean, unit std in the mask).
    ref_u8 : ndarray, shape (h, w), uint8
        The same at 128 + 40 per unit (Lucas-Kanade's input).
    centres : ndarray, shape (K, 2), float32
        Cell centres, reference px.
    outline : ndarray, shape (M, 2), float64
        The template outline, template px (the error is measured on it).
    scale : float
        Reference px per template px.
    mask : ndarray, shape (h, w), uint8
        The template's inside (eroded), reference px: where the gains are estimated.
    """

    T: np.ndarray
    T_inv: np.ndarray
    ref: np.ndarray
    ref_u8: np.ndarray
    centres: np.ndarray
    outline: np.ndarray
    scale: float
    mask: np.ndarray


CELL_PX = 16
"""Side of a cell, reference px."""


def appearance_template(gray, outline_px, noise_sigma, long_px=160.0, pad_px=8):
    """Cut the first image's appearance inside ``outline_px`` into cells.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
        The first image.
    outline_px : ndarray, shape (M, 2), float
        The target's outline in it, px.
    noise_sigma : float
        The image's noise, gray levels: a cell is textured when its spread is above 4
        times it (and 3 levels).
    long_px : float
        The template's longer side in reference px (at most 2 px per image px).
    pad_px : int
        Margin of the reference around the template, reference px.

    Returns
    -------
    AppearanceTemplate or None
        None when fewer than 6 cells are textured and distinctive (a plain target).
    """
    outline = np.asarray(outline_px, dtype=np.float64)
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    # a small template is upsampled (up to 2x): cells of 16 px need a template of 80 px
    s = min(2.0, long_px / max(float(np.max(hi - lo)), 1.0))
    T = np.array([[s, 0.0, pad_px - s * lo[0]], [0.0, s, pad_px - s * lo[1]], [0, 0, 1.0]])
    w, h = (np.ceil(s * (hi - lo)).astype(int) + 2 * pad_px + 1)
    ref = _to_reference(gray, T, (w, h), s)
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round(apply_homography(T, outline) * 16).astype(np.int32)], 255,
                 cv2.LINE_8, 4)
    mask = cv2.erode(mask, np.ones((5, 5), np.uint8))
    half = CELL_PX // 2
    ys, xs = np.mgrid[half + pad_px:h - half - pad_px:CELL_PX,
                      half + pad_px:w - half - pad_px:CELL_PX]
    centres = []
    gx = cv2.Sobel(ref, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(ref, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    floor = max(3.0, 4.0 * noise_sigma)
    for x, y in zip(xs.ravel(), ys.ravel(), strict=True):
        win = np.s_[y - half:y + half, x - half:x + half]
        if mask[win].min() == 0 or ref[win].std() < floor:
            continue
        a, b, c = (float(np.sum(g)) for g in (gx[win] ** 2, gx[win] * gy[win], gy[win] ** 2))
        lam = np.linalg.eigvalsh([[a, b], [b, c]])
        if lam[0] < 0.1 * lam[1]:  # one-dimensional texture (a stripe): slides along itself
            continue
        if _self_similar(ref, x, y, half, pad_px):
            continue
        centres.append((x - 0.5, y - 0.5))  # the cell's centre between pixels
    if len(centres) < 6:
        return None
    ref_u8, norm = _normalised(ref, mask)
    return AppearanceTemplate(T, np.linalg.inv(T), norm, ref_u8,
                              np.array(centres, np.float32), outline, s, mask)


def _self_similar(ref, x, y, half, reach, ncc_max=0.8):
    """Whether the cell of ``ref`` centred at (x, y) looks like itself shifted by 3 to
    ``reach`` px (a repeated print: a grid, a row of letters), where the flow could lock
    onto a neighbour."""
    cell = ref[y - half:y + half, x - half:x + half]
    around = ref[max(y - half - reach, 0):y + half + reach,
                 max(x - half - reach, 0):x + half + reach]
    score = cv2.matchTemplate(around, cell, cv2.TM_CCOEFF_NORMED)
    cy, cx = min(reach, y - half), min(reach, x - half)
    score[max(cy - 2, 0):cy + 3, max(cx - 2, 0):cx + 3] = -1.0
    return bool(score.max() > ncc_max)


def _to_reference(gray, M, size, scale):
    """``gray`` mapped by ``M`` (image px -> reference px, its scale ``scale`` reference px
    per image px) into an image of ``size`` (w, h), float32; downscaled images are
    blurred first by halving (cv2.pyrDown) so that the warp does not alias."""
    levels = 0
    while scale * 2.0 ** levels <= 0.5:
        levels += 1
    src, M = _crop(gray, M, size, 4 * 2 ** levels)
    for _ in range(levels):
        if min(src.shape[:2]) <= 32:
            break
        src = cv2.pyrDown(src)
        M = M @ np.diag([2.0, 2.0, 1.0])
    return cv2.warpPerspective(src, M, size, flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE).astype(np.float32)


def _crop(gray, M, size, margin):
    """The part of ``gray`` the reference image of ``size`` (w, h) reads through ``M``
    (image px -> reference px), ``margin`` px wider (the pyramid's and the bilinear
    reads' reach), and ``M`` for it: the pyramid and the warp then cost in proportion to
    the target's area, not the image's."""
    w, h = size
    corners = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    at = apply_homography(np.linalg.inv(M), corners)
    gh, gw = gray.shape[:2]
    if not np.all(np.isfinite(at)):
        return gray, M
    x0, y0 = np.clip(np.floor(at.min(axis=0) - margin), 0, [gw - 1, gh - 1]).astype(int)
    x1, y1 = np.clip(np.ceil(at.max(axis=0) + margin) + 1, 1, [gw, gh]).astype(int)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return gray, M
    shift = np.array([[1.0, 0.0, x0], [0.0, 1.0, y0], [0.0, 0.0, 1.0]])
    return gray[y0:y1, x0:x1], M @ shift


def appearance_shift(tmpl, gray, H, min_ncc=0.7):
    """Where the template's cells are in ``gray`` warped back by ``H``.

    Parameters
    ----------
    tmpl : AppearanceTemplate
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
        Found (the flow converged, its window inside the image, the NCC high enough).
    """
    return _shift(tmpl, gray, H, min_ncc)[:2]


def _shift(tmpl, gray, H, min_ncc):
    """:func:`appearance_shift`, and the warp's scale (reference px per image px)."""
    h, w = tmpl.ref.shape
    to_image = H @ tmpl.T_inv  # reference px -> image px
    M = np.linalg.inv(to_image)
    scale = _local_scale(M, to_image, 0.5 * w, 0.5 * h)
    cur = _to_reference(gray, M, (w, h), scale)
    cur_u8, cur_n = _normalised(cur, tmpl.mask)
    p1, st, _ = cv2.calcOpticalFlowPyrLK(
        tmpl.ref_u8, cur_u8, tmpl.centres.reshape(-1, 1, 2), None,
        winSize=(CELL_PX + 1, CELL_PX + 1), maxLevel=1,
        criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.01))
    shift, found = _verify(tmpl.ref, cur_n, tmpl.centres, p1.reshape(-1, 2), st.ravel(),
                           to_image, gray.shape[1], gray.shape[0], CELL_PX, min_ncc)
    return shift, found, scale


@numba.njit(cache=True)
def _local_scale(M, to_image, x, y):
    """Reference px per image px of the map ``M`` (image -> reference) at the image of the
    reference point (x, y): the square root of its Jacobian's determinant there."""
    d = to_image[2, 0] * x + to_image[2, 1] * y + to_image[2, 2]
    u = (to_image[0, 0] * x + to_image[0, 1] * y + to_image[0, 2]) / d
    v = (to_image[1, 0] * x + to_image[1, 1] * y + to_image[1, 2]) / d
    q = M[2, 0] * u + M[2, 1] * v + M[2, 2]
    px = (M[0, 0] * u + M[0, 1] * v + M[0, 2]) / q
    py = (M[1, 0] * u + M[1, 1] * v + M[1, 2]) / q
    a = (M[0, 0] - px * M[2, 0]) / q
    b = (M[0, 1] - px * M[2, 1]) / q
    c = (M[1, 0] - py * M[2, 0]) / q
    e = (M[1, 1] - py * M[2, 1]) / q
    return np.sqrt(abs(a * e - b * c))


@numba.njit(cache=True)
def _normalised(img, mask):
    """``img`` (h, w) float32 with zero mean and unit spread inside ``mask``: as float32,
    and as uint8 at 128 + 40 per unit (for Lucas-Kanade, which wants 8 bits)."""
    s = ss = 0.0
    n = 0
    h, w = img.shape
    for y in range(h):
        for x in range(w):
            if mask[y, x]:
                v = img[y, x]
                s += v
                ss += v * v
                n += 1
    mean = s / max(n, 1)
    std = np.sqrt(max(ss / max(n, 1) - mean * mean, 1e-12))
    out = np.empty((h, w), np.float32)
    u8 = np.empty((h, w), np.uint8)
    for y in range(h):
        for x in range(w):
            v = (img[y, x] - mean) / std
            out[y, x] = v
            u8[y, x] = np.uint8(min(255.0, max(0.0, v * 40.0 + 128.5)))
    return u8, out


@numba.njit(cache=True)
def _verify(ref, cur, c0, c1, status, to_image, width, height, size, min_ncc):
    """Shifts (K, 2) of the cells and which were found: the flow's status, the NCC at the
    flow's position at least ``min_ncc``, and that position inside the image."""
    return shifts_found(c0, c1, status, _cell_ncc(ref, cur, c0, c1, size), to_image, width,
                        height, min_ncc)


@numba.njit(cache=True)
def shifts_found(c0, c1, status, ncc, to_image, width, height, min_ncc):
    """Shifts (K, 2) float64 of the cells from ``c0`` to ``c1`` (K, 2) and which were found
    (K,) bool: the flow's ``status`` (K,) 1, their NCC ``ncc`` (K,) at least ``min_ncc``,
    and ``c1`` inside the image (``width`` x ``height`` px) through ``to_image`` (3, 3:
    reference px -> image px)."""
    k = len(c0)
    shift = np.empty((k, 2))
    found = np.zeros(k, np.bool_)
    for i in range(k):
        shift[i, 0] = c1[i, 0] - c0[i, 0]
        shift[i, 1] = c1[i, 1] - c0[i, 1]
        x, y = c1[i, 0], c1[i, 1]
        d = to_image[2, 0] * x + to_image[2, 1] * y + to_image[2, 2]
        u = (to_image[0, 0] * x + to_image[0, 1] * y + to_image[0, 2]) / d
        v = (to_image[1, 0] * x + to_image[1, 1] * y + to_image[1, 2]) / d
        found[i] = status[i] == 1 and ncc[i] >= min_ncc and 0 <= u <= width - 1 \
            and 0 <= v <= height - 1
    return shift, found


@numba.njit(cache=True)
def _cell_ncc(ref, cur, c0, c1, size):
    """NCC of each cell of ``ref`` centred at ``c0`` (K, 2) with ``cur`` sampled
    (bilinear) around ``c1`` (K, 2); -1 where the cell leaves ``cur``."""
    k = len(c0)
    out = np.full(k, -1.0)
    h, w = cur.shape
    half = size // 2
    for i in range(k):
        x1, y1 = c1[i, 0], c1[i, 1]
        if not (x1 - half >= 0 and y1 - half >= 0 and x1 + half < w - 1
                and y1 + half < h - 1):
            continue
        xa = int(c0[i, 0] + 0.5) - half
        ya = int(c0[i, 1] + 0.5) - half
        sa = sb = saa = sbb = sab = 0.0
        n = 0
        for dy in range(size):
            for dx in range(size):
                va = ref[ya + dy, xa + dx]
                x = x1 - c0[i, 0] + xa + dx
                y = y1 - c0[i, 1] + ya + dy
                xi, yi = int(np.floor(x)), int(np.floor(y))
                fx, fy = x - xi, y - yi
                vb = ((1 - fx) * (1 - fy) * cur[yi, xi] + fx * (1 - fy) * cur[yi, xi + 1]
                      + (1 - fx) * fy * cur[yi + 1, xi] + fx * fy * cur[yi + 1, xi + 1])
                sa += va
                sb += vb
                saa += va * va
                sbb += vb * vb
                sab += va * vb
                n += 1
        va_ = saa - sa * sa / n
        vb_ = sbb - sb * sb / n
        if va_ > 1e-9 and vb_ > 1e-9:
            out[i] = (sab - sa * sb / n) / np.sqrt(va_ * vb_)
    return out


def implied_homography(tmpl, H, shift, found, min_cells=8, ransac_px=1.0):
    """The template's homography (3, 3) that the found cells' shifts imply, and the outline
    RMS (px) of the affine map they imply, a check that needs no perspective terms (a
    homography fitted to cells near a line extrapolates them far at the outline);
    ``(None, 0.0)`` with fewer than ``min_cells`` found or agreeing."""
    if int(found.sum()) < min_cells:
        return None, 0.0
    src = tmpl.centres[found].astype(np.float64)
    dst = src + shift[found]
    need = max(min_cells, 0.5 * len(src))
    # DLT least squares (OpenCV's adds a refinement), and a plain affine one (OpenCV's
    # estimateAffine2D has no least-squares method)
    G = _fit(homography_from_points, _ransac_homography, src, dst, ransac_px, need)
    A = _fit(_least_squares_affine, _ransac_affine, src, dst, ransac_px, need)
    if G is None or A is None:
        return None, 0.0
    to_h = H @ tmpl.T_inv
    H_true = to_h @ G @ tmpl.T
    H_affine = to_h @ A @ tmpl.T
    return H_true / H_true[2, 2], outline_rms(H, H_affine, tmpl.outline)


def _least_squares_affine(src, dst):
    """The affine map (3, 3) fitting ``src`` to ``dst`` (K, 2) in least squares."""
    X = np.column_stack([src, np.ones(len(src))])
    return np.vstack([np.linalg.lstsq(X, dst, rcond=None)[0].T, [0.0, 0.0, 1.0]])


def _ransac_homography(src, dst, ransac_px):
    return cv2.findHomography(src, dst, cv2.RANSAC, ransac_px, maxIters=200,
                              confidence=0.995)


def _ransac_affine(src, dst, ransac_px):
    A, inl = cv2.estimateAffine2D(src, dst, method=cv2.RANSAC,
                                  ransacReprojThreshold=ransac_px, maxIters=200,
                                  confidence=0.995)
    return (None, None) if A is None else (np.vstack([A, [0.0, 0.0, 1.0]]), inl)


def _fit(least_squares, ransac, src, dst, ransac_px, need):
    """A map (3, 3) of ``src`` to ``dst`` (K, 2): ``least_squares(src, dst)`` when 90 % of
    the points are then within ``ransac_px`` (the usual case: no cell on a wrong match),
    else ``ransac(src, dst, ransac_px) -> (map, inlier mask)``; None when fewer than
    ``need`` points agree."""
    M = least_squares(src, dst)
    if np.all(np.isfinite(M)):
        ok = np.hypot(*(apply_homography(M, src) - dst).T) <= ransac_px
        if ok.mean() >= 0.9 and ok.sum() >= need:
            return M
    M, inl = ransac(src, dst, ransac_px)
    if M is None or inl is None or int(inl.sum()) < need:
        return None
    return M


def appearance_check(tmpl, gray, H, min_ncc=0.7, min_cells=8, fire_px=4.0, search=None):
    """The appearance test of one frame: ``(H_true, rms_px, found)``.

    ``search(tmpl, gray, H, min_ncc) -> (shift, found, scale)`` finds the cells
    (default :func:`_shift`, the reference; the tracker passes the compiled
    :func:`vsreplay.replay.integrity_kernel.shift` with its prepared cells).

    ``H_true`` (3, 3) is where the cells put the template (:func:`implied_homography`),
    or None when too few cells were found to say (occluded, out of view, a plain target)
    or when half of them moved by less than a third of ``fire_px`` (image px: a slid
    side moves most cells by more, and no fit is needed); ``rms_px`` the RMS distance from ``H``'s
    outline of the one it implies, the smaller of the homography's and the affine map's
    (0 without ``H_true``); ``found`` the number of cells found.
    """
    shift, found, scale = (search or _shift)(tmpl, gray, H, min_ncc)
    n = int(found.sum())
    if n < min_cells:
        return None, 0.0, n
    moved = np.hypot(shift[found, 0], shift[found, 1]) / scale  # image px
    if np.median(moved) < fire_px / 3.0:
        return None, 0.0, n
    H_true, rms_affine = implied_homography(tmpl, H, shift, found, min_cells)
    if H_true is None:
        return None, 0.0, n
    return H_true, min(outline_rms(H, H_true, tmpl.outline), rms_affine), n


def outline_rms(H_a, H_b, outline):
    """RMS distance (px) between the outline (M, 2) template px mapped by two homographies."""
    d = apply_homography(H_a, outline) - apply_homography(H_b, outline)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def chi2_upper(dof, z):
    """The chi-square quantile of ``dof`` degrees of freedom ``z`` standard normal deviates
    above the median (Wilson-Hilferty; within 0.1 % of the exact quantile from 100 dof at
    z = 3.09, the 99.9th percentile)."""
    a = 2.0 / (9.0 * dof)
    return dof * (1.0 - a + z * np.sqrt(a)) ** 3


class NisWindow:
    """The windowed NIS test: over the last ``window`` frames, the sum of the NIS against
    the chi-square quantile ``1 - alpha`` of the summed dof, the NIS first divided by the
    noise scale of the run's first ``calibration`` frames (their median NIS per dof).

    Parameters
    ----------
    window : int
        Frames in a window.
    calibration : int
        Frames whose NIS per dof sets the scale (after them the test runs).
    alpha : float
        False alarm probability of one window under a consistent filter.
    """

    def __init__(self, window=10, calibration=10, alpha=1e-3):
        self.window, self.calibration = window, calibration
        self.z = float(stats.norm.isf(alpha))
        self.first = []  # NIS per dof of the calibration frames
        self.recent = collections.deque(maxlen=window)  # (nis, dof) after them
        self.scale = None

    def add(self, nis, dof):
        """Add a frame's ``(nis, dof)``; returns whether the window's test fires."""
        if nis is None or dof <= 0 or not np.isfinite(nis):
            return False
        if self.scale is None:
            self.first.append(float(nis) / dof)
            if len(self.first) >= self.calibration:
                self.scale = float(np.median(self.first)) or 1.0
            return False
        self.recent.append((float(nis), int(dof)))
        if len(self.recent) < self.window:
            return False
        total = sum(n for n, _ in self.recent) / self.scale
        return bool(total > chi2_upper(sum(d for _, d in self.recent), self.z))
