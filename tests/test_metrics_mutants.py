"""Tests that fail when a metric is wrong: each value against an independent reference.

Written against the survivors of mutation testing (mutmut over ``replay/metrics.py``,
``replay/evaluation.py`` (then the evaluation half of ``replay/scoring.py``), the failure
protocol of ``replay/runner.py`` and the plane homographies of ``geometry/homography.py``;
see ``[tool.mutmut]`` in pyproject.toml). Each expected value is a hand-computed number,
a brute-force re-computation or an exact synthetic ground truth; tolerances are in the
quantity's unit.
"""

from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from vsreplay.geometry import homography, se3
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.replay import metrics
from vsreplay.replay.registry import TrackerEntry

# --------------------------------------------------------------------------- references


def _brute_curve_error(points, curve, flags=None):
    """Mean over ``points`` of the distance to the nearest visible segment (every segment
    tried for every point, by the textbook formula)."""
    points, curve = np.asarray(points, float), np.asarray(curve, float)
    ok = np.ones(len(curve), bool) if flags is None else (
        (flags == 0) & (np.roll(flags, -1) == 0))
    if not ok.any():
        return np.nan
    a, b = curve[ok], np.roll(curve, -1, axis=0)[ok]  # (S, 2)
    ab = b - a
    ap = points[:, None, :] - a[None]  # (M, S, 2)
    L2 = np.sum(ab * ab, axis=1)
    t = np.clip(np.sum(ap * ab, axis=2) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    d = np.linalg.norm(ap - t[..., None] * ab, axis=2)  # (M, S)
    return float(d.min(axis=1).mean())


def _shoelace(xy):
    """Area and centroid of a closed polygon (N, 2), by the shoelace formula."""
    x, y = xy[:, 0], xy[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2.0
    return abs(a), ((x + xn) * cross).sum() / (6 * a), ((y + yn) * cross).sum() / (6 * a)


# --------------------------------------------------------------------------- contour error


def _dataset_like_curves():
    """Closed curves sampled like a dataset's contour: uniformly along the outline, then
    seen through a perspective; from 3 to 400 samples, segments from 0.1 to 70 px."""
    out = [np.array([[10.0, 10.0], [90.0, 20.0], [40.0, 70.0]]),
           np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])]
    t = np.linspace(0, 2 * np.pi, 7, endpoint=False)
    out.append(np.column_stack([50 + 30 * np.cos(t), 40 + 20 * np.sin(t)]))
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)  # ~0.1 px segments
    out.append(np.column_stack([60 + 8 * np.cos(t), 50 + 5 * np.sin(t)]))
    s = np.linspace(0, 4, 256, endpoint=False)
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    unit = np.array([sq[int(x)] + (x % 1) * (sq[(int(x) + 1) % 4] - sq[int(x)]) for x in s])
    G = np.array([[300, 40, 50], [10, 250, 40], [0.9, 0.5, 1.0]])  # 1.1 to 4 px segments
    out.append(homography.apply_homography(G, unit))
    return out


def test_contour_error_against_brute_force():
    rng = np.random.default_rng(7)
    for curve in _dataset_like_curves():
        n = len(curve)
        pts = curve[rng.integers(0, n, 40)] + rng.normal(0, 3.0, (40, 2))
        assert metrics.contour_to_curve_error(pts, curve) == pytest.approx(
            _brute_curve_error(pts, curve), abs=1e-9)  # px
        flags = (rng.uniform(size=n) < 0.3).astype(np.uint8)
        flags[0] = flags[1] = 0  # at least one visible segment
        assert metrics.contour_to_curve_error(pts, curve, flags) == pytest.approx(
            _brute_curve_error(pts, curve, flags), abs=1e-9)  # px


def test_contour_error_projects_inside_short_segments():
    # a 10 x 10 square sampled every 0.5 px; the point sits 1 px off the bottom side,
    # a quarter of a segment from a sample: its foot is inside a 0.5 px segment
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    curve = np.vstack([np.linspace(a, b, 20, endpoint=False)
                       for a, b in zip(square, np.roll(square, -1, axis=0), strict=True)])
    pts = np.array([[5.125, -1.0], [2.375, 1.5]])
    assert metrics.contour_to_curve_error(pts, curve) == pytest.approx(1.25, abs=1e-12)  # px


def test_contour_error_with_every_segment_hidden_is_nan():
    curve = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    # samples 0 and 2 hidden: no segment has two visible ends
    assert np.isnan(metrics.contour_to_curve_error(curve, curve, np.array([1, 0, 2, 0])))
    # one visible segment (2 -> 3): the distance is to it alone
    assert metrics.contour_to_curve_error(np.array([[2.0, 0.0]]), curve,
                                          np.array([1, 1, 0, 0])) == pytest.approx(4.0)


# --------------------------------------------------------------------------- small metrics


def test_corner_errors_rms_and_mean():
    est = np.array([[3.0, 4.0], [1.0, 0.0], [0.0, 0.0], [0.0, -2.0]])
    # distances 5, 1, 0, 2 px
    rms, mean = metrics.corner_errors(est, np.zeros((4, 2)))
    assert rms == pytest.approx(np.sqrt((25 + 1 + 0 + 4) / 4), abs=1e-12)  # px
    assert mean == pytest.approx(2.0, abs=1e-12)  # px


def test_precision_counts_an_error_exactly_at_the_threshold():
    # errors exactly at each threshold are hits (<=); NaN is a miss
    p = metrics.precision_curve([1.0, 2.0, 5.0, 15.0, np.nan])
    assert p == {1.0: 0.2, 2.0: 0.4, 5.0: 0.6, 15.0: 0.8}
    assert metrics.precision_curve([np.nextafter(2.0, 3.0)], thresholds=(2.0,)) == {2.0: 0.0}
    assert metrics.precision_curve([3.0, 0.0], thresholds=(3.0, 2.5)) == {3.0: 1.0, 2.5: 0.5}
    empty = metrics.precision_curve([])
    assert list(empty) == list(metrics.PRECISION_PX) and all(np.isnan(v) for v in empty.values())
    assert metrics.PRECISION_PX == (1.0, 2.0, 5.0, 15.0)


@pytest.mark.parametrize("dof", [1, 2, 3, 6, 12, 40])
def test_chi2_bounds_are_the_two_sided_95_percent_quantiles(dof):
    lo, hi = chi2.ppf(0.025, dof), chi2.ppf(0.975, dof)
    # to 1e-9 relative (the bounds themselves depend on how 0.025 is rounded)
    up, down = 1 + 1e-9, 1 - 1e-9
    inside = [lo * up, hi * down, (lo + hi) / 2, chi2.ppf(0.5, dof)]
    outside = [lo * down, hi * up, 0.0, 10 * hi]
    v = inside + outside
    assert metrics.chi2_fraction_inside(v, [dof] * len(v)) == 0.5
    for x in inside:
        assert metrics.chi2_fraction_inside([x], [dof]) == 1.0
    for x in outside:
        assert metrics.chi2_fraction_inside([x], [dof]) == 0.0


def test_chi2_bounds_are_inclusive():
    # at level 0.5 the bounds are exactly chi2.ppf(0.25) and chi2.ppf(0.75) (1 - 0.5 and
    # its half are exact in binary): a value on a bound is inside
    for dof in (1, 3, 7):
        lo, hi = chi2.ppf(0.25, dof), chi2.ppf(0.75, dof)
        assert metrics.chi2_fraction_inside([lo, hi], [dof, dof], level=0.5) == 1.0
        assert metrics.chi2_fraction_inside([np.nextafter(lo, 0), np.nextafter(hi, np.inf)],
                                            [dof, dof], level=0.5) == 0.0


def test_chi2_level_and_per_value_dof():
    # level 0.5: the quartiles of each value's own dof
    for dof in (2, 9):
        q1, q3 = chi2.ppf(0.25, dof), chi2.ppf(0.75, dof)
        assert metrics.chi2_fraction_inside([q1 * 0.999, q1 * 1.001, q3 * 0.999, q3 * 1.001],
                                            [dof] * 4, level=0.5) == 0.5
    # each value against its own dof: 4 is inside for 4 dof, outside (above) for 1 dof
    # (chi2.ppf(0.975, 1) = 5.02: 6 is outside for 1 dof, inside for 4)
    assert metrics.chi2_fraction_inside([6.0, 6.0], [1, 4]) == 0.5
    assert metrics.chi2_fraction_inside([6.0, 6.0], [4, 1]) == 0.5
    assert metrics.chi2_fraction_inside([6.0, 0.5], [4, 4]) == 1.0


