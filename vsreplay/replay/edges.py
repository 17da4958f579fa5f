"""1-D edge search along contour normals (seed paper II-B), compiled with numba.

Each measurement line is sampled with exact bilinear interpolation (image border
replicated) and filtered with a derivative-of-Gaussian kernel; the edge is located to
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

Why compiled: the search runs 3-5 times a frame on ~128 lines of ~60 samples. As
vectorised NumPy it was ~25 array calls of small arrays, each paying NumPy's call
overhead; one compiled loop over lines and samples does the same work without it.
``tests/edge_reference.py`` keeps the vectorised NumPy form as the reference the kernel
is tested against.
"""

from dataclasses import dataclass, field

import numba
import numpy as np

_EMPTY1 = np.zeros(0)
_EMPTY2 = np.zeros((0, 0))


def dog_kernel(sigma, step):
    """Derivative-of-Gaussian taps for samples ``step`` px apart, normalised so that a unit
    step edge gives a peak response of 1 (gray levels per gray level of step).

    Returns
    -------
    ndarray, (2 half + 1,), float64
        Correlation taps: ``g[j] = sum_k taps[k] * profile[j + k - half]``.
    """
    half = int(np.ceil(3.5 * sigma / step))
    t = np.arange(-half, half + 1) * step
    g = np.exp(-0.5 * (t / sigma) ** 2)
    k = -t * g  # derivative of a Gaussian
    k = k / np.sum(k[t < 0])  # a unit step's response is the sum of one side's taps
    return k[::-1].copy()


