"""Moment features for symmetric targets: (P_x, P_y), (S_x, S_y) of Tahri & Chaumette 2005.

Interaction matrices are checked as in ``test_features_servo.py``: against central finite
differences (one Richardson step) of the features under exact camera motions, the body
twist ``v`` (m/s, rad/s) moving the camera as ``cam2world @ se3.exp(v dt)`` and the planar
region (object plane ``z = 0``, world frame = object frame) projected anew.
"""

import numpy as np
import pytest

from vsreplay.features import moment_invariants as MI
from vsreplay.geometry import se3
from vsreplay.servo import laws as LW
from vsreplay.servo import measure, runs, twin
from vsreplay.servo.spec import load_servo_spec

EXACT = 1e-6  # relative finite-difference error bound (unitless) for exact matrices
Z_STAR = 0.45  # m, depth of the parallel views


def _fd_jacobian(f, cam2world, h=1e-3):
    """d f / d v for the 6 unit body twists: central differences, one Richardson step."""
    cols = []
    for k in range(6):
        e = np.zeros(6)
        e[k] = 1.0

        def diff(step, e=e):
            return (f(cam2world @ se3.exp(e * step)) - f(cam2world @ se3.exp(-e * step))) / (
                2 * step)

        cols.append((4.0 * diff(h / 2.0) - diff(h)) / 3.0)
    return np.stack(cols, axis=-1)


def _rel_err(L_fd, L):
    """Largest error of a row relative to that row's largest entry (unitless)."""
    scale = np.abs(L).max(axis=1)
    assert np.all(scale > 0), "an interaction matrix row is all zeros"
    return float((np.abs(L_fd - L).max(axis=1) / scale).max())


def _flat(xy):
    return np.column_stack([xy, np.zeros(len(xy))])


def _asymmetric():
    """An asymmetric, star-shaped polygon of 19 vertices in z = 0, shape (19, 3), m."""
    rng = np.random.default_rng(7)
    ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, 19))
    r = 0.05 * (1.0 + 0.3 * np.cos(ang - 0.9) + 0.15 * np.sin(2.0 * ang + 0.3)) * rng.uniform(
        0.85, 1.15, 19)
    return _flat(np.column_stack([r * np.cos(ang), r * np.sin(ang)]) + np.array([0.01, -0.006]))


_t = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
SHAPES = {
    "rectangle": _flat(np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [0.085, 0.12]),  # book
    "ellipse": _flat(np.column_stack([0.08 * np.cos(_t), 0.05 * np.sin(_t)])),  # 48-gon
    "trapezoid": _flat([[-0.06, -0.05], [0.06, -0.05], [0.03, 0.05], [-0.03, 0.05]]),
    "asymmetric": _asymmetric(),
}


def _random_cameras(rng, n):
    """Cameras looking at the origin region from random places, cam2world (n, 4, 4)."""
    out = []
    for _ in range(n):
        eye = [rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25), -rng.uniform(0.3, 0.7)]
        target = rng.uniform(-0.03, 0.03, 3) * [1, 1, 0]
        out.append(se3.look_at(eye, target, roll=rng.uniform(-np.pi, np.pi)))
    return out


POSES = {
    # parallel to the target plane, off-centre and rolled (x_g, y_g, μ11 != 0)
    "parallel": se3.pose_from_thetau([0.03, -0.02, -Z_STAR], [0.0, 0.0, 0.35]),
    "parallel-centred": se3.pose_from_thetau([0.0, 0.0, -Z_STAR], [0.0, 0.0, 0.0]),
    "tilted": se3.look_at([0.15, -0.1, -0.45], [0.0, 0.01, 0.0], roll=0.2),
    **{f"random{k}": T for k, T in enumerate(_random_cameras(np.random.default_rng(5), 3))},
}


def _xy(shape, cam2world):
    w2c = se3.invert(cam2world)
    p = SHAPES[shape] @ w2c[:3, :3].T + w2c[:3, 3]
    return p[:, :2] / p[:, 2:]


def _plane(cam2world):
    return MI.plane_coefficients(se3.invert(cam2world))


def _a_star(shape):
    return MI.polygon_raw_moments(_xy(shape, POSES["parallel-centred"]), 0)[0, 0]


# ======================================================================= interaction matrices

