"""Image-moment servoing with moment invariants (Tahri & Chaumette 2003; Chaumette 2004).

The six features of a planar region, all in **normalised** image coordinates::

    s = (x_n, y_n, a_n, c_1, c_2, α)

* ``x_n, y_n, a_n``: area and centroid features (:func:`vsreplay.features.moments.
  normalized_features`, ``a_n = Z* sqrt(a*/a)``), mainly for ``v_x, v_y, v_z``;
* ``c_1, c_2``: two invariants to 2-D translation, 2-D rotation and scale, for ``ω_x, ω_y``::

      c_1 = I_1 / I_2,   I_1 = μ20 μ02 - μ11²,   I_2 = (μ20 - μ02)² + 4 μ11²
      c_2 = I_3 / I_4,   I_3 = (μ30 - 3 μ12)² + (3 μ21 - μ03)²,
                         I_4 = (μ30 + μ12)² + (μ21 + μ03)²

  Hu-type invariants of the kind Tahri & Chaumette 2003 use (their exact pair could not
  be checked against the paper's text); the ratios are ViSP's ``vpMomentCInvariant``
  ``C1`` (there ``I_1`` has the opposite sign: ``C1 = -c_1``) and ``C2``. ``c_1`` needs
  a region that is not isotropic (``I_2 > 0``), ``c_2`` one that is not centrally
  symmetric (``I_4 > 0``); check the conditioning of the 6x6 matrix at the desired pose
  on the actual target;
* ``α = ½ atan2(2 μ11, μ20 - μ02)``: the orientation, for ``ω_z``.

A centrally symmetric region (a rectangle, an ellipse) has no odd-order centred moments:
``I_3 = I_4 = 0`` and ``c_2`` is 0/0. Tahri & Chaumette 2005 ("Point-based and region-based
image moments for visual servoing of planar objects", IEEE T-RO 21(6) 1116-1127) give
other pairs for ``ω_x, ω_y``, as ViSP implements them (``vpMomentCInvariant``: ``Px``,
``Py``, ``Sx``, ``Sy``; their matrices in ``vpFeatureMomentCInvariant``; lagadic/visp at
commit efb30f0; the formulas below are written from ViSP's, as only the paper's first page
could be read here). With ``T = μ20 + μ02``, ``a = m00``, ``c_a = μ20 - μ02``,
``s_a = 2 μ11`` (so ``I_2 = c_a² + s_a²``), ``c_b = μ03 - 3 μ21``, ``s_b = μ30 - 3 μ12``
(so ``I_3 = c_b² + s_b²``), ``c_d = c_a² - s_a²``, ``s_d = 2 c_a s_a``::

    pair "p":  P_x = I_2 / T²,   P_y = a I_3 / T³
    pair "s":  S_x = √a (c_b c_d + s_b s_d) / (I_2 T^(3/2)),
               S_y = √a (s_b c_d - c_b s_d) / (I_2 T^(3/2))

(ViSP's ``K = I_2 T^(3/2) / √a``). ViSP's documentation: the ``c`` or ``p`` pairs for
non-symmetric objects, the ``s`` pair for symmetric ones. ``P_y`` is quadratic in the
third-order moments, so at a centrally symmetric view it is 0 with a zero gradient (its
interaction row vanishes) and ``P_x`` alone reacts to ``ω_x, ω_y`` only through the
centroid's offset: the ``p`` pair does not serve a symmetric target. ``S_x, S_y`` are
linear in the third-order moments: 0 at a symmetric view, with a gradient that is not.
They are invariant to translation and scale but not to rotation: ``S_x + i S_y`` turns by
``-φ`` when the region turns by ``φ`` (``|S|² = P_y``); α takes care of ``ω_z``. All three
pairs need the centred moments up to order 3 only (ViSP asks for order 5 because it computes
all its invariants at once). :func:`invariant_pair` picks ``"c"`` or ``"s"`` at the desired
view (``"s"`` for a centrally or mirror symmetric one); with ``"s"`` the servo law keeps the
orientation α modulo π (α and α + π are the same view of a centrally symmetric region).
Limit: the perspective image of an ellipse is an ellipse, so ``S_x = S_y = 0`` (and
``P_y = 0``) at every pose, with zero rows: no pair here controls ``ω_x, ω_y`` for an
elliptic (or circular) target.

Interaction matrices are exact for a planar region of any orientation, with the plane
``1/Z = A x + B y + C`` in the current camera frame (Chaumette 2004): from the
matrix of each raw moment ``m_ij`` (which needs the moments up to order ``i + j + 1``),
then by the chain rule for the centred moments, the invariants and α. Convention:
``ds/dt = L @ v`` for the body twist ``v`` (m/s, rad/s) of the current camera in its
own frame.
"""

