"""The compiled cell search of the appearance test (:mod:`vsreplay.replay.integrity_kernel`)
against its reference ``integrity._shift`` on the seed tracker's own frames and
homographies, against shifts known exactly on synthetic pages (gain and offset changed,
half occluded, partly or wholly out of view), and its pieces against what they reproduce
(OpenCV's Lucas-Kanade and ``cv2.pyrDown``, ``integrity._normalised`` and
``integrity._cell_ncc``)."""

import cv2
import numpy as np
import pytest

from vsreplay.dataset import open_dataset
from vsreplay.geometry.homography import apply_homography
from vsreplay.replay import integrity
from vsreplay.replay import integrity_kernel as ik
from vsreplay.replay.shape_tracker import seed_tracker
from vsreplay.synth.generate import generate, with_image_size
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.spec import parse_spec

MIN_NCC = 0.7

# ----------------------------------------------------------------------------- tracker runs

# (scenario, tracker options): the carton turning, the appearance test only reporting (the
# contour slides onto the silhouette and stays there: shifts of several px), and a book
# under drifting exposure and white balance (the gain normalisation at work)
RUNS = (("box-turn", {"integrity_relocate": False}), ("book-lighting-drift", {}))
FRAMES = 24


def _render(name, root, frames=FRAMES, size=(320, 240)):
    spec, path = load_scenario(name)
    spec = with_image_size(spec, *size)
    spec = parse_spec({**spec.resolved(), "frames": frames}, spec.name)
    return open_dataset(generate(spec, root / name, base_dir=path.parent))


def _integrity_calls(ds, **options):
    """Run the seed tracker over ``ds``; the template and every ``(gray, H)`` its
    appearance test was asked about (the tracker's own calls, recorded)."""
    uv, _ = ds.contours()
    tracker = seed_tracker(ds.fps, **options)
    calls = []
    check = tracker._integrity

    def recording(gray, nis, dof):
        calls.append((gray.copy(), tracker.H.copy()))
        return check(gray, nis, dof)

    tracker._integrity = recording
    for frame in ds.frames():
        if frame.index == 0:
            tracker.init(frame.image, uv[0])
        else:
            tracker.track(frame.image)
    return tracker._appearance, calls


@pytest.fixture(scope="module", params=RUNS, ids=[name for name, _ in RUNS])
def run(request, tmp_path_factory):
    name, options = request.param
    tmpl, calls = _integrity_calls(_render(name, tmp_path_factory.mktemp(name)), **options)
    assert tmpl is not None and len(calls) >= FRAMES - 5
    return name, tmpl, calls


def test_on_the_trackers_frames_the_kernel_is_the_reference(run):
    """At every homography the tracker asked about: ``found`` the same for at least 95 % of
    the cells (measured: 100 % of 253 and 460), the shifts of the cells both found within
    0.05 reference px (measured: at most 2e-4 px; OpenCV's float32 sums can stop a level
    an iteration apart), the scale the same to 1e-12 (measured: 2e-16). Not vacuous: on
    the carton, whose contour slides when the test only reports, cells are found more
    than 2 px from where the tracker puts them (measured: up to 4.6 px)."""
    name, tmpl, calls = run
    ctmpl = ik.prepare(tmpl)
    agree = total = 0
    worst = 0.0
    moved = []
    for gray, H in calls:
        s_ref, f_ref, scale_ref = integrity._shift(tmpl, gray, H, MIN_NCC)
        s, f, scale = ik.shift(ctmpl, tmpl, gray, H, MIN_NCC)
        assert s.shape == s_ref.shape and s.dtype == np.float64 and f.dtype == np.bool_
        assert scale == pytest.approx(scale_ref, abs=1e-12)
        agree += int(np.sum(f == f_ref))
        total += len(f)
        both = f & f_ref
        if both.any():
            worst = max(worst, float(np.max(np.abs(s - s_ref)[both])))
            moved.append(np.max(np.hypot(*s_ref[both].T)))
    assert total >= 200
    assert agree >= 0.95 * total, agree / total
    assert worst <= 0.05, worst
    if name == "box-turn":
        assert max(moved) > 2.0


# ----------------------------------------------------------------------------- synthetic


