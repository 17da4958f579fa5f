"""Rerun recordings of replay and servo runs, read back with rerun's own reader
(``rerun.chunk.RrdReader``) and checked against the run folders' files."""

import os
import shutil

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
from helpers import make_dataset
from rerun.chunk import RrdReader

from vsreplay.dataset import open_dataset
from vsreplay.errors import InputError
from vsreplay.replay.api import TrackStep
from vsreplay.replay.registry import TrackerEntry
from vsreplay.replay.runner import FailureProtocol
from vsreplay.replay.scoring import score_dataset
from vsreplay.reports import recording as R
from vsreplay.servo import runs
from vsreplay.servo import spec as S

# ----------------------------------------------------------------------- reading back


def read_rrd(path):
    """What rerun's reader finds in a recording.

    Returns
    -------
    entry : rerun.chunk.StoreEntry
        The one recording of the file (application and recording id).
    data : dict
        ``{entity: {component: [(index, time_ns, value), ...]}}``, entity paths without the
        leading '/', ``index`` the frame or step number (None for static rows), rows sorted
        by index.
    """
    reader = RrdReader(path)
    (entry,) = reader.recordings()
    data = {}
    for chunk in reader.store().stream():
        entity = chunk.entity_path.lstrip("/")
        if entity.startswith("__"):
            continue
        b = chunk.to_record_batch()
        names = b.schema.names
        n = b.num_rows
        key = next((k for k in ("frame", "step") if k in names), None)
        index = b.column(key).to_pylist() if key else [None] * n
        times = b.column("time").cast(pa.int64()).to_pylist() if "time" in names else [None] * n
        for name in names:
            if ":" in name and not name.startswith("rerun."):
                rows = data.setdefault(entity, {}).setdefault(name, [])
                rows.extend(zip(index, times, b.column(name).to_pylist(), strict=True))
    for comps in data.values():
        for rows in comps.values():
            rows.sort(key=lambda r: (r[0] is not None, r[0] if r[0] is not None else 0))
    return entry, data


def values(data, entity, component):
    """``{index: value}`` of one component (one row per index)."""
    rows = data[entity][component]
    out = {i: v for i, _, v in rows}
    assert len(out) == len(rows), f"{entity} {component}: two rows at one index"
    return out


def column_major(flat, n):
    """An n x n matrix from rerun's column-major coefficients."""
    return np.asarray(flat, dtype=np.float64).reshape(n, n).T


def scalar(v):
    (x,) = v
    return x


# ------------------------------------------------------------------------- replay runs


class _Stepper:
    """The init contour moved by (1, -0.5) px, with the identity homography; lost and 25 px
    off on its 3rd step (a failure: the next frames are skipped)."""

    name = "stepper"

    def init(self, image, contour_px):
        self.c, self.k = np.asarray(contour_px, float), 0

    def track(self, image):
        self.k += 1
        if self.k == 3:
            return TrackStep(self.c + 25.0, np.eye(3), status="lost")
        return TrackStep(self.c + np.array([1.0, -0.5]), np.eye(3))


@pytest.fixture(scope="module")
def replay_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("recording")
    ds = open_dataset(make_dataset(root, "book-clean", [
        "frames=9", "camera.width=320", "camera.height=240", "camera.fx=300.0",
        "camera.fy=300.0"]))
    score_dataset(ds, TrackerEntry("stepper", _Stepper, config={"offset_px": [1.0, -0.5]}),
                  root / "run", FailureProtocol(fail_px=10.0, skip=2))
    out = root / "out" / "run.rrd"
    R.record_replay_run(root / "run", out)
    return ds, root / "run", out


