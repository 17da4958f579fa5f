"""Procedural textures for synthetic scenes: book covers, leaves, tables, clutter.

Nothing is downloaded: every texture is drawn with numpy and OpenCV from an
explicit :class:`numpy.random.Generator`, so the same generator state gives a
byte-identical array (no global RNG, no clock). Every function returns a
C-contiguous ``(H, W, 3)`` ``uint8`` array of sRGB values (channel order R, G,
B; 0-255). Image coordinates are (column ``x``, row ``y``) with row 0 at the
top.

Bad arguments raise :class:`ValueError` whose message names the argument, what
was expected and what was got. Sizes must be integers in
[:data:`MIN_SIZE_PX`, :data:`MAX_SIZE_PX`] (book covers: at least
:data:`MIN_COVER_SIZE_PX`).

Feature sizes (ring spacing, stripe width, text height, ...) are fractions of
the texture size, so a texture keeps its look at any resolution.
"""

import math

import cv2
import numpy as np

SURFACE_KINDS = ("wood", "cloth", "paper", "plain")
"""Accepted ``kind`` values of :func:`surface_texture`."""

PATTERN_KINDS = ("stripes", "checker", "solid", "blobs", "text")
"""Accepted ``kind`` values of :func:`pattern_texture`."""

MIN_SIZE_PX = 16
"""Smallest accepted width or height, px."""

MAX_SIZE_PX = 8192
"""Largest accepted width or height, px."""

MIN_COVER_SIZE_PX = 64
"""Smallest accepted width or height of a book cover, px."""

COVER_BORDER_FRACTION = 0.02
"""Fraction of the width (left/right) and height (top/bottom) of a book cover
that is guaranteed to be one uniform colour (see :func:`cover_border_px`)."""

_AA = cv2.LINE_AA
_SHIFT = 4  # sub-pixel bits of cv2 drawing coordinates
_ONE = 1 << _SHIFT

WORDS = (
    "RIVER", "STONE", "LIGHT", "NIGHT", "GARDEN", "WINTER", "SUMMER", "OCEAN",
    "SHADOW", "FOREST", "SILVER", "GOLDEN", "HOUSE", "FIRE", "STORM", "BRIDGE",
    "ISLAND", "CITY", "MOUNTAIN", "WIND", "SILENT", "LAST", "FIRST", "LONG",
    "ROAD", "HOME", "DREAM", "GLASS", "IRON", "NORTH", "SOUTH", "STAR", "MOON",
    "SEA", "TIME", "WATER", "WILD", "PAPER", "SONG", "KING", "BLUE", "EMPIRE",
)
"""Built-in title words of :func:`book_cover` (also used for printed text)."""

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
_HERSHEY = (
    cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_COMPLEX,
    cv2.FONT_HERSHEY_TRIPLEX,
)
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


# --------------------------------------------------------------------------- checks


def _check_rng(rng):
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")


def _check_size(value, name, minimum=MIN_SIZE_PX):
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
    if not ok or not minimum <= value <= MAX_SIZE_PX:
        raise ValueError(
            f"{name}: expected an integer number of px in [{minimum}, {MAX_SIZE_PX}], "
            f"got {value!r}"
        )
    return int(value)


def _check_contrast(value):
    try:
        c = float(value)
    except (TypeError, ValueError):
        c = float("nan")
    if isinstance(value, bool) or not 0.0 <= c <= 1.0:
        raise ValueError(f"contrast: expected a number in [0, 1], got {value!r}")
    return c


def _check_kind(kind, kinds):
    if not isinstance(kind, str) or kind not in kinds:
        raise ValueError(f"kind: expected one of {', '.join(kinds)}, got {kind!r}")
    return kind


def _check_title(title):
    if title is None:
        return None
    ok = isinstance(title, str) and title.strip() and title.isascii() and title.isprintable()
    if not ok:
        raise ValueError(
            f"title: expected None or a non-blank printable ASCII string, got {title!r}"
        )
    return title


# --------------------------------------------------------------------------- helpers


def _hsv(h_deg, s, v):
    """RGB (3,) float32 in [0, 255] of hue ``h_deg`` (degrees), saturation, value in [0, 1]."""
    k = (np.array([5.0, 3.0, 1.0]) + h_deg / 60.0) % 6.0
    rgb = v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return (255.0 * rgb).astype(np.float32)


def _luma(rgb):
    """Rec. 601 luma of RGB colour(s), same unit as the input."""
    return np.asarray(rgb, np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)


