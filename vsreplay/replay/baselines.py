"""Baseline planar trackers: what a user of planar-tracking tools would otherwise pick.

Three classes implement the :class:`vsreplay.replay.api.Tracker` protocol:

* :class:`EccTracker` ("ecc"): direct (intensity) alignment, OpenCV's enhanced correlation
  coefficient maximisation with a homography warp, coarse to fine;
* :class:`FeatureTracker` ("orb", and :class:`SiftTracker`, "sift"): keypoints of the
  initialisation image matched in every image (tracking by detection, no drift), RANSAC;
* :class:`KltTracker` ("klt"): pyramidal Lucas-Kanade corner tracking from image to image
  with a forward-backward check, RANSAC homography to the points' initialisation coordinates.

All report the homography initialisation image -> current image (px, ``H[2, 2] = 1``) and
the initialisation contour mapped by it. When a tracker declares itself "lost", the
:class:`~vsreplay.replay.api.TrackStep` carries its last accepted estimate (the identity
before the first success); none of them raises on a bad image. Every tracker rejects a
degenerate estimate: non-finite, a reflection or fold (``det H[:2, :2] <= 0``) or a mapped
contour whose area changed by more than ``max_area_ratio`` from the initial one.

``timings_ms`` stage names (wall time from :func:`time.perf_counter`, ms; every key is
present at every step):

* ecc: ``pyramid`` (gray conversion, float32, down-sampling), ``ecc`` (the
  optimisation at all levels), ``check`` (the acceptance tests);
* orb / sift: ``detect`` (gray conversion, keypoints and descriptors of the image),
  ``match`` (k=2 brute-force matching, ratio test), ``ransac`` (:func:`fit_homography` and
  the acceptance tests);
* klt: ``flow`` (gray conversion, forward and backward ``calcOpticalFlowPyrLK``),
  ``ransac`` (:func:`fit_homography` and the acceptance tests), ``redetect`` (new corners when
  fewer than half of the initial points are left; ~0 when not needed).

Determinism: no tracker draws random numbers itself. ``cv2.findHomography(..., RANSAC)``
seeds a local generator with a constant on every call (``RNG((uint64)-1)`` in OpenCV's
``ptsetreg.cpp``), so its result depends on its input only and ``cv2.setRNGSeed`` has no
effect on it; no global state is touched here. The same images give the same results.
"""

import time

import cv2
import numpy as np

from vsreplay.geometry.homography import apply_homography, normalize
from vsreplay.geometry.polygon import signed_area
from vsreplay.replay.api import LOST, TRACKING, TrackStep, to_gray

_MIN_LEVEL_PIXELS = 64  # a coarse ECC level whose template mask has fewer pixels is skipped


class _Stopwatch:
    """Per-stage wall times: ``lap(name)`` records the ms since the previous lap."""

    def __init__(self):
        self.timings = {}
        self._last = time.perf_counter()

    def lap(self, stage):
        now = time.perf_counter()
        self.timings[stage] = (now - self._last) * 1e3
        self._last = now


def _normalised(H):
    """``H`` scaled to ``H[2, 2] = 1``; all NaN where it cannot be (a degenerate fit)."""
    try:
        return normalize(H)
    except ValueError:
        return np.full((3, 3), np.nan)


def _init_contour(contour_px):
    """(contour float64 (N, 2) px, its area px^2); ValueError unless N >= 3 and area > 0."""
    contour = np.asarray(contour_px, dtype=np.float64).reshape(-1, 2)
    area = abs(signed_area(contour)) if len(contour) >= 3 else 0.0
    if not area > 0:
        raise ValueError(f"the target contour ({len(contour)} points) has no area")
    return contour, area