def test_replay_recording_holds_every_frame_and_the_runs_numbers(replay_run):
    ds, run_dir, out = replay_run
    entry, data = read_rrd(out)
    T = ds.n_frames
    df = pd.read_parquet(run_dir / "frames.parquet")
    truth = pd.read_parquet(ds.path / "truth.parquet")
    assert entry.application_id == "vsreplay"
    logged = [c for c in R.REPLAY_SCALARS if c in df and np.isfinite(df[c]).any()]
    assert "nis" not in logged  # this tracker has none: all NaN, nothing logged
    scalars = {f"scalars/{c}" for c in logged} | {"scalars/failure"}
    assert set(data) == {R.CAMERA, R.IMAGE, R.TRUE_CONTOUR, R.TRACKED_CONTOUR, R.STATUS,
                         R.TARGET_OUTLINE, R.TARGET_POINTS} | scalars
    for entity, comp in [(R.CAMERA, "Transform3D:translation"), (R.IMAGE, "EncodedImage:blob"),
                         (R.TRUE_CONTOUR, "LineStrips2D:strips"), (R.STATUS, "TextLog:text")]:
        assert [i for i, _, _ in data[entity][comp]] == list(range(T)), entity
    # the "time" timeline is the truth's t_s (ns)
    t_ns = [t for _, t, _ in data[R.CAMERA]["Transform3D:translation"]]
    np.testing.assert_allclose(t_ns, truth["t_s"].to_numpy() * 1e9, atol=1.0)
    # the image is the PNG file as stored
    blob = values(data, R.IMAGE, "EncodedImage:blob")
    assert bytes(blob[4][0]) == (ds.path / "frames" / "000004.png").read_bytes()
    # the camera pose is the truth's cam2world (float32 in the recording)
    k = 5
    t = values(data, R.CAMERA, "Transform3D:translation")[k][0]
    np.testing.assert_allclose(t, [truth[f"cam2world_{i}3"][k] for i in range(3)], atol=1e-6)
    Rm = column_major(values(data, R.CAMERA, "Transform3D:mat3x3")[k][0], 3)
    np.testing.assert_allclose(Rm, [[truth[f"cam2world_{i}{j}"][k] for j in range(3)]
                                    for i in range(3)], atol=1e-6)


def test_replay_recording_contours_scalars_and_status(replay_run):
    ds, run_dir, out = replay_run
    _, data = read_rrd(out)
    df = pd.read_parquet(run_dir / "frames.parquet")
    tracked = np.load(run_dir / "contours.npy")
    uv = np.load(ds.path / "contours" / "uv.npy")
    # the true contour of a frame, closed, in rerun's pixel convention (+0.5 px)
    (strip,) = values(data, R.TRUE_CONTOUR, "LineStrips2D:strips")[3]
    np.testing.assert_allclose(strip, np.vstack([uv[3], uv[3][:1]]) + 0.5, atol=1e-4)
    # tracked contours where the run has one, a Clear on the skipped frames
    has = np.all(np.isfinite(tracked), axis=(1, 2))
    assert (~has).sum() == 2 and has.sum() == 7  # frames 4, 5 skipped after the failure
    strips = values(data, R.TRACKED_CONTOUR, "LineStrips2D:strips")
    assert sorted(strips) == list(np.flatnonzero(has))
    assert sorted(values(data, R.TRACKED_CONTOUR, "Clear:is_recursive")) == \
        list(np.flatnonzero(~has))
    np.testing.assert_allclose(strips[2][0], np.vstack([tracked[2], tracked[2][:1]]) + 0.5,
                               atol=1e-4)
    # scalars: the parquet's values where finite, one row each
    for col in ("alignment_error_px", "corner_rms_px", "homography_error_px", "occluded_fraction"):
        logged = values(data, f"scalars/{col}", "Scalars:scalars")
        finite = df[np.isfinite(df[col])]
        assert sorted(logged) == finite["frame"].tolist(), col
        for f, v in zip(finite["frame"], finite[col], strict=True):
            assert scalar(logged[f]) == v  # float64 all the way
    failure = values(data, "scalars/failure", "Scalars:scalars")
    assert [scalar(failure[f]) for f in range(ds.n_frames)] == df["failure"].astype(float).tolist()
    text = values(data, R.STATUS, "TextLog:text")
    level = values(data, R.STATUS, "TextLog:level")
    assert scalar(text[3]) == "track: lost (failure)" and scalar(level[3]) == "ERROR"
    assert [scalar(text[k]).split(":")[0] for k in range(ds.n_frames)] == df["event"].tolist()
    assert scalar(text[1]) == "track: tracking" and scalar(level[1]) == "INFO"


def test_replay_recording_pinhole_and_target(replay_run):
    ds, _, out = replay_run
    _, data = read_rrd(out)
    K = np.array(ds.manifest["camera"]["K"])
    (K_logged,) = values(data, R.IMAGE, "Pinhole:image_from_camera")[None]
    # K with the principal point moved by half a pixel: (159.5, 119.5) -> (160, 120)
    np.testing.assert_allclose(column_major(K_logged, 3),
                               [[K[0, 0], 0, 160.0], [0, K[1, 1], 120.0], [0, 0, 1]])
    assert values(data, R.IMAGE, "Pinhole:resolution")[None] == [[320.0, 240.0]]
    # the outline in the world frame: the object-frame samples through obj2world
    (outline,) = values(data, R.TARGET_OUTLINE, "LineStrips3D:strips")[None]
    obj = np.load(ds.path / "contours" / "samples_obj.npy")
    T = np.array(ds.manifest["target"]["obj2world"])
    world = obj @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(outline, np.vstack([world, world[:1]]), atol=1e-7)
    corners = values(data, R.TARGET_POINTS, "Points3D:positions")[None]
    np.testing.assert_allclose(corners, ds.manifest["target"]["corners_obj_m"], atol=1e-7)


