"""Units of work: pure functions of their inputs, their outputs named by a content hash.

A **render unit** is a resolved synth spec (with its seed): its dataset goes to
``UNITS/datasets/<key>``. A **score unit** is a render unit's key, a tracker and the
failure threshold: its run folder goes to ``UNITS/runs/<key>``. A key is the first 20 hex
digits of the sha256 of the canonical JSON of the unit's inputs and of what decides the
output's bytes (the vsreplay version, the dataset format and metric spec versions, the
versions of the packages that render). A unit whose folder exists and holds a valid
output (a dataset that validates; a run of the right tracker on that very dataset, by its
manifest's sha256) is reused, not recomputed: a sweep killed half-way resumes where it
stopped. Outputs are written atomically (:mod:`vsreplay.outputs`), so a worker killed
mid-unit leaves nothing that validates.

:func:`run_sequence` is what a worker runs: one render unit and its score units, on
one machine (the dataset is read where it was written). It returns one result row per
tracker and never raises for a unit's failure: a failed unit is a row with its status and
message.
"""

import hashlib
import json
import os
import time
from pathlib import Path

#: Metrics of a score run copied into the sweep's result rows (run.json summary names).
METRICS = ("contour_error_mean_px", "contour_error_median_px", "corner_rms_mean_px",
           "precision_at_2px", "precision_at_5px", "failures", "failures_per_100_frames",
           "frames", "scored_frames", "thetau_error_mean_deg")


def _canonical(obj):
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def versions():
    """What decides a unit's output bytes besides its inputs."""
    from vsreplay.dataset.format import FORMAT_VERSION
    from vsreplay.replay.metrics import METRIC_SPEC_VERSION
    from vsreplay.synth.generate import generator_packages

    return {"packages": generator_packages(), "dataset_format": FORMAT_VERSION,
            "metric_spec": METRIC_SPEC_VERSION}


def unit_key(kind, inputs, version_info):
    """The content hash naming a unit's output folder (20 hex digits)."""
    text = _canonical({"kind": kind, "inputs": inputs, "versions": version_info})
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def render_key(spec_data, version_info):
    return unit_key("render", spec_data, version_info)


def score_key(render, tracker, fail_px, version_info):
    return unit_key("score", {"dataset": render, "tracker": tracker, "fail_px": fail_px},
                    version_info)


def _valid_dataset(path):
    from vsreplay.dataset import is_dataset, open_dataset, validate_dataset
    from vsreplay.errors import VsreplayError

    if not is_dataset(path):
        return False
    try:
        validate_dataset(open_dataset(path))
    except VsreplayError:
        return False
    return True


def _valid_run(path, dataset, tracker):
    from vsreplay.errors import VsreplayError
    from vsreplay.fileio import sha256_file
    from vsreplay.replay.scoring import is_run_folder, read_run

    if not is_run_folder(path):
        return False
    try:
        run, _ = read_run(path)
    except VsreplayError:
        return False
    return run.get("tracker", {}).get("name") == tracker and \
        run.get("dataset", {}).get("manifest_sha256") == sha256_file(
            Path(dataset) / "manifest.json")


def _render(job, root):
    """The dataset of a job's render unit: ``(path, "reused" | "computed", seconds)``."""
    from vsreplay.synth.generate import generate
    from vsreplay.synth.spec import parse_spec

    path = Path(root) / "datasets" / job["render_key"]
    if _valid_dataset(path):
        return path, "reused", 0.0
    t0 = time.perf_counter()
    spec = parse_spec(job["spec"], source=f"sweep sequence {job['render_key']}")
    generate(spec, path, base_dir=job.get("base_dir"), force=path.exists())
    return path, "computed", time.perf_counter() - t0


def _score(job, dataset, tracker, root):
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.runner import Protocol
    from vsreplay.replay.scoring import read_run, score_dataset

    key = job["score_keys"][tracker]
    path = Path(root) / "runs" / key
    if _valid_run(path, dataset, tracker):
        return read_run(path)[0], "reused", 0.0
    t0 = time.perf_counter()
    run = score_dataset(open_dataset(dataset), tracker, path,
                        protocol=Protocol(fail_px=job["fail_px"]), replace=path.exists())
    return run, "computed", time.perf_counter() - t0


def _row(job, tracker, status, run=None, message="", seconds=0.0):
    row = {"sequence": job["render_key"], "seed": job["seed"], "tracker": tracker,
           **{f"axis:{k}": v for k, v in job["labels"].items()},
           "status": status, "message": message, "seconds": seconds,
           "run": None if run is None else job["score_keys"][tracker]}
    summary = {} if run is None else run.get("summary", {})
    for m in METRICS:
        v = summary.get(m, {}).get("value")
        row[m] = float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None
    return row


def prepare_worker():
    """Per-process settings of a sweep worker: the software rasteriser on one thread (the
    workers, not llvmpipe, use the cores), and OpenCV on one thread too."""
    os.environ["LP_NUM_THREADS"] = os.environ.get("VSREPLAY_WORKER_LP_THREADS", "1")
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover
        pass


def run_sequence(job, root):
    """Run one sequence (its render unit, then its score units) and return its result rows.

    Parameters
    ----------
    job : dict
        From :func:`vsreplay.sweeps.plan.plan_sweep`: ``spec`` (resolved synth spec data),
        ``base_dir``, ``render_key``, ``score_keys`` (tracker -> key), ``trackers``,
        ``labels`` (axis name -> label), ``seed``, ``fail_px``.
    root : str or Path
        The sweep's units folder (shared by every worker).

    Returns
    -------
    list of dict
        One row per tracker: the sequence, seed, tracker, the axes' labels (``axis:NAME``),
        ``status`` ("computed", "reused" or "failed"), ``message``, ``seconds`` (wall time
        of the unit, not part of the compared results) and the metrics of :data:`METRICS`.
    """
    from vsreplay.errors import VsreplayError

    prepare_worker()
    try:
        dataset, _, render_s = _render(job, root)
    except (VsreplayError, OSError, RuntimeError, ValueError) as e:
        msg = f"render: {str(e).splitlines()[0][:300]}"
        return [_row(job, t, "failed", message=msg) for t in job["trackers"]]
    rows = []
    for tracker in job["trackers"]:
        try:
            run, status, s = _score(job, dataset, tracker, root)
            rows.append(_row(job, tracker, status, run, seconds=s + render_s))
        except (VsreplayError, OSError, RuntimeError, ValueError) as e:
            rows.append(_row(job, tracker, "failed", message=f"score: {str(e)[:300]}"))
    return rows
