"""1-D edge search along contour normals (seed paper II-B), vectorised over all normals.

Each measurement line is sampled with bilinear interpolation (one ``cv2.remap`` for
all lines) and filtered with a derivative-of-Gaussian kernel; the edge is located to
sub-pixel precision by the centroid of the gradient around its peak. (The peak of
the smoothed gradient is biased: bilinear interpolation of an anti-aliased step is
a ramp of two slopes, and the peak leans to the steeper one -- 0.055 px for an edge
0.3 px from a pixel centre -- while the centroid of its derivative is the edge
itself, and smoothing with a symmetric kernel keeps the centroid. Measured on
anti-aliased steps at 0-70 deg: mean |error| 0.02-0.03 px, largest 0.07 px at
45 deg, where bilinear interpolation is least isotropic.)

Rule for several candidates on one line: among the local maxima of the gradient
with the expected polarity and a magnitude above ``threshold``, take the one that
maximises ``magnitude * exp(-t^2 / (2 sigma^2)) * max(ncc, 0)^4`` -- edge strength,
times the prior of the predicted position (``t`` the offset along the normal,
``sigma`` the predicted standard deviation of the contour along that normal),
times the likeness of the intensity profile across the candidate to the target
edge's own profile recorded at initialisation (normalised cross-correlation over
``profile_half_px`` each side, insensitive to gain and offset, so shadows keep it).
The profile term is what tells the target's edge from a shadow or clutter edge of
the same polarity running beside it. And where templates are given, the ratio of
the mean intensities beyond and before the candidate (over ``side_px``) must be
like the template's: ``exp(-(log r - log r_0)^2 / (2 * ratio_sigma^2))`` multiplies
the score. The ratio survives multiplicative shading (a shadow over both sides)
but not a change of what lies beyond the edge -- an occluder sliding over the
target has the target's interior on one side and itself on the other.
"""

from dataclasses import dataclass

import cv2
import numpy as np


def dog_kernel(sigma, step):
    """Derivative-of-Gaussian taps for samples ``step`` px apart, normalised so that a unit
    step edge gives a peak response of 1 (gray levels per gray level of step)."""
    half = int(np.ceil(3.5 * sigma / step))
    t = np.arange(-half, half + 1) * step
    g = np.exp(-0.5 * (t / sigma) ** 2)
    k = -t * g  # derivative of a Gaussian
    k = k / np.sum(k[t < 0])  # a unit step's response is the sum of one side's taps
    return k[::-1].astype(np.float32)  # correlation kernel for cv2.filter2D


def sample_lines(gray, points, normals, offsets):
    """Intensities along measurement lines.

    Parameters
    ----------
    gray : ndarray, (H, W), float32
    points : ndarray, (N, 2), px
        Line centres.
    normals : ndarray, (N, 2)
        Unit directions.
    offsets : ndarray, (M,), px
        Positions along each line.

    Returns
    -------
    profiles : ndarray, (N, M), float32
    inside : ndarray, (N, M), bool
        Whether each sample lies on the image (at least one pixel from the border).
    """
    mx = (points[:, 0:1] + offsets[None, :] * normals[:, 0:1]).astype(np.float32)
    my = (points[:, 1:2] + offsets[None, :] * normals[:, 1:2]).astype(np.float32)
    prof = cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    h, w = gray.shape
    inside = (mx >= 1) & (mx <= w - 2) & (my >= 1) & (my <= h - 2)
    return prof, inside


