"""Textureless targets (issue 10): flat-coloured targets, discs and backings in the
synthesizer; the tracker's noise-corner floor and its constrained matching step; the
scorer's rule for a disc, whose images do not say which point of its rim is which."""

import json

import cv2
import numpy as np
import pytest

from vsreplay.errors import SpecError
from vsreplay.geometry.homography import apply_homography, hartley_normalizer
from vsreplay.replay import metrics, robust
from vsreplay.replay.colour import chroma_spread, colour_match, edges_match, inside_colour
from vsreplay.replay.shape_tracker import (
    NOISE_MIN_EIG_P999,
    ShapeTracker,
    noise_sigma,
)
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.spec import parse_spec
from vsreplay.synth.world import build_world, target_geometry


def _spec(target, **extra):
    data = {"name": "t", "target": target,
            "trajectory": {"kind": "geodesic",
                           "initial": {"t_m": [0.0, 0.0, -0.5], "thetau_deg": [0, 0, 0]},
                           "desired": {"t_m": [0.0, 0.0, -0.4], "thetau_deg": [0, 0, 0]}},
            **extra}
    return parse_spec(data, "test")


# --------------------------------------------------------------------------- synthesizer


def test_a_disc_target_is_a_circle_and_says_it_is_rotation_symmetric():
    g = target_geometry(_spec({"kind": "ellipse", "semi_axes_m": [0.04, 0.04]}))
    r = np.linalg.norm(g.contour_obj[:, :2], axis=1)
    # samples on the chords of a 1024-gon inscribed in the circle: within
    # R (1 - cos(pi / 1024)) = 1.9e-7 m of it
    assert r.max() == pytest.approx(0.04, abs=1e-12)
    assert r.min() > 0.04 * np.cos(np.pi / 1024) - 1e-12
    assert g.symmetry == "rotation"
    assert np.all(g.contour_obj[:, 2] == 0.0)


def test_an_ellipse_is_not_symmetric_and_turns_with_its_rotation():
    g = target_geometry(_spec({"kind": "ellipse", "semi_axes_m": [0.06, 0.03],
                               "rotation_deg": 90.0}))
    assert g.symmetry is None
    # the long axis (0.06 m) now lies along the object's y
    assert np.ptp(g.contour_obj[:, 1]) == pytest.approx(0.12, abs=1e-6)
    assert np.ptp(g.contour_obj[:, 0]) == pytest.approx(0.06, abs=1e-6)


def test_a_flat_colour_replaces_the_texture_and_a_backing_sits_behind():
    spec = _spec({"kind": "ellipse", "semi_axes_m": [0.04, 0.04], "color": [0.7, 0.7, 0.7],
                  "backing": {"size_m": [0.2, 0.15], "depth_m": 0.05,
                              "color": [0.05, 0.05, 0.05]}},
                 clutter={"support_depth_m": 0.1})
    scene, _ = build_world(spec)
    target = scene.get("target")
    assert target.surface.texture is None and target.surface.color == (0.7, 0.7, 0.7)
    backing = scene.get("backing")
    assert backing.role == "support"  # behind the target: never counted as an occluder
    z = backing.world_vertices()[:, 2]
    assert z.min() == pytest.approx(0.0003, abs=1e-12)  # the default gap
    assert z.max() == pytest.approx(0.0503, abs=1e-12)
    assert backing.surface.color == (0.05, 0.05, 0.05)
    textured, _ = build_world(_spec({"kind": "ellipse", "semi_axes_m": [0.04, 0.04]}))
    assert textured.get("target").surface.texture.ndim == 3


def test_a_support_in_front_of_the_backing_is_refused():
    spec = _spec({"kind": "polygon", "vertices_m": [[0, 0], [0.1, 0], [0, 0.1]],
                  "backing": {"size_m": [0.2, 0.2], "depth_m": 0.05}},
                 clutter={"support_depth_m": 0.02})
    with pytest.raises(SpecError, match=r"support_depth_m = 0.02: the support must lie "
                                        r"behind the target and its backing \(z > 0.0503 m\)"):
        build_world(spec)


