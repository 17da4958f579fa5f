"""Tests of vsreplay.synth.textures: determinism, format, contrast, border, content, errors."""

import hashlib
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from vsreplay.synth import textures as tx

SEEDS = range(20)


def rng(seed):
    return np.random.default_rng(seed)


def make(name, seed, width=96, height=72, **kw):
    """Call one texture function by a short name ('book', 'leaf', 'surface:wood', ...)."""
    if name == "book":
        return tx.book_cover(rng(seed), max(width, 64), max(height, 64), **kw)
    if name == "leaf":
        return tx.leaf_texture(rng(seed), width, height)
    family, kind = name.split(":")
    fn = tx.surface_texture if family == "surface" else tx.pattern_texture
    return fn(rng(seed), kind, width, height, **kw)


ALL = (["book", "leaf"] + [f"surface:{k}" for k in tx.SURFACE_KINDS]
       + [f"pattern:{k}" for k in tx.PATTERN_KINDS])
KINDS = [("surface", k) for k in tx.SURFACE_KINDS] + [("pattern", k) for k in tx.PATTERN_KINDS]


def sobel_abs(img, blur_sigma=0.0):
    """|d/dx| + |d/dy| of the grey image (3x3 Sobel, grey levels), float32 (H, W)."""
    g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
    if blur_sigma:
        g = cv2.GaussianBlur(g, (0, 0), blur_sigma)
    return np.abs(cv2.Sobel(g, cv2.CV_32F, 1, 0)) + np.abs(cv2.Sobel(g, cv2.CV_32F, 0, 1))


# ----------------------------------------------------------------------------- constants


def test_kind_constants():
    assert tx.SURFACE_KINDS == ("wood", "cloth", "paper", "plain")
    assert tx.PATTERN_KINDS == ("stripes", "checker", "solid", "blobs", "text")
    assert 35 <= len(tx.WORDS) <= 45 and all(w.isupper() and w.isalpha() for w in tx.WORDS)


# ----------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("name", ALL)
def test_same_seed_gives_identical_bytes(name):
    for seed in (0, 7):
        a, b = make(name, seed, 123, 97), make(name, seed, 123, 97)
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name", ALL)
def test_different_seeds_differ(name):
    a, b = make(name, 1, 200, 150), make(name, 2, 200, 150)
    # measured: every pixel differs for every function and kind (fraction 1.0)
    assert np.mean(np.any(a != b, axis=-1)) > 0.5


def test_identical_across_processes():
    """No hidden state (hash seeds, global RNG, clock): a fresh interpreter agrees."""
    code = (
        "import hashlib, numpy as np\n"
        "from vsreplay.synth import textures as tx\n"
        "h = hashlib.sha256()\n"
        "h.update(tx.book_cover(np.random.default_rng(3), 120, 170).tobytes())\n"
        "h.update(tx.leaf_texture(np.random.default_rng(3), 80, 60).tobytes())\n"
        "for k in tx.SURFACE_KINDS:\n"
        "    h.update(tx.surface_texture(np.random.default_rng(3), k, 80, 60).tobytes())\n"
        "for k in tx.PATTERN_KINDS:\n"
        "    h.update(tx.pattern_texture(np.random.default_rng(3), k, 80, 60).tobytes())\n"
        "print(h.hexdigest())\n"
    )
    h = hashlib.sha256()
    h.update(tx.book_cover(rng(3), 120, 170).tobytes())
    h.update(tx.leaf_texture(rng(3), 80, 60).tobytes())
    for k in tx.SURFACE_KINDS:
        h.update(tx.surface_texture(rng(3), k, 80, 60).tobytes())
    for k in tx.PATTERN_KINDS:
        h.update(tx.pattern_texture(rng(3), k, 80, 60).tobytes())
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True, timeout=120)
    assert out.stdout.strip() == h.hexdigest()


