"""Mutation tests of the servo laws (vsreplay/servo/laws.py): the mean interaction matrix
against ViSP's own run of its IBVS tutorial (docs/mutation-testing.md)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vsreplay.geometry import se3
from vsreplay.geometry.camera import PinholeCamera, StereoRig
from vsreplay.servo import laws, measure, twin
from vsreplay.servo.scene import ServoScene

DATA = Path(__file__).parent / "data"

# ViSP's tutorial task (tutorial-ibvs-4pts.cpp): a 0.2 m square, cdMo = (0, 0, 0.75, 0, 0,
# 0), cMo = (0.15, -0.1, 1, 10°, -10°, 50°) in ViSP's (t, θu) constructor
SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
CAM = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
CDMO = se3.pose_from_thetau([0.0, 0.0, 0.75], [0.0, 0.0, 0.0])
CMO = se3.pose_from_thetau([0.15, -0.1, 1.0], np.deg2rad([10.0, -10.0, 50.0]))


def _half_unit_of_print(x, digits):
    """Half a unit in the last digit of ``x`` printed as ``% .{digits}e``."""
    return 0.5 * 10.0 ** (np.floor(np.log10(np.abs(x))) - digits)


def test_mean_interaction_is_vispss_mean_screw_by_screw():
    """``L̂ = (L + L*) / 2`` against ViSP 3.5.0 (Debian's libvisp-dev 3.5.0-4): its IBVS
    tutorial ``tutorial/visual-servo/ibvs/tutorial-ibvs-4pts.cpp`` with
    ``task.setInteractionMatrixType(vpServo::MEAN)`` in place of ``vpServo::CURRENT``
    (λ 0.5, vpSimulatorCamera at 40 ms, 150 iterations), printing each iteration's camera
    velocity ``v = task.computeControlLaw()`` and ``task.getError().sumSquare()`` with
    ``printf("% .7e")``; built with ``g++ -O2 ibvs_mean.cpp $(pkg-config --cflags --libs
    visp)``. Its output, verbatim, is ``tests/data/visp_ibvs_4pts_mean.txt``.

    The twin runs the same task (free camera, truth features, depths of the current and
    of the desired points) and must give every printed number to its printed precision:
    half a unit in the 8th significant digit, plus 1e-10 m/s (rad/s) for the two
    programs' arithmetic (SVD pseudo-inverse and closed-form exponential map in ViSP, a
    pivoted QR and expm here: they differ by 5e-11 at most over the 150 steps). A
    mean without its halving, ``L + L*``, halves every screw (the effective gain): its
    first v_x is 0.0945 m/s, ViSP's 0.189 m/s."""
    ref = np.loadtxt(DATA / "visp_ibvs_4pts_mean.txt", comments="#")
    assert ref.shape == (150, 8) and np.array_equal(ref[:, 0], np.arange(150))
    scene = ServoScene("square", CAM, None, SQUARE, None, se3.invert(CDMO))
    cfg = twin.ServoConfig(gain=0.5, interaction="mean", dt_s=0.04, tolerance=0.0,
                           max_steps=150)
    r = twin.run_servo(scene, laws.get_law("ibvs"), twin.TruthSource(scene), cfg,
                       se3.invert(CMO))
    assert r.stop_reason == "step_cap" and r.steps == 150
    v_visp, e2_visp = ref[:, 1:7], ref[:, 7]
    err = np.abs(r.screw[:150] - v_visp)  # m/s, rad/s
    tol = _half_unit_of_print(v_visp, 7) + 1e-10
    worst = np.unravel_index(np.argmax(err / tol), err.shape)
    assert np.all(err <= tol), (
        f"iteration {worst[0]}, component {worst[1]}: twin {r.screw[worst]:.9e}, ViSP "
        f"{v_visp[worst]:.7e}")
    e2 = r.error_norm[:150] ** 2
    assert np.all(np.abs(e2 - e2_visp) <= _half_unit_of_print(e2_visp, 7) + 1e-10)


def test_interaction_estimate_by_hand():
    """The three choices of ``L̂`` on two hand-made matrices (exact in binary)."""
    Lc = np.arange(12.0).reshape(2, 6)
    Ld = np.full((2, 6), 4.0)
    assert np.array_equal(laws.interaction_estimate(Lc, Ld, "current"), Lc)
    assert np.array_equal(laws.interaction_estimate(Lc, Ld, "desired"), Ld)
    assert np.array_equal(laws.interaction_estimate(Lc, Ld, "mean"),
                          [[2.0, 2.5, 3.0, 3.5, 4.0, 4.5], [5.0, 5.5, 6.0, 6.5, 7.0, 7.5]])


