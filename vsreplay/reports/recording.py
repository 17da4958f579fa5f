"""Rerun recordings (``.rrd``) of replay and servo run folders, to open in the rerun viewer.

The recordings are written by rerun-sdk to a file (no viewer, no network; headless), into
a hidden partial file beside the destination that is renamed into place once rerun has
flushed and closed it (the destination is locked meanwhile, as every vsreplay output:
:mod:`vsreplay.outputs`). The recording id is derived from the run folder's name and
content, so one run always gives the same recording id and the same entities.

Entity paths
------------
The world frame is the dataset's world frame (for servo runs, the target's frame).
Timelines: ``frame`` (replay) or ``step`` (servo), sequence numbers, and ``time``, a
duration in seconds (the dataset's ``t_s``, the servo run's ``t_s``).

``world/camera``
    Transform3D, camera -> world (``cam2world``: translation m, rotation matrix), one a
    frame or step.
``world/camera/image``
    Pinhole (static: the camera matrix K, width and height, OpenCV axes: x right, y down,
    z forward), so the viewer draws the frustum; EncodedImage, the frame's PNG file as
    it is on disk (not decoded), one a frame (servo: when a dataset of rendered frames is
    given).
``world/camera/image/contour/true``
    LineStrips2D (px), the true contour of the frame (all samples, closed), one a frame.
``world/camera/image/contour/tracked``
    LineStrips2D (px), the tracker's contour (closed) on frames where it has one; a Clear
    on the others (skipped frames), so no stale contour is shown.
``world/camera/image/tracked_points``
    Points2D (px, servo through the renderer, point targets), the dots the tracker found;
    a Clear where it found none. (Contour targets: their true and tracked contours go to
    the two entities above, one a step.)
``world/camera/image/features``
    Points2D (px, servo), the image positions of the features (``p{i}_u``, ``p{i}_v``),
    labelled ``p{i}``, one a step.
``world/camera/image/features_desired``
    Points2D (px, servo, static), where the features are in the desired view.
``world/target/outline``
    LineStrips3D (m, world frame, static), the target's outline (closed).
``world/target/points``
    Points3D (m, world frame, static), the target's corners or dots.
``world/camera_path``
    LineStrips3D (m, servo, static), the camera positions of every step.
``world/desired_camera``, ``world/desired_camera/image``
    Transform3D and Pinhole (servo, static), the desired camera pose and its frustum.
``scalars/<column>``
    Scalars: replay: the per-frame errors of ``frames.parquet`` under their column names
    (``alignment_error_px``, ``contour_error_px``, ``corner_rms_px``, ...; see
    :data:`REPLAY_SCALARS`) and ``scalars/failure`` (0 or 1); servo: ``scalars/error_norm``,
    ``scalars/screw/vx_m_s`` ... ``scalars/screw/wz_rad_s``, ``scalars/joints/q{i}`` (rad
    or m) when the run has a robot, and with a measuring source ``scalars/source/NAME``
    (:data:`SOURCE_SCALARS`: the tracking error px, lost 0/1, occluded and in-view
    fractions, render and track ms). A value is logged where it is finite (NaN: not
    logged).
``status``
    TextLog (replay), the tracker's event and status of each frame (``track: tracking``;
    level WARN when lost, ERROR on a failure).
``events``
    TextLog (servo), the loop's events (``step_cap``, ``converged``, ...) where a step has
    one.

Pixel coordinates: vsreplay's pixel centres are at integer (u, v) (OpenCV); the rerun
viewer draws pixel (0, 0) as the square [0, 1]², its centre at (0.5, 0.5) (rerun-io/rerun
issue #3896). Every 2-D position and the principal point of K are therefore logged
:data:`PIXEL_OFFSET` px greater than vsreplay's values, so overlays and projections sit on
the image as they do in vsreplay.
"""

import contextlib
import os
import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from vsreplay.dataset.format import pose_columns
from vsreplay.dataset.reader import open_dataset, release_pages
from vsreplay.errors import DatasetError, InputError, VsreplayError
from vsreplay.fileio import sha256_file
from vsreplay.outputs import DestinationLock, atomic_file, check_destination
from vsreplay.replay.runfolder import read_run
from vsreplay.servo import spec as servo_spec
from vsreplay.servo.runs import read_servo_run
from vsreplay.servo.scene import scene_from_spec

