"""Units of work: pure functions of their inputs, their outputs named by a content hash.

A **render unit** is a resolved synth spec (with its seed): its dataset goes to
``UNITS/datasets/<key>``. A **score unit** is a render unit's key, a tracker and the
failure threshold: its run folder goes to ``UNITS/runs/<key>``. A **servo unit** is a
resolved servo spec (the sequence's scenario overrides, a law, a source): its servo run
goes to ``UNITS/servo/<key>``. A **domain unit** is a servo spec and a list of sampled
trials (initial poses, sampled fields): its trials table goes to ``UNITS/domain/<key>``.
A key is the first 20 hex digits of the sha256 of the canonical JSON of the unit's inputs
and of what decides the output's bytes (the vsreplay version, the dataset format and
metric spec versions, the versions of the packages that render). A unit writes its output atomically
(:mod:`vsreplay.outputs`), then, last, its digest beside it (``.KEY.digest.json``: the
sha256 of every file, and for a score unit its dataset's digest). A unit is reused only
when its digest matches every file now: a sweep killed half-way resumes where it stopped,
and a unit whose files changed (tampered, damaged, or its dataset recomputed with other
bytes) is deleted and recomputed, said so in its row. A worker killed mid-unit leaves no
digest, so nothing of it is reused.

:func:`run_sequence` is what a worker runs: one render unit and its score units, on
one machine (the dataset is read where it was written). It returns one result row per
tracker and never raises for a unit's failure: a failed unit is a row with its status and
message.
"""

import hashlib
import json
import os
import socket
import time
from pathlib import Path

#: Metrics of a servo trial copied into the sweep's servo result rows.
SERVO_METRICS = ("converged", "steps", "final_position_error_mm", "final_orientation_error_deg",
                 "path_length_ratio", "max_path_deviation_mm", "min_border_margin_px",
                 "peak_linear_speed_mm_s", "tracking_error_median_px")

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


def _tracker_key(entry):
    """What a score unit's key holds of its tracker: the name of a built-in without
    options (as keys always were), else its spec and identity."""
    if entry.origin == "built-in" and not entry.options:
        return entry.name
    return entry.keyed()


def tracker_plan(names, trackers_file=None):
    """Each tracker of a sweep resolved now (a bad name fails before any work), as data a
    worker anywhere rebuilds it from: ``{name: {"spec", "key", "trax", "app_dir"}}`` (a
    TraX tracker's definition travels in ``trax``; ``app_dir``: where ``module:Factory``
    is imported from)."""
    from vsreplay.replay import registry

    out = {}
    for name in names:
        entry = registry.resolve(name, trackers_file)
        out[name] = {"spec": entry.spec, "key": _tracker_key(entry),
                     "trax": entry.config if entry.name.startswith("trax:") else None,
                     "app_dir": str(Path.cwd())}
    return out


def source_tracker_inputs(source, trackers_file=None):
    """What a servo unit's key holds of a rendered source's tracker beyond its name (a
    plug-in's module hash, a TraX tracker's definition); {} for the other sources and the
    built-in trackers."""
    if not source.startswith("rendered:"):
        return {}
    from vsreplay.replay import registry

    entry = registry.resolve(source.split(":", 1)[1], trackers_file, check=False)
    key = _tracker_key(entry)
    return {} if isinstance(key, str) else {"tracker": {**key, "config": entry.config}}


def tracker_entry(job, name):
    """The registry entry of tracker ``name`` of a job, rebuilt on the worker."""
    from vsreplay.replay import registry

    plan = job["tracker_plan"][name]
    return registry.resolve(name, definitions={name.partition("?")[0]: plan["trax"]}
                            if plan["trax"] else None, app_dir=plan["app_dir"], check=False)


def _valid_run(path, dataset, tracker):
    from vsreplay.errors import VsreplayError
    from vsreplay.fileio import sha256_file
    from vsreplay.replay.runfolder import is_run_folder, read_run

    if not is_run_folder(path):
        return False
    try:
        run, _ = read_run(path)
    except VsreplayError:
        return False
    return isinstance(run.get("tracker"), dict) and run["tracker"].get("name") == tracker \
        and \
        run.get("dataset", {}).get("manifest_sha256") == sha256_file(
            Path(dataset) / "manifest.json")


#: How long a unit waits for another process still writing it (an interrupted run's
#: worker finishing), s; then it is a failed unit.
WAIT_FOR_WRITER_S = 3600


def _wait_for_writer(path):
    """Wait while another process writes the unit at ``path`` (its lock): then its output
    is there to reuse, or this unit computes it."""
    from vsreplay.errors import InputError
    from vsreplay.outputs import wait_unlocked

    if not wait_unlocked(path, WAIT_FOR_WRITER_S):
        raise InputError(f"{path}: still being written by another process after "
                         f"{WAIT_FOR_WRITER_S} s")


