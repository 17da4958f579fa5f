"""The compiled kernels of the servo step against the NumPy closed forms they replaced.

Each reference below is the NumPy code the kernel took the place of (issue 8), written
out here, so that the compiled arithmetic is held to it on random and edge-case inputs.
"""

import math

import numpy as np
import pytest

from vsreplay.features.points import point_interaction_matrix
from vsreplay.geometry import polygon, se3
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.servo import kinematics, laws, measure, twin

RNG_SEED = 20240608


def _exp_numpy(xi):
    w = xi[3:]
    th2 = float(w @ w)
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    W2 = W @ W
    if th2 < 1e-12:
        a, b, c = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        a, b, c = math.sin(th) / th, (1.0 - math.cos(th)) / th2, (th - math.sin(th)) / th**3
    T = np.eye(4)
    T[:3, :3] += a * W + b * W2
    T[:3, 3] = xi[:3] + b * (W @ xi[:3]) + c * (W2 @ xi[:3])
    return T


@pytest.mark.parametrize("angle", [0.0, 1e-9, 9e-7, 1e-3, 0.5, 3.0, np.pi])
def test_exp_and_exp_many_match_the_numpy_rodrigues_form(angle):
    rng = np.random.default_rng(RNG_SEED)
    xi = rng.normal(size=(20, 6))
    norms = np.linalg.norm(xi[:, 3:], axis=1, keepdims=True)
    xi[:, 3:] *= angle / norms
    many = se3.exp_many(xi)
    for x, T in zip(xi, many, strict=True):
        ref = _exp_numpy(x)
        np.testing.assert_allclose(se3.exp(x), ref, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(T, se3.exp(x))  # one kernel for both
    assert se3.exp(xi[0, :].tolist()).shape == (4, 4)  # array_like in
    with pytest.raises(ValueError, match=r"expected shape \(B, 6\)"):
        se3.exp_many(xi[:, :5])


def test_invert_matches_the_numpy_form_on_any_memory_layout():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        T = se3.exp(rng.normal(size=6))
        ref = np.eye(4)
        ref[:3, :3], ref[:3, 3] = T[:3, :3].T, -T[:3, :3].T @ T[:3, 3]
        for layout in (T, np.asfortranarray(T)):
            np.testing.assert_allclose(se3.invert(layout), ref, rtol=0, atol=1e-15)


def _point_rows_numpy(xy, depth):
    Z = np.asarray(depth, dtype=np.float64)
    n = Z.shape[-1]
    xy = np.asarray(xy, dtype=np.float64).reshape(*Z.shape[:-1], n, 2)
    x, y = xy[..., 0], xy[..., 1]
    iz = 1.0 / Z
    L = np.zeros((*Z.shape, 2, 6))
    L[..., 0, 0], L[..., 0, 2], L[..., 0, 3] = -iz, x * iz, x * y
    L[..., 0, 4], L[..., 0, 5] = -(1.0 + x * x), y
    L[..., 1, 1], L[..., 1, 2], L[..., 1, 3] = -iz, y * iz, 1.0 + y * y
    L[..., 1, 4], L[..., 1, 5] = -x * y, -x
    return L.reshape(*Z.shape[:-1], 2 * n, 6)


def test_point_interaction_matrix_matches_the_numpy_form_with_batch_dimensions():
    rng = np.random.default_rng(RNG_SEED)
    xy, Z = rng.normal(size=(3, 2, 10)), rng.uniform(0.2, 3.0, size=(3, 2, 5))
    got = point_interaction_matrix(xy, Z)
    assert got.shape == (3, 2, 10, 6)
    np.testing.assert_allclose(got, _point_rows_numpy(xy, Z), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(point_interaction_matrix(xy.reshape(3, 2, 5, 2), Z), got)
    np.testing.assert_array_equal(point_interaction_matrix(xy[1, 0, ::1], Z[1, 0]), got[1, 0])
    with pytest.raises(ValueError, match="expected shapes"):
        point_interaction_matrix(xy[..., :8], Z)
    with pytest.raises(ValueError, match="expected shapes"):
        point_interaction_matrix(xy.reshape(2, 3, 10), Z)


def test_screw_is_numpys_least_squares_over_the_finite_rows():
    rng = np.random.default_rng(RNG_SEED)
    for k in (3, 6, 8, 12):
        L, e = rng.normal(size=(k, 6)), rng.normal(size=k)
        e[0] = np.nan
        L[-1, 2] = np.inf
        ok = np.isfinite(e) & np.all(np.isfinite(L), axis=1)
        sol, _, rank, _ = np.linalg.lstsq(L[ok], e[ok], rcond=1e-10)
        v, r = laws.screw(L, e, 0.7)
        np.testing.assert_allclose(v, -0.7 * sol, rtol=0, atol=1e-12)
        assert r == rank == min(int(ok.sum()), 6)
    L[:, 5] = 2.0 * L[:, 4]  # rank-deficient: the minimum-norm screw
    v, r = laws.screw(L, e, 1.0)
    ok = np.isfinite(e) & np.all(np.isfinite(L), axis=1)
    np.testing.assert_allclose(v, -np.linalg.pinv(L[ok], rcond=1e-10) @ e[ok], atol=1e-10)
    assert r == 5
    v, r = laws.screw(L, np.full(len(e), np.nan), 1.0)
    assert r == 0 and np.array_equal(v, np.zeros(6))


@pytest.mark.parametrize("log_cond", [0, 2, 4, 6])
def test_the_pivoted_qr_path_is_numpys_least_squares_where_the_rank_is_full(log_cond):
    rng = np.random.default_rng(RNG_SEED + log_cond)
    for k in (6, 8, 13):
        for _ in range(20):
            U, _ = np.linalg.qr(rng.normal(size=(k, 6)))
            V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
            L = U @ np.diag(np.logspace(0, -log_cond, 6)) @ V.T * rng.uniform(0.1, 10.0)
            e = rng.normal(size=k)
            x, full = laws._pivoted_qr_solve(L.copy(), e.copy())
            ref, _, rank, _ = np.linalg.lstsq(L, e, rcond=1e-10)
            assert full and rank == 6
            # both backward stable: they differ by the problem's own sensitivity, cond^2 eps
            tol = 1e-15 * 10.0 ** (2 * log_cond) * max(1.0, float(np.abs(ref).max()))
            np.testing.assert_allclose(x, ref, rtol=0, atol=max(tol, 1e-14))
            v, r = laws.screw(L, e, 1.0)
            assert r == 6
            np.testing.assert_array_equal(v, -x)


def test_near_singular_or_short_systems_fall_back_to_gelsd():
    rng = np.random.default_rng(RNG_SEED)
    L, e = rng.normal(size=(8, 6)), rng.normal(size=8)
    for ratio in (1e-9, 1e-12, 0.0):  # below the proven full-rank bound: gelsd decides
        U, _ = np.linalg.qr(rng.normal(size=(8, 6)))
        V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        A = U @ np.diag([1.0, 0.5, 0.3, 0.2, 0.1, ratio]) @ V.T
        assert not laws._pivoted_qr_solve(A.copy(), e.copy())[1]
        sol, _, rank, _ = np.linalg.lstsq(A, e, rcond=1e-10)
        x, r = laws._least_squares(A, e)
        np.testing.assert_array_equal(x, sol)
        assert r == rank == (5 if ratio < 1e-10 else 6)
    sol, _, rank, _ = np.linalg.lstsq(L[:5], e[:5], rcond=1e-10)  # fewer rows than 6
    x, r = laws._least_squares(L[:5], e[:5])
    np.testing.assert_array_equal(x, sol)
    assert r == rank == 5


def test_projection_and_rigid_transform_match_the_numpy_forms():
    rng = np.random.default_rng(RNG_SEED)
    T = se3.exp(rng.normal(size=6))
    p = rng.normal(size=(50, 3))
    np.testing.assert_allclose(measure.to_camera(T, p), p @ T[:3, :3].T + T[:3, 3], rtol=0,
                               atol=1e-15)
    c = PinholeCamera(612.0, 608.0, 321.5, 239.0, 640, 480)
    q = p + np.array([0.0, 0.0, 5.0])
    ref = q[:, :2] / q[:, 2:3] * (c.fx, c.fy) + (c.cx, c.cy)
    np.testing.assert_array_equal(measure.project(c, q), ref)
    assert np.all(np.isinf(measure.project(c, [[1.0, 1.0, 0.0]])))  # no ZeroDivisionError


def _margin_numpy(model, obj2cam, uv, width, height):
    R, t = obj2cam[:3, :3], obj2cam[:3, 3]
    if np.any(model @ R[2] + t[2] <= 0):
        return -np.inf
    return float(np.min(np.minimum.reduce([uv[:, 0] + 0.5, width - 0.5 - uv[:, 0],
                                           uv[:, 1] + 0.5, height - 0.5 - uv[:, 1]])))


def test_border_margin_matches_the_numpy_form_with_nan_and_points_behind():
    rng = np.random.default_rng(RNG_SEED)
    model = rng.normal(size=(6, 3)) * 0.1
    front = se3.make_pose(np.eye(3), [0.0, 0.0, 1.0])
    for _ in range(20):
        uv = rng.uniform(-50.0, 700.0, size=(6, 2))
        assert twin._border_margin(model, front, uv, 640, 480) == _margin_numpy(
            model, front, uv, 640, 480)
    uv[3, 1] = np.nan
    assert np.isnan(twin._border_margin(model, front, uv, 640, 480))
    assert np.isnan(_margin_numpy(model, front, uv, 640, 480))
    behind = se3.make_pose(np.eye(3), [0.0, 0.0, 0.05])
    assert twin._border_margin(model, behind, uv, 640, 480) == -np.inf


def test_finite_norm_is_the_norm_of_the_finite_entries():
    e = np.array([3.0, np.nan, -4.0, np.inf, 12.0])
    en, n = twin._finite_norm(e)
    assert n == 3 and en == pytest.approx(np.linalg.norm(e[np.isfinite(e)]), rel=1e-15)
    assert twin._finite_norm(np.full(3, np.nan)) == (0.0, 0)


def test_robot_kernels_match_the_numpy_forms():
    rng = np.random.default_rng(RNG_SEED)
    for n in (6, 7):
        J = np.asfortranarray(rng.normal(size=(6, n)))  # Pinocchio's layout
        v = rng.normal(size=6)
        JJt = J @ J.T
        assert kinematics.manipulability_of(J) == pytest.approx(
            math.sqrt(np.linalg.det(JJt)), rel=1e-12)
        for damping in (0.0, 1e-3, 0.5):
            ref = J.T @ np.linalg.solve(JJt + damping**2 * np.eye(6), v)
            np.testing.assert_allclose(kinematics.damped_least_squares(J, v, damping), ref,
                                       rtol=1e-12, atol=1e-12)
    J[:, :] = 0.0
    assert kinematics.manipulability_of(np.ascontiguousarray(J)) == 0.0
    q, lo, hi = rng.uniform(-1, 1, 7), np.full(7, -2.0), np.full(7, 1.5)
    np.testing.assert_allclose(kinematics.limit_margins(q, lo, hi),
                               np.minimum(q - lo, hi - q) / (hi - lo), rtol=0, atol=1e-15)


def _joint_step_numpy(q, dq, dq_max, q_min, q_max, dt, clamp):
    ratio = np.max(np.abs(dq) / dq_max)
    if ratio > 1.0:
        dq = dq / ratio
    q_next = q + dq * dt
    if ((q_next < q_min) | (q_next > q_max)).any():
        if not clamp:
            return q, dq, kinematics.STEP_HIT
        q_next = np.clip(q_next, q_min, q_max)
        return q_next, (q_next - q) / dt, kinematics.STEP_CLAMPED
    return q_next, dq, kinematics.STEP_FREE


@pytest.mark.parametrize("clamp", [False, True])
def test_joint_step_matches_the_numpy_form(clamp):
    rng = np.random.default_rng(RNG_SEED)
    dq_max, q_min, q_max = np.full(6, 1.0), np.full(6, -1.0), np.full(6, 1.0)
    outcomes = set()
    for _ in range(200):
        q, dq = rng.uniform(-0.99, 0.99, 6), rng.normal(scale=2.0, size=6)
        got = kinematics.joint_step(q, dq, dq_max, q_min, q_max, 0.04, clamp)
        ref = _joint_step_numpy(q, dq, dq_max, q_min, q_max, 0.04, clamp)
        np.testing.assert_allclose(got[0], ref[0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(got[1], ref[1], rtol=0, atol=1e-12)
        assert got[2] == ref[2]
        outcomes.add(got[2])
    assert outcomes == {kinematics.STEP_FREE, kinematics.STEP_CLAMPED if clamp
                        else kinematics.STEP_HIT}
    dq = np.full(6, np.nan)  # NaN speeds pass through unscaled, as NumPy's max does
    got = kinematics.joint_step(q, dq, dq_max, q_min, q_max, 0.04, clamp)
    assert got[2] == kinematics.STEP_FREE and np.all(np.isnan(got[0]))


def _polygon_moments_numpy(p):
    origin = p.mean(axis=0)
    x, y = (p - origin).T
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    c = x * y1 - x1 * y
    m00 = c.sum() / 2.0
    m10, m01 = ((x + x1) * c).sum() / 6.0, ((y + y1) * c).sum() / 6.0
    m20 = ((x * x + x * x1 + x1 * x1) * c).sum() / 12.0
    m02 = ((y * y + y * y1 + y1 * y1) * c).sum() / 12.0
    m11 = ((x * y1 + 2.0 * x * y + 2.0 * x1 * y1 + x1 * y) * c).sum() / 24.0
    xg, yg, sgn = m10 / m00, m01 / m00, np.sign(m00)
    return np.array([abs(m00), xg + origin[0], yg + origin[1], sgn * (m20 - m00 * xg * xg),
                     sgn * (m11 - m00 * xg * yg), sgn * (m02 - m00 * yg * yg)])


@pytest.mark.parametrize("n", [3, 7, 8, 9, 127, 128, 129, 256, 1000, 4099])
def test_polygon_moments_match_the_numpy_sums(n):
    rng = np.random.default_rng(RNG_SEED + n)
    for _ in range(10):
        t = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
        r = rng.uniform(0.5, 1.5, n)
        p = np.column_stack([r * np.cos(t), r * np.sin(t)]) * rng.uniform(1e-3, 500.0)
        p += rng.uniform(-1000.0, 1000.0, 2)
        m = polygon.polygon_moments(p[::-1] if n % 2 else p)
        got = np.array([m.a, m.x_g, m.y_g, m.mu20, m.mu11, m.mu02])
        ref = _polygon_moments_numpy(p[::-1] if n % 2 else p)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0)


def test_pairwise_sum_rounds_like_numpys():
    rng = np.random.default_rng(RNG_SEED)
    for n in (0, 1, 7, 8, 9, 16, 100, 128, 129, 255, 1000, 5000):
        a = rng.normal(size=n) * 10.0 ** rng.integers(-8, 8, n)
        assert polygon._pairwise(a) == pytest.approx(a.sum(), rel=1e-15, abs=1e-300)


def _unit_axes(rng, n):
    a = rng.normal(size=(n, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


@pytest.mark.parametrize("angle", [0.0, 1e-300, 1e-12, 1e-9, 1e-6, 9.99e-4, 1e-3, 1.001e-3,
                                   0.5, 2.0, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9,
                                   np.pi - 1e-12, np.pi])
def test_thetau_is_scipys_rotation_vector_bit_for_bit(angle):
    # the reference is SciPy's Rotation.from_matrix(R).as_rotvec() (what the kernel replaced
    # in the homography decomposition and the pose features): the same float64 bits, so a
    # servo run's numbers do not move; near 0 (SciPy's Taylor series below 1e-3 rad) and π
    # (the quaternion's sign choice) too, for matrices from SciPy and from se3.exp
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(RNG_SEED)
    w = _unit_axes(rng, 200) * angle
    mats = np.concatenate([Rotation.from_rotvec(w).as_matrix(),
                           se3.exp_many(np.column_stack([np.zeros((200, 3)), w]))[:, :3, :3]])
    for R in mats:
        ref = Rotation.from_matrix(R).as_rotvec()
        out = np.empty(3)
        assert se3._thetau_into(R, out)  # the compiled path, not SciPy's
        np.testing.assert_array_equal(out, ref)
        np.testing.assert_array_equal(se3.thetau(R.T), Rotation.from_matrix(R.T).as_rotvec())
        # and the angle itself, to 1e-12 rad (π: either direction of the axis)
        assert abs(np.linalg.norm(se3.thetau(R)) - angle) < 1e-12


def test_thetau_matches_scipy_on_random_rotations_and_hands_it_the_rest():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(RNG_SEED)
    mats = Rotation.random(20000, random_state=RNG_SEED).as_matrix()
    fast = 0
    for R in mats:
        fast += se3._thetau_into(R, np.empty(3))
        np.testing.assert_array_equal(se3.thetau(R), Rotation.from_matrix(R).as_rotvec())
    assert fast == len(mats)
    # the axis-aligned half turns and the identity (ties in the quaternion's choice)
    for R in (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
              np.diag([-1.0, -1.0, 1.0])):
        np.testing.assert_array_equal(se3.thetau(R), Rotation.from_matrix(R).as_rotvec())
    # not quite orthogonal (as a decomposed homography's R): SciPy's own answer, through its
    # orthogonalisation where it applies one
    for eps in (1e-16, 1e-14, 1e-12, 1e-9, 1e-6):
        for R in mats[:500]:
            M = R + eps * rng.normal(size=(3, 3))
            np.testing.assert_array_equal(se3.thetau(M), Rotation.from_matrix(M).as_rotvec())
    with pytest.raises(ValueError, match="determinant"):
        se3.thetau(-np.eye(3))
    with pytest.raises(ValueError, match=r"expected shape \(3, 3\)"):
        se3.thetau(np.eye(4))
