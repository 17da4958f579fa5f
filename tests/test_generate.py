"""Generation internals: sensor noise, trajectories from specs, image size overrides."""

import numpy as np
import pytest

from vsreplay.errors import SpecError
from vsreplay.geometry import se3
from vsreplay.synth.generate import with_image_size
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.session import add_noise, camera_from_spec, trajectory_from_spec


@pytest.mark.parametrize("std", [1.0, 2.0, 5.0])
def test_noise_has_the_requested_spread(std):
    img = np.full((400, 500), 128, np.uint8)
    noisy = add_noise(img, std, np.random.default_rng(0)).astype(float) - 128
    # rounding to gray levels adds 1/12 level^2 of variance (Sheppard's correction)
    assert noisy.std() == pytest.approx(np.sqrt(std**2 + 1 / 12), rel=0.02)
    assert abs(noisy.mean()) < 0.02
    again = add_noise(img, std, np.random.default_rng(0)).astype(float) - 128
    np.testing.assert_array_equal(noisy, again)


def test_noise_clips_at_the_ends():
    img = np.array([[0, 255]] * 1000, np.uint8)
    out = add_noise(img, 3.0, np.random.default_rng(1))
    assert out.dtype == np.uint8 and out[:, 0].min() == 0 and out[:, 1].max() == 255
    assert out[:, 0].mean() > 0.5 and out[:, 1].mean() < 254.5


def test_spec_trajectory_starts_at_initial_and_ends_at_desired():
    spec, _ = load_scenario("tetrahedron-table1", ["frames=11"])
    traj, desired, _, _ = trajectory_from_spec(spec)
    P = traj.pose(np.array([0.0, 10 / spec.fps]))
    np.testing.assert_allclose(P[0][:3, 3], [0.0, 0.0, -0.5], atol=1e-12)
    np.testing.assert_allclose(P[1], desired, atol=1e-12)
    t, thetau = se3.pose_to_thetau(desired)
    np.testing.assert_allclose(t, [-0.225, 0.249, -0.408], atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(thetau), [7.0, 37.0, -70.0], atol=1e-9)


def test_tum_trajectory_relative_to_the_spec_file(tmp_path):
    from vsreplay.synth.spec import parse_spec
    from vsreplay.synth.trajectory import write_tum

    A = se3.look_at([0.05, 0.0, -0.5], [0, 0, 0])
    B = se3.look_at([-0.05, 0.02, -0.45], [0, 0, 0])
    write_tum(tmp_path / "cam.tum", np.array([10.0, 12.0]), np.stack([A, B]))
    spec = parse_spec({"name": "t", "target": {"kind": "book"}, "frames": 3, "fps": 1.0,
                       "trajectory": {"kind": "tum", "path": "cam.tum"}})
    traj, desired, inputs, _ = trajectory_from_spec(spec, base_dir=tmp_path)
    P = traj.pose(np.array([0.0, 1.0, 2.0]))  # the file's times shifted to start at 0
    np.testing.assert_allclose(P[0], A, atol=1e-8)
    np.testing.assert_allclose(P[2], B, atol=1e-8)
    np.testing.assert_allclose(desired, A, atol=1e-8)  # default: the first pose
    assert len(inputs["trajectory.path"]) == 64  # its sha256 goes into the manifest


def test_with_image_size_and_principal_point_default():
    spec, _ = load_scenario("book-clean")
    cam = camera_from_spec(spec)
    assert (cam.cx, cam.cy) == (319.5, 239.5)
    small = camera_from_spec(with_image_size(spec, 320, 240))
    assert (small.fx, small.cx, small.cy) == (300.0, 159.5, 119.5)
    with pytest.raises(SpecError, match="expected at least 16x16"):
        with_image_size(spec, 8, 8)


def test_a_larger_image_gets_more_blur_samples_in_proportion():
    spec, _ = load_scenario("fast-motion")  # 5 sub-frame samples at 640x480
    assert spec.camera.blur_samples == 5
    assert with_image_size(spec, 320, 240).camera.blur_samples == 5  # never fewer
    assert with_image_size(spec, 1280, 960).camera.blur_samples == 10  # ghosts as close
    assert with_image_size(spec, 2560, 1920).camera.blur_samples == 16  # the spec's limit
    sharp, _ = load_scenario("book-clean")
    assert with_image_size(sharp, 1280, 960).camera.blur_samples == 1
