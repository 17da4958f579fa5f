"""Run folders: the run.json document, writing and checking a run folder, the scorecard.

A run folder (one tracker on one dataset)::

    run.json        metric spec version, tracker and its configuration, dataset
                    (path, scenario, seed, manifest sha256), protocol, summary (value and
                    unit of every metric), error by occlusion bin, timing by stage
    frames.parquet  one row per frame (see :func:`~vsreplay.replay.evaluation.frame_table`)
    contours.npy    (T, N, 2) float64 px: the tracked contour (NaN where none)
"""

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

import vsreplay
from vsreplay.errors import InputError
from vsreplay.fileio import folder_kind, read_document, read_parquet, sha256_file
from vsreplay.outputs import (
    AtomicDir,
    check_destination,
    json_text,
    replace_if,
    write_file_atomic,
)
from vsreplay.replay import metrics
from vsreplay.replay.evaluation import _col, stage_timing, summarize


def tracker_document(entry, session):
    """The ``tracker`` part of run.json: name, where it came from, what it reports, and its
    configuration (that of the first tracker the session made)."""
    return {"name": entry.spec, "origin": entry.origin,
            "capabilities": entry.capabilities.summary(), "config": session.config()}


def run_document(df, fps, tracker, dataset, protocol, *, has_truth=True, by_occlusion=True):
    """The content of run.json: the one builder of the run of a dataset and of an image
    folder.

    Parameters
    ----------
    df : DataFrame
        The per-frame table (:func:`~vsreplay.replay.evaluation.frame_table`, or that of
        an image folder).
    fps : float
        The frame rate (Hz) the summary's real-time metrics are counted at.
    tracker : dict
        The ``tracker`` part (:func:`tracker_document`).
    dataset, protocol : dict
        The ``dataset`` and ``protocol`` parts: :func:`dataset_part` and
        :func:`protocol_part`, or :func:`image_folder_part` and
        :func:`no_truth_protocol_part`.
    has_truth : bool
        False for a recording without a corner file: the summary's metrics that need the
        truth are None (see :func:`~vsreplay.replay.evaluation.summarize`).
    by_occlusion : bool
        False for a recording (no occluded fractions): ``occlusion_bins`` is empty.

    Returns
    -------
    dict
        metric_spec_version, vsreplay_version, tracker, dataset, protocol, summary (value
        and unit of every metric), occlusion_bins, stage_timing_ms, in this order.
    """
    summary = summarize(df, fps, has_truth=has_truth)
    return {
        "metric_spec_version": metrics.METRIC_SPEC_VERSION,
        "vsreplay_version": vsreplay.__version__,
        "tracker": tracker,
        "dataset": dataset,
        "protocol": protocol,
        "summary": {k: {"value": v, "unit": metrics.UNITS.get(k, "")} for k, v in summary.items()},
        "occlusion_bins": _occlusion_bins(df) if by_occlusion else [],
        "stage_timing_ms": stage_timing(df),
    }


def _occlusion_bins(df):
    """Error and failure rate by occluded fraction, over the frames scored or failed."""
    judged = df[df["scored"] | df["failure"]]
    return metrics.binned_by_occlusion(_col(judged, "contour_error_px"),
                                       _col(judged, "occluded_fraction"),
                                       judged["failure"].to_numpy())


def dataset_part(ds):
    """The ``dataset`` part of run.json for a dataset: path, scenario, seed, frames, fps and
    the manifest's sha256."""
    return {"path": str(Path(ds.path).resolve()), "scenario": ds.manifest["scenario"],
            "seed": ds.manifest["seed"], "frames": ds.n_frames, "fps": ds.fps,
            "manifest_sha256": sha256_file(Path(ds.path) / "manifest.json")}


def protocol_part(protocol):
    """The ``protocol`` part of run.json for a dataset: the failure threshold, the frames
    skipped after a failure and how a tracker starts again."""
    return {"fail_px": protocol.fail_px, "skip_frames": protocol.skip,
            "reinit": "true contour of the frame after the skip" if protocol.reinit
            else "none (results imported as they were made)"}


def image_folder_part(folder, fps):
    """The ``dataset`` part of run.json for an image folder (a recording): its folder's name
    as the scenario, no seed, and its corner file where it has one."""
    path = Path(folder.path).resolve()
    return {"path": str(path), "scenario": path.name, "seed": None, "frames": len(folder),
            "fps": fps, "kind": "image folder", **_corner_file(folder)}


def no_truth_protocol_part():
    """The ``protocol`` part of run.json for an image folder: no failure check, no
    re-initialisation."""
    return {"fail_px": None, "skip_frames": 0, "reinit": "none (no truth)"}


def _corner_file(folder):
    """The corner file of an image folder (path and sha256), where it has one."""
    path = getattr(folder, "corners_path", None)
    if path is None:
        return {}
    return {"corners_file": str(Path(path).resolve()), "corners_sha256": sha256_file(path)}


def is_run_folder(path):
    """Whether ``path`` is a vsreplay run folder (``run.json`` with a metric spec version
    beside ``frames.parquet``)."""
    return folder_kind(path) == "replay run"


def _replaceable_run(replace):
    return replace_if(replace, is_run_folder, "vsreplay run folder")


_RUN_EXISTS = "use --force to replace it, or another --out"


def check_run_destination(out_dir, inputs=(), replace=False):
    """Raise InputError now if a run could not be written to ``out_dir`` later (inside an
    input, an existing folder without ``replace``, a folder that is not a run)."""
    check_destination(out_dir, inputs, "run folder")
    if os.path.lexists(out_dir) and not _replaceable_run(replace)(out_dir):
        raise InputError(f"run folder {out_dir}: already exists; {_RUN_EXISTS}")


def run_folder(out_dir, replace, inputs):
    """The AtomicDir of a run folder (locked from here until the run is written)."""
    return AtomicDir(out_dir, inputs=inputs, replace=_replaceable_run(replace),
                     what="run folder", exists_hint=_RUN_EXISTS)


def finish_run(out, run, df, before_commit=None):
    """Write ``frames.parquet`` and ``run.json`` into the open run folder ``out`` (its
    ``contours.npy`` written already), call ``before_commit(folder)``, and move it into
    place."""
    df.to_parquet(out.tmp / "frames.parquet", index=False)
    (out.tmp / "run.json").write_text(json_text(run))
    if before_commit is not None:
        before_commit(out.tmp)
    out.commit()


def write_run(out_dir, run, df, contours, replace=False, inputs=()):
    """Write a whole run folder at ``out_dir`` atomically (contours held in memory)."""
    with run_folder(out_dir, replace, inputs) as out:
        np.save(out.tmp / "contours.npy", contours, allow_pickle=False)
        finish_run(out, run, df)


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
TEXT_COLUMNS = ("event", "status", "error_raised", "lost_reason")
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
