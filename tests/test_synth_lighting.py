"""The synthesizer's camera gains (exposure and white balance drift), printed box backings
and painted walls: values derived by hand and frames compared with the same scene without."""

import numpy as np
import pytest

from vsreplay.dataset import open_dataset
from vsreplay.synth import session
from vsreplay.synth.generate import generate, with_image_size
from vsreplay.synth.spec import parse_spec
from vsreplay.synth.world import build_world, target_geometry

BASE = {
    "name": "g", "frames": 11,
    "target": {"kind": "book"},
    "clutter": {"support_texture": "plain"},
    "trajectory": {"kind": "geodesic", "initial": {"t_m": [0, 0, -0.5]},
                   "desired": {"t_m": [0, 0, -0.45]}},
}


def _spec(**parts):
    data = {**BASE, **parts}
    return parse_spec(data, "g.toml")


def test_gains_are_interpolated_linearly_and_held_past_the_last_key():
    spec = _spec(camera={"gains": [[0.0, 1.0, 1.0, 1.0], [0.5, 0.5, 1.0, 2.0]]})
    assert np.allclose(session.camera_gains(spec, 0), [1.0, 1.0, 1.0], atol=1e-15)
    assert np.allclose(session.camera_gains(spec, 2), [0.8, 1.0, 1.4], atol=1e-15)  # s 0.2
    assert np.allclose(session.camera_gains(spec, 10), [0.5, 1.0, 2.0], atol=1e-15)
    assert session.camera_gains(_spec(), 3) is None


def test_gains_scale_round_and_clip_each_channel():
    image = np.array([[[100, 200, 3]]], np.uint8)
    out = session._apply_gains(image, np.array([1.4, 2.0, 0.5]))
    assert out.tolist() == [[[140, 255, 2]]]  # 1.5 rounds to the even 2


def test_a_frame_with_gains_is_the_frame_without_times_the_gains(tmp_path):
    """No noise: each pixel of frame k is rint(gain x the same pixel without gains)."""
    plain = with_image_size(_spec(), 64, 48)
    gained = with_image_size(_spec(camera={"gains": [[0.0, 0.5, 0.8, 1.1],
                                                     [1.0, 0.5, 0.8, 1.1]]}), 64, 48)
    a = open_dataset(generate(plain, tmp_path / "a"))
    b = open_dataset(generate(gained, tmp_path / "b"))
    fa, fb = next(a.frames()), next(b.frames())
    expect = np.clip(np.rint(fa.image.astype(np.float32) * np.float32([0.5, 0.8, 1.1])), 0, 255)
    assert np.array_equal(fb.image, expect.astype(np.uint8))


def test_a_printed_backing_and_a_painted_wall():
    spec = _spec(target={"kind": "book", "backing": {"size_m": [0.17, 0.24], "depth_m": 0.05,
                                                     "texture": "text", "texture_px": 128}},
                 clutter={"support_texture": "plain", "support_color": [0.9, 0.8, 0.7],
                          "support_depth_m": 0.2})
    scene, _ = build_world(spec)
    backing, wall = scene.get("backing"), scene.get("support")
    assert backing.surface.texture.shape == (128, 91, 3) and backing.uv.shape == (24, 2)
    assert wall.surface.texture is None and wall.surface.color == pytest.approx((0.9, 0.8, 0.7))
    # the same spec's geometry for the servo twin draws no texture, and its contour is the
    # same as the rendered scene's
    assert np.array_equal(target_geometry(spec).contour_obj, build_world(spec)[1].contour_obj)