def worker_problem(planned, root):
    """Why this process cannot run a sweep's units, or None: other versions of vsreplay,
    Python or the packages that decide a unit's bytes than ``planned`` (:func:`versions`
    where the sweep was planned), or no sweep folder at ``root`` (``--out/units``, with the
    sweep's marker beside it: not on a shared file system)."""
    mine = versions()
    for part in ("packages", "dataset_format", "metric_spec"):
        a, b = mine.get(part), planned.get(part)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            k = next(k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k))
            return f"runs {k} {a.get(k)}; this sweep: {k} {b.get(k)}"
        return f"runs {part} {a}; this sweep: {part} {b}"
    if not (Path(root).is_dir() and (Path(root).parent / ".vsreplay-sweep").is_file()):
        return (f"does not see the sweep folder {Path(root).parent} (the --out folder must "
                f"be on a shared file system that every worker mounts at the same path)")
    return None


class WorkerRefused(RuntimeError):
    """This worker cannot run the unit (see :func:`worker_problem`)."""


def _reusable(path, inputs=None):
    """``(reuse?, status if computed, reason)`` of a unit's folder: reused only when its
    digest (written last by the unit) matches every file and ``inputs``; one that does not
    is deleted (its digest proves it is a unit's) and "recomputed", with the reason."""
    from vsreplay.outputs import digest_problem, remove_own

    if not Path(path).exists():
        return False, "computed", ""
    problem = digest_problem(path, inputs)
    if problem is None:
        return True, "reused", ""
    remove_own(path)
    return False, "recomputed", problem


def _render(job, root):
    """The dataset of a job's render unit: ``(path, status, seconds, reason)``, status
    "reused", "computed" or "recomputed" (its files had changed: ``reason``)."""
    from vsreplay.outputs import record_digest
    from vsreplay.synth.generate import generate
    from vsreplay.synth.spec import parse_spec

    path = Path(root) / "datasets" / job["render_key"]
    _wait_for_writer(path)
    reuse, status, reason = _reusable(path)
    if reuse:
        return path, status, 0.0, reason
    t0 = time.perf_counter()
    spec = parse_spec(job["spec"], source=f"sweep sequence {job['render_key']}")
    generate(spec, path, base_dir=job.get("base_dir"), force=path.exists(),
             allow_outside=job.get("allow_outside", False))
    record_digest(path)
    return path, status, time.perf_counter() - t0, reason


def _dataset_inputs(dataset):
    """What a score unit was made from: its dataset, by the sha256 of its digest."""
    from vsreplay.fileio import sha256_file
    from vsreplay.outputs import digest_path

    return {"dataset": sha256_file(digest_path(dataset))}


def _score(job, dataset, tracker, root):
    from vsreplay.dataset import open_dataset
    from vsreplay.outputs import record_digest
    from vsreplay.replay.runfolder import read_run
    from vsreplay.replay.runner import FailureProtocol
    from vsreplay.replay.scoring import score_dataset

    key = job["score_keys"][tracker]
    path = Path(root) / "runs" / key
    _wait_for_writer(path)
    inputs = _dataset_inputs(dataset)
    reuse, status, reason = _reusable(path, inputs)
    if reuse and _valid_run(path, dataset, job["tracker_plan"][tracker]["spec"]):
        return read_run(path)[0], "reused", 0.0, ""
    t0 = time.perf_counter()
    run = score_dataset(open_dataset(dataset), tracker_entry(job, tracker), path,
                        protocol=FailureProtocol(fail_px=job["fail_px"]), replace=path.exists())
    record_digest(path, inputs)
    return run, status, time.perf_counter() - t0, reason


def _row(job, tracker, status, run=None, message="", seconds=0.0):
    row = {"unit": "score", "sequence": job["render_key"], "seed": job["seed"],
           "tracker": tracker,
           **{f"axis:{k}": v for k, v in job["labels"].items()},
           "status": status, "message": message, "seconds": seconds,
           "run": None if run is None else job["score_keys"][tracker]}
    summary = {} if run is None else run.get("summary", {})
    for m in METRICS:
        v = summary.get(m, {}).get("value")
        row[m] = float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None
    return row


def _servo_row(job, trial, status, run=None, message="", seconds=0.0):
    row = {"unit": "servo", "sequence": job["render_key"], "seed": job["seed"],
           "law": trial["law"], **{f"axis:{k}": v for k, v in job["labels"].items()},
           "status": status, "message": message, "seconds": seconds,
           "run": None if run is None else trial["key"]}
    summary = {} if run is None else run.get("summary", {})
    for m in SERVO_METRICS:
        v = summary.get(m, {}).get("value")
        row[m] = float(v) if isinstance(v, int | float) else None
    row["stop_reason"] = None if run is None else run.get("stop_reason")
    return row