def test_a_textureless_catalogue_scenario_renders_a_flat_target(tmp_path):
    from vsreplay.dataset import open_dataset
    from vsreplay.synth.generate import generate, with_image_size

    spec, path = load_scenario("disc-on-box", ["frames=2"])
    ds = open_dataset(generate(with_image_size(spec, 160, 120), tmp_path / "d",
                               base_dir=path.parent))
    assert ds.manifest["target"]["symmetry"] == "rotation"
    gray = cv2.cvtColor(next(ds.frames()).image, cv2.COLOR_RGB2GRAY).astype(np.float64)
    uv, _ = ds.contours()
    mask = np.zeros(gray.shape, np.uint8)
    cv2.fillPoly(mask, [np.round(uv[0]).astype(np.int32)], 255)
    inside = gray[cv2.erode(mask, np.ones((7, 7), np.uint8)) > 0]
    # one flat colour: what varies inside is the sensor noise (1.5 gray levels) and smooth
    # shading; a textured disc varies by tens of levels
    assert inside.std() < 4.0
    ring = cv2.dilate(mask, np.ones((9, 9), np.uint8)) - cv2.dilate(mask, np.ones((5, 5),
                                                                                np.uint8))
    assert inside.mean() - gray[ring > 0].mean() > 80.0  # a white disc on a dark box face


def test_the_manifest_symmetry_is_checked(tmp_path):
    from vsreplay.dataset import open_dataset
    from vsreplay.errors import DatasetError
    from vsreplay.synth.generate import generate, with_image_size

    spec, path = load_scenario("disc-on-box", ["frames=1"])
    out = generate(with_image_size(spec, 64, 48), tmp_path / "d", base_dir=path.parent)
    m = json.loads((out / "manifest.json").read_text())
    m["target"]["symmetry"] = "mirror"
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=r"target\.symmetry.*'rotation'.*'mirror'"):
        open_dataset(out)


# --------------------------------------------------------------------------- the tracker


def test_noise_sigma_reads_the_noise_not_the_edges():
    rng = np.random.default_rng(3)
    img = np.full((200, 200), 60.0)
    img[:, 100:] = 200.0  # a strong edge through the middle
    cv2.circle(img, (50, 50), 30, 120.0, -1)
    noisy = np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
    # uint8 rounding adds 1/12 level^2 of variance: sqrt(4 + 0.083) = 2.02
    assert noise_sigma(noisy) == pytest.approx(2.02, rel=0.05)


def test_noise_corner_constant_is_the_999th_percentile_of_noise():
    rng = np.random.default_rng(5)
    img = np.clip(128 + rng.normal(0, 2.0, (400, 400)), 0, 255).astype(np.uint8)
    e = cv2.cornerMinEigenVal(img, 3, 3)
    assert np.percentile(e, 99.9) == pytest.approx(NOISE_MIN_EIG_P999 * 4.0, rel=0.15)


def _disc_image(rng, textured):
    img = np.full((240, 320), 30.0)
    cv2.ellipse(img, (160, 120), (70, 50), 0, 0, 360, 190.0, -1, cv2.LINE_AA)
    if textured:
        for _ in range(40):
            p = rng.integers([110, 80], [210, 160])
            cv2.circle(img, (int(p[0]), int(p[1])), int(rng.integers(2, 6)),
                       float(rng.uniform(60, 250)), -1)
    return np.clip(img + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8)


def _ellipse(n=256):
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([160 + 70 * np.cos(phi), 120 + 50 * np.sin(phi)])


def test_a_plain_disc_gets_no_interior_points_a_textured_one_does():
    rng = np.random.default_rng(7)
    plain, textured = ShapeTracker(), ShapeTracker()
    plain.init(_disc_image(rng, False), _ellipse())
    textured.init(_disc_image(rng, True), _ellipse())
    assert len(plain.pt_cur) == 0  # sensor noise makes corner responses, not texture
    assert len(textured.pt_cur) >= 20


def _system(points, normals, keep=None):
    T = hartley_normalizer(points)
    ps = apply_homography(T, points)
    Hn = np.eye(3)
    rows = robust.homography_rows(Hn, ps, normals)
    if keep is not None:
        rows = rows[keep]
    return rows.T @ rows, robust.displacement_metric(Hn, ps), rows


