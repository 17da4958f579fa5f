"""Metrics against hand values; the runner and the score command end to end."""

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import make_dataset

from vsreplay.cli import main
from vsreplay.dataset import open_dataset
from vsreplay.replay import metrics
from vsreplay.replay.api import TrackStep
from vsreplay.replay.evaluation import frame_table, summarize
from vsreplay.replay.runfolder import read_run
from vsreplay.replay.runner import FailureProtocol, run_tracker
from vsreplay.replay.scoring import score_dataset


def test_contour_to_curve_error_hand_values():
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    curve = np.vstack([np.linspace(a, b, 20, endpoint=False)
                       for a, b in zip(square, np.roll(square, -1, axis=0), strict=True)])
    pts = np.array([[5.0, -1.0], [11.0, 5.0], [5.0, 5.0], [12.0, 13.0]])
    # distances: 1, 1, 5 (centre), |(2, 3)| to the corner (10, 10)
    assert metrics.contour_to_curve_error(pts, curve) == pytest.approx(
        (1 + 1 + 5 + np.hypot(2, 3)) / 4, abs=1e-12)
    flags = np.zeros(len(curve), np.uint8)
    flags[20:40] = 1  # hide the right edge: (11, 5) is now nearest to the corners
    assert metrics.contour_to_curve_error(pts[1:2], curve, flags) == pytest.approx(
        np.hypot(1, 5), abs=1e-12)


def test_small_metric_functions():
    assert metrics.corner_errors(np.zeros((4, 2)), [[3, 4], [0, 0], [0, 0], [0, 0]]) == (
        pytest.approx(2.5), pytest.approx(1.25))
    p = metrics.precision_curve([0.5, 1.5, 3.0, np.nan])
    assert p == {1.0: 0.25, 2.0: 0.5, 5.0: 0.75, 15.0: 0.75}
    # 25 fps = 40 ms period: a 100 ms step makes the next two arrivals (40, 80) drop
    assert metrics.realtime_drops([100, 10, 10, 10], 25.0) == 2
    assert metrics.recovery_frames([0, 0.5, 0.5, 0, 0, 0], [0, 9, 9, 5, 1, 0]) == [1]
    assert metrics.loss_detection([True, True, False, False], [True, False, True, False]) == (
        0.5, 0.5)
    from scipy.stats import chi2

    inside = chi2.ppf(0.5, 10)
    assert metrics.chi2_fraction_inside([inside, 1e6], [10, 10]) == 0.5


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("score")
    return open_dataset(make_dataset(root, "book-clean", [
        "frames=12", "camera.width=320", "camera.height=240", "camera.fx=300.0",
        "camera.fy=300.0"]))


def test_seed_tracker_on_a_clean_book(tiny, tmp_path):
    run = score_dataset(tiny, "seed", tmp_path / "seed")
    s = {k: v["value"] for k, v in run["summary"].items()}
    assert s["failures"] == 0
    assert s["contour_error_mean_px"] < 0.3  # measured 0.21 px at 320x240 (0.1 at 640x480)
    assert s["corner_rms_mean_px"] < 0.4  # measured 0.21 px
    assert s["precision_at_2px"] == 1.0
    assert run["summary"]["contour_error_mean_px"]["unit"] == "px"
    again, df = read_run(tmp_path / "seed")
    assert again["summary"] == run["summary"] and len(df) == 12
    assert set(run["stage_timing_ms"]) >= {"predict_ms", "measure_ms", "update_ms", "match_ms"}


class _Diverging:
    """Reports its init contour once (wrong: the camera moves), then raises."""

    name = "bad"

    def init(self, image, contour_px):
        self.c, self.k = np.asarray(contour_px, float), 0

    def track(self, image):
        self.k += 1
        if self.k == 2:
            raise FloatingPointError("diverged")
        return TrackStep(self.c + 25.0, None)


def test_diverging_trackers_are_failures_not_crashes(tiny):
    rows, contours = run_tracker(_Diverging, tiny, FailureProtocol(fail_px=10.0, skip=2))
    df = frame_table(tiny, rows, contours)
    assert df["event"].tolist() == ["init", "track", "skip", "skip", "init", "track", "skip",
                                    "skip", "init", "track", "skip", "skip"]
    assert df["failure"].tolist() == [e == "track" for e in df["event"]]
    assert (df["error_raised"] == "").all()  # the 25 px offset fails before the raise
    s = summarize(df, 25.0)
    assert s["failures"] == 3
    assert s["failures_per_100_frames"] == pytest.approx(100 * 3 / 6)


def test_a_tracker_that_raises_is_a_failure(tiny):
    class Raising(_Diverging):
        def track(self, image):
            raise FloatingPointError("diverged")

    rows, _ = run_tracker(Raising, tiny, FailureProtocol(skip=0))
    assert [r["failure"] for r in rows[1:3]] == [True, False]  # frame 2 is an init
    assert rows[1]["error_raised"] == "FloatingPointError: diverged"


def test_score_cli_bad_inputs(tiny, tmp_path, capsys):
    assert main(["score", str(tiny.path), "--tracker", "nope", "--out", str(tmp_path)]) == 2
    assert "--tracker 'nope': no such tracker; known: seed, " in capsys.readouterr().err
    init = tmp_path / "init.txt"
    init.write_text("1 2\n3 4\n5 6\n")
    rc = main(["score", "--images", str(tiny.path), "--init", str(init)])
    assert rc == 2 and "expected a contour enclosing an area" in capsys.readouterr().err
    init.write_text("1 2\n3 x\n5 6\n7 8\n")
    rc = main(["score", "--images", str(tiny.path), "--init", str(init)])
    assert rc == 2 and "init.txt:2: expected 2 numbers 'u v'" in capsys.readouterr().err