from math import comb, factorial

import numpy as np

from vsreplay.features.moments import normalized_features
from vsreplay.geometry import _check
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.geometry.homography import plane_in_camera

# Pixels = normalised coordinates: lets normalized_features take the polygon as it is.
_NORMALISED = PinholeCamera(1.0, 1.0, 0.0, 0.0, 1, 1)
INVARIANT_ORDER = 3  # the highest order of centred moment the features use (every pair)
PAIRS = ("c", "p", "s")  # (c_1, c_2), (P_x, P_y), (S_x, S_y): module docstring
# invariant_pair: a desired view whose central or mirror asymmetry (unitless, see asymmetry)
# is below this is symmetric, and gets the pair "s"
SYMMETRY_THRESHOLD = 1e-3


def _polygon(xy):
    p = _check.finite(xy, (None, 2), "xy")
    if p.shape[0] < 3:
        raise ValueError(f"xy: expected at least 3 vertices, got {p.shape[0]}")
    return p


def _order(order):
    if int(order) != order or order < 0:
        raise ValueError(f"order: expected an integer >= 0, got {order!r}")
    return int(order)


def _raw_moments(p, order):
    """Signed raw moments of a polygon (orientation sign kept), shape (order+1, order+1)."""
    x, y = p[:, 0], p[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    c = x * y1 - x1 * y  # twice the signed area of the triangle (0, P_k, P_k+1)
    xp = np.stack([x**k for k in range(order + 1)])
    x1p = np.stack([x1**k for k in range(order + 1)])
    yp = np.stack([y**k for k in range(order + 1)])
    y1p = np.stack([y1**k for k in range(order + 1)])
    m = np.zeros((order + 1, order + 1))
    for n in range(order + 1):
        for i in range(n + 1):
            j = n - i
            total = np.zeros_like(c)
            # Triangle (0, P_k, P_k+1) as u P_k + w P_k+1: ∫ u^a w^b = a! b! / (a + b + 2)!
            for s in range(i + 1):
                for t in range(j + 1):
                    k = comb(i, s) * comb(j, t) * factorial(s + t) * factorial(n - s - t)
                    total += k * xp[s] * x1p[i - s] * yp[t] * y1p[j - t]
            m[i, j] = (c * total).sum() / factorial(n + 2)
    return m


def polygon_raw_moments(xy, order):
    """Raw moments ``m_ij = ∫∫ x^i y^j dx dy`` of a polygon, exact (Green's theorem).

    Parameters
    ----------
    xy : array_like, shape (N, 2), float, N >= 3
        Vertices (the last joins the first), any length unit ``L``; clockwise or not.
    order : int
        Highest order ``i + j`` computed.

    Returns
    -------
    m : ndarray, shape (order + 1, order + 1), float64
        ``m[i, j]`` in ``L^(i+j+2)`` for ``i + j <= order``, 0 elsewhere; signed as for a
        positive area (independent of the vertex order).

    Raises
    ------
    ValueError
        Bad shape, fewer than 3 vertices, non-finite values, zero area, bad ``order``.
    """
    p = _polygon(xy)
    order = _order(order)
    m = _raw_moments(p, order)
    scale = np.abs(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]).sum()
    if scale == 0.0 or abs(m[0, 0]) <= 1e-14 * scale:
        raise ValueError(f"xy: expected a polygon of non-zero area, got area {m[0, 0]}")
    return m * np.sign(m[0, 0])


def polygon_centred_moments(xy, order):
    """Centred moments ``μ_ij = ∫∫ (x - x_g)^i (y - y_g)^j dx dy`` of a polygon, exact.

    Computed as raw moments of the polygon moved to its centroid (no cancellation).

    Parameters
    ----------
    xy : array_like, shape (N, 2), float, N >= 3
    order : int

    Returns
    -------
    mu : ndarray, shape (order + 1, order + 1), float64
        ``L^(i+j+2)``; ``mu[1, 0] = mu[0, 1] = 0`` up to rounding.
    """
    p = _polygon(xy)
    m = polygon_raw_moments(p, max(_order(order), 1))
    g = np.array([m[1, 0], m[0, 1]]) / m[0, 0]
    mu = polygon_raw_moments(p - g, order)
    return mu


