"""The seed tracker's parts against independent references."""

import cv2
import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from vsreplay.geometry.homography import apply_homography, homography_from_points
from vsreplay.replay import bspline, kalman
from vsreplay.replay.edges import EdgeSearch
from vsreplay.replay.shape_tracker import ShapeTracker, ShapeTrackerConfig

# --------------------------------------------------------------------------- B-splines


def test_basis_is_a_partition_of_unity_and_derivative_sums_to_zero():
    s = np.linspace(0, 12, 997)
    B = bspline.basis_matrix(12, s)
    dB = bspline.basis_matrix(12, s, derivative=1)
    np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(dB.sum(axis=1), 0.0, atol=1e-12)
    assert B.min() >= -1e-15  # non-negative


def test_rectangle_is_reproduced_exactly_with_tripled_corners():
    corners = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]])
    Q = np.repeat(corners, 3, axis=0)  # a cubic B-spline is straight between triple points
    curve = bspline.ClosedBSpline(12, 600).points(Q)
    on_edge = np.minimum.reduce([np.abs(curve[:, 1]), np.abs(curve[:, 1] - 2.0),
                                 np.abs(curve[:, 0]), np.abs(curve[:, 0] - 4.0)])
    assert on_edge.max() < 1e-12
    for c in corners:  # and passes through every corner
        assert np.min(np.linalg.norm(curve - c, axis=1)) < 1e-12


@pytest.mark.parametrize("n_control, bound", [(8, 2e-3), (16, 1.2e-4), (32, 8e-6)])
def test_circle_fit_converges_at_fourth_order(n_control, bound):
    a = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    circle = np.column_stack([np.cos(a), np.sin(a)]) * 100.0
    sp = bspline.ClosedBSpline(n_control, 2000)
    Q = sp.fit(circle)
    r = np.linalg.norm(sp.points(Q), axis=1)
    assert np.max(np.abs(r - 100.0)) / 100.0 < bound  # ~h^4: x16 per halving


def test_shape_space_is_the_affine_map_of_the_template():
    rng = np.random.default_rng(0)
    Qs = rng.normal(size=(10, 2)) * 50
    X = np.array([3.0, -2.0, 0.1, -0.05, 0.02, 0.03])
    Q = (bspline.shape_matrix(Qs) @ X).reshape(2, -1).T + Qs  # Q = W X + Q*
    A, t = bspline.affine_of(X)
    np.testing.assert_allclose(Q, Qs @ A.T + t, atol=1e-12)
    np.testing.assert_allclose(bspline.shape_vector(A, t), X, atol=1e-15)


# --------------------------------------------------------------------------- Kalman


def test_ar2_stationary_variance_is_one():
    F, Q = kalman.ar2_model([(1, 2.0, 3.0, 1.0)], 0.04)
    P = solve_discrete_lyapunov(F, Q)
    assert P[0, 0] == pytest.approx(1.0, rel=1e-9)
    a0, a1, _ = kalman.ar2_coefficients(2.0, 3.0, 0.04)
    assert a0 == pytest.approx(2 * np.exp(-0.08) * np.cos(0.12))
    assert a1 == pytest.approx(-np.exp(-0.16))
    assert np.all(np.abs(np.linalg.eigvals(F)) < 1)  # the corrected indices are stable


def test_pure_functions_and_stateful_wrapper_agree():
    rng = np.random.default_rng(1)
    F, Q = kalman.ar2_model([(2, 1.0, 0.0, 100.0), (4, 1.0, 0.5, 0.3)], 0.04)
    x0, P0 = rng.normal(size=12), np.diag(rng.uniform(0.5, 2.0, 12))
    kf = kalman.KalmanFilter(x0.copy(), P0.copy(), F, Q)
    x, P = x0.copy(), P0.copy()
    for _ in range(5):
        H = rng.normal(size=(30, 12))
        z = rng.normal(size=30)
        r = rng.uniform(0.5, 2.0, 30)
        x, P = kalman.predict(x, P, F, Q)
        x, P, _, nis = kalman.update(x, P, z, H, r)
        kf.predict()
        kf.update(z, H, r)  # information form inside
        np.testing.assert_allclose(kf.x, x, atol=1e-12, rtol=0)
        np.testing.assert_allclose(kf.P, P, atol=1e-12, rtol=0)
        assert kf.nis == pytest.approx(nis, rel=1e-10)


# --------------------------------------------------------------------------- edges