def _distinct_colours(rng, n, min_dist=110.0, min_luma=40.0):
    """``n`` random saturated colours (N, 3) float32, told apart in colour and in grey.

    Pairwise RGB distance >= ``min_dist`` and luma difference >= ``min_luma``
    (so that edges survive conversion to grey), when found within a bounded
    number of draws.
    """
    out = []
    for _ in range(80 * n):
        c = _hsv(rng.uniform(0.0, 360.0), rng.uniform(0.45, 1.0), rng.uniform(0.3, 1.0))
        if rng.random() < 0.12:
            c = np.full(3, 255.0 * rng.choice([0.08, 0.95]), np.float32)
        if all(np.linalg.norm(c - o) >= min_dist and abs(_luma(c) - _luma(o)) >= min_luma
               for o in out):
            out.append(c)
            if len(out) == n:
                break
    while len(out) < n:  # give up on the distance rules (tiny probability)
        out.append(_hsv(rng.uniform(0.0, 360.0), 0.8, 0.8))
    return np.stack(out)


def _noise(rng, h, w, cell_y, cell_x):
    """Smooth random field, float32 (h, w), std about 1, features about ``cell`` px."""
    gh = max(2, round(h / max(cell_y, 1.0)) + 1)
    gw = max(2, round(w / max(cell_x, 1.0)) + 1)
    grid = rng.standard_normal((gh, gw), dtype=np.float32)
    return cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)


def _fbm(rng, h, w, cell, octaves=4, aspect=1.0):
    """Fractal sum of :func:`_noise` octaves (cells halve, amplitudes halve), float32."""
    out = _noise(rng, h, w, cell, cell * aspect)
    amp = 1.0
    for _ in range(octaves - 1):
        cell, amp = cell / 2.0, amp / 2.0
        octave = _noise(rng, h, w, cell, cell * aspect)
        octave *= np.float32(amp)
        out += octave
    return out


def _grain(rng, h, w, sigma):
    """Fine white noise, float32 (h, w), uniform distribution of std ``sigma``."""
    u = rng.random((h, w), dtype=np.float32)
    u -= np.float32(0.5)
    u *= np.float32(sigma * math.sqrt(12.0))
    return u


def _to_u8(channels):
    """Three float32 (H, W) channels (R, G, B) -> C-contiguous uint8 (H, W, 3).

    Values are clipped to [0, 255] and rounded to the nearest integer. The
    channel arrays are clipped in place (they are temporaries).
    """
    u8 = [cv2.convertScaleAbs(np.maximum(c, np.float32(0.0), out=c)) for c in channels]
    return np.ascontiguousarray(cv2.merge(u8))


def _lerp(a, b, t):
    """Channels of ``a + t (b - a)``: colours ``a``, ``b`` (3,) or channel lists, ``t`` (H, W).

    Returns three new float32 (H, W) arrays.
    """
    out = []
    for c in range(3):
        ch = t * np.float32(b[c] - a[c])
        ch += a[c]
        out.append(ch)
    return out


def _lookup(colours, index):
    """uint8 (H, W, 3) image of palette ``colours`` (N, 3) at ``index`` (H, W), N <= 256."""
    idx = np.ascontiguousarray(index, dtype=np.uint8)
    lut = np.zeros((256, 3), np.uint8)
    lut[: len(colours)] = np.rint(np.clip(colours, 0, 255))
    return np.ascontiguousarray(cv2.merge([cv2.LUT(idx, lut[:, c].copy()) for c in range(3)]))


def _with_contrast(img, contrast):
    """Scale the deviations of uint8 ``img`` from its mean colour by ``contrast`` (rounded)."""
    if contrast == 1.0:
        return img
    mean = np.array(cv2.mean(img)[:3])
    m = np.hstack([contrast * np.eye(3), (1.0 - contrast) * mean[:, None]])
    return np.ascontiguousarray(cv2.transform(img, m))


def _fixed(points):
    """Float (N, 2) points -> int32 in cv2 fixed point (``_SHIFT`` fractional bits)."""
    return np.rint(np.asarray(points, np.float64) * _ONE).astype(np.int32)


def _colour(c):
    return tuple(float(x) for x in c)


def _fit_text(text, font, box_w, box_h, weight=0.09):
    """Font scale and thickness so that ``text`` fills at most ``box_w`` x ``box_h`` px."""
    (tw, th), base = cv2.getTextSize(text, font, 1.0, 1)
    scale = min(box_w / tw, box_h / (th + base))
    for _ in range(8):
        thick = max(1, round(weight * 10.0 * scale))
        (tw, th), base = cv2.getTextSize(text, font, scale, thick)
        if tw <= box_w and th + base <= box_h:
            break
        scale *= 0.92
    return scale, thick