def test_a_conic_constrains_five_directions_of_the_homography():
    phi = np.linspace(0, 2 * np.pi, 128, endpoint=False)
    pts = np.column_stack([320 + 60 * np.cos(phi), 240 + 40 * np.sin(phi)])
    n = np.column_stack([np.cos(phi) / 60, np.sin(phi) / 40])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    A, M, rows = _system(pts, n)
    rng = np.random.default_rng(0)
    b = rows.T @ rng.normal(0, 0.3, len(rows))
    step, k, _ = robust.constrained_step(A, b, M, 0.3, 0.5)
    assert k == 5  # the 3 homographies that map a conic onto itself are left alone
    # the step lies in the span the rows see: it does not move any sample along the curve
    # more than the least-squares fit on the constrained part asks
    full = np.linalg.lstsq(rows, rng.normal(0, 0.3, len(rows)), rcond=None)[0]
    assert np.linalg.norm(step) < 10 * np.linalg.norm(full)


def _square(n_side=32):
    t = (np.arange(n_side) + 0.5) / n_side
    sides = [(np.column_stack([100 + 100 * t, np.full(n_side, 100.0)]), (0.0, -1.0)),
             (np.column_stack([np.full(n_side, 200.0), 100 + 100 * t]), (1.0, 0.0)),
             (np.column_stack([200 - 100 * t, np.full(n_side, 200.0)]), (0.0, 1.0)),
             (np.column_stack([np.full(n_side, 100.0), 200 - 100 * t]), (-1.0, 0.0))]
    pts = np.vstack([p for p, _ in sides])
    normals = np.vstack([np.tile(nv, (n_side, 1)) for _, nv in sides])
    return pts, normals


def test_a_square_with_a_side_hidden_leaves_its_corners_free_along_the_sides():
    pts, normals = _square()
    A, M, rows = _system(pts, normals)
    rng = np.random.default_rng(1)
    r = rng.normal(0, 0.3, len(rows)) * 0.01
    step, k, _ = robust.constrained_step(A, rows.T @ r, M, 0.3, 0.5)
    assert k == 8
    # all constrained: the truncated step is the least-squares step
    np.testing.assert_allclose(step, np.linalg.lstsq(rows, r, rcond=None)[0], rtol=1e-8,
                               atol=1e-12)
    hidden = np.arange(len(pts)) >= 96  # the left side has no edge rows
    A3, _, rows3 = _system(pts, normals, ~hidden)
    step3, k3, _ = robust.constrained_step(A3, rows3.T @ r[~hidden], M, 0.3, 0.5)
    assert k3 == 6  # three lines fix six of the eight parameters
    # the step has nothing along the two free directions (the generalised eigenvectors
    # by hand, through M's Cholesky factor, M-orthonormal, as the reference)
    Li = np.linalg.inv(np.linalg.cholesky(M))
    lam, U = np.linalg.eigh(Li @ A3 @ Li.T)
    free = (Li.T @ U)[:, lam <= (0.3 / 0.5) ** 2]
    assert free.shape[1] == 2
    assert np.abs(free.T @ M @ step3).max() < 1e-9 * np.sqrt(step3 @ M @ step3)


def test_the_constrained_count_scales_with_the_noise_it_is_told():
    pts, normals = _square()
    A, M, _rows = _system(pts, normals)
    b = np.zeros(8)
    # at a noise of 10 px the weakest directions cannot be pinned to 0.5 px any more
    _, k_quiet, _ = robust.constrained_step(A, b, M, 0.3, 0.5)
    _, k_loud, _ = robust.constrained_step(A, b, M, 10.0, 0.5)
    lam = np.linalg.eigvalsh(np.linalg.inv(np.linalg.cholesky(M)) @ A
                             @ np.linalg.inv(np.linalg.cholesky(M)).T)
    assert k_quiet == 8 and k_loud == int(np.sum(lam > (10.0 / 0.5) ** 2)) < 8


# --------------------------------------------------------------------------- the scorer


