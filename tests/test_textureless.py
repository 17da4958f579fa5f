"""Textureless targets (issue 10): flat-coloured targets, discs and backings in the
synthesizer; the tracker's noise-corner floor and its constrained matching step; the
scorer's rule for a disc, whose images do not say which point of its rim is which."""

import json

import cv2
import numpy as np
import pytest

from vsreplay.errors import SpecError
from vsreplay.geometry.homography import apply_homography
from vsreplay.replay import metrics, robust
from vsreplay.replay.shape_tracker import (
    NOISE_MIN_EIG_P999,
    ShapeTracker,
    _normalizer,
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
    T = _normalizer(points)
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
    from vsreplay.replay.runner import run_tracker
    from vsreplay.replay.scoring import frame_table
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
    from vsreplay.replay.runner import run_tracker
    from vsreplay.replay.scoring import frame_table
    from vsreplay.synth.generate import generate, with_image_size

    spec, path = load_scenario("card-plain-shadows")
    ds = open_dataset(generate(with_image_size(spec, 640, 480), tmp_path / "d",
                               base_dir=path.parent))
    rows, contours = run_tracker(ShapeTracker, ds)
    df = frame_table(ds, rows, contours)
    assert not df["failure"].any()
    assert df["alignment_error_px"].max() < 3.0  # px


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
