"""Object pose as a feature (seed 001, §3): the pose in the task frame F_p, and classic PBVS.

Poses are 4x4 ``obj2cam`` matrices: ``cTo`` (current camera) and ``dTo`` (desired camera).

* Pose in F_p (§3.1, Eq. 21-25): F_p is rigidly attached to the current camera with
  ``cTp = dTo`` (Eq. 21), so ``pTo = dTo⁻¹ cTo`` (Eq. 22) and ``s = (ᵖp_o, uθ)`` with uθ of
  ``pRo = dRoᵀ cRo`` (Eq. 24, 32); ``s* = 0``. :func:`screw_eq31` is the paper's
  closed-form screw ``-λ L⁻¹ s``.
* Classic PBVS, the two forms of Eq. (29): ``s = (c*t_c, θu of c*Rc)`` (the camera's
  translation in the desired camera frame, ``s* = 0``) and ``s = (ᶜt_o, θu)`` (the object's
  position in the current camera frame).

Every interaction matrix gives ``ds/dt = L @ v`` for the body twist ``v = (v, ω)`` (m/s,
rad/s) of the current camera in its own frame, unless a ``frame`` argument says otherwise.
"""

import numpy as np

from vsreplay.features.rotation import thetau_interaction_matrix
from vsreplay.geometry import _check
from vsreplay.geometry.se3 import invert, skew, thetau

PBVS_ROTATIONS = ("object2camera", "current2desired")
FP_FRAMES = ("camera", "Fp")


def _recentred(obj2cam, name, model_points):
    T = _check.pose(obj2cam, name)
    if model_points is None:
        return T
    b = _check.finite(model_points, (None, 3), "model_points")
    if b.shape[0] < 1:
        raise ValueError(f"model_points: expected shape (N, 3) with N >= 1, got {b.shape}")
    T = T.copy()
    T[:3, 3] = T[:3, :3] @ b.mean(axis=0) + T[:3, 3]
    return T


def _poses(obj2cam, obj2cam_desired, model_points):
    return (_recentred(obj2cam, "obj2cam", model_points),
            _recentred(obj2cam_desired, "obj2cam_desired", model_points))


_thetau = thetau


def pose_fp_features(obj2cam, obj2cam_desired, model_points=None):
    """The pose of the object in F_p, Eq. (24): ``s = (ᵖp_o, uθ)``, ``s* = 0``.

    Parameters
    ----------
    obj2cam : array_like, shape (4, 4)
        ``cTo``: the object in the current camera frame (m).
    obj2cam_desired : array_like, shape (4, 4)
        ``dTo``: the object in the desired camera frame (m).
    model_points : array_like, shape (N, 3), float, m, optional
        The object's points in its own frame. When given, the object frame's origin is
        moved to their centroid (axes unchanged), so that ``p_o`` is the centroid whose
        straight-line path Eq. (26) predicts.

    Returns
    -------
    s : ndarray, shape (6,), float64
        ``ᵖp_o = dRoᵀ (ᶜp_o - ᵈp_o)`` (m), then uθ of ``dRoᵀ cRo`` (rad, θ in [0, π]).
    """
    cTo, dTo = _poses(obj2cam, obj2cam_desired, model_points)
    pTo = invert(dTo) @ cTo
    return np.concatenate([pTo[:3, 3], _thetau(pTo[:3, :3])])


def pose_fp_interaction_matrix(obj2cam, obj2cam_desired, model_points=None, frame="camera"):
    """Interaction matrix of :func:`pose_fp_features`, shape (6, 6). Exact at any pose.

    ``frame="camera"`` (default): for the twist of the current camera in its own frame::

        L = [[-dRoᵀ,  dRoᵀ [ᶜp_o]x  ],
             [ 0,     -L_ω dRoᵀ     ]]

    ``frame="Fp"``: for the twist of F_p in F_p (F_p moves rigidly with the camera),
    Eq. (74): ``[[-I, [ᵖp_o]x], [0, -L_ω]]``. In both, ``L_ω`` is Eq. (76),
    ``I - θ/2 [u]x + (1 - sinc θ / sinc²(θ/2)) [u]x²``, and ``L_ω uθ = uθ``.

    Parameters
    ----------
    obj2cam, obj2cam_desired, model_points
        As in :func:`pose_fp_features`.
    frame : {"camera", "Fp"}

    Returns
    -------
    L : ndarray, shape (6, 6), float64
        Translation rows: unitless per m/s, m per rad/s; rotation rows: 0 per m/s,
        unitless per rad/s.
    """
    if frame not in FP_FRAMES:
        raise ValueError(f"frame: expected one of {FP_FRAMES}, got {frame!r}")
    cTo, dTo = _poses(obj2cam, obj2cam_desired, model_points)
    pTo = invert(dTo) @ cTo
    # pRo moves as d(pRo)/dt = -[ω_p]x pRo: the left-multiplied form of rotation.py
    minus_Lw = thetau_interaction_matrix(_thetau(pTo[:3, :3]), "desired2current")[:, 3:]
    L = np.zeros((6, 6))
    if frame == "Fp":
        L[:3, :3] = -np.eye(3)
        L[:3, 3:] = skew(pTo[:3, 3])
        L[3:, 3:] = minus_Lw
    else:
        pRc = dTo[:3, :3].T
        L[:3, :3] = -pRc
        L[:3, 3:] = pRc @ skew(cTo[:3, 3])
        L[3:, 3:] = minus_Lw @ pRc
    return L


