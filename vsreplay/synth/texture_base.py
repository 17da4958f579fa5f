"""What the procedural textures share: argument checks, colours, noise, cv2 drawing, text."""

import math

import cv2
import numpy as np

MIN_SIZE_PX = 16
"""Smallest accepted width or height, px."""

MAX_SIZE_PX = 8192
"""Largest accepted width or height, px."""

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

_HERSHEY = (
    cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_COMPLEX,
    cv2.FONT_HERSHEY_TRIPLEX,
)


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


def _rotated_coords(w, h, angle):
    yy = np.arange(h, dtype=np.float32)[:, None]
    xx = np.arange(w, dtype=np.float32)[None, :]
    ca, sa = np.float32(np.cos(angle)), np.float32(np.sin(angle))
    return xx * ca + yy * sa, yy * ca - xx * sa
