"""Plan a sweep, run its sequences on a local process pool or a Dask cluster, collect.

A sweep folder::

    .vsreplay-sweep   marker: the spec's hash (a folder of another sweep is refused)
    units/datasets/<key>/, units/runs/<key>/
                      the units' outputs, named by content hash (see units.py)
    results.parquet   one row per (sequence, tracker): sequence key, seed, tracker, the
                      axes' labels (axis:NAME), the headline metrics; sorted, no timings:
                      byte-identical whichever workers ran the units
    units.parquet     per row: status (computed / reused / failed), message, seconds
    sweep.json        kind "sweep", the resolved spec, versions, counts, the statistics
                      (written last: a sweep folder without it is incomplete)

Local workers are processes started fresh (``spawn``: an EGL context does not survive
``fork``), each with its own renderer on one llvmpipe thread. With ``scheduler``, the
sequences go to a Dask ``distributed`` scheduler; its workers need the project installed
and the sweep folder on a shared file system (the units write there).
"""

import hashlib
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from vsreplay.errors import InputError
from vsreplay.outputs import atomic_file, check_destination, json_text, write_file_atomic
from vsreplay.sweeps import units
from vsreplay.sweeps.sampling import draw, initial_pose, pose_offsets, trial_draws
from vsreplay.sweeps.spec import combinations, conditions, sequence_spec

MARKER = ".vsreplay-sweep"
SCHEDULER_TIMEOUT_S = 10
#: Cost model of the dry run, one core's time as a sweep worker spends it (llvmpipe on one
#: thread, PNG encoding, truth), fitted on this project's machines: ms per generated
#: frame = RENDER_MS_FIXED + RENDER_MS_PER_MPIX x megapixels (occlusion-sweep at 320x240:
#: 60 + 600 x 0.077); ms per tracked frame per tracker.
RENDER_MS_FIXED = 60.0
RENDER_MS_PER_MPIX = 600.0
TRACK_MS = {"seed": 3.0, "ecc": 15.0, "klt": 4.0, "orb": 12.0, "sift": 40.0}
#: One sampled servo trial's cost by its source's kind, s of one core (a few hundred steps
#: of the twin on point features; a rendered step renders and tracks a frame), and the
#: factor of the laws on a planar outline (fitted on the domains of datasets/sweeps).
TRIAL_S = {"truth": 0.1, "noise": 0.2, "replay": 0.2, "rendered": 30.0}
OUTLINE_LAWS_FACTOR = {"hybrid": 10.0, "2half-d": 10.0, "moments": 10.0}


def spec_hash(spec):
    return hashlib.sha256(json.dumps(spec.resolved(), sort_keys=True).encode()).hexdigest()[:20]


def plan_sweep(spec, base_dir, allow_outside=False):
    """The jobs of a sweep: one dict per sequence (see :func:`units.run_sequence`).

    Raises
    ------
    SpecError, InputError
        An axis path or value the spec does not accept, an empty plan, an unknown tracker.
    """
    from vsreplay.servo.runs import prepare
    from vsreplay.servo.spec import parse_servo_spec
    from vsreplay.sweeps.spec import servo_spec_data, trackers_file

    tfile = trackers_file(spec, base_dir)
    trackers = units.tracker_plan(spec.trackers, tfile)
    info = units.versions()
    draws = None if spec.samples is None else draw(spec.sample, spec.samples, spec.sample_seed)
    jobs = []
    for labels, values, seed in combinations(spec):
        synth, path = sequence_spec(spec, base_dir, values, seed)
        data = synth.resolved()
        files = _file_inputs(synth, path, allow_outside)
        rkey = units.render_key({"spec": data, "files": files} if files else data, info)
        servo, domain = [], []
        for label, law, source in conditions(spec):
            sdata = servo_spec_data(spec, path, values, seed, law, tfile, source)
            sspec = parse_servo_spec(sdata, f"sweep '{spec.name}', {label}")
            # a law that does not fit, a robot out of reach
            scene = prepare(sspec, path.parent)[0]
            # the key holds what the servo spec only names: the sequence's scenario content
            # and, for a replay: source, the replay run's content
            inputs = {"servo": sspec.resolved(), "synth": data, "files": files,
                      "replay": _replay_inputs(sspec.source),
                      **units.source_tracker_inputs(sspec.source, tfile)}
            if draws is None:
                servo.append({"law": law, "spec": sspec.resolved(),
                              "key": units.unit_key("servo", inputs, info)})
            else:
                domain += _domain_units(spec, label, sspec, scene, draws, inputs, info)
        job = {"spec": data, "base_dir": str(path.parent), "render_key": rkey,
               "score_keys": {t: units.score_key(rkey, trackers[t]["key"], spec.fail_px, info)
                              for t in spec.trackers},
               "trackers": list(spec.trackers), "tracker_plan": trackers,
               "labels": labels, "seed": int(seed),
               "fail_px": spec.fail_px, "frames": synth.frames, "servo": servo,
               "domain": [], "job_key": rkey,
               "allow_outside": bool(allow_outside), "versions": info,
               "pixels": synth.camera.width * synth.camera.height}
        if rkey in {j["render_key"] for j in jobs}:
            raise InputError(f"sweep '{spec.name}': two combinations give the same sequence "
                             f"(an axis whose values do not change the spec?)")
        jobs.append(job)
        # a sampled sweep's units are jobs of their own: the workers share them out
        jobs += [{**job, "servo": [], "trackers": [], "score_keys": {}, "frames": 0,
                  "domain": [u], "job_key": u["key"]} for u in domain]
    return [j for j in jobs if j["trackers"] or j["servo"] or j["domain"]]


