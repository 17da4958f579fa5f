"""Servo features: moments of a contour, θu from a homography, 2½-D features.

Every interaction matrix is checked against central finite differences of the
feature under exact camera motions of the kinematic twin: for a body twist
``v`` (m/s, rad/s, current camera frame) the camera moves as
``cam2world @ se3.exp(v dt)``, the target polygon (plane ``z = 0`` of the
world/object frame) is projected anew (a polygon projects exactly to a
polygon) and the features are recomputed.
"""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vsreplay import features as F
from vsreplay.geometry import homography, polygon, se3
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.synth import shapes

CAM = PinholeCamera(800.0, 760.0, 321.3, 238.7, 640, 480)
Z_STAR = 0.5
# Desired camera: parallel to the target plane (optical axis along world +z),
# slightly off-centre and rolled about its axis so that x_g, y_g, n11 != 0.
DESIRED = se3.pose_from_thetau([0.015, -0.01, -Z_STAR], [0.0, 0.0, 0.35])
# A generic current camera (plane tilted in its view).
CURRENT = se3.look_at([0.12, -0.07, -0.62], [0.01, 0.02, 0.0], roll=0.5)
# Another parallel pose: closer, offset, rolled the other way.
PARALLEL = se3.pose_from_thetau([-0.04, 0.03, -0.33], [0.0, 0.0, -0.8])
TILTED = se3.look_at([0.15, -0.1, -0.45], [0.0, 0.0, 0.0], roll=0.2)

EXACT = 1e-6  # relative error bound where the matrix is exact
# Finite-difference step (m, rad) for features that go through the homography
# decomposition. At the desired pose a translation along the optical axis is
# t ∥ n, the branch point where the two physical solutions merge: rounding of
# H (~1e-13) becomes R errors of ~sqrt(1e-13 * |t|) ~ 1e-9 rad, so a step of
# 1e-3 gives 8e-7 relative error and 1e-2 gives 2e-7.
H_DECOMP = 1e-2


def _target():
    """Leaf outline of 200 vertices in the plane z = 0 of the world frame, shape (200, 3), m."""
    xy = shapes.leaf_outline(0.16, 0.08, bend=0.15, rotation=0.5, n=200) + np.array([0.02, -0.012])
    return np.column_stack([xy, np.zeros(len(xy))])


TARGET = _target()


def _to_cam(cam2world, pts):
    w2c = se3.invert(cam2world)
    return pts @ w2c[:3, :3].T + w2c[:3, 3]


def _contour(cam2world):
    return CAM.project(_to_cam(cam2world, TARGET))


A_STAR = F.normalized_area(_contour(DESIRED), CAM)
DESIRED_PX = _contour(DESIRED)


def _moment_s(cam2world):
    return F.normalized_features(_contour(cam2world), CAM, A_STAR, Z_STAR).s


def _true_G(cam2world, desired=DESIRED):
    n, d = homography.plane_in_camera(se3.invert(desired))
    return homography.plane_homography_px(CAM.K, CAM.K, se3.invert(cam2world) @ desired, n, d)


def _fd_jacobian(f, cam2world, h=1e-3):
    """d f / d v for the 6 unit body twists: central differences, one Richardson step."""
    cols = []
    for k in range(6):
        e = np.zeros(6)
        e[k] = 1.0

        def diff(step, e=e):
            plus = f(cam2world @ se3.exp(e * step))
            minus = f(cam2world @ se3.exp(-e * step))
            return (plus - minus) / (2.0 * step)

        cols.append((4.0 * diff(h / 2.0) - diff(h)) / 3.0)
    return np.column_stack(cols)


def _rel_err(L_fd, L):
    return float(np.abs(L_fd - L).max() / np.abs(L).max())


# ----------------------------------------------------------------------- polygon moments


