"""The tracker interface shared by the seed tracker, the baselines and imported results.

A tracker is initialised on one image with the target's contour in it, then
fed the following images one by one. Everything a tracker reports is in the
pixels of the images it is given (OpenCV convention, pixel centres at integer
coordinates); its homography maps the **initialisation image** to the current
one (the scorer composes it with the ground truth to compare).
"""

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

TRACKING = "tracking"
LOST = "lost"
#: Statuses of played-back results only (a VOT file's special codes): the frame was not
#: processed (skipped after a failure), or the tracker was initialised there again.
SKIP = "skip"
INIT = "init"


@dataclass
class TrackStep:
    """What a tracker reports for one image.

    Attributes
    ----------
    contour_px : ndarray, shape (N, 2), float64, px, or None
        The tracked contour, sample ``i`` corresponding to sample ``i`` of the
        initialisation contour. None when the tracker has no estimate.
    homography : ndarray, shape (3, 3), float64, or None
        Initialisation image -> current image, px, ``H[2, 2] = 1``.
    status : {"tracking", "lost"}
        Whether the tracker believes it is on the target (imported results may also say
        "skip" or "init": a frame their run did not track, or re-initialised on).
    iterations : int
        Iterations of the final refinement (0 if none).
    covariance : ndarray, shape (d, d), or None
        State covariance where the tracker has one (Kalman filter).
    nis : float or None
        Normalised innovation squared of the measurement update, with ``dof``.
    dof : int or None
        Degrees of freedom of ``nis`` (the number of measurements used).
    constrained : int or None
        How many directions of its motion model the image constrained in this step
        (the seed tracker: of the homography's 8); None where a tracker does not say.
    timings_ms : dict of str to float
        Wall time of each stage of this step, ms.
    lost_reason : str or None
        With status "lost", which test said so where the tracker tells (the seed tracker:
        "edges", too few normals found an edge; "inliers", too few agreed with the fit;
        "appearance", the template's texture is elsewhere; "nis", the innovations of a
        window of frames were too large).
    """

    contour_px: np.ndarray | None
    homography: np.ndarray | None
    status: str = TRACKING
    iterations: int = 0
    covariance: np.ndarray | None = None
    nis: float | None = None
    dof: int | None = None
    constrained: int | None = None
    timings_ms: dict = field(default_factory=dict)
    lost_reason: str | None = None


class Tracker(Protocol):
    """What the replay runner drives: made by a factory for every (re-)initialisation (see
    :mod:`vsreplay.replay.registry` and docs/trackers.md).

    A tracker that holds resources (a process, a file) may have ``close()``: it is
    called once the tracker is no longer used. One that reports a filter covariance
    (capability ``covariance``) has ``shape_error(true_contour_px, step) -> (nees, dof)``.
    """

    name: str

    def init(self, image, contour_px):
        """Start on ``image`` (uint8 (H, W) gray or (H, W, 3) RGB) with the target's
        contour ``contour_px`` (N, 2) float64 px."""

    def track(self, image):
        """Process the next image; returns a :class:`TrackStep`."""


def to_gray(image):
    """uint8 gray (H, W) of a gray or RGB image."""
    import cv2

    if image.ndim == 2:
        return image
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)