def _domain_units(spec, condition, sspec, scene, draws, inputs, info):
    """The domain units of one condition (a law on a source) on one combination: its trials
    from the sampled initial
    poses, ``trials_per_unit`` a unit (each trial: its index, initial pose as ``t_m`` and
    ``thetau_deg``, sampled fields and recorded draws)."""
    from vsreplay.geometry import se3

    centroid = scene.target_centroid
    trials = []
    for i in range(spec.samples):
        picks, paths, columns = trial_draws(draws, i)
        T = initial_pose(scene.desired_cam2world, centroid, picks)
        angle, distance = pose_offsets(T, scene.desired_cam2world, centroid)
        thetau = se3.thetau(T[:3, :3])
        trials.append({"sample": i, "initial": {"t_m": T[:3, 3].tolist(),
                                                "thetau_deg": np.rad2deg(thetau).tolist()},
                       "set": paths, "columns": {**columns, "initial_rotation_deg": angle,
                                                 "initial_distance_m": distance}})
    out, n = [], spec.trials_per_unit
    for start in range(0, len(trials), n):
        part = trials[start:start + n]
        key = units.unit_key("domain", {**inputs, "trials": [
            {k: t[k] for k in ("sample", "initial", "set")} for t in part]}, info)
        out.append({"condition": condition, "law": sspec.law, "source": sspec.source,
                    "spec": sspec.resolved(), "key": key, "trials": part})
    return out


def _file_inputs(synth, path, allow_outside=False):
    """sha256 of the files a sequence's spec reads besides itself (a TUM trajectory: beside
    the spec, as generate reads it, unless ``allow_outside``)."""
    from vsreplay.fileio import read_bounded, sha256_bytes
    from vsreplay.synth.session import spec_file

    tr = synth.trajectory
    if getattr(tr, "path", None):
        p = spec_file(tr.path, path.parent, allow_outside, "trajectory.path")
        return {"trajectory.path": sha256_bytes(read_bounded(p, "TUM trajectory"))}
    return {}


def _replay_inputs(source):
    """sha256 of a replay: source's run.json and frames.parquet (None for other sources)."""
    from vsreplay.fileio import sha256_file

    if not source.startswith("replay:"):
        return None
    run = Path(source.split(":", 1)[1])
    return {f: sha256_file(run / f) for f in ("run.json", "frames.parquet")
            if (run / f).is_file()}


