"""Leaf blades: midrib, lateral veins and their branches, a reticulate network, blotches."""

import cv2
import numpy as np

from vsreplay.synth.texture_base import (
    _AA,
    _SHIFT,
    _check_rng,
    _check_size,
    _fbm,
    _fixed,
    _grain,
    _hsv,
    _lerp,
    _to_u8,
)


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