def failed_rows(job, message):
    """Every row of a job that could not run at all."""
    return [*(_row(job, t, "failed", message=message) for t in job["trackers"]),
            *(_servo_row(job, s, "failed", message=message) for s in job.get("servo", [])),
            *(r for u in job.get("domain", []) for r in _domain_rows(job, u, "failed",
                                                                     message=message))]


def _servo(job, trial, root):
    """A servo trial's run (reused when its folder holds the run of the same spec)."""
    from vsreplay.errors import VsreplayError
    from vsreplay.outputs import record_digest
    from vsreplay.servo.runs import is_servo_run, read_servo_run, run_to_folder
    from vsreplay.servo.spec import parse_servo_spec

    path = Path(root) / "servo" / trial["key"]
    _wait_for_writer(path)
    reuse, status, reason = _reusable(path)
    if reuse and is_servo_run(path):
        try:
            run, _ = read_servo_run(path)
            if run.get("spec") == trial["spec"]:
                return run, "reused", 0.0, ""
        except VsreplayError:
            pass
    t0 = time.perf_counter()
    spec = parse_servo_spec(trial["spec"], f"servo trial {trial['key']}")
    _, _, run = run_to_folder(spec, job["base_dir"], path, replace=path.exists())
    record_digest(path)
    return run, status, time.perf_counter() - t0, reason


#: Columns of a domain unit's trials.parquet (and of the sweep's domain results, after
#: the sequence, seed, law and axes), in order.
TRIAL_COLUMNS = ("sample", "outcome", "stop_reason", "steps", "time_to_converge_s",
                 "path_length_ratio", "peak_linear_speed_mm_s", "peak_angular_speed_deg_s",
                 "min_border_margin_px", "out_of_view_step", "out_of_view_feature",
                 "out_of_view_side", "min_joint_margin", "closest_joint",
                 "min_manipulability", "final_position_error_mm",
                 "final_orientation_error_deg", "tracking_error_median_px", "steps_lost",
                 "message")


def _trials_table(unit, base_dir):
    """Run a domain unit's trials: their table (:data:`TRIAL_COLUMNS`, one row a trial)."""
    import pandas as pd

    from vsreplay.servo.domain import TrialRunner
    from vsreplay.servo.spec import parse_servo_spec, pose_matrix
    from vsreplay.synth.spec import Pose

    runner = TrialRunner(parse_servo_spec(unit["spec"], f"domain unit {unit['key']}"),
                         Path(base_dir))
    trials = unit["trials"]
    rows = runner.run_many([pose_matrix(Pose(**t["initial"])) for t in trials],
                           [t["sample"] for t in trials], [t["set"] for t in trials])
    rows = [{"sample": t["sample"], **r} for t, r in zip(trials, rows, strict=True)]
    df = pd.DataFrame(rows, columns=list(TRIAL_COLUMNS))
    for col in ("out_of_view_step", "out_of_view_feature", "steps", "steps_lost"):
        df[col] = df[col].astype("Int64")
    return df


def _domain(job, unit, root):
    """A domain unit's trials table: ``(DataFrame, status, seconds, reason)``, reused when
    its digest matches every file and it holds every trial."""
    from vsreplay.errors import VsreplayError
    from vsreplay.fileio import read_parquet
    from vsreplay.outputs import AtomicDir, record_digest

    path = Path(root) / "domain" / unit["key"]
    _wait_for_writer(path)
    reuse, status, reason = _reusable(path)
    if reuse:
        try:
            df = read_parquet(path / "trials.parquet", "a domain unit's trials")
            if list(df["sample"]) == [t["sample"] for t in unit["trials"]]:
                return df, "reused", 0.0, ""
        except (VsreplayError, KeyError):
            pass
    t0 = time.perf_counter()
    df = _trials_table(unit, job["base_dir"])
    path.parent.mkdir(parents=True, exist_ok=True)
    with AtomicDir(path, replace=lambda p: True, what="domain unit") as out:
        df.to_parquet(out.tmp / "trials.parquet", index=False)
        (out.tmp / "unit.json").write_text(json.dumps(
            {"kind": "domain-unit", "key": unit["key"], "condition": unit["condition"],
             "spec": unit["spec"], "trials": unit["trials"]}, sort_keys=True, indent=1))
        out.commit()
    record_digest(path)
    # the rows as read back, whether computed or reused: the same bytes either way
    df = read_parquet(path / "trials.parquet", "a domain unit's trials")
    return df, status, time.perf_counter() - t0, reason