@pytest.mark.parametrize("reverse", [False, True])
@pytest.mark.parametrize("start", [0, 2])
def test_polygon_moments_rectangle(reverse, start):
    x0, y0, w, h = 3.0, -2.0, 4.0, 1.5
    p = np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]])
    p = np.roll(p[::-1] if reverse else p, start, axis=0)
    m = polygon.polygon_moments(p)
    np.testing.assert_allclose([m.a, m.x_g, m.y_g, m.mu20, m.mu11, m.mu02],
                               [w * h, x0 + w / 2, y0 + h / 2, w**3 * h / 12, 0.0,
                                w * h**3 / 12], rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("reverse", [False, True])
def test_polygon_moments_triangle(reverse):
    b, h = 3.0, 2.0
    p = np.array([[0.0, 0.0], [b, 0.0], [0.0, h]]) + np.array([10.0, 20.0])
    m = polygon.polygon_moments(p[::-1] if reverse else p)
    # Right triangle with legs on the axes: mu11 = -b² h² / 72.
    np.testing.assert_allclose([m.a, m.x_g, m.y_g, m.mu20, m.mu11, m.mu02],
                               [b * h / 2, 10 + b / 3, 20 + h / 3, b**3 * h / 36,
                                -(b**2) * h**2 / 72, b * h**3 / 36], rtol=1e-12)


def test_polygon_moments_rotate_as_a_tensor():
    w, h, phi = 4.0, 1.5, 0.7
    p = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    Rm = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    m = polygon.polygon_moments(p @ Rm.T + [0.3, 0.2])
    M = Rm @ np.diag([w**3 * h / 12, w * h**3 / 12]) @ Rm.T
    np.testing.assert_allclose([[m.mu20, m.mu11], [m.mu11, m.mu02]], M, rtol=1e-12)


def test_polygon_moments_match_dense_rasterisation():
    """Second method: count the pixels of cv2.fillPoly at high resolution."""
    size, shift = 4000, 8
    xy = TARGET[:, :2]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    scale = 0.9 * size / (hi - lo).max()
    p = (xy - lo) * scale + 0.05 * size  # px of the dense grid
    mask = np.zeros((size, size), np.uint8)
    cv2.fillPoly(mask, [np.round(p * 2**shift).astype(np.int32)], 1, lineType=cv2.LINE_8,
                 shift=shift)
    rows, cols = np.nonzero(mask)
    area = len(rows)
    ug, vg = cols.mean(), rows.mean()
    mu20 = ((cols - ug) ** 2).sum() + area / 12.0  # + the moment of each unit pixel itself
    mu02 = ((rows - vg) ** 2).sum() + area / 12.0
    mu11 = ((cols - ug) * (rows - vg)).sum()
    m = polygon.polygon_moments(p)
    rel_area = abs(area - m.a) / m.a
    assert rel_area < 2e-3, rel_area
    assert max(abs(ug - m.x_g), abs(vg - m.y_g)) < 0.5  # px of a 4000 px grid
    scale2 = max(m.mu20, m.mu02)
    for got, want in [(mu20, m.mu20), (mu02, m.mu02), (mu11, m.mu11)]:
        assert abs(got - want) / scale2 < 3e-3, (got, want)


def test_polygon_moments_match_cv2_moments():
    """Third check, same method but independent code: cv2.moments of the contour."""
    p = _contour(CURRENT)
    m = polygon.polygon_moments(p)
    cm = cv2.moments(p.astype(np.float32).reshape(-1, 1, 2))
    np.testing.assert_allclose([m.a, m.x_g, m.y_g, m.mu20, m.mu11, m.mu02],
                               [cm["m00"], cm["m10"] / cm["m00"], cm["m01"] / cm["m00"],
                                cm["mu20"], cm["mu11"], cm["mu02"]], rtol=1e-5)


def test_polygon_moments_bad_input():
    with pytest.raises(ValueError, match=r"expected shape \(N, 2\), got \(4, 3\)"):
        polygon.polygon_moments(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="at least 3 vertices, got 2"):
        polygon.polygon_moments(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="non-zero area"):
        polygon.polygon_moments([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match="finite"):
        polygon.polygon_moments([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0]])


# ----------------------------------------------------------------------- moment features


@pytest.mark.parametrize("pose", [DESIRED, PARALLEL], ids=["desired", "parallel"])
def test_features_at_a_parallel_pose_are_the_3d_centroid(pose):
    """At a parallel pose a_n = Z (ERRATA 3) and (x_n, y_n, a_n) is the 3-D centroid."""
    f = F.normalized_features(_contour(pose), CAM, A_STAR, Z_STAR)
    m = polygon.polygon_moments(TARGET[:, :2])
    centroid_cam = _to_cam(pose, np.array([[m.x_g, m.y_g, 0.0]]))[0]
    np.testing.assert_allclose(f.s, centroid_cam, rtol=1e-12, atol=1e-14)
    assert f.n20 == pytest.approx(f.mu20 / f.a, rel=1e-15)
    assert (f.x_n, f.y_n, f.a_n) == tuple(f.s)


# The matrix of ERRATA 3 is exact only with the target plane parallel to the
# image: tested at the desired pose and at another parallel pose.
@pytest.mark.parametrize("pose", [DESIRED, PARALLEL], ids=["desired", "parallel"])
def test_moment_interaction_matrix_by_finite_differences(pose):
    L = F.moment_interaction_matrix(F.normalized_features(_contour(pose), CAM, A_STAR, Z_STAR))
    L_fd = _fd_jacobian(_moment_s, pose)
    assert L.shape == (3, 6)
    assert _rel_err(L_fd, L) < EXACT, _rel_err(L_fd, L)
    # Every entry, not only the largest ones.
    np.testing.assert_allclose(L_fd, L, atol=EXACT * np.abs(L).max())


def test_moment_interaction_matrix_off_the_parallel_pose():
    """Tilted plane: the ω columns stay exact (they do not depend on depth), the v ones do not."""
    L = F.moment_interaction_matrix(F.normalized_features(_contour(TILTED), CAM, A_STAR, Z_STAR))
    L_fd = _fd_jacobian(_moment_s, TILTED)
    assert _rel_err(L_fd[:, 3:], L[:, 3:]) < EXACT
    assert _rel_err(L_fd[:, :3], L[:, :3]) > 1e-2


# Parallel, with the target far off the optical axis (x_g ~ -0.2, y_g ~ 0.3), so
# that every term of the matrix matters.
OFF_AXIS = se3.pose_from_thetau([0.1, -0.12, -0.4], [0.0, 0.0, 0.2])


@pytest.mark.parametrize("mistake", ["no factor 4", "-s_y", "n02 - y_c^2"])
def test_paper_eq12_as_printed_is_wrong(mistake):
    """ERRATA 3: each of the seed's three slips in Eq. (12) alone fails the check."""
    f = F.normalized_features(_contour(OFF_AXIS), CAM, A_STAR, Z_STAR)
    k = 1.0 if mistake == "no factor 4" else 4.0
    e11, e12 = k * f.n11 - f.x_g * f.y_g / 2, k * f.n20 - f.x_g**2 / 2
    e21 = k * f.n02 - (f.y_g**2 if mistake == "n02 - y_c^2" else f.y_g**2 / 2)
    yx = f.y_n if mistake == "-s_y" else f.x_n
    L_paper = np.array([
        [-1, 0, 0, f.a_n * e11, -f.a_n * (1 + e12), f.y_n],
        [0, -1, 0, f.a_n * (1 + e21), -f.a_n * e11, -yx],
        [0, 0, -1, -1.5 * f.y_n, 1.5 * f.x_n, 0],
    ])
    L_fd = _fd_jacobian(_moment_s, OFF_AXIS)
    assert _rel_err(L_fd, F.moment_interaction_matrix(f)) < EXACT
    assert _rel_err(L_fd, L_paper) > 1e-3


def test_normalized_features_bad_input():
    with pytest.raises(ValueError, match=r"contour_px: expected shape \(N, 2\), got \(5,\)"):
        F.normalized_features(np.zeros(5), CAM, A_STAR, Z_STAR)
    with pytest.raises(ValueError, match="area_desired: expected a finite value > 0"):
        F.normalized_features(DESIRED_PX, CAM, 0.0, Z_STAR)
    with pytest.raises(ValueError, match="depth_desired: expected a finite value > 0 m"):
        F.normalized_features(DESIRED_PX, CAM, A_STAR, -1.0)


# ----------------------------------------------------------------------- θu


def _true_thetau(cam2world, convention):
    current2desired = se3.invert(DESIRED) @ cam2world
    R = current2desired[:3, :3]
    return Rotation.from_matrix(R if convention == "current2desired" else R.T).as_rotvec()


@pytest.mark.parametrize("convention", F.THETAU_CONVENTIONS)
@pytest.mark.parametrize("pose", [CURRENT, TILTED, DESIRED], ids=["current", "tilted", "desired"])
def test_thetau_interaction_matrix_by_finite_differences(convention, pose):
    L = F.thetau_interaction_matrix(_true_thetau(pose, convention), convention)
    L_fd = _fd_jacobian(lambda T: _true_thetau(T, convention), pose)
    assert L.shape == (3, 6)
    assert _rel_err(L_fd, L) < EXACT, _rel_err(L_fd, L)
    np.testing.assert_allclose(L_fd[:, :3], 0.0, atol=1e-9)


@pytest.mark.parametrize("pose", [CURRENT, TILTED, DESIRED], ids=["current", "tilted", "desired"])
def test_thetau_from_homography_by_finite_differences(pose):
    """θu through G and the decomposition: also checks that the right solution is chosen.

    At the desired pose the finite-difference steps (|t/d| <= 1e-3) fall in
    OpenCV's pure-rotation branch, so the closed-form decomposition is used.
    """

    def thetau(T):
        return homography.decompose_homography(_true_G(T), CAM, DESIRED_PX).current2desired_thetau

    dec = homography.decompose_homography(_true_G(pose), CAM, DESIRED_PX)
    np.testing.assert_allclose(dec.current2desired_thetau,
                               _true_thetau(pose, "current2desired"), atol=1e-12)
    L = F.thetau_interaction_matrix(dec.current2desired_thetau, "current2desired")
    L_fd = _fd_jacobian(thetau, pose, H_DECOMP)
    assert _rel_err(L_fd, L) < EXACT, _rel_err(L_fd, L)


@pytest.mark.parametrize("convention", F.THETAU_CONVENTIONS)
def test_paper_eq15_as_printed_matches_neither_convention(convention):
    """ERRATA 4: Eq. (15), +(I - θ/2 [u]x + ...), is wrong for both rotations."""
    tu = _true_thetau(CURRENT, convention)
    theta = np.linalg.norm(tu)
    W = se3.skew(tu / theta)
    c = 1 - np.sinc(theta / np.pi) / np.sinc(theta / (2 * np.pi)) ** 2
    L_paper = np.hstack([np.zeros((3, 3)), np.eye(3) - theta / 2 * W + c * W @ W])
    L_fd = _fd_jacobian(lambda T: _true_thetau(T, convention), CURRENT)
    assert _rel_err(L_fd, L_paper) > 0.1
    # ... while the docstring's formula (theta/2, sinc form) is what the function computes.
    sign = 1.0 if convention == "current2desired" else -1.0
    L_errata = sign * (np.eye(3) + sign * theta / 2 * W + c * W @ W)
    np.testing.assert_allclose(F.thetau_interaction_matrix(tu, convention)[:, 3:], L_errata,
                               atol=1e-14)


@pytest.mark.parametrize("convention", F.THETAU_CONVENTIONS)
def test_thetau_interaction_matrix_properties(convention):
    sign = 1.0 if convention == "current2desired" else -1.0
    np.testing.assert_array_equal(F.thetau_interaction_matrix(np.zeros(3), convention),
                                  np.hstack([np.zeros((3, 3)), sign * np.eye(3)]))
    rng = np.random.default_rng(5)
    for _ in range(5):
        tu = Rotation.random(random_state=rng).as_rotvec()
        L = F.thetau_interaction_matrix(tu, convention)
        np.testing.assert_allclose(L[:, 3:] @ tu, sign * tu, atol=1e-14)
    # Small-angle series and closed form agree where they meet.
    u = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    below = F.thetau_interaction_matrix(u * (1e-4 * (1 - 1e-9)), convention)
    above = F.thetau_interaction_matrix(u * (1e-4 * (1 + 1e-9)), convention)
    np.testing.assert_allclose(below, above, atol=1e-12)
    # Finite at theta = pi.
    assert np.all(np.isfinite(F.thetau_interaction_matrix(u * np.pi, convention)))


def test_thetau_interaction_matrix_bad_input():
    with pytest.raises(ValueError, match=r"thetau: expected shape \(3,\), got \(4,\)"):
        F.thetau_interaction_matrix(np.zeros(4))
    with pytest.raises(ValueError, match="convention: expected one of"):
        F.thetau_interaction_matrix(np.zeros(3), "c*Rc")


# ----------------------------------------------------------------------- decomposition


def _random_current(rng):
    eye = [rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), -rng.uniform(0.3, 0.9)]
    target = [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.0]
    return se3.look_at(eye, target, roll=rng.uniform(-np.pi, np.pi))