def screw_eq31(obj2cam, obj2cam_desired, gain, model_points=None):
    """The paper's screw for the pose in F_p, Eq. (31) with uθ of Eq. (32).

    ``ᶜv = -λ (-ᶜp_o + ᵈp_o - [ᶜp_o]x dRo uθ ; -dRo uθ)``, uθ of ``dRoᵀ cRo``. It equals
    ``-λ L⁻¹ s`` and gives ``d(ᶜp_o)/dt = -λ (ᶜp_o - ᵈp_o)`` and ``d(uθ)/dt = -λ uθ``
    (ERRATA 10).

    Parameters
    ----------
    obj2cam, obj2cam_desired, model_points
        As in :func:`pose_fp_features`.
    gain : float
        ``λ``, 1/s.

    Returns
    -------
    v : ndarray, shape (6,), float64
        Velocity screw of the current camera in its own frame, m/s and rad/s.
    """
    cTo, dTo = _poses(obj2cam, obj2cam_desired, model_points)
    tu = _thetau(dTo[:3, :3].T @ cTo[:3, :3])
    w = dTo[:3, :3] @ tu
    p, p_des = cTo[:3, 3], dTo[:3, 3]
    return -float(gain) * np.concatenate([-p + p_des - np.cross(p, w), -w])


def pbvs_camera_features(obj2cam, obj2cam_desired):
    """Classic PBVS, camera form: ``s = (c*t_c, θu)`` of ``c*Tc = dTo cTo⁻¹``; ``s* = 0``.

    Parameters
    ----------
    obj2cam, obj2cam_desired : array_like, shape (4, 4)
        ``cTo`` and ``dTo`` (m).

    Returns
    -------
    s : ndarray, shape (6,), float64
        The current camera's position in the desired camera frame (m), then θu of
        ``c*Rc`` (the current camera's orientation seen from the desired one, rad).
    """
    cTo, dTo = _poses(obj2cam, obj2cam_desired, None)
    c2d = dTo @ invert(cTo)
    return np.concatenate([c2d[:3, 3], _thetau(c2d[:3, :3])])


def pbvs_camera_interaction_matrix(obj2cam, obj2cam_desired):
    """Interaction matrix of :func:`pbvs_camera_features`: ``[[c*Rc, 0], [0, J(θu)]]``.

    ``J = I + θ/2 [u]x + (1 - sinc θ / sinc²(θ/2)) [u]x²`` (ERRATA 4, θu of ``c*Rc``).
    Exact at any pose.

    Parameters
    ----------
    obj2cam, obj2cam_desired : array_like, shape (4, 4)

    Returns
    -------
    L : ndarray, shape (6, 6), float64
    """
    cTo, dTo = _poses(obj2cam, obj2cam_desired, None)
    c2d = dTo @ invert(cTo)
    L = np.zeros((6, 6))
    L[:3, :3] = c2d[:3, :3]
    L[3:, 3:] = thetau_interaction_matrix(_thetau(c2d[:3, :3]), "current2desired")[:, 3:]
    return L


def _pbvs_rotation(obj2cam, obj2cam_desired, rotation):
    if rotation not in PBVS_ROTATIONS:
        raise ValueError(f"rotation: expected one of {PBVS_ROTATIONS}, got {rotation!r}")
    cTo = _check.pose(obj2cam, "obj2cam")
    if rotation == "object2camera":
        return cTo, cTo[:3, :3]
    if obj2cam_desired is None:
        raise ValueError("obj2cam_desired: expected a (4, 4) pose for rotation="
                         "'current2desired', got None")
    dTo = _check.pose(obj2cam_desired, "obj2cam_desired")
    return cTo, dTo[:3, :3] @ cTo[:3, :3].T


def pbvs_object_features(obj2cam, obj2cam_desired=None, rotation="object2camera"):
    """Classic PBVS, object form: ``s = (ᶜt_o, θu)``.

    ``rotation="object2camera"`` is Eq. (29) of the paper: θu of ``cRo``, with
    ``s* = (ᵈt_o, θu of dRo)`` (this function at the desired pose); the axis of the
    rotation error then changes along the path (Eq. 30). ``rotation="current2desired"`` is
    the form of Chaumette & Hutchinson (2006): θu of ``c*Rc``, ``s* = (ᵈt_o, 0)``.

    Parameters
    ----------
    obj2cam : array_like, shape (4, 4)
        ``cTo`` (m).
    obj2cam_desired : array_like, shape (4, 4), optional
        ``dTo`` (m); needed for ``rotation="current2desired"`` only.
    rotation : {"object2camera", "current2desired"}

    Returns
    -------
    s : ndarray, shape (6,), float64
        The object's origin in the current camera frame (m), then θu (rad).
    """
    cTo, R = _pbvs_rotation(obj2cam, obj2cam_desired, rotation)
    return np.concatenate([cTo[:3, 3], _thetau(R)])


def pbvs_object_interaction_matrix(obj2cam, obj2cam_desired=None, rotation="object2camera"):
    """Interaction matrix of :func:`pbvs_object_features`: ``[[-I, [ᶜt_o]x], [0, L_θu]]``.

    ``L_θu = -(I - θ/2 [u]x + (1 - sinc θ / sinc²(θ/2)) [u]x²)`` for θu of ``cRo``, and
    ``I + θ/2 [u]x + ...`` for θu of ``c*Rc`` (ERRATA 4). Exact at any pose.

    Parameters
    ----------
    obj2cam, obj2cam_desired, rotation
        As in :func:`pbvs_object_features`.

    Returns
    -------
    L : ndarray, shape (6, 6), float64
    """
    cTo, R = _pbvs_rotation(obj2cam, obj2cam_desired, rotation)
    convention = "desired2current" if rotation == "object2camera" else "current2desired"
    L = np.zeros((6, 6))
    L[:3, :3] = -np.eye(3)
    L[:3, 3:] = skew(cTo[:3, 3])
    L[3:, 3:] = thetau_interaction_matrix(_thetau(R), convention)[:, 3:]
    return L