def test_chi2_skips_non_finite_values_and_zero_dof():
    mid = chi2.ppf(0.5, 3)
    # only the first value counts: NaN, inf and a dof of 0 or -1 are left out
    assert metrics.chi2_fraction_inside([mid, np.nan, np.inf, 1e9, 1e9],
                                        [3, 3, 3, 0, -1]) == 1.0
    assert metrics.chi2_fraction_inside([1e9, mid], [3, 0]) == 0.0
    assert np.isnan(metrics.chi2_fraction_inside([np.nan, 5.0], [3, 0]))
    assert np.isnan(metrics.chi2_fraction_inside([], []))


def test_occlusion_bins_by_hand():
    # occluded fractions at the bin edges fall in the bin that starts there; 0 in the first
    occ = [0.0, 0.05, 0.1, 0.35, 0.6, 1.0, 0.1]
    err = [1.0, 3.0, 2.0, 4.0, 6.0, np.nan, 5.0]  # px; NaN: counted as a frame, not averaged
    fail = [False, True, False, False, True, True, True]
    bins = metrics.binned_by_occlusion(err, occ, fail)
    assert bins == [
        {"occluded_from": 0.0, "occluded_to": 0.1, "frames": 2,
         "contour_error_mean_px": 2.0, "failure_rate": 0.5},
        {"occluded_from": 0.1, "occluded_to": 0.2, "frames": 2,
         "contour_error_mean_px": 3.5, "failure_rate": 0.5},
        {"occluded_from": 0.2, "occluded_to": 0.3, "frames": 0,
         "contour_error_mean_px": None, "failure_rate": None},
        {"occluded_from": 0.3, "occluded_to": 0.4, "frames": 1,
         "contour_error_mean_px": 4.0, "failure_rate": 0.0},
        {"occluded_from": 0.4, "occluded_to": 0.5, "frames": 0,
         "contour_error_mean_px": None, "failure_rate": None},
        {"occluded_from": 0.5, "occluded_to": 0.6, "frames": 0,
         "contour_error_mean_px": None, "failure_rate": None},
        {"occluded_from": 0.6, "occluded_to": 1.0, "frames": 2,
         "contour_error_mean_px": 6.0, "failure_rate": 1.0},
    ]


def test_a_frame_with_zero_occlusion_lands_in_the_first_bin():
    (first, *rest) = metrics.binned_by_occlusion([0.7], [0.0], [False])
    assert first["frames"] == 1 and first["contour_error_mean_px"] == 0.7
    assert first["failure_rate"] == 0.0
    assert all(b["frames"] == 0 for b in rest)
    # a bin whose frames all have NaN errors has a failure rate but no mean error
    (first, *_) = metrics.binned_by_occlusion([np.nan, np.nan], [0.0, 0.01], [True, False])
    assert first["frames"] == 2 and first["contour_error_mean_px"] is None
    assert first["failure_rate"] == 0.5
    # custom bins: [0, 0.5) and [0.5, 1]; 0.5 is in the second
    b = metrics.binned_by_occlusion([1.0, 3.0], [0.5, 0.2], [False, False], bins=(0.0, 0.5, 1.0))
    assert [(x["occluded_to"], x["frames"], x["contour_error_mean_px"]) for x in b] == [
        (0.5, 1, 3.0), (1.0, 1, 1.0)]


def test_recovery_frames_by_hand():
    # frames:          0    1    2    3    4    5    6    7    8    9
    occ = np.array([0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.9, 0.0, 0.0, 0.0])
    err = np.array([0.0, 9.0, 9.0, 5.0, 2.0, 0.0, 9.0, np.nan, 3.0, 1.0])
    # episode 1-2 ends at 3; error <= 2 px first at 4 (2.0 exactly counts): 1 frame
    # episode 6 ends at 7; NaN at 7 and 3 px at 8 are not recovered, 9 is: 2 frames
    assert metrics.recovery_frames(occ, err) == [1, 2]
    # an occlusion of exactly 0.2 is not an episode (> occluded_above)
    assert metrics.recovery_frames([0.0, 0.2, 0.0], [0.0, 9.0, 9.0]) == []
    # an episode never recovered counts the frames to the end; one still running at the
    # end is not counted
    assert metrics.recovery_frames([0.3, 0.0, 0.0, 0.0, 0.5], [9, 9, 9, 9, 9]) == [4]
    assert metrics.recovery_frames([0.0, 0.5, 0.5], [0.0, 0.0, 0.0]) == []
    # recovered at once: 0 frames; thresholds as arguments
    assert metrics.recovery_frames([0.5, 0.0], [0.0, 1.0]) == [0]
    assert metrics.recovery_frames([0.5, 0.0, 0.0], [0.0, 1.0, 0.5], occluded_above=0.6) == []
    assert metrics.recovery_frames([0.5, 0.0, 0.0], [0.0, 1.0, 0.5], recovered_px=0.75) == [1]
    # two episodes one clear frame apart: the first one's count runs through the second
    assert metrics.recovery_frames([0.5, 0.0, 0.5, 0.0, 0.0], [0, 3, 9, 3, 1]) == [3, 1]


def test_realtime_drops_by_hand():
    # 25 fps: frames every 40 ms
    assert metrics.realtime_drops([40.0, 40.0, 40.0], 25.0) == 0  # busy until exactly 40, 80
    assert metrics.realtime_drops([40.001, 1.0, 1.0], 25.0) == 1  # frame 1 (40 ms) dropped
    # 100 ms at frame 0: frames at 40 and 80 dropped, 120 taken; 90 ms there: 160, 200
    assert metrics.realtime_drops([100, 5, 5, 90, 5, 5, 5], 25.0) == 4
    # 10 fps: every 100 ms; a 150 ms step drops frame 1 only
    assert metrics.realtime_drops([150, 5, 5], 10.0) == 1
    assert metrics.realtime_drops([], 25.0) == 0


def test_loss_detection_by_hand():
    reported = [True, True, True, False, False, False]
    truth = [True, False, False, True, True, False]
    # tp = 1; reported 3, truly failed 3
    assert metrics.loss_detection(reported, truth) == (pytest.approx(1 / 3), pytest.approx(1 / 3))
    assert metrics.loss_detection([True, True], [True, True]) == (1.0, 1.0)
    p, r = metrics.loss_detection([False, False], [True, False])
    assert np.isnan(p) and r == 0.0
    p, r = metrics.loss_detection([True, False], [False, False])
    assert p == 0.0 and np.isnan(r)
    p, r = metrics.loss_detection([True, True, False, False], [True, False, True, True])
    assert (p, r) == (0.5, pytest.approx(1 / 3))


def test_units_name_every_summary_metric():
    assert metrics.UNITS["nees_mean_per_dof"] == "1" and metrics.UNITS["fps"] == "frames/s"
    assert {f"precision_at_{t}px" for t in (1, 2, 5, 15)} <= set(metrics.UNITS)


# --------------------------------------------------------------------------- plane homography


def _two_cameras():
    cam_d = PinholeCamera(610.0, 600.0, 321.0, 238.5, 640, 480)
    cam_c = PinholeCamera(420.0, 455.0, 150.5, 131.0, 320, 240)  # K_c != K_d
    desired = se3.look_at([0.01, 0.02, -0.45], [0.0, 0.0, 0.0])
    current = se3.look_at([0.12, -0.08, -0.55], [0.02, 0.01, 0.0], roll=0.4)
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-0.1, 0.1, (50, 2)), np.zeros(50)])  # plane z = 0
    return cam_d, cam_c, desired, current, pts


def _in_camera(cam2world, pts):
    w2c = se3.invert(cam2world)
    return pts @ w2c[:3, :3].T + w2c[:3, 3]


def test_plane_homography_px_with_two_different_cameras():
    cam_d, cam_c, desired, current, pts = _two_cameras()
    n, d = homography.plane_in_camera(se3.invert(desired))
    G = homography.plane_homography_px(cam_d.K, cam_c.K, se3.invert(current) @ desired, n, d)
    assert G[2, 2] == 1.0
    # each camera projects the plane's points; G maps the desired view onto the current one
    mapped = homography.apply_homography(G, cam_d.project(_in_camera(desired, pts)))
    np.testing.assert_allclose(mapped, cam_c.project(_in_camera(current, pts)), atol=1e-9)  # px