def test_decomposition_recovers_random_relative_poses():
    rng = np.random.default_rng(2024)
    for _ in range(20):
        current = _random_current(rng)
        desired2current = se3.invert(current) @ DESIRED
        dec = homography.decompose_homography(_true_G(current), CAM, DESIRED_PX)
        assert dec.n_solutions == 4
        assert dec.points_in_front is True
        np.testing.assert_allclose(dec.desired2current_R, desired2current[:3, :3], atol=1e-9)
        np.testing.assert_allclose(dec.current2desired_R, desired2current[:3, :3].T, atol=1e-9)
        np.testing.assert_allclose(dec.t_over_d, desired2current[:3, 3] / Z_STAR, atol=1e-9)
        np.testing.assert_allclose(dec.normal_desired, [0.0, 0.0, 1.0], atol=1e-9)
        np.testing.assert_allclose(dec.desired2current_thetau, -dec.current2desired_thetau,
                                   atol=1e-12)
        # Z / Z* of the desired points against their true depths.
        z_cur = _to_cam(current, TARGET)[:, 2]
        z_des = _to_cam(DESIRED, TARGET)[:, 2]
        np.testing.assert_allclose(dec.depth_ratio, z_cur / z_des, rtol=1e-6)
        np.testing.assert_allclose(homography.depth_ratio(-3.0 * dec.H, CAM, DESIRED_PX),
                                   z_cur / z_des, rtol=1e-6)
        # d / d* = det(H).
        _, d_cur = homography.plane_in_camera(se3.invert(current))
        assert dec.distance_ratio == pytest.approx(d_cur / Z_STAR, rel=1e-9)


