"""The servo loop closed through the renderer and a tracker (``rendered[:TRACKER]``)."""

import json
import os

import numpy as np
import pandas as pd
import pytest

from vsreplay.dataset.reader import Dataset
from vsreplay.dataset.validate import validate_dataset
from vsreplay.geometry import se3
from vsreplay.servo import runs
from vsreplay.servo.spec import load_servo_spec
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.session import RenderSession

FAST = ["control.gain=1.0", "control.max_steps=200"]  # λ = 1: converges in ~130 steps


def _pose_error(a, b):
    d = se3.invert(a) @ b
    return 1e3 * float(np.linalg.norm(d[:3, 3])), float(np.rad2deg(np.linalg.norm(
        se3.log(d)[3:])))


@pytest.fixture(scope="module")
def book_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("rendered")
    out = {}
    for source in ("rendered:seed", "truth"):
        spec, base = load_servo_spec("book-hybrid-rendered", [*FAST, f"source={source!r}"])
        out[source] = (root / source.replace(":", "-"),
                       runs.run_to_folder(spec, base, root / source.replace(":", "-")))
    return out


def test_hybrid_on_the_rendered_book_converges_through_the_seed_tracker(book_runs):
    folder, (result, summary, run) = book_runs["rendered:seed"]
    assert result.stop_reason == "converged"
    # the goal at the paper's distance (0.45 m): < 2 mm, < 0.2 deg
    assert summary["final_position_error_mm"] < 2.0
    assert summary["final_orientation_error_deg"] < 0.2
    steps = pd.read_parquet(folder / "steps.parquet")
    err = steps["src_tracking_error_px"].to_numpy()
    assert err[0] == 0.0  # initialised on the true contour
    assert 0.0 < np.median(err[1:]) < 0.5 and np.all(np.isfinite(err))
    assert summary["steps_lost"] == 0
    assert run["source"] == "rendered:seed" and run["frames"] == "frames"
    # the measured features beside the true ones: their difference is the measurement error
    s = steps[[f"s{i}" for i in range(6)]].to_numpy()
    s_true = steps[[f"s_true{i}" for i in range(6)]].to_numpy()
    assert np.allclose(s[0, :3], s_true[0, :3], atol=1e-12)  # exact contour at step 0
    assert 0 < summary["feature_error_rms"] < 5e-3


def test_the_truth_run_reaches_the_same_pose_within_the_tracking_error(book_runs):
    rendered, truth = book_runs["rendered:seed"][1][0], book_runs["truth"][1][0]
    assert truth.stop_reason == "converged"
    mm, deg = _pose_error(rendered.cam2world[-1], truth.cam2world[-1])
    # 0.1 px of tracking error at 0.45 m and f = 600 px is 0.075 mm of image-plane motion;
    # the pose from a tracked outline is a few times that
    assert mm < 2.0 and deg < 0.2


def test_the_rendered_frames_are_a_valid_dataset_that_replays_offline(book_runs, tmp_path):
    folder, (result, *_) = book_runs["rendered:seed"]
    ds = Dataset(folder / "frames")
    report = validate_dataset(ds)
    assert ds.n_frames == len(result.t_s) == report["frames"]
    assert ds.fps == pytest.approx(25.0)
    truth = pd.read_parquet(folder / "frames" / "truth.parquet")
    poses = np.stack([truth[f"cam2world_{i}{j}"] for i in range(3) for j in range(4)], 1)
    np.testing.assert_array_equal(poses.reshape(-1, 3, 4), result.cam2world[:, :3, :])
    # re-scored offline by the same tracker: same images, same errors
    from vsreplay.replay.scoring import score_dataset

    score_dataset(ds, "seed", tmp_path / "offline")
    frames = pd.read_parquet(tmp_path / "offline" / "frames.parquet")
    steps = pd.read_parquet(folder / "steps.parquet")
    np.testing.assert_allclose(frames["alignment_error_px"].to_numpy(),
                               steps["src_tracking_error_px"].to_numpy(), atol=1e-9)
    tracked = np.load(folder / "tracked_contours.npy")
    np.testing.assert_array_equal(tracked, np.load(tmp_path / "offline" / "contours.npy"))