def _step_image(angle_deg, centre=(100.3, 100.0), ss=16, size=200):
    yy, xx = np.mgrid[0:size * ss, 0:size * ss]
    u, v = (xx + 0.5) / ss - 0.5, (yy + 0.5) / ss - 0.5
    n = np.array([np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))])
    inside = (u - centre[0]) * n[0] + (v - centre[1]) * n[1] < 0
    img = (60.0 + 120.0 * inside).reshape(size, ss, size, ss).mean(axis=(1, 3))
    return img.astype(np.float32), n, np.asarray(centre)


@pytest.mark.parametrize("angle", [0.0, 20.0, 45.0, 70.0])
def test_edge_search_finds_a_step_edge(angle):
    img, n, c = _step_image(angle)
    rng = np.random.default_rng(2)
    along = rng.uniform(-60, 60, 200)
    off = rng.uniform(-3, 3, 200)
    pts = c + along[:, None] * np.array([-n[1], n[0]]) + off[:, None] * n
    found, strength = EdgeSearch().search(img, pts, np.tile(n, (200, 1)), 6.0,
                                          polarity=-np.ones(200))
    err = found + off
    # measured: mean |error| 0.017-0.032 px, largest 0.072 px (45 deg)
    assert np.mean(np.abs(err)) < 0.05
    assert np.max(np.abs(err)) < 0.1
    assert strength.mean() == pytest.approx(120.0, rel=0.1)  # the kernel is step-normalised


def test_edge_search_prefers_the_profile_it_was_shown():
    # two parallel edges of the same polarity: the recorded profile picks the right one
    img = np.full((60, 120), 200.0, np.float32)
    img[:, 40:43] = 0.0    # edge A at u = 39.5: bright -> black, a 3 px line (strong)
    img[:, 80:] = 120.0    # edge B at u = 79.5: bright -> gray, gray beyond (weaker)
    es = EdgeSearch(threshold=5.0)
    n = np.tile([1.0, 0.0], (10, 1))
    ref = es.profiles(img, np.column_stack([np.full(10, 79.5), np.arange(20, 30.0)]), n)
    pts = np.column_stack([np.full(10, 60.0), np.arange(20, 30.0)])
    plain, _ = es.search(img, pts, n, 25.0, polarity=-np.ones(10))
    chosen, _ = es.search(img, pts, n, 25.0, polarity=-np.ones(10), templates=ref)
    np.testing.assert_allclose(chosen, 19.5, atol=0.05)  # edge B, 19.5 px from u = 60
    np.testing.assert_allclose(plain, -20.5, atol=0.6)  # without it: the stronger edge A


# --------------------------------------------------------------------------- matching