def test_opencv_normals_are_in_the_desired_frame():
    """With a tilted desired plane, one solution is (R, t/d, n_desired); n_current is not."""
    desired = se3.look_at([0.1, -0.05, -0.5], [0.0, 0.0, 0.0], roll=0.3)
    n_des, d_des = homography.plane_in_camera(se3.invert(desired))
    for current in [CURRENT, TILTED]:
        d2c = se3.invert(current) @ desired
        H = homography.plane_homography_euclidean(d2c, n_des, d_des)
        sols = homography.homography_solutions(H)
        assert len(sols) == 4
        errs = [max(np.abs(R - d2c[:3, :3]).max(), np.abs(t - d2c[:3, 3] / d_des).max(),
                    np.abs(n - n_des).max()) for R, t, n in sols]
        assert min(errs) < 1e-9
        n_cur = d2c[:3, :3] @ n_des
        assert min(np.abs(n - n_cur).max() for _, _, n in sols) > 1e-2
        for R, t, n in sols:  # every solution reproduces H
            np.testing.assert_allclose(R + np.outer(t, n),
                                       homography.normalize_euclidean_homography(H), atol=1e-12)


def test_closed_form_agrees_with_opencv_on_large_motions():
    rng = np.random.default_rng(7)
    for _ in range(10):
        H = homography.normalize_euclidean_homography(np.linalg.solve(CAM.K, _true_G(
            _random_current(rng)) @ CAM.K))
        cv = homography.homography_solutions(H)
        cf = homography._closed_form_solutions(H)
        for R, t, n in cv:
            err = min(max(np.abs(R - R2).max(), np.abs(t - t2).max(), np.abs(n - n2).max())
                      for R2, t2, n2 in cf)
            assert err < 1e-10