def test_the_alignment_error_of_a_disc_is_its_distance_to_the_curve():
    phi = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    truth = np.column_stack([100 + 50 * np.cos(phi), 100 + 50 * np.sin(phi)])
    turned = np.roll(truth, 30, axis=0)  # the same disc, its rim turned by 30 deg
    flags = np.zeros(360, np.uint8)
    # 2 R sin(15 deg) = 25.88 px a sample as the same points; 0 as a curve
    assert metrics.alignment_error(turned, truth, flags) == pytest.approx(
        100 * np.sin(np.deg2rad(15)), rel=1e-9)
    assert metrics.alignment_error(turned, truth, flags, symmetric=True) < 1e-9
    bigger = 100 + 1.02 * (turned - 100)  # 1 px out all round
    assert metrics.alignment_error(bigger, truth, flags, symmetric=True) == pytest.approx(
        1.0, abs=1e-3)
    assert metrics.alignment_error(None, truth, flags, symmetric=True) == np.inf
    # a quarter of the rim hidden; the tracked samples whose true twins are visible have
    # slid 30 deg, some of them onto the hidden arc, where they still lie on the rim
    hidden = flags.copy()
    hidden[:90] = 1
    assert metrics.alignment_error(turned, truth, hidden, symmetric=True) < 1e-9
    # the visible curve alone would put those ~30 samples up to 25 px off
    assert metrics.contour_to_curve_error(turned[hidden == 0], truth, hidden) > 1.0


def _gap_change(contour, initial):
    def gaps(p):
        g = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
        return g / g.sum()
    return float(np.max(np.abs(np.log(gaps(contour) / gaps(initial)))))


def test_a_plain_disc_on_a_box_is_tracked_without_sliding(tmp_path):
    """The hard case of the issue, short: no failure, the three unseen directions held,
    the samples keep their spacing along the rim."""
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.evaluation import frame_table
    from vsreplay.replay.runner import run_tracker
    from vsreplay.synth.generate import generate, with_image_size

    spec, path = load_scenario("disc-on-box", ["frames=40"])
    ds = open_dataset(generate(with_image_size(spec, 320, 240), tmp_path / "d",
                               base_dir=path.parent))
    rows, contours = run_tracker(ShapeTracker, ds)
    df = frame_table(ds, rows, contours)
    tracked = df[df["event"] == "track"]
    assert not df["failure"].any()
    assert (tracked["constrained"] == 5).all()
    assert tracked["contour_error_px"].max() < 0.3
    change = max(_gap_change(contours[k][::8], contours[0][::8]) for k in tracked["frame"])
    # perspective alone changes the gaps of 128 samples around the rim by up to ~30 %
    # here; a contour that slides bunches them by factors (the issue: 1 to 146 deg)
    assert change < np.log(1.6)


def _square_fields(pts):
    """Displacement fields (2K, 2) that move only the left side's samples along x:
    uniformly, and in proportion to y (the two directions a hidden left side leaves)."""
    left = np.isclose(pts[:, 0], 100.0)
    k = len(pts)
    f = np.zeros((2 * k, 2))
    f[:k, 0] = left
    f[:k, 1] = left * (pts[:, 1] - 150.0) / 50.0
    return f


def test_the_similarity_completion_moves_a_hidden_side_with_the_rest():
    pts, _ = _square()
    # the true motion since the last frame: a similarity (turn 2 deg, scale 1.03, shift)
    a, s = np.deg2rad(2.0), 1.03
    R = s * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    truth = (pts - 150.0) @ R.T + 150.0 + [4.0, -2.5]
    fields = _square_fields(pts)
    c_true = np.array([3.0, -1.5])
    # where the constrained step put the samples: the left side off by the free fields
    moved = truth - (fields @ c_true).reshape(2, -1).T
    coef = robust.similarity_completion(moved, pts, fields)
    np.testing.assert_allclose(coef, c_true, atol=1e-9)  # px
    # a free direction that is itself a similarity (a disc turning) is not touched
    turn = np.concatenate([-(pts[:, 1] - 150.0), pts[:, 0] - 150.0])[:, None]
    rng = np.random.default_rng(3)
    assert abs(robust.similarity_completion(moved + rng.normal(0, 0.5, moved.shape), pts,
                                            turn)[0]) < 1e-9


