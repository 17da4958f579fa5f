"""Image points: normalised coordinates ``(x, y)`` and their interaction matrix (classic IBVS).

Every function here accepts leading batch dimensions (``...``): a batch of ``B`` camera
poses gives arrays of shape ``(B, N, 3)`` in, ``(B, 2N)`` and ``(B, 2N, 6)`` out, so that
many servo trials run in one NumPy call.

Convention (as the whole ``features`` package): ``ds/dt = L @ v`` for the body twist
``v = (v_x, v_y, v_z, ω_x, ω_y, ω_z)`` (m/s, rad/s) of the current camera in its own
frame; a point fixed in the world then moves in the camera frame as
``dp/dt = -v_lin - ω × p``.
"""

import numba
import numpy as np


def _points_cam(points_cam):
    p = np.asarray(points_cam, dtype=np.float64)
    if p.ndim < 2 or p.shape[-1] != 3:
        raise ValueError(f"points_cam: expected shape (..., N, 3), got {p.shape}")
    return p


def image_points(points_cam):
    """Normalised image coordinates of 3-D points, stacked ``(x1, y1, x2, y2, ...)``.

    Parameters
    ----------
    points_cam : array_like, shape (..., N, 3), float, m
        Points in the current camera frame (``Z > 0``).

    Returns
    -------
    s : ndarray, shape (..., 2N), float64, unitless
    """
    p = _points_cam(points_cam)
    xy = p[..., :2] / p[..., 2:3]
    return xy.reshape(*xy.shape[:-2], -1)


def point_interaction_matrix(xy, depth):
    """Interaction matrix of normalised image points (Chaumette & Hutchinson 2006).

    Each point gives the two rows::

        [-1/Z,  0,    x/Z,  x y,     -(1 + x²),  y]
        [ 0,   -1/Z,  y/Z,  1 + y²,  -x y,      -x]

    Parameters
    ----------
    xy : array_like, shape (..., 2N) or (..., N, 2), float, unitless
        Normalised coordinates (the current ones, the desired ones, or any other
        estimate: the control law chooses).
    depth : array_like, shape (..., N), float, m
        ``Z`` of each point (> 0).

    Returns
    -------
    L : ndarray, shape (..., 2N, 6), float64
    """
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    Z = np.ascontiguousarray(depth, dtype=np.float64)
    if Z.ndim == 0 or xy.size != 2 * Z.size or xy.shape[:Z.ndim - 1] != Z.shape[:-1]:
        raise ValueError(f"xy, depth: expected shapes (..., 2N) or (..., N, 2) and "
                         f"(..., N), got {xy.shape} and {Z.shape}")
    L = _point_rows(xy.reshape(-1, 2), Z.reshape(-1))
    return L.reshape(*Z.shape[:-1], 2 * Z.shape[-1], 6)


@numba.njit(cache=True, error_model="numpy")
def _point_rows(xy, Z):
    """The two rows of :func:`point_interaction_matrix` of each point, compiled.

    Parameters
    ----------
    xy : ndarray, shape (M, 2), float64, unitless
    Z : ndarray, shape (M,), float64, m

    Returns
    -------
    L : ndarray, shape (M, 2, 6), float64
        (``Z = 0`` gives infinite entries, as NumPy's division does.)
    """
    L = np.zeros((len(Z), 2, 6))
    for i in range(len(Z)):
        x, y, iz = xy[i, 0], xy[i, 1], 1.0 / Z[i]
        L[i, 0, 0] = -iz
        L[i, 0, 2] = x * iz
        L[i, 0, 3] = x * y
        L[i, 0, 4] = -(1.0 + x * x)
        L[i, 0, 5] = y
        L[i, 1, 1] = -iz
        L[i, 1, 2] = y * iz
        L[i, 1, 3] = 1.0 + y * y
        L[i, 1, 4] = -x * y
        L[i, 1, 5] = -x
    return L


def point_velocity_matrix(points_cam):
    """``dp/dt = M @ v`` for points fixed in the world: ``M = [-I | [p]×]``.

    Parameters
    ----------
    points_cam : array_like, shape (..., N, 3), float, m

    Returns
    -------
    M : ndarray, shape (..., N, 3, 6), float64
        Columns ``v`` unitless, ``ω`` in m/rad.
    """
    p = _points_cam(points_cam)
    M = np.zeros((*p.shape[:-1], 3, 6))
    M[..., 0, 0] = M[..., 1, 1] = M[..., 2, 2] = -1.0
    X, Y, Z = p[..., 0], p[..., 1], p[..., 2]
    # [p]x = [[0, -Z, Y], [Z, 0, -X], [-Y, X, 0]]
    M[..., 0, 4], M[..., 0, 5] = -Z, Y
    M[..., 1, 3], M[..., 1, 5] = Z, -X
    M[..., 2, 3], M[..., 2, 4] = -Y, X
    return M