def test_where_opencv_returns_nan_the_closed_form_decomposes():
    # the true Euclidean homography of perspective-strong (320x240) at frame 60: its plane
    # is parallel to the desired image (normal e3 to rounding), and
    # cv2.decomposeHomographyMat (OpenCV 4.x) returned NaN for all four solutions
    H = np.array([[9.8666359996161246e-01, 1.0171756682682957e-01, -4.3784403916654292e-03],
                  [-1.6269186681455730e-01, 6.4086116097729551e-01, 7.0923789862989829e-04],
                  [5.1280584226189125e-03, 7.6088797398149388e-01, 8.6493456806926028e-01]])
    solutions = homography.homography_solutions(H)
    assert len(solutions) == 4
    for R, t, n in solutions:
        assert np.all(np.isfinite(R)) and np.all(np.isfinite(t)) and np.all(np.isfinite(n))
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R + np.outer(t, n), H, atol=1e-12)  # H = R + t n^T
    # one of them has the normal along the optical axis
    assert max(abs(n[2]) for _, _, n in solutions) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("magnitude", [5e-4, 1e-6, 1e-9])
def test_small_translations_stay_accurate(magnitude):
    """OpenCV returns R = H (not a rotation) for |t/d| < ~5e-4; the closed form does not."""
    R_true = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    t = np.array([0.6, -0.3, 0.74]) * magnitude
    H = R_true + np.outer(t, [0.0, 0.0, 1.0])
    _, Rs_cv, _, _ = cv2.decomposeHomographyMat(H, np.eye(3))
    assert min(np.abs(R - R_true).max() for R in Rs_cv) > 0.5 * magnitude  # OpenCV's branch
    G = CAM.K @ H @ np.linalg.inv(CAM.K)
    dec = homography.decompose_homography(G, CAM, DESIRED_PX)
    np.testing.assert_allclose(dec.desired2current_R, R_true, atol=1e-12)
    np.testing.assert_allclose(dec.desired2current_R.T @ dec.desired2current_R, np.eye(3),
                               atol=1e-14)
    np.testing.assert_allclose(dec.t_over_d, t, atol=1e-12)
    if magnitude >= 1e-6:
        np.testing.assert_allclose(dec.normal_desired, [0.0, 0.0, 1.0], atol=1e-6)