def test_plane_homography_euclidean_maps_plane_points_exactly():
    # H = R + t n^T / d maps a plane point X* (desired frame) to X = R X* + t, unscaled
    _, _, desired, current, pts = _two_cameras()
    n, d = homography.plane_in_camera(se3.invert(desired))
    H = homography.plane_homography_euclidean(se3.invert(current) @ desired, n, d)
    np.testing.assert_allclose(_in_camera(desired, pts) @ H.T, _in_camera(current, pts),
                               atol=1e-14)  # m
    # a plane at distance 2 m along the optical axis, the camera moved 0.5 m along x
    T = np.eye(4)
    T[0, 3] = 0.5
    H = homography.plane_homography_euclidean(T, [0.0, 0.0, 1.0], 2.0)
    np.testing.assert_array_equal(H, [[1.0, 0.0, 0.25], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def test_plane_homography_errors_name_the_argument():
    T, n = np.eye(4), [0.0, 0.0, 1.0]
    with pytest.raises(ValueError, match=r"^desired2current: expected shape \(4, 4\)"):
        homography.plane_homography_euclidean(np.eye(3), n, 1.0)
    with pytest.raises(ValueError, match=r"^normal_desired: expected shape \(3,\)"):
        homography.plane_homography_euclidean(T, [0.0, 1.0], 1.0)
    with pytest.raises(ValueError, match="non-zero distance, got nan"):
        homography.plane_homography_euclidean(T, n, np.nan)
    with pytest.raises(ValueError, match="non-zero distance"):
        homography.plane_homography_euclidean(T, n, -1e-13)
    # the guard is |d| < 1e-12 m: 1e-12 itself is a (tiny) distance
    assert homography.plane_homography_euclidean(T, n, 1e-12)[0, 0] == 1.0
    with pytest.raises(ValueError, match=r"^K_desired: expected shape \(3, 3\)"):
        homography.plane_homography_px(np.eye(2), np.eye(3), T, n, 1.0)
    with pytest.raises(ValueError, match=r"^K_current: expected shape \(3, 3\)"):
        homography.plane_homography_px(np.eye(3), np.eye(2), T, n, 1.0)


# --------------------------------------------------------------------------- the run loop


class _Recording:
    """A dataset without images: frames carry their index in every pixel; the truth is
    ``uv`` (T, N, 2) px with ``flags`` (T, N) (0 = visible)."""

    def __init__(self, uv, flags=None):
        self.uv = np.asarray(uv, dtype=np.float64)
        self.flags = np.zeros(self.uv.shape[:2], np.uint8) if flags is None else flags
        self.camera = "camera"

    def contours(self):
        return self.uv, self.flags

    def __len__(self):
        return len(self.uv)

    def frames(self):
        for k in range(len(self.uv)):
            yield SimpleNamespace(index=k, image=np.full((2, 2), k, np.uint8))


class _Scripted:
    """A tracker whose step on frame k is ``script(k, init_contour)`` (a TrackStep, or an
    exception to raise); records every init as (frame, contour, its factory's camera)."""

    name = "scripted"
    inits: ClassVar[list] = []

    def __init__(self, script, init_error=None, camera=None):
        self.script, self.init_error, self.camera = script, init_error, camera

    def init(self, image, contour_px):
        _Scripted.inits.append((int(image[0, 0]), np.array(contour_px), self.camera))
        if self.init_error is not None and self.init_error(int(image[0, 0])):
            raise RuntimeError("cannot start " + "x" * 300)
        self.c0 = np.array(contour_px)

    def track(self, image):
        out = self.script(int(image[0, 0]), self.c0)
        if isinstance(out, Exception):
            raise out
        return out


def _square_truth(T=8, N=8, step=(2.0, 1.0)):
    """(T, N, 2) px: an N-sample square of side 40 px moving by ``step`` px a frame."""
    s = np.linspace(0, 4, N, endpoint=False)
    sq = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)
    c = np.array([sq[int(x)] + (x % 1) * (sq[(int(x) + 1) % 4] - sq[int(x)]) for x in s])
    return np.stack([c + 100 + k * np.asarray(step) for k in range(T)])


def _run(uv, script, flags=None, **kw):
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    _Scripted.inits = []
    init_error = kw.pop("init_error", None)
    calls = []
    def factory(camera, fps):  # a factory that names them gets the sequence's camera, fps
        assert fps == 25.0
        return _Scripted(script, init_error, camera)

    entry = TrackerEntry("scripted", factory)
    rows, contours = run_tracker(entry, _Recording(uv, flags), FailureProtocol(**kw),
                                 progress=calls.append)
    return rows, contours, calls


def test_the_failure_threshold_is_strict_and_in_px():
    from vsreplay.replay.api import TrackStep

    uv = _square_truth()
    off = {1: 10.0, 2: 10.0 + 1e-9, 5: 9.0}  # visible alignment error per frame, px

    def script(k, c0):
        return TrackStep(uv[k] + [off.get(k, 0.0), 0.0], None)

    rows, contours, _ = _run(uv, script, fail_px=10.0, skip=1)
    assert [r["event"] for r in rows] == ["init", "track", "track", "skip", "init", "track",
                                          "track", "track"]
    assert [r["failure"] for r in rows] == [False, False, True, False, False, False, False,
                                            False]
    # the re-initialisation uses the true contour of its frame
    assert [k for k, _, _ in _Scripted.inits] == [0, 4]
    np.testing.assert_array_equal(_Scripted.inits[1][1], uv[4])
    assert _Scripted.inits[0][2] == "camera"
    np.testing.assert_array_equal(contours[4], uv[4])
    assert np.isnan(contours[3]).all()
    np.testing.assert_allclose(contours[5], uv[5] + [9.0, 0.0], atol=0)
    assert [r["init_frame"] for r in rows] == [0, 0, 0, -1, 4, 4, 4, 4]


def test_hidden_samples_do_not_count_in_the_failure_error():
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.runner import visible_error as _visible_error

    uv = _square_truth(T=4)
    flags = np.zeros((4, 8), np.uint8)
    flags[1:, :5] = 1  # occluded
    flags[2, 5] = 2  # outside the image
    wild = np.where(flags[..., None] != 0, 1000.0, 3.0)  # hidden samples 1000 px off

    rows, _, _ = _run(uv, lambda k, c0: TrackStep(uv[k] + wild[k], None), flags, fail_px=5.0)
    assert [r["failure"] for r in rows] == [False] * 4
    # the error is the mean over visible samples, px
    err = _visible_error(uv[1] + wild[1], uv[1], flags[1])
    assert err == pytest.approx(3.0 * np.sqrt(2), abs=1e-12)
    c = uv[3].copy()
    c[5:] += [[3.0, 4.0], [0.0, 1.0], [6.0, 8.0]]  # visible: 5, 1, 10 px
    assert _visible_error(c, uv[3], flags[3]) == pytest.approx(16 / 3, abs=1e-12)
    # fewer than two visible samples, no contour or a NaN in it: an infinite error
    one = np.ones(8, np.uint8)
    one[0] = 0
    assert _visible_error(uv[0], uv[0], one) == np.inf
    two = one.copy()
    two[1] = 0
    assert _visible_error(uv[0], uv[0], two) == 0.0
    assert _visible_error(None, uv[0], flags[0]) == np.inf
    c = uv[0].copy()
    c[flags[1] != 0][:1] = np.nan
    c[0, 1] = np.nan  # even in a hidden sample
    assert _visible_error(c, uv[0], flags[1]) == np.inf


def test_a_frame_with_one_visible_sample_fails():
    from vsreplay.replay.api import TrackStep

    uv = _square_truth(T=3)
    flags = np.zeros((3, 8), np.uint8)
    flags[1, 1:] = 1
    rows, _, _ = _run(uv, lambda k, c0: TrackStep(uv[k], None), flags, skip=0)
    assert [r["failure"] for r in rows] == [False, True, False]
    assert [r["event"] for r in rows] == ["init", "track", "init"]


def test_without_reinit_tracking_goes_on_after_a_failure():
    from vsreplay.replay.api import TrackStep

    uv = _square_truth(T=5)
    rows, _, calls = _run(uv, lambda k, c0: TrackStep(uv[k] + (30.0 if k == 2 else 0.0),
                                                      None), reinit=False, skip=2)
    assert [r["event"] for r in rows] == ["init", "track", "track", "track", "track"]
    assert [r["failure"] for r in rows] == [False, False, True, False, False]
    assert calls == [2, 3, 4, 5]  # frames done, after each tracked frame


def test_step_fields_are_recorded():
    from vsreplay.replay.api import TrackStep

    uv = _square_truth(T=4)
    H = np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])

    def script(k, c0):
        if k == 1:
            return TrackStep(uv[k], H, status="tracking", iterations=7, nis=12.5, dof=9,
                             timings_ms={"measure_ms": 1.25, "total_ms": 3})
        if k == 2:
            return TrackStep(uv[k][:5], None, status="lost")  # wrong shape: not stored
        return FloatingPointError("diverged " + "y" * 300)

    rows, contours, _ = _run(uv, script, reinit=False)
    r = rows[1]
    assert (r["status"], r["iterations"], r["nis"], r["dof"]) == ("tracking", 7, 12.5, 9)
    assert (r["t_measure_ms"], r["t_total_ms"]) == (1.25, 3.0)
    assert isinstance(r["t_total_ms"], float) and isinstance(r["dof"], int)
    np.testing.assert_array_equal(r["H"], H)
    assert r["step_ms"] >= 0 and r["error_raised"] == "" and not r["failure"]
    np.testing.assert_array_equal(contours[1], uv[1])
    # no nis, no dof: NaN and 0; a contour of the wrong shape is a failure, kept as NaN
    r = rows[2]
    assert np.isnan(r["nis"]) and r["dof"] == 0 and r["status"] == "lost" and "H" not in r
    assert r["failure"] and np.isnan(contours[2]).all()
    assert "nees" not in r  # no covariance
    # a tracker that raises: lost, failed, the message kept (200 characters)
    r = rows[3]
    assert r["status"] == "lost" and r["failure"]
    assert r["error_raised"] == ("FloatingPointError: diverged " + "y" * 300)[:200]
    assert "nis" not in r and "step_ms" not in r
    assert rows[0]["status"] == "tracking" and rows[0]["init_ms"] >= 0
    np.testing.assert_array_equal(rows[0]["H"], np.eye(3))