def polygon_mask(shape, contour_px, erode_px=0):
    """uint8 (H, W) mask, 255 inside the filled polygon ``contour_px`` (N, 2) px.

    The polygon is rasterised with 1/16 px vertex precision (pixel centres at integer
    coordinates), then eroded by ``erode_px`` px (a (2e+1) x (2e+1) square).
    """
    mask = np.zeros(shape[:2], dtype=np.uint8)
    pts = np.round(np.asarray(contour_px, dtype=np.float64) * 16).astype(np.int32)
    cv2.fillPoly(mask, [pts], 255, cv2.LINE_8, 4)
    if erode_px > 0:
        mask = cv2.erode(mask, np.ones((2 * erode_px + 1,) * 2, np.uint8))
    return mask


def is_degenerate(H, contour_px, area0, max_area_ratio=10.0):
    """Whether ``H`` (3, 3) is unusable for the target ``contour_px`` (N, 2) of area ``area0``.

    True when ``H`` is not finite, reverses or folds the plane (``det H[:2, :2] <= 0``), or
    maps the contour to an area more than ``max_area_ratio`` times larger or smaller.
    """
    H = np.asarray(H, dtype=np.float64)
    if not np.all(np.isfinite(H)) or np.linalg.det(H[:2, :2]) <= 0:
        return True
    mapped = apply_homography(H, contour_px)
    if not np.all(np.isfinite(mapped)):
        return True
    ratio = abs(signed_area(mapped)) / area0
    return not (1.0 / max_area_ratio <= ratio <= max_area_ratio)


def fit_homography(src, dst, ransac_px, refits=3):
    """Robust homography ``src`` -> ``dst`` (M, 2) px: RANSAC, then least-squares refits.

    ``cv2.findHomography(src, dst, cv2.RANSAC, ransac_px)`` (which already refines on the
    inliers of its best *sample* model, but does not converge there) is followed by up to
    ``refits`` rounds of: least-squares ``findHomography`` (method 0: DLT + Levenberg-Marquardt)
    on the inliers, then inliers = the pairs within ``ransac_px`` of that estimate; stops when
    the inlier set is unchanged.

    Returns
    -------
    H : ndarray, (3, 3) float64 with ``H[2, 2] = 1``, or None when no model was found
    inliers : ndarray, (M,) bool
    """
    src = np.asarray(src, dtype=np.float64).reshape(-1, 2)
    dst = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    H, mask = cv2.findHomography(src, dst, cv2.RANSAC, ransac_px)
    if H is None:
        return None, np.zeros(len(src), dtype=bool)
    inliers = mask.ravel().astype(bool)
    for _ in range(refits):
        H_ls = cv2.findHomography(src[inliers], dst[inliers], 0)[0]
        if H_ls is None:
            break
        H = H_ls
        new = np.linalg.norm(apply_homography(H, src) - dst, axis=1) < ransac_px
        if np.count_nonzero(new) < 4 or np.array_equal(new, inliers):
            break
        inliers = new
    return _normalised(H), inliers


def scale_matrix(s):
    """(3, 3) float64 map of full-resolution px to px of an image resized by factor ``s``.

    OpenCV's resize aligns pixel *edges*: a pixel centre ``u`` maps to ``(u + 0.5) s - 0.5``.
    """
    o = 0.5 * s - 0.5
    return np.array([[s, 0.0, o], [0.0, s, o], [0.0, 0.0, 1.0]])


def homography_at_scale(H, s):
    """``S H S^-1``: the full-resolution homography ``H`` (3, 3) between images resized by ``s``."""
    S = scale_matrix(s)
    return _normalised(S @ H @ np.linalg.inv(S))


def _translation(x, y):
    return np.array([[1.0, 0.0, x], [0.0, 1.0, y], [0.0, 0.0, 1.0]])


def _resized(gray, s):
    """``gray`` resized by factor ``s`` (area averaging); ``s == 1`` returns it as is."""
    if s == 1.0:
        return gray
    return cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)


def _step(H, contour0, ok, timings, iterations=0):
    """The TrackStep of estimate ``H`` for the initialisation contour ``contour0``."""
    return TrackStep(contour_px=apply_homography(H, contour0), homography=H.copy(),
                     status=TRACKING if ok else LOST, iterations=iterations, timings_ms=timings)