def estimate(jobs):
    """The dry run's figures: sequences, units, frames, estimated CPU seconds."""
    rendered = [j for j in jobs if j["trackers"]]
    frames = sum(j["frames"] for j in rendered)
    render_s = sum(j["frames"] * (RENDER_MS_FIXED + j["pixels"] / 1e6 * RENDER_MS_PER_MPIX)
                   for j in rendered) / 1e3
    track_s = sum(j["frames"] * TRACK_MS.get(t, 10.0) for j in jobs
                  for t in j["trackers"]) / 1e3
    return {"sequences": len({j["render_key"] for j in jobs}), "render_units": len(rendered),
            "score_units": sum(len(j["trackers"]) for j in jobs),
            "servo_units": sum(len(j["servo"]) for j in jobs),
            "domain_units": sum(len(j.get("domain", [])) for j in jobs),
            "trials": sum(len(u["trials"]) for j in jobs for u in j.get("domain", [])),
            "frames": frames,
            "estimated_render_s": render_s, "estimated_track_s": track_s,
            "estimated_servo_s": sum(len(u["trials"]) * _trial_s(u) for j in jobs
                                     for u in j.get("domain", []))}


def _trial_s(unit):
    """The cost model's seconds of one trial of a domain unit."""
    kind = unit["source"].split(":")[0]
    factor = 1.0 if kind == "rendered" else OUTLINE_LAWS_FACTOR.get(unit["law"], 1.0)
    return TRIAL_S.get(kind, 1.0) * factor


def check_sweep_destination(out_dir, spec, inputs=()):
    """Refuse ``out_dir`` when it is an input, inside one or inside another vsreplay output,
    or an existing folder that is not this sweep's (by its marker)."""
    check_destination(out_dir, inputs, "sweep folder")
    out = Path(out_dir)
    if out.exists():
        marker = out / MARKER
        if not out.is_dir():
            raise InputError(f"sweep folder {out}: exists and is not a folder")
        if marker.is_file():
            if marker.read_text().strip() != spec_hash(spec):
                raise InputError(f"sweep folder {out}: holds another sweep (its spec differs); "
                                 f"choose another --out")
        elif any(out.iterdir()):
            raise InputError(f"sweep folder {out}: exists, is not empty and is not a vsreplay "
                             f"sweep folder; choose another --out")


# --------------------------------------------------------------------------- executors