def test_nees_is_recorded_from_the_trackers_shape_error():
    from vsreplay.replay.api import TrackStep

    uv = _square_truth(T=3)
    P = np.diag([4.0, 9.0])

    class WithNees(_Scripted):
        def shape_error(self, true_contour_px, step):
            e = (true_contour_px - self.c0).mean(axis=0)  # the truth's drift, px
            return float(e @ np.linalg.solve(step.covariance, e)), 2

    from vsreplay.replay.registry import Capabilities
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    script = {1: TrackStep(uv[1], None, covariance=P), 2: TrackStep(uv[2], None)}
    with_cov = TrackerEntry("nees", lambda: WithNees(lambda k, c0: script[k]),
                            capabilities=Capabilities(covariance=True))
    rows, _ = run_tracker(with_cov, _Recording(uv), FailureProtocol())
    # frame 1 moved (2, 1) px from frame 0: e^T P^-1 e = 4/4 + 1/9
    assert rows[1]["nees"] == pytest.approx(1 + 1 / 9, abs=1e-12)
    assert rows[1]["nees_dof"] == 2
    assert "nees" not in rows[2]  # no covariance in that step
    # a tracker that does not declare a covariance is not asked for its NEES
    rows, _ = run_tracker(lambda: WithNees(lambda k, c0: script[k]), _Recording(uv),
                          FailureProtocol())
    assert "nees" not in rows[1]


def test_a_tracker_that_cannot_start_fails_its_init_frame():
    from vsreplay.replay.api import TrackStep

    uv = _square_truth(T=6)
    rows, contours, _ = _run(uv, lambda k, c0: TrackStep(uv[k], None), skip=2,
                             init_error=lambda k: k == 0)
    assert [r["event"] for r in rows] == ["init", "skip", "skip", "init", "track", "track"]
    assert [r["failure"] for r in rows] == [True, False, False, False, False, False]
    assert rows[0]["status"] == "lost"
    assert rows[0]["error_raised"] == ("RuntimeError: cannot start " + "x" * 300)[:200]
    assert np.isnan(contours[0]).all() and [k for k, _, _ in _Scripted.inits] == [0, 3]


def test_a_recording_without_truth_skips_all_after_a_failed_start():
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    uv = _square_truth(T=4)
    start = uv[0] + 0.5
    _Scripted.inits = []
    rows, contours = run_tracker(lambda: _Scripted(lambda k, c0: TrackStep(c0 + 100.0, None)),
                                 _Recording(uv), FailureProtocol(skip=0, reinit=False),
                                 init_contour=start)
    # no truth: no failure check, whatever the contour; the given contour starts it
    assert [r["failure"] for r in rows] == [False] * 4
    np.testing.assert_array_equal(_Scripted.inits[0][1], start)
    np.testing.assert_array_equal(contours[0], start)
    np.testing.assert_array_equal(contours[3], start + 100.0)
    rows, contours = run_tracker(
        lambda: _Scripted(lambda k, c0: TrackStep(c0, None), init_error=lambda k: True),
        _Recording(uv), FailureProtocol(skip=0, reinit=False), init_contour=start)
    assert [r["event"] for r in rows] == ["init", "skip", "skip", "skip"]
    assert rows[0]["failure"] and np.isnan(contours).all()


def test_homography_to_truth_composes_and_normalises():
    from vsreplay.replay.truth import homography_to_truth

    H = np.array([[2.0, 0.0, 4.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]])  # translation (2, 0)
    G0 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 3.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(homography_to_truth(H, G0, None),
                                  [[1.0, 0.0, 2.0], [0.0, 1.0, 3.0], [0.0, 0.0, 1.0]])
    G0 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.0, 1.0]])
    np.testing.assert_allclose(homography_to_truth(np.eye(3), G0, None), G0, atol=0)
    # H G0 = [[4, 0, 4], [0, 2, 0], [1, 0, 2]], over its G[2, 2] = 2
    np.testing.assert_allclose(homography_to_truth(H, G0, None),
                               [[2.0, 0.0, 2.0], [0.0, 1.0, 0.0], [0.5, 0.0, 1.0]], atol=0)


# --------------------------------------------------------------------------- the summary