def _page(rng, w=640, h=480):
    """A printed page: smooth random blotches (noise blurred by 2 px, spread 40 levels)."""
    noise = cv2.GaussianBlur(rng.normal(0.0, 1.0, (h, w)).astype(np.float32), (0, 0), 2.0)
    return np.clip(128.0 + 40.0 * noise / noise.std(), 0, 255).astype(np.uint8)


def _outline(corners, n=128):
    t = np.linspace(0, 4, n, endpoint=False)
    i = np.floor(t).astype(int)
    f = (t - i)[:, None]
    return (1 - f) * corners[i] + f * corners[(i + 1) % 4]


def _square(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


# a small page (reference scale 0.8: no halving) and a large one (0.36: the image is
# halved by cv2.pyrDown before the warp)
PAGES = {"small": _square(220.0, 140.0, 420.0, 340.0),
         "large": _square(100.0, 60.0, 540.0, 420.0)}
TRUE_SHIFT = np.array([1.5, 3.0])  # reference px
# a perspective change of the page: its left side 4 px right, its right side 10 px
OFFSETS = np.array([[4.0, 2.0], [10.0, 5.0], [10.0, 1.0], [4.0, -2.0]])


@pytest.fixture(scope="module", params=sorted(PAGES))
def page(request):
    corners = PAGES[request.param]
    img = _page(np.random.default_rng(7))
    tmpl = integrity.appearance_template(img, _outline(corners), 1.0)
    H = cv2.getPerspectiveTransform(corners.astype(np.float32),
                                    (corners + OFFSETS).astype(np.float32))
    # the frame: the page through H, its reference image moved by TRUE_SHIFT (the warp
    # back by H then finds every cell TRUE_SHIFT from its place)
    S = np.array([[1.0, 0.0, TRUE_SHIFT[0]], [0.0, 1.0, TRUE_SHIFT[1]], [0.0, 0.0, 1.0]])
    G = H @ tmpl.T_inv @ S @ tmpl.T
    frame = cv2.warpPerspective(img, G, img.shape[::-1], flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REPLICATE)
    return request.param, tmpl, ik.prepare(tmpl), H, frame


def _cells_in_image(tmpl, H, shift=TRUE_SHIFT, reach=10.0):
    """Image px (K, 4, 2) of the corners of each cell's square of ``reach`` reference px
    about its shifted centre."""
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * reach
    at = tmpl.centres[:, None, :] + shift + corners[None]
    return apply_homography(H @ tmpl.T_inv, at.reshape(-1, 2)).reshape(-1, 4, 2)


def test_a_known_shift_is_found(page):
    """Every found cell's shift is the page's true shift (1.5, 3.0) within 0.05 reference
    px (measured: at most 0.031 px; the rest is the resampling of the frame and of the
    reference), and at least 90 % of the cells are found; ``integrity._shift`` agrees."""
    name, tmpl, ctmpl, H, frame = page
    s, f, scale = ik.shift(ctmpl, tmpl, frame, H, MIN_NCC)
    assert scale == pytest.approx(tmpl.scale, rel=0.02)
    assert (scale <= 0.5) == (name == "large")
    assert f.mean() >= 0.9
    assert np.max(np.abs(s[f] - TRUE_SHIFT)) <= 0.05
    _, f_ref, _ = integrity._shift(tmpl, frame, H, MIN_NCC)
    assert np.array_equal(f, f_ref)


def test_gain_and_offset_change_nothing(page):
    """The frame at gain 0.6 and offset +30 levels: the same cells found, the same shift
    within 0.05 reference px (measured: at most 0.034 px)."""
    _, tmpl, ctmpl, H, frame = page
    lit = np.clip(frame.astype(np.float32) * 0.6 + 30.0, 0, 255).astype(np.uint8)
    s, f, _ = ik.shift(ctmpl, tmpl, lit, H, MIN_NCC)
    assert f.mean() >= 0.9
    assert np.max(np.abs(s[f] - TRUE_SHIFT)) <= 0.05


def test_an_occluded_half_is_not_found(page):
    """A plain grey occluder over the image's right half: no cell whose square (10
    reference px about its shifted centre) lies in it is found (its NCC against a flat
    patch is -1); those wholly left of it are found (90 %), within 1 reference px of the
    true shift (measured: 0.35 px; the grey half enters the gain's estimate, so that the
    visible half's contrast no longer matches the template's, and Lucas-Kanade has no
    gain term); ``integrity._shift`` agrees."""
    _, tmpl, ctmpl, H, frame = page
    occluded = frame.copy()
    occluded[:, 320:] = 90
    s, f, _ = ik.shift(ctmpl, tmpl, occluded, H, MIN_NCC)
    x = _cells_in_image(tmpl, H)[..., 0]
    hidden, seen = x.min(axis=1) > 320.0, x.max(axis=1) < 320.0
    assert hidden.sum() >= 10 and seen.sum() >= 10
    assert not f[hidden].any()
    assert f[seen].mean() >= 0.9
    assert np.max(np.abs(s[f & seen] - TRUE_SHIFT)) <= 1.0
    _, f_ref, _ = integrity._shift(tmpl, occluded, H, MIN_NCC)
    assert np.array_equal(f, f_ref)


def test_cells_out_of_the_image_are_not_found(page):
    """The page moved 250 px right, partly out of the image: no cell whose centre is
    beyond the image's edge is found; some inside are; ``integrity._shift`` agrees."""
    _, tmpl, ctmpl, H, frame = page
    move = np.array([[1.0, 0.0, 250.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    moved = cv2.warpPerspective(frame, move, frame.shape[::-1], flags=cv2.INTER_LINEAR)
    _, f, _ = ik.shift(ctmpl, tmpl, moved, move @ H, MIN_NCC)
    centre = apply_homography(move @ H @ tmpl.T_inv, tmpl.centres + TRUE_SHIFT)
    outside = centre[:, 0] > frame.shape[1] - 1
    assert outside.sum() >= 3 and (~outside).sum() >= 3
    assert not f[outside].any() and f[~outside].any()
    _, f_ref, _ = integrity._shift(tmpl, moved, move @ H, MIN_NCC)
    assert np.array_equal(f, f_ref)


@pytest.mark.parametrize("how", ["far", "singular", "nan"])
def test_degenerate_homographies_find_nothing_without_error(page, how):
    """All cells out of the image (5000 px away), a singular homography (zero: the
    reference raises there, LinAlgError) and a nan one: nothing found, the shapes kept."""
    _, tmpl, ctmpl, H, frame = page
    if how == "far":
        H = np.array([[1.0, 0.0, 5000.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) @ H
    else:
        H = np.zeros((3, 3)) if how == "singular" else np.full((3, 3), np.nan)
    s, f, _ = ik.shift(ctmpl, tmpl, frame, H, MIN_NCC)
    assert s.shape == (len(tmpl.centres), 2) and f.shape == (len(tmpl.centres),)
    assert not f.any()
    if how == "far":
        _, f_ref, _ = integrity._shift(tmpl, frame, H, MIN_NCC)
        assert not f_ref.any()


# ----------------------------------------------------------------------------- the pieces


def test_lucas_kanade_is_opencvs():
    """Random textures (20 to 200 px a side: one pyramid level or two; a quarter plain),
    shifted by up to 12 px, windows centred anywhere up to 5 px beyond the image: the
    status is OpenCV's for every window (some 0: plain, or out of the padding), the
    positions of those tracked within 0.01 px (measured: at most 0.006 px; OpenCV sums
    in float32, the kernel exactly)."""
    rng = np.random.default_rng(5)
    agree = total = not_tracked = 0
    worst = 0.0
    levels = set()
    for _ in range(30):
        h, w = (int(v) for v in rng.integers(20, 200, 2))
        big = _page(rng, w + 60, h + 60)
        big[:, :30 + w // 4] = 128  # a plain band: windows there fail the eigenvalue rule
        ref = big[30:30 + h, 30:30 + w].copy()
        dx, dy = rng.uniform(-12, 12, 2)
        move = np.float32([[1, 0, dx + 30], [0, 1, dy + 30]])
        cur = cv2.warpAffine(big, move, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        centres = np.stack([rng.uniform(-5, w + 5, 40), rng.uniform(-5, h + 5, 40)],
                           axis=1).astype(np.float32)
        tmpl = integrity.AppearanceTemplate(np.eye(3), np.eye(3), ref.astype(np.float32),
                                            ref, centres, np.zeros((4, 2)), 1.0,
                                            np.ones_like(ref))
        ctmpl = ik.prepare(tmpl)
        levels.add(ctmpl.levels)
        p1, st, _ = cv2.calcOpticalFlowPyrLK(
            ref, cur, centres.reshape(-1, 1, 2), None, winSize=(ik.WIN, ik.WIN),
            maxLevel=ik.MAX_LEVEL,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, ik.MAX_ITER, ik.EPS_PX))
        q1, qs = ik._lucas_kanade(cur, ctmpl.windows, ctmpl.hessian, ctmpl.usable, centres)
        st = st.ravel()
        not_tracked += int(np.sum(st == 0))
        agree += int(np.sum(st == qs))
        total += len(st)
        ok = (st == 1) & (qs == 1)
        if ok.any():
            worst = max(worst, float(np.max(np.abs(p1.reshape(-1, 2) - q1)[ok])))
    assert levels == {1, 2}
    assert agree == total and 0 < not_tracked < total / 2
    assert worst <= 0.01, worst


@pytest.mark.parametrize("shape", [(177, 150), (89, 75), (33, 34), (5, 7), (2, 3), (1, 1),
                                   (64, 1)])
def test_pyr_down_is_cv2s_to_the_bit(shape):
    img = np.random.default_rng(sum(shape)).integers(0, 256, shape).astype(np.uint8)
    assert np.array_equal(ik.pyr_down(img), cv2.pyrDown(img))


def test_normalisation_and_ncc_are_the_references_to_the_bit(page):
    """The gain tables applied are ``integrity._normalised``'s two images, and the NCC of
    cells at arbitrary positions is ``integrity._cell_ncc``'s, bit for bit."""
    _, tmpl, ctmpl, H, frame = page
    h, w = tmpl.ref.shape
    to_image = H @ tmpl.T_inv
    M = np.linalg.inv(to_image)
    cur = integrity._to_reference(frame, M, (w, h), integrity._local_scale(
        M, to_image, 0.5 * w, 0.5 * h))
    ref_u8, ref_n = integrity._normalised(cur, tmpl.mask)
    cur8 = cur.astype(np.uint8)
    lut_u8, lut_n = ik._gain_tables(cur8, ctmpl.mask01)
    assert np.array_equal(ik._apply_table(cur8, lut_u8), ref_u8)
    assert np.array_equal(lut_n[cur8], ref_n)
    rng = np.random.default_rng(1)
    for _ in range(5):
        c1 = (tmpl.centres + rng.uniform(-12, 12, tmpl.centres.shape)).astype(np.float32)
        assert np.array_equal(ik._cell_ncc(tmpl.ref, ctmpl.ref_sums, cur8, lut_n,
                                           tmpl.centres, c1, integrity.CELL_PX),
                              integrity._cell_ncc(tmpl.ref, ref_n, tmpl.centres, c1,
                                                  integrity.CELL_PX))


def test_the_template_half_is_computed_once_and_usable(page):
    """Every cell of a textured template is usable at both levels (its smaller
    eigenvalue far above OpenCV's 1e-4), and the warp's geometry puts the reference's
    corners where ``to_image`` does (the map for WARP_INVERSE_MAP, px of the crop)."""
    name, tmpl, ctmpl, H, frame = page
    assert ctmpl.levels == 2 and ctmpl.usable.all() and ctmpl.min_eig.min() > 1e-3
    h, w = tmpl.ref.shape
    to_image, x0, y0, x1, _, halvings, Mi, _ = ik._geometry(H, ctmpl.T_inv, w, h,
                                                             frame.shape[1], frame.shape[0])
    assert np.allclose(to_image, H @ tmpl.T_inv, rtol=1e-15, atol=0.0)
    assert halvings == (1 if name == "large" else 0)
    corners = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    at_image = apply_homography(to_image, corners)
    at_src = apply_homography(Mi, corners) * 2.0 ** halvings + [x0, y0]
    assert np.allclose(at_src, at_image, atol=1e-9)
    assert x0 <= at_image[:, 0].min() and at_image[:, 0].max() <= x1


def test_a_template_prepared_for_another_is_refused(page):
    """Compiled code reads the arrays unchecked: a CellTemplate of other cells is refused
    before it could read past them."""
    _, tmpl, _, H, frame = page
    other = integrity.appearance_template(_page(np.random.default_rng(8)),
                                          _outline(_square(250.0, 150.0, 400.0, 250.0)), 1.0)
    with pytest.raises(ValueError, match="not prepare"):
        ik.shift(ik.prepare(other), tmpl, frame, H, MIN_NCC)