@pytest.mark.parametrize("step", [1e-3, 1e-2, 0.1])
def test_translation_along_the_normal_is_ill_conditioned_but_bounded(step):
    """t ∥ n (the two solutions merge): R to ~1e-9 rad instead of ~1e-15."""
    current = DESIRED @ se3.exp([0.0, 0.0, step, 0.0, 0.0, 0.0])
    dec = homography.decompose_homography(_true_G(current), CAM, DESIRED_PX)
    R_true = (se3.invert(current) @ DESIRED)[:3, :3]
    assert np.abs(dec.desired2current_R - R_true).max() < 1e-7


def test_normal_hint_resolves_a_tilted_desired_plane():
    """Desired plane tilted: the hint (0, 0, 1) can pick the wrong solution, its true normal not."""
    rng = np.random.default_rng(11)
    wrong_default = 0
    for _ in range(60):
        az = rng.uniform(0.0, 2.0 * np.pi)
        tilt = np.radians(10.0)
        eye = 0.5 * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az),
                              -np.cos(tilt)])
        desired = se3.look_at(eye, [0.0, 0.0, 0.0], roll=rng.uniform(-1.0, 1.0))
        current = _random_current(rng)
        n_des, _ = homography.plane_in_camera(se3.invert(desired))
        G = _true_G(current, desired)
        pts = CAM.project(_to_cam(desired, TARGET))
        R_true = (se3.invert(current) @ desired)[:3, :3]
        dec = homography.decompose_homography(G, CAM, pts, normal_hint=n_des)
        np.testing.assert_allclose(dec.desired2current_R, R_true, atol=1e-9)
        np.testing.assert_allclose(dec.normal_desired, n_des, atol=1e-9)
        default = homography.decompose_homography(G, CAM, pts)
        wrong_default += int(np.abs(default.desired2current_R - R_true).max() > 1e-6)
    assert wrong_default > 0  # the default rule is only right for a parallel desired plane


