"""Mutation tests of the interaction matrices' input checks and conventions
(vsreplay/features/; docs/mutation-testing.md): what each accepts, what it refuses and in
which precision it computes."""

import re

import numpy as np
import pytest

from vsreplay.features import points3d as P3
from vsreplay.features import pose as PO
from vsreplay.features import stereo as ST
from vsreplay.geometry import se3
from vsreplay.geometry.camera import PinholeCamera, StereoRig

K = np.array([[812.0, 0.0, 333.3], [0.0, 771.0, 231.7], [0.0, 0.0, 1.0]])
RIG = StereoRig(PinholeCamera(300.0, 450.0, 99.5, 99.5, 200, 200), 0.118)
RNG = np.random.default_rng(0)
POINTS = RNG.uniform(-0.2, 0.2, (40, 3)) + np.array([0.0, 0.0, 0.8])  # m, camera frame


def _shape_error(shape):
    return re.escape(f"s: expected shape (..., 3N) with N >= 1, got {shape}")


@pytest.mark.parametrize("matrix", [
    lambda s: P3.depth_point_interaction_matrix(s, K),
    P3.point3d_interaction_matrix,
    lambda s: ST.disparity_interaction_matrix(s, RIG),
])
def test_stacked_features_refuse_what_is_not_3n_values(matrix):
    for s, shape in [(np.float64(1.0), "()"), (np.zeros(0), "(0,)"), (np.zeros((2, 0)),
                                                                        "(2, 0)"),
                     (np.ones(4), "(4,)"), (np.ones(1), "(1,)")]:
        with pytest.raises(ValueError, match=_shape_error(shape)):
            matrix(s)
    assert matrix(np.array([1.0, 1.0, 2.0, 1.0, 1.0, 2.0])).shape == (6, 6)


def test_depth_and_disparity_matrices_compute_in_float64():
    """The features are taken as float64 first: the same numbers in long double give the
    very same matrix (in long double, x86-64's 64-bit mantissa, the triangulation
    ``K⁻¹ s`` would round otherwise: 6e-14 of the entries)."""
    s = (POINTS @ K.T).ravel()
    np.testing.assert_array_equal(P3.depth_point_interaction_matrix(s.astype(np.longdouble), K),
                                  P3.depth_point_interaction_matrix(s, K))
    left, right = ST.stereo_pixels(POINTS, RIG)
    d = ST.disparity_features(left, right)
    np.testing.assert_array_equal(ST.disparity_interaction_matrix(d.astype(np.longdouble), RIG),
                                  ST.disparity_interaction_matrix(d, RIG))
    np.testing.assert_array_equal(
        P3.depth_point_interaction_matrix(s, K.astype(np.longdouble)),
        P3.depth_point_interaction_matrix(s, K))


def test_intrinsics_must_be_finite_and_invertible():
    s = (POINTS @ K.T).ravel()
    bad = re.escape("K: expected a finite, invertible intrinsic matrix, got ")
    singular = np.diag([800.0, 800.0, 0.0])  # finite, not invertible
    with pytest.raises(ValueError, match=bad):
        P3.depth_point_interaction_matrix(s, singular)
    nan = K.copy()
    nan[0, 2] = np.nan
    with pytest.raises(ValueError, match=bad):
        P3.depth_point_interaction_matrix(s, nan)
    # the condition number must be below 1e12: exactly 1e12 (that of diag(1e12, 1, 1)) is not
    assert np.linalg.cond(np.diag([1e12, 1.0, 1.0])) == 1e12
    with pytest.raises(ValueError, match=bad):
        P3.depth_point_interaction_matrix(s, np.diag([1e12, 1.0, 1.0]))
    assert P3.depth_point_interaction_matrix(s, np.diag([0.99e12, 1.0, 1.0])).shape == (120, 6)
    with pytest.raises(ValueError, match=re.escape("K: expected shape (3, 3), got (2, 3)")):
        P3.depth_point_interaction_matrix(s, K[:2])


def test_pbvs_object_matrix_default_is_the_papers_eq_29():
    cTo = se3.pose_from_thetau([0.05, -0.02, 0.7], [0.2, -0.1, 0.4])
    np.testing.assert_array_equal(PO.pbvs_object_interaction_matrix(cTo),
                                  PO.pbvs_object_interaction_matrix(cTo, None, "object2camera"))