def test_the_free_directions_returned_are_the_unconstrained_eigenvectors():
    pts, normals = _square()
    hidden = np.arange(len(pts)) >= 96
    A3, M, _ = _system(pts, normals, ~hidden)
    _, k3, free = robust.constrained_step(A3, np.zeros(8), M, 0.3, 0.5)
    assert free.shape == (8, 8 - k3) == (8, 2)
    np.testing.assert_allclose(free.T @ M @ free, np.eye(2), atol=1e-9)  # M-orthonormal
    # the edge rows barely see them: their std is beyond 0.5 px of RMS displacement
    assert np.all(np.diag(free.T @ A3 @ free) <= (0.3 / 0.5) ** 2)


def _occluded_card_frames(n, rng):
    """A plain grey square card (side 120 px) on a bright background, with a dark card
    lying over its left side and moving with it; the pair turns, scales and shifts
    smoothly. Returns (images, true corner quadrilaterals (n, 4, 2) px)."""
    images, quads = [], []
    base = np.array([[-60.0, -60.0], [60.0, -60.0], [60.0, 60.0], [-60.0, 60.0]])
    cover = np.array([[-110.0, -90.0], [-45.0, -90.0], [-45.0, 90.0], [-110.0, 90.0]])
    for k in range(n):
        a = np.deg2rad(6.0 * np.sin(0.07 * k))
        s = 1.0 + 0.15 * np.sin(0.05 * k)
        R = s * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        t = np.array([200.0 + 40.0 * np.sin(0.04 * k), 150.0 + 15.0 * np.sin(0.06 * k)])
        img = np.full((300, 400), 200.0)
        quad = base @ R.T + t
        cv2.fillPoly(img, [np.round(quad * 16).astype(np.int32)], 110.0, cv2.LINE_AA, 4)
        cv2.fillPoly(img, [np.round((cover @ R.T + t) * 16).astype(np.int32)], 35.0,
                     cv2.LINE_AA, 4)
        images.append(np.clip(img + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8))
        quads.append(quad)
    return images, np.array(quads)


def _quad_samples(quad, n_side=32):
    t = (np.arange(n_side) / n_side)[:, None]
    return np.vstack([quad[i] + t * (quad[(i + 1) % 4] - quad[i]) for i in range(4)])


def test_a_plain_card_with_a_hidden_side_keeps_its_shape():
    """Issue 10, item 2: a polygon with one side hidden keeps its shape. The left side is
    under the dark card for the whole run; the tracked top and bottom samples must stay
    where they belong (no sliding as the card turns, scales and moves)."""
    rng = np.random.default_rng(11)
    images, quads = _occluded_card_frames(60, rng)
    tracker = ShapeTracker()
    tracker.init(images[0], _quad_samples(quads[0]))
    worst = 0.0
    for k in range(1, len(images)):
        step = tracker.track(images[k])
        assert step.status == "tracking"
        assert step.constrained == 6  # the left side's two directions are free
        truth = _quad_samples(quads[k])
        visible = truth[:, 0] > quads[k][:, 0].min() + 20  # right of the dark card's edge
        worst = max(worst, float(np.mean(np.linalg.norm(
            step.contour_px[visible] - truth[visible], axis=1))))
    # held at the filter's prediction instead (no similarity completion), the hidden side
    # lagged, drifted and then locked onto the dark card's edge: 5.5 px
    assert worst < 1.6  # px


def test_points_on_a_shadow_do_not_carry_a_plain_card_off_in_a_jerk(tmp_path):
    """card-plain-shadows at 640x480: the only corners on the plain card are on the rod
    shadow's stair-stepped edges; in the camera's jerks (9-10 px in a frame) they slide
    along the shadow. Without the edge-support recheck of their motion (phase
    correlation of the surroundings tried too, the better-supported kept) the seed
    tracker failed 5 times in these 120 frames."""
    from vsreplay.dataset import open_dataset
    from vsreplay.replay.evaluation import frame_table
    from vsreplay.replay.runner import run_tracker
    from vsreplay.synth.generate import generate, with_image_size

    spec, path = load_scenario("card-plain-shadows")
    ds = open_dataset(generate(with_image_size(spec, 640, 480), tmp_path / "d",
                               base_dir=path.parent))
    rows, contours = run_tracker(ShapeTracker, ds)
    df = frame_table(ds, rows, contours)
    assert not df["failure"].any()
    assert df["alignment_error_px"].max() < 3.0  # px