def _frames_by_hand():
    """A per-frame table with chosen values (frame_table's columns) and its summary by hand.

    Rows 0 and 4 are inits, 3 a skip, 2 a failure (reported lost), 6 lost but within the
    failure threshold; values on rows that must not count are large, so that counting
    them shows.
    """
    nan = np.nan
    big = 1e3
    rows = {
        "event": ["init", "track", "track", "skip", "init", "track", "track", "track"],
        "status": ["tracking", "tracking", "lost", "", "tracking", "tracking", "lost",
                   "tracking"],
        "failure": [False, False, True, False, False, False, False, False],
        "contour_error_px": [0.0, 0.5, 12.0, nan, 0.0, 1.5, 3.0, nan],
        "corner_rms_px": [big, nan, big, nan, big, 2.5, 5.0, nan],
        "corner_mean_px": [big, nan, big, nan, big, 1.0, 4.0, nan],
        "homography_error_px": [big, 0.25, big, nan, big, 0.75, 2.0, nan],
        "s_x_error": [big, 0.1, big, nan, big, 0.2, 0.6, nan],
        "s_y_error": [big, 0.01, big, nan, big, 0.02, 0.06, nan],
        "s_a_error": [big, 1.0, big, nan, big, 3.0, 5.0, nan],
        "thetau_error_deg": [big, 0.5, big, nan, big, 1.0, 3.0, nan],
        "nis": [big, chi2.ppf(0.5, 10), nan, big, big, 1000.0, chi2.ppf(0.5, 1), 5.0],
        "dof": [1, 10, 0, 1, 1, 20, 1, 0],
        "nees": [big, chi2.ppf(0.5, 6), 1e4, big, big, nan, chi2.ppf(0.3, 6), 2.0],
        "nees_dof": [1, 6, 6, 1, 1, 6, 6, 1],
        "occluded_fraction": [0.0, 0.5, 0.0, 0.0, 0.0, 0.3, 0.3, 0.0],
        "step_ms": [big, 10.0, 30.0, nan, big, 20.0, 40.0, nan],
        "t_measure_ms": [big, 1.0, 2.0, big, big, 3.0, 4.0, nan],
        "t_match_ms": [big, nan, nan, big, big, nan, nan, nan],
    }
    df = pd.DataFrame(rows)
    df["scored"] = (df["event"] == "track") & ~df["failure"]
    q = chi2.ppf(0.5, 10) / 10, 1000.0 / 20, chi2.ppf(0.5, 1) / 1
    expected = {
        "frames": 8, "scored_frames": 4,  # rows 1, 5, 6, 7
        "contour_error_mean_px": 5.0 / 3, "contour_error_median_px": 1.5,
        # 95th percentile of (0.5, 1.5, 3.0), linear: 1.5 + 0.9 * 1.5
        "contour_error_p95_px": 2.85,
        "corner_rms_mean_px": 3.75, "corner_mean_mean_px": 2.5,
        "homography_error_mean_px": 1.0,
        # precision on corners where there are, else the contour: 0.5, 2.5, 5.0, NaN
        # (on the contour alone, 0.5, 1.5, 3.0, NaN, it would be 0.5 at 2 px)
        "precision_at_1px": 0.25, "precision_at_2px": 0.25, "precision_at_5px": 0.75,
        "precision_at_15px": 0.75,
        "failures": 1, "failures_per_100_frames": 100.0 / 7,  # 7 processed frames
        "s_x_error_mean": 0.3, "s_y_error_mean": 0.03, "s_a_error_mean": 3.0,
        "thetau_error_mean_deg": 1.5,
        # tracked frames 1, 2, 5, 6, 7: lost on 2 and 6, failed on 2
        "loss_detection_precision": 0.5, "loss_detection_recall": 1.0,
        "nis_mean_per_dof": float(np.mean(q)), "nis_in_95_bounds": 2 / 3,
        # nees of 1, 2, 6, 7 (5 is NaN): inside, outside, inside, inside
        "nees_mean_per_dof": (chi2.ppf(0.5, 6) / 6 + 1e4 / 6 + chi2.ppf(0.3, 6) / 6
                              + 2.0 / 1) / 4,
        "nees_in_95_bounds": 0.75,
        # episodes: 1 (error <= 2 px again at 4: 2 frames), 5-6 (7 NaN, then the end: 1)
        "recovery_frames_mean": 1.5,
        "time_median_ms": 25.0, "time_p95_ms": 38.5, "fps": 40.0,
        # at 50 fps (20 ms): steps 10, 30, 20, 40 ms arrive at 0, 20, 40, 60: 40 dropped
        "realtime_dropped_frames": 1, "realtime_dropped_fraction": 0.25,
    }
    return df, expected


def test_summary_by_hand():
    from vsreplay.replay.evaluation import summarize

    df, expected = _frames_by_hand()
    s = summarize(df, 50.0)
    assert set(s) == set(expected)  # every metric
    for k, v in expected.items():
        assert s[k] == pytest.approx(v, rel=1e-12, abs=0), k
        assert type(s[k]) is type(v) or isinstance(s[k], float), k
    assert set(s) <= set(metrics.UNITS)


def test_nees_summary_comes_from_the_nees_columns():
    from vsreplay.replay.evaluation import summarize

    df, _ = _frames_by_hand()
    df["nis"], df["dof"] = 3.0, 3  # nis: 1 per dof everywhere, all inside
    df["nees"], df["nees_dof"] = 60.0, 6  # nees: 10 per dof, all outside
    s = summarize(df, 25.0)
    assert (s["nis_mean_per_dof"], s["nis_in_95_bounds"]) == (1.0, 1.0)
    assert (s["nees_mean_per_dof"], s["nees_in_95_bounds"]) == (10.0, 0.0)
    df["nees_dof"] = 0  # no dof: no NEES
    s = summarize(df, 25.0)
    assert s["nees_mean_per_dof"] is None and s["nees_in_95_bounds"] is None
    assert s["nis_mean_per_dof"] == 1.0


def test_summary_without_truth_has_no_truth_metrics():
    from vsreplay.replay.evaluation import summarize

    df, expected = _frames_by_hand()
    s = summarize(df, 50.0, has_truth=False)
    gone = {"failures", "failures_per_100_frames", "loss_detection_precision",
            "loss_detection_recall", *(f"precision_at_{t}px" for t in (1, 2, 5, 15))}
    assert {k for k, v in s.items() if v is None} == gone
    for k in set(expected) - gone:
        assert s[k] == pytest.approx(expected[k], rel=1e-12), k


def test_summary_of_frames_without_values():
    from vsreplay.replay.evaluation import summarize

    nan = np.nan
    df = pd.DataFrame({"event": ["init", "track", "track"], "status": ["tracking"] * 3,
                       "failure": [False, False, False], "scored": [False, True, True],
                       "contour_error_px": [0.0, nan, nan], "nis": [nan, nan, nan],
                       "dof": [0, 0, 0], "occluded_fraction": [0.0, 0.0, 0.0]})
    s = summarize(df, 25.0)
    for k in ("contour_error_mean_px", "contour_error_median_px", "contour_error_p95_px",
              "corner_rms_mean_px", "homography_error_mean_px", "s_x_error_mean",
              "thetau_error_mean_deg", "loss_detection_precision", "loss_detection_recall",
              "nis_mean_per_dof", "nis_in_95_bounds", "nees_mean_per_dof",
              "nees_in_95_bounds", "recovery_frames_mean", "time_median_ms", "time_p95_ms",
              "fps"):
        assert s[k] is None, k
    assert (s["frames"], s["scored_frames"], s["failures"]) == (3, 2, 0)
    assert s["failures_per_100_frames"] == 0.0
    assert s["precision_at_15px"] == 0.0  # NaN errors are misses
    assert (s["realtime_dropped_frames"], s["realtime_dropped_fraction"]) == (0, 0.0)
    # a failed frame only: the loss flag's recall is 0, its precision undefined
    df.loc[2, ["failure", "scored"]] = [True, False]
    s = summarize(df, 25.0)
    assert (s["failures"], s["loss_detection_precision"], s["loss_detection_recall"]) == (
        1, None, 0.0)
    assert s["failures_per_100_frames"] == pytest.approx(100 / 3)


def test_stage_timing_by_hand():
    from vsreplay.replay.evaluation import stage_timing

    df, _ = _frames_by_hand()
    t = stage_timing(df)
    # tracked frames only (1, 2, 5, 6, 7; 7 is NaN); a stage without values is left out
    assert list(t) == ["measure_ms"]
    assert t["measure_ms"]["median_ms"] == 2.5
    assert t["measure_ms"]["p95_ms"] == pytest.approx(3.85, abs=1e-12)  # 3 + 0.85 * 1
    df["t_a_ms"] = 5.0
    assert list(stage_timing(df)) == ["a_ms", "measure_ms"]


def test_pooled_is_frame_weighted_at_the_given_fps():
    from vsreplay.replay.evaluation import summarize
    from vsreplay.replay.runfolder import pooled

    def run(errors, steps):
        n = len(errors)
        return pd.DataFrame({"event": ["track"] * n, "status": ["tracking"] * n,
                             "failure": [False] * n, "scored": [True] * n,
                             "contour_error_px": errors, "step_ms": steps})

    a, b = run([1.0, 1.0, 1.0], [39.0] * 3), run([4.0], [39.0])
    p = pooled([({"run": "a"}, a), ({"run": "b"}, b)])
    assert p["frames"] == 4 and p["contour_error_mean_px"] == 1.75  # not (1 + 4) / 2
    # 39 ms steps: no drop at the default 25 fps (40 ms), every second frame at 50 fps
    assert p["realtime_dropped_frames"] == 0
    assert pooled([(None, a), (None, b)], fps=50.0)["realtime_dropped_frames"] == 2
    assert p == summarize(pd.concat([a, b], ignore_index=True), 25.0)


# --------------------------------------------------------------------------- the frame table


class _Masked:
    """A dataset seen through other flags (T, N) (0 = visible), another truth table, or
    with its target said to be planar or not."""

    def __init__(self, ds, flags=None, truth=None, planar=None):
        self._ds = ds
        self._flags = np.array(ds.contours()[1]) if flags is None else flags
        self._truth = ds.truth() if truth is None else truth
        self.manifest = ds.manifest if planar is None else {
            **ds.manifest, "target": {**ds.manifest["target"], "planar": planar}}

    def __getattr__(self, name):
        return getattr(self._ds, name)

    def contours(self):
        return self._ds.contours()[0], self._flags

    def truth(self):
        return self._truth