def plane_coefficients(obj2cam):
    """``(A, B, C)`` of the plane ``z = 0`` of an object frame: ``1/Z = A x + B y + C``.

    Parameters
    ----------
    obj2cam : array_like, shape (4, 4)
        Pose of the object (its plane ``z = 0`` holds the target) in the camera frame, m.

    Returns
    -------
    plane : ndarray, shape (3,), float64, 1/m
        ``n / d`` for the plane ``nᵀ X = d`` in the camera frame.
    """
    n, d = plane_in_camera(obj2cam)
    if abs(d) < 1e-12:
        raise ValueError(f"obj2cam: expected a plane not through the camera centre, got "
                         f"distance {d} m")
    return n / d


def _plane(plane):
    return _check.finite(plane, (3,), "plane")


def raw_moment_interaction_matrices(m, plane):
    """Interaction matrices of the raw moments of a planar region (Chaumette 2004).

    With ``1/Z = A x + B y + C`` on the region::

        L_vx = -i (A m_ij + B m_{i-1,j+1} + C m_{i-1,j}) - A m_ij
        L_vy = -j (A m_{i+1,j-1} + B m_ij + C m_{i,j-1}) - B m_ij
        L_vz = (i+j+3) (A m_{i+1,j} + B m_{i,j+1} + C m_ij) - C m_ij
        L_wx = (i+j+3) m_{i,j+1} + j m_{i,j-1}
        L_wy = -(i+j+3) m_{i+1,j} - i m_{i-1,j}
        L_wz = i m_{i-1,j+1} - j m_{i+1,j-1}

    Parameters
    ----------
    m : array_like, shape (K + 1, K + 1), float
        Raw moments up to order ``K >= 1`` (:func:`polygon_raw_moments`), normalised
        coordinates.
    plane : array_like, shape (3,), float, 1/m
        ``(A, B, C)`` (:func:`plane_coefficients`).

    Returns
    -------
    L : ndarray, shape (K, K, 6), float64
        ``L[i, j]`` for ``i + j <= K - 1``, zeros elsewhere. Columns per m/s (``v``: 1/m
        times the moment's unit) and per rad/s.
    """
    m = np.asarray(m, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] < 2:
        raise ValueError(f"m: expected shape (K + 1, K + 1) with K >= 1, got {m.shape}")
    A, B, C = _plane(plane)
    K = m.shape[0] - 1

    def g(i, j):
        return m[i, j] if i >= 0 and j >= 0 and i + j <= K else 0.0

    L = np.zeros((K, K, 6))
    for i in range(K):
        for j in range(K - i):
            n3 = i + j + 3
            L[i, j] = [
                -i * (A * g(i, j) + B * g(i - 1, j + 1) + C * g(i - 1, j)) - A * g(i, j),
                -j * (A * g(i + 1, j - 1) + B * g(i, j) + C * g(i, j - 1)) - B * g(i, j),
                n3 * (A * g(i + 1, j) + B * g(i, j + 1) + C * g(i, j)) - C * g(i, j),
                n3 * g(i, j + 1) + j * g(i, j - 1),
                -n3 * g(i + 1, j) - i * g(i - 1, j),
                i * g(i - 1, j + 1) - j * g(i + 1, j - 1),
            ]
    return L


def _centroid_rates(m, Lm):
    a = m[0, 0]
    xg, yg = m[1, 0] / a, m[0, 1] / a
    return xg, yg, (Lm[1, 0] - xg * Lm[0, 0]) / a, (Lm[0, 1] - yg * Lm[0, 0]) / a


