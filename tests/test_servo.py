"""The servo twin's loop, laws, stop rules and metrics against independent references."""

import numpy as np
import pytest
import scipy.linalg

from vsreplay.features.points import point_interaction_matrix
from vsreplay.geometry import se3
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.servo import laws, metrics, twin
from vsreplay.servo.scene import ServoScene

SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
CAM = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
CDMO = se3.pose_from_thetau([0.0, 0.0, 0.75], [0.0, 0.0, 0.0])
CMO = se3.pose_from_thetau([0.15, -0.1, 1.0], np.deg2rad([10.0, -10.0, 50.0]))


def visp_scene():
    return ServoScene("square", CAM, None, SQUARE, None, se3.invert(CDMO))


def reference_ibvs(cMo, cdMo, gain=0.5, dt=0.04, steps=2000, tol=1e-4):
    """ViSP's tutorial (tutorial-ibvs-4pts) written out by hand: closed-form point
    interaction matrix at the current features and depths, numpy's SVD pseudo-inverse,
    the camera moved by the matrix exponential of the twist (scipy.linalg.expm)."""
    def feats(M):
        p = SQUARE @ M[:3, :3].T + M[:3, 3]
        return p[:, :2] / p[:, 2:], p[:, 2]

    sd, _ = feats(cdMo)
    screws, norms = [], []
    for _ in range(steps):
        s, Z = feats(cMo)
        e = (s - sd).ravel()
        norms.append(np.linalg.norm(e))
        if norms[-1] < tol:
            break
        rows = []
        for (x, y), z in zip(s, Z, strict=True):
            rows.append([-1 / z, 0, x / z, x * y, -(1 + x * x), y])
            rows.append([0, -1 / z, y / z, 1 + y * y, -x * y, -x])
        v = -gain * np.linalg.pinv(np.array(rows)) @ e
        screws.append(v)
        W = np.zeros((4, 4))
        W[:3, :3] = [[0, -v[5], v[4]], [v[5], 0, -v[3]], [-v[4], v[3], 0]]
        W[:3, 3] = v[:3]
        cMo = np.linalg.inv(scipy.linalg.expm(W * dt)) @ cMo  # body twist of the camera
    return np.array(screws), np.array(norms)


def test_visp_tutorial_case_converges_with_the_reference_screws():
    scene = visp_scene()
    cfg = twin.ServoConfig(gain=0.5, interaction="current", dt_s=0.04, tolerance=1e-4,
                           converge_steps=1, max_steps=5000)
    r = twin.run_servo(scene, laws.get_law("ibvs"), twin.TruthSource(scene), cfg,
                       se3.invert(CMO))
    ref_v, ref_norm = reference_ibvs(CMO, CDMO)
    assert r.stop_reason == "converged" and r.error_norm[-1] < 1e-4
    assert r.steps == len(ref_v)  # the same step converges (one screw per step)
    # per-step screws (m/s, rad/s): the twin's code path against the hand-written loop
    np.testing.assert_allclose(r.screw[:-1], ref_v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.error_norm, ref_norm, rtol=1e-9, atol=1e-12)
    # first screw (hand-checkable figures of this case)
    np.testing.assert_allclose(r.screw[0], ref_v[0], atol=1e-12)
    assert np.linalg.norm(r.cam2world[-1][:3, 3] - se3.invert(CDMO)[:3, 3]) < 1e-3  # m


def test_l_at_desired_and_mean_differ_and_converge():
    scene = visp_scene()
    runs = {}
    for which in laws.INTERACTIONS:
        cfg = twin.ServoConfig(interaction=which, tolerance=1e-5, converge_steps=3,
                               max_steps=5000)
        runs[which] = twin.run_servo(scene, laws.get_law("ibvs"), twin.TruthSource(scene),
                                     cfg, se3.invert(CMO))
        assert runs[which].stop_reason == "converged", which
    assert not np.allclose(runs["current"].screw[0], runs["desired"].screw[0])
    # at the desired pose L* is the same for every step: v_0 = -λ L*⁺ e_0 by hand
    s0 = runs["desired"].s[0]
    Lstar = point_interaction_matrix(runs["desired"].s_star, np.full(4, 0.75))
    np.testing.assert_allclose(runs["desired"].screw[0],
                               -0.5 * np.linalg.pinv(Lstar) @ (s0 - runs["desired"].s_star),
                               atol=1e-12)