def test_dot_tracker_finds_rendered_dots_to_a_third_of_a_pixel():
    from vsreplay.replay.dots import DotTracker

    for name in ("tetrahedron-table1", "stereo-square"):
        spec, _ = load_scenario(name, [])
        with RenderSession(spec) as s:
            for k in (0, spec.frames // 2, spec.frames - 1):
                plan = s.plan(k, s.trajectory_pose(k))
                images = s.finish(k, s.render(plan))
                row = plan.truth.row
                n = sum(1 for c in row if c.startswith("point") and c.endswith("_z"))
                true = np.array([[row[f"point{i}_u"], row[f"point{i}_v"]] for i in range(n)])
                # started 1.5 px off (a user's click), it finds the centroids
                tracker = DotTracker()
                tracker.init(true + 1.5)
                left, _ = tracker.track(images)
                assert np.max(np.linalg.norm(left - true, axis=1)) < 0.33, (name, k)


def test_ibvs_on_rendered_dots_converges(tmp_path):
    spec, base = load_servo_spec("table1-ibvs-rendered", ["control.gain=1.0",
                                                          "control.max_steps=250"])
    result, summary, _ = runs.run_to_folder(spec, base, tmp_path / "run")
    assert result.stop_reason == "converged"
    assert summary["final_position_error_mm"] < 2.0
    assert summary["final_orientation_error_deg"] < 0.3
    assert summary["tracking_error_median_px"] < 0.33


class _Breaks:
    """A tracker that starts and then raises on every image."""

    name = "breaks"

    def init(self, image, contour_px):
        pass

    def track(self, image):
        raise RuntimeError("diverged")


@pytest.mark.parametrize("on_lost, reason, steps", [("stop", "lost", 1), ("hold", "step_cap", 6)])
def test_a_tracker_that_fails_mid_servo_ends_the_run_with_its_reason(tmp_path, monkeypatch,
                                                                      on_lost, reason, steps):
    # a plug-in tracker (this module's class, by module:Factory) in the closed loop
    spec, base = load_servo_spec("book-hybrid-rendered", [
        "source='rendered:test_rendered_servo:_Breaks'", "control.max_steps=6",
        f"control.on_lost={on_lost!r}"])
    result, _, run = runs.run_to_folder(spec, base, tmp_path / "run")
    assert result.stop_reason == reason and result.steps == steps
    assert run["stop_reason"] == reason
    steps_df = pd.read_parquet(tmp_path / "run" / "steps.parquet")
    assert steps_df["src_tracker_lost"].tolist()[1:] == [1.0] * steps
    if on_lost == "hold":  # still: zero screw while lost
        assert np.all(result.screw[1:] == 0) and set(result.events[1:-1]) == {"lost_hold"}
    assert json.loads((tmp_path / "run" / "run.json").read_text())["frames"] == "frames"


def test_the_report_shows_the_rendered_views_and_the_tracking_error(book_runs, tmp_path):
    from vsreplay.reports.html import write_report

    rendered, truth = book_runs["rendered:seed"][0], book_runs["truth"][0]
    (rendered / "recording.rrd").write_bytes(b"")  # a recording beside the run: linked
    try:
        html = write_report([rendered, truth], tmp_path / "r" / "report.html").read_text()
    finally:
        (rendered / "recording.rrd").unlink()
    # 5 rendered views of the rendered run; none for the truth run
    assert html.count("data:image/jpeg;base64,") == 5
    assert html.count("Rendered views along the path") == 1
    assert html.count("tracking error along the servo path") == 1
    assert "Runs on book-clean: feature error and speeds against time" in html
    rel = os.path.relpath(rendered / "recording.rrd", tmp_path / "r")
    assert f'<a href="{rel}">' in html


def test_the_dot_trackers_first_call_reports_only_dots_it_found():
    import cv2

    from vsreplay.replay.dots import DotTracker

    img = np.full((120, 160), 200, np.uint8)
    dots = np.array([[40.0, 40.0], [120.0, 40.0], [120.0, 90.0], [40.0, 90.0]])
    for u, v in dots[:3]:  # the fourth dot is not in the image (hidden)
        cv2.circle(img, (int(u), int(v)), 4, 20, -1, cv2.LINE_AA)
    tracker = DotTracker()
    tracker.init(dots + 0.7)
    left, _ = tracker.track([img])
    assert np.all(np.isfinite(left[:3])) and np.all(np.isnan(left[3]))
    np.testing.assert_allclose(left[:3], dots[:3], atol=0.1)
    # a start far outside the image or NaN: not found, no error
    far = np.vstack([dots[:3], [[500.0, -300.0]]])
    tracker.init(far)
    left, _ = tracker.track([img])
    assert np.all(np.isnan(left[3]))
    nan = np.vstack([dots[:3], [[np.nan, np.nan]]])
    tracker.init(nan)
    left, _ = tracker.track([img])
    assert np.all(np.isnan(left[3])) and np.all(np.isfinite(left[:3]))


def test_a_discs_tracking_error_is_its_distance_to_the_rim_not_to_its_samples():
    """A disc's images do not say which point of its rim is which: a contour whose
    samples slid along the true circle has no tracking error in the servo's records
    (as in the scorer), and the sample-to-sample error is kept for other targets."""
    from types import SimpleNamespace

    from vsreplay.servo.rendered import _tracking_error

    a = np.linspace(0.0, 2 * np.pi, 128, endpoint=False)
    circle = np.column_stack([300 + 50 * np.cos(a), 200 + 50 * np.sin(a)])
    plan = SimpleNamespace(truth=SimpleNamespace(contour_uv=circle,
                                                 contour_flags=np.zeros(128, np.uint8)))
    b = a + np.deg2rad(10.0)  # slid 10 degrees along the rim
    slid = np.column_stack([300 + 50 * np.cos(b), 200 + 50 * np.sin(b)])
    # sample to sample: the chord of 10 degrees on a 50 px circle, 2 * 50 * sin(5 deg)
    assert _tracking_error(slid, plan) == pytest.approx(100 * np.sin(np.deg2rad(5)),
                                                        rel=1e-9)
    # to the curve: the polyline of 128 samples is within 50 (1 - cos(pi / 128)) px
    assert _tracking_error(slid, plan, symmetric=True) < 50 * (1 - np.cos(np.pi / 128)) + 1e-9
