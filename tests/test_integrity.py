"""The seed tracker's integrity tests (vsreplay.replay.integrity): the appearance test
against homographies known exactly, the windowed NIS test against the chi-square law, and
the box scenario whose contour slides onto the silhouette against the truth."""

import cv2
import numpy as np
import pytest
from scipy import stats

from vsreplay.dataset import open_dataset
from vsreplay.geometry.homography import apply_homography
from vsreplay.replay import integrity
from vsreplay.replay.evaluation import frame_table
from vsreplay.replay.registry import make_tracker_factory
from vsreplay.replay.runner import run_tracker
from vsreplay.synth.generate import generate
from vsreplay.synth.scenarios import load_scenario

# ----------------------------------------------------------------------------- synthetic


def _print(rng, w=640, h=480):
    """A printed page: smooth random blotches (noise blurred by 2 px, spread 40 levels)."""
    noise = cv2.GaussianBlur(rng.normal(0.0, 1.0, (h, w)).astype(np.float32), (0, 0), 2.0)
    return np.clip(128.0 + 40.0 * noise / noise.std(), 0, 255).astype(np.uint8)


def _warp(img, H):
    return cv2.warpPerspective(img, H, img.shape[::-1], flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)


OUTLINE = np.array([[220.0, 140.0], [420.0, 140.0], [420.0, 340.0], [220.0, 340.0]])


def _outline(n=128):
    t = np.linspace(0, 4, n, endpoint=False)
    i = np.floor(t).astype(int)
    f = (t - i)[:, None]
    return (1 - f) * OUTLINE[i] + f * OUTLINE[(i + 1) % 4]


@pytest.fixture(scope="module")
def page():
    rng = np.random.default_rng(7)
    img = _print(rng)
    return img, integrity.appearance_template(img, _outline(), 1.0)


# a perspective change of the page: its left side 4 px right, its right side 10 px
TRUE_H = cv2.getPerspectiveTransform(
    OUTLINE.astype(np.float32),
    (OUTLINE + np.array([[4.0, 2.0], [10.0, 5.0], [10.0, 1.0], [4.0, -2.0]])).astype(
        np.float32))


def _right_side_off(px):
    """A homography whose image of the outline has its right side ``px`` further right
    than TRUE_H's (the left side where it is)."""
    moved = apply_homography(TRUE_H, OUTLINE) + np.array([[0.0, 0.0], [px, 0.0], [px, 0.0],
                                                          [0.0, 0.0]])
    return cv2.getPerspectiveTransform(OUTLINE.astype(np.float32), moved.astype(np.float32))


def test_the_right_homography_passes_and_a_plain_target_abstains(page):
    img, tmpl = page
    assert tmpl is not None and len(tmpl.centres) >= 20
    frame = _warp(img, TRUE_H)
    H_true, rms, found = integrity.appearance_check(tmpl, frame, TRUE_H)
    assert found >= 0.9 * len(tmpl.centres)
    assert H_true is None and rms == 0.0  # most cells moved by less than a third of 4 px
    flat = np.full_like(img, 128)
    assert integrity.appearance_template(flat, _outline(), 1.0) is None


@pytest.mark.parametrize("off_px", [2.0, 4.0, 8.0])
def test_a_slid_side_is_measured_and_the_true_homography_found(page, off_px):
    img, tmpl = page
    frame = _warp(img, TRUE_H)
    wrong = _right_side_off(off_px)
    true_rms = integrity.outline_rms(wrong, TRUE_H, tmpl.outline)
    H_true, rms, _ = integrity.appearance_check(tmpl, frame, wrong)
    if off_px < 3.0:  # most cells moved by less than 1 px: no fit, and nothing to fire
        assert H_true is None and rms == 0.0 and true_rms < 3.0
        return
    assert H_true is not None
    # the estimate within 0.5 px of the outline's true RMS distance; the homography found
    # puts the outline within 0.3 px of the truth's
    assert abs(rms - true_rms) < 0.5, (rms, true_rms)
    assert integrity.outline_rms(H_true, TRUE_H, tmpl.outline) < 0.3


def test_lighting_alone_changes_nothing(page):
    """Exposure, an offset and a shadow's band over a third of the page: the cells stay
    where they are (estimate below 1 px), and do not fire."""
    img, tmpl = page
    frame = _warp(img, TRUE_H).astype(np.float32) * 0.55 + 20.0
    frame[:, 300:380] *= 0.6  # a shadow's band
    frame = np.clip(frame, 0, 255).astype(np.uint8)
    _, rms, found = integrity.appearance_check(tmpl, frame, TRUE_H)
    assert found >= 0.5 * len(tmpl.centres) and rms < 1.0


def test_an_occluded_half_abstains_rather_than_fires(page):
    img, tmpl = page
    frame = _warp(img, TRUE_H)
    frame[:, 320:] = 90  # a plain occluder over the right half
    _, found = integrity.appearance_shift(tmpl, frame, TRUE_H)
    where = apply_homography(TRUE_H @ np.linalg.inv(tmpl.T), tmpl.centres.astype(float))
    assert not found[where[:, 0] > 335].any()  # the hidden cells are not found
    _, rms, _ = integrity.appearance_check(tmpl, frame, TRUE_H)
    assert rms < 1.0


# ----------------------------------------------------------------------------- NIS


@pytest.mark.parametrize("dof", [100, 640, 5000])
def test_chi2_upper_is_the_chi_square_quantile(dof):
    z = stats.norm.isf(1e-3)
    assert integrity.chi2_upper(dof, z) == pytest.approx(stats.chi2.ppf(1 - 1e-3, dof),
                                                         rel=1e-3)


