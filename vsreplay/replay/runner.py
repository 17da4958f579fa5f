"""Run a tracker over a dataset frame by frame (the VOT-style re-initialisation protocol).

The tracker is initialised on frame 0 with the true contour. After each step the
alignment error against the truth is checked (the mean distance of each visible
tracked sample to the true position of the same sample: a contour that slides
along the target's outline fails too; for a disc, whose images do not show which
point of its rim is which, the mean distance to the true curve instead); above
``fail_px`` the frame counts as a
failure, the next ``skip`` frames are not processed, and the tracker is
initialised again on the following frame with its true contour (as the VOT and MTF
toolkits do). A tracker that raises is scored as failing on that frame.
"""

import time
from dataclasses import dataclass

import numpy as np

from vsreplay.dataset.reader import release_pages
from vsreplay.replay.api import INIT, LOST, SKIP
from vsreplay.replay.deadline import TrackerTimeout, deadline
from vsreplay.replay.metrics import alignment_error
from vsreplay.replay.truth import RELEASE_EVERY, rotation_symmetric


@dataclass(frozen=True)
class FailureProtocol:
    """Failure and re-initialisation rules (px, frames)."""

    fail_px: float = 10.0
    skip: int = 5
    reinit: bool = True


def visible_error(contour, truth_uv, flags, symmetric=False):
    """The alignment error of a tracked contour (N, 2) px: the mean distance of its visible
    samples (``flags == 0``) to their true positions ``truth_uv`` (N, 2) px (with
    ``symmetric``, a disc: to the true curve); inf without a usable
    contour (none, of another sample count, not finite) or fewer than 2 visible samples
    (a failure). See :func:`vsreplay.replay.metrics.alignment_error`."""
    return alignment_error(contour, truth_uv, flags, symmetric)


def as_session(tracker, fps=25.0, camera=None):
    """A :class:`~vsreplay.replay.registry.TrackerSession` of ``tracker``: a session as it
    is, a registry entry's new session, or a zero-argument callable returning trackers
    (capabilities: the defaults)."""
    from vsreplay.replay.registry import TrackerEntry, TrackerSession

    if isinstance(tracker, TrackerSession):
        return tracker
    if isinstance(tracker, TrackerEntry):
        return tracker.session(fps, camera)
    name = getattr(tracker, "name", None) or getattr(tracker, "__name__", "tracker")
    return TrackerSession(TrackerEntry(str(name), tracker, origin="a callable"), fps, camera)


def run_tracker(tracker, dataset, protocol=None, progress=None, init_contour=None,
                contours_out=None):
    """Replay ``dataset`` through a tracker: the one run loop of every scoring mode
    (datasets, image folders, imported results).

    Parameters
    ----------
    tracker : TrackerEntry, TrackerSession or callable
        The tracker (see :func:`as_session`); a session is closed at the end.
    dataset : Dataset or ImageFolder
    protocol : FailureProtocol
    progress : callable, optional
        Called with the number of frames done.
    init_contour : ndarray, shape (N, 2), float, px, optional
        For a recording without truth: the first frame's contour. There is then no
        failure check and no re-initialisation; a tracker that cannot start (it raises in
        ``init``) or runs out of time fails on that frame and the other frames are skipped.
    contours_out : ndarray, shape (T, N, 2), float64, optional
        Where to write the tracked contours (e.g. a memory-mapped file of the run folder,
        so that memory stays flat in the dataset's size); a new array by default.

    Returns
    -------
    rows : list of dict
        One per frame: frame, event (init / track / skip), status, failure, the
        tracker's homography (init -> current), its reference frame, timings, and in
        ``error_raised`` why a frame has no usable output (an exception, a time-out, a
        contour of the wrong shape or not finite), in ``lost_reason`` which of its tests
        made a tracker report "lost" where it says (``TrackStep.lost_reason``; "" else).
    contours : ndarray, shape (T, N, 2), float64
        The tracked contour per frame (NaN where none).
    """
    protocol = protocol or FailureProtocol()
    if init_contour is None:
        uv, flags = dataset.contours()
        T, N = uv.shape[:2]
    else:
        uv = flags = None
        T, N = len(dataset), len(init_contour)
    if contours_out is None:
        contours = np.full((T, N, 2), np.nan)
    else:
        contours = contours_out
        if contours.shape != (T, N, 2):
            raise ValueError(f"contours_out: expected shape {(T, N, 2)}, got {contours.shape}")
    session = as_session(tracker, getattr(dataset, "fps", 25.0), getattr(dataset, "camera",
                                                                          None))
    loop = _Loop(session, protocol, uv, flags, init_contour, contours, T,
                 rotation_symmetric(dataset))
    with session:
        for frame in dataset.frames():
            k = frame.index
            if contours_out is not None:
                contours[k] = np.nan
            if k % RELEASE_EVERY == RELEASE_EVERY - 1:
                release_pages(contours, *(() if uv is None else (uv, flags)))
            loop.step(k, frame.image)
            if progress is not None and loop.rows[-1]["event"] == "track":
                progress(k + 1)
    return loop.rows, contours