def _local(jobs, root, workers, done):
    """Run jobs on ``workers`` fresh processes; a pool broken by a killed worker is
    rebuilt and its unfinished jobs run again (once)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pending, attempts = list(jobs), 0
    ctx = mp.get_context("spawn")
    while pending and attempts < 2:
        attempts += 1
        failed = []
        counter = ctx.Value("i", 0)
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=units.prepare_worker,
                                 initargs=(counter,)) as pool:
            futs = {pool.submit(units.run_sequence, j, str(root)): j for j in pending}
            for fut in as_completed(futs):
                try:
                    done(futs[fut], fut.result())
                except BrokenProcessPool:
                    failed.append(futs[fut])
        pending = failed
    for job in pending:
        done(job, units.failed_rows(job, "worker died twice"))


#: The largest first message a Dask scheduler's handshake may be, bytes (it is ~60).
_HANDSHAKE_MAX = 1 << 16


def _recv_exactly(sock, n):
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            break
        data += chunk
    return data


def probe_scheduler(address, timeout_s=SCHEDULER_TIMEOUT_S):
    """InputError unless ``tcp://host:port`` answers as a Dask scheduler does: on accepting a
    connection it sends its handshake at once (an 8-byte little-endian length, then frames
    holding ``compression`` and ``pickle-protocol``). Checked with a plain socket before a
    Client reads anything: a Client reads another server's first bytes (an HTTP or SSH
    banner) as frame lengths and tries to allocate exabytes, or waits forever on a server
    that says nothing. Other schemes (``tls://``) are left to the Client."""
    import socket
    import struct

    scheme, sep, rest = address.partition("://")
    if (scheme if sep else "tcp") != "tcp":
        return
    host, _, port = (rest if sep else address).rpartition(":")
    try:
        port = int(port)
    except ValueError:
        raise InputError(f"--scheduler {address}: expected tcp://HOST:PORT") from None
    host = host.strip("[]") or "127.0.0.1"
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(min(timeout_s, 3.0))
            head = _recv_exactly(sock, 8)
            size = struct.unpack("<Q", head)[0] if len(head) == 8 else None
            body = _recv_exactly(sock, size) if size and size <= _HANDSHAKE_MAX else b""
    except TimeoutError:
        raise InputError(f"--scheduler {address}: sent no Dask handshake within "
                         f"{min(timeout_s, 3.0):g} s of connecting: not a Dask scheduler "
                         f"(an HTTP server?)") from None
    except OSError as e:
        raise InputError(f"--scheduler {address}: cannot connect: {e.strerror or e}") from None
    if b"pickle-protocol" not in body and b"compression" not in body:
        raise InputError(f"--scheduler {address}: answered {head[:16]!r}..., not a Dask "
                         f"scheduler's handshake")


def connect(address, timeout_s=SCHEDULER_TIMEOUT_S):
    """A Dask ``distributed.Client`` of the scheduler at ``address``; InputError when it is
    not a Dask scheduler or does not answer within ``timeout_s``."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover
        raise InputError("--scheduler: Dask distributed is not installed") from None
    probe_scheduler(address, timeout_s)
    try:
        return Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError(f"--scheduler {address}: no answer within {timeout_s} s "
                         f"({type(e).__name__}: {str(e).splitlines()[0][:160]})") from None


def cluster_workers(client, versions=None, root=None):
    """The scheduler's workers: ``[(name, address, problem or None)]``, each asked (with
    ``versions`` and ``root``) whether it can run the sweep's units (see
    :func:`units.worker_problem`); a worker that cannot even import vsreplay says so."""
    info = client.scheduler_info()["workers"]
    problems = {}
    if versions is not None:
        try:
            problems = client.run(units.worker_problem, versions, str(root), on_error="return")
        except Exception as e:  # the call itself failed: on every worker
            problems = {a: f"cannot run vsreplay: {type(e).__name__}: {e}" for a in info}
    out = []
    for address, w in sorted(info.items(), key=lambda kv: str(kv[1].get("name"))):
        p = problems.get(address)
        if isinstance(p, BaseException):
            p = f"cannot run vsreplay ({type(p).__name__}: {str(p)[:120]})"
        out.append((str(w.get("name", address)), address, p))
    return out


def _check_workers(client, jobs, root):
    """InputError naming every worker that cannot run the sweep (other versions, no shared
    sweep folder), before any unit is sent."""
    if not jobs:
        return
    workers = cluster_workers(client, jobs[0]["versions"], root)
    if not workers:
        raise InputError("--scheduler: the scheduler has no workers; start some (dask "
                         "worker ADDRESS) and run the sweep again")
    bad = [f"worker {name} ({address}) {p}" for name, address, p in workers if p]
    if bad:
        raise InputError("--scheduler: " + "; ".join(bad))


def _dask(jobs, root, client, done):
    from distributed import as_completed

    _check_workers(client, jobs, root)
    futs = {client.submit(units.run_sequence, j, str(root), pure=False, retries=1,
                          key=f"vsreplay-job-{j['job_key']}"): j for j in jobs}
    # (the loop of this client: as_completed looks for a default client otherwise, and a
    # client of the command line is not the default one)
    for fut in as_completed(list(futs), loop=client.loop):
        job = futs[fut]
        try:
            done(job, fut.result())
        except Exception as e:  # a worker lost twice, or an error outside the unit
            done(job, units.failed_rows(job, f"{type(e).__name__}: {str(e)[:200]}"))


# --------------------------------------------------------------------------- the sweep


def run_sweep(spec, base_dir, out_dir, *, workers=1, scheduler=None, progress=None,
              inputs=(), allow_outside=False):
    """Run a sweep into ``out_dir`` (resuming it) and write its results.

    Parameters
    ----------
    spec : SweepSpec
    base_dir : Path
        The sweep spec's folder.
    out_dir : Path
    workers : int
        Local worker processes (ignored with ``scheduler``).
    scheduler : str or None
        A Dask scheduler address (``tcp://host:port``), or a ``distributed.Client``.
    progress : callable, optional
        Called with the rows of each finished sequence.
    inputs : iterable of Path
        Files read (the sweep spec).
    allow_outside : bool
        Let the sequences' specs read files outside their folders.

    Returns
    -------
    dict
        The content of ``sweep.json``.
    """
    from vsreplay.outputs import DestinationLock

    jobs = plan_sweep(spec, base_dir, allow_outside)
    check_sweep_destination(out_dir, spec, inputs)
    # one sweep at a time in a folder: a second one fails now (its units would find this
    # one's locked and fail, and its results replace these)
    with DestinationLock(out_dir, "sweep folder"):
        return _run_locked(spec, base_dir, Path(out_dir), jobs, workers, scheduler, progress)


def _run_locked(spec, base_dir, out, jobs, workers, scheduler, progress):
    client = None
    if scheduler is not None:
        client = connect(scheduler) if isinstance(scheduler, str) else scheduler
    (out / "units").mkdir(parents=True, exist_ok=True)
    (out / MARKER).write_text(spec_hash(spec) + "\n")
    rows = []

    def done(job, job_rows):
        rows.extend(job_rows)
        if progress is not None:
            progress(job_rows)

    t0 = time.perf_counter()
    try:
        if client is not None:
            _dask(jobs, out / "units", client, done)
        else:
            _local(jobs, out / "units", workers, done)
    finally:
        if client is not None and isinstance(scheduler, str):
            client.close()
    return write_results(out, spec, jobs, rows, time.perf_counter() - t0,
                         executor="dask" if client is not None else f"local:{workers}")


def verify_sweep(spec, base_dir, out_dir, allow_outside=False):
    """Check every unit of a sweep folder against its digest, computing nothing:
    ``[(kind, key, problem or None)]`` (see :func:`units.verify_job`)."""
    jobs = plan_sweep(spec, base_dir, allow_outside)
    check_sweep_destination(out_dir, spec)
    root = Path(out_dir) / "units"
    return [item for job in jobs for item in units.verify_job(job, root)]


RESULT_COLUMNS = ("sequence", "seed", "tracker")


def results_frame(rows, by="tracker"):
    """A results table (sorted by sequence and ``by``; no status or timing columns)."""
    df = pd.DataFrame(rows)
    drop = ["status", "message", "seconds", "unit"]
    df = df.drop(columns=[c for c in drop if c in df.columns])
    if df.empty:
        return df
    return df.sort_values(["sequence", by], kind="stable").reset_index(drop=True)


def domain_frame(trials):
    """The domain results: one row per trial (sequence, seed, law, sample, the axes, the
    draws, the outcome and figures), sorted by sequence, law and sample; no unit status
    or timing."""
    df = pd.DataFrame(trials)
    df = df.drop(columns=[c for c in ("status", "unit_message", "seconds", "unit",
                                      "domain_unit") if c in df.columns])
    first = ["sequence", "seed", "condition", "law", "source", "sample"]
    first += [c for c in df.columns if c.startswith(("axis:", "sample:", "initial_"))]
    df = df[first + [c for c in df.columns if c not in first]]
    return df.sort_values(["sequence", "condition", "sample"], kind="stable").reset_index(
        drop=True)


def _domain_unit_rows(trials):
    """One units.parquet row per domain unit (its trials share its status and time)."""
    seen, out = set(), []
    for r in trials:
        if r["domain_unit"] in seen:
            continue
        seen.add(r["domain_unit"])
        out.append({"unit": "domain", "sequence": r["sequence"], "law": r["condition"],
                    "tracker": None, "status": r["status"], "message": r["unit_message"],
                    "seconds": r["seconds"], "key": r["domain_unit"]})
    return out


def _write_parquet(df, path):
    with atomic_file(path, "sweep results") as tmp:
        df.to_parquet(tmp, index=False)


def write_results(out, spec, jobs, rows, seconds, executor):
    """results.parquet (servo_results.parquet), units.parquet and sweep.json."""
    from vsreplay.sweeps.domainstats import domain_statistics
    from vsreplay.sweeps.summary import servo_statistics, sweep_statistics

    score = [r for r in rows if r["unit"] == "score"]
    servo = [r for r in rows if r["unit"] == "servo"]
    trials = [r for r in rows if r["unit"] == "trial"]
    rows = [r for r in rows if r["unit"] != "trial"] + _domain_unit_rows(trials)
    res = results_frame(score) if score else pd.DataFrame(
        columns=["sequence", "seed", "tracker"])
    _write_parquet(res, out / "results.parquet")
    if servo:
        _write_parquet(results_frame(servo, by="law"), out / "servo_results.parquet")
    domain = domain_frame(trials) if trials else None
    if trials:
        _write_parquet(domain, out / "domain_results.parquet")
    df = pd.DataFrame(rows)
    names = df["tracker"] if "tracker" in df.columns else pd.Series([None] * len(df))
    laws = df["law"] if "law" in df.columns else pd.Series([None] * len(df))
    df["name"] = names.where(df["unit"] == "score", laws)
    status = df[["sequence", "unit", "name", "status", "message", "seconds"]].sort_values(
        ["sequence", "unit", "name"], kind="stable")
    _write_parquet(status, out / "units.parquet")
    counts = {k: int(v) for k, v in df["status"].value_counts().sort_index().items()}
    doc = {"kind": "sweep", "name": spec.name, "spec": spec.resolved(),
           "versions": units.versions(), "plan": estimate(jobs), "executor": executor,
           "wall_time_s": seconds, "counts": counts,
           "failures": [{"sequence": r["sequence"], "unit": r["unit"],
                         "tracker": r.get("tracker") or r.get("law"),
                         "message": r["message"]} for r in rows if r["status"] == "failed"],
           "recomputed": [{"sequence": r["sequence"], "unit": r["unit"],
                           "tracker": r.get("tracker") or r.get("law"),
                           "message": r["message"]} for r in rows
                          if r["status"] == "recomputed"],
           "axes": [a.label for a in spec.axes],
           "statistics": sweep_statistics(res, spec) if score else None,
           "servo_statistics": servo_statistics(results_frame(servo, by="law"), spec)
           if servo else None,
           "domain_statistics": domain_statistics(domain, spec) if trials else None}
    write_file_atomic(out / "sweep.json", json_text(doc), what="sweep.json")
    return doc


def is_sweep(path):
    """Whether ``path`` is a finished sweep folder (sweep.json of kind "sweep", results)."""
    from vsreplay.fileio import folder_kind

    return folder_kind(path) == "sweep"


def read_sweep(path):
    """``(sweep.json dict, results DataFrame)``; InputError if ``path`` is not a sweep."""
    from vsreplay.fileio import read_document

    path = Path(path)
    if not is_sweep(path):
        raise InputError(f"{path}: not a finished vsreplay sweep folder (sweep.json of kind "
                         f"'sweep', results.parquet)")
    from vsreplay.fileio import read_parquet

    doc = read_document(path / "sweep.json", "sweep.json")
    res = read_parquet(path / "results.parquet", "the sweep's results")
    _check_results(res, path / "results.parquet")
    return doc, res


def _check_results(res, where):
    """InputError unless a results table has its key columns and numbers in the metrics'."""
    if res.empty:
        return
    for col in RESULT_COLUMNS:
        if col not in res.columns:
            raise InputError(f"{where}: column {col!r} missing; found "
                             f"{', '.join(map(str, res.columns))[:200]}")
    for col in units.METRICS:
        if col in res.columns and res[col].dtype.kind not in "biuf":
            raise InputError(f"{where}: column {col!r}: expected numbers, found "
                             f"{res[col].dtype}")


#: Columns a domain results table must have (and be numbers, the last two).
DOMAIN_COLUMNS = ("sequence", "condition", "sample", "outcome", "initial_rotation_deg",
                  "initial_distance_m")


def read_domain(path):
    """A sampled sweep's ``domain_results.parquet`` (None when the sweep has none);
    InputError naming the file for a table without its key columns or with other than
    numbers in the initial pose's columns."""
    from vsreplay.fileio import read_parquet

    where = Path(path) / "domain_results.parquet"
    if not where.exists():
        return None
    df = read_parquet(where, "the sweep's domain results")
    for col in DOMAIN_COLUMNS:
        if col not in df.columns:
            raise InputError(f"{where}: column {col!r} missing; found "
                             f"{', '.join(map(str, df.columns))[:200]}")
    for col in DOMAIN_COLUMNS[-2:]:
        if df[col].dtype.kind not in "biuf":
            raise InputError(f"{where}: column {col!r}: expected numbers, found "
                             f"{df[col].dtype}")
    return df