def test_the_nis_window_fires_at_its_rate_and_on_a_rise():
    """A consistent filter whose NIS is chi-square at a scale of 0.2 (its noise model
    five times the truth's variance): at alpha = 0.01, between 0.1 % and 4 % of 2000
    windows fire (0.01 is one window's rate at the true scale; the scale's estimate, a
    median of 20 frames, is itself off by about 3 %, which moves the bound of 1000 dof by
    a third of its margin); the NIS doubled after frame 100 fires by frame 110."""
    rng = np.random.default_rng(3)
    dof = 100
    w = integrity.NisWindow(window=10, calibration=20, alpha=0.01)
    fired = [w.add(0.2 * rng.chisquare(dof), dof) for _ in range(2030)]
    assert not any(fired[:29])  # calibration, then a full window first
    assert 0.001 <= np.mean(fired[29:]) <= 0.04
    w = integrity.NisWindow(window=10, calibration=20, alpha=0.01)
    nis = [0.2 * rng.chisquare(dof) * (2.0 if k >= 100 else 1.0) for k in range(200)]
    first = next(k for k in range(200) if w.add(nis[k], dof))
    assert 100 <= first <= 110
    assert not w.add(None, 0) and not w.add(float("nan"), 10)


# ----------------------------------------------------------------------------- scenarios


def _run(ds, tracker):
    rows, contours = run_tracker(make_tracker_factory(tracker, ds.fps), ds)
    return frame_table(ds, rows, contours)


def _longest_wrong(df, px=5.0):
    bad = (df["status"].to_numpy() == "tracking") & (df["corner_rms_px"].to_numpy() > px)
    longest = run = 0
    for b in bad:
        run = run + 1 if b else 0
        longest = max(longest, run)
    return longest


@pytest.fixture(scope="module", params=["box-turn", "box-turn-shake"])
def box(request, tmp_path_factory):
    spec, path = load_scenario(request.param)
    out = tmp_path_factory.mktemp(request.param) / "d"
    return open_dataset(generate(spec, out, base_dir=path.parent))


def test_the_box_scenario_slides_without_the_tests(box):
    """The scene reproduces the defect: without integrity the contour stays "tracking"
    for more than 10 frames with the corner RMS error above 5 px."""
    assert _longest_wrong(_run(box, "seed?integrity=false")) > 10


def test_on_the_box_the_appearance_test_fires_within_3_frames_of_the_truth(box):
    """Reporting only (the contour not moved): the first frame the appearance test fires
    is within 3 frames of the truth's first frame with a corner RMS above 5 px; after it,
    no frame above 5 px is reported tracking."""
    df = _run(box, "seed?integrity_relocate=false")
    bad = np.flatnonzero(df["corner_rms_px"].to_numpy() > 5.0)
    fired = np.flatnonzero(df["lost_reason"].to_numpy() == "appearance")
    assert len(bad) and len(fired)
    assert abs(int(fired[0]) - int(bad[0])) <= 3, (fired[0], bad[0])
    assert _longest_wrong(df) <= 3


def test_on_the_box_the_tracker_never_tracks_on_the_wrong_edges(box):
    """The default: at most 3 consecutive frames "tracking" with a corner RMS above 5 px,
    and the mean corner RMS below 2 px (it moves back to the face)."""
    df = _run(box, "seed")
    assert _longest_wrong(df) <= 3
    assert df["corner_rms_px"].mean() < 2.0
    assert set(df.loc[df["status"] == "lost", "lost_reason"]) <= {"appearance"}


def test_lighting_alone_raises_no_alarm(tmp_path):
    """book-lighting-drift: exposure and white balance drift and a passing shadow; the
    tracker never reports lost, and no frame is a failure."""
    spec, path = load_scenario("book-lighting-drift")
    ds = open_dataset(generate(spec, tmp_path / "d", base_dir=path.parent))
    df = _run(ds, "seed")
    assert (df.loc[df["event"] == "track", "status"] == "tracking").all()
    assert not df["failure"].any()


def test_the_lost_reason_crosses_trax_as_a_property():
    from vsreplay.replay.api import LOST, TrackStep
    from vsreplay.replay.trax_client import _reason_text
    from vsreplay.replay.trax_server import step_properties

    step = TrackStep(None, None, LOST, lost_reason="appearance")
    assert step_properties(step)["lost_reason"] == "appearance"
    assert "lost_reason" not in step_properties(TrackStep(None, None))
    assert _reason_text("appearance") == "appearance"
    assert _reason_text("edges\nand more") == "edges"
    assert _reason_text("a\x07b" + "x" * 60) == "ab" + "x" * 38
    assert _reason_text("") is None and _reason_text(None) is None


@pytest.mark.parametrize(("field", "value", "message"), [
    ("integrity_fire_px", 0.0, "integrity_fire_px: expected px > 0, got 0.0"),
    ("integrity_min_ncc", 1.0, "integrity_min_ncc: expected an NCC in (-1, 1), got 1.0"),
    ("integrity_min_cells", 3, "integrity_min_cells: expected an integer >= 6"),
    ("integrity_nis_window", 0, "integrity_nis_window: expected an integer >= 1 (frames)"),
    ("integrity_nis_alpha", 1.5, "integrity_nis_alpha: expected a probability in (0, 1)"),
])
def test_the_integrity_settings_are_checked(field, value, message):
    from vsreplay.replay.shape_config import ShapeTrackerConfig

    with pytest.raises(ValueError) as err:
        ShapeTrackerConfig(**{field: value})
    assert message in str(err.value)


def test_a_bad_integrity_option_is_exit_2_naming_it(small_book, tmp_path, capsys):
    from vsreplay.cli import main

    out = tmp_path / "runs"
    assert main(["score", str(small_book), "--tracker", "seed?integrity_fire_px=-1",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "integrity_fire_px: expected px > 0, got -1" in err
    assert not out.exists()