def centred_moment_interaction_matrices(m, plane):
    """Interaction matrices of the centred moments, by the chain rule from the raw ones.

    ``μ_ij = Σ_kl C(i,k) C(j,l) (-x_g)^(i-k) (-y_g)^(j-l) m_kl``, so
    ``L_μij = Σ_kl C(i,k) C(j,l) (-x_g)^(i-k) (-y_g)^(j-l) L_mkl - i μ_{i-1,j} L_xg
    - j μ_{i,j-1} L_yg`` with ``L_xg = (L_m10 - x_g L_m00) / m00`` (and ``y_g`` likewise).

    Parameters
    ----------
    m : array_like, shape (K + 1, K + 1), float
        Raw moments up to order ``K >= 1``, normalised coordinates.
    plane : array_like, shape (3,), float, 1/m

    Returns
    -------
    L : ndarray, shape (K, K, 6), float64
        ``L[i, j]`` of ``μ_ij`` for ``i + j <= K - 1``, zeros elsewhere.
    """
    m = np.asarray(m, dtype=np.float64)
    Lm = raw_moment_interaction_matrices(m, plane)
    K = m.shape[0] - 1
    xg, yg, Lxg, Lyg = _centroid_rates(m, Lm)
    # Centred moments up to order K - 1 from the raw ones (normalised coordinates are small,
    # so the binomial expansion loses few digits).
    mu = np.zeros((K, K))
    L = np.zeros((K, K, 6))
    for i in range(K):
        for j in range(K - i):
            for k in range(i + 1):
                for l_ in range(j + 1):
                    w = comb(i, k) * comb(j, l_) * (-xg) ** (i - k) * (-yg) ** (j - l_)
                    mu[i, j] += w * m[k, l_]
                    L[i, j] += w * Lm[k, l_]
    for i in range(K):
        for j in range(K - i):
            if i > 0:
                L[i, j] -= i * mu[i - 1, j] * Lxg
            if j > 0:
                L[i, j] -= j * mu[i, j - 1] * Lyg
    return L


def _mu(mu):
    mu = np.asarray(mu, dtype=np.float64)
    if mu.ndim != 2 or mu.shape[0] != mu.shape[1] or mu.shape[0] < INVARIANT_ORDER + 1:
        raise ValueError(f"mu: expected shape (K + 1, K + 1) with K >= {INVARIANT_ORDER}, "
                         f"got {mu.shape}")
    return mu


def _invariants_and_gradients(mu):
    """``(c1, c2)`` and their gradients ``∂c/∂μ``, shape (2,) and (2, 4, 4)."""
    u20, u11, u02 = mu[2, 0], mu[1, 1], mu[0, 2]
    u30, u21, u12, u03 = mu[3, 0], mu[2, 1], mu[1, 2], mu[0, 3]
    I1 = u20 * u02 - u11**2
    I2 = (u20 - u02) ** 2 + 4.0 * u11**2
    a, b = u30 - 3.0 * u12, 3.0 * u21 - u03
    c, d = u30 + u12, u21 + u03
    I3 = a**2 + b**2
    I4 = c**2 + d**2
    if not (I2 > 0 and I4 > 0):
        raise ValueError(f"xy: expected a region neither isotropic nor centrally symmetric "
                         f"(I2 = {I2}, I4 = {I4} must be > 0)")
    g = np.zeros((2, 4, 4))
    # c1 = I1 / I2
    dI1 = {(2, 0): u02, (0, 2): u20, (1, 1): -2.0 * u11}
    dI2 = {(2, 0): 2.0 * (u20 - u02), (0, 2): -2.0 * (u20 - u02), (1, 1): 8.0 * u11}
    for key in dI1:
        g[0][key] = (dI1[key] * I2 - I1 * dI2[key]) / I2**2
    # c2 = I3 / I4
    dI3 = {(3, 0): 2.0 * a, (1, 2): -6.0 * a, (2, 1): 6.0 * b, (0, 3): -2.0 * b}
    dI4 = {(3, 0): 2.0 * c, (1, 2): 2.0 * c, (2, 1): 2.0 * d, (0, 3): 2.0 * d}
    for key in dI3:
        g[1][key] = (dI3[key] * I4 - I3 * dI4[key]) / I4**2
    return np.array([I1 / I2, I3 / I4]), g


def _pair(pair):
    if pair not in PAIRS:
        raise ValueError(f"pair: expected one of {PAIRS}, got {pair!r}")
    return pair


def _unit(i, j):
    e = np.zeros((4, 4))
    e[i, j] = 1.0
    return e


