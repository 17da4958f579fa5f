"""Book covers: a printed design inside a border of one uniform colour."""

import math

import cv2
import numpy as np

from vsreplay.synth.texture_base import (
    _AA,
    _HERSHEY,
    _ONE,
    _SHIFT,
    WORDS,
    _check_rng,
    _check_size,
    _check_title,
    _colour,
    _fit_text,
    _fixed,
    _grain,
    _hsv,
    _lookup,
    _luma,
    _noise,
    _put_centred,
    _rotated_coords,
    _to_u8,
)

MIN_COVER_SIZE_PX = 64
"""Smallest accepted width or height of a book cover, px."""

COVER_BORDER_FRACTION = 0.02
"""Fraction of the width (left/right) and height (top/bottom) of a book cover
that is guaranteed to be one uniform colour (see :func:`cover_border_px`)."""

_FIRST_NAMES = (
    "ANNA", "JOHN", "MARIA", "PETER", "CLARA", "DAVID", "ELENA", "HENRY", "IRIS",
    "JAMES", "LAURA", "OSCAR", "RUTH", "SIMON", "VERA", "WALTER",
)
_SURNAMES = (
    "MILLER", "HARTLEY", "MORENO", "FISCHER", "LINDQVIST", "OKAFOR", "DUBOIS",
    "KOWALSKI", "BENNETT", "MARCHETTI", "HOLLAND", "NAKAMURA", "ABBOTT", "STONE",
)

# Book cover backgrounds: saturated or dark cloth / print colours (sRGB).
_BOOK_BACKGROUNDS = np.array([
    (22, 38, 84), (112, 20, 32), (24, 70, 44), (28, 28, 30), (14, 88, 96),
    (176, 132, 28), (186, 82, 22), (64, 28, 88), (170, 30, 36), (40, 52, 60),
    (92, 52, 24), (10, 110, 150), (130, 40, 90), (60, 90, 30),
], dtype=np.float32)
# Light accents for bands, frames and lettering.
_BOOK_ACCENTS = np.array([
    (242, 232, 208), (222, 184, 84), (250, 250, 246), (212, 214, 216),
    (248, 222, 120), (236, 196, 170), (190, 222, 230),
], dtype=np.float32)


def cover_border_px(width_px, height_px):
    """Width of the uniform border of a :func:`book_cover`, px.

    Parameters
    ----------
    width_px, height_px : int
        Cover size, px.

    Returns
    -------
    bx, by : int
        Columns ``[0, bx)`` and ``[W - bx, W)`` and rows ``[0, by)`` and
        ``[H - by, H)`` are one uniform colour: ``bx = ceil(0.02 W)``,
        ``by = ceil(0.02 H)``.
    """
    w = _check_size(width_px, "width_px", MIN_COVER_SIZE_PX)
    h = _check_size(height_px, "height_px", MIN_COVER_SIZE_PX)
    return math.ceil(COVER_BORDER_FRACTION * w), math.ceil(COVER_BORDER_FRACTION * h)