def _ray_polygon_offsets(points, normals, polygon):
    """Signed distance along each normal to the first crossing of a closed polygon."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    out = np.full(len(points), np.nan)
    for i, (p, n) in enumerate(zip(points, normals, strict=True)):
        d = b - a
        den = n[0] * d[:, 1] - n[1] * d[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a[:, 0] - p[0]) * d[:, 1] - (a[:, 1] - p[1]) * d[:, 0]) / den
            s = ((a[:, 0] - p[0]) * n[1] - (a[:, 1] - p[1]) * n[0]) / den
        ok = (s >= 0) & (s <= 1) & np.isfinite(t)
        if ok.any():
            out[i] = t[ok][np.argmin(np.abs(t[ok]))]
    return out


def test_perspective_matching_recovers_a_known_homography_from_exact_normal_measurements():
    a = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    r = 60 + 15 * np.cos(3 * a)
    template = np.column_stack([160 + r * np.cos(a), 120 + r * np.sin(a)])
    H_true = np.array([[1.05, 0.08, 6.0], [-0.04, 0.97, -4.0], [2e-4, -1.5e-4, 1.0]])
    truth = apply_homography(H_true, template)
    tr = ShapeTracker(ShapeTrackerConfig(points=False))  # the edge solver alone
    tr.init(np.zeros((240, 320), np.uint8), template)
    tr.polarity = np.ones(len(tr.template))
    tr.profiles = None

    class Exact:  # measurements: the exact distance along each normal to the true curve
        @staticmethod
        def search(gray, pts, normals, half, polarity=None, sigma_prior=None, templates=None,
                   log_ratios=None):
            return _ray_polygon_offsets(pts, normals, truth), np.ones(len(pts))

    tr.match_edges = Exact()
    H0 = np.array([[1.0, 0.0, 3.0], [0.0, 1.0, -2.0], [0.0, 0.0, 1.0]])
    H, iterations, inliers, matched, constrained = tr._match(np.zeros((240, 320), np.float32),
                                                             H0)
    assert constrained == 8  # a three-lobed outline fixes every direction
    np.testing.assert_allclose(matched, apply_homography(H, tr.template), atol=1e-9)  # px
    err = np.abs(apply_homography(H, template) - truth).max()
    assert err < 0.05  # px: limited by the polygonal truth (400 vertices), not the solver
    assert iterations <= 10 and inliers > 0.95
    np.testing.assert_allclose(H, H_true, atol=2e-3 * np.abs(H_true).max())


def test_dlt_homography_from_points_is_exact():
    rng = np.random.default_rng(3)
    src = rng.uniform(0, 300, (30, 2))
    H_true = np.array([[0.9, 0.1, 12.0], [-0.05, 1.1, -8.0], [1e-4, 2e-4, 1.0]])
    H = homography_from_points(src, apply_homography(H_true, src))
    np.testing.assert_allclose(H, H_true, atol=1e-9)


def _book_lines(small_book, seed):
    """Frame 3 of the small book as float gray, and lines around its true contour moved
    by up to 3 px along their normals, with the frame-0 profiles as templates."""
    from vsreplay.dataset import open_dataset, read_image
    from vsreplay.replay.api import to_gray

    ds = open_dataset(small_book)
    uv, _ = ds.contours()
    gray0 = to_gray(read_image(ds.frame_path(0))).astype(np.float32)
    gray = to_gray(read_image(ds.frame_path(3))).astype(np.float32)
    tang = np.roll(uv[3], -1, axis=0) - np.roll(uv[3], 1, axis=0)
    normals = np.column_stack([tang[:, 1], -tang[:, 0]]) / np.linalg.norm(tang, axis=1)[:, None]
    rng = np.random.default_rng(seed)
    pts = uv[3] + rng.uniform(-3, 3, len(uv[3]))[:, None] * normals
    tang0 = np.roll(uv[0], -1, axis=0) - np.roll(uv[0], 1, axis=0)
    n0 = np.column_stack([tang0[:, 1], -tang0[:, 0]]) / np.linalg.norm(tang0, axis=1)[:, None]
    return gray0, gray, pts, normals, uv[0], n0


@pytest.mark.parametrize("options", ["plain", "polarity+prior", "all"])
def test_compiled_edge_search_equals_the_numpy_reference(small_book, options):
    import edge_reference

    gray0, gray, pts, normals, uv0, n0 = _book_lines(small_book, seed=4)
    es = EdgeSearch(threshold=5.0)
    kw = {}
    if options != "plain":
        t, g, _ = es.gradient(gray0, uv0, n0, 2.0)
        pol = np.where(g[:, len(t) // 2] < 0, -1.0, 1.0)  # each template edge's polarity
        kw = {"polarity": pol, "sigma_prior": np.linspace(0.8, 4.0, len(pts))}
    if options == "all":
        kw["templates"] = es.profiles(gray0, uv0, n0)
        kw["log_ratios"] = es.log_ratios(gray0, uv0, n0)
    half = np.linspace(3.0, 8.0, len(pts))
    got, got_s = es.search(gray, pts, normals, half, **kw)
    ref, ref_s = edge_reference.search(es, gray, pts, normals, half, **kw)
    assert np.isfinite(ref).mean() > 0.9  # the comparison is not over empty lines
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    np.testing.assert_allclose(got, ref, atol=1e-9, rtol=0, equal_nan=True)  # px
    np.testing.assert_allclose(got_s, ref_s, atol=1e-9, rtol=0)  # gray levels


def test_blocked_filter_sums_each_output_in_tap_order_to_the_bit():
    """The edge filter sums eight (four, one) outputs at a time: each must still be the
    plain left-to-right sum of its taps, border replicated, for any row length, tap
    count and output range (lo, hi) -- exact equality, not a tolerance."""
    from vsreplay.replay.edges import _filter_row, dog_kernel

    rng = np.random.default_rng(11)
    for trial in range(400):
        m = int(rng.integers(1, 70))
        taps = dog_kernel(1.2, 0.5) if trial % 2 else rng.normal(size=int(rng.choice([1, 3, 9])))
        prof = rng.normal(size=m) * 100.0
        lo = int(rng.integers(0, m))
        hi = int(rng.integers(lo, m))
        out = np.full(m, 7.0)
        _filter_row(prof, taps, out, lo, hi)
        pad = len(taps) // 2
        for j in range(m):
            want = 7.0  # outside [lo, hi]: untouched
            if lo <= j <= hi:
                want = 0.0
                for q, tq in enumerate(taps):
                    want += tq * prof[min(max(j + q - pad, 0), m - 1)]
            assert out[j] == want, (trial, j)


def test_lines_inside_the_image_sample_like_the_clamped_bilinear_to_the_bit():
    """The search's fast path for a line whose samples are all a pixel inside the image
    gives ``_bilinear``'s numbers exactly and marks them inside; a line reaching the
    border (or NaN) is left to the clamped path: nothing written, False."""
    from vsreplay.replay.edges import _bilinear, _sample_inside

    rng = np.random.default_rng(12)
    gray = rng.integers(0, 256, (37, 53)).astype(np.uint8)
    t = np.arange(-20, 21) * 0.5  # px
    taken = 0
    for trial in range(600):
        point = rng.uniform([-3.0, -3.0], [56.0, 40.0])
        a = rng.uniform(0, 2 * np.pi)
        normal = np.array([np.cos(a), np.sin(a)])
        if trial % 50 == 0:
            point[trial % 2] = np.nan
        first = int(rng.integers(0, len(t)))
        last = int(rng.integers(first, len(t)))
        prof = np.full(len(t), -1.0)
        inside = np.zeros(len(t), np.bool_)
        xs, ys = point[0] + t * normal[0], point[1] + t * normal[1]
        all_in = bool(np.all((xs[first:last + 1] >= 1) & (xs[first:last + 1] <= 51)
                             & (ys[first:last + 1] >= 1) & (ys[first:last + 1] <= 35)))
        assert _sample_inside(gray, point, normal, t, first, last, prof, inside) == all_in
        if not all_in:
            assert np.all(prof == -1.0) and not inside.any()
            continue
        taken += 1
        want = [_bilinear(gray, x, y) for x, y in zip(xs, ys, strict=True)][first:last + 1]
        assert list(prof[first:last + 1]) == want  # exact, not a tolerance
        assert inside[first:last + 1].all() and not inside[:first].any()
        assert np.all(prof[:first] == -1.0) and np.all(prof[last + 1:] == -1.0)
    assert 100 < taken < 550  # both paths were exercised


def test_compiled_point_glue_equals_its_numpy_forms():
    """The interior points' compiled arithmetic (shape_motion's map_points,
    affine_increment, shape_of, reset_state, points_agree) gives NumPy's numbers to the bit on the
    tracker's sizes (>= 4 points; NumPy takes another path for one row)."""
    from vsreplay.replay import shape_motion as sm
    from vsreplay.replay.shape_tracker import ShapeTracker

    rng = np.random.default_rng(5)
    for _ in range(300):
        G = np.eye(3) + rng.normal(size=(3, 3)) * [[0.1, 0.1, 50], [0.1, 0.1, 50],
                                                   [1e-4, 1e-4, 0.01]]
        uv = rng.uniform(0, 640, size=(int(rng.integers(4, 130)), 2))  # px
        np.testing.assert_array_equal(sm.map_points(G, uv), apply_homography(G, uv))
        X, X0 = (rng.normal(size=6) * [20, 20, 0.1, 0.1, 0.1, 0.1] for _ in range(2))
        tr = ShapeTracker.__new__(ShapeTracker)
        tr.centre = rng.uniform(100, 500, 2)
        tr._affine_fit_op = np.linalg.pinv(np.column_stack([uv - uv.mean(0),
                                                            np.ones(len(uv))]))
        np.testing.assert_array_equal(sm.affine_increment(X, X0, tr.centre),
                                      tr._affine_increment(X, X0))
        np.testing.assert_array_equal(sm.shape_of(uv + 1.5, tr._affine_fit_op, tr.centre),
                                      tr._shape_of(uv + 1.5))
        tr.centred = uv - uv.mean(0)
        tr.kf = kalman.KalmanFilter(np.zeros(12), np.eye(12), np.eye(12), np.eye(12))
        matched = apply_homography(G, uv)
        tr._reset_state(matched)
        X, residual = sm.reset_state(matched, tr._affine_fit_op, tr.centred, tr.centre)
        np.testing.assert_array_equal(X, tr.kf.x[:6])
        np.testing.assert_array_equal(residual, tr.residual)
        cur = apply_homography(G, uv) + rng.normal(size=uv.shape) * 3.0
        err = np.linalg.norm(apply_homography(G, uv) - cur, axis=1)
        np.testing.assert_array_equal(sm.points_agree(G, uv, cur, 3.0), err < 3.0)