@numba.njit(cache=True)
def _bilinear(gray, x, y):
    """Bilinear interpolation of ``gray`` at ``(x, y)`` px (pixel centres at integers), the
    border replicated; NaN at a NaN coordinate (no edge is found there)."""
    if x != x or y != y:  # NaN: int() of it would index anywhere
        return np.nan
    h, w = gray.shape
    x = min(max(x, 0.0), w - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    x0 = min(int(x), w - 2)
    y0 = min(int(y), h - 2)
    fx, fy = x - x0, y - y0
    top = np.float64(gray[y0, x0]) * (1.0 - fx) + np.float64(gray[y0, x0 + 1]) * fx
    bottom = np.float64(gray[y0 + 1, x0]) * (1.0 - fx) + np.float64(gray[y0 + 1, x0 + 1]) * fx
    return top * (1.0 - fy) + bottom * fy


@numba.njit(cache=True)
def _sample_lines(gray, points, normals, offsets):
    n, m = len(points), len(offsets)
    h, w = gray.shape
    prof = np.empty((n, m))
    inside = np.empty((n, m), np.bool_)
    for i in range(n):
        for j in range(m):
            x = points[i, 0] + offsets[j] * normals[i, 0]
            y = points[i, 1] + offsets[j] * normals[i, 1]
            prof[i, j] = _bilinear(gray, x, y)
            inside[i, j] = (x >= 1.0) and (x <= w - 2.0) and (y >= 1.0) and (y <= h - 2.0)
    return prof, inside


def sample_lines(gray, points, normals, offsets):
    """Intensities along measurement lines.

    Parameters
    ----------
    gray : ndarray, (H, W), uint8 or float32
    points : ndarray, (N, 2), px
        Line centres.
    normals : ndarray, (N, 2)
        Unit directions.
    offsets : ndarray, (M,), px
        Positions along each line.

    Returns
    -------
    profiles : ndarray, (N, M), float64
    inside : ndarray, (N, M), bool
        Whether each sample lies on the image (at least one pixel from the border).
    """
    return _sample_lines(_image(gray), _f64(points), _f64(normals), _f64(offsets))


@numba.njit(cache=True)
def _filter_clamped(prof, taps, j):
    """One output of :func:`_filter_row` where a tap reads past an end of ``prof`` (the
    border replicated)."""
    m, pad = len(prof), len(taps) // 2
    s = 0.0
    for q in range(len(taps)):
        s += taps[q] * prof[min(max(j + q - pad, 0), m - 1)]
    return s


@numba.njit(cache=True)
def _filter_row(prof, taps, out, lo=0, hi=-1):
    """Correlate one profile with ``taps`` (border replicated) into ``out[lo:hi + 1]``
    (``hi = -1``: to the end).

    Each output is the sum of its taps in tap order (no fastmath: the result does not
    depend on the CPU's vector width); the interior, where no tap needs the border, is
    summed eight outputs at a time (then four, then one) with one accumulator each, so
    that the additions of different outputs overlap instead of waiting on one chain:
    the same sums to the bit, 1.5x faster."""
    m, k = len(prof), len(taps)
    pad = k // 2
    if hi < 0:
        hi = m - 1
    a, b = max(lo, pad), min(hi, m - pad - 1)  # the interior part of [lo, hi]
    for j in range(lo, min(a, hi + 1)):
        out[j] = _filter_clamped(prof, taps, j)
    for j in range(max(b + 1, a, lo), hi + 1):
        out[j] = _filter_clamped(prof, taps, j)
    j = a
    while j + 7 <= b:
        _filter_block8(prof, taps, out, j - pad, j)
        j += 8
    while j + 3 <= b:
        s0 = s1 = s2 = s3 = 0.0
        for q in range(k):
            t, i = taps[q], j + q - pad
            s0 += t * prof[i]
            s1 += t * prof[i + 1]
            s2 += t * prof[i + 2]
            s3 += t * prof[i + 3]
        out[j], out[j + 1], out[j + 2], out[j + 3] = s0, s1, s2, s3
        j += 4
    while j <= b:
        s = 0.0
        for q in range(k):
            s += taps[q] * prof[j + q - pad]
        out[j] = s
        j += 1


@numba.njit(cache=True)
def _filter_block8(prof, taps, out, first, j):
    """Outputs ``out[j:j + 8]`` of :func:`_filter_row`, the first reading ``prof[first:]``."""
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
    for q in range(len(taps)):
        t, i = taps[q], first + q
        s0 += t * prof[i]
        s1 += t * prof[i + 1]
        s2 += t * prof[i + 2]
        s3 += t * prof[i + 3]
        s4 += t * prof[i + 4]
        s5 += t * prof[i + 5]
        s6 += t * prof[i + 6]
        s7 += t * prof[i + 7]
    out[j], out[j + 1], out[j + 2], out[j + 3] = s0, s1, s2, s3
    out[j + 4], out[j + 5], out[j + 6], out[j + 7] = s4, s5, s6, s7


@numba.njit(cache=True)
def _ncc(prof, c, template):
    """NCC of ``template`` (L,) with the window of ``prof`` centred at ``c`` (0 where the
    window does not fit)."""
    n = len(template)
    h = n // 2
    if c - h < 0 or c + h >= len(prof):
        return 0.0
    ma = 0.0
    mb = 0.0
    for q in range(n):
        ma += prof[c - h + q]
        mb += template[q]
    ma /= n
    mb /= n
    ab = 0.0
    aa = 0.0
    bb = 0.0
    for q in range(n):
        a = prof[c - h + q] - ma
        b = template[q] - mb
        ab += a * b
        aa += a * a
        bb += b * b
    return ab / max(np.sqrt(aa * bb), 1e-6)


@numba.njit(cache=True)
def _log_ratio(prof, c, w):
    """log(mean beyond / mean before) over ``w`` samples each side of sample ``c``."""
    m = len(prof)
    before = 0.0
    nb = 0
    for j in range(max(c - w, 0), min(c, m)):
        before += prof[j]
        nb += 1
    beyond = 0.0
    na = 0
    for j in range(min(c + 1, m), min(c + 1 + w, m)):
        beyond += prof[j]
        na += 1
    return np.log((beyond / max(na, 1) + 1.0) / (before / max(nb, 1) + 1.0))


@numba.njit(cache=True)
def _centroid(p, t, j, step, sigma, iterations):
    """Sub-pixel edge on one line: a parabola through the peak ``j``, then the centroid of
    the positive gradient within ``2.5 sigma`` of it (fractional weights at the window's
    ends), ``iterations`` times."""
    m = len(t)
    jj = min(max(j, 1), m - 2)
    a, b, c = p[jj - 1], p[jj], p[jj + 1]
    den = a - 2.0 * b + c
    frac = 0.5 * (a - c) / den if den < 0 else 0.0
    t0 = t[jj] + step * min(max(frac, -0.5), 0.5)
    radius = 2.5 * sigma
    reach = int(np.ceil(radius / step)) + 2
    lo, hi = max(jj - reach, 0), min(jj + reach + 1, m)
    for _ in range(iterations):
        total = 0.0
        moment = 0.0
        for q in range(lo, hi):
            w = min(max((radius - abs(t[q] - t0)) / step + 0.5, 0.0), 1.0)
            g = max(p[q], 0.0) * w
            total += g
            moment += g * t[q]
        if total > 0:
            t0 = moment / max(total, 1e-12)
    return t0


@numba.njit(cache=True)
def _sample_inside(gray, point, normal, t, first, last, prof, inside):
    """:func:`_bilinear` of ``gray`` at ``point + t[j] normal`` into ``prof[j]`` and
    ``inside[j] = True`` for ``j`` in ``[first, last]``, when both ends of that part of
    the line are at least a pixel inside the image (so is every sample between: ``t``
    (T,) px is monotonic, the search's ``arange * step``, and so are the rounded
    positions); there ``_bilinear``'s clamps change nothing, and the same arithmetic
    gives the same numbers. False (nothing written) otherwise, or where a coordinate is
    NaN."""
    h, w = gray.shape
    for j in (first, last):
        x = point[0] + t[j] * normal[0]
        y = point[1] + t[j] * normal[1]
        if not ((x >= 1.0) and (x <= w - 2.0) and (y >= 1.0) and (y <= h - 2.0)):
            return False
    for j in range(first, last + 1):
        x = point[0] + t[j] * normal[0]
        y = point[1] + t[j] * normal[1]
        x0, y0 = int(x), int(y)
        fx, fy = x - x0, y - y0
        top = np.float64(gray[y0, x0]) * (1.0 - fx) + np.float64(gray[y0, x0 + 1]) * fx
        bottom = (np.float64(gray[y0 + 1, x0]) * (1.0 - fx)
                  + np.float64(gray[y0 + 1, x0 + 1]) * fx)
        prof[j] = top * (1.0 - fy) + bottom * fy
        inside[j] = True
    return True


@numba.njit(cache=True)
def _search(gray, points, normals, half, t, taps, polarity, sigma_prior, templates,
            log_ratios, threshold, ratio_sigma, side_w, step, sigma):
    """The whole search (see :meth:`EdgeSearch.search`); empty optional arrays mean "not
    given"."""
    n, m = len(points), len(t)
    h, w = gray.shape
    offset = np.full(n, np.nan)
    strength = np.zeros(n)
    prof = np.empty(m)
    inside = np.empty(m, np.bool_)
    g = np.empty(m)
    pad = len(taps) // 2
    reach = int(np.ceil(2.5 * sigma / step)) + 3  # the centroid's window, and a sample
    # samples beyond the gradient's range: under its taps, and under the template and
    # ratio windows of a candidate (which sit `reach` inside that range)
    extra = max(pad, templates.shape[1] // 2 - reach, side_w - reach)
    for i in range(n):
        # only what line i needs: its gradient within `reach` of |t| <= half[i] (all
        # that a candidate, its parabola and its centroid read), and the samples under
        # those taps and windows
        lo, hi = 0, m - 1
        while lo < hi and t[lo] < -half[i] - reach * step:
            lo += 1
        while hi > lo and t[hi] > half[i] + reach * step:
            hi -= 1
        first, last = max(lo - extra, 0), min(hi + extra, m - 1)
        if not _sample_inside(gray, points[i], normals[i], t, first, last, prof, inside):
            for j in range(first, last + 1):
                x = points[i, 0] + t[j] * normals[i, 0]
                y = points[i, 1] + t[j] * normals[i, 1]
                prof[j] = _bilinear(gray, x, y)
                inside[j] = (x >= 1.0) and (x <= w - 2.0) and (y >= 1.0) and (y <= h - 2.0)
        _filter_row(prof, taps, g, lo, hi)
        for j in range(lo, hi + 1):
            g[j] = g[j] * polarity[i] if len(polarity) else abs(g[j])
        best, best_j = 0.0, -1
        for j in range(max(lo, 1), min(hi, m - 2) + 1):
            if not (g[j] > g[j - 1] and g[j] >= g[j + 1] and g[j] > threshold and inside[j]
                    and abs(t[j]) <= half[i]):
                continue
            score = g[j]
            if len(sigma_prior):
                score *= np.exp(-0.5 * (t[j] / sigma_prior[i]) ** 2)
            if score <= best:  # the likeness factors are <= 1: it cannot win
                continue
            if templates.shape[0]:
                score *= max(_ncc(prof, j, templates[i]), 0.0) ** 4
            if len(log_ratios):
                d = (_log_ratio(prof, j, side_w) - log_ratios[i]) / ratio_sigma
                score *= np.exp(-0.5 * d * d)
            if score > best:
                best, best_j = score, j
        if best_j >= 0:
            offset[i] = _centroid(g, t, best_j, step, sigma, 3)
            strength[i] = g[best_j]
    return offset, strength


def _f64(a):
    return np.ascontiguousarray(a, dtype=np.float64)


def _image(gray):
    """The image as a C-contiguous 2-D uint8 or float32 array (the kernels are compiled
    for both; a uint8 image is read as is, without a float copy)."""
    gray = np.asarray(gray)
    if gray.dtype != np.uint8:
        gray = gray.astype(np.float32, copy=False)
    gray = np.ascontiguousarray(gray)
    if gray.ndim != 2 or min(gray.shape) < 2:
        raise ValueError(f"gray: expected a 2-D image of at least 2x2, got shape {gray.shape}")
    return gray


def _per_line(value, n):
    """``value`` as a contiguous float64 array (n,): a scalar repeated, or an array of n."""
    if np.ndim(value) == 0:
        return np.full(n, float(value))
    value = _f64(value)
    if value.shape != (n,):
        raise ValueError(f"expected a scalar or shape ({n},), got shape {value.shape}")
    return value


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
    profile_half_px : float
        Half-width of a recorded edge profile, px.
    side_px : float
        Length each side of an edge over which the intensity ratio is taken, px.
    ratio_sigma : float
        Tolerance of the log intensity ratio (dimensionless).
    """

    sigma: float = 1.2
    step: float = 0.5
    threshold: float = 8.0
    profile_half_px: float = 4.0
    side_px: float = 3.0
    ratio_sigma: float = 0.25
    _taps: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self._taps = dog_kernel(self.sigma, self.step)
        self._pad = len(self._taps) // 2
        self._side_w = max(1, round(self.side_px / self.step))
        self._offsets = {}

    def offsets(self, half_length):
        """Sample positions (M,) px for lines reaching ``half_length`` px each way (plus
        the kernel's support)."""
        n = int(np.ceil(half_length / self.step)) + self._pad + 1
        if n not in self._offsets:  # a handful of lengths recur frame after frame
            t = np.arange(-n, n + 1) * self.step
            t.flags.writeable = False  # shared by every search of this length
            self._offsets[n] = t
        return self._offsets[n]

    def gradient(self, gray, points, normals, half_length):
        """Derivative of Gaussian along each line: ``(offsets (M,), g (N, M), inside (N, M))``."""
        t = self.offsets(half_length)
        prof, inside = sample_lines(gray, points, normals, t)
        g = np.empty_like(prof)
        last = prof.shape[1] - 1
        for row, out in zip(prof, g, strict=True):
            # the bounds given: an omitted argument sends each call through numba's slow
            # dispatch (0.4 ms a line, 50 ms a tracker's start)
            _filter_row(row, self._taps, out, 0, last)
        return t, g, inside

    def log_ratios(self, gray, points, normals):
        """log(mean beyond / mean before) across the edges at ``points``, shape (N,)."""
        t = self.offsets(self.side_px + self.step)
        prof, _ = sample_lines(gray, points, normals, t)
        return np.array([_log_ratio(row, len(t) // 2, self._side_w) for row in prof])

    def profile_offsets(self):
        """Positions (L,) px of a recorded edge profile, centred on the edge."""
        n = round(self.profile_half_px / self.step)
        return np.arange(-n, n + 1) * self.step

    def profiles(self, gray, points, normals):
        """Intensity profiles (N, L) across the edges at ``points`` (for :meth:`search`)."""
        return sample_lines(gray, points, normals, self.profile_offsets())[0]

    def search(self, gray, points, normals, half_length, polarity=None, sigma_prior=None,
               templates=None, log_ratios=None):
        """Find one edge per line.

        Parameters
        ----------
        gray : ndarray, (H, W), uint8 or float32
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
        n = len(points)
        points, normals = _f64(points), _f64(normals)
        if points.shape != (n, 2) or normals.shape != (n, 2):
            raise ValueError(f"points and normals: expected shape (N, 2) each, got "
                             f"{points.shape} and {normals.shape}")
        if templates is not None and (np.ndim(templates) != 2 or len(templates) != n):
            raise ValueError(f"templates: expected shape ({n}, L), got {np.shape(templates)}")
        half = _per_line(half_length, n)
        t = self.offsets(float(half.max()) + (self.profile_half_px if templates is not None
                                               else 0.0))
        return _search(
            _image(gray), points, normals, half, t, self._taps,
            _EMPTY1 if polarity is None else _per_line(polarity, n),
            _EMPTY1 if sigma_prior is None else _per_line(sigma_prior, n),
            _EMPTY2 if templates is None else _f64(templates),
            _EMPTY1 if log_ratios is None else _per_line(log_ratios, n),
            float(self.threshold), float(self.ratio_sigma), int(self._side_w),
            float(self.step), float(self.sigma))