def _put_centred(img, text, font, scale, thick, cx, y_top, box_h, colour):
    """Draw ``text`` centred on column ``cx``, vertically centred in a box from row ``y_top``."""
    (tw, th), _ = cv2.getTextSize(text, font, scale, thick)
    org = (round(cx - tw / 2.0), round(y_top + (box_h + th) / 2.0))
    cv2.putText(img, text, org, font, scale, _colour(colour), thick, _AA)


# --------------------------------------------------------------------------- book cover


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


# --------------------------------------------------------------------------- leaf


def leaf_texture(rng, width_px, height_px):
    """The upper surface of a leaf blade, filling the whole rectangle.

    **Orientation**: the midrib runs along the vertical centre line of the
    image (centred on ``x = (W - 1) / 2`` in pixel-centre coordinates), from
    the leaf **base at row 0** (widest midrib) to the **tip at row H - 1**
    (thinnest). Lateral veins leave the midrib at 30-60 degrees from the
    midrib's base-to-tip direction (so they run towards the edges and down
    towards the tip) and curve slightly towards the tip; thinner veins branch
    off them and a faint reticulate network fills the rest. Veins are lighter
    than the blade. The leaf outline is not known here: the caller masks it.

    Colour: with probability 0.80 green (hue 95-135 deg), 0.12 yellow-green
    (hue 72-95 deg) and 0.08 autumn orange (hue 18-38 deg); in the first two
    cases the mean colour has G as its largest channel, in the autumn case R.
    Low-frequency blotches vary brightness and hue, plus fine noise.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of all randomness.
    width_px, height_px : int
        Texture size ``W``, ``H``, px, in [16, 8192].

    Returns
    -------
    leaf : ndarray, shape (H, W, 3), uint8
        sRGB leaf texture, C-contiguous.

    Raises
    ------
    ValueError
        Size out of range or not an integer, ``rng`` not a Generator.
    """
    _check_rng(rng)
    w = _check_size(width_px, "width_px")
    h = _check_size(height_px, "height_px")
    base, alt, vein = _leaf_colours(rng)
    veins = _leaf_veins(rng, w, h)
    s = float(max(w, h))
    blotch = np.clip(0.5 + 0.35 * _fbm(rng, h, w, 0.25 * s, octaves=3), 0.0, 1.0)
    dist = cv2.distanceTransform((veins < 0.25).astype(np.uint8), cv2.DIST_L2, 3)
    puff = 1.0 - np.exp(-dist / np.float32(0.012 * s))
    shade = 0.88 + 0.12 * puff + 0.05 * _fbm(rng, h, w, 0.04 * s, octaves=2)
    blade = [ch * shade for ch in _lerp(base, alt, blotch)]
    grain, tint = _grain(rng, h, w, 2.5), _grain(rng, h, w, 1.5)
    img = _lerp(blade, vein, veins)
    return _to_u8([ch + grain + np.float32(k) * tint for ch, k in zip(img, (0.6, 1.0, 0.4),
                                                                      strict=True)])


def _leaf_colours(rng):
    """(blade, blotch, vein) RGB float32 colours."""
    u = rng.random()
    if u < 0.80:
        hue = rng.uniform(95.0, 135.0)
    elif u < 0.92:
        hue = rng.uniform(72.0, 95.0)
    else:
        hue = rng.uniform(18.0, 38.0)
    sat, val = rng.uniform(0.55, 0.85), rng.uniform(0.35, 0.65)
    base = _hsv(hue, sat, val)
    alt_hue = hue + rng.uniform(-14.0, -6.0) if hue > 60 else hue + rng.uniform(-8.0, 8.0)
    alt = _hsv(alt_hue, sat * rng.uniform(0.8, 1.0), val * rng.uniform(0.75, 1.2))
    vein = _hsv(hue - 12.0 if hue > 60 else hue + 6.0, sat * 0.55, min(1.0, val * 1.45 + 0.1))
    return base, alt, vein


def _leaf_veins(rng, w, h):
    """Vein intensity, float32 (h, w) in [0, 1]: 1 on the midrib and lateral veins."""
    mask = np.zeros((h, w), np.uint8)
    cx = (w - 1) / 2.0
    _draw_midrib(mask, cx, w, h)
    n = int(rng.integers(6, 11))
    rows = np.linspace(0.03, 0.9, n) * h + rng.uniform(-0.2, 0.2, n) * h / n
    offset = rng.uniform(0.0, 0.5) * h / n  # 0: opposite veins, > 0: alternate
    width0 = max(1.0, 0.006 * w)
    theta, bend = rng.uniform(33.0, 57.0), rng.uniform(12.0, 30.0)  # degrees, whole leaf
    for y0 in rows:
        for side in (-1.0, 1.0):
            y = y0 + (offset if side > 0 else 0.0)
            angle = np.clip(theta + rng.uniform(-3.0, 3.0), 30.0, 60.0)
            path = _vein_path(rng, cx, y, side, angle, bend + rng.uniform(-4.0, 4.0), w)
            _draw_tapered(mask, path, width0 * (1.0 - 0.4 * y / h), 230)
            _draw_branches(mask, rng, path, 0.6 * h / n, max(1.0, 0.4 * width0))
    veins = cv2.GaussianBlur(mask.astype(np.float32) / 255.0, (0, 0), max(0.6, 0.0015 * w))
    return np.maximum(veins, _areoles(rng, w, h))


