"""The twin's per-step records against an independent recomputation from the recorded poses
(NumPy and SciPy only), and a source's deferred record values."""

import numpy as np
import pytest
import scipy.linalg

from vsreplay.geometry import se3
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.servo import laws, twin
from vsreplay.servo.scene import ServoScene

SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
CAM = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
DESIRED = se3.invert(se3.pose_from_thetau([0.0, 0.0, 0.75], [0.0, 0.0, 0.0]))
START = se3.invert(se3.pose_from_thetau([0.15, -0.1, 1.0], np.deg2rad([10.0, -10.0, 50.0])))


def _scene():
    return ServoScene("square", CAM, None, SQUARE, None, DESIRED)


def _view(cam2world, pts):
    """Pixels (N, 2) and camera-frame points (N, 3) of object points seen from a pose."""
    w2c = np.linalg.inv(cam2world)
    p = pts @ w2c[:3, :3].T + w2c[:3, 3]
    return p[:, :2] / p[:, 2:] * [CAM.fx, CAM.fy] + [CAM.cx, CAM.cy], p


def _twist(v):
    M = np.zeros((4, 4))
    M[:3, :3] = [[0.0, -v[5], v[4]], [v[5], 0.0, -v[3]], [-v[4], v[3], 0.0]]
    M[:3, 3] = v[:3]
    return M


def test_free_camera_records_match_a_recomputation_from_the_poses():
    cfg = twin.ServoConfig(max_steps=40, max_linear_speed_m_s=0.05)
    r = twin.run_servo(_scene(), laws.get_law("ibvs"), twin.TruthSource(_scene()), cfg, START)
    assert r.stop_reason == "step_cap" and r.steps == 40 and r.q is None
    s_star = ((_view(DESIRED, SQUARE)[0] - [CAM.cx, CAM.cy]) / [CAM.fx, CAM.fy]).ravel()
    np.testing.assert_allclose(r.s_star, s_star, atol=1e-14)
    np.testing.assert_allclose(r.t_s, 0.04 * np.arange(41), atol=1e-15)
    np.testing.assert_allclose(r.cam2world[0], START, atol=1e-15)
    for k in range(len(r.t_s)):
        uv = _view(r.cam2world[k], SQUARE)[0]
        s = ((uv - [CAM.cx, CAM.cy]) / [CAM.fx, CAM.fy]).ravel()
        np.testing.assert_allclose(r.image_px[k], uv, atol=1e-9)  # px
        np.testing.assert_allclose(r.s[k], s, atol=1e-12)
        np.testing.assert_allclose(r.s_true[k], s, atol=1e-12)
        np.testing.assert_allclose(r.error[k], s - s_star, atol=1e-12)
        assert r.error_norm[k] == pytest.approx(np.linalg.norm(s - s_star), rel=1e-12)
        centre = _view(r.cam2world[k], SQUARE.mean(axis=0)[None])[0][0]
        np.testing.assert_allclose(r.centroid_px[k], centre, atol=1e-9)
        margin = min((uv[:, 0] + 0.5).min(), (639.5 - uv[:, 0]).min(),
                     (uv[:, 1] + 0.5).min(), (479.5 - uv[:, 1]).min())
        assert r.border_margin_px[k] == pytest.approx(margin, abs=1e-9)
        if k < r.steps:  # the screw moves the camera to the next recorded pose
            np.testing.assert_allclose(r.cam2world[k + 1], r.cam2world[k] @ scipy.linalg.expm(
                _twist(r.screw[k]) * 0.04), atol=1e-12)
            assert np.linalg.norm(r.screw[k, :3]) <= 0.05 * (1 + 1e-12)
    assert np.all(r.screw[-1] == 0) and r.events[-1] == "step_cap"
    assert set(r.events[:-1]) == {""}
    assert np.all(np.isnan(r.joint_margin)) and np.all(np.isnan(r.manipulability))
    assert r.source_info == {}


def test_robot_records_match_a_recomputation_from_the_joints():
    from vsreplay.servo.robots import load_robot

    robot = load_robot("gantry")
    q0 = robot.inverse_kinematics(START)
    cfg = twin.ServoConfig(max_steps=30)
    r = twin.run_servo(_scene(), laws.get_law("ibvs"), twin.TruthSource(_scene()), cfg, q0,
                       robot)
    assert r.steps == 30 and r.q.shape == (31, robot.dof)
    np.testing.assert_array_equal(r.q[0], q0)
    for k in range(len(r.t_s)):
        J = robot.jacobian(r.q[k])
        np.testing.assert_allclose(r.cam2world[k], robot.cam2world(r.q[k]), atol=1e-15)
        assert r.manipulability[k] == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)),
                                                    rel=1e-12)
        margin = np.minimum(r.q[k] - robot.q_min, robot.q_max - r.q[k]) / (
            robot.q_max - robot.q_min)
        assert r.joint_margin[k] == pytest.approx(margin.min(), abs=1e-15)
        if k < r.steps:
            # the law's screw through the damped pseudo-inverse, scaled to the joint speeds
            uv, p = _view(r.cam2world[k], SQUARE)
            xy = (uv - [CAM.cx, CAM.cy]) / [CAM.fx, CAM.fy]
            rows = []
            for (x, y), z in zip(xy, p[:, 2], strict=True):
                rows += [[-1 / z, 0, x / z, x * y, -(1 + x * x), y],
                         [0, -1 / z, y / z, 1 + y * y, -x * y, -x]]
            v = -0.5 * np.linalg.pinv(np.array(rows)) @ (xy.ravel() - r.s_star)
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), v)
            dq /= max(1.0, np.max(np.abs(dq) / robot.dq_max))
            np.testing.assert_allclose(r.q[k + 1], r.q[k] + dq * 0.04, atol=1e-12)
            np.testing.assert_allclose(r.screw[k], J @ dq, atol=1e-10)


class _Deferring(twin.TruthSource):
    """Truth, saying of each step a value now and one to be evaluated after the loop."""

    def __init__(self, scene):
        super().__init__(scene)
        self.calls, self.k = [], 0

    def measure(self, true, step=None):
        assert self.calls == []  # nothing deferred has been evaluated during the loop
        self.k += 1
        self.last_info = {"now": float(self.k), "later": lambda k=self.k: self.calls.append(
            k) or 10.0 * k}
        return true


def test_deferred_source_values_are_evaluated_after_the_loop():
    src = _Deferring(_scene())
    r = twin.run_servo(_scene(), laws.get_law("ibvs"), src, twin.ServoConfig(max_steps=5),
                       START)
    assert src.calls == [1, 2, 3, 4, 5, 6]
    np.testing.assert_array_equal(r.source_info["now"], np.arange(1.0, 7.0))
    np.testing.assert_array_equal(r.source_info["later"], 10.0 * np.arange(1.0, 7.0))