def _domain_rows(job, unit, status, df=None, message="", seconds=0.0):
    """One result row per trial of a domain unit (failed: every trial, its message)."""
    head = {"unit": "trial", "sequence": job["render_key"], "seed": job["seed"],
            "condition": unit["condition"], "law": unit["law"], "source": unit["source"],
            "domain_unit": unit["key"],
            **{f"axis:{k}": v for k, v in job["labels"].items()}, "status": status,
            "unit_message": message, "seconds": seconds}
    if df is None:
        return [{**head, "sample": t["sample"], **t["columns"], "outcome": "failed",
                 "message": message} for t in unit["trials"]]
    cols = {t["sample"]: t["columns"] for t in unit["trials"]}
    return [{**head, **{k: v for k, v in rec.items() if k != "sample"},
             "sample": rec["sample"], **cols[rec["sample"]]}
            for rec in df.to_dict("records")]


def prepare_worker(counter=None):
    """Per-process settings of a sweep worker: the software rasteriser on one thread (the
    workers, not llvmpipe, use the cores), OpenCV on one thread too, and with ``counter``
    (a shared ``multiprocessing.Value`` of the local pool) the process pinned to one core,
    round robin: a worker is one core, its generation's threads (planning, rendering, PNG
    encoding) share it instead of taking a core from the other workers."""
    os.environ["LP_NUM_THREADS"] = os.environ.get("VSREPLAY_WORKER_LP_THREADS", "1")
    if counter is not None and hasattr(os, "sched_setaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        with counter.get_lock():
            i = counter.value
            counter.value += 1
        os.sched_setaffinity(0, {cores[i % len(cores)]})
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
        One row per tracker (``unit`` "score") and per servo law (``unit`` "servo"): the
        sequence, seed, tracker or law, the axes' labels (``axis:NAME``), ``status``
        ("computed", "reused" or "failed"), ``message``, ``seconds`` (wall time of the
        unit, not part of the compared results) and the metrics of :data:`METRICS` or
        :data:`SERVO_METRICS`.
    """
    prepare_worker()
    if "versions" in job:  # a unit on a worker that cannot run it fails here, not later
        problem = worker_problem(job["versions"], root)
        if problem is not None:
            raise WorkerRefused(f"worker {socket.gethostname()} (pid {os.getpid()}) "
                                f"{problem}")
    errors = Exception  # one unit's failure (cv2.error, a KeyError, ...) is its row
    rows = []
    if job["trackers"]:
        try:
            dataset, render_status, render_s, render_reason = _render(job, root)
        except errors as e:
            msg = f"render: {str(e).splitlines()[0][:300]}"
            rows += [_row(job, t, "failed", message=msg) for t in job["trackers"]]
        else:
            render_note = "" if render_status != "recomputed" else \
                f"its dataset recomputed: {render_reason}"
            for tracker in job["trackers"]:
                try:
                    run, status, s, reason = _score(job, dataset, tracker, root)
                    note = "; ".join(x for x in (render_note, reason) if x)
                    rows.append(_row(job, tracker, "recomputed" if render_note else status,
                                     run, message=note, seconds=s + render_s))
                except errors as e:
                    rows.append(_row(job, tracker, "failed", message=f"score: {str(e)[:300]}"))
    for trial in job.get("servo", []):
        try:
            run, status, s, reason = _servo(job, trial, root)
            rows.append(_servo_row(job, trial, status, run, message=reason, seconds=s))
        except errors as e:
            rows.append(_servo_row(job, trial, "failed", message=f"servo: {str(e)[:300]}"))
    for unit in job.get("domain", []):
        try:
            df, status, s, reason = _domain(job, unit, root)
            rows += _domain_rows(job, unit, status, df, message=reason, seconds=s)
        except errors as e:
            rows += _domain_rows(job, unit, "failed", message=f"domain: {str(e)[:300]}")
    return rows


def verify_job(job, root):
    """Check a job's units against their digests without computing anything: ``[(kind,
    key, problem or None)]`` ("missing" for a unit not made)."""
    from vsreplay.outputs import digest_problem

    out = []
    if job["trackers"]:
        dataset = Path(root) / "datasets" / job["render_key"]
        out.append(("render", job["render_key"], digest_problem(dataset) if dataset.exists()
                    else "missing"))
        for tracker in job["trackers"]:
            key = job["score_keys"][tracker]
            path = Path(root) / "runs" / key
            if not path.exists() or not dataset.exists():
                out.append(("score", key, "missing"))
                continue
            from vsreplay.outputs import digest_path

            inputs = _dataset_inputs(dataset) if digest_path(dataset).is_file() else None
            out.append(("score", key, digest_problem(path, inputs)))
    for trial in job.get("servo", []):
        path = Path(root) / "servo" / trial["key"]
        out.append(("servo", trial["key"], digest_problem(path) if path.exists()
                    else "missing"))
    for unit in job.get("domain", []):
        path = Path(root) / "domain" / unit["key"]
        out.append(("domain", unit["key"], digest_problem(path) if path.exists()
                    else "missing"))
    return out