def book_cover(rng, width_px, height_px, title=None):
    """A printed book cover: background, band or frame, title, author line and a graphic.

    The design (background colour from a palette of dark or saturated book
    colours, light accent colour, layout, fonts, graphic) is drawn from
    ``rng``. The interior carries a fine print grain and strong edges
    (lettering, graphic, frame) for image-alignment trackers.

    **Border rule**: the outermost 2 % of the cover, i.e. ``ceil(0.02 W)``
    columns on the left and right and ``ceil(0.02 H)`` rows at the top and
    bottom (see :func:`cover_border_px`), is exactly one colour, the
    background colour ``cover[0, 0]`` (no noise, no drawing), so that the
    cover's edge against the table is a clean step. Design elements start at
    about 4 % from the edge.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of all randomness.
    width_px, height_px : int
        Cover size ``W``, ``H``, px, in [64, 8192]. Typical: 600 x 850.
    title : str or None
        Title (printable ASCII; the Hershey fonts have no other glyphs),
        upper-cased, one word per line (grouped into at most 3 lines). If
        None, 1-3 words drawn from :data:`WORDS`.

    Returns
    -------
    cover : ndarray, shape (H, W, 3), uint8
        sRGB cover image, C-contiguous.

    Raises
    ------
    ValueError
        Size out of range or not an integer, bad ``title``, ``rng`` not a
        Generator.
    """
    _check_rng(rng)
    w = _check_size(width_px, "width_px", MIN_COVER_SIZE_PX)
    h = _check_size(height_px, "height_px", MIN_COVER_SIZE_PX)
    title = _check_title(title)
    bg, accent, third = _book_palette(rng)
    words = title.upper().split() if title is not None else _random_title(rng)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = np.rint(bg).astype(np.uint8)
    _cover_background(img, rng, bg)
    text_colour = _draw_cover_layout(img, rng, bg, accent)
    _draw_title(img, rng, _title_lines(words), text_colour)
    _draw_graphic(img, rng, (accent, third, 0.5 * bg), bg)
    _draw_author(img, rng, accent)
    grain = _grain(rng, h, w, 3.0) + 4.0 * _noise(rng, h, w, 0.3 * h, 0.3 * w)
    out = _to_u8([ch.astype(np.float32) + grain for ch in cv2.split(img)])
    bx, by = cover_border_px(w, h)
    border = np.rint(bg).astype(np.uint8)
    out[:by], out[-by:], out[:, :bx], out[:, -bx:] = border, border, border, border
    return out


def _book_palette(rng):
    """(background, accent, third) RGB float32 colours of a cover."""
    bg = _BOOK_BACKGROUNDS[rng.integers(len(_BOOK_BACKGROUNDS))]
    accents = [a for a in _BOOK_ACCENTS if abs(_luma(a) - _luma(bg)) >= 80.0]
    accent = accents[rng.integers(len(accents))]
    for _ in range(50):
        third = _hsv(rng.uniform(0, 360), rng.uniform(0.5, 0.95), rng.uniform(0.55, 1.0))
        if np.linalg.norm(third - bg) > 120 and np.linalg.norm(third - accent) > 90:
            break
    return bg, accent, third


def _random_title(rng):
    n = int(rng.integers(1, 4))
    return [WORDS[i] for i in rng.choice(len(WORDS), size=n, replace=False)]


def _title_lines(words):
    """Group title words into at most 3 lines of similar length."""
    if len(words) <= 3:
        return list(words)
    per = math.ceil(len(words) / 3)
    return [" ".join(words[i:i + per]) for i in range(0, len(words), per)]


def _cover_background(img, rng, bg):
    """Overlay a fine tone-on-tone pattern (dots, hatching, grid or waves) on the design area."""
    h, w = img.shape[:2]
    kind = rng.integers(4)
    y0, y1, x0, x1 = round(0.04 * h), h - round(0.04 * h), round(0.04 * w), w - round(0.04 * w)
    period = rng.uniform(0.018, 0.04) * w
    u, v = _rotated_coords(x1 - x0, y1 - y0, rng.choice([0.0, np.pi / 4, rng.uniform(0, np.pi)]))
    if kind == 0:  # dots on a square lattice
        du = np.mod(u, period) - 0.5 * period
        dv = np.mod(v, period) - 0.5 * period
        alpha = np.clip(0.3 * period - np.sqrt(du * du + dv * dv) + 0.5, 0.0, 1.0)
    else:
        if kind == 3:  # waves
            v = v + 0.25 * period * np.sin(u * (2 * np.pi / (3.0 * period)))
        alpha = _line_alpha(v, period, 0.12 * period)
        if kind == 2:  # grid
            alpha = np.maximum(alpha, _line_alpha(u, period, 0.12 * period))
    tone = bg * 0.55 if _luma(bg) > 90.0 else bg + 0.22 * (255.0 - bg)
    roi = img[y0:y1, x0:x1]
    chans = [ch.astype(np.float32) for ch in cv2.split(roi)]
    roi[:] = _to_u8([ch + alpha * np.float32(tone[c] - ch) for c, ch in enumerate(chans)])


def _line_alpha(v, period, half_width):
    """Anti-aliased coverage of lines ``v = k period`` of half width ``half_width`` px."""
    d = np.abs(np.mod(v + 0.5 * period, period) - 0.5 * period)
    return np.clip(half_width - d + 0.5, 0.0, 1.0)


