"""Baseline trackers (ECC, ORB/SIFT, KLT) on synthetic planar sequences with a known truth.

Frame k shows a textured planar target warped by a known homography G_k (initialisation
image -> frame k, G_0 = I) over a static textured background, composited with an
anti-aliased mask. ``cv2.warpPerspective(src, G)`` gives ``dst(x) = src(G^-1 x)``, so a
point p of the target in frame 0 is at G_k p in frame k; the reference corners are
computed with ``cv2.perspectiveTransform`` (independent of the code under test).

Measured on this machine (OpenCV 5.1, sequence seed 0, 320x240, 9 tracked frames, max over
frames and the 4 corners of |error| per coordinate): ecc 0.021 px, orb 0.38 px, sift
0.13 px, klt 0.17 px (drifting: 0.015 px at frame 1). Over seeds 0-9 the maxima are ecc
0.013-0.029, orb 0.37-0.62, sift 0.09-0.24 and klt 0.14-0.44 px: ORB's 0.5 px bound holds
for this sequence, not for every texture (its keypoints are integer pixels of pyramid
levels). Without the least-squares refits after RANSAC (``refits=0``) orb reaches 1.41 px.
"""

import cv2
import numpy as np
import pytest

from vsreplay.geometry.homography import apply_homography
from vsreplay.replay.api import LOST, TRACKING
from vsreplay.replay.baselines import (
    BASELINES,
    EccTracker,
    FeatureTracker,
    KltTracker,
    SiftTracker,
    fit_homography,
    homography_at_scale,
    is_degenerate,
    make_baseline,
    polygon_mask,
    scale_matrix,
)

W, H = 320, 240
NAMES = ["ecc", "orb", "sift", "klt"]
# max corner error bound, px, on the seed-0 sequence (measured value in the comment)
BOUND = {"ecc": 0.1,  # 0.021
         "orb": 0.5,  # 0.38
         "sift": 0.5,  # 0.13
         "klt": 0.5}  # 0.17