# (pair, shape, pose) with no zero row. Left out: P_y of a centrally symmetric view (0 with a
# zero gradient: test_the_p_pair_is_singular_for_a_symmetric_view) and the ellipse, whose
# every perspective image is an ellipse (test_an_ellipse_has_no_third_order_features).
FD_CASES = [(pair, shape, pose) for pair in ("p", "s") for shape in SHAPES for pose in POSES
            if shape != "ellipse"
            and not (pair == "p" and shape == "rectangle" and "parallel" in pose)
            and not (pair == "p" and shape == "trapezoid" and pose == "parallel-centred")]


def _features(shape, a_star, pair, alpha_near):
    """The features of ``shape`` seen from a camera, α taken modulo π near ``alpha_near``
    (the rectangle's and the trapezoid's α is ±π/2: the branch cut of ``orientation``)."""
    def f(cam2world):
        s = MI.moment_invariant_features(_xy(shape, cam2world), a_star, Z_STAR, pair)
        s[5] = LW._modulo_pi(s[5], alpha_near)
        return s
    return f


@pytest.mark.parametrize(("pair", "shape", "pose"), FD_CASES)
def test_interaction_matrix_by_finite_differences(pair, shape, pose):
    T = POSES[pose]
    a_star = _a_star(shape)
    s = MI.moment_invariant_features(_xy(shape, T), a_star, Z_STAR, pair)
    L = MI.moment_invariant_interaction_matrix(_xy(shape, T), _plane(T), a_star, Z_STAR, pair)
    L_fd = _fd_jacobian(_features(shape, a_star, pair, s[5]), T)
    err = _rel_err(L_fd, L)
    assert err < EXACT, (f"{pair}, {shape}, {pose}: finite-difference relative error "
                         f"{err:.2e} (unitless, |ΔL| / max|L| per row) >= {EXACT:.0e}")


def test_an_ellipse_has_no_third_order_features():
    """The perspective image of an ellipse is an ellipse, centrally symmetric: S_x, S_y and
    their rows vanish at every pose (up to the 48-gon's corners), so no pair of these
    features controls ω_x, ω_y for an elliptic target."""
    for pose, T in POSES.items():
        xy = _xy("ellipse", T)
        L = MI.moment_invariant_interaction_matrix(xy, _plane(T), _a_star("ellipse"), Z_STAR,
                                                   "s")
        s = MI.moment_invariant_features(xy, _a_star("ellipse"), Z_STAR, "s")
        assert np.abs(s[3:5]).max() < 1e-6 and np.abs(L[3:5]).max() < 1e-5, pose


def test_pair_rows_at_a_parallel_view_of_a_symmetric_region():
    """S_x, S_y react to ω_x, ω_y only, and S = 0; the α row is (0, 0, 0, 0, 0, -1)."""
    T = POSES["parallel-centred"]
    xy = _xy("rectangle", T)
    L = MI.moment_invariant_interaction_matrix(xy, _plane(T), _a_star("rectangle"), Z_STAR,
                                               "s")
    s = MI.moment_invariant_features(xy, _a_star("rectangle"), Z_STAR, "s")
    np.testing.assert_allclose(s[3:5], 0.0, atol=1e-12, err_msg="S_x, S_y of a rectangle")
    for r in (3, 4):
        np.testing.assert_allclose(L[r, [0, 1, 2, 5]], 0.0, atol=1e-10 * np.abs(L[r]).max(),
                                   err_msg=f"row {r}: v, ω_z columns > 1e-10 of the row max")
        assert np.abs(L[r, 3:5]).max() > 0.1, f"row {r}: no ω_x, ω_y response"
    np.testing.assert_allclose(L[5], [0, 0, 0, 0, 0, -1.0], atol=1e-12)


def test_the_p_pair_is_singular_for_a_symmetric_view():
    """Why "s" and not "p": P_y's row vanishes for a centrally symmetric view."""
    T = POSES["parallel-centred"]
    for shape in ("rectangle", "ellipse"):
        xy = _xy(shape, T)
        a_star = _a_star(shape)
        Lp = MI.moment_invariant_interaction_matrix(xy, _plane(T), a_star, Z_STAR, "p")
        Ls = MI.moment_invariant_interaction_matrix(xy, _plane(T), a_star, Z_STAR, "s")
        assert np.abs(Lp[4]).max() < 1e-12, f"{shape}: P_y row {Lp[4]}"
        assert np.linalg.matrix_rank(Lp, tol=1e-10) == 4, f"{shape}: rank of the p matrix"
        if shape == "rectangle":  # the ellipse has no usable pair at all (see above)
            assert np.linalg.cond(Ls) < 20, f"cond of the s matrix {np.linalg.cond(Ls)}"


