"""Clutter textures with strong edges: stripes, checkers, solids, camouflage blobs, text."""

import cv2
import numpy as np

from vsreplay.synth.texture_base import (
    _AA,
    _HERSHEY,
    WORDS,
    _check_contrast,
    _check_kind,
    _check_rng,
    _check_size,
    _colour,
    _distinct_colours,
    _fit_text,
    _grain,
    _lerp,
    _lookup,
    _noise,
    _rotated_coords,
    _to_u8,
    _with_contrast,
)

PATTERN_KINDS = ("stripes", "checker", "solid", "blobs", "text")
"""Accepted ``kind`` values of :func:`pattern_texture`."""


def pattern_texture(rng, kind, width_px, height_px, contrast=1.0):
    """A texture with strong edges for clutter objects.

    Kinds (:data:`PATTERN_KINDS`):

    - ``"stripes"``: 2-3 colours, random stripe widths and orientation.
    - ``"checker"``: 2-colour checkerboard, axis-aligned or rotated.
    - ``"solid"``: one colour plus faint noise (std about 1.5 levels).
    - ``"blobs"``: 3-5 colour camouflage (a ground and 2-4 layers of smooth
      random blobs) with sharp, anti-aliased boundaries.
    - ``"text"``: lines of printed words of several sizes on a plain ground,
      like a label.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of all randomness (colours included). The draws do not depend
        on ``contrast``.
    kind : str
        One of :data:`PATTERN_KINDS`.
    width_px, height_px : int
        Texture size ``W``, ``H``, px, in [16, 8192].
    contrast : float
        In [0, 1], dimensionless: scales every pixel's deviation from the
        mean colour of the full (contrast 1) texture, then rounds (0: uniform
        image of the rounded mean colour).

    Returns
    -------
    texture : ndarray, shape (H, W, 3), uint8
        sRGB texture, C-contiguous.

    Raises
    ------
    ValueError
        Unknown ``kind``, size out of range or not an integer, ``contrast``
        outside [0, 1], ``rng`` not a Generator.
    """
    _check_rng(rng)
    kind = _check_kind(kind, PATTERN_KINDS)
    w = _check_size(width_px, "width_px")
    h = _check_size(height_px, "height_px")
    c = _check_contrast(contrast)
    draw = {"stripes": _stripes, "checker": _checker, "solid": _solid, "blobs": _blobs,
            "text": _text}[kind]
    return _with_contrast(draw(rng, w, h), c)  # each returns uint8 (H, W, 3)


def _stripes(rng, w, h):
    n = int(rng.integers(2, 4))
    cols = _distinct_colours(rng, n)
    widths = rng.uniform(0.03, 0.12, n) * min(w, h)
    edges = np.cumsum(widths)
    u, _ = _rotated_coords(w, h, rng.uniform(0, np.pi))
    pos = np.mod(u, np.float32(edges[-1]))
    idx = sum((pos >= np.float32(e)).astype(np.uint8) for e in edges[:-1])
    return _lookup(cols, idx)


def _checker(rng, w, h):
    cols = _distinct_colours(rng, 2)
    cell = rng.uniform(0.05, 0.2) * min(w, h)
    angle = 0.0 if rng.random() < 0.5 else rng.uniform(0, np.pi / 2)
    u, v = _rotated_coords(w, h, angle)
    idx = (np.floor(u / np.float32(cell)) + np.floor(v / np.float32(cell))).astype(np.int64) % 2
    return _lookup(cols, idx)


def _solid(rng, w, h):
    col = _distinct_colours(rng, 1)[0]
    grain = _grain(rng, h, w, 1.5)
    return _to_u8([np.float32(col[c]) + grain for c in range(3)])


def _blobs(rng, w, h):
    n = int(rng.integers(3, 6))
    cols = _distinct_colours(rng, n, min_luma=30.0)
    img = [np.full((h, w), cols[0][c], np.float32) for c in range(3)]
    cell = rng.uniform(0.08, 0.25) * max(w, h)
    for colour in cols[1:]:
        field = _noise(rng, h, w, cell, cell)
        thr = np.float32(rng.uniform(0.2, 0.7))
        gx = cv2.Sobel(field, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
        gy = cv2.Sobel(field, cv2.CV_32F, 0, 1, ksize=1, scale=0.5)
        slope = np.sqrt(gx * gx + gy * gy) + np.float32(1e-6)
        alpha = np.clip((field - thr) / slope + 0.5, 0.0, 1.0)  # 1-px anti-aliased edge
        img = _lerp(img, colour, alpha)
    return _to_u8(img)


def _text(rng, w, h):
    bg, ink = _distinct_colours(rng, 2, min_dist=160.0, min_luma=90.0)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = np.rint(bg).astype(np.uint8)
    s = float(min(w, h))
    y, margin = 0.0, rng.uniform(0.02, 0.06) * w
    while True:
        line_h = rng.choice([0.05, 0.08, 0.14]) * s
        y += line_h
        if y > h:
            break
        font = _HERSHEY[rng.integers(len(_HERSHEY))]
        scale, thick = _fit_text("STONE", font, 1e9, 0.85 * line_h, rng.uniform(0.05, 0.1))
        words = [WORDS[i] for i in rng.integers(len(WORDS), size=30)]
        line = " ".join(words if rng.random() < 0.5 else [x.lower() for x in words])
        (tw, _), _ = cv2.getTextSize(line, font, scale, thick)
        keep = max(1, int(len(line) * (w - margin) / tw))
        cv2.putText(img, line[:keep], (round(margin), round(y - 0.12 * line_h)), font, scale,
                    _colour(ink), thick, _AA)
    return img