def test_same_run_same_recording_id_and_entities(replay_run, tmp_path):
    _, run_dir, out = replay_run
    again = R.record_replay_run(run_dir, tmp_path / "again.rrd")
    a, b = RrdReader(out), RrdReader(again)
    assert a.recordings()[0].recording_id == b.recordings()[0].recording_id
    assert a.store().summary() == b.store().summary()


def test_recording_refuses_inputs_and_leaves_nothing_half_written(replay_run, tmp_path,
                                                                    monkeypatch):
    ds, run_dir, _ = replay_run
    for bad, message in [(run_dir / "run.rrd", "inside the input"),
                         (run_dir / "run.json", "ending in .rrd"),
                         (ds.path / "x.rrd", "inside the input"),
                         (tmp_path / "x.txt", "ending in .rrd")]:
        with pytest.raises(InputError, match=message):
            R.record_replay_run(run_dir, bad)
    assert sorted(os.listdir(run_dir)) == ["contours.npy", "frames.parquet", "run.json"]
    (tmp_path / "d.rrd").mkdir()
    with pytest.raises(InputError, match="not a file"):
        R.record_replay_run(run_dir, tmp_path / "d.rrd")
    (tmp_path / "d.rrd").rmdir()
    # a recording that fails half way: the previous file stays as it was, no partial file
    out = tmp_path / "r.rrd"
    out.write_bytes(b"previous")
    calls = []

    def failing(rec, ds_, k):
        calls.append(k)
        if k == 4:
            raise RuntimeError("disk on fire")

    monkeypatch.setattr(R, "_log_image", failing)
    with pytest.raises(RuntimeError, match="disk on fire"):
        R.record_replay_run(run_dir, out)
    assert calls == [0, 1, 2, 3, 4]
    assert out.read_bytes() == b"previous" and sorted(os.listdir(tmp_path)) == ["r.rrd"]


def test_recording_refused_when_rerun_is_switched_off(replay_run, tmp_path, monkeypatch):
    _, run_dir, _ = replay_run
    monkeypatch.setenv("RERUN", "off")
    with pytest.raises(InputError, match="RERUN environment variable"):
        R.record_replay_run(run_dir, tmp_path / "off.rrd")
    assert os.listdir(tmp_path) == []


def test_a_run_and_another_dataset_do_not_mix(replay_run, tmp_path):
    _, run_dir, _ = replay_run
    other = make_dataset(tmp_path, "book-clean", ["frames=3", "camera.width=320",
                                                  "camera.height=240"])
    with pytest.raises(InputError, match="not the dataset of run"):
        R.record_replay_run(run_dir, tmp_path / "x.rrd", dataset=other)


# -------------------------------------------------------------------------- servo runs


def _servo_run(root, name, overrides):
    spec, base = S.load_servo_spec(name, overrides)
    result, summary, info = runs.run_spec(spec, base)
    runs.write_servo_run(root / spec.name, spec, result, summary, info)
    return root / spec.name


@pytest.fixture(scope="module")
def gantry_run(tmp_path_factory):
    """Cervera et al. Table 1 (a tetrahedron of dots) with IBVS on the gantry, 30 steps."""
    root = tmp_path_factory.mktemp("servo")
    run_dir = _servo_run(root, "table1-ibvs", ["control.max_steps=30", "robot='gantry'"])
    out = root / "table1.rrd"
    R.record_servo_run(run_dir, out)
    return run_dir, out