def test_score_cli_rejects_a_dataset_that_fails_validation(book_copy, tmp_path, capsys):
    p = book_copy / "frames/000001.png"
    p.write_bytes(p.read_bytes()[:500])
    rc = main(["score", str(book_copy), "--out", str(tmp_path / "runs")])
    assert rc == 2 and "frames/000001.png (frame 1): truncated" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_external_results_score_like_a_tracker(tiny, tmp_path, capsys):
    # a perfect external tracker: the true corners of every frame
    table = tiny.truth()
    lines = [" ".join(f"{table[f'corner{i}_{c}'][k]:.6f}" for i in range(4) for c in "uv")
             for k in range(tiny.n_frames)]
    lines[5] = " ".join(["nan"] * 8)  # no estimate in frame 5: a failure
    res = tmp_path / "mine.txt"
    res.write_text("\n".join(lines) + "\n")
    rc = main(["score", str(tiny.path), "--external", str(res), "--name", "mine",
               "--out", str(tmp_path / "runs")])
    assert rc == 0
    run, df = read_run(tmp_path / "runs" / "book-clean" / "mine")
    assert run["tracker"]["config"]["sha256"] and run["protocol"]["reinit"].startswith("none")
    assert df["failure"].tolist() == [k == 5 for k in range(tiny.n_frames)]
    assert np.nanmax(df["corner_rms_px"]) < 1e-5  # corners to 6 decimals
    # a file with the wrong number of records is bad input
    res.write_text("\n".join(lines[:-1]) + "\n")
    assert main(["score", str(tiny.path), "--external", str(res)]) == 2
    assert "11 records for 12 frames" in capsys.readouterr().err


def test_seed_tracker_says_lost_and_recovers(tiny):
    from vsreplay.replay.shape_tracker import ShapeTracker, ShapeTrackerConfig

    uv, _ = tiny.contours()
    frames = list(tiny.frames())
    tr = ShapeTracker(ShapeTrackerConfig(fps=tiny.fps))
    tr.init(frames[0].image, uv[0])
    statuses, errors = [], []
    sequence = [frames[1], frames[2]] + [None] * 3 + frames[3:]
    for f in sequence:  # three black frames: the target is gone, then back
        image = np.zeros_like(frames[0].image) if f is None else f.image
        step = tr.track(image)
        statuses.append(step.status)
        if f is not None:
            errors.append(float(np.mean(np.linalg.norm(step.contour_px - uv[f.index], axis=1))))
    assert statuses[:2] == ["tracking", "tracking"]
    assert statuses[2:5] == ["lost"] * 3  # it knows
    assert statuses[-1] == "tracking" and errors[-1] < 0.5  # and re-acquires (px)


def test_score_a_plain_image_folder(tiny, tmp_path):
    import shutil

    rec = tmp_path / "recording"
    (rec / "frames").mkdir(parents=True)
    table = tiny.truth()
    for k in range(tiny.n_frames):
        shutil.copy(tiny.frame_path(k), rec / "frames" / f"img{k:03d}.png")
    (rec / "corners.txt").write_text("\n".join(
        " ".join(f"{table[f'corner{i}_{c}'][k]:.6f}" for i in range(4) for c in "uv")
        for k in range(tiny.n_frames)) + "\n")
    uv, _ = tiny.contours()
    init = tmp_path / "init.txt"
    init.write_text("\n".join(f"{u:.6f} {v:.6f}" for u, v in uv[0][::8]) + "\n")
    assert main(["score", "--images", str(rec), "--init", str(init), "--tracker", "seed",
                 "--out", str(tmp_path / "runs")]) == 0
    run, df = read_run(tmp_path / "runs" / "recording" / "seed")
    assert run["dataset"]["kind"] == "image folder" and len(df) == tiny.n_frames
    # the corners were only given as truth: they are scored, to well under a pixel
    assert run["summary"]["corner_rms_mean_px"]["value"] < 0.5
    assert run["summary"]["time_median_ms"]["unit"] == "ms"


def test_two_datasets_of_one_scenario_keep_their_own_runs(tiny, tmp_path, capsys):
    import shutil

    other = tmp_path / "second"
    shutil.copytree(tiny.path, other)
    rc = main(["score", str(tiny.path), str(other), "--tracker", "klt",
               "--out", str(tmp_path / "runs")])
    assert rc == 0
    card = json.loads((tmp_path / "runs" / "scorecard.json").read_text())
    paths = sorted(Path(r["path"]).relative_to(tmp_path / "runs").as_posix()
                   for r in card["runs"])
    assert paths == ["book-clean/klt", "second/klt"]  # each dataset's folder name
    assert "second" in capsys.readouterr().out  # the table names each run by it
    # two datasets whose folders share a name would share run folders: bad input
    clash = tmp_path / "elsewhere" / "book-clean"
    shutil.copytree(tiny.path, clash)
    rc = main(["score", str(tiny.path), str(clash), "--tracker", "klt",
               "--out", str(tmp_path / "runs2")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "same folder 'book-clean'" in err and str(clash) in err
    assert not (tmp_path / "runs2").exists()  # before any work
