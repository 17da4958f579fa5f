"""Homographies induced by a plane between two views.

Convention (CONVENTIONS.md): a homography maps the **desired** (reference)
view to the **current** view; it is in pixels unless its name says
``euclidean`` (normalised image coordinates, ``H = K^-1 G K``); it is scaled so
that ``G[2, 2] = 1``.
"""

import numpy as np

from vsreplay.synth import _check


def plane_homography_euclidean(desired2current, normal_desired, distance_desired):
    """Euclidean homography of the plane ``n^T X = d`` (desired frame).

    Parameters
    ----------
    desired2current : array_like, shape (4, 4)
        Pose of the desired camera frame in the current camera frame.
    normal_desired : array_like, shape (3,)
        Unit normal of the plane in the desired camera frame.
    distance_desired : float
        ``d`` in ``n^T X = d`` for points ``X`` of the plane, m (non-zero).

    Returns
    -------
    H : ndarray, shape (3, 3), float64
        ``H = R + t n^T / d``, mapping homogeneous normalised coordinates of
        the desired view to those of the current view (not rescaled).
    """
    T = _check.pose(desired2current, "desired2current")
    n = _check.matrix(normal_desired, (3,), "normal_desired")
    if not np.isfinite(distance_desired) or abs(distance_desired) < 1e-12:
        raise ValueError(f"distance_desired: expected a non-zero distance, got {distance_desired}")
    return T[:3, :3] + np.outer(T[:3, 3], n) / distance_desired


def plane_homography_px(K_desired, K_current, desired2current, normal_desired, distance_desired):
    """Pixel homography ``G = K_c H K_d^-1`` of a plane, normalised to ``G[2, 2] = 1``.

    Parameters as :func:`plane_homography_euclidean`, plus the 3x3 intrinsic
    matrices (px) of the desired and current cameras.
    """
    H = plane_homography_euclidean(desired2current, normal_desired, distance_desired)
    Kd = _check.matrix(K_desired, (3, 3), "K_desired")
    Kc = _check.matrix(K_current, (3, 3), "K_current")
    return normalize(Kc @ H @ np.linalg.inv(Kd))


def plane_in_camera(plane2cam):
    """Normal and distance of the plane ``z = 0`` of a frame, seen from a camera.

    Parameters
    ----------
    plane2cam : array_like, shape (4, 4)
        Pose of the plane's frame (the plane is its ``z = 0``) in the camera frame.

    Returns
    -------
    normal : ndarray, shape (3,)
        Unit normal in the camera frame.
    distance : float
        ``d`` with ``n^T X = d`` on the plane, m.
    """
    T = _check.pose(plane2cam, "plane2cam")
    n = T[:3, 2].copy()
    return n, float(n @ T[:3, 3])


def normalize(G):
    """Scale a homography so that ``G[2, 2] = 1``; raises ``ValueError`` if it is ~0."""
    G = _check.matrix(G, (3, 3), "G")
    if abs(G[2, 2]) < 1e-12 * np.abs(G).max():
        raise ValueError("G: G[2, 2] is zero; the homography cannot be normalised")
    return G / G[2, 2]


def apply(G, uv):
    """Map pixel points through a homography.

    Parameters
    ----------
    G : array_like, shape (3, 3)
    uv : array_like, shape (N, 2), px

    Returns
    -------
    uv_mapped : ndarray, shape (N, 2), float64, px
    """
    G = _check.matrix(G, (3, 3), "G")
    uv = _check.points(uv, 2, "uv")
    h = np.column_stack([uv, np.ones(len(uv))]) @ G.T
    return h[:, :2] / h[:, 2:3]
