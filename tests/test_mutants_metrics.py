"""Mutation tests of the tracking metrics (vsreplay/replay/metrics.py) and the evaluation
half of vsreplay/replay/scoring.py: each value against a hand-derived one, in px
(docs/mutation-testing.md)."""

from types import SimpleNamespace

import numpy as np
import pytest

from vsreplay.replay import metrics

# --------------------------------------------------------------------------- alignment_error

# a 10 px square, 8 true samples counter-clockwise (corners and mid-sides), px
SQUARE8 = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0], [10.0, 5.0], [10.0, 10.0],
                    [5.0, 10.0], [0.0, 10.0], [0.0, 5.0]])
FLAGS8 = np.array([0, 0, 0, 1, 2, 0, 0, 0], np.uint8)  # samples 3 and 4 hidden
# a disc-like tracked contour: its visible samples slid along the rim, hidden ones wild
SLID8 = np.array([
    [2.0, -1.0],    # 1 px below the bottom side
    [7.0, 0.0],     # on the bottom side
    [11.0, 7.0],    # 1 px right of the side (10, 5)-(10, 10), whose true samples are hidden
    [50.0, 50.0],   # hidden: not counted
    [-40.0, 3.0],   # hidden: not counted
    [5.0, 12.0],    # 2 px above the top side
    [0.0, 10.0],    # on a corner
    [-0.5, 4.0],    # 0.5 px left of the left side
])


def test_symmetric_alignment_is_to_the_whole_true_curve():
    # visible samples 0, 1, 2, 5, 6, 7 at 1, 0, 1, 2, 0, 0.5 px from the square's outline
    # (the side behind the occluder included): mean 4.5 / 6 px
    e = metrics.alignment_error(SLID8, SQUARE8, FLAGS8, symmetric=True)
    assert e == pytest.approx(0.75, abs=1e-12)  # px
    # the same samples without the rim's symmetry: to the true samples of the same index,
    # sqrt(5), 2, sqrt(50), 2, 0, sqrt(1.25) px
    plain = (np.sqrt(5.0) + 2.0 + np.sqrt(50.0) + 2.0 + 0.0 + np.sqrt(1.25)) / 6
    assert metrics.alignment_error(SLID8, SQUARE8, FLAGS8) == pytest.approx(plain, abs=1e-12)
    assert metrics.alignment_error(SLID8, SQUARE8, FLAGS8, False) == pytest.approx(
        plain, abs=1e-12)


def test_symmetric_alignment_of_a_rim_turned_by_any_angle_is_zero():
    # a circle of radius 20 px sampled at 64 points, tracked turned by 0.3 sample: every
    # tracked sample lies on the true circle, within the chord's sagitta
    # r (1 - cos(pi / 64)) = 0.0241 px of its polyline; hidden samples 100 px off
    t = 2 * np.pi * np.arange(64) / 64
    circle = np.column_stack([100 + 20 * np.cos(t), 80 + 20 * np.sin(t)])
    turned = np.column_stack([100 + 20 * np.cos(t + 0.3 * 2 * np.pi / 64),
                              80 + 20 * np.sin(t + 0.3 * 2 * np.pi / 64)])
    flags = np.zeros(64, np.uint8)
    flags[10:30] = 1
    turned[10:30] += 100.0
    e = metrics.alignment_error(turned, circle, flags, symmetric=True)
    # the distance of a point at angle φ within a chord of half-angle π/64 from the chord:
    # r cos(φ - φ_mid) - r cos(π/64), with φ - φ_mid = -0.2 sample = -0.4 π/64 here
    d = 20 * (np.cos(0.4 * np.pi / 64) - np.cos(np.pi / 64))
    assert e == pytest.approx(d, abs=1e-9)  # px
    assert d < 0.025
    # sample to sample the turn is a chord of 0.3 sample: 2 r sin(0.3 π / 64) px each
    assert metrics.alignment_error(turned, circle, flags) == pytest.approx(
        2 * 20 * np.sin(0.3 * np.pi / 64), abs=1e-9)