def test_flow_window_and_kept_points_by_hand():
    """The flow's window: the points and their guesses (a shift of +10, -5 px) with a
    4 px margin, clipped to a 100 x 80 image; the kept points back in image px."""
    from vsreplay.replay import shape_motion as sm

    pts = np.array([[2.0, 30.0], [50.5, 70.25], [90.0, 10.0]])
    M = np.array([[1.0, 0.0, 10.0], [0.0, 1.0, -5.0], [0.0, 0.0, 1.0]])
    p0, p1, bounds = sm.flow_window(pts, M, 4.0, 100, 80)
    # x: min 2 - 4 -> 0 (clipped), max 100 + 4 -> 100; y: min 5 - 4 = 1, max 70.25 + 4 -> 75
    assert bounds == (0, 1, 100, 75)
    np.testing.assert_array_equal(p0[:, 0], (pts - [0, 1]).astype(np.float32))
    np.testing.assert_array_equal(p1[:, 0], (pts + np.array([10.0, -6.0])).astype(np.float32))
    tmpl = np.arange(6.0).reshape(3, 2)
    cur, kept = sm.flow_kept(p1, np.array([True, False, True]), 0, 1, tmpl)
    np.testing.assert_array_equal(cur, [[12.0, 25.0], [100.0, 5.0]])  # px
    np.testing.assert_array_equal(kept, tmpl[[0, 2]])