def _draw_cover_layout(img, rng, bg, accent):
    """Draw a band, a frame or both; return the title colour."""
    h, w = img.shape[:2]
    style = rng.choice(["band", "frame", "both", "block"])
    c = _colour(accent)
    if style in ("frame", "both"):
        inset = rng.uniform(0.045, 0.07)
        for k, t in ((0.0, 0.008), (0.018, 0.003)):
            ip = (inset + k) * w
            p0, p1 = _fixed([ip, ip]), _fixed([w - 1 - ip, h - 1 - ip])
            cv2.rectangle(img, tuple(p0), tuple(p1), c, max(1, round(t * w)), _AA, _SHIFT)
    if style in ("band", "both"):
        y0, y1 = 0.09 * h, 0.37 * h
        pts = _fixed([(0.04 * w, y0), (0.96 * w, y0), (0.96 * w, y1), (0.04 * w, y1)])
        cv2.fillPoly(img, [pts], c, _AA, _SHIFT)
        return bg
    if style == "block":
        y1 = rng.uniform(0.38, 0.42) * h
        pts = _fixed([(0.04 * w, 0.04 * h), (0.96 * w, 0.04 * h), (0.96 * w, y1), (0.04 * w, y1)])
        cv2.fillPoly(img, [pts], c, _AA, _SHIFT)
        return bg
    return accent


def _draw_title(img, rng, lines, colour):
    """Title lines, one font size for all, centred in rows 11-35 % of the cover."""
    h, w = img.shape[:2]
    font = _HERSHEY[rng.integers(len(_HERSHEY))]
    weight = rng.uniform(0.07, 0.12)
    top, bottom = 0.11 * h, 0.35 * h
    line_h = min((bottom - top) / len(lines), 0.12 * h)
    fits = [_fit_text(line, font, 0.78 * w, 0.9 * line_h, weight) for line in lines]
    scale, thick = min(fits)
    y = top + 0.5 * (bottom - top - line_h * len(lines))
    for line in lines:
        _put_centred(img, line, font, scale, thick, w / 2.0, y, line_h, colour)
        y += line_h


def _draw_author(img, rng, colour):
    """Author name (rows 85.5-90.5 %) under a short rule."""
    h, w = img.shape[:2]
    first = _FIRST_NAMES[rng.integers(len(_FIRST_NAMES))]
    last = _SURNAMES[rng.integers(len(_SURNAMES))]
    text = f"{first} {last}" if rng.random() < 0.5 else f"{first[0]}. {last}"
    font = _HERSHEY[rng.integers(len(_HERSHEY))]
    scale, thick = _fit_text(text, font, 0.6 * w, 0.05 * h, 0.07)
    _put_centred(img, text, font, scale, thick, w / 2.0, 0.855 * h, 0.05 * h, colour)
    y = round(0.845 * h * _ONE)
    cv2.line(img, (round(0.35 * w * _ONE), y), (round(0.65 * w * _ONE), y), _colour(colour),
             max(1, round(0.003 * w)), _AA, _SHIFT)


def _draw_graphic(img, rng, colours, bg):
    """Draw one of five graphics in the middle of the cover (rows 40-82 %)."""
    h, w = img.shape[:2]
    y0, y1 = round(0.40 * h), round(0.82 * h)
    x0, x1 = round(0.10 * w), round(0.90 * w)
    roi = img[y0:y1, x0:x1]  # view: drawing clips to the graphic's box
    kind = rng.integers(5)
    if kind == 0:
        _graphic_circles(roi, rng, colours, bg)
    elif kind == 1:
        _graphic_polygons(roi, rng, colours, bg)
    elif kind == 2:
        _graphic_shapes(roi, rng, colours)
    elif kind == 3:
        _graphic_stripes(roi, rng, colours)
    else:
        _graphic_sunburst(roi, rng, colours)


