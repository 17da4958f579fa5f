"""Initial contours as users give them: polygon vertices, points on an outline, B-spline
control points; resampled evenly in arc length; the tracker's own samples likewise."""

import numpy as np
import pandas as pd
import pytest
from helpers import make_dataset

from vsreplay.cli import main
from vsreplay.dataset import ImageFolder
from vsreplay.errors import InputError
from vsreplay.geometry.polygon import resample_closed, self_intersections
from vsreplay.replay.bspline import ClosedBSpline
from vsreplay.replay.initcontour import read_init_contour
from vsreplay.replay.runfolder import read_run
from vsreplay.replay.scoring import score_images


def _write(path, pts, header=None):
    text = (f"# kind: {header}\n" if header else "") + "".join(f"{u} {v}\n" for u, v in pts)
    path.write_text(text)
    return path


def test_resampling_a_square_puts_points_evenly_on_its_sides():
    sq = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    out = resample_closed(sq, 8)
    np.testing.assert_array_equal(out, [[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4],
                                        [0, 4], [0, 2]])
    d = np.linalg.norm(np.diff(np.vstack([out, out[:1]]), axis=0), axis=1)
    np.testing.assert_allclose(d, 2.0, atol=1e-12)


def test_self_intersections_of_simple_and_crossed_outlines():
    assert self_intersections(np.array([[0, 0], [4, 0], [4, 4], [0, 4.0]])) == []
    assert self_intersections(np.array([[0, 0], [4, 4], [4, 0], [0, 4.0]])) == [(0, 2)]
    a = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    assert self_intersections(np.column_stack([np.cos(a), np.sin(a)])) == []


def test_a_four_corner_file_is_a_quadrilateral(tmp_path):
    corners = [(100.0, 80.0), (220.0, 90.0), (210.0, 190.0), (95.0, 170.0)]
    out = read_init_contour(_write(tmp_path / "c.txt", corners), samples=200)
    assert out.shape == (200, 2)
    # every sample on one of the four sides (distance to the polygon ~0), evenly spaced
    c = np.array(corners)
    def cross2(u, w):
        return u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]

    dist = np.min([np.abs(cross2(b - a, out - a)) / np.linalg.norm(b - a)
                   for a, b in zip(c, np.roll(c, -1, axis=0), strict=True)], axis=0)
    assert dist.max() < 1e-9
    step = np.linalg.norm(np.diff(np.vstack([out, out[:1]]), axis=0), axis=1)
    perimeter = np.sum(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1))
    # chords across a corner are shorter than the arc step; the others equal it
    assert np.median(step) == pytest.approx(perimeter / 200, rel=1e-9)
    assert len(np.unique(out.round(6), axis=0)) == 200  # no repeated vertices


def test_points_on_an_ellipse_give_the_ellipse(tmp_path):
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pts = np.column_stack([200 + 60 * np.cos(a), 150 + 40 * np.sin(a)])
    out = read_init_contour(_write(tmp_path / "e.txt", pts))  # 24 points: "points"
    # distance of each sample to the true ellipse, by the implicit form's first order
    x, y = (out[:, 0] - 200) / 60, (out[:, 1] - 150) / 40
    f = x ** 2 + y ** 2 - 1
    grad = 2 * np.hypot(x / 60, y / 40)
    assert np.max(np.abs(f / grad)) < 0.02  # px: periodic cubic interpolation of 24 points
    poly = read_init_contour(_write(tmp_path / "p.txt", pts, "polygon"))
    x, y = (poly[:, 0] - 200) / 60, (poly[:, 1] - 150) / 40
    assert np.max(np.abs((x ** 2 + y ** 2 - 1) / (2 * np.hypot(x / 60, y / 40)))) > 0.2


def test_bspline_control_points_are_the_curve_they_control(tmp_path):
    ctrl = np.array([[100, 100], [200, 90], [260, 160], [200, 230], [110, 210], [80, 150.0]])
    out = read_init_contour(_write(tmp_path / "b.txt", ctrl), kind="bspline", samples=64)
    dense = ClosedBSpline(6, 4096).B @ ctrl
    d = np.min(np.linalg.norm(out[:, None] - dense[None], axis=2), axis=1)
    assert d.max() < 0.05  # px: the resampled points lie on the B-spline


@pytest.mark.parametrize("pts, kind, message", [
    ([(0, 0), (40, 40), (40, 0), (0, 40)], None, "crosses itself (sides 1-2 and 3-4)"),
    ([(5, 5), (5, 5), (30, 5), (5, 5)], None, "at least 3 distinct contour points"),
    ([(5, 5), (30, 5), (30, 30)], "bspline", "at least 4 distinct contour points (bspline)"),
    ([(5, 5), (30, 5), (30, 30), (5, 30)], "spline", "contour kind 'spline'"),
])
def test_bad_initial_contours(tmp_path, pts, kind, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_init_contour(_write(tmp_path / "x.txt", pts), kind=kind)


def test_a_crossed_contour_on_the_cli_is_exit_2(tmp_path, capsys):
    frames = tmp_path / "rec" / "frames"
    frames.mkdir(parents=True)
    import cv2

    for k in range(2):
        cv2.imwrite(str(frames / f"{k:06d}.png"), np.full((100, 120), 90, np.uint8))
    init = _write(tmp_path / "bow.txt", [(10, 10), (60, 60), (60, 10), (10, 60)])
    assert main(["score", "--images", str(tmp_path / "rec"), "--init", str(init),
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "crosses itself" in err
    assert not (tmp_path / "o").exists()


def test_a_sparse_four_vertex_contour_tracks_as_well_as_the_dense_true_one(tmp_path):
    ds = make_dataset(tmp_path, "book-clean", ["frames=30", "camera.width=320",
                                               "camera.height=240", "camera.fx=300.0",
                                               "camera.fy=300.0"])
    truth = pd.read_parquet(ds / "truth.parquet")
    corners = np.stack([truth[[f"corner{i}_u", f"corner{i}_v"]].to_numpy()
                        for i in range(4)], axis=1)  # (T, 4, 2)
    gt = tmp_path / "corners.txt"
    np.savetxt(gt, corners.reshape(len(truth), 8))
    folder = ImageFolder(ds, corners=gt)
    sparse = read_init_contour(_write(tmp_path / "c4.txt", corners[0]), size=folder.size)
    dense = np.load(ds / "contours" / "uv.npy")[0]
    errs = {}
    for name, contour in (("sparse", sparse), ("dense", dense)):
        score_images(folder, contour, "seed", tmp_path / name)
        run, _ = read_run(tmp_path / name)
        errs[name] = run["summary"]["corner_rms_mean_px"]["value"]
    # measured: both about 0.1 px at 320x240; the sparse start within 0.1 px of the dense
    assert errs["dense"] < 0.5 and errs["sparse"] < 0.5, errs
    assert abs(errs["sparse"] - errs["dense"]) < 0.1, errs