class _Loop:
    """The state of :func:`run_tracker` between frames."""

    def __init__(self, session, protocol, uv, flags, init_contour, contours, T, symmetric):
        self.session, self.protocol = session, protocol
        self.uv, self.flags, self.init_contour = uv, flags, init_contour
        self.contours, self.T, self.symmetric = contours, T, symmetric
        self.caps = session.capabilities
        self.timeout_s = session.timeout_s
        self.rows, self.tracker, self.init_frame, self.skip_until = [], None, None, -1

    def step(self, k, image):
        row = {"frame": k, "event": "track", "status": "", "failure": False, "init_frame": -1,
               "error_raised": "", "lost_reason": ""}
        self.rows.append(row)
        if k <= self.skip_until:
            row["event"] = "skip"
        elif self.tracker is None:
            self._start(k, image, row)
        else:
            self._track(k, image, row)

    def _discard(self, k):
        """After a failure that needs a new tracker: skip, then start again (without truth:
        there is no later contour to start from, the rest is skipped)."""
        self.tracker = None
        self.skip_until = k + self.protocol.skip if self.uv is not None else self.T

    def _start(self, k, image, row):
        start = self.init_contour if self.uv is None else np.array(self.uv[k])
        row["event"] = "init"
        t0 = time.perf_counter()
        try:
            self.tracker = self.session.new()
            with deadline(self.timeout_s, "init"):
                self.tracker.init(image, start)
        except (Exception, TrackerTimeout) as e:  # cannot start: a failure, not a crash
            row.update(status=LOST, failure=True, error_raised=_reason(e))
            self._discard(k)
            return
        row.update(status="tracking", init_ms=1e3 * (time.perf_counter() - t0),
                   init_frame=k, H=np.eye(3))
        self.init_frame = k
        self.contours[k] = start

    def _track(self, k, image, row):
        row["init_frame"] = self.init_frame
        N = self.contours.shape[1]
        try:
            t0 = time.perf_counter()
            with deadline(self.timeout_s, "track"):
                step = self.tracker.track(image)
            if self.caps.timed:
                row["step_ms"] = 1e3 * (time.perf_counter() - t0)
        except (Exception, TrackerTimeout) as e:  # a diverging tracker is a result
            step = None
            row["error_raised"] = _reason(e)
            if isinstance(e, TrackerTimeout) or getattr(e, "fatal", False):
                self._discard(k)  # out of time, or its process is gone: a new one
        if step is not None and step.status in (SKIP, INIT):  # played-back results' codes
            row.update(event=step.status, status=step.status)
            return
        contour = None if step is None else step.contour_px
        if step is not None:
            self._record(k, row, step)
            if np.shape(contour) == (N, 2):
                self.contours[k] = contour
            problem = _contour_problem(contour, N)
            if problem is not None and step.status != LOST:
                row["error_raised"] = problem
        else:
            row["status"] = LOST
        if self.uv is not None:
            err = visible_error(contour, self.uv[k], self.flags[k], self.symmetric)
            if not np.isfinite(err) or err > self.protocol.fail_px:
                row["failure"] = True
                if self.protocol.reinit:
                    self.tracker, self.skip_until = None, k + self.protocol.skip

    def _record(self, k, row, step):
        row["status"] = step.status
        if step.lost_reason is not None:
            row["lost_reason"] = str(step.lost_reason)
        row["iterations"] = step.iterations
        row["nis"] = np.nan if step.nis is None else float(step.nis)
        row["dof"] = 0 if step.dof is None else int(step.dof)
        if step.constrained is not None:
            row["constrained"] = int(step.constrained)
        for name, ms in step.timings_ms.items():
            row[f"t_{name}"] = float(ms)
        if step.homography is not None:
            row["H"] = np.asarray(step.homography, dtype=np.float64)
        if self.uv is not None and step.covariance is not None and self.caps.covariance:
            row["nees"], row["nees_dof"] = self.tracker.shape_error(self.uv[k], step)


def _reason(e):
    """One line (at most 200 characters) saying why a call gave nothing."""
    return f"{type(e).__name__}: {e}".splitlines()[0][:200] if str(e) else type(e).__name__


def _contour_problem(contour, n):
    """Why ``contour`` is not a usable (n, 2) contour, or None."""
    if contour is None:
        return "no contour"
    shape = np.shape(contour)
    if shape != (n, 2):
        return f"contour of shape {shape}, expected ({n}, 2)"
    if not np.all(np.isfinite(contour)):
        return "contour not finite (NaN or inf)"
    return None