def _pq_and_gradients(mu, pair):
    """``(P_x, P_y)`` or ``(S_x, S_y)`` and their gradients ``∂/∂μ``, shape (2,), (2, 4, 4).

    Each quantity of the module docstring is carried with its gradient over ``μ_ij``,
    ``i + j <= 3`` (``μ00 = a``), and combined by the product rule.
    """
    a, da = mu[0, 0], _unit(0, 0)
    T, dT = mu[2, 0] + mu[0, 2], _unit(2, 0) + _unit(0, 2)
    ca, dca = mu[2, 0] - mu[0, 2], _unit(2, 0) - _unit(0, 2)
    sa, dsa = 2.0 * mu[1, 1], 2.0 * _unit(1, 1)
    cb, dcb = mu[0, 3] - 3.0 * mu[2, 1], _unit(0, 3) - 3.0 * _unit(2, 1)
    sb, dsb = mu[3, 0] - 3.0 * mu[1, 2], _unit(3, 0) - 3.0 * _unit(1, 2)
    I2, dI2 = ca**2 + sa**2, 2.0 * (ca * dca + sa * dsa)
    if not (a > 0 and T > 0):
        raise ValueError(f"mu: expected a region of positive area and spread (a = {a}, "
                         f"mu20 + mu02 = {T})")
    if pair == "p":
        I3, dI3 = cb**2 + sb**2, 2.0 * (cb * dcb + sb * dsb)
        px, py = I2 / T**2, a * I3 / T**3
        dpx = dI2 / T**2 - 2.0 * px * dT / T
        dpy = (I3 * da + a * dI3) / T**3 - 3.0 * py * dT / T
        return np.array([px, py]), np.stack([dpx, dpy])
    if not I2 > 0:
        raise ValueError(f"xy: expected a region that is not isotropic (I2 = {I2} must be "
                         f"> 0)")
    cd, dcd = ca**2 - sa**2, 2.0 * (ca * dca - sa * dsa)
    sd, dsd = 2.0 * ca * sa, 2.0 * (sa * dca + ca * dsa)
    nx, dnx = cb * cd + sb * sd, cd * dcb + cb * dcd + sd * dsb + sb * dsd
    ny, dny = sb * cd - cb * sd, cd * dsb + sb * dcd - sd * dcb - cb * dsd
    r = np.sqrt(a) / (I2 * T**1.5)
    dr = r * (0.5 * da / a - dI2 / I2 - 1.5 * dT / T)
    return np.array([r * nx, r * ny]), np.stack([r * dnx + nx * dr, r * dny + ny * dr])


def _pair_and_gradients(mu, pair):
    """The pair's two values and their gradients ``∂/∂μ``, shape (2,) and (2, 4, 4)."""
    if _pair(pair) == "c":
        return _invariants_and_gradients(mu)
    return _pq_and_gradients(mu, pair)


def moment_invariants(mu, pair="c"):
    """The two features of ``pair`` for ``ω_x, ω_y`` (module docstring).

    Parameters
    ----------
    mu : array_like, shape (K + 1, K + 1), float, K >= 3
        Centred moments (:func:`polygon_centred_moments`), normalised coordinates.
    pair : {"c", "p", "s"}
        ``(c_1, c_2) = (I_1 / I_2, I_3 / I_4)``, ``(P_x, P_y)`` or ``(S_x, S_y)``.

    Returns
    -------
    c : ndarray, shape (2,), float64, unitless

    Raises
    ------
    ValueError
        Bad shape or pair; a region for which the pair is undefined (``"c"``: isotropic or
        centrally symmetric; ``"s"``: isotropic).
    """
    return _pair_and_gradients(_mu(mu), pair)[0]


def _complex_moment(mu, p, q):
    """``c_pq = ∫∫ (x + i y)^p (x - i y)^q`` about the centroid, from the centred moments."""
    return sum(comb(p, k) * comb(q, l_) * 1j**k * (-1j) ** l_ * mu[p + q - k - l_, k + l_]
               for k in range(p + 1) for l_ in range(q + 1))