# ------------------------------------------------------------- the colour of a plain target


def test_a_colour_matches_under_another_light_and_not_another_surface():
    ref = np.array([100.0, 150.0, 50.0])
    colours = np.array([
        [50.0, 75.0, 25.0],      # half the light: brightness ratio (153 / 303) 0.505
        [40.0, 60.0, 20.0],      # the same chromaticity, ratio 123 / 303 = 0.406 < 0.45
        [150.0, 100.0, 50.0],    # another hue: chromaticity L1 distance 100 / 303 = 0.33
        [220.0, 330.0, 110.0],   # 2.2 times the light: ratio 663 / 303 = 2.188
        [230.0, 345.0, 115.0],   # ratio 693 / 303 = 2.287 > 2.2
        [108.0, 150.0, 45.0],    # chromaticity off by (8 + 0 + 5) / 306 ~ 0.05 < 0.08
        [116.0, 150.0, 40.0],    # off by (16 + 10) / 309 ~ 0.093 > 0.08 (mostly)
    ])
    ok = colour_match(colours, ref, 0.08, 0.45, 2.2)
    assert ok.tolist() == [True, False, False, True, False, True, False]


def test_the_colour_inside_a_curve_is_read_bilinearly_at_its_depths():
    # on a ramp linear in x and y, bilinear reading is exact: 10 + x + y in the first
    # channel, 20 and 40 more in the others
    y, x = np.mgrid[0:100, 0:100]
    img = ((10 + x + y)[..., None] + np.array([0, 20, 40])).astype(np.uint8)
    points = np.array([[60.3, 40.6], [70.5, 30.25]])
    normals = np.array([[1.0, 0.0], [0.0, -1.0]])  # outward: inside is -x, then +y
    got = inside_colour(img, points, normals, (2.0, 4.0))
    # x 58.3 and 56.3 at y 40.6: 108.9 and 106.9; y 32.25 and 34.25 at x 70.5: 112.75
    # and 114.75
    np.testing.assert_allclose(got, [[107.9, 127.9, 147.9], [113.75, 133.75, 153.75]],
                               atol=1e-9)


def test_the_compiled_edge_colour_check_is_the_two_step_one():
    rng = np.random.default_rng(8)
    img = rng.integers(0, 256, (90, 120, 3), dtype=np.uint8)
    pts = rng.uniform(5, 85, (64, 2))
    normals = rng.normal(size=(64, 2))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offset = rng.normal(0, 2, 64)
    offset[::7] = np.nan  # read at the point itself
    at = pts + np.nan_to_num(offset)[:, None] * normals
    base = inside_colour(img, at, normals, (2.0, 3.0, 4.0))
    ref = base * rng.uniform(0.3, 2.5, (64, 1)) + rng.normal(0, 8, (64, 3))
    got = edges_match(img, pts, normals, offset, (2.0, 3.0, 4.0), ref, 0.08, 0.45, 2.2)
    want = colour_match(base, ref, 0.08, 0.45, 2.2)
    assert 0.2 < want.mean() < 0.9  # both outcomes occur
    np.testing.assert_array_equal(got, want)


def test_the_chroma_spread_is_zero_for_one_shaded_colour_and_large_for_two():
    contour = np.array([[20.0, 20.0], [180.0, 20.0], [180.0, 140.0], [20.0, 140.0]])
    shade = np.linspace(0.4, 1.0, 200)[None, :, None]  # a light falling off left to right
    one = np.broadcast_to(np.array([200.0, 120.0, 80.0]) * shade, (160, 200, 3))
    assert chroma_spread(np.round(one).astype(np.uint8), contour, 6) < 0.01
    two = np.array(one)
    two[:, 100:] = [80.0, 120.0, 200.0]  # the right half another hue
    # chromaticities (0.5, 0.3, 0.2) and (0.2, 0.3, 0.5): L1 distance 0.6 between them
    assert chroma_spread(np.round(two).astype(np.uint8), contour, 6) > 0.5