def test_generator_state_is_consumed():
    """Two consecutive calls on one generator give two different textures."""
    g = rng(5)
    a = tx.surface_texture(g, "wood", 64, 48)
    b = tx.surface_texture(g, "wood", 64, 48)
    assert np.mean(a != b) > 0.5


# ----------------------------------------------------------------------------- format


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize(("width", "height"), [(64, 64), (101, 67), (67, 151)])
def test_shape_dtype_contiguity(name, width, height):
    img = make(name, 0, width, height)
    assert img.shape == (height, width, 3)
    assert img.dtype == np.uint8
    assert img.flags.c_contiguous and img.flags.writeable
    assert img.strides == (width * 3, 3, 1)


def test_smallest_sizes():
    assert tx.leaf_texture(rng(0), 16, 16).shape == (16, 16, 3)
    assert tx.surface_texture(rng(0), "paper", 16, 17).shape == (17, 16, 3)
    assert tx.pattern_texture(rng(0), "text", 17, 16).shape == (16, 17, 3)
    assert tx.book_cover(rng(0), 64, 64).shape == (64, 64, 3)


# ----------------------------------------------------------------------------- contrast


@pytest.mark.parametrize(("family", "kind"), KINDS)
def test_contrast_zero_is_uniform_mean_colour(family, kind):
    fn = tx.surface_texture if family == "surface" else tx.pattern_texture
    full = fn(rng(4), kind, 160, 120, contrast=1.0)
    flat = fn(rng(4), kind, 160, 120, contrast=0.0)
    assert flat.reshape(-1, 3).std(axis=0).max() == 0.0
    mean = full.reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(flat[0, 0], mean, atol=0.5 + 1e-9)


@pytest.mark.parametrize(("family", "kind"), KINDS)
def test_contrast_scales_deviations(family, kind):
    """Same draws at every contrast: c = 0.5 is the c = 1 image pulled halfway to its mean."""
    fn = tx.surface_texture if family == "surface" else tx.pattern_texture
    full = fn(rng(3), kind, 200, 150, contrast=1.0).astype(np.float64)
    half = fn(rng(3), kind, 200, 150, contrast=0.5).astype(np.float64)
    mean = full.reshape(-1, 3).mean(axis=0)
    # measured: max error 0.34-0.50 (one rounding step)
    assert np.abs(half - (mean + 0.5 * (full - mean))).max() <= 0.5 + 1e-9
    dev_full = np.abs(full - mean).mean()
    dev_half = np.abs(half - mean).mean()
    assert dev_half == pytest.approx(0.5 * dev_full, abs=0.3)


def test_surface_default_contrast_is_half():
    a = tx.surface_texture(rng(8), "cloth", 100, 80)
    b = tx.surface_texture(rng(8), "cloth", 100, 80, contrast=0.5)
    assert a.tobytes() == b.tobytes()
    c = tx.pattern_texture(rng(8), "blobs", 100, 80)
    d = tx.pattern_texture(rng(8), "blobs", 100, 80, contrast=1.0)
    assert c.tobytes() == d.tobytes()


# ----------------------------------------------------------------------------- book cover


@pytest.mark.parametrize(("width", "height"), [(600, 850), (64, 64), (333, 517), (850, 600)])
def test_cover_border_px(width, height):
    bx, by = tx.cover_border_px(width, height)
    assert bx == int(np.ceil(0.02 * width)) and by == int(np.ceil(0.02 * height))
    assert bx >= 0.02 * width and by >= 0.02 * height


@pytest.mark.parametrize("seed", SEEDS)
def test_cover_border_is_uniform_background(seed):
    w, h = 600, 850
    img = tx.book_cover(rng(seed), w, h)
    bx, by = tx.cover_border_px(w, h)
    frame = np.concatenate([img[:by].reshape(-1, 3), img[-by:].reshape(-1, 3),
                            img[:, :bx].reshape(-1, 3), img[:, -bx:].reshape(-1, 3)])
    assert frame.std(axis=0).max() == 0.0
    assert np.all(frame == img[0, 0])
    # the border colour is one of the built-in book background colours
    palette = np.rint(tx._BOOK_BACKGROUNDS).astype(np.uint8)
    assert np.any(np.all(palette == img[0, 0], axis=1))
    # and the cover is not uniform just inside it
    inner = img[by:-by, bx:-bx].reshape(-1, 3)
    assert inner.std(axis=0).max() > 20.0