APPLICATION_ID = "vsreplay"
PIXEL_OFFSET = 0.5
"""Added to every pixel coordinate logged (vsreplay's pixel centres -> rerun's)."""

CAMERA = "world/camera"
IMAGE = "world/camera/image"
TRUE_CONTOUR = "world/camera/image/contour/true"
TRACKED_CONTOUR = "world/camera/image/contour/tracked"
TRACKED_POINTS = "world/camera/image/tracked_points"
FEATURES = "world/camera/image/features"
FEATURES_DESIRED = "world/camera/image/features_desired"
TARGET_OUTLINE = "world/target/outline"
TARGET_POINTS = "world/target/points"
CAMERA_PATH = "world/camera_path"
DESIRED_CAMERA = "world/desired_camera"
STATUS = "status"
EVENTS = "events"

REPLAY_SCALARS = ("alignment_error_px", "contour_error_px", "corner_rms_px", "corner_mean_px",
                  "homography_error_px", "thetau_error_deg", "s_x_error", "s_y_error",
                  "s_a_error", "occluded_fraction", "inview_fraction", "nis", "nees", "step_ms")
"""Columns of ``frames.parquet`` logged as ``scalars/<column>`` (those the run has)."""

SCREW = ("vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s")


# ------------------------------------------------------------------------ the file


def _recording_id(kind, run_dir, files, extra=(), name=None):
    """A UUID (text) from the kind, the folder's name and the sha256 of its files."""
    h = [kind, name or Path(run_dir).resolve().name,
         *(sha256_file(Path(run_dir) / f) for f in files), *extra]
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "vsreplay:" + ":".join(h)))


def _check_out(path, inputs, check=True):
    if path.suffix != ".rrd":
        raise InputError(f"recording {path}: expected a file name ending in .rrd")
    if check:
        check_destination(path, inputs, "recording")
    if os.path.lexists(path) and not path.is_file():
        raise InputError(f"recording {path}: exists and is not a file; refusing to replace it")


@contextlib.contextmanager
def rrd_file(out_path, inputs, recording_id, check=True):
    """A rerun RecordingStream saving to a partial file beside ``out_path``, renamed into
    place when the block ends without an exception (deleted otherwise).

    Parameters
    ----------
    out_path : str or Path
        The ``.rrd`` file to write (an existing file is replaced, an input never).
    inputs : iterable of paths
        What the recording is made from.
    recording_id : str
    check : bool
        Check ``out_path`` against the inputs and other vsreplay outputs (False: the
        caller writes the recording into the partial folder of the run it is creating).

    Yields
    ------
    rerun.RecordingStream
        With the ``log_time`` and ``log_tick`` timelines off.
    """
    path = Path(out_path)
    _check_out(path, inputs, check)
    with DestinationLock(path, "recording"), atomic_file(path, "recording") as tmp:
        rec = rr.RecordingStream(application_id=APPLICATION_ID, recording_id=recording_id)
        if not rec.is_enabled():
            raise InputError("recording: rerun logging is disabled (the RERUN environment "
                             "variable is off); unset it to write recordings")
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        try:
            try:
                rec.save(tmp)
            except RuntimeError as e:
                raise InputError(f"recording {path}: cannot write: {e}") from None
            yield rec
            rec.flush()
        finally:
            rec.disconnect()


class _Timeline:
    """A sequence timeline (``frame`` or ``step``) and the ``time`` duration timeline (s)."""

    def __init__(self, name, index, t_s):
        self.name = name
        self.index = np.asarray(index, dtype=np.int64)
        self.t_s = np.asarray(t_s, dtype=np.float64)

    def set(self, rec, k):
        rec.set_time(self.name, sequence=int(self.index[k]))
        rec.set_time("time", duration=float(self.t_s[k]))

    def columns(self, mask=None):
        m = slice(None) if mask is None else mask
        return [rr.TimeColumn(self.name, sequence=self.index[m]),
                rr.TimeColumn("time", duration=self.t_s[m])]


def _send_scalars(rec, entity, timeline, values):
    """``values`` (one a timeline row) as Scalars where finite."""
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v)
    if ok.any():
        rec.send_columns(entity, indexes=timeline.columns(ok),
                         columns=rr.Scalars.columns(scalars=v[ok]))