_CARD_RGB = (155.0, 172.0, 195.0)   # the plain card (card-plain-occlusion's colours)
_BACK_RGB = (160.0, 190.0, 210.0)   # the background
_DARK_RGB = (38.0, 56.0, 49.0)      # an occluder's ground
_TEXT_RGB = (102.0, 102.0, 98.0)    # the occluder's print


def _card_image(rng, occluder=False, shadow=False, corners_inside=False):
    """A 240x320 RGB image: the plain card (x 100-200, y 60-160) on the background;
    ``occluder``: a dark card over x < 130 with a light stripe of print at x 110-115;
    ``shadow``: the card's right quarter at 0.6 of the light; ``corners_inside``: a
    checkerboard printed on the card."""
    img = np.empty((240, 320, 3))
    img[:] = _BACK_RGB
    img[60:160, 100:200] = _CARD_RGB
    if corners_inside:
        for i in range(4):
            for j in range(4):
                if (i + j) % 2:
                    img[80 + 15 * i:95 + 15 * i, 120 + 15 * j:135 + 15 * j] = (40, 40, 160)
    if shadow:
        img[60:160, 175:200] *= 0.6
    if occluder:
        img[:, :130] = _DARK_RGB
        img[:, 110:116] = _TEXT_RGB
    img = cv2.GaussianBlur(img, (0, 0), 0.8) + rng.normal(0, 1.0, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _card_contour():
    return _quad_samples(np.array([[100.0, 60.0], [200.0, 60.0], [200.0, 160.0],
                                   [100.0, 160.0]]) - 0.5)


def test_a_target_of_one_colour_without_corners_is_plain_and_no_other_is():
    rng = np.random.default_rng(3)
    plain = ShapeTracker()
    plain.init(_card_image(rng), _card_contour())
    assert plain._plain
    grey = ShapeTracker()  # no colour, no colour model
    grey.init(cv2.cvtColor(_card_image(rng), cv2.COLOR_RGB2GRAY), _card_contour())
    assert not grey._plain
    textured = ShapeTracker()  # printed: corners inside, and two colours
    textured.init(_card_image(rng, corners_inside=True), _card_contour())
    assert len(textured.pt_cur) >= 8 and not textured._plain


def test_an_edge_with_the_occluders_colour_inside_is_not_the_plain_cards():
    """The issue's failure on card-plain-occlusion: the print on the occluder gave the
    hidden side edges. Inside an edge at the stripe (x 110 or 116, 3 px in) lies print or
    the occluder's ground: refused; the visible right side, lit or in shadow, is kept."""
    rng = np.random.default_rng(5)
    tracker = ShapeTracker()
    tracker.init(_card_image(rng), _card_contour())
    for image in (_card_image(rng, occluder=True), _card_image(rng, occluder=True,
                                                              shadow=True)):
        tracker._gray(image)
        pts = tracker.template
        normals = tracker._normals(pts)
        left = (pts[:, 0] < 100) & (np.abs(pts[:, 1] - 110) < 40)
        right = (pts[:, 0] > 199) & (np.abs(pts[:, 1] - 110) < 40)
        assert left.sum() == right.sum() >= 20
        for edge_x in (109.5, 115.5):  # the stripe's two edges
            offset = np.where(left, 99.5 - edge_x, 0.0)  # normals (-1, 0) there
            ok = tracker._colour_ok(pts, normals, offset)
            assert not ok[left].any()
            assert ok[right].all()
        # corners: on the print refused; on the shadow's edge, inside the card, kept
        assert tracker._colour_around(np.array([[112.0, 100.0], [174.5, 100.0]])).tolist() \
            == [False, True]


def _drifting_balance_frames(n, rng):
    """The plain card on the background, moving 1 px right and 1 px down every other
    frame, while the camera's white balance drifts: red gain 1 -> 1.3, blue 1 -> 0.75
    (the card's chromaticity moves 0.18 in L1, 0.004 a frame). Returns (images, true
    corner quadrilaterals (n, 4, 2) px: the card fills whole pixels, so its edges lie
    half a pixel beyond the centres of its outer pixels)."""
    images, quads = [], []
    for k in range(n):
        x0, y0 = 100 + k, 60 + k // 2
        img = np.empty((240, 320, 3))
        img[:] = _BACK_RGB
        img[y0:y0 + 100, x0:x0 + 100] = _CARD_RGB
        img *= [1.0 + 0.3 * k / (n - 1), 1.0, 1.0 - 0.25 * k / (n - 1)]
        img = cv2.GaussianBlur(img, (0, 0), 0.8) + rng.normal(0, 1.0, img.shape)
        images.append(np.clip(np.round(img), 0, 255).astype(np.uint8))
        quads.append(np.array([[x0, y0], [x0 + 100, y0], [x0 + 100, y0 + 100],
                               [x0, y0 + 100]], dtype=np.float64) - 0.5)
    return images, np.array(quads)


@pytest.mark.parametrize("adapt", [True, False])
def test_a_plain_card_is_followed_through_a_white_balance_drift(adapt):
    """A real camera's white balance and exposure drift; the colour model follows the
    gains of the edges that match (an occluder's never do). Without that it refuses the
    card's own edges once its colour has moved past the tolerance, and loses it."""
    from vsreplay.replay.shape_tracker import ShapeTrackerConfig

    images, quads = _drifting_balance_frames(50, np.random.default_rng(12))
    tracker = ShapeTracker(ShapeTrackerConfig(colour_adapt=adapt))
    tracker.init(images[0], _quad_samples(quads[0]))
    assert tracker._plain
    lost, worst = 0, 0.0
    for k in range(1, len(images)):
        step = tracker.track(images[k])
        lost += step.status == "lost"
        worst = max(worst, float(np.mean(np.linalg.norm(
            step.contour_px - _quad_samples(quads[k]), axis=1))))
    if adapt:
        assert lost == 0 and worst < 0.15  # px
        # red gain 1.3, blue 0.75 at the end: the estimate within 3 %
        np.testing.assert_allclose(tracker._gain, [1.3, 1.0, 0.75], rtol=0.03)
    else:
        assert lost > 0


def test_the_compiled_generalised_eigh_is_scipys():
    import scipy.linalg

    rng = np.random.default_rng(4)
    X, Y = rng.normal(size=(8, 8)), rng.normal(size=(12, 8))
    A, M = X @ X.T, Y.T @ Y  # symmetric; symmetric positive definite
    lam, V = robust.generalised_eigh(A, M)
    lam_ref, V_ref = scipy.linalg.eigh(A, M)
    np.testing.assert_allclose(lam, lam_ref, rtol=1e-10)
    np.testing.assert_allclose(V.T @ M @ V, np.eye(8), atol=1e-10)
    np.testing.assert_allclose(np.abs(V), np.abs(V_ref), atol=1e-8)  # up to sign


@pytest.mark.parametrize(("field", "value", "message"), [
    ("plain_detect_every", 0, "plain_detect_every: expected an integer >= 1, got 0"),
    ("plain_detect_every", 2.5, "plain_detect_every: expected an integer >= 1, got 2.5"),
    ("colour_depths_px", (), "colour_depths_px: expected positive px, got ()"),
    ("colour_depths_px", (2.0, -1.0), "colour_depths_px: expected positive px"),
    ("colour_ratio_min", 1.2, "ratios min < 1 < max, got 0.08, 1.2, 2.2"),
    ("colour_chroma_tol", 0.0, "a tolerance > 0"),
])
def test_the_colour_models_settings_are_checked(field, value, message):
    from vsreplay.replay.shape_tracker import ShapeTrackerConfig

    with pytest.raises(ValueError) as err:
        ShapeTrackerConfig(**{field: value})
    assert message in str(err.value)


def test_a_grey_frame_after_a_colour_start_is_tracked_without_the_colour_model():
    rng = np.random.default_rng(6)
    tracker = ShapeTracker()
    tracker.init(_card_image(rng), _card_contour())
    assert tracker._plain
    step = tracker.track(cv2.cvtColor(_card_image(rng), cv2.COLOR_RGB2GRAY))
    assert step.status == "tracking"
    # the same card, not moved: the contour stays on it
    assert np.mean(np.linalg.norm(step.contour_px - _card_contour(), axis=1)) < 0.2  # px
