"""One test per compiled dependency, each number against an independent reference.

The subset `-m smoke` is what scripts/fresh-machine.sh runs inside a fresh Debian 12
root: a wheel that loads a system library the set-up does not install fails here (and,
first, in scripts/check_install.py at the end of the set-up). References: a kinematic
chain written out with sines and cosines (pinocchio), Heckbert's closed-form
square-to-quad homography (OpenCV), the pinhole projection of a flat quad (pyrender
through EGL), NumPy's own form of a compiled kernel (numba), the values written into a
recording (rerun), a closed-form sum (distributed).
"""

import numpy as np
import pytest

pytestmark = pytest.mark.smoke


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def test_pinocchio_forward_kinematics_of_a_hand_built_chain():
    import pinocchio as pin

    # base -> revolute z at (0, 0, 0.1) -> revolute y at (0.3, 0, 0) -> tool at (0.2, 0, 0)
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])),
                        "j1")
    j2 = model.addJoint(j1, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])),
                        "j2")
    data = model.createData()
    for a, b in [(0.0, 0.0), (0.7, -0.4), (-2.1, 1.3)]:
        pin.forwardKinematics(model, data, np.array([a, b]))
        ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
        R = np.array([[ca * cb, -sa, ca * sb],
                      [sa * cb, ca, sa * sb],
                      [-sb, 0.0, cb]])  # Rz(a) Ry(b) multiplied out by hand
        t = np.array([0.3 * ca, 0.3 * sa, 0.1])
        tool = np.array([(0.3 + 0.2 * cb) * ca, (0.3 + 0.2 * cb) * sa, 0.1 - 0.2 * sb])
        np.testing.assert_allclose(data.oMi[j2].rotation, R, rtol=0, atol=1e-12)
        np.testing.assert_allclose(data.oMi[j2].translation, t, rtol=0, atol=1e-12)
        np.testing.assert_allclose(data.oMi[j2].act(np.array([0.2, 0.0, 0.0])), tool,
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(R, _rz(a) @ _ry(b), rtol=0, atol=1e-15)  # the hand algebra


def _square_to_quad(q):
    """Heckbert's closed form of the homography taking the unit square's corners
    (0, 0), (1, 0), (1, 1), (0, 1) to ``q`` (Fundamentals of Texture Mapping, 1989, 2.2.3)."""
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = q
    dx1, dx2, dx3 = x1 - x2, x3 - x2, x0 - x1 + x2 - x3
    dy1, dy2, dy3 = y1 - y2, y3 - y2, y0 - y1 + y2 - y3
    den = dx1 * dy2 - dx2 * dy1
    g = (dx3 * dy2 - dx2 * dy3) / den
    h = (dx1 * dy3 - dx3 * dy1) / den
    return np.array([[x1 - x0 + g * x1, x3 - x0 + h * x3, x0],
                     [y1 - y0 + g * y1, y3 - y0 + h * y3, y0],
                     [g, h, 1.0]])


def test_cv2_homography_of_four_exact_correspondences():
    import cv2

    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    quad = np.array([[10.0, 20.0], [300.0, 5.0], [280.0, 250.0], [40.0, 200.0]])
    H = _square_to_quad(quad)
    # the reference maps the corners (the closed form is right)
    p = np.column_stack([square, np.ones(4)]) @ H.T
    np.testing.assert_allclose(p[:, :2] / p[:, 2:], quad, rtol=0, atol=1e-12)
    # small integers are exact in float32: getPerspectiveTransform gets exact inputs
    H_p = cv2.getPerspectiveTransform(square.astype(np.float32), quad.astype(np.float32))
    np.testing.assert_allclose(H_p, H, rtol=0, atol=1e-9)
    H_f, _ = cv2.findHomography(square, quad, 0)
    np.testing.assert_allclose(H_f / H_f[2, 2], H, rtol=0, atol=1e-9)


def test_pyrender_egl_renders_a_quad_where_the_pinhole_projection_puts_it():
    from vsreplay.geometry.camera import PinholeCamera
    from vsreplay.synth import render, shapes
    from vsreplay.synth.scene import Scene, SceneObject, Surface

    cam = PinholeCamera(400.0, 360.0, 80.3, 60.7, 160, 120)  # off-centre, non-square pixels
    w, h, X, Y, z = 0.1, 0.08, 0.02, -0.01, 0.5
    V, F, _ = shapes.planar_mesh(shapes.rectangle_outline(w, h))
    pose = np.eye(4)
    pose[:3, 3] = [X, Y, z]
    scene = Scene((SceneObject("q", "target", V, F, None, Surface(), pose),), (),
                  ambient=(1.0, 1.0, 1.0))
    with render.Renderer(scene, cam) as r:
        cover = r.render(np.eye(4), depth=False, flat=True).color[..., 0] / 255.0
    # pinhole projection of the quad: an axis-aligned rectangle
    width, height = cam.fx * w / z, cam.fy * h / z  # 80 x 57.6 px
    u0, v0 = cam.cx + cam.fx * X / z, cam.cy + cam.fy * Y / z  # its centre, (96.3, 53.5)
    # exact share of each pixel [u - 0.5, u + 0.5] x [v - 0.5, v + 0.5] inside it
    u, v = np.arange(cam.width), np.arange(cam.height)
    in_u = np.clip(np.minimum(u + 0.5, u0 + width / 2) - np.maximum(u - 0.5, u0 - width / 2), 0, 1)
    in_v = np.clip(np.minimum(v + 0.5, v0 + height / 2) - np.maximum(v - 0.5, v0 - height / 2),
                   0, 1)
    exact = in_v[:, None] * in_u[None, :]
    # pyrender resolves 4 samples a pixel: coverage comes in quarters (measured: 0, 64, 128,
    # 191, 255), so an edge pixel is off by up to 1/8 (a corner pixel up to 1/4) and an edge
    # is placed to 1/8 px; half a pixel (a misplaced principal point) would fail every check
    assert np.abs(cover - exact).max() <= 0.25 + 1 / 255
    assert np.abs(cover - exact)[exact == 1].max() == 0 and cover[exact == 0].max() == 0
    uc = (cover * u[None, :]).sum() / cover.sum()
    vc = (cover * v[:, None]).sum() / cover.sum()
    assert abs(uc - u0) < 0.13 and abs(vc - v0) < 0.13, (uc, vc, u0, v0)  # measured 0.053, 0
    assert cover.sum() == pytest.approx(width * height, abs=0.26 * (width + height))


def test_numba_compiled_kernels_equal_their_numpy_form():
    import numba

    @numba.njit(cache=False)
    def running_sum(x):
        out = np.empty_like(x)
        s = 0.0
        for i in range(x.size):
            s += x[i]
            out[i] = s
        return out

    @numba.njit(cache=False)
    def sum_of_squares(k):
        s = 0
        for v in k:
            s += v * v
        return s

    x = np.random.default_rng(7).normal(size=1000)
    np.testing.assert_array_equal(running_sum(x), np.cumsum(x))  # same order of additions
    k = np.arange(-50, 1000, dtype=np.int64)
    # closed form: sum of k^2 for k = 1..999 plus for k = 1..50
    assert sum_of_squares(k) == int(np.sum(k * k)) == 999 * 1000 * 1999 // 6 + 50 * 51 * 101 // 6


def test_rerun_recording_reads_back_what_was_written(tmp_path):
    import rerun as rr
    from test_recording import read_rrd, scalar, values  # the suite's own reader

    written = {f: 0.25 * f * f - 1.0 for f in range(6)}
    path = tmp_path / "smoke.rrd"
    rec = rr.RecordingStream(application_id="vsreplay-smoke", recording_id="smoke-1")
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(path)
    for f, value in written.items():
        rec.set_time("frame", sequence=f)
        rec.log("scalars/value", rr.Scalars([value]))
    rec.flush()
    rec.disconnect()
    entry, data = read_rrd(path)
    assert entry.application_id == "vsreplay-smoke"
    assert entry.recording_id == "smoke-1"
    logged = values(data, "scalars/value", "Scalars:scalars")
    assert {f: scalar(v) for f, v in logged.items()} == written


def _square(k):
    return k * k


def test_distributed_local_cluster_computes_a_known_sum():
    import distributed

    n = 100
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        squares = client.map(_square, range(n))
        total = client.submit(sum, squares).result(timeout=60)
    assert total == (n - 1) * n * (2 * n - 1) // 6 == 328_350
