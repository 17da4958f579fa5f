"""Score trackers on datasets: per-frame tables, summaries with units, run folders.

A run folder (one tracker on one dataset)::

    run.json        metric spec version, tracker and its configuration, dataset
                    (path, scenario, seed, manifest sha256), protocol, summary (value and
                    unit of every metric), error by occlusion bin, timing by stage
    frames.parquet  one row per frame (see ``frame_table``)
    contours.npy    (T, N, 2) float64 px: the tracked contour (NaN where none)
"""

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

import vsreplay
from vsreplay import limits
from vsreplay.dataset.reader import release_pages
from vsreplay.errors import InputError
from vsreplay.features import normalized_area, normalized_features
from vsreplay.fileio import (
    folder_document,
    numeric_lines,
    read_bounded,
    read_document,
    read_parquet,
    sha256_file,
)
from vsreplay.geometry.homography import apply_homography, decompose_homography
from vsreplay.geometry.polygon import resample_closed, self_intersections, signed_area
from vsreplay.outputs import (
    AtomicDir,
    check_destination,
    json_text,
    replace_if,
    write_file_atomic,
)
from vsreplay.replay import metrics, registry
from vsreplay.replay.runner import (
    RELEASE_EVERY,
    Protocol,
    homography_to_truth,
    rotation_symmetric,
    run_tracker,
)


def kernels_cached():
    """Whether numba's cache holds the seed tracker's compiled kernels (the first run
    compiles them: about 10 s)."""
    cache = Path(__file__).parent / "__pycache__"
    return all(any(cache.glob(f"{m}.*.nbi")) for m in ("edges", "kalman", "robust"))


def _entry(tracker, trackers_file=None):
    """The registry entry of ``tracker`` (an entry, or a name to resolve)."""
    if isinstance(tracker, registry.TrackerEntry):
        return tracker
    return registry.resolve(tracker, trackers_file, check=False)


def _G(row):
    return np.array([[row[f"H_{i}{j}"] for j in range(3)] for i in range(3)])


def true_corners(row):
    """The four corners (4, 2) px of a truth row (or the reference's truth), or None."""
    if "corner0_u" not in row:
        return None
    return np.array([[row[f"corner{i}_u"], row[f"corner{i}_v"]] for i in range(4)])