class _EccLevel:
    """One pyramid level of the ECC template: a crop of the resized initialisation image.

    ``image`` float32 and ``mask`` uint8 (h, w) are the crop; ``S`` maps full-resolution px
    to level px, ``T`` maps crop px to level px (a translation by the crop origin).
    """

    def __init__(self, image, mask, S, T):
        self.image, self.mask, self.S, self.T = image, mask, S, T

    def warp_of(self, H):
        """The ECC warp (crop px -> level px of the current image) of ``H`` (full res)."""
        return self.S @ H @ np.linalg.inv(self.S) @ self.T

    def homography_of(self, W):
        """The full-resolution homography of an ECC warp ``W`` at this level."""
        return _normalised(np.linalg.inv(self.S) @ W @ np.linalg.inv(self.T) @ self.S)


def _ecc(level, image, W0, criteria, blur):
    """ECC of ``level``'s masked template against ``image`` (float32 (H, W)) from warp ``W0``.

    Returns (correlation coefficient, warp float64 (3, 3): template crop px -> image px);
    raises ``cv2.error`` when OpenCV does not converge.
    """
    cc, W = cv2.findTransformECCWithMask(level.image, image, level.mask, None,
                                         W0.astype(np.float32), cv2.MOTION_HOMOGRAPHY,
                                         criteria, blur)
    return float(cc), W.astype(np.float64)