def _areoles(rng, w, h):
    """Faint polygonal network of the finest veins (Voronoi cell edges), float32 (h, w)."""
    cell = 0.045 * max(w, h)
    n = max(4, round(w * h / cell**2))
    seeds = np.full((h, w), 255, np.uint8)
    seeds[rng.integers(0, h, n), rng.integers(0, w, n)] = 0
    _, labels = cv2.distanceTransformWithLabels(seeds, cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    edge = np.zeros((h, w), np.float32)
    edge[:, 1:] += labels[:, 1:] != labels[:, :-1]
    edge[1:, :] += labels[1:, :] != labels[:-1, :]
    edge = cv2.GaussianBlur(np.minimum(edge, 1.0), (0, 0), max(0.5, 0.001 * w))
    return 0.22 * np.minimum(1.0, 1.5 * edge)


def _draw_midrib(mask, cx, w, h):
    y = np.linspace(-0.01 * h, 1.01 * h, 64)
    half = 0.5 * w * (0.028 - 0.02 * y / h)
    pts = np.concatenate([np.stack([cx - half, y], 1), np.stack([cx + half, y], 1)[::-1]])
    cv2.fillPoly(mask, [_fixed(pts)], 255, _AA, _SHIFT)


def _vein_path(rng, cx, y0, side, angle_deg, bend_deg, w):
    """Points (24, 2) of a lateral vein from the midrib at row ``y0`` towards the edge.

    It leaves at ``angle_deg`` from the base-to-tip direction (+y) and turns
    by ``bend_deg`` towards the tip on its way to the edge.
    """
    theta0, bend = np.deg2rad(angle_deg), np.deg2rad(bend_deg)
    length = 0.55 * w / np.sin(theta0 - 0.5 * bend)
    s = np.linspace(0.0, 1.0, 24)
    theta = theta0 - bend * s**1.5 + 0.01 * rng.standard_normal(24).cumsum()
    ds = length / (len(s) - 1)
    x = cx + side * np.concatenate([[0.0], np.cumsum(np.sin(theta[:-1]) * ds)])
    y = y0 + np.concatenate([[0.0], np.cumsum(np.cos(theta[:-1]) * ds)])
    return np.stack([x, y], axis=1)


def _draw_tapered(mask, path, width, value):
    """Polyline ``path`` whose thickness falls linearly from ``width`` px to a third."""
    n = len(path) - 1
    for i in range(n):
        t = max(1, round(width * (1.0 - 0.66 * i / n)))
        seg = _fixed(path[i:i + 2])
        cv2.polylines(mask, [seg], False, value, t, _AA, _SHIFT)


def _draw_branches(mask, rng, path, length, width):
    """Thinner veins branching off a lateral vein at 40-70 degrees to either side."""
    d = np.diff(path, axis=0)
    for i in range(3, len(path) - 2, 3):
        direction = np.arctan2(d[i, 1], d[i, 0])
        for sign in (-1.0, 1.0):
            if rng.random() < 0.3:
                continue
            a = direction + sign * np.deg2rad(rng.uniform(40.0, 70.0))
            l_br = length * rng.uniform(0.4, 0.9)
            s = np.linspace(0.0, 1.0, 5)[:, None]
            curl = sign * 0.3 * s
            pts = path[i] + l_br * s * np.concatenate([np.cos(a + curl), np.sin(a + curl)], 1)
            cv2.polylines(mask, [_fixed(pts)], False, 150, max(1, round(width)), _AA, _SHIFT)


# --------------------------------------------------------------------------- surfaces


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


# --------------------------------------------------------------------------- patterns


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


def _rotated_coords(w, h, angle):
    yy = np.arange(h, dtype=np.float32)[:, None]
    xx = np.arange(w, dtype=np.float32)[None, :]
    ca, sa = np.float32(np.cos(angle)), np.float32(np.sin(angle))
    return xx * ca + yy * sa, yy * ca - xx * sa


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
