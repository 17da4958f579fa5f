"""Python tracker plug-ins that misbehave, one way each (tests/test_trackers_hostile.py)."""

import numpy as np

from vsreplay.replay.api import TrackStep


class Good:
    """Reports the initial contour moved by nothing: a tracker that works."""

    name = "good"

    def init(self, image, contour_px):
        self.c = np.array(contour_px, dtype=np.float64)

    def track(self, image):
        return TrackStep(self.c, np.eye(3))


def refuses(**options):
    raise ValueError("this factory refuses every option")


class NotATracker:
    """Has no track()."""

    def init(self, image, contour_px):
        pass


class RaisesInInit(Good):
    def init(self, image, contour_px):
        raise RuntimeError("cannot start")


class RaisesInTrack(Good):
    def track(self, image):
        raise RuntimeError("diverged")


class WrongShape(Good):
    def track(self, image):
        return TrackStep(self.c[:10], None)


class NaNs(Good):
    def track(self, image):
        return TrackStep(np.full_like(self.c, np.nan), None)


class LoopsInTrack(Good):
    def track(self, image):
        while True:  # a pure-Python infinite loop, that swallows exceptions too
            try:
                pass
            except Exception:
                pass


class LoopsInInit(Good):
    def init(self, image, contour_px):
        while True:
            pass
