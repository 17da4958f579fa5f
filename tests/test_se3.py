import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from vsreplay.geometry import se3


def _twist_matrix(xi):
    M = np.zeros((4, 4))
    M[:3, :3] = se3.skew(xi[3:])
    M[:3, 3] = xi[:3]
    return M


@pytest.mark.parametrize("scale", [1e-9, 1e-4, 0.5, 2.0, 3.0])
def test_exp_matches_matrix_exponential(scale):
    rng = np.random.default_rng(1)
    for _ in range(10):
        xi = rng.normal(size=6)
        xi[3:] *= scale / np.linalg.norm(xi[3:])
        np.testing.assert_allclose(se3.exp(xi), expm(_twist_matrix(xi)), atol=1e-12)


def test_log_inverts_exp():
    rng = np.random.default_rng(2)
    for _ in range(20):
        xi = rng.normal(size=6)
        xi[3:] *= rng.uniform(0, 3.0) / np.linalg.norm(xi[3:])
        np.testing.assert_allclose(se3.log(se3.exp(xi)), xi, atol=1e-10)


def test_invert_and_pose_checks():
    T = se3.pose_from_thetau([0.1, -0.2, 0.3], [0.3, -0.2, 1.0])
    np.testing.assert_allclose(se3.invert(T), np.linalg.inv(T), atol=1e-14)
    bad = T.copy()
    bad[3, 0] = 1.0
    with pytest.raises(ValueError, match="last row"):
        se3.log(bad)
    with pytest.raises(ValueError, match=r"expected shape \(4, 4\), got \(3, 3\)"):
        se3.invert(np.eye(3))


def test_se3_interpolation_is_the_geodesic():
    A = se3.pose_from_thetau([0, 0, -0.5], [0, 0, 0])
    B = se3.pose_from_thetau([0.2, -0.1, -0.3], [0.4, 0.6, -1.0])
    np.testing.assert_allclose(se3.interpolate(A, B, 0.0), A, atol=1e-12)
    np.testing.assert_allclose(se3.interpolate(A, B, 1.0), B, atol=1e-12)
    half = se3.interpolate(A, B, 0.5)
    # constant body twist: two half steps make the whole step
    np.testing.assert_allclose(half @ se3.invert(A) @ half, B, atol=1e-10)


def test_decoupled_interpolation_moves_on_a_line():
    A = se3.pose_from_thetau([0, 0, -0.5], [0, 0, 0])
    B = se3.pose_from_thetau([0.2, -0.1, -0.3], [0.4, 0.6, -1.0])
    P = se3.interpolate(A, B, [0.25, 0.5], mode="decoupled")
    np.testing.assert_allclose(P[1, :3, 3], 0.5 * (A[:3, 3] + B[:3, 3]), atol=1e-12)
    ang = Rotation.from_matrix(A[:3, :3].T @ P[0, :3, :3]).magnitude()
    total = Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).magnitude()
    assert ang == pytest.approx(0.25 * total, abs=1e-12)


def test_look_at_points_the_optical_axis():
    T = se3.look_at([0.2, -0.1, -0.5], [0.01, 0.02, 0.0], roll=0.3)
    z = T[:3, 2]
    to_target = np.array([0.01, 0.02, 0.0]) - T[:3, 3]
    np.testing.assert_allclose(z, to_target / np.linalg.norm(to_target), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    # without roll, the camera's y leans to the world's +y
    assert se3.look_at([0, 0, -1], [0, 0, 0])[1, 1] == pytest.approx(1.0)


def _allclose_check(T):
    """The pose check as it was written with NumPy (the compiled one's reference)."""
    if not np.all(np.isfinite(T)):
        return 1
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        return 2
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        return 3
    return 0


def test_the_compiled_pose_check_agrees_with_numpys_allclose_near_its_thresholds():
    from vsreplay.geometry._check import _rigid_problem

    rng = np.random.default_rng(8)
    verdicts = []
    for _ in range(3000):
        T = se3.pose_from_thetau(rng.normal(size=3), rng.normal(size=3))
        which = rng.integers(0, 5)
        scale = 10.0 ** rng.uniform(-7.5, -4.5)    # around the 1e-6 and 1e-5 tolerances
        if which == 0:
            T[:3, :3] += scale * rng.normal(size=(3, 3))
        elif which == 1:
            T[3, rng.integers(0, 4)] += 10.0 ** rng.uniform(-10, -8) * rng.choice([-1, 1])
        elif which == 2:
            T[:3, :3] = T[:3, :3] @ np.diag([1.0, 1.0, -1.0])    # a reflection
        elif which == 3:
            T[rng.integers(0, 4), rng.integers(0, 4)] = rng.choice([np.nan, np.inf])
        verdicts.append((_rigid_problem(T), _allclose_check(T)))
    got, want = np.array(verdicts).T
    np.testing.assert_array_equal(got, want)
    assert set(want) == {0, 1, 2, 3}            # every verdict occurs
    assert np.sum(want == 0) > 300 and np.sum(want == 3) > 300