def test_s_pair_omega_z_column_is_the_rotated_pair():
    """S_x + i S_y turns by -φ when the image turns by φ; ω_z turns it by -ω_z dt."""
    T = POSES["tilted"]
    xy = _xy("asymmetric", T)
    L = MI.moment_invariant_interaction_matrix(xy, _plane(T), 0.02, Z_STAR, "s")
    s = MI.moment_invariant_features(xy, 0.02, Z_STAR, "s")
    np.testing.assert_allclose(L[3:5, 5], [-s[4], s[3]], rtol=1e-12, atol=1e-15)


# ======================================================================= invariance


def _similar(xy, scale, phi, shift):
    R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    return scale * xy @ R.T + shift


@pytest.mark.parametrize("shape", ["asymmetric", "trapezoid"])
def test_p_pair_is_invariant_to_image_similarities(shape):
    xy = _xy(shape, POSES["tilted"])
    p = MI.moment_invariants(MI.polygon_centred_moments(xy, 3), "p")
    for scale, phi, shift in [(1.0, 0.0, [0.2, -0.1]), (1.0, 0.7, [0.0, 0.0]),
                              (2.3, 0.0, [0.0, 0.0]), (0.4, -2.1, [-0.3, 0.05])]:
        q = MI.moment_invariants(MI.polygon_centred_moments(_similar(xy, scale, phi, shift),
                                                            3), "p")
        np.testing.assert_allclose(q, p, rtol=1e-10, atol=0,
                                   err_msg=f"P_x, P_y: scale {scale}, φ {phi}, shift {shift}")


@pytest.mark.parametrize("shape", ["asymmetric", "trapezoid"])
def test_s_pair_is_invariant_to_translation_and_scale_and_turns_with_rotation(shape):
    xy = _xy(shape, POSES["tilted"])
    s = MI.moment_invariants(MI.polygon_centred_moments(xy, 3), "s")
    p = MI.moment_invariants(MI.polygon_centred_moments(xy, 3), "p")
    assert s @ s == pytest.approx(p[1], rel=1e-12), "|S|² = P_y"
    for scale, phi, shift in [(1.0, 0.0, [0.2, -0.1]), (1.0, 0.7, [0.0, 0.0]),
                              (2.3, 0.0, [0.0, 0.0]), (0.4, -2.1, [-0.3, 0.05])]:
        q = MI.moment_invariants(MI.polygon_centred_moments(_similar(xy, scale, phi, shift),
                                                            3), "s")
        want = np.array([[np.cos(phi), np.sin(phi)], [-np.sin(phi), np.cos(phi)]]) @ s
        np.testing.assert_allclose(q, want, rtol=0, atol=1e-10 * np.abs(s).max(),
                                   err_msg=f"S_x, S_y: scale {scale}, φ {phi}, shift {shift}")


# ======================================================================= which pair


def _desired_mu(name):
    spec, base = load_servo_spec(name)
    scene = runs.prepare(spec, base)[0]
    d = measure.truth(scene, scene.desired_cam2world)
    return MI.polygon_centred_moments(scene.camera.pixel_to_normalized(d.contour_px), 3)


@pytest.mark.parametrize(("shape", "pose", "want"), [
    ("rectangle", "parallel-centred", "s"), ("rectangle", "parallel", "s"),
    ("ellipse", "parallel-centred", "s"), ("ellipse", "parallel", "s"),
    ("trapezoid", "parallel-centred", "s"),  # mirror symmetric: c1, c2 lose a rank
    ("asymmetric", "parallel-centred", "c"), ("asymmetric", "parallel", "c"),
    ("asymmetric", "tilted", "c"),
])
def test_invariant_pair_of_polygons(shape, pose, want):
    mu = MI.polygon_centred_moments(_xy(shape, POSES[pose]), 3)
    assert MI.invariant_pair(mu) == want, f"{shape}, {pose}: asymmetry {MI.asymmetry(mu)}"


