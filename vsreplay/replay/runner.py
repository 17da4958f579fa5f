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
from vsreplay.geometry.homography import normalize
from vsreplay.replay.api import LOST
from vsreplay.replay.metrics import alignment_error


@dataclass(frozen=True)
class Protocol:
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


def rotation_symmetric(dataset):
    """Whether the dataset's target looks the same turned about its centre (a disc: the
    manifest's ``target.symmetry`` is ``"rotation"``)."""
    manifest = getattr(dataset, "manifest", None) or {}
    return manifest.get("target", {}).get("symmetry") == "rotation"


RELEASE_EVERY = 32  # frames between drops of memory-mapped pages (peak: 32 frames of them)


def run_tracker(make_tracker, dataset, protocol=None, progress=None, init_contour=None,
                contours_out=None):
    """Replay ``dataset`` through a tracker made by ``make_tracker()``: the one run loop of
    every scoring mode (datasets, image folders, imported results).

    Parameters
    ----------
    make_tracker : callable
        Returns a fresh tracker (see :mod:`vsreplay.replay.api`).
    dataset : Dataset or ImageFolder
    protocol : Protocol
    progress : callable, optional
        Called with the number of frames done.
    init_contour : ndarray, shape (N, 2), float, px, optional
        For a recording without truth: the first frame's contour. There is then no
        failure check and no re-initialisation; a tracker that cannot start (it raises in
        ``init``) fails on frame 0 and the other frames are skipped.
    contours_out : ndarray, shape (T, N, 2), float64, optional
        Where to write the tracked contours (e.g. a memory-mapped file of the run folder,
        so that memory stays flat in the dataset's size); a new array by default.

    Returns
    -------
    rows : list of dict
        One per frame: frame, event (init / track / skip), status, failure, the
        tracker's homography (init -> current), its reference frame, timings.
    contours : ndarray, shape (T, N, 2), float64
        The tracked contour per frame (NaN where none).
    """
    protocol = protocol or Protocol()
    if init_contour is None:
        uv, flags = dataset.contours()
        T, N = uv.shape[:2]
    else:
        uv = flags = None
        T, N = len(dataset), len(init_contour)
    camera = getattr(dataset, "camera", None)
    symmetric = rotation_symmetric(dataset)
    if contours_out is None:
        contours = np.full((T, N, 2), np.nan)
    else:
        contours = contours_out
        if contours.shape != (T, N, 2):
            raise ValueError(f"contours_out: expected shape {(T, N, 2)}, got {contours.shape}")
    rows = []
    tracker, init_frame, skip_until = None, None, -1
    for frame in dataset.frames():
        k = frame.index
        if contours_out is not None:
            contours[k] = np.nan
        if k % RELEASE_EVERY == RELEASE_EVERY - 1:
            release_pages(contours, *(() if uv is None else (uv, flags)))
        row = {"frame": k, "event": "track", "status": "", "failure": False, "init_frame": -1,
               "error_raised": ""}
        if k <= skip_until:
            row["event"] = "skip"
            rows.append(row)
            continue
        if tracker is None:
            start = init_contour if uv is None else np.array(uv[k])
            tracker = make_tracker()
            t0 = time.perf_counter()
            try:
                tracker.init(frame.image, start, camera)
            except Exception as e:  # a tracker that cannot start: a failure, not a crash
                row.update(event="init", status=LOST, failure=True,
                           error_raised=f"{type(e).__name__}: {e}"[:200])
                # without truth there is no later contour to start from: the rest is skipped
                tracker, skip_until = None, k + protocol.skip if uv is not None else T
                rows.append(row)
                continue
            row.update(event="init", status="tracking", init_ms=1e3 * (time.perf_counter() - t0))
            init_frame = k
            contours[k] = start
            row["init_frame"] = k
            row["H"] = np.eye(3)
            rows.append(row)
            continue
        row["init_frame"] = init_frame
        try:
            t0 = time.perf_counter()
            step = tracker.track(frame.image)
            row["step_ms"] = 1e3 * (time.perf_counter() - t0)
        except Exception as e:  # a diverging tracker is a result, not a crash
            step = None
            row["error_raised"] = f"{type(e).__name__}: {e}"[:200]
        contour = None if step is None else step.contour_px
        if step is not None:
            row["status"] = step.status
            row["iterations"] = step.iterations
            row["nis"] = np.nan if step.nis is None else float(step.nis)
            row["dof"] = 0 if step.dof is None else int(step.dof)
            if step.constrained is not None:
                row["constrained"] = int(step.constrained)
            for name, ms in step.timings_ms.items():
                row[f"t_{name}"] = float(ms)
            if step.homography is not None:
                row["H"] = np.asarray(step.homography, dtype=np.float64)
            if uv is not None and step.covariance is not None and hasattr(tracker,
                                                                          "shape_error"):
                row["nees"], row["nees_dof"] = tracker.shape_error(uv[k], step)
            if contour is not None and np.shape(contour) == (N, 2):
                contours[k] = contour
        else:
            row["status"] = LOST
        if uv is not None:
            err = visible_error(contour, uv[k], flags[k], symmetric)
            if not np.isfinite(err) or err > protocol.fail_px:
                row["failure"] = True
                if protocol.reinit:
                    tracker, skip_until = None, k + protocol.skip
        rows.append(row)
        if progress is not None:
            progress(k + 1)
    return rows, contours


def homography_to_truth(H_init2cur, G_ref2init, G_ref2cur):
    """Compare a tracker's homography with the truth in reference-view pixels.

    Returns the tracker's estimate of ``G_ref2cur`` (3, 3) = ``H_init2cur @ G_ref2init``.
    """
    return normalize(np.asarray(H_init2cur) @ np.asarray(G_ref2init))
