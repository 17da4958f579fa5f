"""An example tracker plug-in for vsreplay: the target's patch found again by normalised
cross-correlation in a window around its last position (a translation only).

vsreplay calls ``NccTracker(**options)`` for each (re-)initialisation, then ``init`` once and
``track`` for every following frame. The contour it returns has as many samples as the one
it was given, sample ``i`` following sample ``i``.
"""

import cv2
import numpy as np

from vsreplay.replay.api import LOST, TRACKING, TrackStep


class NccTracker:
    """Translation of the target's patch by template matching (``cv2.matchTemplate``).

    Parameters
    ----------
    search_px : int
        How far from its last position the patch is searched, px.
    min_score : float
        Below this normalised correlation the target is reported lost.
    """

    name = "ncc"
    capabilities = {"output": "contour", "homography": True}

    def __init__(self, search_px=24, min_score=0.6):
        self.search_px, self.min_score = int(search_px), float(min_score)

    def init(self, image, contour_px):
        gray = _gray(image)
        self.contour0 = np.asarray(contour_px, dtype=np.float64)
        x0, y0 = np.floor(self.contour0.min(axis=0)).astype(int)
        x1, y1 = np.ceil(self.contour0.max(axis=0)).astype(int)
        h, w = gray.shape
        self.box = (max(x0, 0), max(y0, 0), min(x1, w - 1), min(y1, h - 1))
        bx0, by0, bx1, by1 = self.box
        self.patch = gray[by0:by1 + 1, bx0:bx1 + 1].astype(np.float32)
        self.shift = np.zeros(2)

    def track(self, image):
        gray = _gray(image).astype(np.float32)
        bx0, by0, bx1, by1 = self.box
        dx, dy = np.round(self.shift).astype(int)
        s = self.search_px
        h, w = gray.shape
        x0, y0 = max(bx0 + dx - s, 0), max(by0 + dy - s, 0)
        x1, y1 = min(bx1 + dx + s, w - 1), min(by1 + dy + s, h - 1)
        window = gray[y0:y1 + 1, x0:x1 + 1]
        if window.shape[0] < self.patch.shape[0] or window.shape[1] < self.patch.shape[1]:
            return TrackStep(self.contour0 + self.shift, None, LOST)
        scores = cv2.matchTemplate(window, self.patch, cv2.TM_CCOEFF_NORMED)
        _, best, _, (u, v) = cv2.minMaxLoc(scores)
        self.shift = np.array([x0 + u - bx0, y0 + v - by0], dtype=np.float64)
        H = np.array([[1.0, 0.0, self.shift[0]], [0.0, 1.0, self.shift[1]], [0.0, 0.0, 1.0]])
        status = TRACKING if best >= self.min_score else LOST
        return TrackStep(self.contour0 + self.shift, H, status)


def _gray(image):
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
