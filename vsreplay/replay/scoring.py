"""Score trackers on datasets, image folders and imported results: the entry points.

The evaluation is :mod:`~vsreplay.replay.evaluation`, the run folders and the scorecard
:mod:`~vsreplay.replay.runfolder`, the initial contours of image folders
:mod:`~vsreplay.replay.initcontour`.
"""

from pathlib import Path

import numpy as np
import pandas as pd

from vsreplay.errors import InputError
from vsreplay.geometry.homography import apply_homography
from vsreplay.replay import metrics, registry
from vsreplay.replay.evaluation import _col, frame_table
from vsreplay.replay.runfolder import (
    dataset_part,
    finish_run,
    image_folder_part,
    no_truth_protocol_part,
    protocol_part,
    run_document,
    run_folder,
    tracker_document,
    write_run,
)
from vsreplay.replay.runner import FailureProtocol, run_tracker

__all__ = ["check_scorable", "kernels_cached", "lost_summary", "score_dataset", "score_external",
           "score_images"]


def kernels_cached():
    """Whether numba's cache holds the seed tracker's compiled kernels (the first run
    compiles them)."""
    cache = Path(__file__).parent / "__pycache__"
    return all(any(cache.glob(f"{m}.*.nbi")) for m in ("edges", "kalman", "robust"))


def _entry(tracker, trackers_file=None):
    """The registry entry of ``tracker`` (an entry, or a name to resolve)."""
    if isinstance(tracker, registry.TrackerEntry):
        return tracker
    return registry.resolve(tracker, trackers_file, check=False)


def score_dataset(ds, tracker, out_dir, protocol=None, progress=None, *, replace=False,
                  inputs=(), before_commit=None, trackers_file=None):
    """Run and score one tracker on one dataset; writes the run folder atomically.

    ``tracker`` is a registry entry or a tracker name (:func:`registry.resolve`; a
    ``trax:`` name is looked up in ``trackers_file``). ``replace`` allows an existing run
    folder at ``out_dir`` to be replaced (only a vsreplay run folder, once the new one is
    complete); ``inputs`` are files read besides the dataset (never written into);
    ``before_commit(folder)`` is called with the complete partial folder before it is
    moved into place (e.g. to add a recording).

    Returns
    -------
    dict
        The content of ``run.json``.
    """
    protocol = protocol or FailureProtocol()
    entry = _entry(tracker, trackers_file)
    session = entry.session(ds.fps, ds.camera)
    with run_folder(Path(out_dir), replace, [ds.path, *inputs]) as out:
        contours = np.lib.format.open_memmap(out.tmp / "contours.npy", "w+", np.float64,
                                             (ds.n_frames, ds.n_samples, 2))
        rows, contours = run_tracker(session, ds, protocol, progress, contours_out=contours)
        df = frame_table(ds, rows, contours)
        run = run_document(df, ds.fps, tracker_document(entry, session), dataset_part(ds),
                           protocol_part(protocol))
        contours.flush()
        del contours
        finish_run(out, run, df, before_commit)
    return run


def check_scorable(ds):
    """InputError unless the contour trackers can score dataset ``ds`` (a planar target)."""
    if not ds.manifest["target"]["planar"]:
        raise InputError(f"{ds.path}: the target '{ds.manifest['target']['kind']}' is a set "
                         f"of points with no outline; the contour trackers cannot score it "
                         f"(servo on it: vsreplay servo {ds.manifest['scenario']} --law "
                         f"ibvs)")


def score_images(folder, init_contour, tracker, out_dir, fps=25.0, *, replace=False,
                 inputs=(), trackers_file=None):
    """Run a tracker over a plain image folder (a real recording) through the one run loop
    (:func:`~vsreplay.replay.runner.run_tracker`, no failure check or re-initialisation
    without truth): timings, status, the tracked contour and, where a corner file gives
    them, corner errors. ``tracker``: a registry entry or a tracker name. Returns
    run.json."""
    entry = _entry(tracker, trackers_file)
    session = entry.session(fps, None)
    rows, contours = run_tracker(session, folder, FailureProtocol(skip=0, reinit=False),
                                 init_contour=np.asarray(init_contour, dtype=np.float64))
    corners0 = folder.corners[0] if folder.corners is not None else None
    out = []
    for r in rows:
        rec = {k: v for k, v in r.items() if k != "H"}
        rec["scored"] = r["event"] == "track"
        if folder.corners is not None and "H" in r and r["event"] == "track":
            rec["corner_rms_px"], rec["corner_mean_px"] = metrics.corner_errors(
                apply_homography(r["H"], corners0), folder.corners[r["frame"]])
        out.append(rec)
    df = pd.DataFrame(out)
    run = run_document(df, fps, tracker_document(entry, session), image_folder_part(folder, fps),
                       no_truth_protocol_part(), has_truth=folder.corners is not None,
                       by_occlusion=False)
    write_run(Path(out_dir), run, df, contours, replace, [folder.path, *inputs])
    return run


def lost_summary(df):
    """What a run without truth says of itself: frames, frames it reported lost (or
    could not start on), the longest run of consecutive lost frames, the median step
    time (ms; None when no step was timed) and, against a corner file, the mean corner
    RMS error (px; None without)."""
    lost = (df["status"] == "lost").to_numpy() if "status" in df.columns else \
        np.zeros(len(df), bool)
    longest = run = 0
    for x in lost:
        run = run + 1 if x else 0
        longest = max(longest, run)
    steps = df["step_ms"].dropna() if "step_ms" in df.columns else pd.Series([], dtype=float)
    corner = _col(df, "corner_rms_px")
    corner = corner[np.isfinite(corner)]
    return {"frames": len(df), "frames_lost": int(lost.sum()),
            "longest_lost_spell": int(longest),
            "median_step_ms": float(steps.median()) if len(steps) else None,
            "corner_rms_mean_px": float(np.mean(corner)) if len(corner) else None}


def score_external(ds, results_path, name, out_dir, *, replace=False, fmt="auto"):
    """Score an external tracker's per-frame results file (see
    :mod:`vsreplay.replay.external`; ``fmt`` one of its FORMATS) on a dataset, without
    re-initialisation."""
    from vsreplay.replay.external import results_entry

    entry = results_entry(results_path, ds, name, fmt)  # bad files fail here
    return score_dataset(ds, entry, out_dir, FailureProtocol(skip=0, reinit=False),
                         replace=replace, inputs=[results_path])