@dataclass
class EdgeSearch:
    """Edge detector along normals.

    Attributes
    ----------
    sigma : float
        Scale of the derivative of Gaussian, px.
    step : float
        Sample spacing along the lines, px.
    threshold : float
        Smallest gradient magnitude that counts as an edge, gray levels per unit
        step (the kernel is normalised to the step height).
    """

    sigma: float = 1.2
    step: float = 0.5
    threshold: float = 8.0

    def __post_init__(self):
        self._kernel = dog_kernel(self.sigma, self.step)[None, :]
        self._pad = self._kernel.shape[1] // 2

    def offsets(self, half_length):
        """Sample positions for lines reaching ``half_length`` px each way (plus the
        kernel's support)."""
        n = int(np.ceil(half_length / self.step)) + self._pad + 1
        return np.arange(-n, n + 1) * self.step

    def gradient(self, gray, points, normals, half_length):
        """Derivative of Gaussian along each line: ``(offsets (M,), g (N, M), inside (N, M))``."""
        t = self.offsets(half_length)
        prof, inside = sample_lines(gray, points, normals, t)
        g = cv2.filter2D(prof, -1, self._kernel, borderType=cv2.BORDER_REPLICATE)
        return t, g, inside

    profile_half_px: float = 4.0
    side_px: float = 3.0
    ratio_sigma: float = 0.25

    def log_ratios(self, gray, points, normals):
        """log(mean beyond / mean before) across the edges at ``points``, shape (N,)."""
        t = self.offsets(self.side_px + self.step)
        prof, _ = sample_lines(gray, points, normals, t)
        rows = np.arange(len(points))
        return self._log_ratio_at(prof, rows, np.full(len(points), len(t) // 2))

    def profile_offsets(self):
        """Positions (L,) px of a recorded edge profile, centred on the edge."""
        n = round(self.profile_half_px / self.step)
        return np.arange(-n, n + 1) * self.step

    def profiles(self, gray, points, normals):
        """Intensity profiles (N, L) across the edges at ``points`` (for :meth:`search`)."""
        prof, _ = sample_lines(gray, points, normals, self.profile_offsets())
        return prof

    def _ncc_at(self, prof, templates, r, c):
        """NCC (K,) of row ``r``'s template with the window of ``prof`` centred at ``c``
        (0 where the window does not fit)."""
        L = templates.shape[1]
        h = L // 2
        ok = (c - h >= 0) & (c + h < prof.shape[1])
        out = np.zeros(len(r))
        if not ok.any():
            return out
        win = np.lib.stride_tricks.sliding_window_view(prof, L, axis=1)[r[ok], c[ok] - h]
        a = win - win.mean(axis=1, keepdims=True)
        b = templates[r[ok]] - templates[r[ok]].mean(axis=1, keepdims=True)
        den = np.sqrt(np.sum(a * a, axis=1) * np.sum(b * b, axis=1))
        out[ok] = np.sum(a * b, axis=1) / np.maximum(den, 1e-6)
        return out

    def _log_ratio_at(self, prof, r, c):
        """log(mean beyond / mean before) over ``side_px`` around samples ``(r, c)``, (K,)."""
        w = max(1, round(self.side_px / self.step))
        M = prof.shape[1]
        cs = np.concatenate([np.zeros((prof.shape[0], 1)), np.cumsum(prof, axis=1,
                                                                    dtype=np.float64)], axis=1)
        lo_a, lo_b = np.clip(c - w, 0, M), np.clip(c, 0, M)
        hi_a, hi_b = np.clip(c + 1, 0, M), np.clip(c + 1 + w, 0, M)
        before = (cs[r, lo_b] - cs[r, lo_a]) / np.maximum(lo_b - lo_a, 1)
        beyond = (cs[r, hi_b] - cs[r, hi_a]) / np.maximum(hi_b - hi_a, 1)
        return np.log((beyond + 1.0) / (before + 1.0))

    def search(self, gray, points, normals, half_length, polarity=None, sigma_prior=None,
               templates=None, log_ratios=None):
        """Find one edge per line.

        Parameters
        ----------
        gray : ndarray, (H, W), float32
        points, normals : ndarray, (N, 2)
        half_length : ndarray (N,) or float, px
            How far to look on each side of each point.
        polarity : ndarray (N,) of +-1, optional
            Expected sign of the gradient along the normal; None accepts both.
        sigma_prior : ndarray (N,) or float, optional
            Predicted standard deviation along the normal, px (default: no prior).
        templates : ndarray (N, L), optional
            The edges' own profiles (:meth:`profiles` at initialisation).
        log_ratios : ndarray (N,), optional
            The edges' own intensity log-ratios (:meth:`log_ratios` at initialisation).

        Returns
        -------
        offset : ndarray, (N,), px
            Sub-pixel position of the chosen edge along the normal (NaN if none).
        strength : ndarray, (N,)
            Its gradient magnitude (0 if none).
        """
        half = np.broadcast_to(np.asarray(half_length, dtype=np.float64), (len(points),))
        t = self.offsets(float(half.max()) + (self.profile_half_px if templates is not None
                                               else 0.0))
        prof, inside = sample_lines(gray, points, normals, t)
        g = cv2.filter2D(prof, -1, self._kernel, borderType=cv2.BORDER_REPLICATE)
        p = g if polarity is None else g * polarity[:, None]
        if polarity is None:
            p = np.abs(g)
        peak = np.zeros_like(p, dtype=bool)
        peak[:, 1:-1] = (p[:, 1:-1] > p[:, :-2]) & (p[:, 1:-1] >= p[:, 2:])
        peak &= (p > self.threshold) & inside & (np.abs(t)[None, :] <= half[:, None])
        r, c = np.nonzero(peak)  # candidates only: the likeness terms cost per sample
        score_k = p[r, c].astype(np.float64)
        if sigma_prior is not None:
            s = np.broadcast_to(np.asarray(sigma_prior, dtype=np.float64), (len(points),))
            score_k *= np.exp(-0.5 * (t[c] / s[r]) ** 2)
        if templates is not None:
            score_k *= np.clip(self._ncc_at(prof, templates, r, c), 0.0, None) ** 4
        if log_ratios is not None:
            score_k *= np.exp(-0.5 * ((self._log_ratio_at(prof, r, c) - log_ratios[r])
                                      / self.ratio_sigma) ** 2)
        score = np.zeros(p.shape)
        score[r, c] = score_k
        j = np.argmax(score, axis=1)
        rows = np.arange(len(points))
        found = score[rows, j] > 0
        offset = np.where(found, self._centroid(p, t, j), np.nan)
        return offset, np.where(found, p[rows, j], 0.0)

    def _centroid(self, p, t, j, iterations=3):
        """Sub-pixel edge: start from a parabola through the peak ``j`` of each row, then
        move to the centroid of the positive gradient within ``2.5 sigma`` (fractional
        weights at the window's ends), a few times."""
        rows = np.arange(len(p))
        jj = np.clip(j, 1, len(t) - 2)
        a, b, c = p[rows, jj - 1], p[rows, jj], p[rows, jj + 1]
        den = a - 2 * b + c
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(den < 0, 0.5 * (a - c) / den, 0.0)
        t0 = t[jj] + self.step * np.clip(frac, -0.5, 0.5)
        radius = 2.5 * self.sigma
        # only the samples that can fall in the window: +-(radius + a step) around j
        k = np.arange(-int(np.ceil(radius / self.step)) - 2, int(np.ceil(radius / self.step)) + 3)
        idx = np.clip(jj[:, None] + k[None, :], 0, len(t) - 1)
        inside = (jj[:, None] + k[None, :] >= 0) & (jj[:, None] + k[None, :] < len(t))
        pos = np.clip(np.take_along_axis(p, idx, axis=1), 0.0, None) * inside
        tw = t[idx]
        for _ in range(iterations):
            w = np.clip((radius - np.abs(tw - t0[:, None])) / self.step + 0.5, 0.0, 1.0)
            gw = pos * w
            total = gw.sum(axis=1)
            t0 = np.where(total > 0, np.sum(gw * tw, axis=1) / np.maximum(total, 1e-12), t0)
        return t0