def asymmetry(mu):
    """How far a region is from central and from mirror symmetry, from its moments.

    Both unitless and invariant to translation, rotation and scale, with ``T = μ20 + μ02``,
    ``a = μ00`` and the complex moments ``c_pq = ∫∫ (x + i y)^p (x - i y)^q`` about the
    centroid (``|c_21|² = I_4``, ``|c_30|² = I_3``):

    * central: ``√(a I_4) / T^(3/2)``, 0 for a centrally symmetric region (``I_4`` is the
      denominator of ``c_2``), and for one with a 3-fold symmetry;
    * mirror: ``min_β √a |(Im(c_21 e^(-iβ)), Im(c_30 e^(-3iβ)))| / T^(3/2)`` over the two
      principal axes ``β = α, α + π/2``: the third-order moments that a reflection about
      the axis would reverse; 0 for a region symmetric about a principal axis, and for a
      centrally symmetric one.

    Examples (normalised images): the leaf of the synth scenarios seen parallel, (0.047,
    0.078); a 170 x 240 mm rectangle seen parallel, < 1e-16 both; the rectangle seen 10°
    off parallel (an isosceles trapezoid), (0.010, ~1e-16).

    Parameters
    ----------
    mu : array_like, shape (K + 1, K + 1), float, K >= 3
        Centred moments, normalised coordinates.

    Returns
    -------
    central, mirror : float
        Unitless, >= 0.
    """
    mu = _mu(mu)
    T = mu[2, 0] + mu[0, 2]
    if not (mu[0, 0] > 0 and T > 0):
        raise ValueError(f"mu: expected a region of positive area and spread (a = "
                         f"{mu[0, 0]}, mu20 + mu02 = {T})")
    scale = np.sqrt(mu[0, 0]) / T**1.5
    c21, c30 = _complex_moment(mu, 2, 1), _complex_moment(mu, 3, 0)
    alpha = orientation(mu)
    mirror = min(np.hypot((c21 * np.exp(-1j * b)).imag, (c30 * np.exp(-3j * b)).imag)
                 for b in (alpha, alpha + 0.5 * np.pi))
    return float(abs(c21) * scale), float(mirror * scale)


def invariant_pair(mu_desired, threshold=SYMMETRY_THRESHOLD):
    """Which pair of features a target needs for ``ω_x, ω_y``, from its desired view.

    ``"s"`` (``S_x, S_y``, Tahri & Chaumette 2005) when the desired view is centrally or
    mirror symmetric: either measure of :func:`asymmetry` below ``threshold``; else ``"c"``
    (``c_1, c_2``). Central symmetry makes ``c_2 = I_3 / I_4`` 0/0. Mirror symmetry about a
    principal axis (a rectangle or an isosceles trapezoid or triangle seen at a parallel
    pose) makes ``c_1, c_2``, invariant to reflections, even functions of the rotation that
    the reflection reverses: their two rows lose a rank and the 6x6 matrix is singular
    (condition number ~1e16 measured; ~10-30 / mirror near symmetry). ``S_x, S_y`` are
    not reflection invariant and keep the rank. Decide once, at the desired view, and keep
    the pair for the whole task (``s - s*`` must compare like with like).

    Parameters
    ----------
    mu_desired : array_like, shape (K + 1, K + 1), float, K >= 3
        Centred moments of the desired view, normalised coordinates.
    threshold : float
        Unitless, default :data:`SYMMETRY_THRESHOLD` (1e-3): exactly symmetric views measure
        ~1e-16, the asymmetric test polygons and the leaf 0.005-0.08; at 1e-3 the ``c``
        pair's condition number would be ~1e4.

    Returns
    -------
    {"c", "s"}
    """
    return "s" if min(asymmetry(mu_desired)) < threshold else "c"


def orientation(mu):
    """``α = ½ atan2(2 μ11, μ20 - μ02)``, rad in (-π/2, π/2].

    Parameters
    ----------
    mu : array_like, shape (K + 1, K + 1), float, K >= 2
        Centred moments, normalised coordinates (``x`` right, ``y`` down).

    Returns
    -------
    float
        rad.
    """
    mu = np.asarray(mu, dtype=np.float64)
    if mu.ndim != 2 or mu.shape[0] < 3 or mu.shape[0] != mu.shape[1]:
        raise ValueError(f"mu: expected shape (K + 1, K + 1) with K >= 2, got {mu.shape}")
    return 0.5 * float(np.arctan2(2.0 * mu[1, 1], mu[2, 0] - mu[0, 2]))