def test_identity_and_pure_rotation():
    dec = homography.decompose_homography(np.eye(3), CAM, DESIRED_PX)
    np.testing.assert_allclose(dec.desired2current_R, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(dec.current2desired_thetau, 0.0, atol=1e-15)
    np.testing.assert_allclose(dec.depth_ratio, 1.0, atol=1e-15)
    R = Rotation.from_rotvec([0.05, 0.2, -0.4]).as_matrix()
    dec = homography.decompose_homography(CAM.K @ R @ np.linalg.inv(CAM.K), CAM)
    assert dec.n_solutions == 1
    np.testing.assert_allclose(dec.desired2current_R, R, atol=1e-14)
    np.testing.assert_array_equal(dec.t_over_d, 0.0)


def test_visibility_constraint_rejects_the_opposite_solutions():
    """A hint pointing away from the camera picks a non-physical solution unless points given."""
    G = _true_G(CURRENT)
    wrong = homography.decompose_homography(G, CAM, normal_hint=(0.0, 0.0, -1.0))
    assert wrong.normal_desired[2] < 0
    right = homography.decompose_homography(G, CAM, DESIRED_PX, normal_hint=(0.0, 0.0, -1.0))
    assert right.points_in_front is True
    m = np.column_stack([CAM.pixel_to_normalized(DESIRED_PX), np.ones(len(DESIRED_PX))])
    assert np.all(m @ right.normal_desired > 0)


def test_decomposition_bad_input():
    with pytest.raises(ValueError, match=r"G_px: expected shape \(3, 3\), got \(2, 3\)"):
        homography.decompose_homography(np.zeros((2, 3)), CAM)
    with pytest.raises(ValueError, match="rank >= 2"):
        homography.decompose_homography(np.diag([1.0, 0.0, 0.0]), CAM)
    with pytest.raises(ValueError, match=r"desired_points_px: expected shape \(N, 2\)"):
        homography.decompose_homography(np.eye(3), CAM, np.zeros((3, 3)))


# ----------------------------------------------------------------------- 2½-D


REF_INDEX = 37  # a vertex of the target as the reference point


def _features_2half_d(cam2world, convention="current2desired"):
    z_star = _to_cam(DESIRED, TARGET[REF_INDEX:REF_INDEX + 1])[0, 2]
    return F.features_2half_d(_true_G(cam2world), CAM, DESIRED_PX[REF_INDEX], z_star,
                              DESIRED_PX, convention)


@pytest.mark.parametrize("convention", F.THETAU_CONVENTIONS)
@pytest.mark.parametrize("pose", [CURRENT, DESIRED], ids=["current", "desired"])
def test_2half_d_features_and_matrix(convention, pose):
    f = _features_2half_d(pose, convention)
    p_cur = _to_cam(pose, TARGET[REF_INDEX:REF_INDEX + 1])[0]
    p_des = _to_cam(DESIRED, TARGET[REF_INDEX:REF_INDEX + 1])[0]
    np.testing.assert_allclose([f.x, f.y], p_cur[:2] / p_cur[2], atol=1e-12)
    assert f.depth == pytest.approx(p_cur[2], rel=1e-9)
    assert f.s[2] == pytest.approx(np.log(p_cur[2] / p_des[2]), abs=1e-9)
    np.testing.assert_allclose(f.s[3:], _true_thetau(pose, convention), atol=1e-12)
    L = F.interaction_matrix_2half_d(f)
    L_fd = _fd_jacobian(lambda T: _features_2half_d(T, convention).s, pose, H_DECOMP)
    assert L.shape == (6, 6)
    assert _rel_err(L_fd, L) < EXACT, _rel_err(L_fd, L)
    np.testing.assert_allclose(L_fd, L, atol=EXACT * np.abs(L).max())


def test_2half_d_bad_input():
    with pytest.raises(ValueError, match=r"reference_desired_px: expected shape \(2,\)"):
        F.features_2half_d(np.eye(3), CAM, np.zeros((1, 2)), 0.5)
    with pytest.raises(ValueError, match="thetau_convention"):
        F.features_2half_d(np.eye(3), CAM, [300.0, 200.0], 0.5, thetau_convention="x")