def _texture(rng, h, w, sigma):
    """Smoothed uniform noise plus anti-aliased discs and rectangles, float64 (h, w)."""
    img = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)), (0, 0), sigma)
    img = (img - img.min()) / (img.max() - img.min()) * 160 + 48
    for _ in range(25):
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        col = float(rng.integers(0, 256))
        if rng.random() < 0.5:
            cv2.circle(img, c, int(rng.integers(4, max(5, w // 12))), col, -1, cv2.LINE_AA)
        else:
            d = rng.integers(5, max(6, w // 10), 2)
            cv2.rectangle(img, c, (c[0] + int(d[0]), c[1] + int(d[1])), col, -1, cv2.LINE_AA)
    return cv2.GaussianBlur(img, (0, 0), 0.8)


def _quad(w, h):
    return np.array([[0.25 * w, 0.25 * h], [0.75 * w, 0.23 * h],
                     [0.78 * w, 0.75 * h], [0.22 * w, 0.77 * h]])


def _motion(quad, t, w):
    """G(t): rotation 8t deg, zoom 1 + 0.08t about the centre, shift, perspective."""
    c = quad.mean(axis=0)
    a = np.deg2rad(8 * t)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    k = w / 320
    persp = np.array([[3, -2], [-3, 1], [2, 3], [-2, -2]]) * t * k
    dst = (quad - c) @ R.T * (1 + 0.08 * t) + c + np.array([14, -8]) * t * k + persp
    return cv2.getPerspectiveTransform(quad.astype(np.float32), dst.astype(np.float32))


def _frame(target, background, quad, G):
    """uint8 frame: ``target`` warped by ``G`` inside the warped quad, over ``background``."""
    h, w = background.shape
    warped = cv2.warpPerspective(target, G, (w, h))
    inside = np.zeros((h, w))
    cv2.fillPoly(inside, [np.round(quad * 16).astype(np.int32)], 1.0, cv2.LINE_AA, 4)
    alpha = cv2.warpPerspective(inside, G, (w, h))
    return np.clip(np.round(alpha * warped + (1 - alpha) * background), 0, 255).astype(np.uint8)


def make_sequence(w=W, h=H, n=10, seed=0, motion=_motion):
    """(frames list of uint8 (h, w), quad (4, 2) px, truths list of (3, 3) G_k)."""
    rng = np.random.default_rng(seed)
    target, background = _texture(rng, h, w, 1.5), _texture(rng, h, w, 2.5)
    quad = _quad(w, h)
    truths = [np.asarray(motion(quad, k / (n - 1), w), dtype=np.float64) for k in range(n)]
    return [_frame(target, background, quad, G) for G in truths], quad, truths


@pytest.fixture(scope="module")
def sequence():
    return make_sequence()


def _corners(G, quad):
    return cv2.perspectiveTransform(quad.reshape(-1, 1, 2), np.asarray(G)).reshape(-1, 2)


def _run(tracker, frames, quad):
    tracker.init(frames[0], quad)
    return [tracker.track(f) for f in frames[1:]]


def _dense(quad, per_edge=10):
    """The quad's outline sampled with ``per_edge`` points per edge, (4 per_edge, 2)."""
    t = np.arange(per_edge)[:, None] / per_edge
    edges = zip(quad, np.roll(quad, -1, axis=0), strict=True)
    return np.vstack([a + t * (b - a) for a, b in edges])


# --- accuracy and output contract --------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_tracker_recovers_the_target_corners(sequence, name):
    frames, quad, truths = sequence
    steps = _run(make_baseline(name), frames, quad)
    assert [s.status for s in steps] == [TRACKING] * len(steps)
    errors = [np.abs(s.contour_px - _corners(G, quad)).max()
              for s, G in zip(steps, truths[1:], strict=True)]
    assert max(errors) < BOUND[name], errors


@pytest.mark.parametrize("name", NAMES)
def test_step_contour_is_the_init_contour_mapped_by_the_homography(sequence, name):
    frames, quad, _ = sequence
    contour = _dense(quad)
    for step in _run(make_baseline(name), frames[:5], contour):
        assert step.contour_px.shape == contour.shape and step.contour_px.dtype == np.float64
        np.testing.assert_allclose(step.contour_px, apply_homography(step.homography, contour),
                                   rtol=0, atol=1e-12)
        assert step.homography.shape == (3, 3) and step.homography[2, 2] == 1.0


@pytest.mark.parametrize("name,stages", [("ecc", {"pyramid", "ecc", "check"}),
                                         ("orb", {"detect", "match", "ransac"}),
                                         ("sift", {"detect", "match", "ransac"}),
                                         ("klt", {"flow", "ransac", "redetect"})])
def test_timings_name_every_stage_in_ms(sequence, name, stages):
    frames, quad, _ = sequence
    for step in _run(make_baseline(name), frames[:3], quad):
        assert set(step.timings_ms) == stages
        assert all(isinstance(v, float) and 0.0 <= v < 5e3 for v in step.timings_ms.values())


@pytest.mark.parametrize("name", NAMES)
def test_trackers_are_deterministic(sequence, name):
    frames, quad, _ = sequence
    first = [s.homography for s in _run(make_baseline(name), frames, quad)]
    second = [s.homography for s in _run(make_baseline(name), frames, quad)]
    np.testing.assert_array_equal(np.array(first), np.array(second))


def test_rgb_and_gray_images_give_the_same_estimate(sequence):
    frames, quad, _ = sequence
    rgb = [np.repeat(f[:, :, None], 3, axis=2) for f in frames[:3]]
    gray_steps, rgb_steps = (_run(EccTracker(), fs, quad) for fs in (frames[:3], rgb))
    for a, b in zip(gray_steps, rgb_steps, strict=True):
        np.testing.assert_array_equal(a.homography, b.homography)


# --- lost -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_noise_and_black_frames_are_lost_with_the_last_estimate(sequence, name):
    frames, quad, _ = sequence
    tracker = make_baseline(name)
    tracker.init(frames[0], quad)
    good = [tracker.track(f) for f in frames[1:4]][-1]
    assert good.status == TRACKING
    noise = np.random.default_rng(7).integers(0, 256, frames[0].shape, dtype=np.uint8)
    for bad in (noise, np.zeros_like(noise)):
        step = tracker.track(bad)
        assert step.status == LOST
        np.testing.assert_array_equal(step.homography, good.homography)
        np.testing.assert_array_equal(step.contour_px, good.contour_px)


@pytest.mark.parametrize("name", ["ecc", "orb", "sift"])
def test_tracking_resumes_after_a_lost_frame(sequence, name):
    # ECC restarts from the last estimate, the feature trackers re-detect from scratch;
    # KLT has no re-localisation (see its Notes), so it is not in this list.
    frames, quad, truths = sequence
    tracker = make_baseline(name)
    tracker.init(frames[0], quad)
    tracker.track(frames[1])
    assert tracker.track(np.zeros_like(frames[0])).status == LOST
    step = tracker.track(frames[2])
    assert step.status == TRACKING
    assert np.abs(step.contour_px - _corners(truths[2], quad)).max() < BOUND[name]


def test_ecc_below_min_cc_is_lost(sequence):
    frames, quad, _ = sequence
    # measured correlation coefficients on this sequence: 0.9996-0.9999
    steps = _run(EccTracker(min_cc=0.99999), frames[:3], quad)
    assert [s.status for s in steps] == [LOST, LOST]
    np.testing.assert_array_equal(steps[-1].homography, np.eye(3))


def test_ecc_non_convergence_is_caught(sequence, monkeypatch):
    frames, quad, _ = sequence
    tracker = EccTracker()
    tracker.init(frames[0], quad)

    def fail(*args):
        raise cv2.error("synthetic non-convergence")

    monkeypatch.setattr(cv2, "findTransformECCWithMask", fail)
    step = tracker.track(frames[1])
    assert step.status == LOST and np.isnan(tracker.last_cc)
    np.testing.assert_array_equal(step.homography, np.eye(3))


def test_degenerate_homographies_are_rejected():
    quad = _quad(W, H)
    d1, d2 = quad[2] - quad[0], quad[3] - quad[1]
    area0 = 0.5 * abs(d1[0] * d2[1] - d1[1] * d2[0])  # half the cross product of the diagonals
    assert not is_degenerate(np.eye(3), quad, area0)
    assert is_degenerate(np.diag([-1.0, 1.0, 1.0]), quad, area0)  # reflection
    assert is_degenerate(np.diag([3.5, 3.5, 1.0]), quad, area0)  # area x 12.25
    assert is_degenerate(np.diag([0.3, 0.3, 1.0]), quad, area0)  # area / 11.1
    assert not is_degenerate(np.diag([3.0, 3.0, 1.0]), quad, area0)  # area x 9
    assert is_degenerate(np.full((3, 3), np.nan), quad, area0)


def test_klt_redetects_with_init_coordinates_through_the_inverse_homography(sequence):
    frames, quad, truths = sequence
    tracker = KltTracker()
    tracker.init(frames[0], quad)
    tracker.track(frames[1])
    n_init = tracker.n_points
    # lose three quarters of the points (as an occlusion would), then track one more frame
    tracker._pts, tracker._pts0 = tracker._pts[::4], tracker._pts0[::4]
    kept = tracker.n_points  # the survivors of the next step come first, at most ``kept``
    step = tracker.track(frames[2])
    assert step.status == TRACKING and tracker.n_points > n_init // 2
    new_cur, new_init = tracker._pts[kept:], tracker._pts0[kept:]
    assert len(new_cur) > 50
    # their initialisation coordinates are where the truth puts them, up to the error of the
    # homography fitted to the remaining quarter of the points (measured max 0.10 px)
    truth = cv2.perspectiveTransform(new_init.reshape(-1, 1, 2), truths[2]).reshape(-1, 2)
    np.testing.assert_allclose(truth, new_cur, rtol=0, atol=0.25)
    rows, cols = np.round(new_init[:, ::-1]).astype(int).T
    assert polygon_mask(frames[0].shape, quad)[rows, cols].all()


@pytest.mark.parametrize("name", NAMES)
def test_a_contour_without_area_is_rejected(sequence, name):
    frames, _, _ = sequence
    with pytest.raises(ValueError, match="no area"):
        make_baseline(name).init(frames[0], [[10.0, 10.0], [50.0, 50.0], [90.0, 90.0]])


# --- ECC specifics ----------------------------------------------------------------------

def _shift(quad, t, w):
    return np.array([[1.0, 0.0, 6.0 * t], [0.0, 1.0, -4.0 * t], [0.0, 0.0, 1.0]])


def test_ecc_homography_maps_the_init_image_to_the_current_one():
    # the target moves by (+6, -4) px: findTransformECC's warp (template -> input) is H itself
    frames, quad, truths = make_sequence(n=2, motion=_shift)
    step = _run(EccTracker(), frames, quad)[0]
    np.testing.assert_allclose(step.homography, truths[1], atol=1e-3)  # measured 3e-6
    assert step.homography[0, 2] > 5.9 and step.homography[1, 2] < -3.9


def _big_motion(quad, t, w):
    """One step of ~27 px (x) and ~22 px (y) at the corners, 2.4 deg rotation, 2.4 % zoom."""
    return np.array([[1.0, 0.0, 18.0 * t], [0.0, 1.0, -10.8 * t], [0.0, 0.0, 1.0]]) @ _motion(
        quad, 0.3 * t, w)


def test_ecc_pyramid_handles_a_large_step():
    frames, quad, truths = make_sequence(n=2, motion=_big_motion)
    errors = {}
    for levels in (1, 3):
        step = _run(EccTracker(levels=levels), frames, quad)[0]
        errors[levels] = np.abs(step.contour_px - _corners(truths[1], quad)).max()
    assert errors[3] < 0.1  # measured 0.012
    # a single level converges elsewhere (measured 18.9 px, with a correlation of 0.88,
    # which min_cc=0.5 accepts): the pyramid is what finds the step
    assert errors[1] > 1.0


def test_ecc_needs_the_template_mask_api(sequence, monkeypatch):
    monkeypatch.delattr(cv2, "findTransformECCWithMask")
    frames, quad, _ = sequence
    with pytest.raises(RuntimeError, match="findTransformECCWithMask"):
        EccTracker().init(frames[0], quad)


def test_scale_matrix_follows_the_resize_pixel_centre_convention():
    # cv2.resize by 1/2 (area) averages 2x2 blocks: level pixel i is the centre of full
    # resolution pixels 2i and 2i+1, i.e. full-resolution coordinate 2i + 0.5
    img = np.random.default_rng(0).uniform(0, 255, (8, 8)).astype(np.float32)
    small = cv2.resize(img, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    np.testing.assert_allclose(small[1, 2], img[2:4, 4:6].mean(), rtol=1e-6)
    np.testing.assert_allclose(apply_homography(scale_matrix(0.5), [[4.5, 2.5]]), [[2.0, 1.0]])
    np.testing.assert_allclose(apply_homography(scale_matrix(0.25), [[1.5, 5.5]]), [[0.0, 1.0]])


def test_homography_at_scale_commutes_with_resizing():
    # resize(warp(I, G)) == warp(resize(I), S G S^-1) away from the borders, up to
    # resampling; leaving out the half-pixel offset of S shifts the image by 0.075 px
    # (measured RMS residuals, gray levels of 0..255: 0.08 with the offset, 0.71 without)
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (240, 320)), (0, 0), 10.0)
    img = ((img - img.min()) / (img.max() - img.min()) * 255).astype(np.float32)
    G = np.array([[0.7, 0.0, 40.0], [0.0, 0.7, 30.0], [0.0, 0.0, 1.0]])
    s = 0.5
    ref = cv2.resize(cv2.warpPerspective(img, G, (320, 240)), None, fx=s, fy=s,
                     interpolation=cv2.INTER_AREA)
    small = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    naive = np.diag([s, s, 1.0]) @ G @ np.diag([1 / s, 1 / s, 1.0])
    inner = (slice(20, 100), slice(20, 140))

    def residual(Gs):
        return np.sqrt(np.mean((cv2.warpPerspective(small, Gs, (160, 120)) - ref)[inner] ** 2))

    assert residual(homography_at_scale(G, s)) < 0.15
    assert residual(naive) > 0.5


# --- robust fit ---------------------------------------------------------------------------

def test_fit_homography_recovers_a_known_homography_despite_outliers():
    rng = np.random.default_rng(3)
    G = np.array([[1.1, 0.05, 12.0], [-0.03, 0.95, -7.0], [2e-4, -1e-4, 1.0]])
    src = rng.uniform(0, 300, (200, 2))
    dst = cv2.perspectiveTransform(src.reshape(-1, 1, 2), G).reshape(-1, 2)
    dst[:60] += rng.uniform(10, 40, (60, 2)) * rng.choice([-1, 1], (60, 2))
    Hf, inliers = fit_homography(src, dst, 1.0)
    np.testing.assert_allclose(Hf, G, rtol=1e-7, atol=1e-9)
    np.testing.assert_array_equal(inliers, np.arange(200) >= 60)


# --- registry -----------------------------------------------------------------------------

def test_registry_builds_each_baseline():
    assert set(BASELINES) == set(NAMES)
    kinds = {"ecc": EccTracker, "orb": FeatureTracker, "sift": SiftTracker, "klt": KltTracker}
    for name, cls in kinds.items():
        tracker = make_baseline(name)
        assert type(tracker) is cls and tracker.name == name
    assert make_baseline("sift").detector == "sift" and make_baseline("orb").detector == "orb"
    assert make_baseline("orb", ratio=0.7).ratio == 0.7


def test_unknown_baseline_lists_the_known_names():
    with pytest.raises(KeyError, match="ecc, klt, orb, sift"):
        make_baseline("surf")


def test_unknown_detector_is_rejected():
    with pytest.raises(ValueError, match="unknown detector"):
        FeatureTracker(detector="surf")


def test_module_leaves_opencv_rng_alone():
    # importing / using the module must not reseed OpenCV's global generator
    cv2.setRNGSeed(1234)
    expected = cv2.randu(np.zeros(4), 0, 1).copy()
    cv2.setRNGSeed(1234)
    frames, quad, _ = make_sequence(n=2)
    for name in NAMES:
        _run(make_baseline(name), frames, quad)
    np.testing.assert_array_equal(cv2.randu(np.zeros(4), 0, 1), expected)


def _plain_disc(shift=0, noise=2.0):
    """A plain white ellipse on a flat gray background with a little noise: no texture
    inside the contour (what KLT, ORB and SIFT need)."""
    rng = np.random.default_rng(shift)
    img = np.full((288, 384), 60, np.uint8)
    cv2.ellipse(img, (190 + shift, 140), (60, 40), 10, 0, 360, 235, -1, cv2.LINE_AA)
    return np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("name", ["orb", "sift"])
def test_a_textureless_target_is_lost_with_a_step_time_not_an_error(name):
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    contour = np.column_stack([190 + 55 * np.cos(a), 140 + 35 * np.sin(a)])
    tracker = make_baseline(name)
    tracker.init(_plain_disc(), contour)  # does not raise: nothing to track is "lost"
    for k in range(1, 4):
        step = tracker.track(_plain_disc(k))
        assert step.status == LOST
        np.testing.assert_array_equal(step.homography, np.eye(3))  # the last estimate
        assert step.timings_ms and all(v >= 0 for v in step.timings_ms.values())


def test_klt_on_a_textureless_target_starts_and_times_every_step():
    # goodFeaturesToTrack's quality level is relative to the strongest corner: with sensor
    # noise it picks noise corners on a plain disc (and KLT then follows them, reporting
    # "tracking"); without noise there is no corner at all inside the contour, and KLT
    # must still start and time every step
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    contour = np.column_stack([190 + 50 * np.cos(a), 140 + 30 * np.sin(a)])
    tracker = make_baseline("klt")
    tracker.init(_plain_disc(noise=0.0), contour)
    assert tracker.n_points == 0
    step = tracker.track(_plain_disc(1, noise=0.0))
    assert step.status == LOST and set(step.timings_ms) == {"flow", "ransac", "redetect"}


def test_score_images_of_a_textureless_target_scores_every_tracker(tmp_path, capsys):
    import json

    from vsreplay.cli import main

    rec = tmp_path / "plain"
    (rec / "frames").mkdir(parents=True)
    for k in range(12):
        cv2.imwrite(str(rec / "frames" / f"{k:06d}.png"), _plain_disc(k))
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    init = tmp_path / "init.txt"
    np.savetxt(init, np.column_stack([190 + 60 * np.cos(a), 140 + 40 * np.sin(a)]))
    out = tmp_path / "runs"
    argv = ["score", "--images", str(rec), "--init", str(init), "--out", str(out)]
    for name in ("seed", "klt", "sift", "orb", "ecc"):
        argv += ["--tracker", name]
    assert main(argv) == 0
    text = capsys.readouterr().out
    rows = {line.split()[0]: line.split() for line in text.splitlines()
            if line.split()[:1] and line.split()[0] in ("seed", "klt", "sift", "orb", "ecc")}
    assert set(rows) == {"seed", "klt", "sift", "orb", "ecc"}
    assert rows["sift"][1:4] == ["12", "11", "11"]  # lost on every frame after the first
    assert all(r[4] != "—" for r in rows.values())  # every tracker timed its steps
    card = json.loads((out / "scorecard.json").read_text())
    assert sorted(r["tracker"] for r in card["runs"]) == ["ecc", "klt", "orb", "seed", "sift"]
    sift = next(r for r in card["runs"] if r["tracker"] == "sift")["summary"]
    assert sift["time_median_ms"] is not None
    assert sift["contour_error_mean_px"] is None and sift["precision_at_2px"] is None