class EccTracker:
    """Direct homography alignment of the initialisation image by ECC maximisation.

    The template is the initialisation image (gray, float32) restricted to the target:
    the filled contour eroded by ``erode_px`` px (each pyramid level rasterises the scaled
    contour and erodes it by ``erode_px`` of its own pixels), cropped to its bounding box.
    Each image is aligned coarse to fine (scales 2^-(levels-1) ... 1) with
    ``cv2.findTransformECCWithMask`` and MOTION_HOMOGRAPHY, starting from the previous
    accepted estimate; the warp of a level is ``S H S^-1`` (see :func:`scale_matrix`).

    Parameters
    ----------
    name : str
    levels : int
        Pyramid levels including full resolution (>= 1).
    iterations : int
        Maximum ECC iterations per level.
    eps : float
        ECC termination threshold on the increment of the correlation coefficient.
    min_cc : float
        "lost" when the final correlation coefficient is below this.
    erode_px : int
        Erosion of the template mask, px of each level.
    blur : int
        ``gaussFiltSize`` of OpenCV's ECC (odd, px; 0 or 1: no smoothing).
    max_area_ratio : float
        "lost" when the mapped contour's area changes by more than this factor.

    Notes
    -----
    ``findTransformECC``'s own mask is a mask of the *input* image; a template mask needs
    ``cv2.findTransformECCWithMask`` (OpenCV pull request 27952, merged late 2025; the
    installed 5.1 has it). Its warp maps template px to input px, i.e. it is the homography
    initialisation image -> current image itself. ``TrackStep.iterations`` is 0: OpenCV
    does not report the iterations it ran. The correlation coefficient is the one OpenCV
    returns, evaluated before its last update.
    """

    def __init__(self, name="ecc", levels=3, iterations=50, eps=1e-4, min_cc=0.5,
                 erode_px=2, blur=5, max_area_ratio=10.0):
        if levels < 1:
            raise ValueError(f"levels must be >= 1, got {levels}")
        self.name = name
        self.levels, self.min_cc, self.erode_px, self.blur = levels, min_cc, erode_px, blur
        self.max_area_ratio = max_area_ratio
        self.criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, iterations, eps)
        self.last_cc = float("nan")

    def _scales(self):
        return [0.5**k for k in reversed(range(self.levels))]

    def init(self, image, contour_px):
        """Build the template pyramid from ``image`` (uint8 (H, W) or (H, W, 3)) and
        ``contour_px`` (N, 2) px; ``camera`` is unused. Raises ValueError when the eroded
        contour covers no pixel at full resolution, RuntimeError when OpenCV lacks
        ``findTransformECCWithMask``."""
        if not hasattr(cv2, "findTransformECCWithMask"):
            raise RuntimeError("EccTracker needs cv2.findTransformECCWithMask (a template "
                               f"mask), which OpenCV {cv2.__version__} does not have")
        gray = to_gray(image).astype(np.float32)
        self._contour0, self._area0 = _init_contour(contour_px)
        self._H = np.eye(3)
        self._levels = [self._level(gray, s) for s in self._scales()]
        if self._levels[-1] is None:
            raise ValueError("the target contour covers no pixel once eroded")

    def _level(self, gray, s):
        image = _resized(gray, s)
        S = scale_matrix(s)
        mask = polygon_mask(image.shape, apply_homography(S, self._contour0), self.erode_px)
        if np.count_nonzero(mask) < (1 if s == 1.0 else _MIN_LEVEL_PIXELS):
            return None
        x, y, w, h = cv2.boundingRect(mask)
        m = self.blur // 2 + 1  # margin: the template blur sees real pixels at the mask edge
        x0, y0 = max(x - m, 0), max(y - m, 0)
        x1, y1 = min(x + w + m, image.shape[1]), min(y + h + m, image.shape[0])
        return _EccLevel(image[y0:y1, x0:x1].copy(), mask[y0:y1, x0:x1].copy(), S,
                         _translation(x0, y0))

    def track(self, image):
        """Align ``image`` (uint8, same size as the initialisation image); a TrackStep."""
        clock = _Stopwatch()
        gray = to_gray(image).astype(np.float32)
        pyramid = [_resized(gray, s) for s in self._scales()]
        clock.lap("pyramid")
        try:
            H, cc = self._align(pyramid)
        except cv2.error:
            H, cc = None, float("nan")
        clock.lap("ecc")
        self.last_cc = cc
        ok = (H is not None and cc >= self.min_cc
              and not is_degenerate(H, self._contour0, self._area0, self.max_area_ratio))
        if ok:
            self._H = H
        clock.lap("check")
        return _step(self._H, self._contour0, ok, clock.timings)

    def _align(self, pyramid):
        """Coarse-to-fine ECC from the current estimate: (H (3, 3), final correlation)."""
        H, cc = self._H, float("nan")
        for level, image in zip(self._levels, pyramid, strict=True):
            if level is not None:
                cc, W = _ecc(level, image, level.warp_of(H), self.criteria, self.blur)
                H = level.homography_of(W)
        return H, cc


def _make_detector(detector, n_features):
    """(feature detector, BFMatcher norm) for ``detector`` in {"orb", "sift"}."""
    if detector == "orb":
        return cv2.ORB_create(nfeatures=n_features), cv2.NORM_HAMMING
    if detector == "sift":
        return cv2.SIFT_create(nfeatures=n_features), cv2.NORM_L2
    raise ValueError(f"unknown detector {detector!r}; known: 'orb', 'sift'")


