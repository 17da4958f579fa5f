"""Generation internals: sensor noise, trajectories from specs, image size overrides."""

import numpy as np
import pytest

from vsreplay.errors import SpecError
from vsreplay.geometry import se3
from vsreplay.synth.generate import with_image_size
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.session import (
    _noise_levels,
    add_noise,
    camera_from_spec,
    noise_field,
    trajectory_from_spec,
    uniform16,
)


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


def _add_noise_numpy(image, field):
    # the NumPy form the compiled kernel replaced (sum in int16, clip, cast)
    noisy = field.copy()
    noisy += image
    return np.clip(noisy, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("shape", [(480, 640), (480, 640, 3), (7, 5, 3), (1, 1)])
def test_noise_field_is_the_numpy_lookup_of_the_same_draw(shape):
    # the compiled lookup gives the fancy index's gray levels (int16) and leaves the
    # generator where the NumPy form left it (the next draw of a stereo pair's right image)
    for std in (0.5, 2.0, 50.0):
        a, b = np.random.default_rng(7), np.random.default_rng(7)
        field = noise_field(shape, std, a)
        ref = _noise_levels(std)[b.integers(0, 65536, size=shape, dtype=np.uint16)]
        assert field.dtype == np.int16 and field.shape == shape
        np.testing.assert_array_equal(field, ref)
        assert a.integers(0, 1 << 30) == b.integers(0, 1 << 30)


def _state(rng):
    st = dict(rng.bit_generator.state)
    if not st.get("has_uint32"):  # a spent 32-bit half is never read again
        st.pop("uinteger", None)
    return repr({k: (v if not isinstance(v, dict) else
                     {kk: np.asarray(vv).tolist() for kk, vv in v.items()}) for k, v in st.items()})


@pytest.mark.parametrize("shape", [(480, 640, 3), (480, 640), (2, 2), (7, 5, 3), (3,), (6,)])
def test_uniform16_is_numpys_16_bit_draw_and_leaves_the_same_state(shape):
    from vsreplay.synth.session import _raw16_is_integers
    from vsreplay.synth.world import child_rng

    assert _raw16_is_integers()  # on this NumPy the raw-stream path is the one tested here
    gens = [lambda k: child_rng(2, "noise", 0, k),  # the frames' noise streams
            lambda k: np.random.Generator(np.random.MT19937(k))]  # not PCG64: NumPy's own
    for make in gens:
        for k in range(5):
            a, b = make(k), make(k)
            if k == 4:  # a buffered 32-bit half left by an odd draw: NumPy's own path
                a.integers(0, 1 << 32, dtype=np.uint32), b.integers(0, 1 << 32, dtype=np.uint32)
            for _ in range(2):  # two images from one stream (a stereo rig)
                got = uniform16(a, shape)
                ref = b.integers(0, 65536, size=shape, dtype=np.uint16)
                assert got.dtype == np.uint16 and got.shape == shape
                np.testing.assert_array_equal(got, ref)
                assert _state(a) == _state(b)
            assert a.integers(0, 1 << 62) == b.integers(0, 1 << 62)


@pytest.mark.parametrize("shape", [(480, 640), (480, 640, 3), (3, 1)])
def test_add_noise_gives_the_numpy_forms_bytes_clipped_at_both_ends(shape):
    rng = np.random.default_rng(11)
    img = rng.integers(0, 256, size=shape, dtype=np.uint8)
    img.reshape(-1)[:2] = (0, 255)
    for field in (rng.integers(-215, 216, size=shape).astype(np.int16),  # a spec's range
                  rng.integers(-300, 300, size=shape).astype(np.int16),  # past both ends
                  rng.integers(-32768, 32768, size=shape).astype(np.int16)):  # int16 wraps
        out = add_noise(img, 2.0, None, field)
        assert out.dtype == np.uint8 and out.shape == shape
        np.testing.assert_array_equal(out, _add_noise_numpy(img, field))
    # a spec's noise on a mid-gray image saturates neither end; on black and white it clips
    for level in (0, 255):
        flat = np.full(shape, level, np.uint8)
        field = noise_field(shape, 20.0, np.random.default_rng(3))
        np.testing.assert_array_equal(add_noise(flat, 20.0, None, field),
                                      _add_noise_numpy(flat, field))
    # any memory layout in, the field left untouched
    wide = rng.integers(0, 256, size=(shape[0], 2 * shape[1], *shape[2:]), dtype=np.uint8)
    view = wide[:, ::2]
    field = noise_field(view.shape, 5.0, np.random.default_rng(4))
    kept = field.copy()
    np.testing.assert_array_equal(add_noise(view, 5.0, None, field),
                                  _add_noise_numpy(view, field))
    np.testing.assert_array_equal(field, kept)
    with pytest.raises(ValueError, match="int16 field of its shape"):
        add_noise(img, 2.0, None, field[:1])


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
