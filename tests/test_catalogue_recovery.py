"""Issue 10: after an occluder has left, the seed tracker must not stay on its edge for
more than 5 frames (measured from the truth: the frames from the end of each occlusion
episode until the contour error is back under 2 px)."""

import numpy as np
import pytest

from vsreplay.dataset import open_dataset
from vsreplay.replay import metrics
from vsreplay.replay.evaluation import frame_table
from vsreplay.replay.runner import run_tracker
from vsreplay.replay.shape_tracker import ShapeTracker
from vsreplay.synth.generate import generate, with_image_size
from vsreplay.synth.scenarios import load_scenario


def test_recovery_frames_counts_from_the_occluders_exit():
    occluded = [0, 0.3, 0.4, 0.01, 0, 0, 0, 0.5, 0, 0]
    errors = [0.1, 5, 6, 4.0, 3.0, 1.0, 0.5, 9, 0.4, 0.3]
    # first episode ends at frame 3 (0.01 <= 0.02): 3, 4 above 2 px, back at frame 5
    assert metrics.recovery_frames(occluded, errors, occluded_above=0.02) == [2, 0]


@pytest.fixture(scope="module", params=["occlusion-sweep", "card-plain-occlusion"])
def tracked(request, tmp_path_factory):
    """(scenario name, the seed tracker's frame table on it at 320x240)."""
    spec, path = load_scenario(request.param)
    ds = open_dataset(generate(with_image_size(spec, 320, 240),
                               tmp_path_factory.mktemp("d") / "d", base_dir=path.parent))
    rows, contours = run_tracker(ShapeTracker, ds)
    return request.param, frame_table(ds, rows, contours)


def test_the_seed_tracker_leaves_an_occluders_edge_within_5_frames(tracked):
    # the case: occlusion-sweep at 320x240 kept its left edge on the occluder's
    # edge long after the occluder had gone (8 px corner RMS)
    _, df = tracked
    occluded = df["occluded_fraction"].to_numpy()
    assert occluded.max() > 0.3  # there is an occlusion to leave
    error = np.where(df["event"] == "track", df["alignment_error_px"], np.nan)
    spells = metrics.recovery_frames(occluded, error, occluded_above=0.02)
    assert spells and max(spells) <= 5  # frames


def test_the_seed_tracker_keeps_both_targets_under_the_occluder(tracked):
    """No failure, and on the plain card a mean contour error within 0.3 px of its
    textured twin's (0.247 px at this size). Before the plain card's colour model
    (edges and corners with the occluder's colour inside refused; the hidden side kept
    at the shape it had when last seen whole) it failed once here, error 0.475 px."""
    name, df = tracked
    assert not df["failure"].any()
    error = df.loc[df["scored"], "contour_error_px"].mean()
    assert error < {"occlusion-sweep": 0.4, "card-plain-occlusion": 0.3}[name]  # px
