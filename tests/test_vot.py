"""VOT interop: the toolkit's pixel convention, regions, `export vot` against the truth, and
its results files scored by `score --external` (a round trip to 1e-9 px)."""

import json

import numpy as np
import pandas as pd
import pytest
from helpers import make_dataset
from test_path_safety import snapshot

from vsreplay.cli import main
from vsreplay.dataset import open_dataset, vot
from vsreplay.errors import InputError
from vsreplay.reports.vot_export import read_vot_groundtruth

SMALL = ["camera.width=320", "camera.height=240", "camera.fx=300.0", "camera.fy=300.0"]


@pytest.fixture(scope="module")
def card(tmp_path_factory):
    """card-plain-occlusion, 60 frames at 320x240: the occluder passes over the card."""
    return make_dataset(tmp_path_factory.mktemp("card"), "card-plain-occlusion",
                        ["frames=60", *SMALL])


@pytest.fixture(scope="module")
def exported(small_book, card, tmp_path_factory):
    out = tmp_path_factory.mktemp("vot") / "vot"
    assert main(["export", "vot", str(small_book), str(card), str(out)]) == 0
    return out


def test_polygon_vertices_need_no_shift_and_rectangles_cover_their_pixels():
    pts = np.array([[10.25, 20.0], [30.0, 25.5], [12.0, 22.0]])
    np.testing.assert_array_equal(vot.from_vot_px(vot.to_vot_px(pts)), pts)
    np.testing.assert_array_equal(vot.to_vot_px(pts), pts)  # pixel centres at integers
    # a rectangle x,y,w,h covers pixels x..x+w-1: its corners are those pixels' centres
    np.testing.assert_array_equal(vot.rectangle_corners(10, 20, 21, 6),
                                  [[10, 20], [30, 20], [30, 25], [10, 25]])
    assert vot.bounding_rectangle(np.array([[10.0, 20.0], [30.0, 25.0], [12.0, 22.0]])) == \
        (10.0, 20.0, 21.0, 6.0)


@pytest.mark.parametrize("line, message", [
    ("m0,0,2,2,1,3", "a mask region"),
    ("1,2,3", "found 3 numbers"),
    ("3", "special code 3: expected 0 (skipped), 1 (initialisation) or 2 (failure)"),
    ("1,2,x,4", "expected numbers separated by commas"),
    ("1,2,inf,4", "expected finite numbers"),
])
def test_bad_regions_are_named_by_file_and_line(line, message):
    with pytest.raises(InputError, match=r"f.txt:7: .*" + message.replace("(", r"\(")
                       .replace(")", r"\)")):
        vot.parse_region(line, "f.txt:7")


def test_the_exported_polygons_are_the_truth(small_book, card, exported):
    assert (exported / "list.txt").read_text().split() == [small_book.name, card.name]
    # the book (a quadrilateral): its four corners
    book = open_dataset(small_book)
    truth = book.truth()
    corners = truth[[f"corner{i}_{c}" for i in range(4) for c in "uv"]].to_numpy()
    np.testing.assert_allclose(read_vot_groundtruth(exported / small_book.name),
                               corners.reshape(-1, 4, 2), atol=1e-9, rtol=0)  # px
    ds = open_dataset(card)
    np.testing.assert_allclose(read_vot_groundtruth(exported / card.name).reshape(-1, 8),
                               ds.truth()[[f"corner{i}_{c}" for i in range(4) for c in "uv"]]
                               .to_numpy(), atol=1e-9, rtol=0)
    frames = sorted(p.name for p in (exported / card.name / "color").iterdir())
    assert frames[0] == "00000001.png" and len(frames) == ds.n_frames
    assert (exported / card.name / "color" / "00000060.png").read_bytes() == \
        ds.frame_path(59).read_bytes()
    meta = vot.parse_sequence_file(exported / card.name / "sequence")
    assert meta == {"channels.color": "color/%08d.png", "format": "default", "fps": "25",
                    "name": card.name, "width": "320", "height": "240", "length": "60"}


def test_the_tags_are_the_truths_flags(card, exported):
    truth = open_dataset(card).truth()
    occ = [int(x) for x in (exported / card.name / "occlusion.tag").read_text().split()]
    out = [int(x) for x in (exported / card.name / "out_of_view.tag").read_text().split()]
    assert occ == list((truth["occluded_fraction"] > 0).astype(int))
    assert out == list((truth["inview_fraction"] < 1).astype(int))
    assert 0 < sum(occ) < len(occ)  # the occluder comes and goes