def test_servo_recording_holds_every_step_and_the_runs_numbers(gantry_run):
    run_dir, out = gantry_run
    _, steps = runs.read_servo_run(run_dir)
    _, data = read_rrd(out)
    n = len(steps)
    joints = {f"scalars/joints/q{i}" for i in range(6)}
    screw = {f"scalars/screw/{c}" for c in R.SCREW}
    assert set(data) == {R.CAMERA, R.IMAGE, R.FEATURES, R.FEATURES_DESIRED, R.CAMERA_PATH,
                         R.DESIRED_CAMERA, f"{R.DESIRED_CAMERA}/image", R.TARGET_POINTS,
                         R.EVENTS, "scalars/error_norm"} | joints | screw
    for entity, comp in [(R.CAMERA, "Transform3D:translation"),
                         (R.FEATURES, "Points2D:positions"),
                         ("scalars/error_norm", "Scalars:scalars"),
                         ("scalars/joints/q3", "Scalars:scalars")]:
        assert [i for i, _, _ in data[entity][comp]] == list(range(n)), entity
    t_ns = [t for _, t, _ in data["scalars/error_norm"]["Scalars:scalars"]]
    np.testing.assert_allclose(t_ns, steps["t_s"].to_numpy() * 1e9, atol=1.0)
    err = values(data, "scalars/error_norm", "Scalars:scalars")
    assert [scalar(err[k]) for k in range(n)] == steps["error_norm"].tolist()
    for c in R.SCREW:
        v = values(data, f"scalars/screw/{c}", "Scalars:scalars")
        assert [scalar(v[k]) for k in range(n)] == steps[c].tolist(), c
    q2 = values(data, "scalars/joints/q2", "Scalars:scalars")
    assert [scalar(q2[k]) for k in range(n)] == steps["q2"].tolist()
    # the pose at step 0 is the spec's initial pose, Table 1: (0, 0, -0.5) m
    t = values(data, R.CAMERA, "Transform3D:translation")
    np.testing.assert_allclose(t[0][0], [0.0, 0.0, -0.5], atol=1e-7)
    k = n - 1
    np.testing.assert_allclose(t[k][0], [steps[f"cam2world_{i}3"][k] for i in range(3)],
                               atol=1e-6)
    (path,) = values(data, R.CAMERA_PATH, "LineStrips3D:strips")[None]
    np.testing.assert_allclose(path, steps[[f"cam2world_{i}3" for i in range(3)]], atol=1e-6)
    # features: the image positions of the step, +0.5 px, labelled
    p = values(data, R.FEATURES, "Points2D:positions")[7]
    want = [[steps[f"p{i}_u"][7] + 0.5, steps[f"p{i}_v"][7] + 0.5] for i in range(4)]
    np.testing.assert_allclose(p, want, atol=1e-4)
    assert values(data, R.FEATURES, "Points2D:labels")[7] == ["p0", "p1", "p2", "p3"]
    assert values(data, R.EVENTS, "TextLog:text") == {n - 1: ["step_cap"]}


def test_servo_recording_target_seen_from_the_desired_pose_gives_s_star(gantry_run):
    """Independent of how the target was rebuilt: its points, seen from the desired camera,
    are the run's desired features s* (IBVS: normalised x, y of each point)."""
    run_dir, out = gantry_run
    run, _ = runs.read_servo_run(run_dir)
    _, data = read_rrd(out)
    pts = np.asarray(values(data, R.TARGET_POINTS, "Points3D:positions")[None])
    D = np.array(run["desired_cam2world"])
    cam = (pts - D[:3, 3]) @ D[:3, :3]
    np.testing.assert_allclose((cam[:, :2] / cam[:, 2:]).ravel(), run["s_star"], atol=1e-6)
    K = np.array(run["camera"]["K"])
    uv = np.asarray(values(data, R.FEATURES_DESIRED, "Points2D:positions")[None])
    x = np.reshape(run["s_star"], (-1, 2))
    np.testing.assert_allclose(uv, x * [K[0, 0], K[1, 1]] + K[:2, 2] + 0.5, atol=1e-3)
    D_logged = values(data, R.DESIRED_CAMERA, "Transform3D:translation")[None]
    np.testing.assert_allclose(D_logged[0], D[:3, 3], atol=1e-7)
    (K_logged,) = values(data, R.IMAGE, "Pinhole:image_from_camera")[None]
    np.testing.assert_allclose(column_major(K_logged, 3), R.rerun_K(K))


def test_a_servo_run_without_what_a_recording_needs_is_refused(gantry_run, tmp_path):
    run_dir, _ = gantry_run
    bad = tmp_path / "bad"
    shutil.copytree(run_dir, bad)
    steps = pd.read_parquet(bad / "steps.parquet").drop(columns=["error_norm"])
    steps.to_parquet(bad / "steps.parquet", index=False)
    with pytest.raises(InputError, match=r"missing columns \['error_norm'\]"):
        R.record_servo_run(bad, tmp_path / "bad.rrd")
    assert not (tmp_path / "bad.rrd").exists()


def test_servo_recording_with_rendered_frames(tmp_path):
    run_dir = _servo_run(tmp_path, "table1-ibvs", ["control.max_steps=3"])
    frames = make_dataset(tmp_path, "tetrahedron-table1", ["frames=4"])
    out = R.record_servo_run(run_dir, tmp_path / "with-frames.rrd", frames_dataset=frames)
    _, data = read_rrd(out)
    blob = values(data, R.IMAGE, "EncodedImage:blob")
    assert sorted(blob) == [0, 1, 2, 3]
    assert bytes(blob[2][0]) == (frames / "frames" / "000002.png").read_bytes()
    assert "scalars/joints/q0" not in data  # a free camera has no joints
    short = make_dataset(tmp_path, "tetrahedron-table1", ["frames=3"], sub="short")
    with pytest.raises(InputError, match="3 frames, expected 4"):
        R.record_servo_run(run_dir, tmp_path / "x.rrd", frames_dataset=short)