def test_pbvs_rotation_names_the_bad_pose():
    cTo = se3.pose_from_thetau([0.05, -0.02, 0.7], [0.2, -0.1, 0.4])
    skewed = cTo.copy()
    skewed[3, 0] = 0.5
    for f in (PO.pbvs_object_interaction_matrix, PO.pbvs_object_features):
        with pytest.raises(ValueError, match=re.escape(
                "obj2cam: expected last row [0, 0, 0, 1], got ")):
            f(skewed, cTo, "current2desired")
        with pytest.raises(ValueError, match=re.escape(
                "obj2cam_desired: expected last row [0, 0, 0, 1], got ")):
            f(cTo, skewed, "current2desired")
        with pytest.raises(ValueError, match="^" + re.escape(
                "obj2cam_desired: expected a (4, 4) pose for rotation='current2desired', "
                "got None") + "$"):
            f(cTo, None, "current2desired")


def _c_series(theta):
    """``(1 - (θ/2) cot(θ/2)) / θ²`` by its series, 1/12 + θ²/720 + θ⁴/30240 + θ⁶/1209600
    + θ⁸/47900160 (from ``x cot x = 1 - x²/3 - x⁴/45 - 2x⁶/945 - x⁸/4725 - 2x¹⁰/93555``,
    x = θ/2; the next term is 6e-12 of the sum at θ = 0.5)."""
    return (1 / 12 + theta**2 / 720 + theta**4 / 30240 + theta**6 / 1209600
            + theta**8 / 47900160)


@pytest.mark.parametrize("theta", [0.9e-4, 3e-5, 0.05, 0.5])
def test_thetau_matrix_coefficient_of_u_cross_squared(theta):
    """With θu = θ (0.6, 0.8, 0), ``L_ω[0, 1]`` is the ``[θu]x²`` term alone,
    ``c θ² u_x u_y`` (``[θu]x`` and I are 0 there): c against its series, to 1e-10 (the
    closed form's cancellation costs 1e-12 at θ = 0.05) and to 2e-15 below θ = 1e-4,
    where the code takes the series' first two terms."""
    from vsreplay.features.rotation import thetau_interaction_matrix

    tu = theta * np.array([0.6, 0.8, 0.0])
    for convention, sign in (("current2desired", 1.0), ("desired2current", -1.0)):
        L = thetau_interaction_matrix(tu, convention)
        assert L[0, 4] == pytest.approx(sign * _c_series(theta) * tu[0] * tu[1],
                                        rel=1e-10 if theta > 0.01 else 2e-15, abs=0)
        np.testing.assert_array_equal(L[:, :3], 0.0)


def test_pose_fp_features_of_a_one_point_model():
    """One model point is the whole model: F_p's origin is that point (m, by hand)."""
    cTo = se3.pose_from_thetau([0.05, -0.02, 0.7], [0.2, -0.1, 0.4])
    dTo = se3.pose_from_thetau([0.0, 0.0, 0.6], [0.0, 0.0, 0.0])
    b = np.array([0.01, 0.02, 0.03])
    p = dTo[:3, :3].T @ ((cTo[:3, :3] @ b + cTo[:3, 3]) - (dTo[:3, :3] @ b + dTo[:3, 3]))
    np.testing.assert_allclose(PO.pose_fp_features(cTo, dTo, b[None])[:3], p, rtol=0,
                               atol=1e-15)
    assert PO.pose_fp_interaction_matrix(cTo, dTo, b[None]).shape == (6, 6)
    with pytest.raises(ValueError, match="^" + re.escape(
            "model_points: expected shape (N, 3) with N >= 1, got (0, 3)") + "$"):
        PO.pose_fp_features(cTo, dTo, np.zeros((0, 3)))


def test_point_matrix_computes_in_float64():
    """Normalised points and depths of other float types give the matrix of the same
    numbers in float64 (float32 products would round to 24 bits otherwise)."""
    from vsreplay.features.points import point_interaction_matrix

    xy = (POINTS[:, :2] / POINTS[:, 2:]).ravel()
    Z = POINTS[:, 2]
    expected = point_interaction_matrix(xy, Z)
    np.testing.assert_array_equal(point_interaction_matrix(xy.astype(np.longdouble),
                                                           Z.astype(np.longdouble)), expected)
    xy32, Z32 = xy.astype(np.float32), Z.astype(np.float32)
    np.testing.assert_array_equal(point_interaction_matrix(xy32, Z32),
                                  point_interaction_matrix(xy32.astype(np.float64),
                                                           Z32.astype(np.float64)))