def test_cover_border_uniform_for_odd_sizes():
    for w, h in [(64, 64), (97, 131), (1001, 703)]:
        img = tx.book_cover(rng(11), w, h)
        bx, by = tx.cover_border_px(w, h)
        for band in (img[:by], img[-by:], img[:, :bx], img[:, -bx:]):
            assert np.all(band == img[0, 0])


def test_cover_interior_gradient_energy():
    """Mean |Sobel| inside the border (600 x 850 covers, seeds 0-19).

    Measured over seeds 0-299: raw min 40.0 (median 70.7); after a sigma = 1.5 px
    blur, which removes the print grain, min 24.6 (median 49.2). For comparison a
    "plain" table (contrast 1) gives 4.6 blurred and a "paper" one 17.6.
    """
    w, h = 600, 850
    bx, by = tx.cover_border_px(w, h)
    raw, blurred = [], []
    for seed in SEEDS:
        img = tx.book_cover(rng(seed), w, h)
        raw.append(sobel_abs(img)[by:-by, bx:-bx].mean())
        blurred.append(sobel_abs(img, 1.5)[by:-by, bx:-bx].mean())
    assert min(raw) > 35.0
    assert min(blurred) > 20.0
    assert np.median(blurred) > 35.0
    plain = tx.surface_texture(rng(0), "plain", w, h, contrast=1.0)
    assert sobel_abs(plain, 1.5).mean() < 8.0


def test_cover_gradients_spread_over_the_cover():
    """Title band, graphic and author zones all carry edges (not one busy spot)."""
    w, h = 600, 850
    for seed in SEEDS:
        g = sobel_abs(tx.book_cover(rng(seed), w, h))
        for y0, y1 in ((0.09, 0.37), (0.40, 0.82), (0.84, 0.91)):
            zone = g[round(y0 * h):round(y1 * h), round(0.1 * w):round(0.9 * w)]
            assert np.mean(zone > 100.0) > 0.02, (seed, y0)  # measured min 0.034


def test_cover_title_changes_image():
    a = tx.book_cover(rng(2), 300, 420, title="Stone")
    b = tx.book_cover(rng(2), 300, 420, title="The long road home again")
    c = tx.book_cover(rng(2), 300, 420, title="stone")  # upper-cased: same as "Stone"
    title_zone = slice(round(0.11 * 420), round(0.35 * 420))
    assert np.mean(np.any(a[title_zone] != b[title_zone], axis=-1)) > 0.05
    assert a.tobytes() == c.tobytes()


# ----------------------------------------------------------------------------- leaf


def _leaf_mean(seed):
    return tx.leaf_texture(rng(seed), 96, 128).reshape(-1, 3).mean(axis=0)


def test_leaf_colour_is_green_dominant_or_autumn():
    """Documented: 92 % green / yellow-green (G largest), 8 % autumn (R > G > B).

    Measured over seeds 0-299: 268 green-dominant, 32 autumn, 0 other.
    """
    green = autumn = 0
    for seed in range(60):
        r, g, b = _leaf_mean(seed)
        if g > r and g > b:
            green += 1
        else:
            assert r > g > b, (seed, r, g, b)
            autumn += 1
    assert green >= 50 and autumn >= 1  # seeds 0-59: 56 green, 4 autumn


def _band_width(rows, w):
    """Columns of the bright band around the centre: above half-way from median to peak."""
    prof = rows.mean(axis=0)[round(0.4 * w):round(0.6 * w)]
    return int(np.sum(prof > np.median(prof) + 0.5 * (prof.max() - np.median(prof))))