def test_symmetric_alignment_without_a_usable_contour_is_inf():
    two = np.ones(8, np.uint8)
    two[[0, 5]] = 0
    assert metrics.alignment_error(SLID8, SQUARE8, two, symmetric=True) == pytest.approx(
        (1.0 + 2.0) / 2, abs=1e-12)  # px: two visible samples are enough
    one = np.ones(8, np.uint8)
    one[5] = 0
    assert metrics.alignment_error(SLID8, SQUARE8, one, symmetric=True) == np.inf
    assert metrics.alignment_error(None, SQUARE8, FLAGS8, symmetric=True) == np.inf
    assert metrics.alignment_error(SLID8[:7], SQUARE8, FLAGS8, symmetric=True) == np.inf
    bad = SLID8.copy()
    bad[3, 0] = np.nan  # even in a hidden sample
    assert metrics.alignment_error(bad, SQUARE8, FLAGS8, symmetric=True) == np.inf


def test_alignment_is_computed_in_float64():
    # a contour (or a truth) given in extended precision is rounded to float64 first:
    # 2^-58 px off a square whose coordinates are 8 to 16 px is no offset at all in float64
    # (its spacing there is 1.8e-15 px); where numpy's long double is wider than float64
    # (x86-64: 64-bit mantissa, spacing 8.7e-19 px) it would leave 4.9e-18 px
    truth = np.array([[8.0, 8.0], [16.0, 8.0], [16.0, 16.0], [8.0, 16.0]])
    wide = truth.astype(np.longdouble) + np.longdouble(2.0) ** -58
    flags = np.zeros(4, np.uint8)
    assert metrics.alignment_error(wide, truth, flags) == 0.0  # px
    assert metrics.alignment_error(truth, wide, flags) == 0.0  # px


# --------------------------------------------------------------------------- frame_table


def _fake_dataset(symmetry):
    """What frame_table reads of a dataset: three frames of SQUARE8 with FLAGS8 (frame 0
    all visible), a non-planar target (no features), rotation-symmetric or not."""
    import pandas as pd

    uv = np.stack([SQUARE8] * 3)
    flags = np.stack([np.zeros(8, np.uint8), FLAGS8, FLAGS8])
    target = {"planar": False, **({"symmetry": symmetry} if symmetry else {})}
    return SimpleNamespace(truth=lambda: pd.DataFrame({"occluded_fraction": [0.0, 0.25, 0.25],
                                                       "inview_fraction": [1.0, 1.0, 1.0]}),
                           contours=lambda: (uv, flags), reference_contour=lambda: uv[0],
                           manifest={"target": target}, camera=None)


def test_frame_table_of_a_rotation_symmetric_target():
    """A disc's samples slide along its rim: its contour and alignment errors are to the
    whole true curve, hidden parts included (0.75 px by hand, as above); without the
    symmetry, the contour error is to the visible segments only and the alignment error
    sample to sample."""
    from vsreplay.replay.evaluation import frame_table

    rows = [{"frame": 0, "event": "init", "failure": False},
            {"frame": 1, "event": "track", "failure": False},
            {"frame": 2, "event": "skip", "failure": False}]
    contours = np.stack([SQUARE8, SLID8, np.full((8, 2), np.nan)])
    disc = frame_table(_fake_dataset("rotation"), rows, contours)
    assert disc.loc[1, "contour_error_px"] == pytest.approx(0.75, abs=1e-12)  # px
    assert disc.loc[1, "alignment_error_px"] == pytest.approx(0.75, abs=1e-12)
    assert (disc.loc[0, "contour_error_px"], disc.loc[0, "alignment_error_px"]) == (0.0, 0.0)
    assert np.isnan(disc.loc[2, "contour_error_px"]) and bool(disc.loc[1, "scored"])
    plain = frame_table(_fake_dataset(None), rows, contours)
    # visible segments: (0,0)-(5,0)-(10,0) and (5,10)-(0,10)-(0,5)-(0,0); sample 2 at
    # (11, 7) is nearest to their end (5, 10): sqrt(36 + 9) px
    assert plain.loc[1, "contour_error_px"] == pytest.approx(
        (1.0 + 0.0 + np.sqrt(45.0) + 2.0 + 0.0 + 0.5) / 6, abs=1e-12)
    assert plain.loc[1, "alignment_error_px"] == pytest.approx(
        (np.sqrt(5.0) + 2.0 + np.sqrt(50.0) + 2.0 + 0.0 + np.sqrt(1.25)) / 6, abs=1e-12)