# --------------------------------------------------------------------------- the laws' glue

# an irregular pentagon (plane z = 0, m; its centroid is 12 mm, 14 mm off the origin), seen
# parallel from 0.6 m at the desired pose and tilted at the current one
PENTAGON = np.array([[-0.08, -0.05, 0.0], [0.09, -0.06, 0.0], [0.11, 0.04, 0.0],
                     [0.01, 0.09, 0.0], [-0.07, 0.05, 0.0]])
OBJ2DES = se3.pose_from_thetau([0.05, -0.03, 0.6], [0.0, 0.0, 0.0])
OBJ2CUR = se3.pose_from_thetau([0.02, 0.04, 0.7], np.deg2rad([12.0, -8.0, 25.0]))
RIG = StereoRig(PinholeCamera(300.0, 450.0, 99.5, 99.5, 200, 200), 0.118)
TETRA = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) * 0.04 + [0.01, 0.02, 0.0]


def _ctx(scene, law):
    desired = measure.truth(scene, scene.desired_cam2world)
    return laws.Context(scene, desired, law.prepare(laws.Context(scene, desired))
                        if law.prepare else {})


def _planar(law_name):
    scene = ServoScene("pentagon", CAM, None, None, PENTAGON, se3.invert(OBJ2DES))
    law = laws.get_law(law_name)
    return scene, law, _ctx(scene, law), measure.truth(scene, se3.invert(OBJ2CUR))


def _points(law_name, rig=None, points=PENTAGON):
    scene = ServoScene("dots", rig.camera if rig else CAM, rig, points, None,
                       se3.invert(OBJ2DES))
    law = laws.get_law(law_name)
    return scene, law, _ctx(scene, law), measure.truth(scene, se3.invert(OBJ2CUR))


def _fd_jacobian(f, cam2world, h=1e-4):
    """d f / d v for the 6 unit body twists of the camera (``cam2world @ exp(v t)``):
    central differences with one Richardson step."""
    cols = []
    for k in range(6):
        e = np.zeros(6)
        e[k] = 1.0

        def diff(step, e=e):
            return (f(cam2world @ se3.exp(e * step)) - f(cam2world @ se3.exp(-e * step))) \
                / (2 * step)

        cols.append((4.0 * diff(h / 2) - diff(h)) / 3.0)
    return np.stack(cols, axis=-1)


def _assert_fd(scene, law, ctx, cam2world, rtol=1e-6):
    """The law's interaction matrix at ``cam2world`` against finite differences of its
    features under exact camera motions (per row, relative to the row's largest entry)."""
    meas = measure.truth(scene, cam2world)
    L = law.interaction(meas, law.features(meas, ctx), ctx)
    L_fd = _fd_jacobian(lambda T: law.features(measure.truth(scene, T), ctx), cam2world)
    scale = np.abs(L).max(axis=1, keepdims=True)
    assert np.all(np.abs(L_fd - L) <= rtol * scale), (np.abs(L_fd - L) / scale).max()


def _normalised(uv):
    return (uv - [CAM.cx, CAM.cy]) / [CAM.fx, CAM.fy]