def test_coarse_window_and_hanning_by_hand():
    """The phase correlation's neighbourhood: a square template (corners 10..50 px)
    translated by X_prev = (+5, -3) px, with a 40 px margin, clipped to a 120 x 90 image;
    the Hanning window is OpenCV's, made once per size."""
    from vsreplay.replay import shape_motion as sm

    square = np.array([[10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]])
    centre = square.mean(axis=0)
    X_prev = np.array([5.0, -3.0, 0.0, 0.0, 0.0, 0.0])
    bounds = sm.coarse_window(X_prev, square - centre, centre, np.zeros((4, 2)), 40.0, 120, 90)
    # x: 15 - 40 -> 0, 55 + 40 = 95; y: 7 - 40 -> 0, 47 + 40 = 87
    assert bounds == (0, 0, 95, 87)
    win = sm._hanning((37, 21))
    np.testing.assert_array_equal(win, cv2.createHanningWindow((37, 21), cv2.CV_32F))
    assert sm._hanning((37, 21)) is win and not win.flags.writeable


def test_compiled_line_sampling_equals_scipy(small_book):
    import edge_reference

    from vsreplay.replay.edges import sample_lines

    _, gray, pts, normals, _, _ = _book_lines(small_book, seed=5)
    pts = pts.copy()
    pts[:5] = [[-3.0, 10.0], [0.0, 0.0], [319.0, 239.0], [330.0, 100.0], [100.0, 250.0]]
    t = np.linspace(-6.0, 6.0, 25)
    got, got_in = sample_lines(gray, pts, normals, t)
    ref, ref_in = edge_reference.sample_lines(gray, pts, normals, t)
    np.testing.assert_allclose(got, ref, atol=1e-9, rtol=0)  # gray levels, border replicated
    np.testing.assert_array_equal(got_in, ref_in)


# --------------------------------------------------------------------------- robust kernels


def test_homography_rows_are_the_derivatives_of_the_normal_displacement():
    from vsreplay.replay import robust

    rng = np.random.default_rng(8)
    Hn = np.array([[1.02, 0.05, 0.1], [-0.03, 0.98, -0.2], [0.04, -0.02, 1.0]])
    ps = rng.uniform(-1.5, 1.5, (20, 2))
    ang = rng.uniform(0, 2 * np.pi, 20)
    normals = np.column_stack([np.cos(ang), np.sin(ang)])
    J = robust.homography_rows(Hn, ps, normals)
    eps = 1e-6
    for k in range(8):  # central differences of n . h(p) in each of the 8 free entries
        d = np.zeros(9)
        d[k] = eps
        hp = apply_homography(Hn + d.reshape(3, 3), ps)
        hm = apply_homography(Hn - d.reshape(3, 3), ps)
        fd = np.sum(normals * (hp - hm), axis=1) / (2 * eps)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-9)


