"""The error model's basis: translation, linear and first-order perspective fields, px."""

import numpy as np

BASES = {
    "projective": ("t_u", "t_v", "a_uu", "a_uv", "a_vu", "a_vv", "g_u", "g_v"),
    "affine": ("t_u", "t_v", "a_uu", "a_uv", "a_vu", "a_vv"),
}
"""The error bases: component names of the per-frame state ``x`` (see :class:`ErrorModel`)."""

COMPONENT_UNITS = {"t": "px", "a": "px/radius", "g": "px/radius^2"}
"""Unit of each kind of component: translation (px), linear part (px of displacement per
RMS radius of the contour from its centroid), projective part (px per radius squared)."""


def component_units(basis):
    """Units of the components of ``basis`` (a list of str, one per component)."""
    return [COMPONENT_UNITS[name[0]] for name in BASES[basis]]


def frame_geometry(true_px):
    """Centroid (2,) px and RMS radius (px) of a true contour or point set ``(N, 2)`` px.

    The centroid is the mean of the samples; the RMS radius ``sqrt(mean |c_i - centroid|^2)``.
    """
    p = np.asarray(true_px, dtype=np.float64)
    centroid = p.mean(axis=0)
    radius = float(np.sqrt(np.mean(np.sum((p - centroid) ** 2, axis=1))))
    return centroid, radius


def basis_fields(q, basis="projective"):
    """Displacement fields of the basis at normalised positions ``q``.

    Parameters
    ----------
    q : ndarray, shape (N, 2)
        Positions relative to the centroid, divided by the RMS radius (unitless).
    basis : {"projective", "affine"}

    Returns
    -------
    ndarray, shape (N, 2, k)
        ``B[i, :, j]``: the displacement (px) of sample ``i`` for a unit of component ``j``:
        ``t_u``, ``t_v`` (1 px along u, v), ``a_uu`` ``a_uv`` ``a_vu`` ``a_vv`` (the
        linear map ``A q``, px per radius), and for ``projective`` ``g_u``, ``g_v``
        (``-(g . q) q``: the first-order perspective terms of a homography, px per radius
        squared).
    """
    q = np.asarray(q, dtype=np.float64)
    k = len(BASES[basis])
    B = np.zeros((len(q), 2, k))
    B[:, 0, 0] = B[:, 1, 1] = 1.0
    B[:, 0, 2], B[:, 0, 3] = q[:, 0], q[:, 1]
    B[:, 1, 4], B[:, 1, 5] = q[:, 0], q[:, 1]
    if basis == "projective":
        B[:, :, 6] = -q * q[:, :1]
        B[:, :, 7] = -q * q[:, 1:]
    return B


def error_field(x, true_px, basis="projective", geometry=None):
    """The displacement (px) of the basis state ``x`` at the true positions ``true_px``.

    Parameters
    ----------
    x : ndarray, shape (k,)
        Components in the units of :func:`component_units`.
    true_px : ndarray, shape (N, 2), px
        Where the field is evaluated (contour samples or points of one frame).
    basis : {"projective", "affine"}
    geometry : tuple (centroid (2,), radius) or None
        The frame the field is expressed in; by default that of ``true_px``.

    Returns
    -------
    ndarray, shape (N, 2), px
    """
    centroid, radius = frame_geometry(true_px) if geometry is None else geometry
    q = (np.asarray(true_px, dtype=np.float64) - centroid) / radius
    return basis_fields(q, basis) @ np.asarray(x, dtype=np.float64)


def project_frame(true_px, error_px, basis="projective"):
    """Least-squares projection of one frame's error field on the basis.

    Parameters
    ----------
    true_px : ndarray, shape (N, 2), px
        The true contour samples of the frame.
    error_px : ndarray, shape (N, 2), px
        Tracked minus true, per sample; NaN rows are left out.
    basis : {"projective", "affine"}

    Returns
    -------
    x : ndarray, shape (k,)
        The components (units of :func:`component_units`).
    residual_sq : float
        Sum of squared residuals over the samples and both axes, px².
    dof : int
        ``2 N_finite - k``: the residual's degrees of freedom.
    energy_sq : float
        Sum of squared errors, px² (the residual's share of it is what the basis misses).
    radius : float
        RMS radius of the true contour, px.
    noise_gain : ndarray, shape (k,)
        ``diag((B^T B)^-1)``: the variance of ``x`` per unit variance (px²) of a white
        residual (the share of the residual the projection takes into ``x``).
    """
    true_px = np.asarray(true_px, dtype=np.float64)
    error_px = np.asarray(error_px, dtype=np.float64)
    ok = np.all(np.isfinite(error_px), axis=1) & np.all(np.isfinite(true_px), axis=1)
    k = len(BASES[basis])
    if 2 * ok.sum() <= k:
        raise ValueError(f"{ok.sum()} finite error samples; the {basis} basis needs more "
                         f"than {k // 2}")
    centroid, radius = frame_geometry(true_px[ok])
    if not radius > 0:
        raise ValueError("the true contour has zero radius")
    B = basis_fields((true_px[ok] - centroid) / radius, basis).reshape(-1, k)
    e = error_px[ok].reshape(-1)
    x = np.linalg.lstsq(B, e, rcond=None)[0]
    r = e - B @ x
    return x, float(r @ r), int(2 * ok.sum() - k), float(e @ e), radius, \
        np.diag(np.linalg.inv(B.T @ B))