def _results_from_groundtruth(seq, path, codes=None):
    """A VOT results file of the groundtruth itself (frame 0: code 1), with ``codes``
    {frame: code} replacing some lines."""
    lines = (seq / "groundtruth.txt").read_text().splitlines()
    lines[0] = "1"
    for k, code in (codes or {}).items():
        lines[k] = str(code)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_vot_results_file_of_the_truth_scores_zero_error(card, exported, tmp_path):
    res = _results_from_groundtruth(exported / card.name, tmp_path / "card_001.txt")
    assert main(["score", str(card), "--external", str(res), "--name", "vot",
                 "--out", str(tmp_path / "runs")]) == 0
    run = json.loads((tmp_path / "runs" / card.name / "vot" / "run.json").read_text())
    s = {k: v["value"] for k, v in run["summary"].items()}
    assert s["failures"] == 0 and s["frames"] == 60
    assert s["corner_rms_mean_px"] < 1e-9 and s["contour_error_mean_px"] < 1e-9  # px
    assert s["time_median_ms"] is None  # played back: no time of its own
    assert run["tracker"]["config"]["format"] == "vot"


def test_the_vot_codes_are_skips_initialisations_and_failures(card, exported, tmp_path):
    codes = {10: 2, 11: 0, 12: 0, 13: 0, 14: 1}
    res = _results_from_groundtruth(exported / card.name, tmp_path / "card_001.txt", codes)
    assert main(["score", str(card), "--external", str(res), "--name", "vot",
                 "--out", str(tmp_path / "runs")]) == 0
    df = pd.read_parquet(tmp_path / "runs" / card.name / "vot" / "frames.parquet")
    assert list(df["event"][9:16]) == ["track", "track", "skip", "skip", "skip", "init",
                                       "track"]
    assert list(df["failure"][9:16]) == [False, True, False, False, False, False, False]
    run = json.loads((tmp_path / "runs" / card.name / "vot" / "run.json").read_text())
    assert run["summary"]["failures"]["value"] == 1
    assert run["summary"]["scored_frames"]["value"] == 60 - 1 - 5  # init, 4 codes, failure


def test_a_vot_rectangle_file_and_a_dense_polygon(small_book, tmp_path):
    ds = open_dataset(small_book)
    uv, _ = ds.contours()
    lo, hi = uv.min(axis=1), uv.max(axis=1)
    rects = ["1"] + [",".join(repr(float(x)) for x in (a[0], a[1], b[0] - a[0] + 1,
                                                         b[1] - a[1] + 1))
                     for a, b in zip(lo[1:], hi[1:], strict=True)]
    (tmp_path / "rect.txt").write_text("\n".join(rects) + "\n")
    dense = ["1"] + [",".join(repr(float(x)) for x in c.ravel()) for c in uv[1:]]
    (tmp_path / "dense.txt").write_text("\n".join(dense) + "\n")
    for name in ("rect", "dense"):
        assert main(["score", str(small_book), "--external", str(tmp_path / f"{name}.txt"),
                     "--name", name, "--out", str(tmp_path / "runs")]) == 0
    contours = np.load(tmp_path / "runs" / small_book.name / "dense" / "contours.npy")
    np.testing.assert_allclose(contours[1:], uv[1:], atol=1e-9, rtol=0)  # sample for sample


def test_export_vot_refuses_a_dataset_that_does_not_validate(book_copy, tmp_path, capsys):
    frame = book_copy / "frames" / "000002.png"
    frame.write_bytes(frame.read_bytes()[:-10])
    before = snapshot(tmp_path)
    assert main(["export", "vot", str(book_copy), str(tmp_path / "vot")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "000002.png" in err
    assert snapshot(tmp_path) == before  # nothing written


def test_export_vot_replaces_only_its_own_output(small_book, tmp_path, capsys):
    out = tmp_path / "vot"
    assert main(["export", "vot", str(small_book), str(out)]) == 0
    assert main(["export", "vot", str(small_book), str(out)]) == 2
    assert "already exists; use --force" in capsys.readouterr().err
    assert main(["export", "vot", str(small_book), str(out), "--force"]) == 0
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("precious")
    assert main(["export", "vot", str(small_book), str(mine), "--force"]) == 2
    assert "not a VOT dataset folder" in capsys.readouterr().err
    assert (mine / "notes.txt").read_text() == "precious"