def test_matching_system_is_the_weighted_least_squares_of_its_rows():
    from vsreplay.replay import robust

    rng = np.random.default_rng(9)
    Hn = np.array([[1.0, 0.02, 0.0], [0.01, 1.0, 0.05], [0.01, 0.0, 1.0]])
    ps = rng.uniform(-1, 1, (50, 2))
    normals = rng.normal(size=(50, 2))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offset = rng.normal(0, 0.5, 50)
    offset[[3, 7]] = [40.0, np.nan]  # one gross outlier, one line without an edge
    pp = rng.uniform(-1, 1, (10, 2))
    res = rng.normal(0, 0.3, (10, 2))
    A, b, inl = robust.matching_system(Hn, ps, normals, offset, 0.01, 4.685, 0.3, pp, res,
                                       0.1, 0.5)
    # the same system by hand: robust scales and Tukey weights written out
    ok = np.isfinite(offset)
    d = offset[ok]
    scale = max(1.4826 * np.median(np.abs(d - np.median(d))), 0.3)
    q = d / (4.685 * scale)
    w = np.where(np.abs(q) < 1, (1 - q**2) ** 2, 0.0)
    dist = np.linalg.norm(res, axis=1)
    qp = dist / (4.685 * max(1.4826 * np.median(dist), 0.5))
    wp = np.where(np.abs(qp) < 1, (1 - qp**2) ** 2, 0.0) * 0.1
    ex, ey = np.tile([1.0, 0.0], (10, 1)), np.tile([0.0, 1.0], (10, 1))
    J = np.vstack([robust.homography_rows(Hn, ps[ok], normals[ok]),
                   robust.homography_rows(Hn, pp, ex), robust.homography_rows(Hn, pp, ey)])
    W = np.concatenate([w, wp, wp])
    r = np.concatenate([d, res[:, 0], res[:, 1]]) * 0.01
    np.testing.assert_allclose(A, (J.T * W) @ J, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(b, (J.T * W) @ r, rtol=1e-12, atol=1e-15)
    assert w[3] == 0.0  # the 40 px outlier is cut
    assert inl == pytest.approx(np.sum(w > 0) / 50)


@pytest.mark.parametrize("clockwise", [True, False])
def test_curve_normals_of_an_ellipse_point_outwards(clockwise):
    from vsreplay.replay import bspline, robust

    a = np.linspace(0, 2 * np.pi, 128, endpoint=False) * (1 if clockwise else -1)
    pts = np.column_stack([100 + 60 * np.cos(a), 80 + 25 * np.sin(a)])
    sp = bspline.ClosedBSpline(32, 128)  # as the tracker samples its template
    n = robust.curve_normals(sp.dB @ np.linalg.pinv(sp.B), pts)
    exact = np.column_stack([25 * np.cos(a), 60 * np.sin(a)])  # gradient of the implicit form
    exact /= np.linalg.norm(exact, axis=1, keepdims=True)
    np.testing.assert_allclose(n, exact, atol=5e-4)  # unit vectors; 1.4e-4 measured


# --------------------------------------------------------------------------- the tracker's steps


def _textured_frames(shifts_px, size=(240, 320), seed=11):
    """A texture of random plane waves (periods 8-30 px) inside a 120 x 90 px rectangle
    on a dark flat background, drawn exactly translated by each of ``shifts_px`` (K, 2) px,
    4 x 4 supersampled; and the rectangle's outline in the first frame (240 samples)."""
    rng = np.random.default_rng(seed)
    h, w = size
    k = rng.uniform(2 * np.pi / 30, 2 * np.pi / 8, 12)[:, None] * np.stack(
        [np.cos(th := rng.uniform(0, np.pi, 12)), np.sin(th)], axis=1)
    phase = rng.uniform(0, 2 * np.pi, 12)
    ss = 4
    yy, xx = np.mgrid[0:h * ss, 0:w * ss]
    u, v = (xx + 0.5) / ss - 0.5, (yy + 0.5) / ss - 0.5
    x0, y0, x1, y1 = 99.5, 74.5, 219.5, 164.5
    frames = []
    for dx, dy in shifts_px:
        pu, pv = u - dx, v - dy
        tex = 140 + 6 * np.sum(np.sin(k[:, 0, None, None] * pu + k[:, 1, None, None] * pv
                                       + phase[:, None, None]), axis=0)
        inside = (pu > x0) & (pu < x1) & (pv > y0) & (pv < y1)
        img = np.where(inside, tex, 30.0).reshape(h, ss, w, ss).mean(axis=(1, 3))
        frames.append(np.clip(np.round(img), 0, 255).astype(np.uint8))
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    side = [np.linspace(corners[i], corners[(i + 1) % 4], 60, endpoint=False) for i in range(4)]
    return frames, np.vstack(side)


def test_interior_points_follow_a_known_translation():
    # constant velocity (2.3, -1.4) px a frame; the flow runs on the target's
    # neighbourhood from the predicted positions, and must agree with plain
    # whole-image Lucas-Kanade from the last positions (the same minimum)
    v = np.array([2.3, -1.4])
    frames, contour = _textured_frames([k * v for k in range(6)])
    tr = ShapeTracker()
    tr.init(frames[0], contour)
    assert len(tr.pt_cur) >= 40
    lk = {"winSize": (13, 13), "maxLevel": 3, "criteria": (3, 30, 0.01)}
    for k in range(1, 6):
        before = tr.pt_cur.astype(np.float32)
        whole, ok, _ = cv2.calcOpticalFlowPyrLK(frames[k - 1], frames[k], before, None, **lk)
        assert ok.all()
        step = tr.track(frames[k])
        assert len(tr.pt_cur) == len(before)  # none lost, dropped or added here
        # px; measured <= 0.011 (LK's own 0.01 px stopping rule, from other starts)
        np.testing.assert_allclose(tr.pt_cur, whole.reshape(-1, 2), atol=0.02)
        moved = tr.pt_cur - tr.pt_template
        np.testing.assert_allclose(moved.mean(axis=0), k * v, atol=0.05)  # px; <= 0.035
        assert step.status == "tracking"
        err = np.linalg.norm(step.contour_px - (contour + k * v), axis=1)
        assert err.mean() < 0.25  # px; measured 0.11-0.17 (corners of a 8-bit rectangle)


def test_matching_starts_from_the_updated_contour_exactly():
    # the composed start homography maps the template onto the contour of the
    # updated shape vector, perspective remainder included (no point fit)
    from vsreplay.replay import bspline

    a = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    template = np.column_stack([160 + 70 * np.cos(a), 120 + 40 * np.sin(a)])
    tr = ShapeTracker(ShapeTrackerConfig(points=False))
    tr.init(np.zeros((240, 320), np.uint8), template)
    H_prev = np.array([[1.02, 0.05, 4.0], [-0.03, 0.99, -3.0], [3e-4, -2e-4, 1.0]])
    tr._reset_state(apply_homography(H_prev, tr.template))  # the last matched contour
    tr.H = H_prev
    x_prev = tr.kf.x[:6].copy()
    X = x_prev + np.array([3.0, -1.5, 0.02, -0.01, 0.015, -0.005])
    start = apply_homography(tr._affine_increment(X, x_prev) @ tr.H, tr.template)
    expected, _ = tr._contour(X, x_prev)
    np.testing.assert_allclose(start, expected, atol=1e-9)  # px
    # and the remainder is what the affine part leaves of the homography's contour
    A, t = bspline.affine_of(x_prev)
    np.testing.assert_allclose(tr.centred @ A.T + tr.centre + t + tr.residual,
                               apply_homography(H_prev, tr.template), atol=1e-9)


def test_edge_search_corner_cases_equal_the_reference():
    import edge_reference

    # a small sigma: template windows reach past the filter's taps (samples of one line
    # must not leak into the next)
    es = EdgeSearch(sigma=0.2, threshold=2.0)
    row = np.full(200, 50.0)
    row[100:], row[108:], row[95] = 151.0, 251.0, 0.0
    img = np.tile(row, (60, 1)).astype(np.float32)
    n = np.array([[1.0, 0.0]] * 2)
    tm = es.profiles(img, np.array([[107.5, 30.0]]), n[:1])
    for first in ([40.0, 10.0], [104.0, 10.0]):
        pts = np.array([first, [104.0, 30.0]])
        got, _ = es.search(img, pts, n, np.array([9.0, 5.0]), templates=np.vstack([tm, tm]))
        ref, _ = edge_reference.search(es, img, pts, n, np.array([9.0, 5.0]),
                                       templates=np.vstack([tm, tm]))
        np.testing.assert_allclose(got, ref, atol=1e-9, equal_nan=True)  # px
    # a weak edge chosen beside a strong one: the centroid stays in the chosen peak's
    # window in both
    es = EdgeSearch()
    row = np.full(200, 50.0)
    row[97:], row[101:] = 150.0, 166.0
    img = np.tile(row, (40, 1)).astype(np.float32)
    got, _ = es.search(img, np.array([[100.0, 20.0]]), np.array([[1.0, 0.0]]), 3.0)
    ref, _ = edge_reference.search(es, img, np.array([[100.0, 20.0]]), np.array([[1.0, 0.0]]),
                                   3.0)
    np.testing.assert_allclose(got, ref, atol=1e-9)  # px


def test_edge_search_bad_lines_give_no_edge_or_a_clear_error():
    es = EdgeSearch()
    img = np.tile(np.r_[np.full(50, 40.0), np.full(50, 200.0)], (40, 1)).astype(np.float32)
    pts = np.array([[np.nan, 20.0], [48.0, np.nan], [48.0, 20.0]])
    n = np.array([[1.0, 0.0], [1.0, 0.0], [np.nan, 0.0]])
    off, strength = es.search(img, pts, n, 5.0)
    assert np.isnan(off).all() and (strength == 0).all()  # NaN in, no edge out
    off, _ = es.search(img, pts[2:], np.array([[1.0, 0.0]]), 5.0)
    assert abs(off[0] - 1.5) < 0.05  # the edge at u = 49.5, 1.5 px along the normal
    with pytest.raises(ValueError, match=r"templates: expected shape \(3, L\)"):
        es.search(img, pts, n, 5.0, templates=np.zeros((2, 17)))
    with pytest.raises(ValueError, match="points and normals"):
        es.search(img, pts, n[:2], 5.0)


def test_curve_normals_of_a_collapsed_curve_are_nan():
    from vsreplay.replay import bspline, robust

    sp = bspline.ClosedBSpline(8, 32)
    n = robust.curve_normals(sp.dB @ np.linalg.pinv(sp.B), np.tile([10.0, 20.0], (32, 1)))
    assert np.isnan(n).all()


def test_robust_update_is_irls_over_the_covariance_form_update():
    rng = np.random.default_rng(12)
    n, m = 12, 60
    x = rng.normal(size=n)
    L = rng.normal(size=(n, n))
    P = L @ L.T + n * np.eye(n)
    H = np.zeros((m, n))
    H[:, :6] = rng.normal(size=(m, 6))
    z = H @ x + rng.normal(0, 1.0, m)
    z[[4, 17, 33]] += [25.0, -40.0, 60.0]  # gross outliers
    got_x, got_P, got_nis, got_dof = kalman.update_robust(x, P, z, H, 1.0, 4.685)
    # the same IRLS by hand, each pass the standard (covariance form) update
    w = np.ones(m)
    for _ in range(3):
        keep = w > 1e-6
        xp, Pp, _, nis = kalman.update(x, P, z[keep], H[keep], 1.0 / w[keep])
        r = z - H @ xp
        scale = max(1.4826 * np.median(np.abs(r - np.median(r))), 1.0)
        q = r / (4.685 * scale)
        w = np.where(np.abs(q) < 1, (1 - q**2) ** 2, 0.0)
    np.testing.assert_allclose(got_x, xp, atol=1e-9)
    np.testing.assert_allclose(got_P, Pp, atol=1e-9)
    assert got_nis == pytest.approx(nis, rel=1e-9)
    assert got_dof == int(keep.sum()) and got_dof <= m - 3  # the outliers are out


def test_the_motion_parameters_scale_with_the_image_width():
    c = ShapeTrackerConfig()
    assert c.for_width(640) is c and c.for_width(320) is c  # set at 640x480; kept below
    big = c.for_width(1280)
    for name in ShapeTrackerConfig.SCALED_PX:
        assert getattr(big, name) == pytest.approx(2.0 * getattr(c, name), rel=1e-12)
    assert (big.flow_window_px, big.point_erode_px) == (27, 12)  # odd window
    # noise, blur and localisation stay in px
    assert (big.measurement_sigma_px, big.edge_sigma_px, big.point_sigma_px) == (
        c.measurement_sigma_px, c.edge_sigma_px, c.point_sigma_px)
    # the tracker takes the scaled set when it starts on a 1280-wide image
    tracker = ShapeTracker()
    phi = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    img = np.full((960, 1280), 40, np.uint8)
    cv2.circle(img, (640, 480), 150, 200, -1, cv2.LINE_AA)
    tracker.init(img, np.column_stack([640 + 150 * np.cos(phi), 480 + 150 * np.sin(phi)]))
    assert tracker.cfg.max_half_length_px == pytest.approx(2.0 * c.max_half_length_px)