def test_leaf_midrib_is_light_and_tapers_from_base_row0_to_tip():
    w, h = 400, 600
    for seed in range(6):
        img = tx.leaf_texture(rng(seed), w, h)
        grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
        cols = grey.mean(axis=0)
        centre = (w - 1) / 2.0
        mid = cols[int(np.floor(centre)) - 1:int(np.ceil(centre)) + 2].mean()
        side = np.median(cols)
        assert mid > side + 40.0, seed  # lighter midrib on the centre columns (measured 65-89)
        # the bright midrib band is wider near row 0 (base) than near row H-1 (tip)
        base = _band_width(grey[:30], w)
        tip = _band_width(grey[-30:], w)
        assert base >= tip + 5, (seed, base, tip)  # measured 12 px vs 4 px
        # the midrib is symmetric about the centre line
        left, right = cols[:w // 2], cols[w - w // 2:][::-1]
        assert np.abs(left[-10:] - right[-10:]).max() < 5.0, seed  # measured <= 1.8


def test_leaf_has_fine_structure():
    """Veins and noise: measured mean |Sobel| after a 1 px blur 26.9-37.8 (seeds 0-5)."""
    for seed in range(6):
        img = tx.leaf_texture(rng(seed), 400, 600)
        assert sobel_abs(img, 1.0).mean() > 18.0


# ----------------------------------------------------------------------------- surfaces


def test_wood_is_brown_and_grain_runs_along_rows():
    for seed in range(8):
        img = tx.surface_texture(rng(seed), "wood", 320, 240, contrast=1.0)
        r, g, b = img.reshape(-1, 3).mean(axis=0)
        assert r > g > b, seed
        grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
        gx = np.abs(cv2.Sobel(grey, cv2.CV_32F, 1, 0)).mean()
        gy = np.abs(cv2.Sobel(grey, cv2.CV_32F, 0, 1)).mean()
        assert gy > 1.8 * gx, seed  # rings run along x: measured gy / gx 2.2-6.5


def test_paper_is_bright_and_low_saturation():
    for seed in range(10):
        img = tx.surface_texture(rng(seed), "paper", 200, 150, contrast=1.0)
        mean = img.reshape(-1, 3).mean(axis=0)
        assert mean.min() > 200.0 and mean.max() - mean.min() < 25.0, seed  # measured luma>=224


def test_plain_is_nearly_uniform():
    for seed in range(10):
        img = tx.surface_texture(rng(seed), "plain", 128, 128, contrast=1.0)
        std = img.reshape(-1, 3).std(axis=0).max()
        assert 1.0 < std < 8.0, seed  # measured max 6.4 over seeds 0-29


def test_cloth_has_strong_regular_check():
    for seed in range(6):
        img = tx.surface_texture(rng(seed), "cloth", 256, 256, contrast=1.0)
        assert img.reshape(-1, 3).std(axis=0).max() > 40.0, seed  # measured 53-100


# ----------------------------------------------------------------------------- patterns


def test_checker_has_two_distinct_colours():
    for seed in range(10):
        img = tx.pattern_texture(rng(seed), "checker", 128, 128)
        colours, counts = np.unique(img.reshape(-1, 3), axis=0, return_counts=True)
        assert len(colours) == 2, seed
        assert np.linalg.norm(colours[0].astype(float) - colours[1]) > 100.0
        assert counts.min() > 0.25 * counts.sum()


def test_stripes_have_two_or_three_colours():
    for seed in range(10):
        img = tx.pattern_texture(rng(seed), "stripes", 128, 128)
        colours = np.unique(img.reshape(-1, 3), axis=0).astype(float)
        assert len(colours) in (2, 3), seed
        d = np.linalg.norm(colours[:, None] - colours[None], axis=-1)
        assert d[np.triu_indices(len(colours), 1)].min() > 100.0


def test_solid_is_one_colour_with_faint_noise():
    for seed in range(5):
        std = tx.pattern_texture(rng(seed), "solid", 128, 128).reshape(-1, 3).std(axis=0)
        assert np.all((std > 1.0) & (std < 2.0)), seed  # documented std ~1.5 (measured 1.52-1.55)


@pytest.mark.parametrize("kind", ["stripes", "checker", "blobs", "text"])
def test_patterns_have_strong_edges(kind):
    for seed in range(5):
        g = sobel_abs(tx.pattern_texture(rng(seed), kind, 256, 256))
        assert np.mean(g > 150.0) > 0.03, seed  # measured 0.054-0.355


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize("bad", [0, 15, 8193, -5, 600.0, True, "600", None])
def test_bad_width_raises(bad):
    with pytest.raises(ValueError, match=r"width_px: expected an integer number of px in "
                                         r"\[16, 8192\], got"):
        tx.surface_texture(rng(0), "wood", bad, 100)
    with pytest.raises(ValueError, match=r"width_px: expected .*\[16, 8192\]"):
        tx.leaf_texture(rng(0), bad, 100)
    with pytest.raises(ValueError, match=r"width_px: expected .*\[16, 8192\]"):
        tx.pattern_texture(rng(0), "text", bad, 100)


def test_bad_height_raises_with_value():
    with pytest.raises(ValueError, match=r"height_px: expected .* got 3$"):
        tx.leaf_texture(rng(0), 100, 3)
    with pytest.raises(ValueError, match=r"height_px: expected .* got 2\.5"):
        tx.pattern_texture(rng(0), "solid", 100, 2.5)


def test_book_cover_minimum_size():
    with pytest.raises(ValueError, match=r"width_px: expected .*\[64, 8192\], got 63"):
        tx.book_cover(rng(0), 63, 850)
    with pytest.raises(ValueError, match=r"height_px: expected .*\[64, 8192\], got 20"):
        tx.book_cover(rng(0), 600, 20)
    with pytest.raises(ValueError, match=r"width_px: expected .*\[64, 8192\]"):
        tx.cover_border_px(10, 100)


def test_numpy_integer_sizes_accepted():
    img = tx.surface_texture(rng(0), "plain", np.int64(40), np.int32(30))
    assert img.shape == (30, 40, 3)


@pytest.mark.parametrize("kind", ["marble", "", "Wood", 3, None])
def test_unknown_surface_kind(kind):
    with pytest.raises(ValueError, match=r"kind: expected one of wood, cloth, paper, plain, "
                                         r"got"):
        tx.surface_texture(rng(0), kind, 64, 64)


def test_unknown_pattern_kind():
    with pytest.raises(ValueError, match=r"kind: expected one of stripes, checker, solid, "
                                         r"blobs, text, got 'wood'"):
        tx.pattern_texture(rng(0), "wood", 64, 64)


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "high", None, True])
def test_bad_contrast(bad):
    with pytest.raises(ValueError, match=r"contrast: expected a number in \[0, 1\], got"):
        tx.surface_texture(rng(0), "wood", 64, 64, contrast=bad)
    with pytest.raises(ValueError, match=r"contrast: expected a number in \[0, 1\], got"):
        tx.pattern_texture(rng(0), "blobs", 64, 64, contrast=bad)


@pytest.mark.parametrize("bad", [0, None, np.random.RandomState(0), np.random.default_rng])
def test_bad_rng(bad):
    with pytest.raises(ValueError, match=r"rng: expected a numpy.random.Generator, got"):
        tx.leaf_texture(bad, 64, 64)
    with pytest.raises(ValueError, match=r"rng: expected a numpy.random.Generator, got"):
        tx.book_cover(bad, 100, 100)


@pytest.mark.parametrize("bad", ["", "   ", "Café", "tab\there", 42])
def test_bad_title(bad):
    with pytest.raises(ValueError, match=r"title: expected None or a non-blank printable "
                                         r"ASCII string, got"):
        tx.book_cover(rng(0), 200, 300, title=bad)
