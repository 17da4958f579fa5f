"""Table and support plane textures: wood, cloth, paper and plain table tops."""

import cv2
import numpy as np

from vsreplay.synth.texture_base import (
    _AA,
    _HERSHEY,
    _ONE,
    _SHIFT,
    WORDS,
    _check_contrast,
    _check_kind,
    _check_rng,
    _check_size,
    _distinct_colours,
    _fbm,
    _fit_text,
    _fixed,
    _grain,
    _hsv,
    _lerp,
    _noise,
    _to_u8,
    _with_contrast,
)

SURFACE_KINDS = ("wood", "cloth", "paper", "plain")
"""Accepted ``kind`` values of :func:`surface_texture`."""

# Wood (light, dark) colour pairs: oak, pine, walnut, cherry, teak, ash, mahogany.
_WOOD = np.array([
    ((196, 150, 98), (134, 88, 46)), ((222, 186, 132), (176, 128, 72)),
    ((120, 82, 54), (62, 38, 22)), ((176, 104, 66), (112, 56, 32)),
    ((168, 118, 70), (108, 70, 36)), ((220, 204, 172), (170, 146, 110)),
    ((138, 62, 40), (80, 32, 20)),
], dtype=np.float32)
# Plain table tops: white, light grey, dark grey, black, beige, muted blue, green.
_PLAIN = np.array([
    (236, 236, 232), (190, 192, 194), (92, 94, 98), (34, 34, 36), (214, 198, 170),
    (120, 140, 160), (110, 132, 104), (178, 160, 140),
], dtype=np.float32)


