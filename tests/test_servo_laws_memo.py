"""A law's features and interaction matrix share the work done on one measurement (the
moments of the outline, the 2½-D decomposition), and give what they gave without it."""

from dataclasses import replace

import numpy as np
import pytest

from vsreplay.features import features_2half_d, interaction_matrix_2half_d
from vsreplay.geometry import se3
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.servo import laws, measure, twin
from vsreplay.servo.scene import ServoScene

CAM = PinholeCamera(600.0, 600.0, 320.0, 240.0, 640, 480)
DESIRED = se3.invert(se3.pose_from_thetau([0.01, -0.02, 0.45], [0.0, 0.0, 0.0]))


def _scene():
    t = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)
    outline = np.column_stack([0.09 * np.cos(t), 0.06 * np.sin(t) + 0.01 * np.cos(3 * t),
                               np.zeros_like(t)])
    return ServoScene("card", CAM, None, None, outline, DESIRED)


def _count(monkeypatch, module, name):
    calls = []
    real = getattr(module, name)

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)
    monkeypatch.setattr(module, name, counted)
    return calls


@pytest.mark.parametrize("name, work", [("hybrid", "normalized_features"),
                                        ("2half-d", "features_2half_d")])
def test_features_and_interaction_of_one_measurement_share_the_work(monkeypatch, name, work):
    scene, law = _scene(), laws.get_law(name)
    ctrl = twin.Controller(scene, law, twin.ServoConfig())
    meas = measure.truth(scene, se3.exp([0.02, 0.01, -0.05, 0.05, -0.04, 0.1]) @ DESIRED)
    calls = _count(monkeypatch, laws, work)
    s = law.features(meas, ctrl.ctx)
    L1 = law.interaction(meas, s, ctrl.ctx)
    assert len(calls) == 1  # computed once for both
    again = replace(meas)  # an equal measurement, another object: computed anew
    np.testing.assert_array_equal(law.features(again, ctrl.ctx), s)
    np.testing.assert_array_equal(law.interaction(again, s, ctrl.ctx), L1)
    assert len(calls) == 2


def test_the_2half_d_interaction_is_that_of_its_own_features():
    scene, law = _scene(), laws.get_law("2half-d")
    ctrl = twin.Controller(scene, law, twin.ServoConfig())
    c = ctrl.ctx.constants
    for xi in ([0.02, 0.01, -0.05, 0.05, -0.04, 0.1], [-0.03, 0.02, 0.04, -0.1, 0.02, -0.3]):
        meas = measure.truth(scene, se3.exp(xi) @ DESIRED)
        ref = features_2half_d(meas.G, CAM, c["reference_px"], c["reference_depth"],
                               c["reference_points_px"])
        s = law.features(meas, ctrl.ctx)
        np.testing.assert_array_equal(s, ref.s)
        np.testing.assert_array_equal(law.interaction(meas, s, ctrl.ctx),
                                      interaction_matrix_2half_d(ref))