def moment_invariant_features(xy, area_desired, depth_desired, pair="c"):
    """The six features ``s = (x_n, y_n, a_n, c_1, c_2, α)`` of a polygonal region.

    With ``pair`` ``"p"`` or ``"s"``, ``(P_x, P_y)`` or ``(S_x, S_y)`` replace
    ``(c_1, c_2)``. α is in (-π/2, π/2] here whatever the pair.

    Parameters
    ----------
    xy : array_like, shape (N, 2), float, N >= 3
        The contour in the current image, **normalised** coordinates.
    area_desired : float
        ``a*``, area of the desired contour, normalised units (> 0).
    depth_desired : float
        ``Z*``, m (> 0): ``a_n = Z* sqrt(a*/a)``.
    pair : {"c", "p", "s"}
        The features for ``ω_x, ω_y`` (:func:`moment_invariants`, :func:`invariant_pair`).

    Returns
    -------
    s : ndarray, shape (6,), float64
        m, m, m, unitless, unitless, rad.
    """
    p = _polygon(xy)
    pair = _pair(pair)
    f = normalized_features(p, _NORMALISED, area_desired, depth_desired)
    mu = polygon_centred_moments(p, INVARIANT_ORDER)
    return np.concatenate([f.s, moment_invariants(mu, pair), [orientation(mu)]])


def moment_invariant_interaction_matrix(xy, plane, area_desired, depth_desired, pair="c"):
    """Interaction matrix of :func:`moment_invariant_features`, shape (6, 6).

    Exact for a planar target of any orientation (``plane``); at a pose where the target
    plane is parallel to the image (``A = B = 0``) the first three rows equal
    :func:`vsreplay.features.moments.moment_interaction_matrix` and the rows of ``c_1``,
    ``c_2`` (or ``P_x, P_y``) are zero but for ``ω_x, ω_y``; those of ``S_x, S_y`` too but
    for their ``ω_z`` column, ``(-S_y, S_x)`` at any pose (0 at a symmetric view).

    Rows::

        a_n:  -a_n / (2 a) L_m00
        x_n:  x_g L_an + a_n L_xg      (y_n likewise)
        c_k:  Σ_ij ∂c_k/∂μ_ij L_μij   (the pair's features; μ00 = a, L_μ00 = L_m00)
        α:    ((μ20 - μ02) L_μ11 - μ11 (L_μ20 - L_μ02)) / ((μ20 - μ02)² + 4 μ11²)

    Parameters
    ----------
    xy : array_like, shape (N, 2), float, N >= 3
        The contour in the current image, normalised coordinates.
    plane : array_like, shape (3,), float, 1/m
        ``(A, B, C)`` of the target plane in the current camera frame,
        ``1/Z = A x + B y + C`` (:func:`plane_coefficients`).
    area_desired, depth_desired : float
        As in :func:`moment_invariant_features`.
    pair : {"c", "p", "s"}
        As in :func:`moment_invariant_features`; rows 4-5 are ``Σ_ij ∂p_k/∂μ_ij L_μij``
        for the pair's features ``p_k`` (``μ00 = a`` included).

    Returns
    -------
    L : ndarray, shape (6, 6), float64
        Columns ``v`` (per m/s) then ``ω`` (per rad/s).
    """
    p = _polygon(xy)
    pair = _pair(pair)
    a_star = _check.positive(area_desired, "area_desired", "(normalised units)")
    z_star = _check.positive(depth_desired, "depth_desired", "m")
    m = polygon_raw_moments(p, INVARIANT_ORDER + 1)
    Lm = raw_moment_interaction_matrices(m, plane)
    Lmu = centred_moment_interaction_matrices(m, plane)
    mu = polygon_centred_moments(p, INVARIANT_ORDER)
    a = m[0, 0]
    xg, yg, Lxg, Lyg = _centroid_rates(m, Lm)
    a_n = z_star * np.sqrt(a_star / a)
    L_an = -a_n / (2.0 * a) * Lm[0, 0]
    L_xn = xg * L_an + a_n * Lxg
    L_yn = yg * L_an + a_n * Lyg
    _, grad = _pair_and_gradients(mu, pair)
    L_c = np.einsum("kij,ijc->kc", grad, Lmu[:4, :4])
    d = mu[2, 0] - mu[0, 2]
    L_alpha = (d * Lmu[1, 1] - mu[1, 1] * (Lmu[2, 0] - Lmu[0, 2])) / (d**2 + 4.0 * mu[1, 1] ** 2)
    return np.vstack([L_xn, L_yn, L_an, L_c, L_alpha])