def test_saturation_scales_the_whole_screw():
    cfg = twin.ServoConfig(max_linear_speed_m_s=0.01, max_angular_speed_rad_s=0.1)
    v = np.array([0.03, -0.04, 0.0, 0.2, 0.0, 0.0])  # |lin| 0.05, |ang| 0.2
    out = twin._saturate(v, cfg)
    np.testing.assert_allclose(out, v * 0.2, atol=1e-15)  # min(0.01/0.05, 0.1/0.2)
    np.testing.assert_allclose(np.cross(out[:3], v[:3]), 0.0, atol=1e-15)


def test_stop_rules():
    scene = visp_scene()
    law, src = laws.get_law("ibvs"), twin.TruthSource(scene)
    start = se3.invert(CMO)
    r = twin.run_servo(scene, law, src, twin.ServoConfig(gain=-0.5, max_steps=3000), start)
    assert r.stop_reason in ("diverged", "out_of_view")
    r = twin.run_servo(scene, law, src, twin.ServoConfig(max_steps=7), start)
    assert r.stop_reason == "step_cap" and r.steps == 7 and len(r.t_s) == 8
    off = se3.invert(se3.pose_from_thetau([0.6, 0.0, 1.0], [0.0, 0.0, 0.0]))  # x = 0.6 m
    r = twin.run_servo(scene, law, src, twin.ServoConfig(), off)
    assert r.stop_reason == "out_of_view" and r.steps == 0 and r.border_margin_px[0] < 0
    r = twin.run_servo(scene, law, src, twin.ServoConfig(stop_out_of_view=False,
                                                         max_steps=3000), off)
    assert r.stop_reason == "converged"
    assert metrics.servo_summary(r, scene.desired_cam2world)["steps_out_of_view"] > 0


def test_law_that_does_not_fit_the_target_is_refused():
    from vsreplay.errors import InputError

    with pytest.raises(InputError, match="needs a planar target"):
        laws.check_fits(laws.get_law("hybrid"), visp_scene())
    with pytest.raises(InputError, match=r"no such law; known: .*ibvs"):
        laws.get_law("nope")