def _cycle(colours, bg, i):
    """Alternate palette colours with the background."""
    return colours[(i // 2) % len(colours)] if i % 2 == 0 else bg


def _graphic_circles(roi, rng, colours, bg):
    h, w = roi.shape[:2]
    n = int(rng.integers(6, 14))
    r_max = 0.5 * min(h, w) * rng.uniform(0.85, 1.0)
    cx, cy = w / 2.0 + rng.uniform(-0.1, 0.1) * w, h / 2.0
    step = 1.0 / n
    radii = (1.0 - step * (np.arange(n) + rng.uniform(-0.3, 0.3, n))) * r_max
    radii[0] = r_max
    for i, r in enumerate(radii):
        c = _fixed([cx, cy])
        cv2.circle(roi, tuple(c), round(r * _ONE), _colour(_cycle(colours, bg, i)), -1, _AA,
                   _SHIFT)


def _graphic_polygons(roi, rng, colours, bg):
    h, w = roi.shape[:2]
    sides = int(rng.integers(3, 9))
    n = int(rng.integers(5, 11))
    twist = rng.uniform(-0.4, 0.4)
    r_max = 0.5 * min(h, w) * rng.uniform(0.85, 1.0)
    phase = rng.uniform(0, 2 * np.pi)
    for i in range(n):
        r = r_max * (1.0 - i / n)
        a = phase + twist * i + np.arange(sides) * 2 * np.pi / sides
        pts = _fixed(np.stack([w / 2 + r * np.cos(a), h / 2 + r * np.sin(a)], axis=1))
        cv2.fillPoly(roi, [pts], _colour(_cycle(colours, bg, i)), _AA, _SHIFT)


def _graphic_shapes(roi, rng, colours):
    h, w = roi.shape[:2]
    s = min(h, w)
    for _ in range(int(rng.integers(25, 45))):
        c = _colour(colours[rng.integers(len(colours))])
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        size = rng.uniform(0.05, 0.22) * s
        kind = rng.integers(3)
        if kind == 0:
            cv2.circle(roi, tuple(_fixed([x, y])), round(size * _ONE), c, -1, _AA, _SHIFT)
        else:
            k = 3 if kind == 1 else 4
            a = rng.uniform(0, 2 * np.pi) + np.arange(k) * 2 * np.pi / k
            pts = _fixed(np.stack([x + size * np.cos(a), y + size * np.sin(a)], axis=1))
            cv2.fillPoly(roi, [pts], c, _AA, _SHIFT)


def _graphic_stripes(roi, rng, colours):
    h, w = roi.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    a = rng.uniform(0, np.pi)
    period = rng.uniform(0.06, 0.16) * min(h, w)
    t = (xx * np.cos(a) + yy * np.sin(a)) / period
    idx = np.floor(t).astype(np.int64) % len(colours)
    roi[:] = _lookup(np.asarray(colours, np.float32), idx)
    r = rng.uniform(0.15, 0.3) * min(h, w)
    c = _fixed([rng.uniform(0.3, 0.7) * w, rng.uniform(0.3, 0.7) * h])
    cv2.circle(roi, tuple(c), round(r * _ONE), _colour(colours[2]), -1, _AA, _SHIFT)
    cv2.circle(roi, tuple(c), round(r * _ONE), _colour(colours[0]), max(1, round(0.02 * r)),
               _AA, _SHIFT)


def _graphic_sunburst(roi, rng, colours):
    h, w = roi.shape[:2]
    n = int(rng.integers(8, 20)) * 2
    cx, cy = rng.uniform(0.3, 0.7) * w, rng.uniform(0.4, 1.0) * h
    r = 2.0 * max(h, w)
    for i in range(n):
        a = np.array([i, i + 1]) * 2 * np.pi / n
        pts = _fixed([(cx, cy), (cx + r * np.cos(a[0]), cy + r * np.sin(a[0])),
                      (cx + r * np.cos(a[1]), cy + r * np.sin(a[1]))])
        cv2.fillPoly(roi, [pts], _colour(colours[i % 2]), _AA, _SHIFT)
    rad = round(rng.uniform(0.12, 0.25) * min(h, w) * _ONE)
    cv2.circle(roi, tuple(_fixed([cx, cy])), rad, _colour(colours[2]), -1, _AA, _SHIFT)