def _shoelace(xy):
    """Area and centroid of a polygon (N, 2) by the shoelace formula."""
    x, y = xy[:, 0], xy[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2.0
    return abs(a), ((x + xn) * cross).sum() / (6 * a), ((y + yn) * cross).sum() / (6 * a)


def test_planar_constants_of_a_desired_view_at_0_6_m():
    _, _, ctx, _ = _planar("hybrid")
    c = ctx.constants
    assert c["depth_desired"] == pytest.approx(0.6, abs=1e-15)  # m: Z* of the parallel plane
    # the plane z = 0 at the desired pose: normal (0, 0, 1), n . t = t_z (m)
    assert c["plane_distance_desired"] == pytest.approx(0.6, abs=1e-15)
    a_star, _, _ = _shoelace(_normalised(ctx.desired.contour_px))
    assert c["area_desired"] == pytest.approx(a_star, rel=1e-12)


def test_moments_law_plane_from_the_homography_alone():
    """Without a pose, the plane ``1/Z = A x + B y + C`` comes from the homography
    (normal R n*, distance det-ratio d*): against ``n / d`` of the true pose by hand."""
    _, law, ctx, meas = _planar("moments")
    n = OBJ2CUR[:3, 2]  # the target's normal in the current camera
    expected = n / (n @ OBJ2CUR[:3, 3])  # 1/m
    only_G = replace(meas, obj2cam=None)
    np.testing.assert_allclose(laws._plane(only_G, ctx), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(laws._plane(meas, ctx), expected, rtol=0, atol=1e-12)
    s = law.features(only_G, ctx)
    np.testing.assert_allclose(law.interaction(only_G, s, ctx), law.interaction(meas, s, ctx),
                               rtol=0, atol=1e-8)
    with pytest.raises(laws.Unavailable):
        laws._plane(replace(meas, obj2cam=None, G=None), ctx)


def test_features_are_none_without_their_measurements():
    _, law, ctx, meas = _planar("hybrid")
    assert law.features(replace(meas, G=None), ctx) is None
    two = meas.contour_px.copy()
    two[2:] = np.nan  # two finite samples: no region
    assert law.features(replace(meas, contour_px=two), ctx) is None
    _, law, ctx, meas = _planar("2half-d")
    assert law.features(replace(meas, G=None), ctx) is None
    _, law, ctx, meas = _planar("moments")
    assert law.features(replace(meas, contour_px=two), ctx) is None
    assert law.features(replace(meas, contour_px=None), ctx) is None
    _, law, ctx, meas = _points("points3d")
    assert law.features(replace(meas, points_cam=None), ctx) is None
    _, law, ctx, meas = _points("points-depth")
    assert law.features(replace(meas, points_cam=None), ctx) is None
    assert law.features(replace(meas, points_px=None), ctx) is None
    _, law, ctx, meas = _points("disparity", RIG, TETRA)
    assert law.features(replace(meas, points_right_px=None), ctx) is None
    assert law.features(replace(meas, points_px=None), ctx) is None


def test_moment_features_of_a_triangle_by_hand():
    """Three finite contour samples are a region (a triangle): ``a_n = Z* sqrt(a*/a)``,
    ``x_n = a_n x_g``, ``y_n = a_n y_g`` by the shoelace formula (m)."""
    for name in ("hybrid", "moments"):
        _, law, ctx, meas = _planar(name)
        tri = meas.contour_px.copy()
        tri[3:] = np.nan
        a_star, _, _ = _shoelace(_normalised(ctx.desired.contour_px))
        a, xg, yg = _shoelace(_normalised(tri[:3]))
        a_n = 0.6 * np.sqrt(a_star / a)
        s = law.features(replace(meas, contour_px=tri), ctx)
        np.testing.assert_allclose(s[:3], [a_n * xg, a_n * yg, a_n], rtol=1e-12, atol=0)


def test_pose_fp_law_of_an_off_centre_model():
    """The pose in F_p is that of the points' centroid (12 mm, 14 mm off the object's
    origin): ``ᵖp = dRoᵀ (ᶜp_g - ᵈp_g)`` and θu of ``dRoᵀ cRo`` by hand; its interaction
    matrix against finite differences."""
    scene, law, ctx, meas = _points("pose-fp")
    g = PENTAGON.mean(axis=0)
    Rc, Rd = OBJ2CUR[:3, :3], OBJ2DES[:3, :3]
    p = Rd.T @ ((Rc @ g + OBJ2CUR[:3, 3]) - (Rd @ g + OBJ2DES[:3, 3]))
    tu = Rotation.from_matrix(Rd.T @ Rc).as_rotvec()
    np.testing.assert_allclose(law.features(meas, ctx), np.concatenate([p, tu]), rtol=0,
                               atol=1e-12)
    _assert_fd(scene, law, ctx, se3.invert(OBJ2CUR))
    with pytest.raises(laws.Unavailable):
        law.interaction(replace(meas, obj2cam=None), None, ctx)


def test_points_depth_law_by_hand_and_finite_differences():
    """(u Z, v Z, Z) = K p per point from the pixels and the depths (px m, px m, m)."""
    scene, law, ctx, meas = _points("points-depth")
    p = PENTAGON @ OBJ2CUR[:3, :3].T + OBJ2CUR[:3, 3]
    np.testing.assert_allclose(law.features(meas, ctx), (p @ scene.K.T).ravel(), rtol=1e-13,
                               atol=0)
    _assert_fd(scene, law, ctx, se3.invert(OBJ2CUR))


def test_disparity_law_by_hand_and_finite_differences():
    """((u_l + u_r)/d, (v_l + v_r)/d, 1/d), d = u_l - u_r = f_x b / Z, per point (Cervera
    et al. Eq. 13), and the left camera's interaction matrix by finite differences."""
    scene, law, ctx, meas = _points("disparity", RIG, TETRA)
    p = TETRA @ OBJ2CUR[:3, :3].T + OBJ2CUR[:3, 3]
    cam = RIG.camera
    ul = cam.fx * p[:, 0] / p[:, 2] + cam.cx
    ur = cam.fx * (p[:, 0] - RIG.baseline) / p[:, 2] + cam.cx
    v = cam.fy * p[:, 1] / p[:, 2] + cam.cy
    d = ul - ur
    np.testing.assert_allclose(d, cam.fx * RIG.baseline / p[:, 2], rtol=1e-12)
    expected = np.column_stack([(ul + ur) / d, 2 * v / d, 1 / d]).ravel()
    np.testing.assert_allclose(law.features(meas, ctx), expected, rtol=1e-12, atol=0)
    _assert_fd(scene, law, ctx, se3.invert(OBJ2CUR))


def test_orientation_error_wraps_to_minus_pi_pi():
    s, s_star = np.zeros(6), np.zeros(6)
    s[:5], s_star[:5] = [1.0, 2.0, 3.0, 4.0, 5.0], [0.5, 0.25, 0.0, 4.0, 6.0]
    for a, b, wrapped in [(0.75 * np.pi, -0.75 * np.pi, -0.5 * np.pi),
                          (-0.75 * np.pi, 0.75 * np.pi, 0.5 * np.pi),
                          (0.5 * np.pi, -0.5 * np.pi, np.pi), (0.3, 0.1, 0.2)]:
        s[5], s_star[5] = a, b
        e = laws._invariant_error(s.copy(), s_star)
        np.testing.assert_allclose(e[:5], [0.5, 1.75, 3.0, 0.0, -1.0], rtol=0, atol=0)
        assert e[5] == pytest.approx(wrapped, abs=1e-15)  # rad


def test_orientation_points_along_the_third_order_moment():
    """α or α + π: the direction along which the region's third-order moment
    ``∫ (x cos α + y sin α)³`` is positive, against that moment of the polygon turned so
    that the direction is its x axis (a second computation of the same integral)."""
    from vsreplay.features.moment_invariants import polygon_centred_moments

    rng = np.random.default_rng(11)
    checked = 0
    while checked < 300:
        n = int(rng.integers(3, 12))
        t = np.sort(rng.uniform(0.0, 2 * np.pi, n))
        if np.diff(np.append(t, t[0] + 2 * np.pi)).max() >= 0.9 * np.pi:
            continue  # keep it star-shaped about the origin: a simple polygon
        xy = np.column_stack([np.cos(t), np.sin(t)]) * rng.uniform(0.3, 1.0, (n, 1))
        alpha = rng.uniform(-np.pi / 2, np.pi / 2)
        c, s = np.cos(alpha), np.sin(alpha)
        turned = xy @ np.array([[c, -s], [s, c]])  # x' = c x + s y, y' = -s x + c y
        m30 = polygon_centred_moments(turned, 3)[3, 0]
        if abs(m30) < 1e-6 * polygon_centred_moments(turned, 3)[0, 0]:
            continue
        checked += 1
        got = laws._oriented(alpha, polygon_centred_moments(xy, 3))
        assert got == (alpha + np.pi if m30 < 0 else alpha), (xy, alpha, m30)
    # a centred rectangle has no third-order moment along its axis: α is kept
    rect = np.array([[-0.5, -0.25], [0.5, -0.25], [0.5, 0.25], [-0.5, 0.25]])
    mu = polygon_centred_moments(rect, 3)
    assert mu[3, 0] == 0.0
    assert laws._oriented(0.0, mu) == 0.0


def test_moments_law_error_is_the_wrapped_difference():
    law = laws.get_law("moments")
    s, s_star = np.zeros(6), np.zeros(6)
    s[5], s_star[5] = 0.75 * np.pi, -0.75 * np.pi  # 1.5 π apart: -0.5 π once wrapped
    assert law.error_of(s, s_star)[5] == pytest.approx(-0.5 * np.pi, abs=1e-15)  # rad
    ibvs = laws.get_law("ibvs")
    np.testing.assert_array_equal(ibvs.error_of(np.array([3.0, 1.0]), np.array([1.0, 4.0])),
                                  [2.0, -3.0])


def test_screw_is_computed_in_float64():
    """``v = -λ L⁺ e`` of integer or float32 inputs is that of the same numbers in
    float64 (a 6 x 6 system with an exact solution, by numpy's solve)."""
    L = np.array([[4, 1, 0, 0, 0, 1], [1, 5, 1, 0, 0, 0], [0, 1, 6, 1, 0, 0],
                  [0, 0, 1, 7, 1, 0], [0, 0, 0, 1, 8, 1], [1, 0, 0, 0, 1, 9]])
    e = np.array([1, -2, 3, -4, 5, -6])
    expected = -0.5 * np.linalg.solve(L.astype(np.float64), e.astype(np.float64))
    v, rank = laws.screw(L, e, 0.5)
    assert rank == 6
    np.testing.assert_allclose(v, expected, rtol=0, atol=1e-15)  # m/s, rad/s
    L32 = (L / 3).astype(np.float32)  # not representable: the float32 values themselves
    e32 = (e / 7).astype(np.float32)
    v32, _ = laws.screw(L32, e32, 0.5)
    v64, _ = laws.screw(L32.astype(np.float64), e32.astype(np.float64), 0.5)
    assert v32.dtype == np.float64
    np.testing.assert_array_equal(v32, v64)


def test_check_fits_names_what_the_target_lacks():
    import re

    from vsreplay.errors import InputError

    planar = ServoScene("pentagon", CAM, None, None, PENTAGON, se3.invert(OBJ2DES))
    dots = ServoScene("dots", CAM, None, PENTAGON, None, se3.invert(OBJ2DES))
    stereo = ServoScene("dots", RIG.camera, RIG, TETRA, None, se3.invert(OBJ2DES))
    laws.check_fits(laws.get_law("disparity"), stereo)  # fits: no error
    laws.check_fits(laws.get_law("ibvs"), dots)
    laws.check_fits(laws.get_law("moments"), planar)
    with pytest.raises(InputError, match=re.escape(
            "law 'ibvs' needs point features (dots or corners); the target 'pentagon' has "
            "none")):
        laws.check_fits(laws.get_law("ibvs"), planar)
    with pytest.raises(InputError, match=re.escape(
            "law 'disparity' needs point features (dots or corners); the target 'pentagon' "
            "has none")):
        laws.check_fits(laws.get_law("disparity"), planar)
    with pytest.raises(InputError, match=re.escape(
            "law 'disparity' needs a stereo rig ([stereo] in the scenario); 'dots' is seen "
            "by one camera")):
        laws.check_fits(laws.get_law("disparity"), dots)
    with pytest.raises(InputError, match=re.escape(
            "law 'nope': no such law; known: 2half-d, disparity, hybrid, ibvs, moments, "
            "pbvs, pbvs-cto, points-depth, points3d, pose-fp")):
        laws.get_law("nope")


# --------------------------------------------------------------------------- the registry


def test_feature_names_per_point_numbered_else_e0_e1():
    """``names_for(k)``: a per-point law's names numbered per point when ``k`` is a
    multiple of them, a law's own names when there are exactly ``k``, else ``e0 ... ``
    (the names of LAW_INFO, by hand)."""
    ibvs, depth, pbvs = (laws.get_law(n) for n in ("ibvs", "points-depth", "pbvs"))
    assert ibvs.names_for(4) == ["x1", "y1", "x2", "y2"]
    assert ibvs.names_for(2) == ["x1", "y1"]
    assert ibvs.names_for(5) == ["e0", "e1", "e2", "e3", "e4"]  # not a multiple of 2
    assert ibvs.names_for(0) == []
    assert depth.names_for(6) == ["uZ1", "vZ1", "Z1", "uZ2", "vZ2", "Z2"]
    assert pbvs.names_for(6) == ["c*t_c x", "c*t_c y", "c*t_c z", "θu_x", "θu_y", "θu_z"]
    # not per point: twice its 6 names is not numbered, and 3 of them are not its names
    assert pbvs.names_for(12) == [f"e{i}" for i in range(12)]
    assert pbvs.names_for(3) == ["e0", "e1", "e2"]
    assert replace(ibvs, feature_names=()).names_for(2) == ["e0", "e1"]
    assert replace(pbvs, feature_names=()).names_for(2) == ["e0", "e1"]


def test_register_refuses_a_name_twice(monkeypatch):
    ibvs = laws.get_law("ibvs")
    with pytest.raises(ValueError, match=r"^law 'ibvs' registered twice$"):
        laws.register(ibvs)
    assert laws.LAWS["ibvs"] is ibvs
    monkeypatch.delitem(laws.LAWS, "ibvs")  # put back after the test
    assert laws.register(ibvs) is ibvs
    assert laws.LAWS["ibvs"] is ibvs


def test_law_takes_needs_description_and_names_from_the_catalogue(monkeypatch):
    """``_law``: needs, description, reference and feature names are LAW_INFO's, the
    numerics and units the arguments given (each checked by identity or value)."""
    from vsreplay.servo.catalogue import LAW_INFO

    def features(meas, ctx):
        return None

    def interaction(meas, s, ctx):
        return None

    def prepare(ctx):
        return {}

    def error(s, s_star):
        return s - s_star

    monkeypatch.delitem(laws.LAWS, "moments")
    law = laws._law("moments", features=features, interaction=interaction,
                    default_interaction="mean", units="m, rad", prepare=prepare, error=error)
    assert laws.LAWS["moments"] is law
    assert law.name == "moments"
    assert (law.needs, law.description, law.reference, law.feature_names,
            law.per_point) == LAW_INFO["moments"]
    assert law.features is features and law.interaction is interaction
    assert law.prepare is prepare and law.error is error
    assert (law.default_interaction, law.units) == ("mean", "m, rad")
    monkeypatch.delitem(laws.LAWS, "ibvs")
    law = laws._law("ibvs", features=features, interaction=interaction,
                    default_interaction="desired", units="1")
    assert (law.needs, law.description, law.reference, law.feature_names,
            law.per_point) == LAW_INFO["ibvs"]
    assert law.prepare is None and law.error is None and law.per_point


def test_pose_law_glue_by_hand_and_finite_differences():
    """``_pose_law`` (what pbvs and pbvs-cto are made of): its features are those of the
    current and the desired pose, ``c*t_c`` and θu of ``c*R_c`` by hand (scipy), its
    matrix against finite differences of them; no pose: no features, no matrix."""
    from vsreplay.features.pose import pbvs_camera_features, pbvs_camera_interaction_matrix

    scene, law, ctx, meas = _points("pbvs")
    f, li = laws._pose_law(pbvs_camera_features, pbvs_camera_interaction_matrix)
    c2d = OBJ2DES @ se3.invert(OBJ2CUR)  # the current camera in the desired one
    expected = np.concatenate([c2d[:3, 3], Rotation.from_matrix(c2d[:3, :3]).as_rotvec()])
    np.testing.assert_allclose(f(meas, ctx), expected, rtol=0, atol=1e-12)  # m, rad
    glued = replace(law, features=f, interaction=li)
    _assert_fd(scene, glued, ctx, se3.invert(OBJ2CUR))
    assert f(replace(meas, obj2cam=None), ctx) is None
    with pytest.raises(laws.Unavailable, match=r"^no pose estimate$"):
        li(replace(meas, obj2cam=None), None, ctx)


def test_unavailable_says_what_is_missing():
    """The reason of each :class:`laws.Unavailable` (a step the twin counts as "lost")."""
    _, law, ctx, meas = _points("ibvs")
    with pytest.raises(laws.Unavailable, match=r"^no depth estimate of the points$"):
        law.interaction(replace(meas, points_cam=None), law.features(meas, ctx), ctx)
    _, law, ctx, meas = _points("pose-fp")
    with pytest.raises(laws.Unavailable, match=r"^no pose estimate$"):
        law.interaction(replace(meas, obj2cam=None), None, ctx)
    _, law, ctx, meas = _planar("moments")
    with pytest.raises(laws.Unavailable, match=r"^no plane estimate$"):
        laws._plane(replace(meas, obj2cam=None, G=None), ctx)


# a desired view 81° off the target's normal (θu (1.2866, -0.5767, 0) rad) and a current
# one 21° from it, the outline in both images: the homography's other physical
# decomposition has its plane normal nearer the default hint (0, 0, 1) but puts the
# outline's second vertex behind the desired camera; only the visibility constraint of
# every outline vertex rejects it (without it, or with every other vertex only, θu would
# be (0.130, -0.165, 1.160) rad)
STEEP_DES = se3.pose_from_thetau([-0.0172, -0.0169, 0.5168], [1.2866, -0.5767, 0.0])
STEEP_CUR = se3.pose_from_thetau([-0.0215, -0.0653, 0.5391], [1.566, -0.3145, -0.0427])


def test_homography_laws_keep_the_decomposition_with_the_target_in_front():
    """θu of the hybrid and 2½-D laws against scipy's of ``c*R_c``, the 2½-D reference
    point's (x, y, log Z/Z*) against the pose by hand, and the moments law's plane from
    the homography against the pose's (1e-9 rad, 1e-9, 1e-9 1/m)."""
    scene = ServoScene("pentagon", CAM, None, None, PENTAGON, se3.invert(STEEP_DES))
    desired = measure.truth(scene, scene.desired_cam2world)
    meas = measure.truth(scene, se3.invert(STEEP_CUR))
    c2d = STEEP_DES @ se3.invert(STEEP_CUR)
    tu = Rotation.from_matrix(c2d[:3, :3]).as_rotvec()
    g = PENTAGON.mean(axis=0)  # the 2½-D reference point: the outline's centroid
    p, p_star = STEEP_CUR[:3, :3] @ g + STEEP_CUR[:3, 3], STEEP_DES[:3, :3] @ g + STEEP_DES[:3, 3]
    only_G = replace(meas, obj2cam=None)
    for name in ("hybrid", "2half-d", "moments"):
        law = laws.get_law(name)
        ctx = laws.Context(scene, desired, law.prepare(laws.Context(scene, desired)))
        s = law.features(meas, ctx)
        if name != "moments":
            np.testing.assert_allclose(s[3:], tu, rtol=0, atol=1e-9)  # rad
        if name == "2half-d":
            np.testing.assert_allclose(s[:3], [p[0] / p[2], p[1] / p[2],
                                               np.log(p[2] / p_star[2])], rtol=0, atol=1e-9)
        if name == "moments":
            n = STEEP_CUR[:3, 2]  # the plane's normal in the current camera
            np.testing.assert_allclose(laws._plane(only_G, ctx), n / (n @ STEEP_CUR[:3, 3]),
                                       rtol=0, atol=1e-9)  # 1/m


def test_the_visibility_test_takes_every_third_sample_of_48():
    """The outline given to the visibility test is every ``len // 16``-th sample: of the
    same pentagon sampled 48 times, its second vertex at sample 3, samples 0, 3, 6, ...;
    every second sample (0, 2, 4, ...) would miss the one vertex the other decomposition
    puts behind the desired camera, and take it. θu of the hybrid law against scipy's of
    ``c*R_c`` (1e-9 rad)."""
    def resampled(poly, counts):  # each side k cut into counts[k] equal steps
        return np.array([poly[k] + (poly[(k + 1) % len(poly)] - poly[k]) * i / n
                         for k, n in enumerate(counts) for i in range(n)])

    outline = resampled(PENTAGON, (3, 5, 13, 13, 14))
    assert len(outline) == 48 and np.array_equal(outline[3], PENTAGON[1])
    scene = ServoScene("pentagon", CAM, None, None, outline, se3.invert(STEEP_DES))
    desired = measure.truth(scene, scene.desired_cam2world)
    law = laws.get_law("hybrid")
    ctx = laws.Context(scene, desired, law.prepare(laws.Context(scene, desired)))
    np.testing.assert_array_equal(ctx.constants["reference_points_px"], desired.contour_px[::3])
    s = law.features(measure.truth(scene, se3.invert(STEEP_CUR)), ctx)
    c2d = STEEP_DES @ se3.invert(STEEP_CUR)
    np.testing.assert_allclose(s[3:], Rotation.from_matrix(c2d[:3, :3]).as_rotvec(), rtol=0,
                               atol=1e-9)  # rad