def test_segment_deviation_and_path_metrics_by_hand():
    pts = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [3.0, -2.0]])
    d = metrics.deviation_from_segment(pts, [0.0, 0.0], [2.0, 0.0])
    np.testing.assert_allclose(d, [0.0, 1.0, 0.0, np.hypot(1.0, 2.0)], atol=1e-15)
    assert metrics.path_length(pts) == pytest.approx(2 * np.sqrt(2) + np.sqrt(5), abs=1e-15)
    A = se3.pose_from_thetau([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    B = se3.pose_from_thetau([0.003, 0.004, 0.0], [0.0, 0.0, np.deg2rad(2.0)])
    p, r = metrics.pose_error(B, A)
    assert p == pytest.approx(0.005, abs=1e-15) and np.rad2deg(r) == pytest.approx(2.0)


def test_summary_of_the_visp_case():
    scene = visp_scene()
    cfg = twin.ServoConfig(tolerance=1e-4, converge_steps=1, max_steps=5000)
    r = twin.run_servo(scene, laws.get_law("ibvs"), twin.TruthSource(scene), cfg,
                       se3.invert(CMO))
    s = metrics.servo_summary(r, scene.desired_cam2world)
    centres = r.cam2world[:, :3, 3]
    straight = np.linalg.norm(centres[0] - scene.desired_cam2world[:3, 3])
    assert s["converged"] and s["steps_to_converge"] == r.steps
    assert s["time_to_converge_s"] == pytest.approx(0.04 * r.steps)
    assert s["path_length_ratio"] == pytest.approx(
        np.sum(np.linalg.norm(np.diff(centres, axis=0), axis=1)) / straight)
    assert s["peak_linear_speed_mm_s"] == pytest.approx(
        1e3 * np.linalg.norm(r.screw[:, :3], axis=1).max())
    assert s["min_joint_margin"] is None  # a free camera has no joints
    assert s["final_position_error_mm"] < 1.0
    # the border margin by hand for the first image
    uv = r.image_px[0]
    m = min((uv[:, 0] + 0.5).min(), (639.5 - uv[:, 0]).min(), (uv[:, 1] + 0.5).min(),
            (479.5 - uv[:, 1]).min())
    assert s["min_border_margin_px"] <= m + 1e-12
    assert r.border_margin_px[0] == pytest.approx(m, abs=1e-12)


def test_a_batch_equals_its_trials_run_one_by_one():
    from vsreplay.servo.batch import run_batch

    scene = visp_scene()
    rng = np.random.default_rng(3)
    starts = [se3.invert(CMO)]
    for _ in range(5):
        t = np.array([0.0, 0.0, 0.9]) + rng.uniform(-0.15, 0.15, 3)
        starts.append(se3.invert(se3.pose_from_thetau(t, rng.uniform(-0.4, 0.4, 3))))
    starts.append(se3.invert(se3.pose_from_thetau([0.6, 0.0, 1.0], [0.0, 0.0, 0.0])))  # off
    cfg = twin.ServoConfig(tolerance=1e-5, converge_steps=3, max_steps=3000,
                           max_linear_speed_m_s=0.05)
    b = run_batch(scene, "ibvs", cfg, np.stack(starts))
    for i, start in enumerate(starts):
        r = twin.run_servo(scene, laws.get_law("ibvs"), twin.TruthSource(scene), cfg, start)
        assert b.stop_reason[i] == r.stop_reason and b.steps[i] == r.steps, i
        np.testing.assert_allclose(b.final_cam2world[i], r.cam2world[-1], atol=1e-9)  # m
        s = metrics.servo_summary(r, scene.desired_cam2world)
        assert b.path_length_m[i] == pytest.approx(metrics.path_length(r.cam2world[:, :3, 3]),
                                                   abs=1e-9)
        assert b.min_border_margin_px[i] == pytest.approx(s["min_border_margin_px"], abs=1e-6)
    assert b.stop_reason[-1] == "out_of_view"
    assert (b.stop_reason[:-1] == "converged").all()


def _gantry_task():
    from vsreplay.servo.robots import load_robot

    robot = load_robot("gantry")
    scene = visp_scene()
    return robot, scene, robot.inverse_kinematics(se3.invert(CMO))


def test_robot_loop_reaches_the_same_goal_as_the_free_camera():
    robot, scene, q0 = _gantry_task()
    cfg = twin.ServoConfig(tolerance=1e-6, converge_steps=3, max_steps=3000)
    r = twin.run_servo(scene, laws.get_law("ibvs"), twin.TruthSource(scene), cfg, q0, robot)
    assert r.stop_reason == "converged"
    np.testing.assert_allclose(r.cam2world[-1], scene.desired_cam2world, atol=1e-5)
    # the recorded joints give the recorded poses (joint-space integration, no drift)
    for k in (0, len(r.q) // 2, len(r.q) - 1):
        np.testing.assert_allclose(robot.cam2world(r.q[k]), r.cam2world[k], atol=1e-12)
    # joint speeds never above their limits: the whole dq scaled
    dq = np.diff(r.q, axis=0) / cfg.dt_s
    assert np.all(np.abs(dq) <= robot.dq_max * (1 + 1e-9))


def test_joint_limits_stop_or_clamp(tmp_path):
    import re

    from vsreplay.servo import robots as R

    _, scene, q0 = _gantry_task()
    text = (R.URDF_DIR / "gantry.urdf").read_text()
    lo, hi = float(q0[0] - 0.02), float(q0[0] + 0.02)  # a 40 mm stroke of the x carriage
    text = re.sub(r'lower="-0.7501" upper="0.6001"', f'lower="{lo!r}" upper="{hi!r}"', text)
    (tmp_path / "tight.urdf").write_text(text)
    robot = R.Robot.from_urdf(tmp_path / "tight.urdf", flange_frame="flange",
                              cam2flange=R._CAM2FLANGE["gantry"],
                              base2world=R._BASE2WORLD["gantry"])
    assert robot.q_min[0] == lo and robot.q_max[0] == hi
    law, src = laws.get_law("ibvs"), twin.TruthSource(scene)
    r = twin.run_servo(scene, law, src, twin.ServoConfig(joint_limits="stop"), q0, robot)
    assert r.stop_reason == "joint_limit" and 0 < r.steps < 100
    assert np.all(r.q[:, 0] >= robot.q_min[0]) and np.all(r.q[:, 0] <= robot.q_max[0])
    r = twin.run_servo(scene, law, src, twin.ServoConfig(joint_limits="clamp", max_steps=60),
                       q0, robot)
    assert r.stop_reason == "step_cap" and "joint_clamped" in r.events
    assert np.all(r.q[:, 0] >= robot.q_min[0] - 1e-15)
    assert np.all(r.q[:, 0] <= robot.q_max[0] + 1e-15)
    s = metrics.servo_summary(r, scene.desired_cam2world)
    assert s["min_joint_margin"] == pytest.approx(float(np.min(
        [np.min(robot.limit_margin(q)) for q in r.q])), abs=1e-12)


def test_adaptive_gain_by_hand():
    cfg = twin.ServoConfig(adaptive_gain=(4.0, 0.4, 30.0))
    assert cfg.gain_at(0.0) == pytest.approx(4.0, abs=1e-15)  # λ(0)
    assert cfg.gain_at(1e3) == pytest.approx(0.4, abs=1e-12)  # λ(∞)
    h = 1e-7  # the slope at 0 is -λ'(0)
    assert (cfg.gain_at(h) - cfg.gain_at(0.0)) / h == pytest.approx(-30.0, rel=1e-5)
    assert twin.ServoConfig(gain=0.7).gain_at(123.0) == 0.7


def _retreat(deg, dt, steps):
    """The twin's IBVS on the square from the desired view rolled by ``deg`` about the
    optical axis: ``(stop reason, the largest depth of the target over its desired depth)``."""
    z_star = CDMO[2, 3]
    start = se3.pose_from_thetau([0.0, 0.0, z_star], [0.0, 0.0, np.deg2rad(deg)])
    cfg = twin.ServoConfig(gain=1.0, interaction="current", dt_s=dt, tolerance=1e-6,
                           converge_steps=1, max_steps=steps, stop_out_of_view=False)
    r = twin.run_servo(visp_scene(), laws.get_law("ibvs"), twin.TruthSource(visp_scene()),
                       cfg, se3.invert(start))
    depth = np.array([se3.invert(M)[2, 3] for M in r.cam2world])
    return r.stop_reason, depth.max() / z_star


@pytest.mark.parametrize("deg", [30, 60, 90, 120, 150])
def test_ibvs_on_a_pure_roll_retreats_by_one_over_the_half_angles_cosine(deg):
    # In continuous time IBVS moves each point on the straight line to its goal, so half-way
    # the square's image has shrunk by cos(θ/2) and the camera has backed off to
    # Z*/cos(θ/2) (Chaumette 1998, the conundrum). The twin's step is first order in dt:
    # two step sizes, extrapolated to dt -> 0 (Richardson), give the continuous peak.
    (r1, coarse), (r2, fine) = (_retreat(deg, dt, int(15 / dt)) for dt in (0.01, 0.002))
    assert r1 == r2 == "converged"
    limit = (5 * fine - coarse) / 4
    assert limit == pytest.approx(1 / np.cos(np.deg2rad(deg) / 2), abs=1e-3)
    assert abs(fine - limit) > abs(limit - 1 / np.cos(np.deg2rad(deg) / 2))  # dt matters


def test_ibvs_on_a_half_turn_roll_does_not_converge():
    # at 180 deg every point's straight line passes through the principal point: the camera
    # backs off without bound and L loses its rank
    reason, peak = _retreat(180, 0.01, 1500)
    assert reason == "degenerate" and peak > 100