def test_invariant_pair_of_the_book_and_the_leaf():
    book, leaf = _desired_mu("book-moments"), _desired_mu("leaf-moments")
    assert MI.invariant_pair(book) == "s"
    assert max(MI.asymmetry(book)) < 1e-12
    assert MI.invariant_pair(leaf) == "c"
    assert min(MI.asymmetry(leaf)) > 10 * MI.SYMMETRY_THRESHOLD


def test_the_c_pair_is_singular_for_a_mirror_symmetric_view():
    T = POSES["parallel-centred"]
    xy = _xy("trapezoid", T)
    a_star = _a_star("trapezoid")
    mu = MI.polygon_centred_moments(xy, 3)
    assert MI.asymmetry(mu)[0] > 0.03  # not centrally symmetric: c2 is defined
    Lc = MI.moment_invariant_interaction_matrix(xy, _plane(T), a_star, Z_STAR, "c")
    Ls = MI.moment_invariant_interaction_matrix(xy, _plane(T), a_star, Z_STAR, "s")
    assert np.linalg.cond(Lc) > 1e12 and np.linalg.cond(Ls) < 100


def test_bad_pair():
    mu = MI.polygon_centred_moments(_xy("asymmetric", POSES["tilted"]), 3)
    with pytest.raises(ValueError, match="pair: expected one of"):
        MI.moment_invariants(mu, "q")
    square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1.0]]) * 0.1
    with pytest.raises(ValueError, match="not isotropic"):
        MI.moment_invariant_features(square, 0.04, Z_STAR, "s")


# ======================================================================= the servo law


def _controller(name):
    spec, base = load_servo_spec(name)
    scene, law, _, cfg, *_ = runs.prepare(spec, base)
    return scene, twin.Controller(scene, law, cfg)


def test_book_law_uses_the_s_pair_and_alpha_modulo_pi():
    scene, ctrl = _controller("book-moments")
    assert ctrl.ctx.constants["invariant_pair"] == "s"
    cond = np.linalg.cond(ctrl.L_star)
    assert cond < 10, f"condition number of L* {cond:.3g}"
    # the book turned half a turn about the optical axis is the same view: no error
    half = scene.desired_cam2world @ se3.pose_from_thetau([0.0, 0.0, 0.0], [0.0, 0.0, np.pi])
    _, e, _ = ctrl.error(measure.truth(scene, half))
    np.testing.assert_allclose(e, 0.0, atol=1e-9, err_msg="error after a half turn")
    turned = scene.desired_cam2world @ se3.pose_from_thetau([0.0, 0.0, 0.0],
                                                            [0.0, 0.0, np.pi + 0.2])
    _, e, _ = ctrl.error(measure.truth(scene, turned))
    assert e[5] == pytest.approx(-0.2, abs=1e-9), "α error of a turn π + 0.2 rad"


def test_leaf_law_keeps_the_c_pair_and_alpha_modulo_2pi():
    scene, ctrl = _controller("leaf-moments")
    assert ctrl.ctx.constants["invariant_pair"] == "c"
    half = scene.desired_cam2world @ se3.pose_from_thetau([0.0, 0.0, 0.0], [0.0, 0.0, np.pi])
    _, e, _ = ctrl.error(measure.truth(scene, half))
    assert abs(e[5]) == pytest.approx(np.pi, abs=1e-6), "a half turn of the leaf is seen"


@pytest.mark.parametrize("name", ["book-moments", "leaf-moments"])
def test_moment_servo_converges(name):
    spec, base = load_servo_spec(name)
    result, summary, _ = runs.run_spec(spec, base)
    assert result.stop_reason == "converged", f"{name}: {result.stop_reason}"
    assert summary["final_position_error_mm"] < 1.0
    assert summary["final_orientation_error_deg"] < 0.1


def test_modulo_pi_branch():
    for a_star in (-np.pi / 2 + 1e-3, 0.3, np.pi / 2):
        for d in (-1.5, -0.2, 0.0, 0.4, 1.5):
            for k in (-1, 0, 1):
                got = LW._modulo_pi(a_star + d + k * np.pi, a_star)
                assert got == pytest.approx(a_star + d, abs=1e-12)