class _Replay:
    """A tracker replaying ``steps[k]`` (a TrackStep) on the k-th frame after its init."""

    name = "replay"

    def __init__(self, steps, start):
        self.steps, self.k = steps, start

    def init(self, image, contour_px):
        pass

    def track(self, image):
        self.k += 1
        return self.steps[self.k]


def _G(row):
    return np.array([[row[f"H_{i}{j}"] for j in range(3)] for i in range(3)])


def _corners(row):
    return np.array([[row[f"corner{i}_u"], row[f"corner{i}_v"]] for i in range(4)])


def _pose(row, name="obj2cam"):
    T = np.eye(4)
    T[:3] = [[row[f"{name}_{i}{j}"] for j in range(4)] for i in range(3)]
    return T


def test_frame_table_errors_on_visible_samples_only(small_book):
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.evaluation import frame_table
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    ds = open_dataset(small_book)
    uv, flags = ds.contours()
    T, N = flags.shape
    flags = np.zeros((T, N), np.uint8)
    flags[2:, : N // 4] = 1  # a quarter occluded from frame 2 on
    flags[3, N // 4: N // 4 + 8] = 2  # and 8 samples outside the image in frame 3
    occluded, inview = [0.0, 0.0, 0.25, 0.25, 0.25], [1.0, 1.0, 1.0, 0.9921875, 1.0]
    truth = ds.truth().copy()
    truth["occluded_fraction"], truth["inview_fraction"] = occluded, inview
    masked = _Masked(ds, flags, truth)
    G0 = _G(truth.iloc[0])
    shift = np.array([[1.0, 0.0, 3.0], [0.0, 1.0, 4.0], [0.0, 0.0, 1.0]])  # (3, 4) px: 5 px
    steps = {}
    contours = {}
    for k in range(1, T):
        # visible samples 5 px off; hidden ones wildly off (1000 px)
        c = np.array(uv[k]) + np.where(flags[k][:, None] != 0, 1000.0, [3.0, 4.0])
        contours[k] = c
        steps[k] = TrackStep(c, shift @ _G(truth.iloc[k]) @ np.linalg.inv(G0))
    rows, tracked = run_tracker(lambda: _Replay(steps, 0), masked, FailureProtocol(fail_px=6.0))
    df = frame_table(masked, rows, tracked)

    assert df["failure"].tolist() == [False] * T  # hidden samples do not fail a frame
    assert df["scored"].tolist() == [False] + [True] * (T - 1)
    assert df["occluded_fraction"].tolist() == occluded
    assert df["inview_fraction"].tolist() == inview
    ref_corners = _corners(ds.manifest["reference"]["truth"])
    for k in range(1, T):
        r = df.iloc[k]
        vis = flags[k] == 0
        assert r["alignment_error_px"] == pytest.approx(5.0, abs=1e-9)  # px
        assert r["contour_error_px"] == pytest.approx(
            _brute_curve_error(contours[k][vis], uv[k], flags[k]), abs=1e-9)  # px
        # the homography maps every sample, hidden ones too: 5 px on each
        assert r["homography_error_px"] == pytest.approx(5.0, abs=1e-6)  # px
        assert r["corner_rms_px"] == pytest.approx(5.0, abs=1e-6)
        assert r["corner_mean_px"] == pytest.approx(5.0, abs=1e-6)
        G_est = shift @ _G(truth.iloc[k])
        np.testing.assert_allclose(homography.apply_homography(G_est, ref_corners),
                                   _corners(truth.iloc[k]) + np.array([3.0, 4.0]), atol=1e-6)
    r = df.iloc[0]  # the init frame: the true contour, the true homography
    assert (r["event"], r["contour_error_px"], r["alignment_error_px"]) == ("init", 0.0, 0.0)
    assert r["homography_error_px"] == pytest.approx(0.0, abs=1e-9)
    assert "H" not in df.columns


def _s_by_hand(contour, cam, area_desired, depth_desired):
    """(x_n, y_n, a_n) of a contour (px), m: shoelace area and centroid in normalised
    coordinates, ``a_n = Z* sqrt(a*/a)``."""
    xy = np.column_stack([(contour[:, 0] - cam.cx) / cam.fx, (contour[:, 1] - cam.cy) / cam.fy])
    a, xg, yg = _shoelace(xy)
    a_n = depth_desired * np.sqrt(area_desired / a)
    return np.array([a_n * xg, a_n * yg, a_n])


def test_frame_table_feature_errors_against_the_truth(small_book):
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.evaluation import frame_table
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    ds = open_dataset(small_book)
    cam, truth = ds.camera, ds.truth()
    uv, _ = ds.contours()
    T = len(uv)
    assert cam.fx == cam.fy  # K Rz K^-1 is then a rotation about the principal point
    phi = np.deg2rad([0.0, 2.0, -3.0, 1.0, 0.5])  # the tracker's error about the axis, rad
    steps, contours = {}, {}
    G0 = _G(truth.iloc[0])
    for k in range(1, T):
        # the contour: 2 % larger about a point and moved (1.5, -2) px; the homography:
        # the true one turned by phi[k] about the optical axis
        c = (np.array(uv[k]) - [160.0, 120.0]) * 1.02 + [160.0 + 1.5, 120.0 - 2.0]
        contours[k] = c
        Rz = Rotation.from_rotvec([0.0, 0.0, phi[k]]).as_matrix()
        G_est = cam.K @ Rz @ np.linalg.inv(cam.K) @ _G(truth.iloc[k])
        steps[k] = TrackStep(c, G_est @ np.linalg.inv(G0) * 3.0)  # any scale
    rows, tracked = run_tracker(lambda: _Replay(steps, 0), ds, FailureProtocol())
    df = frame_table(ds, rows, tracked)
    assert not df["failure"].any()

    ref = ds.reference_contour()
    ref_xy = np.column_stack([(ref[:, 0] - cam.cx) / cam.fx, (ref[:, 1] - cam.cy) / cam.fy])
    a_star = _shoelace(ref_xy)[0]
    z_star = ds.manifest["reference"]["truth"]["obj2cam_23"]
    obj2ref = _pose(ds.manifest["reference"]["truth"])
    for k in range(1, T):
        r = df.iloc[k]
        s_err = np.abs(_s_by_hand(contours[k], cam, a_star, z_star)
                       - _s_by_hand(np.array(uv[k]), cam, a_star, z_star))
        np.testing.assert_allclose([r["s_x_error"], r["s_y_error"], r["s_a_error"]], s_err,
                                   rtol=1e-9, atol=1e-12)  # m
        assert s_err.min() > 1e-4  # each error large enough to tell them apart
        # thetau of current2desired, from the true poses: R = obj2cam_k obj2cam_ref^-1
        R_true = (_pose(truth.iloc[k]) @ np.linalg.inv(obj2ref))[:3, :3]
        Rz = Rotation.from_rotvec([0.0, 0.0, phi[k]]).as_matrix()
        d = (Rotation.from_matrix((Rz @ R_true).T).as_rotvec()
             - Rotation.from_matrix(R_true.T).as_rotvec())
        assert r["thetau_error_deg"] == pytest.approx(np.rad2deg(np.linalg.norm(d)),
                                                      abs=1e-6)  # deg
        # the homography error: the true samples turned by phi about the principal point
        q = np.array(uv[k]) - [cam.cx, cam.cy]
        turned = q @ Rotation.from_rotvec([0, 0, phi[k]]).as_matrix()[:2, :2].T
        assert r["homography_error_px"] == pytest.approx(
            np.mean(np.linalg.norm(turned - q, axis=1)), abs=1e-6)  # px
    assert df["thetau_error_deg"].iloc[1] > 1.0


def test_frame_table_of_a_failure_a_skip_and_a_re_init(small_book):
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.evaluation import frame_table
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    ds = open_dataset(small_book)
    truth = ds.truth()
    uv, _ = ds.contours()
    G = [_G(truth.iloc[k]) for k in range(len(uv))]
    # frame 1: 25 px off (a failure), with the exact homography; 2 skipped; 3 init; 4: exact,
    # with the homography from frame 3 (its init frame)
    steps = {1: TrackStep(uv[1] + np.array([25.0, 0.0]), G[1] @ np.linalg.inv(G[0])),
             4: TrackStep(np.array(uv[4]), G[4] @ np.linalg.inv(G[3]))}
    starts = iter([0, 3])
    rows, tracked = run_tracker(lambda: _Replay(steps, next(starts)), ds, FailureProtocol(skip=1))
    df = frame_table(ds, rows, tracked)
    assert df["event"].tolist() == ["init", "track", "skip", "init", "track"]
    assert df["failure"].tolist() == [False, True, False, False, False]
    assert df["scored"].tolist() == [False, False, False, False, True]
    f = df.iloc[1]
    assert f["alignment_error_px"] == pytest.approx(25.0, abs=1e-9)
    assert f["contour_error_px"] == pytest.approx(
        _brute_curve_error(uv[1] + np.array([25.0, 0.0]), uv[1]), abs=1e-9)
    assert f["homography_error_px"] == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(f["s_x_error"]) and np.isnan(f["thetau_error_deg"])  # not for failures
    assert np.isnan(df.iloc[0]["s_x_error"]) and np.isnan(df.iloc[3]["thetau_error_deg"])
    skip = df.iloc[2]
    assert np.isnan(skip["contour_error_px"]) and np.isnan(skip["alignment_error_px"])
    assert np.isnan(skip["homography_error_px"])
    last = df.iloc[4]
    assert last["init_frame"] == 3
    assert last["homography_error_px"] == pytest.approx(0.0, abs=1e-9)
    assert last["corner_rms_px"] == pytest.approx(0.0, abs=1e-9)
    assert last["thetau_error_deg"] == pytest.approx(0.0, abs=1e-6)
    for c in ("s_x_error", "s_y_error", "s_a_error", "contour_error_px"):
        assert last[c] == pytest.approx(0.0, abs=1e-12), c


# --------------------------------------------------------------------------- the seed's NEES


def test_seed_nees_uses_the_step_covariance(small_book):
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.shape_tracker import ShapeTracker, ShapeTrackerConfig

    ds = open_dataset(small_book)
    uv, _ = ds.contours()
    frame = next(ds.frames())
    tr = ShapeTracker(ShapeTrackerConfig(fps=ds.fps))
    tr.init(frame.image, uv[0])  # the filter's shape vector is 0: the init contour
    P = np.diag([4.0, 9.0, 0.01, 0.02, 0.03, 0.04])
    P[0, 1] = P[1, 0] = 1.0
    step = TrackStep(None, None, covariance=P)
    # the truth moved (3, 6) px: e = (-3, -6, 0, 0, 0, 0), and P^-1's translation block
    # is [[9, -1], [-1, 4]] / 35: e^T P^-1 e = (81 - 36 + 144) / 35
    nees, dof = tr.shape_error(uv[0] + np.array([3.0, 6.0]), step)
    assert dof == 6 and nees == pytest.approx(189 / 35, rel=1e-9)
    # the same error against another covariance: the NEES scales as its inverse
    nees2, _ = tr.shape_error(uv[0] + np.array([3.0, 6.0]), TrackStep(None, None,
                                                                       covariance=4 * P))
    assert nees2 == pytest.approx(189 / 35 / 4, rel=1e-9)


def test_contours_are_written_into_the_given_array():
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    uv = _square_truth(T=5)
    out = np.full((5, 8, 2), 7.0)  # stale values: every frame is overwritten, NaN if none
    script = {1: TrackStep(uv[1] + 30.0, None), 4: TrackStep(uv[4] + 1.0, None)}
    rows, contours = run_tracker(lambda: _Scripted(lambda k, c0: script[k]), _Recording(uv),
                                 FailureProtocol(skip=1), contours_out=out)
    assert contours is out
    assert [r["event"] for r in rows] == ["init", "track", "skip", "init", "track"]
    np.testing.assert_array_equal(out[[0, 3]], uv[[0, 3]])
    np.testing.assert_array_equal(out[1], uv[1] + 30.0)  # failed, but tracked
    np.testing.assert_array_equal(out[4], uv[4] + 1.0)
    assert np.isnan(out[2]).all()
    with pytest.raises(ValueError, match=r"contours_out: expected shape \(5, 8, 2\), got "
                                         r"\(5, 7, 2\)"):
        run_tracker(lambda: _Scripted(None), _Recording(uv), contours_out=np.zeros((5, 7, 2)))


# --------------------------------------------------------------------------- input types


def test_metrics_convert_their_inputs_to_float():
    # unsigned pixel coordinates: differences must not wrap around
    curve = np.array([[10, 10], [30, 10], [30, 30], [10, 30]], np.uint16)
    pts = np.array([[20, 35], [5, 20]], np.uint16)  # 5 px off the top and the left side,
    assert metrics.contour_to_curve_error(pts, curve) == 5.0  # whose directions are < 0
    # None (no value) is NaN: a miss for the precision, left out of the chi-square count
    assert metrics.precision_curve([0.5, None], thresholds=(1.0,)) == {1.0: 0.5}
    mid = chi2.ppf(0.5, 3)
    assert metrics.chi2_fraction_inside([None, mid, 1e9], [3, 3, None]) == 1.0
    # flags as numbers
    assert metrics.loss_detection([1.0, 1.0, 0.0], [1.0, 0.0, 1.0]) == (0.5, 0.5)
    assert metrics.recovery_frames([0.5, 0.0, 0.0], [None, None, 1.0]) == [1]


def test_failures_per_100_frames_of_one_processed_frame():
    from vsreplay.replay.evaluation import summarize

    df = pd.DataFrame({"event": ["skip", "track"], "status": ["", "lost"],
                       "failure": [False, True], "scored": [False, False]})
    s = summarize(df, 25.0)
    assert (s["failures"], s["failures_per_100_frames"]) == (1, 100.0)
    assert (s["loss_detection_precision"], s["loss_detection_recall"]) == (1.0, 1.0)


def test_run_loop_timings_and_row_types():
    import time

    from vsreplay.replay.api import TrackStep

    uv = _square_truth(T=3)

    class Slow(_Scripted):
        def init(self, image, contour_px):
            time.sleep(0.02)
            super().init(image, contour_px)

        def track(self, image):
            time.sleep(0.02)
            return super().track(image)

    from vsreplay.replay.runner import FailureProtocol, run_tracker

    H = np.eye(3, dtype=np.int64)
    rows, _ = run_tracker(lambda: Slow(lambda k, c0: TrackStep(uv[k], H)), _Recording(uv),
                          FailureProtocol())
    # wall time of init and of each step, ms (slept 20 ms; well under a second here)
    assert 20.0 <= rows[0]["init_ms"] < 1000.0
    assert all(20.0 <= r["step_ms"] < 1000.0 for r in rows[1:])
    assert rows[1]["H"].dtype == np.float64  # homographies stored as float64
    rows, _, _ = _run(uv, lambda k, c0: TrackStep(uv[k] + 50.0, None), skip=1)
    assert [(r["event"], r["status"]) for r in rows] == [("init", "tracking"), ("track",
                                                         "tracking"), ("skip", "")]


def test_frame_table_with_few_or_no_visible_samples(small_book):
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.evaluation import frame_table
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    ds = open_dataset(small_book)
    uv, _ = ds.contours()
    T, N = uv.shape[:2]
    flags = np.ones((T, N), np.uint8)
    flags[0] = 0
    # 1: nothing visible; 2: two neighbouring samples; 3: one; 4: all but a stretch in
    # the middle of a side
    flags[2, 100:102] = 0
    flags[3, 100] = 0
    flags[4] = 0
    flags[4, 40:80] = 1
    shift = np.array([3.0, 4.0])
    steps = {k: TrackStep(uv[k] + shift, None) for k in range(1, T)}
    masked = _Masked(ds, flags)
    rows, tracked = run_tracker(lambda: _Replay(steps, 0), masked, FailureProtocol(reinit=False))
    df = frame_table(masked, rows, tracked)
    assert df["failure"].tolist() == [False, True, False, True, False]
    assert np.isnan(df.iloc[1]["contour_error_px"]) and np.isnan(df.iloc[1]["alignment_error_px"])
    for k in (2, 4):
        vis = flags[k] == 0
        assert df.iloc[k]["contour_error_px"] == pytest.approx(
            _brute_curve_error(uv[k][vis] + shift, uv[k], flags[k]), abs=1e-9), k  # px
    # the hidden stretch counts: against the whole curve the error would be another
    vis = flags[4] == 0
    assert abs(_brute_curve_error(uv[4][vis] + shift, uv[4])
               - df.iloc[4]["contour_error_px"]) > 1e-3
    # one visible sample: no visible segment to measure against, but an alignment error
    assert np.isnan(df.iloc[3]["contour_error_px"])
    assert df.iloc[3]["alignment_error_px"] == pytest.approx(5.0, abs=1e-9)


def test_frame_table_columns_without_a_tracker_or_a_planar_target(small_book):
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.evaluation import frame_table
    from vsreplay.replay.runner import FailureProtocol, run_tracker

    ds = open_dataset(small_book)
    uv, _ = ds.contours()
    T = len(uv)
    # a tracker that never starts: every frame an init failure or a skip; the error
    # columns are still there, NaN, and so are the occlusion columns (truth without them)
    rows, tracked = run_tracker(lambda: _Scripted(None, init_error=lambda k: True), ds,
                                FailureProtocol(skip=1))
    truth = ds.truth().drop(columns=["occluded_fraction", "inview_fraction"])
    df = frame_table(_Masked(ds, truth=truth), rows, tracked)
    for c in ("contour_error_px", "alignment_error_px", "occluded_fraction",
              "inview_fraction"):
        assert df[c].dtype == np.float64 and df[c].isna().all(), c
    # a target that is not planar has no moment or rotation features
    steps = {k: TrackStep(np.array(uv[k]), _G(ds.truth().iloc[k])
                          @ np.linalg.inv(_G(ds.truth().iloc[0]))) for k in range(1, T)}
    rows, tracked = run_tracker(lambda: _Replay(steps, 0), ds, FailureProtocol())
    df = frame_table(_Masked(ds, planar=False), rows, tracked)
    assert df["scored"].sum() == T - 1
    assert not {"s_x_error", "s_y_error", "s_a_error", "thetau_error_deg"} & set(df.columns)
    # a planar target whose tracked contour has no area: the features cannot be computed
    flat = {k: TrackStep(np.column_stack([uv[k][:, 0], np.full(len(uv[k]), uv[k][0, 1])]),
                         steps[k].homography) for k in range(1, T)}
    rows, tracked = run_tracker(lambda: _Replay(flat, 0), ds, FailureProtocol(fail_px=1e4))
    df = frame_table(ds, rows, tracked)
    assert df["scored"].sum() == T - 1
    assert df["thetau_error_deg"].dtype == np.float64 and df["thetau_error_deg"].isna().all()
    assert "s_x_error" not in df.columns


def test_run_json_of_a_scored_dataset(small_book, tmp_path):
    import json

    from vsreplay.dataset import open_dataset
    from vsreplay.replay.api import TrackStep
    from vsreplay.replay.runner import FailureProtocol
    from vsreplay.replay.scoring import score_dataset

    ds = open_dataset(small_book)
    uv, _ = ds.contours()
    # frame 1 fails (30 px); 2 skipped; 3 init; 4 tracked 2 px off
    steps = {1: TrackStep(uv[1] + 30.0, None), 4: TrackStep(uv[4] + np.array([2.0, 0.0]), None)}
    starts = iter([0, 3])

    class Tracker(_Replay):
        def __init__(self, steps, start):
            super().__init__(steps, start)
            self.gain = 0.5

    # (the factory is called at each initialisation; the configuration is the first's)
    run = score_dataset(ds, TrackerEntry("mine", lambda: Tracker(steps, next(starts))),
                        tmp_path / "run", FailureProtocol(fail_px=8.0, skip=1))
    assert run == json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["dataset"] == {
        "path": str(small_book.resolve()), "scenario": ds.manifest["scenario"],
        "seed": ds.manifest["seed"], "frames": 5, "fps": ds.fps,
        "manifest_sha256": __import__("hashlib").sha256(
            (small_book / "manifest.json").read_bytes()).hexdigest()}
    assert run["protocol"] == {"fail_px": 8.0, "skip_frames": 1,
                               "reinit": "true contour of the frame after the skip"}
    # its plain numbers (the first tracker's, made for frame 0: k = 0), as it was made
    assert run["tracker"] == {"name": "mine", "origin": "a Python factory",
                              "capabilities": "contour", "config": {"k": 0, "gain": 0.5}}
    assert run["vsreplay_version"] and run["metric_spec_version"] == "1.0"
    assert run["summary"]["failures"] == {"value": 1, "unit": "count"}
    # the occlusion bins count the scored and the failed frames (4 and 1), not init/skip
    first = run["occlusion_bins"][0]
    assert (first["occluded_from"], first["frames"], first["failure_rate"]) == (0.0, 2, 0.5)
    e1 = _brute_curve_error(uv[1] + 30.0, uv[1])
    e4 = _brute_curve_error(uv[4] + np.array([2.0, 0.0]), uv[4])
    assert first["contour_error_mean_px"] == pytest.approx((e1 + e4) / 2, abs=1e-9)
    assert sum(b["frames"] for b in run["occlusion_bins"]) == 2


# --------------------------------------------------------------------------- survivors left
# mutmut 3.10 survivors that no test can kill, each an equivalent mutant (same results):
# metrics.contour_to_curve_error
#   mutmut_49 k = min(5, ...): more candidate segments; the same nearest one whenever it is
#     among the 4 with the nearest midpoints (always on dataset-like sampling, see
#     test_contour_error_against_brute_force)
#   mutmut_55 idx = None: every segment a candidate (brute force): the same distance there
#   mutmut_79, _92 einsum "MKJ,MKJ->MK": upper-case subscripts, the same contraction
# metrics.recovery_frames mutmut_20, _21, _27, _33, _34 (k = 1, k -= 1, j = 1): endless
#   loops, reported as "timeout" (caught: the test never ends in time), not survivors
# runner.run_tracker
#   mutmut_32 skip_until = -2: frame indices start at 0, so k <= -1 and k <= -2 agree
#   mutmut_35 contours[k] = None: numpy stores None in a float64 array as NaN
#   mutmut_36 to _45 (when and on what release_pages runs): memory only; release_pages
#     skips arrays that are not memory-mapped (None included) and changes no value
#   mutmut_119, _143 (1001.0 * elapsed): 0.1 % of a wall-clock time, below its jitter
# evaluation._FeatureTruth
#   __init__ mutmut_3 self.ref_uv = None: the attribute is never read
#   __init__ mutmut_17, _22, _24 and thetau mutmut_4, _7 (fewer or no desired points for
#     decompose_homography): the points only veto solutions behind a camera, and the
#     normal hint alone picks the physical one (with and without the points, the same
#     rotation for each of 40 000 random desired/current pose pairs, tilted planes too)
# evaluation.frame_table (numbered as in the run of replay/evaluation.py,
# docs/mutation-testing.md)
#   mutmut_18 to _27: release_pages again (memory only)
#   mutmut_68, _69 (!= "XXskipXX"): a skipped frame's contour is NaN, so it takes the
#     no-contour branch anyway
#   mutmut_79, _88 (contour error with 0 or 1 visible samples): no segment has two
#     visible ends, and contour_to_curve_error returns NaN before using the points
#   mutmut_122 homography_to_truth(..., None): its third argument is not used
# evaluation._feature_errors mutmut_24 thetau None: pandas stores it as NaN (float column)
# evaluation._col mutmut_3, stage_timing mutmut_13 (to_numpy(dtype=None)): the columns are
#   float64 already (frame_table writes floats, NaN where none)
# evaluation.summarize
#   mutmut_4 (df[df["scored"]] for an empty table too): it is the empty table
#   mutmut_185, _218 (_mean of nothing): _mean returns None for no values
#   mutmut_293 (realtime_drops of no steps): it is 0
#   mutmut_311 (/ max(len(steps), 2)): with one step nothing can be dropped (0 / 1 = 0 / 2)
# runfolder.pooled mutmut_4, _6, _7 (concat without ignore_index): summarize selects rows
#   by masks built from the same frame, so a repeated index changes nothing
# runfolder.run_document, UNITS.get default (mutmut_67, _69, _70 of scoring._dataset_run,
#   where the document was built then): every summary key has a unit
#   (test_summary_by_hand), the default is never used