class FeatureTracker:
    """Tracking by detection: initialisation keypoints matched in every image, RANSAC.

    Keypoints and descriptors of the initialisation image are detected once inside the
    filled target contour; every image is searched whole. Matches (k=2 brute force,
    Hamming for ORB, L2 for SIFT) pass Lowe's ratio test, then
    ``cv2.findHomography(init_pts, cur_pts, cv2.RANSAC, ransac_px)`` and least-squares refits
    on its inliers (:func:`fit_homography`) give the homography initialisation image ->
    current image directly (no drift, no motion prior).

    Parameters
    ----------
    name : str
    detector : {"orb", "sift"}
    n_features : int
        ``nfeatures`` of the detector, in the initialisation image and in each image.
    ratio : float
        Lowe ratio: a match is kept when its distance < ``ratio`` x the second best's.
    ransac_px : float
        RANSAC reprojection threshold, px.
    min_inliers : int
        "lost" with fewer RANSAC inliers than this.
    refits : int
        Least-squares refits after RANSAC (see :func:`fit_homography`; 0: OpenCV's result).
    max_area_ratio : float
        "lost" when the mapped contour's area changes by more than this factor.
    max_detect_pixels : int
        Larger images are searched scaled down to this many pixels (area averaging), the
        keypoints scaled back: SIFT's pyramid of a 4096 x 4096 frame takes gigabytes. The
        catalogue's largest frames (1280 x 960) are searched as they are.

    Attributes
    ----------
    last_inliers : int
        RANSAC inliers of the last step (0 when no homography was fitted).
    """

    def __init__(self, name="orb", detector="orb", n_features=2000, ratio=0.8, ransac_px=3.0,
                 min_inliers=12, refits=3, max_area_ratio=10.0, max_detect_pixels=1920 * 1080):
        self.name, self.detector = name, detector
        self.max_detect_pixels = int(max_detect_pixels)
        self.refits = refits
        self._detector, norm = _make_detector(detector, n_features)
        self._matcher = cv2.BFMatcher(norm)
        self.ratio, self.ransac_px, self.min_inliers = ratio, ransac_px, max(min_inliers, 4)
        self.max_area_ratio = max_area_ratio
        self.last_inliers = 0

    def init(self, image, contour_px):
        """Detect the target's keypoints in ``image`` (uint8) inside ``contour_px`` (N, 2) px;
        ``camera`` is unused. With fewer than ``min_inliers`` (a textureless target) it
        starts anyway and reports "lost" at every step: nothing to match."""
        gray = to_gray(image)
        self._contour0, self._area0 = _init_contour(contour_px)
        self._H = np.eye(3)
        mask = polygon_mask(gray.shape, self._contour0)
        pts, self._desc0 = self._detect(gray, mask)
        self.init_keypoints = len(pts)
        if self._desc0 is None or len(pts) < self.min_inliers:
            self._desc0 = None  # too few to ever give min_inliers matches
        self._pts0 = pts

    def _detect(self, gray, mask=None):
        """Keypoints (K, 2) px of full-resolution ``gray`` and their descriptors, detected
        on the image scaled to at most :attr:`max_detect_pixels` (area averaging by ``s``
        per axis: a pixel centre ``u`` there is ``(u + 0.5) / s - 0.5`` here)."""
        s = min(1.0, float(np.sqrt(self.max_detect_pixels / gray.size)))
        scale = None
        if s < 1.0:
            size = (max(round(gray.shape[1] * s), 1), max(round(gray.shape[0] * s), 1))
            scale = np.array([size[0] / gray.shape[1], size[1] / gray.shape[0]])
            gray = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
            if mask is not None:
                mask = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
        keypoints, desc = self._detector.detectAndCompute(gray, mask)
        pts = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2)
        if scale is not None:
            pts = (pts + 0.5) / scale - 0.5
        return pts, desc

    def track(self, image):
        """Match ``image`` (uint8) against the target's keypoints; a TrackStep."""
        clock = _Stopwatch()
        pts, desc = self._detect(to_gray(image))
        clock.lap("detect")
        pairs = self._match(desc)
        clock.lap("match")
        H = self._fit(pairs, pts)
        ok = H is not None
        if ok:
            self._H = H
        clock.lap("ransac")
        return _step(self._H, self._contour0, ok, clock.timings)

    def _match(self, desc):
        """(init index, image index) int (M, 2) of the matches passing the ratio test."""
        if desc is None or len(desc) < 2 or self._desc0 is None:
            return np.empty((0, 2), dtype=int)
        knn = self._matcher.knnMatch(self._desc0, desc, k=2)
        pairs = [(m[0].queryIdx, m[0].trainIdx) for m in knn
                 if len(m) == 2 and m[0].distance < self.ratio * m[1].distance]
        return np.array(pairs, dtype=int).reshape(-1, 2)

    def _fit(self, pairs, pts):
        """RANSAC homography of the matches (``pts`` (K, 2) px: the image's keypoints), or
        None when it is not acceptable."""
        self.last_inliers = 0
        if len(pairs) < self.min_inliers:
            return None
        src = self._pts0[pairs[:, 0]]
        dst = pts[pairs[:, 1]]
        H, inliers = fit_homography(src, dst, self.ransac_px, self.refits)
        self.last_inliers = int(np.count_nonzero(inliers))
        if H is None or self.last_inliers < self.min_inliers:
            return None
        if is_degenerate(H, self._contour0, self._area0, self.max_area_ratio):
            return None
        return H


