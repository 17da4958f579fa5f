"""The render session: the one code path of dataset frames and rendered servo views."""

import numpy as np
import pandas as pd
import pytest
from helpers import make_dataset

from vsreplay.dataset.reader import Dataset
from vsreplay.dataset.writer import encode_png
from vsreplay.synth.generate import with_image_size
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.session import RenderSession
from vsreplay.synth.spec import parse_spec


def _poses(truth):
    P = np.zeros((len(truth), 4, 4))
    P[:, 3, 3] = 1.0
    for i in range(3):
        for j in range(4):
            P[:, i, j] = truth[f"cam2world_{i}{j}"].to_numpy()
    return P


@pytest.mark.parametrize("name", ["occlusion-sweep", "fast-motion", "stereo-square"])
def test_session_reproduces_a_datasets_frames_byte_for_byte(tmp_path, name):
    # moving occluders, motion blur (5 sub-frames), a stereo rig: driven one pose at a time
    # along the poses in the dataset's truth table, the session gives the dataset's PNGs
    spec, path = load_scenario(name, ["frames=6"])
    spec = with_image_size(spec, 160, 120)
    ds_path = tmp_path / "ds"
    from vsreplay.synth.generate import generate

    generate(spec, ds_path, base_dir=path.parent)
    ds = Dataset(ds_path)
    truth = pd.read_parquet(ds_path / "truth.parquet")
    subs = ["frames/left", "frames/right"] if ds.stereo else ["frames"]
    with RenderSession(parse_spec(ds.manifest["spec"])) as session:
        offsets = session.exposure_offsets()
        assert (len(offsets) > 1) == (name == "fast-motion")
        for k, cam2world in enumerate(_poses(truth)):
            plan = session.plan(k, cam2world)
            exposure = session.traj.pose(plan.time_s + offsets) if len(offsets) > 1 else None
            images = session.finish(k, session.render(plan, exposure))
            for sub, img in zip(subs, images, strict=True):
                expected = (ds_path / sub / f"{k:06d}.png").read_bytes()
                assert encode_png(img) == expected, (name, k, sub)
            row = truth.iloc[k].to_dict()
            assert {c: plan.truth.row[c] for c in row} == row
        assert (ds_path / "reference.png").read_bytes() == encode_png(session.reference_image())


def test_the_occluders_hold_their_last_pose_past_the_scenario(tmp_path):
    spec, _ = load_scenario("occlusion-sweep", ["frames=11"])
    session = RenderSession(spec)
    cam2world = session.trajectory_pose(10)
    last = session.plan(10, cam2world).occluder_poses
    later = session.plan(250, cam2world).occluder_poses
    mid = session.plan(5, cam2world).occluder_poses
    assert last.keys() == later.keys() and last
    for name in last:
        np.testing.assert_array_equal(later[name], last[name])
    assert any(not np.array_equal(mid[n], last[n]) for n in last)


def test_dataset_generation_goes_through_the_session(tmp_path):
    # generation = session: the dataset made by generate() equals, frame for frame, a
    # session driven by the spec's own trajectory (not read back from the truth table)
    ds_path = make_dataset(tmp_path, "book-clean", ["frames=3", "camera.width=96",
                                                    "camera.height=72", "camera.fx=90",
                                                    "camera.fy=90"])
    spec = parse_spec(Dataset(ds_path).manifest["spec"])
    with RenderSession(spec) as session:
        poses = session.traj.pose(np.arange(3) / spec.fps)
        for k in range(3):
            img = session.finish(k, session.render(session.plan(k, poses[k])))[0]
            assert encode_png(img) == (ds_path / "frames" / f"{k:06d}.png").read_bytes()


def _plan_or_error(session, k, cam2world, **kwargs):
    from vsreplay.errors import SpecError

    try:
        return session.plan(k, cam2world, **kwargs), None
    except SpecError as e:
        return None, str(e)


@pytest.mark.parametrize("name", ["occlusion-sweep", "stereo-square", "tetrahedron-table1",
                                  "book-clutter-shadows"])
def test_a_deferred_truth_is_the_truth_and_fails_where_it_fails(name):
    # the servo's plans defer the truth (computed after the loop): the same row, contour and
    # flags as a plan computed at once, at poses on the trajectory and at random poses near
    # the target, some of them with the target (or a dot, or its right view) behind the
    # camera: the same SpecError then, raised by plan() itself
    from vsreplay.geometry import se3

    spec, _ = load_scenario(name, ["frames=11"])
    session = RenderSession(with_image_size(spec, 160, 120))
    rng = np.random.default_rng(5)
    poses = [session.trajectory_pose(k) for k in (0, 5, 10)]
    poses += [poses[0] @ se3.exp(np.concatenate([rng.normal(0, 0.15, 3), rng.normal(0, 0.8, 3)]))
              for _ in range(40)]
    failed = 0
    for k, P in enumerate(poses):
        eager, error = _plan_or_error(session, k, P)
        lazy, lazy_error = _plan_or_error(session, k, P, defer_truth=True)
        assert lazy_error == error
        if error is not None:
            failed += 1
            continue
        assert lazy._truth is None  # not computed yet
        truth = lazy.truth
        assert lazy.truth is truth  # computed once, kept
        assert truth.row == eager.truth.row
        np.testing.assert_array_equal(truth.contour_uv, eager.truth.contour_uv)
        np.testing.assert_array_equal(truth.contour_flags, eager.truth.contour_flags)
        assert lazy.occluder_poses.keys() == eager.occluder_poses.keys()
        for n in lazy.occluder_poses:
            np.testing.assert_array_equal(lazy.occluder_poses[n], eager.occluder_poses[n])
    assert 0 < failed < len(poses)


def test_a_deferred_truth_is_computed_once_whichever_thread_asks():
    import threading
    import time

    from vsreplay.synth.session import FramePlan

    calls = []

    def make():
        calls.append(threading.current_thread().name)
        time.sleep(0.05)
        return "truth"

    plan = FramePlan(3, 0.12, np.eye(4), {}, make_truth=make)
    got = []
    threads = [threading.Thread(target=lambda: got.append(plan.truth)) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert got == ["truth"] * 8 and len(calls) == 1
    assert FramePlan(3, 0.12, np.eye(4), {}, "given").truth == "given"
    with pytest.raises(ValueError, match="truth or make_truth"):
        FramePlan(3, 0.12, np.eye(4), {})