def _send_poses(rec, entity, timeline, cam2world):
    """Transform3D (camera -> parent) of poses (T, 4, 4), one a timeline row."""
    P = np.asarray(cam2world, dtype=np.float64)
    rec.send_columns(entity, indexes=timeline.columns(),
                     columns=rr.Transform3D.columns(translation=P[:, :3, 3],
                                                    mat3x3=P[:, :3, :3]))


def rerun_K(K):
    """The camera matrix K (3, 3) in rerun's pixel coordinates (:data:`PIXEL_OFFSET`)."""
    K = np.array(K, dtype=np.float64)
    K[:2, 2] += PIXEL_OFFSET
    return K


def _log_pinhole(rec, entity, K, width, height, plane_m, static=True):
    rec.log(entity, rr.Pinhole(image_from_camera=rerun_K(K), width=int(width),
                               height=int(height), camera_xyz=rr.ViewCoordinates.RDF,
                               image_plane_distance=plane_m), static=static)


def _plane_distance(cam2world):
    """A frustum depth for the viewer (m): a quarter of the median camera distance to the
    world origin, 0.1 m if that is 0."""
    d = float(np.median(np.linalg.norm(np.asarray(cam2world)[:, :3, 3], axis=1)))
    return 0.25 * d if d > 0 else 0.1


def _closed(points):
    p = np.asarray(points, dtype=np.float64)
    return np.vstack([p, p[:1]])


def _strip2d(uv):
    return rr.LineStrips2D([_closed(uv) + PIXEL_OFFSET])


def _log_target(rec, outline_world, points_world):
    if outline_world is not None and len(outline_world) >= 2:
        rec.log(TARGET_OUTLINE, rr.LineStrips3D([_closed(outline_world)]), static=True)
    if points_world is not None and len(points_world):
        rec.log(TARGET_POINTS, rr.Points3D(np.asarray(points_world, dtype=np.float64)),
                static=True)