class SiftTracker(FeatureTracker):
    """:class:`FeatureTracker` with SIFT (``cv2.SIFT_create``) and L2 matching, "sift"."""

    def __init__(self, name="sift", detector="sift", **kwargs):
        super().__init__(name=name, detector=detector, **kwargs)


class KltTracker:
    """Pyramidal Lucas-Kanade corner tracking with a homography to the initial positions.

    Corners (``goodFeaturesToTrack``) are detected inside the target contour eroded by
    ``erode_px``; each live point keeps its initialisation-image coordinate. Every image,
    the points are tracked from the previous image with ``calcOpticalFlowPyrLK`` and back;
    those returning within ``fb_px`` of their start survive. Then
    ``cv2.findHomography(init_pts, cur_pts, cv2.RANSAC, ransac_px)`` and least-squares refits
    (:func:`fit_homography`) estimate the homography initialisation image -> current image
    and its outliers are dropped. When
    fewer than half of the initial number of points are left, new corners are detected
    inside the contour mapped by the current estimate (avoiding ``min_distance`` px around
    live points) and given initialisation coordinates through ``inv(H)``.

    Parameters
    ----------
    name : str
    max_corners, quality, min_distance : int, float, float (px)
        ``goodFeaturesToTrack``'s maxCorners, qualityLevel, minDistance.
    win : int
        LK window side, px.
    levels : int
        LK pyramid levels including full resolution (``maxLevel = levels - 1``).
    ransac_px : float
        RANSAC reprojection threshold, px.
    min_points : int
        "lost" with fewer RANSAC inliers than this.
    fb_px : float
        Forward-backward tolerance, px.
    erode_px : int or None
        Erosion of the detection mask, px; None: ``win // 2``, so that the LK windows of
        the initial corners see the target only (corners within half a window of the
        outline track its background as well and are biased by up to ~2 px).
    refits : int
        Least-squares refits after RANSAC (see :func:`fit_homography`).
    max_area_ratio : float
        "lost" when the mapped contour's area changes by more than this factor.

    Notes
    -----
    No re-localisation: after a loss the surviving points are kept as they are and new
    corners are taken around the last accepted estimate, so tracking resumes only if the
    target is still (nearly) there. The estimate drifts slowly (image-to-image tracking).
    """

    def __init__(self, name="klt", max_corners=400, quality=0.01, min_distance=5, win=21,
                 levels=3, ransac_px=2.0, min_points=12, fb_px=1.0, erode_px=None,
                 refits=3, max_area_ratio=10.0):
        self.name, self.refits = name, refits
        self.max_corners, self.quality, self.min_distance = max_corners, quality, min_distance
        self.win, self.max_level = win, max(levels - 1, 0)
        self.ransac_px, self.min_points, self.fb_px = ransac_px, max(min_points, 4), fb_px
        self.erode_px = win // 2 if erode_px is None else erode_px
        self.max_area_ratio = max_area_ratio

    @property
    def n_points(self):
        """Number of live points."""
        return len(self._pts)

    def init(self, image, contour_px):
        """Detect corners in ``image`` (uint8) inside ``contour_px`` (N, 2) px; ``camera`` is
        unused. With fewer than ``min_points`` (a textureless target) it starts anyway:
        it reports "lost" until corners appear inside the contour (they are searched for
        at every step while fewer than ``min_points`` are live)."""
        self._prev = to_gray(image)
        self._contour0, self._area0 = _init_contour(contour_px)
        self._H = np.eye(3)
        self._pts = self._detect(self._prev, self._contour0, np.empty((0, 2)))
        self._pts0 = self._pts.copy()
        self._n_init = max(len(self._pts), self.min_points)

    def _detect(self, gray, contour, avoid):
        """Corners float64 (M, 2) px inside ``contour``, away from ``avoid`` (K, 2) px."""
        mask = polygon_mask(gray.shape, contour, self.erode_px)
        for x, y in np.round(avoid).astype(int):
            cv2.circle(mask, (int(x), int(y)), int(self.min_distance), 0, -1)
        n = self.max_corners - len(avoid)
        if n <= 0 or not mask.any():
            return np.empty((0, 2))
        corners = cv2.goodFeaturesToTrack(gray, n, self.quality, self.min_distance, mask=mask)
        return np.empty((0, 2)) if corners is None else corners.reshape(-1, 2).astype(np.float64)

    def track(self, image):
        """Track the points into ``image`` (uint8, same size); a TrackStep."""
        clock = _Stopwatch()
        gray = to_gray(image)
        self._flow(gray)
        clock.lap("flow")
        ok = self._fit()
        clock.lap("ransac")
        if len(self._pts) < 0.5 * self._n_init:
            self._redetect(gray)
        self._prev = gray
        clock.lap("redetect")
        return _step(self._H, self._contour0, ok, clock.timings)

    def _lk(self, src, dst, pts):
        p, st, _ = cv2.calcOpticalFlowPyrLK(src, dst, pts, None, winSize=(self.win, self.win),
                                            maxLevel=self.max_level)
        return p, st.ravel().astype(bool)

    def _flow(self, gray):
        """Track the live points into ``gray``; keep those passing the forward-backward check."""
        if len(self._pts) == 0:
            return
        p0 = self._pts.astype(np.float32).reshape(-1, 1, 2)
        p1, st1 = self._lk(self._prev, gray, p0)
        back, st2 = self._lk(gray, self._prev, p1)
        fb = np.linalg.norm((back - p0).reshape(-1, 2), axis=1)
        keep = st1 & st2 & (fb < self.fb_px)
        self._pts = p1.reshape(-1, 2)[keep].astype(np.float64)
        self._pts0 = self._pts0[keep]

    def _fit(self):
        """RANSAC homography of the live points; drops outliers. Whether it was accepted."""
        if len(self._pts) < self.min_points:
            return False
        H, inliers = fit_homography(self._pts0, self._pts, self.ransac_px, self.refits)
        if (H is None or np.count_nonzero(inliers) < self.min_points
                or is_degenerate(H, self._contour0, self._area0, self.max_area_ratio)):
            return False
        self._H, self._pts, self._pts0 = H, self._pts[inliers], self._pts0[inliers]
        return True

    def _redetect(self, gray):
        """Add corners inside the contour mapped by the current estimate."""
        new = self._detect(gray, apply_homography(self._H, self._contour0), self._pts)
        if len(new):
            self._pts = np.vstack([self._pts, new])
            self._pts0 = np.vstack([self._pts0, apply_homography(np.linalg.inv(self._H), new)])


BASELINES = {"ecc": EccTracker, "orb": FeatureTracker, "sift": SiftTracker, "klt": KltTracker}


def make_baseline(name, **kwargs):
    """A new baseline tracker of registered ``name`` (see :data:`BASELINES`), built with
    ``kwargs``; raises KeyError listing the known names for an unknown one."""
    try:
        cls = BASELINES[name]
    except KeyError:
        known = ", ".join(sorted(BASELINES))
        raise KeyError(f"unknown baseline {name!r}; known: {known}") from None
    return cls(**kwargs)