def surface_texture(rng, kind, width_px, height_px, contrast=0.5):
    """A table / support plane texture.

    Kinds (:data:`SURFACE_KINDS`):

    - ``"wood"``: warped ring grain with fibre streaks, grain running along
      the image rows (x); sometimes split into planks with dark seams.
    - ``"cloth"``: a woven tartan / gingham check with a 2/2 twill weave.
    - ``"paper"``: off-white with mottling, fibres and faint printed text
      lines (or ruled lines).
    - ``"plain"``: one colour from a palette of table tops plus mild shading
      and noise.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of all randomness. The draws do not depend on ``contrast``, so
        one seed gives the same pattern at every contrast.
    kind : str
        One of :data:`SURFACE_KINDS`.
    width_px, height_px : int
        Texture size ``W``, ``H``, px, in [16, 8192].
    contrast : float
        In [0, 1], dimensionless: scales every pixel's deviation from the
        mean colour of the full (contrast 1) texture, then rounds (1: full
        pattern, 0: uniform image of the rounded mean colour).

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
    kind = _check_kind(kind, SURFACE_KINDS)
    w = _check_size(width_px, "width_px")
    h = _check_size(height_px, "height_px")
    c = _check_contrast(contrast)
    draw = {"wood": _wood, "cloth": _cloth, "paper": _paper, "plain": _plain}[kind]
    return _with_contrast(_to_u8(draw(rng, w, h)), c)


def _wood(rng, w, h):
    light, dark = _WOOD[rng.integers(len(_WOOD))]
    s = float(max(w, h))
    spacing = rng.uniform(0.012, 0.03) * s
    yy = np.arange(h, dtype=np.float32)[:, None]
    xx = np.arange(w, dtype=np.float32)[None, :]
    d = _fbm(rng, h, w, 0.2 * s, octaves=3, aspect=3.0)  # ring warp
    arch = rng.uniform(-1.0, 1.0) * ((xx - rng.uniform(0, w)) / s) ** 2 * 0.6 * s
    offset, board_shade, seam = _planks(rng, h, s)
    d *= np.float32(1.5 * spacing)
    d += yy + offset
    d += arch
    d *= np.float32(2 * np.pi / spacing)
    t = np.sin(d, out=d)  # ring profile: thin dark late-wood lines
    t += 1.0
    t *= 0.5
    np.power(t, 5, out=t)
    t *= 0.55
    t += board_shade + 0.35
    for k, cell_y, cell_x in ((0.12, max(1.5, 0.0015 * s), 0.05 * s),  # fibre streaks
                              (0.06, 1.0, max(2.0, 0.006 * s)),  # pores
                              (0.1, 0.3 * s, 0.6 * s)):  # colour variation
        n = _noise(rng, h, w, cell_y, cell_x)
        n *= np.float32(k)
        t += n
    np.clip(t, 0.0, 1.2, out=t)
    chans = _lerp(light, dark, t)
    dim = 1.0 - 0.55 * seam
    for ch in chans:
        ch *= dim
    return chans


def _planks(rng, h, s):
    """Per-row (h, 1) ring offset, brightness shift and seam darkness of wood planks."""
    zeros = np.zeros((h, 1), np.float32)
    if rng.random() < 0.5:
        return zeros, zeros, zeros
    board = rng.uniform(0.12, 0.3) * s
    n = int(h // board) + 1
    idx = (np.arange(h) // board).astype(np.int64)
    offset = rng.uniform(0, s, n).astype(np.float32)[idx][:, None]
    shade = rng.uniform(-0.08, 0.08, n).astype(np.float32)[idx][:, None]
    pos = np.arange(h) % board
    seam = np.clip(1.0 - np.minimum(pos, board - pos) / max(1.0, 0.0015 * s), 0.0, 1.0)
    return offset, shade, seam.astype(np.float32)[:, None]


def _cloth(rng, w, h):
    s = float(max(w, h))
    thread = max(1, round(rng.uniform(0.0012, 0.0025) * s))
    if rng.random() < 0.3:  # gingham: white and one colour
        cols = np.stack([np.full(3, 240.0, np.float32),
                         _hsv(rng.uniform(0, 360), rng.uniform(0.6, 0.9), 0.7)])
        band = rng.uniform(0.02, 0.05) * s
        sett = [(0, band), (1, band)]
    else:
        cols = _distinct_colours(rng, int(rng.integers(3, 6)), 90.0, 25.0) * 0.85
        sett = [(int(rng.integers(len(cols))), rng.uniform(0.004, 0.04) * s)
                for _ in range(int(rng.integers(4, 9)))]
        sett += sett[-2::-1]  # mirrored (symmetric) sett
    idx_x = _sett_indices(sett, w, thread)
    idx_y = _sett_indices(sett, h, thread)
    x = np.arange(w)[None, :] // thread
    y = np.arange(h)[:, None] // thread
    warp_up = ((x + y) % 4) < 2  # 2/2 twill: warp thread on top
    phase_x = ((np.arange(w) % thread + 0.5) / thread).astype(np.float32)
    phase_y = ((np.arange(h) % thread + 0.5) / thread).astype(np.float32)
    bump = np.where(warp_up, np.sin(np.pi * phase_x)[None, :], np.sin(np.pi * phase_y)[:, None])
    shade = 0.8 + 0.2 * bump + 0.04 * _noise(rng, h, w, 0.2 * s, 0.2 * s)
    grain = _grain(rng, h, w, 4.0)
    cols = cols.astype(np.float32)
    return [np.where(warp_up, cols[idx_x, c][None, :], cols[idx_y, c][:, None]) * shade + grain
            for c in range(3)]


def _sett_indices(sett, n, thread):
    """Colour index of each of ``n`` pixels along one axis for a repeated ``sett``."""
    widths = np.array([max(thread, round(wd / thread) * thread) for _, wd in sett])
    colours = np.array([c for c, _ in sett])
    edges = np.cumsum(widths)
    pos = np.arange(n) % edges[-1]
    return colours[np.searchsorted(edges, pos, side="right")]


def _paper(rng, w, h):
    s = float(max(w, h))
    r = rng.uniform(236.0, 250.0)
    g = r - rng.uniform(0.0, 6.0)
    base = np.array([r, g, g - rng.uniform(0.0, 16.0)], np.float32)
    mottle = _fbm(rng, h, w, 0.15 * s, 3)
    mottle *= np.float32(3.0)
    ink = np.zeros((h, w), np.uint8)
    _paper_fibres(ink, rng, w, h)
    fibres = ink.astype(np.float32)
    ink[:] = 0
    if rng.random() < 0.75:
        _paper_print(ink, rng, w, h)
        ink_colour = np.array([40, 40, 44], np.float32)
    else:
        _paper_ruled(ink, rng, w, h)
        ink_colour = np.array([90, 130, 200], np.float32)
    strength = np.float32(rng.uniform(0.12, 0.25) / 255.0)
    alpha = cv2.GaussianBlur(ink, (0, 0), 0.8).astype(np.float32)
    alpha *= strength
    fibres *= np.float32(18.0 / 255.0)  # fibres darken by up to 18 levels
    tone = mottle
    tone -= fibres
    tone += _grain(rng, h, w, 2.0)
    keep = np.subtract(np.float32(1.0), alpha, out=fibres)  # reuse the buffer
    out, tmp = [], np.empty_like(tone)
    for c in range(3):  # (base + tone) (1 - alpha) + ink alpha, few temporaries
        ch = np.add(tone, base[c])
        ch *= keep
        ch += np.multiply(alpha, np.float32(ink_colour[c]), out=tmp)
        out.append(ch)
    return out


def _paper_fibres(ink, rng, w, h):
    n = int(w * h / 900)
    start = rng.uniform(0, 1, (n, 1, 2)) * np.array([w, h])
    length = rng.uniform(0.002, 0.012, (n, 1, 1)) * max(w, h)
    a = rng.uniform(0, np.pi, (n, 1, 1)) + np.array([0.0, 0.3, 0.6])[None, :, None] * \
        rng.uniform(-1, 1, (n, 1, 1))
    steps = np.concatenate([np.cos(a), np.sin(a)], axis=2) * length / 2
    pts = start + np.concatenate([np.zeros((n, 1, 2)), np.cumsum(steps[:, :2], axis=1)], 1)
    cv2.polylines(ink, list(_fixed(pts)), False, 255, 1, _AA, _SHIFT)


def _paper_print(ink, rng, w, h):
    s = float(max(w, h))
    line_h = rng.uniform(0.018, 0.03) * s
    font = _HERSHEY[rng.integers(len(_HERSHEY))]
    margin = rng.uniform(0.06, 0.12) * w
    words = [x.lower() for x in WORDS]
    y = margin + line_h
    scale, thick = _fit_text("Stone", font, 1e9, 0.8 * line_h, 0.05)
    while y < h - margin * 0.5:
        line = " ".join(words[i] for i in rng.integers(len(words), size=40))
        (tw, _), _ = cv2.getTextSize(line, font, scale, thick)
        keep = line[:max(1, int(len(line) * (w - 2 * margin) / tw))].rsplit(" ", 1)[0]
        cv2.putText(ink, keep, (round(margin), round(y)), font, scale, 255, thick, _AA)
        y += line_h * (1.5 if rng.random() < 0.08 else 1.0)


def _paper_ruled(ink, rng, w, h):
    s = float(max(w, h))
    pitch = rng.uniform(0.02, 0.035) * s
    thick = max(1, round(0.0008 * s))
    for y in np.arange(2 * pitch, h, pitch):
        cv2.line(ink, (0, round(y * _ONE)), ((w - 1) * _ONE, round(y * _ONE)), 255, thick, _AA,
                 _SHIFT)


def _plain(rng, w, h):
    base = _PLAIN[rng.integers(len(_PLAIN))] * np.float32(rng.uniform(0.92, 1.06))
    s = float(max(w, h))
    shade = 1.0 + 0.025 * _noise(rng, h, w, 0.4 * s, 0.4 * s)
    grain = _grain(rng, h, w, 3.0) + 1.5 * _noise(rng, h, w, 3.0, 3.0)
    return [np.float32(base[c]) * shade + grain for c in range(3)]