def _to_world(points_obj, obj2world):
    if points_obj is None:
        return None
    p = np.asarray(points_obj, dtype=np.float64)
    T = np.asarray(obj2world, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def _png(ds, k):
    """The bytes of frame ``k``'s (left) image file, as stored."""
    path = ds.frame_path(k)
    try:
        return ds.file(path.relative_to(ds.path).as_posix()).read_bytes()
    except OSError as e:
        raise DatasetError(f"{path} (frame {k}): cannot read: {e.strerror or e}") from None


def _log_image(rec, ds, k):
    rec.log(IMAGE, rr.EncodedImage(contents=_png(ds, k), media_type="image/png"))


# ------------------------------------------------------------------------ replay runs


def run_dataset(run, run_dir, dataset=None):
    """The run's dataset (opened), checked against the manifest hash in run.json."""
    info = run.get("dataset") or {}
    if dataset is None:
        if info.get("kind") == "image folder" or "manifest_sha256" not in info:
            raise InputError(f"{run_dir}: the run is not on a vsreplay dataset (an image "
                             f"folder?); a recording needs the dataset's truth")
        dataset = info.get("path")
    ds = open_dataset(dataset)
    want, found = info.get("manifest_sha256"), sha256_file(Path(ds.path) / "manifest.json")
    if want is not None and want != found:
        raise InputError(f"{ds.path}: not the dataset of run {run_dir} (its manifest sha256 "
                         f"is {found[:12]}..., the run's {str(want)[:12]}...)")
    if not ds.manifest["target"]["planar"]:
        raise InputError(f"{ds.path}: the target has no outline; replay runs are on planar "
                         f"targets")
    return ds


def _tracked_contours(run_dir, ds):
    """``contours.npy`` of the run, memory-mapped, (T, N, 2) px."""
    path = Path(run_dir) / "contours.npy"
    try:
        c = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: cannot read: {e}") from None
    want = (ds.n_frames, ds.n_samples, 2)
    if c.shape != want or c.dtype != np.float64:
        raise InputError(f"{path}: expected float64 {want}, found {c.dtype} {c.shape}")
    return c


def _frame_indices(df, n_frames):
    """The ``frame`` column of frames.parquet (K,), int; InputError unless in [0, T)."""
    frames = df["frame"].to_numpy(dtype=np.int64) if "frame" in df else None
    if frames is None or not np.all((frames >= 0) & (frames < n_frames)):
        raise InputError(f"frames.parquet: expected a column 'frame' of indices in [0, "
                         f"{n_frames}) (the dataset's frames)")
    return frames


def _status_log(row):
    failure = bool(row.get("failure", False))
    level = "ERROR" if failure else "WARN" if row.get("status") == "lost" else "INFO"
    text = f"{row.get('event')}: {row.get('status')}" + (" (failure)" if failure else "")
    return rr.TextLog(text, level=level)


def _log_replay_frames(rec, ds, df, contours, timeline):
    """Per frame: the image, the true and tracked contours, the status."""
    uv, flags = ds.contours()
    rows = {int(r["frame"]): r for r in df.to_dict("records")}
    for k in range(ds.n_frames):
        if k % 32 == 31:
            release_pages(uv, flags, contours)
        timeline.set(rec, k)
        _log_image(rec, ds, k)
        rec.log(TRUE_CONTOUR, _strip2d(uv[k]))
        c = np.asarray(contours[k])
        rec.log(TRACKED_CONTOUR, _strip2d(c) if np.all(np.isfinite(c)) else
                rr.Clear(recursive=False))
        if k in rows:
            rec.log(STATUS, _status_log(rows[k]))


def _log_replay(rec, ds, df, contours):
    truth = ds.truth()
    timeline = _Timeline("frame", truth["frame"], truth["t_s"])
    poses = pose_columns(truth)
    cam = ds.manifest["camera"]
    _log_pinhole(rec, IMAGE, cam["K"], cam["width"], cam["height"], _plane_distance(poses))
    t = ds.manifest["target"]
    _log_target(rec, _to_world(ds.contour_obj(), t["obj2world"]),
                _to_world(t.get("corners_obj_m") or t.get("points_obj_m"), t["obj2world"]))
    _send_poses(rec, CAMERA, timeline, poses)
    frames = _frame_indices(df, ds.n_frames)
    rows = _Timeline("frame", frames, truth["t_s"].to_numpy()[frames])
    for col in REPLAY_SCALARS:
        if col in df:
            _send_scalars(rec, f"scalars/{col}", rows, df[col])
    if "failure" in df:
        _send_scalars(rec, "scalars/failure", rows, df["failure"].astype(np.float64))
    _log_replay_frames(rec, ds, df, contours, timeline)


def record_replay_run(run_dir, out_path, dataset=None, *, check=True, name=None,
                      validate=True):
    """A rerun recording of a replay run folder (one tracker on one dataset).

    Parameters
    ----------
    run_dir : str or Path
        The run folder (``run.json``, ``frames.parquet``, ``contours.npy``).
    out_path : str or Path
        The ``.rrd`` file to write (atomically; an existing file is replaced; never inside
        the run folder, the dataset or another vsreplay output).
    dataset : str or Path, optional
        The run's dataset folder; default: the path in ``run.json``. Its manifest must be
        the one the run was scored on (sha256 in ``run.json``).
    check : bool
        See :func:`rrd_file` (False: ``out_path`` is inside the partial run folder being
        written, ``run_dir``).
    name : str, optional
        The run folder's final name (default: ``run_dir``'s), for the recording id.
    validate : bool
        Validate the dataset first (every file's hash: the recording shows its frames);
        False where it was just validated (a recording made while scoring).

    Returns
    -------
    Path
        ``out_path``. See the module docstring for the entities.

    Raises
    ------
    InputError, DatasetError
        Not a run folder, not its dataset, a dataset that does not validate, an unwritable
        or forbidden destination.
    """
    run_dir = Path(run_dir)
    run, df = read_run(run_dir)
    ds = run_dataset(run, run_dir, dataset)
    if validate:
        from vsreplay.dataset import validate_dataset

        validate_dataset(ds)
    contours = _tracked_contours(run_dir, ds)
    rid = _recording_id("replay", run_dir, ("run.json", "frames.parquet"), name=name)
    with rrd_file(out_path, [run_dir, ds.path], rid, check) as rec:
        _log_replay(rec, ds, df, contours)
    return Path(out_path)


# ------------------------------------------------------------------------- servo runs


def servo_target(run):
    """The target of a servo run in the world (= target) frame, rebuilt from the spec in
    run.json: ``(outline (M, 3) or None, points (N, 3) or None)`` m, or ``(None, None)``
    when the spec's scenario cannot be found (a relative path of another folder)."""
    try:
        spec = servo_spec.parse_servo_spec(run["spec"], "run.json spec")
        synth, _ = servo_spec.synth_scenario(spec, servo_spec.servo_catalogue_dir())
        scene = scene_from_spec(synth, np.asarray(run["desired_cam2world"]))
    except (VsreplayError, OSError, KeyError, TypeError):
        return None, None
    return scene.contour_obj, scene.points_obj


def _feature_columns(steps):
    n = 0
    while f"p{n}_u" in steps and f"p{n}_v" in steps:
        n += 1
    return n


def _log_features(rec, steps, timeline):
    n = _feature_columns(steps)
    if n == 0:
        return
    uv = np.stack([steps[[f"p{i}_u", f"p{i}_v"]].to_numpy(np.float64) for i in range(n)], 1)
    labels = np.array([f"p{i}" for i in range(n)])
    for k in range(len(steps)):
        timeline.set(rec, k)
        ok = np.all(np.isfinite(uv[k]), axis=1)
        rec.log(FEATURES, rr.Points2D(uv[k][ok] + PIXEL_OFFSET, labels=labels[ok]))


def _desired_features(points_world, desired, K):
    """Pixel positions (N, 2) of target points seen from the desired pose (vsreplay's
    pixel convention); None if any is behind the camera."""
    R, t = desired[:3, :3], desired[:3, 3]
    p = (np.asarray(points_world) - t) @ R  # world -> camera: R^T (x - t)
    if np.any(p[:, 2] <= 0):
        return None
    x = p[:, :2] / p[:, 2:]
    K = np.asarray(K, dtype=np.float64)
    return x @ K[:2, :2].T + K[:2, 2]


def _log_servo_static(rec, run, poses):
    cam, plane = run["camera"], _plane_distance(poses)
    _log_pinhole(rec, IMAGE, cam["K"], cam["width"], cam["height"], plane)
    rec.log(CAMERA_PATH, rr.LineStrips3D([poses[:, :3, 3]]), static=True)
    desired = np.asarray(run["desired_cam2world"], dtype=np.float64)
    rec.log(DESIRED_CAMERA, rr.Transform3D(translation=desired[:3, 3], mat3x3=desired[:3, :3]),
            static=True)
    _log_pinhole(rec, f"{DESIRED_CAMERA}/image", cam["K"], cam["width"], cam["height"], plane)
    outline, points = servo_target(run)
    _log_target(rec, outline, points)
    if points is not None:
        uv = _desired_features(points, desired, cam["K"])
        if uv is not None:
            rec.log(FEATURES_DESIRED, rr.Points2D(uv + PIXEL_OFFSET), static=True)


def _log_servo_scalars(rec, steps, timeline):
    _send_scalars(rec, "scalars/error_norm", timeline, steps["error_norm"])
    for name in SCREW:
        _send_scalars(rec, f"scalars/screw/{name}", timeline, steps[name])
    i = 0
    while f"q{i}" in steps:
        _send_scalars(rec, f"scalars/joints/q{i}", timeline, steps[f"q{i}"])
        i += 1


def _log_servo_events(rec, steps, timeline):
    for k, event in enumerate(steps["event"]):
        if isinstance(event, str) and event:
            timeline.set(rec, k)
            rec.log(EVENTS, rr.TextLog(event))


def _frames_dataset(path, run, n_steps):
    ds = open_dataset(path)
    cam = run["camera"]
    if ds.n_frames != n_steps:
        raise InputError(f"{ds.path}: {ds.n_frames} frames, expected {n_steps} (one per "
                         f"step of the servo run)")
    if (ds.camera.width, ds.camera.height) != (cam["width"], cam["height"]):
        raise InputError(f"{ds.path}: {ds.camera.width}x{ds.camera.height} frames, the run's "
                         f"camera is {cam['width']}x{cam['height']}")
    return ds


SERVO_COLUMNS = ("step", "t_s", *(f"cam2world_{i}{j}" for i in range(3) for j in range(4)),
                 "error_norm", *SCREW, "event")
"""The columns of ``steps.parquet`` a recording needs."""


def _check_servo_run(run_dir, run, steps):
    """InputError unless run.json has the camera and the desired pose and steps.parquet
    the columns of :data:`SERVO_COLUMNS`."""
    missing = [c for c in SERVO_COLUMNS if c not in steps]
    if missing:
        raise InputError(f"{run_dir / 'steps.parquet'}: missing columns {missing}")
    cam = run.get("camera")
    ok = isinstance(cam, dict) and all(k in cam for k in ("K", "width", "height")) and \
        np.shape(run.get("desired_cam2world")) == (4, 4) and np.shape(cam["K"]) == (3, 3)
    if not ok:
        raise InputError(f"{run_dir / 'run.json'}: expected fields 'camera' (K, width, "
                         f"height) and 'desired_cam2world' (4x4)")


def record_servo_run(run_dir, out_path, frames_dataset=None, *, check=True, name=None,
                     validate=True):
    """A rerun recording of a servo run folder.

    Parameters
    ----------
    run_dir : str or Path
        The servo run folder (``run.json`` of kind "servo", ``steps.parquet``).
    out_path : str or Path
        The ``.rrd`` file to write (atomically; see :func:`record_replay_run`).
    frames_dataset : str or Path, optional
        A dataset folder of rendered frames, one per step (frame k = step k), of the run's
        image size: its images are logged at ``world/camera/image``.
    check, name, validate
        See :func:`record_replay_run` (``validate``: the frames dataset).

    Returns
    -------
    Path
        ``out_path``. See the module docstring for the entities.
    """
    run_dir = Path(run_dir)
    run, steps = read_servo_run(run_dir)
    _check_servo_run(run_dir, run, steps)
    ds = None if frames_dataset is None else _frames_dataset(frames_dataset, run, len(steps))
    if ds is not None and validate:
        from vsreplay.dataset import validate_dataset

        validate_dataset(ds)
    extra = () if ds is None else (sha256_file(Path(ds.path) / "manifest.json"),)
    rid = _recording_id("servo", run_dir, ("run.json", "steps.parquet"), extra, name=name)
    timeline = _Timeline("step", steps["step"], steps["t_s"])
    poses = pose_columns(steps)
    inputs = [run_dir] + ([] if ds is None else [ds.path])
    with rrd_file(out_path, inputs, rid, check) as rec:
        _log_servo_static(rec, run, poses)
        _send_poses(rec, CAMERA, timeline, poses)
        _log_servo_scalars(rec, steps, timeline)
        _log_features(rec, steps, timeline)
        _log_servo_events(rec, steps, timeline)
        _log_source_scalars(rec, steps, timeline)
        if ds is not None:
            measured = _servo_measured(run_dir, ds)
            for k in range(ds.n_frames):
                timeline.set(rec, k)
                _log_image(rec, ds, k)
                _log_measured(rec, measured, k)
    return Path(out_path)


#: The rendered source's per-step record logged as scalars (``scalars/source/NAME``).
SOURCE_SCALARS = ("tracking_error_px", "tracker_lost", "occluded_fraction",
                  "inview_fraction", "render_ms", "track_ms")


def _log_source_scalars(rec, steps, timeline):
    for name in SOURCE_SCALARS:
        if f"src_{name}" in steps.columns:
            _send_scalars(rec, f"scalars/source/{name}", timeline, steps[f"src_{name}"])


def _servo_measured(run_dir, ds):
    """``(true contours or None, tracked (K, N, 2) or None, "contour" | "points")`` of a
    rendered servo run: the frames' true contours and what the tracker reported."""
    planar = ds.manifest["target"]["planar"]
    name = "tracked_contours.npy" if planar else "tracked_points.npy"
    path = Path(run_dir) / name
    tracked = None
    if path.is_file():
        try:
            tracked = np.load(path, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as e:
            raise InputError(f"{path}: cannot read: {e}") from None
        if tracked.ndim != 3 or tracked.shape[2] != 2 or tracked.shape[0] != ds.n_frames:
            raise InputError(f"{path}: expected ({ds.n_frames}, N, 2), found {tracked.shape}")
    true = ds.contours()[0] if planar else None
    return true, tracked, "contour" if planar else "points"


def _log_measured(rec, measured, k):
    true, tracked, kind = measured
    if true is not None:
        rec.log(TRUE_CONTOUR, _strip2d(true[k]))
    seen = None if tracked is None else np.asarray(tracked[k], dtype=np.float64)
    ok = None if seen is None else np.all(np.isfinite(seen), axis=1)
    if seen is None or ok.sum() < (2 if kind == "contour" else 1):
        rec.log(TRACKED_CONTOUR if kind == "contour" else TRACKED_POINTS,
                rr.Clear(recursive=False))
    elif kind == "contour":
        rec.log(TRACKED_CONTOUR, _strip2d(seen[ok]))
    else:
        rec.log(TRACKED_POINTS, rr.Points2D(seen[ok] + PIXEL_OFFSET))