class _FeatureTruth:
    """Features of the truth, and of a tracker's contour and homography (seed paper III)."""

    def __init__(self, ds):
        self.cam = ds.camera
        ref_uv = ds.reference_contour()
        self.ref_uv = ref_uv
        self.area_desired = normalized_area(ref_uv, self.cam)
        self.depth_desired = float(ds.manifest["reference"]["truth"]["obj2cam_23"])
        self.ref_points = ref_uv[:: max(1, len(ref_uv) // 16)]

    def moments(self, contour):
        f = normalized_features(contour, self.cam, self.area_desired, self.depth_desired)
        return np.asarray(f.s)

    def thetau(self, G):
        d = decompose_homography(G, self.cam, self.ref_points)
        return np.asarray(d.current2desired_thetau)


def frame_table(ds, rows, contours):
    """Per-frame metrics of one run.

    Columns: frame, event (init/track/skip), status (tracker's), failure, scored (a
    tracked frame that did not fail), contour_error_px (to the visible true contour),
    alignment_error_px (sample-to-sample), corner_rms_px, corner_mean_px,
    homography_error_px (all contour samples mapped through the estimated reference ->
    current homography, hidden ones too), s_x/s_y/s_a errors (m), thetau_error_deg,
    occluded_fraction, inview_fraction, nis, dof, nees, nees_dof, and the timings
    ``t_<stage>`` (ms) and ``step_ms``.
    """
    truth = ds.truth()
    uv, flags = ds.contours()
    ref_uv = ds.reference_contour()
    feats = _FeatureTruth(ds) if ds.manifest["target"]["planar"] else None
    symmetric = rotation_symmetric(ds)
    out = []
    for r in rows:
        k = r["frame"]
        if k % RELEASE_EVERY == RELEASE_EVERY - 1:
            release_pages(uv, flags, contours)
        t = truth.iloc[k].to_dict()
        rec = {key: v for key, v in r.items() if key not in ("H",)}
        rec["occluded_fraction"] = t.get("occluded_fraction", np.nan)
        rec["inview_fraction"] = t.get("inview_fraction", np.nan)
        rec["scored"] = r["event"] == "track" and not r["failure"]
        c = contours[k]
        if r["event"] != "skip" and np.all(np.isfinite(c)):
            vis = flags[k] == 0
            # (a disc's samples slide along its rim, behind an occluder too: to all of it)
            rec["contour_error_px"] = metrics.contour_to_curve_error(
                c[vis], uv[k], None if symmetric else flags[k]) if vis.sum() > 1 else np.nan
            # a disc's rim carries no correspondence: its alignment is to the curve
            rec["alignment_error_px"] = rec["contour_error_px"] if symmetric else float(
                np.mean(np.linalg.norm(c[vis] - uv[k][vis], axis=1))) if vis.any() else np.nan
        else:
            rec["contour_error_px"] = rec["alignment_error_px"] = np.nan
        if "H" in r and "H_00" in t:
            G_est = homography_to_truth(r["H"], _G(truth.iloc[r["init_frame"]]), _G(t))
            rec["homography_error_px"] = float(np.mean(np.linalg.norm(
                apply_homography(G_est, ref_uv) - uv[k], axis=1)))
            ref_corners = true_corners(ds.manifest["reference"]["truth"])
            if ref_corners is not None:
                rec["corner_rms_px"], rec["corner_mean_px"] = metrics.corner_errors(
                    apply_homography(G_est, ref_corners), true_corners(t))
            if feats is not None and rec["scored"]:
                _feature_errors(rec, feats, c, uv[k], G_est, _G(t))
        out.append(rec)
    return pd.DataFrame(out)


def _feature_errors(rec, feats, contour, true_contour, G_est, G_true):
    try:
        ds_ = feats.moments(contour) - feats.moments(true_contour)
        rec["s_x_error"], rec["s_y_error"], rec["s_a_error"] = (float(abs(x)) for x in ds_)
        d = feats.thetau(G_est) - feats.thetau(G_true)
        rec["thetau_error_deg"] = float(np.rad2deg(np.linalg.norm(d)))
    except (ValueError, np.linalg.LinAlgError):
        rec["thetau_error_deg"] = np.nan


def _col(df, name):
    return df[name].to_numpy(dtype=np.float64) if name in df else np.full(len(df), np.nan)


def _mean(x):
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if len(x) else None


def summarize(df, fps, has_truth=True):
    """Summary metrics (dict of name -> value; units in :data:`metrics.UNITS`).

    ``has_truth`` False (a recording without a corner file): the metrics that need the
    truth (failures, precision, loss detection) are None, not 0."""
    scored = df[df["scored"]] if len(df) else df
    err = _col(scored, "contour_error_px")
    corner = _col(scored, "corner_rms_px")
    prec_on = np.where(np.isfinite(corner), corner, err)  # corners where the target has them
    processed = int((df["event"] != "skip").sum())
    failures = int(df["failure"].sum())
    s = {
        "frames": len(df), "scored_frames": len(scored),
        "contour_error_mean_px": _mean(err),
        "contour_error_median_px": float(np.nanmedian(err)) if np.isfinite(err).any() else None,
        "contour_error_p95_px": float(np.nanpercentile(err, 95)) if np.isfinite(err).any()
        else None,
        "corner_rms_mean_px": _mean(corner),
        "corner_mean_mean_px": _mean(_col(scored, "corner_mean_px")),
        "homography_error_mean_px": _mean(_col(scored, "homography_error_px")),
        "failures": failures,
        "failures_per_100_frames": 100.0 * failures / max(processed, 1),
        "s_x_error_mean": _mean(_col(scored, "s_x_error")),
        "s_y_error_mean": _mean(_col(scored, "s_y_error")),
        "s_a_error_mean": _mean(_col(scored, "s_a_error")),
        "thetau_error_mean_deg": _mean(_col(scored, "thetau_error_deg")),
    }
    for t, v in metrics.precision_curve(prec_on).items():
        s[f"precision_at_{int(t)}px"] = v
    tracked = df[df["event"] == "track"]
    p, r = metrics.loss_detection(tracked["status"] == "lost", tracked["failure"])
    s["loss_detection_precision"], s["loss_detection_recall"] = _none(p), _none(r)
    nis, dof = _col(tracked, "nis"), _col(tracked, "dof")
    ok = np.isfinite(nis) & (dof > 0)
    s["nis_mean_per_dof"] = _mean(nis[ok] / dof[ok]) if ok.any() else None
    s["nis_in_95_bounds"] = _none(metrics.chi2_fraction_inside(nis, dof))
    nees, ndof = _col(tracked, "nees"), _col(tracked, "nees_dof")
    ok = np.isfinite(nees) & (ndof > 0)
    s["nees_mean_per_dof"] = _mean(nees[ok] / ndof[ok]) if ok.any() else None
    s["nees_in_95_bounds"] = _none(metrics.chi2_fraction_inside(nees, ndof))
    rec = metrics.recovery_frames(_col(df, "occluded_fraction"), _col(df, "contour_error_px"))
    s["recovery_frames_mean"] = float(np.mean(rec)) if rec else None
    steps = _col(tracked, "step_ms")
    steps = steps[np.isfinite(steps)]
    s["time_median_ms"] = float(np.median(steps)) if len(steps) else None
    s["time_p95_ms"] = float(np.percentile(steps, 95)) if len(steps) else None
    s["fps"] = 1000.0 / s["time_median_ms"] if s["time_median_ms"] else None
    drops = metrics.realtime_drops(steps, fps) if len(steps) else 0
    s["realtime_dropped_frames"] = int(drops)
    s["realtime_dropped_fraction"] = drops / max(len(steps), 1)
    if not has_truth:
        for k in s:
            if k.startswith(("precision_at_", "loss_detection_")) or k in (
                    "failures", "failures_per_100_frames"):
                s[k] = None
    return s


def _none(x):
    return None if x is None or not np.isfinite(x) else float(x)


def stage_timing(df):
    """Median and p95 (ms) of each ``t_<stage>`` column over tracked frames."""
    tracked = df[df["event"] == "track"]
    out = {}
    for c in sorted(c for c in df.columns if c.startswith("t_")):
        x = tracked[c].to_numpy(dtype=np.float64)
        x = x[np.isfinite(x)]
        if len(x):
            out[c[2:]] = {"median_ms": float(np.median(x)), "p95_ms": float(np.percentile(x, 95))}
    return out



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
    protocol = protocol or Protocol()
    entry = _entry(tracker, trackers_file)
    session = entry.session(ds.fps, ds.camera)
    with _run_folder(Path(out_dir), replace, [ds.path, *inputs]) as out:
        contours = np.lib.format.open_memmap(out.tmp / "contours.npy", "w+", np.float64,
                                             (ds.n_frames, ds.n_samples, 2))
        rows, contours = run_tracker(session, ds, protocol, progress, contours_out=contours)
        df = frame_table(ds, rows, contours)
        run = _dataset_run(ds, df, tracker_document(entry, session), protocol)
        contours.flush()
        del contours
        _finish_run(out, run, df, before_commit)
    return run


def tracker_document(entry, session):
    """The ``tracker`` part of run.json: name, where it came from, what it reports, and its
    configuration (that of the first tracker the session made)."""
    return {"name": entry.spec, "origin": entry.origin,
            "capabilities": entry.capabilities.summary(), "config": session.config()}


def _dataset_run(ds, df, tracker_doc, protocol):
    summary = summarize(df, ds.fps)
    run = {
        "metric_spec_version": metrics.METRIC_SPEC_VERSION,
        "vsreplay_version": vsreplay.__version__,
        "tracker": tracker_doc,
        "dataset": {"path": str(Path(ds.path).resolve()), "scenario": ds.manifest["scenario"],
                    "seed": ds.manifest["seed"], "frames": ds.n_frames, "fps": ds.fps,
                    "manifest_sha256": sha256_file(Path(ds.path) / "manifest.json")},
        "protocol": {"fail_px": protocol.fail_px, "skip_frames": protocol.skip,
                     "reinit": "true contour of the frame after the skip" if protocol.reinit
                     else "none (results imported as they were made)"},
        "summary": {k: {"value": v, "unit": metrics.UNITS.get(k, "")} for k, v in summary.items()},
        "occlusion_bins": metrics.binned_by_occlusion(
            _col(df[df["scored"] | df["failure"]], "contour_error_px"),
            _col(df[df["scored"] | df["failure"]], "occluded_fraction"),
            df[df["scored"] | df["failure"]]["failure"].to_numpy()),
        "stage_timing_ms": stage_timing(df),
    }
    return run


def is_run_folder(path):
    """Whether ``path`` is a vsreplay run folder (``run.json`` with a metric spec version
    beside ``frames.parquet``)."""
    doc = folder_document(path, "run.json", "frames.parquet")
    return doc is not None and "metric_spec_version" in doc


def _replaceable_run(replace):
    return replace_if(replace, is_run_folder, "vsreplay run folder")


_RUN_EXISTS = "use --force to replace it, or another --out"


def check_run_destination(out_dir, inputs=(), replace=False):
    """Raise InputError now if a run could not be written to ``out_dir`` later (inside an
    input, an existing folder without ``replace``, a folder that is not a run)."""
    check_destination(out_dir, inputs, "run folder")
    if os.path.lexists(out_dir) and not _replaceable_run(replace)(out_dir):
        raise InputError(f"run folder {out_dir}: already exists; {_RUN_EXISTS}")


def _run_folder(out_dir, replace, inputs):
    """The AtomicDir of a run folder (locked from here until the run is written)."""
    return AtomicDir(out_dir, inputs=inputs, replace=_replaceable_run(replace),
                     what="run folder", exists_hint=_RUN_EXISTS)


def _finish_run(out, run, df, before_commit=None):
    df.to_parquet(out.tmp / "frames.parquet", index=False)
    (out.tmp / "run.json").write_text(json_text(run))
    if before_commit is not None:
        before_commit(out.tmp)
    out.commit()


def _write_run(out_dir, run, df, contours, replace=False, inputs=()):
    with _run_folder(out_dir, replace, inputs) as out:
        np.save(out.tmp / "contours.npy", contours, allow_pickle=False)
        _finish_run(out, run, df)


def read_run(path):
    """Read a run folder and check what its readers rely on: ``(run dict, frames
    DataFrame)``; InputError naming the file and field if it is not one (see
    :func:`check_run`)."""
    path = Path(path)
    if not (path / "run.json").is_file():
        raise InputError(f"{path}: not a vsreplay run folder (run.json, frames.parquet): "
                         f"no run.json")
    run = read_document(path / "run.json", "run.json")
    df = read_parquet(path / "frames.parquet", "the per-frame table")
    check_run(run, df, path)
    return run, df


#: frames.parquet's columns that hold text; every other one holds numbers or booleans.
TEXT_COLUMNS = ("event", "status", "error_raised")
_EVENTS = {"init", "track", "skip"}


def _field(doc, keys, where, kinds, what):
    x = doc
    for k in keys:
        if not isinstance(x, dict) or k not in x:
            raise InputError(f"{where}: field '{'.'.join(keys)}' missing; expected {what}")
        x = x[k]
    if not isinstance(x, kinds) or (isinstance(x, bool) and bool not in kinds):
        raise InputError(f"{where}: field '{'.'.join(keys)}': expected {what}, found "
                         f"{json.dumps(x)[:60]}")
    return x


def _kind(x):
    return {str: "a string", list: "an array", dict: "an object"}.get(type(x),
                                                                      type(x).__name__)


def check_run(run, df, path):
    """InputError unless ``run`` (run.json) and ``df`` (frames.parquet) are what the scorer
    writes: the metric spec version; ``tracker.name`` a string; ``dataset.frames`` an integer
    and the table one row per frame, ``frame`` 0..T-1 in order; ``dataset.fps`` > 0; every
    ``summary`` entry ``{value: number, true/false or null, unit: string}``;
    ``stage_timing_ms`` (where there is one) numbers; the table's columns numbers or
    booleans but the text ones (:data:`TEXT_COLUMNS`), ``event`` init/track/skip."""
    where = Path(path) / "run.json"
    if run.get("metric_spec_version") != metrics.METRIC_SPEC_VERSION:
        raise InputError(f"{where}: field 'metric_spec_version': expected "
                         f"{metrics.METRIC_SPEC_VERSION!r}, found "
                         f"{run.get('metric_spec_version')!r}")
    _field(run, ["tracker", "name"], where, (str,), "a tracker name")
    frames = _field(run, ["dataset", "frames"], where, (int,), "a frame count")
    fps = _field(run, ["dataset", "fps"], where, (int, float), "a frame rate > 0")
    if not (frames >= 0 and np.isfinite(fps) and fps > 0):
        raise InputError(f"{where}: field 'dataset': expected frames >= 0 and fps > 0, found "
                         f"{frames} and {fps}")
    summary = _field(run, ["summary"], where, (dict,), "an object of metrics")
    for k, v in summary.items():
        if not isinstance(v, dict) or "value" not in v:
            raise InputError(f"{where}: field 'summary.{k}': expected an object with 'value' "
                             f"and 'unit', found {json.dumps(v)[:60]}")
        x = v["value"]
        if not (x is None or isinstance(x, int | float)):
            raise InputError(f"{where}: field 'summary.{k}.value': expected a number or null, "
                             f"found {_kind(x)} {x!r:.40}")
    for stage, v in run.get("stage_timing_ms", {}).items():
        if not (isinstance(v, dict) and all(isinstance(v.get(q), int | float)
                                            for q in ("median_ms", "p95_ms"))):
            raise InputError(f"{where}: field 'stage_timing_ms.{stage}': expected "
                             f"{{median_ms, p95_ms}} numbers, found {json.dumps(v)[:60]}")
    _check_frames(df, frames, Path(path) / "frames.parquet")


def _check_frames(df, frames, where):
    for col in ("frame", "event", "failure"):
        if col not in df.columns:
            raise InputError(f"{where}: column {col!r} missing; found "
                             f"{', '.join(map(str, df.columns))[:200]}")
    if len(df) != frames:
        raise InputError(f"{where}: {len(df)} rows; expected one per frame of the run's "
                         f"dataset ({frames})")
    for col in df.columns:
        kind = df[col].dtype.kind
        if col in TEXT_COLUMNS:
            if kind != "O" or not all(isinstance(x, str) for x in df[col]):
                raise InputError(f"{where}: column {col!r}: expected text, found "
                                 f"{df[col].dtype}")
        elif kind not in "biuf":
            raise InputError(f"{where}: column {col!r}: expected numbers, found "
                             f"{df[col].dtype}")
    if not np.array_equal(df["frame"].to_numpy(), np.arange(frames)):
        raise InputError(f"{where}: column 'frame': expected 0..{frames - 1} in order")
    bad = set(df["event"]) - _EVENTS
    if bad:
        raise InputError(f"{where}: column 'event': {sorted(bad)[0]!r}; expected one of "
                         f"init, track, skip")


def find_runs(paths):
    """Run folders (containing run.json) given directly or anywhere below ``paths``."""
    out = []
    for p in map(Path, paths):
        if (p / "run.json").is_file():
            out.append(p)
        elif p.is_dir():
            out += sorted(q.parent for q in p.rglob("run.json")
                          if not any(part.startswith(".") for part in q.relative_to(p).parts))
        else:
            raise InputError(f"{p}: no such run folder")
    out = list(dict.fromkeys(p.resolve() for p in out))  # each run once, however given
    if not out:
        raise InputError(f"{', '.join(map(str, paths))}: no run folders (run.json) found")
    return out


def pooled(runs_and_frames, fps=25.0):
    """Summary over the frames of several runs of one tracker (frame-weighted)."""
    df = pd.concat([df for _, df in runs_and_frames], ignore_index=True)
    return summarize(df, fps)


def write_scorecard(root, run_dirs, inputs=()):
    """``scorecard.json`` in ``root``: per-run summaries and pooled ones per tracker."""
    loaded = [(p, *read_run(p)) for p in run_dirs]
    per_tracker = {}
    for _, run, df in loaded:
        per_tracker.setdefault(run["tracker"]["name"], []).append((run, df))
    card = {
        "metric_spec_version": metrics.METRIC_SPEC_VERSION,
        "units": metrics.UNITS,
        "runs": [{"path": str(p), "tracker": run["tracker"]["name"],
                  "scenario": run["dataset"]["scenario"],
                  "summary": {k: v["value"] for k, v in run["summary"].items()}}
                 for p, run, _ in loaded],
        "pooled": {name: pooled(items, items[0][0]["dataset"]["fps"])
                   for name, items in per_tracker.items()},
    }
    write_file_atomic(Path(root) / "scorecard.json", json_text(card), inputs=inputs,
                      what="scorecard")
    return card


INIT_KINDS = {
    "polygon": "the polygon's vertices (straight sides: a 4-corner file is a quadrilateral)",
    "points": "points on a smooth outline (a closed curve through them: periodic cubic "
              "interpolation by chord length)",
    "bspline": "control points of a closed uniform cubic B-spline",
}
#: Without a header or a flag, a file of fewer points than this is polygon vertices.
POLYGON_BELOW = 8
INIT_SAMPLES = 256


def _header_kind(path):
    """The kind a contour file names in a ``# kind: NAME`` comment line, or None."""
    for line in read_bounded(path, "the initial contour",
                             limits.MAX_TEXT_FILE_BYTES).decode("utf-8", "replace").splitlines():
        body = line.strip()
        if body.startswith("#") and body[1:].strip().lower().startswith("kind:"):
            return body[1:].strip()[5:].strip().lower()
    return None


def _outline(pts, kind, samples):
    """Dense samples (``samples`` + the vertices) of the closed outline of ``kind``."""
    if kind == "polygon":
        return resample_closed(pts, samples)
    if kind == "bspline":
        from vsreplay.replay.bspline import ClosedBSpline

        spline = ClosedBSpline(len(pts), samples)
        return spline.B @ pts
    from scipy.interpolate import CubicSpline

    closed = np.vstack([pts, pts[:1]])
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    curve = CubicSpline(t, closed, bc_type="periodic")
    return resample_closed(curve(np.linspace(0.0, t[-1], 8 * samples, endpoint=False)),
                           samples)


def read_init_contour(path, kind=None, samples=INIT_SAMPLES, size=None):
    """An initial contour file as users give it: one ``u v`` line (px) per point.

    Parameters
    ----------
    path : path
    kind : {"polygon", "points", "bspline"} or None
        How to read the points (:data:`INIT_KINDS`); None: the file's ``# kind: NAME``
        line, else "polygon" below :data:`POLYGON_BELOW` points and "points" from there.
    samples : int
        The outline is resampled to this many points evenly in arc length.
    size : (int, int), optional
        ``(width, height)`` of the frames: every point given, and the outline, must lie
        on them.

    Returns
    -------
    ndarray, shape (samples, 2), float64, px

    Raises
    ------
    InputError
        An unknown kind, fewer than 3 distinct points (4 control points for a B-spline),
        an outline without area or one that crosses itself.
    """
    path = Path(path)
    header = _header_kind(path)
    kind = kind or header
    if kind is not None and kind not in INIT_KINDS:
        raise InputError(f"{path}: contour kind {kind!r}: expected one of "
                         f"{', '.join(INIT_KINDS)}")
    records = numeric_lines(path, "the initial contour", 2, "u v")
    pts = np.asarray([v for _, v in records], dtype=np.float64).reshape(-1, 2)
    if size is not None:
        _check_in_image(pts, size, path, [n for n, _ in records])
    keep = np.ones(len(pts), bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)  # consecutive repeats
    pts = pts[keep]
    if len(pts) > 1 and np.all(pts[-1] == pts[0]):
        pts = pts[:-1]  # a closed list that repeats its first point
    distinct = len(np.unique(pts, axis=0))
    kind = kind or ("polygon" if len(pts) < POLYGON_BELOW else "points")
    need = 4 if kind == "bspline" else 3
    if distinct < need:
        raise InputError(f"{path}: expected at least {need} distinct contour points "
                         f"({kind}), found {distinct}")
    outline = _outline(pts, kind, samples)
    centred = pts - pts.mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[-1] <= 1e-9 * max(np.abs(centred).max(), 1):
        raise InputError(f"{path}: expected a contour enclosing an area (at least 1 px²), "
                         f"found collinear points")
    # (a polygon of thousands of vertices, a mask's outline, is checked on 2048 samples of
    # it: the exact test is quadratic in the vertices)
    crossing = self_intersections(outline if kind != "polygon" else
                                  pts if len(pts) <= 2048 else resample_closed(pts, 2048))
    if crossing:
        i, j = crossing[0]
        what = (f"sides {i + 1}-{i + 2} and {j + 1}-{(j + 1) % len(pts) + 1}"
                if kind == "polygon" and len(pts) <= 2048 else "the outline")
        raise InputError(f"{path}: the {kind} contour crosses itself ({what}); expected a "
                         f"simple closed outline")
    area = abs(signed_area(outline))
    if not area >= 1.0:
        raise InputError(f"{path}: expected a contour enclosing an area (at least 1 px²), "
                         f"found {area:.3g} px² (collinear points)")
    if size is not None and not np.all(_inside(outline, size)):
        raise InputError(f"{path}: the {kind} outline through the points leaves the "
                         f"{size[0]}x{size[1]} frames")
    return outline


def _inside(pts, size):
    w, h = size
    return (pts[:, 0] >= -0.5) & (pts[:, 0] < w - 0.5) & (pts[:, 1] >= -0.5) & \
        (pts[:, 1] < h - 0.5)


def _check_in_image(pts, size, path, lines):
    out = ~_inside(pts, size)
    if out.any():
        i = int(np.argmax(out))
        raise InputError(f"{path}:{lines[i]}: point ({pts[i, 0]:g}, {pts[i, 1]:g}) px is "
                         f"outside the {size[0]}x{size[1]} frames")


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
    rows, contours = run_tracker(session, folder, Protocol(skip=0, reinit=False),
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
    summary = summarize(df, fps, has_truth=folder.corners is not None)
    run = {"metric_spec_version": metrics.METRIC_SPEC_VERSION,
           "vsreplay_version": vsreplay.__version__,
           "tracker": tracker_document(entry, session),
           "dataset": {"path": str(Path(folder.path).resolve()), "scenario": Path(
               folder.path).resolve().name, "seed": None, "frames": len(folder), "fps": fps,
               "kind": "image folder", **_corner_file(folder)},
           "protocol": {"fail_px": None, "skip_frames": 0, "reinit": "none (no truth)"},
           "summary": {k: {"value": v, "unit": metrics.UNITS.get(k, "")}
                       for k, v in summary.items()},
           "occlusion_bins": [], "stage_timing_ms": stage_timing(df)}
    _write_run(Path(out_dir), run, df, contours, replace, [folder.path, *inputs])
    return run


def _corner_file(folder):
    """The corner file of an image folder (path and sha256), where it has one."""
    path = getattr(folder, "corners_path", None)
    if path is None:
        return {}
    return {"corners_file": str(Path(path).resolve()), "corners_sha256": sha256_file(path)}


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
    return score_dataset(ds, entry, out_dir, Protocol(skip=0, reinit=False),
                         replace=replace, inputs=[results_path])
