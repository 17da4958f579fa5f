"""The dot tracker of point targets: dark blobs followed from frame to frame.

Like ViSP's ``vpDot``: each dot is searched in a window around its predicted position (the
last position plus the last displacement); the window is thresholded half-way between the
dot's gray level and the background's (both measured at initialisation), the connected
component of dark pixels nearest to the prediction is the dot, and its centroid is the mean
of the pixel centres weighted by how much darker than the threshold each is, saturating
half-way to the dots' gray level (sub-pixel, and not pulled by a sphere's shading).
A dot whose window holds no dark component of at least :data:`MIN_AREA_PX` pixels is lost
(NaN) and searched again around its last position in the next frame.
"""

import cv2
import numpy as np

#: Smallest blob that counts as a dot, px^2.
MIN_AREA_PX = 3
#: The search window's half-width: this many times the dot's radius, plus the motion, px.
WINDOW_RADII = 3.0
MIN_HALF_WINDOW_PX = 8


def _gray(image):
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _window(shape, centre, half):
    h, w = shape
    u0, v0 = int(np.floor(centre[0] - half)), int(np.floor(centre[1] - half))
    u1, v1 = int(np.ceil(centre[0] + half)) + 1, int(np.ceil(centre[1] + half)) + 1
    return max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)


def find_dot(gray, prediction, half_window, threshold, contrast):
    """One dark blob's centroid near ``prediction``.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    prediction : ndarray, shape (2,), float, px
    half_window : float, px
    threshold : float
        Gray level below which a pixel belongs to a dot.
    contrast : float
        Threshold minus the dots' gray level: a pixel's weight in the centroid grows from 0
        at the threshold to 1 half-way to the dots' level (so the blob's shading does not
        pull the centroid; its anti-aliased rim still gives sub-pixel precision).

    Returns
    -------
    centroid : ndarray, shape (2,), float64, px, or None
    area : int
        Pixels of the blob (0 when none).
    """
    if not np.all(np.isfinite(prediction)) or not np.all(np.abs(prediction) < 1e7):
        return None, 0
    u0, v0, u1, v1 = _window(gray.shape, prediction, half_window)
    if u1 - u0 < 3 or v1 - v0 < 3:
        return None, 0
    win = gray[v0:v1, u0:u1].astype(np.float64)
    mask = (win < threshold).astype(np.uint8)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    best, best_d = None, np.inf
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < MIN_AREA_PX:
            continue
        d = np.hypot(cents[i, 0] + u0 - prediction[0], cents[i, 1] + v0 - prediction[1])
        if d < best_d:
            best, best_d = i, d
    if best is None:
        return None, 0
    vs, us = np.nonzero(labels == best)
    weight = np.clip((threshold - win[vs, us]) / (0.5 * contrast), 0.0, 1.0)
    c = np.array([np.sum(weight * us) / weight.sum() + u0,
                  np.sum(weight * vs) / weight.sum() + v0])
    return c, int(stats[best, cv2.CC_STAT_AREA])


class _Camera1:
    """The dots of one image."""

    def __init__(self, image, initial_px):
        gray = _gray(image)
        self.pos = np.array(initial_px, dtype=np.float64)
        self.vel = np.zeros_like(self.pos)
        dark, bright = [], []
        for p in self.pos:
            if not (np.all(np.isfinite(p)) and _inside(gray.shape, p)):
                continue  # no start: the dot is found when it comes near its last position
            u0, v0, u1, v1 = _window(gray.shape, p, 2 * MIN_HALF_WINDOW_PX)
            win = gray[v0:v1, u0:u1]
            if win.size:
                dark.append(float(gray[round(p[1]), round(p[0])])
                            if _inside(gray.shape, p) else float(win.min()))
                bright.append(float(np.median(win)))
        lo, hi = (np.median(dark), np.median(bright)) if dark else (0.0, 255.0)
        self.threshold = 0.5 * (lo + hi)
        self.contrast = max(self.threshold - lo, 1.0)
        self.radius = np.full(len(self.pos), 2.0)
        self.first = self.track(image, predict=False)  # NaN for dots not found

    def track(self, image, predict=True):
        gray = _gray(image)
        out = np.full_like(self.pos, np.nan)
        for i, p in enumerate(self.pos):
            v = self.vel[i] if predict else np.zeros(2)
            half = max(WINDOW_RADII * self.radius[i], MIN_HALF_WINDOW_PX) + float(np.hypot(*v))
            c, area = find_dot(gray, p + v, half, self.threshold, self.contrast)
            if c is None:
                continue
            out[i] = c
            self.radius[i] = max(np.sqrt(area / np.pi), 1.0)
        found = np.all(np.isfinite(out), axis=1)
        self.vel[found] = out[found] - self.pos[found] if predict else 0.0
        self.vel[~found] = 0.0
        self.pos[found] = out[found]
        return out


def _inside(shape, p):
    return 0 <= round(p[0]) < shape[1] and 0 <= round(p[1]) < shape[0]


class DotTracker:
    """Dots of a point target in one image or both of a stereo rig (a tracker of output
    "points": see :mod:`vsreplay.replay.registry`).

    :meth:`init` takes the dots' positions in the first images; the first call of
    :meth:`track` initialises on its images (thresholds and dot sizes) and measures them.
    """

    name = "dots"

    def __init__(self):
        self._init = None
        self._cams = None

    def init(self, initial_px, initial_right_px=None):
        """Start from the dots' positions ``initial_px`` (N, 2) px in the first (left)
        image, in model order, and ``initial_right_px`` (N, 2) px in the right one (stereo;
        None otherwise)."""
        self._init = (np.asarray(initial_px, dtype=np.float64),
                      None if initial_right_px is None else
                      np.asarray(initial_right_px, dtype=np.float64))
        self._cams = None

    def track(self, images):
        """``(left_px, right_px)``: the dots' centroids (N, 2) px, NaN rows for dots not
        found; ``right_px`` None without a right image."""
        if self._cams is None:
            if self._init is None:
                raise ValueError("DotTracker.track: call init() first")
            left, right = self._init
            self._cams = [_Camera1(images[0], left)]
            if right is not None and len(images) > 1:
                self._cams.append(_Camera1(images[1], right))
            return self._cams[0].first.copy(), (self._cams[1].first.copy()
                                                if len(self._cams) > 1 else None)
        out = [c.track(im) for c, im in zip(self._cams, images, strict=False)]
        return out[0], (out[1] if len(out) > 1 else None)
