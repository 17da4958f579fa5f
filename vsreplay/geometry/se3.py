"""Rigid transforms as 4x4 matrices: SE(3) exp/log and geodesic interpolation.

A pose is named by direction, ``A2B``: it maps coordinates expressed in frame
A into frame B (``p_B = A2B @ p_A``). Twists are ``xi = (v, w)``: the
translational part first (m), then the rotational part (rad), like the
velocity screw ``(v_x, v_y, v_z, w_x, w_y, w_z)``.
"""

import math

import numba
import numpy as np
from scipy.spatial.transform import Rotation

from vsreplay.geometry import _check


def skew(w):
    """Cross-product matrix ``[w]x`` of a 3-vector, shape (3, 3)."""
    w = _check.matrix(w, (3,), "w")
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def make_pose(rotation, translation):
    """Build a 4x4 pose from a 3x3 rotation matrix and a translation (m)."""
    T = np.eye(4)
    T[:3, :3] = _check.matrix(rotation, (3, 3), "rotation")
    T[:3, 3] = _check.matrix(translation, (3,), "translation")
    return T


def pose_from_thetau(translation, thetau):
    """4x4 pose from a translation (m) and a rotation vector θu (rad)."""
    thetau = _check.matrix(thetau, (3,), "thetau")
    return make_pose(Rotation.from_rotvec(thetau).as_matrix(), translation)


def thetau(rotation):
    """θu (rotation vector) of a rotation matrix, the angle in [0, π]: the same float64 bits
    as SciPy's ``Rotation.from_matrix(rotation).as_rotvec()``, without its per-call
    overhead (it is called every servo step).

    Parameters
    ----------
    rotation : array_like, shape (3, 3), float
        A rotation matrix (``A2B``).

    Returns
    -------
    ndarray, shape (3,), float64, rad

    Notes
    -----
    SciPy's arithmetic, compiled in :func:`_thetau_into` (Markley's quaternion, normalised,
    made canonical, then ``2 atan2(|q_v|, q_w)`` with its Taylor series below 1e-3 rad), for
    a matrix that SciPy takes as orthogonal as it is (``R Rᵀ`` within ``1e-12 + 1e-5 I``
    of the identity, checked here with half that margin) and of positive determinant;
    anything else (a matrix SciPy orthogonalises first, or rejects) goes to SciPy itself.
    """
    R = _check.matrix(rotation, (3, 3), "rotation")
    out = np.empty(3)
    if not _thetau_into(R, out):
        return Rotation.from_matrix(R).as_rotvec()
    return out


@numba.njit(cache=True)
def _thetau_into(m, out):
    """Write θu (rad) of the float64 rotation ``m`` (3, 3) into ``out`` (3,) by SciPy's
    ``from_matrix`` + ``as_rotvec`` arithmetic (its Cython backend, operation for operation);
    False, ``out`` untouched, when ``m`` is not clearly a proper rotation to SciPy's
    tolerance (non-finite, ``det`` off 1, ``m mᵀ`` within a factor 2 of SciPy's tolerance
    or beyond it): SciPy's orthogonalisation (SVD) or its error applies then."""
    for i in range(3):
        for j in range(3):
            if not math.isfinite(m[i, j]):
                return False
    det = (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
           - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
           + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))
    if not 0.5 < det < 1.5:
        return False
    for i in range(3):
        for j in range(3):
            g = m[i, 0] * m[j, 0] + m[i, 1] * m[j, 1] + m[i, 2] * m[j, 2]
            # SciPy: isclose(m mᵀ, I, atol=1e-12), i.e. |g - I| <= 1e-12 + 1e-5 |I|
            tol = 1e-12 + (1e-5 if i == j else 0.0)
            if not abs(g - (1.0 if i == j else 0.0)) <= 0.5 * tol:
                return False
    q = np.empty(4)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    choice, best = 0, m[0, 0]  # SciPy's _argmax4: the first of equal maxima
    if m[1, 1] > best:
        choice, best = 1, m[1, 1]
    if m[2, 2] > best:
        choice, best = 2, m[2, 2]
    if tr > best:
        choice = 3
    if choice != 3:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        q[i] = 1 - tr + 2 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
    else:
        q[0] = m[2, 1] - m[1, 2]
        q[1] = m[0, 2] - m[2, 0]
        q[2] = m[1, 0] - m[0, 1]
        q[3] = 1 + tr
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] /= norm
    if (q[3] < 0 or (q[3] == 0 and q[0] < 0) or (q[3] == 0 and q[0] == 0 and q[1] < 0)
            or (q[3] == 0 and q[0] == 0 and q[1] == 0 and q[2] < 0)):
        for i in range(4):
            q[i] *= -1.0
    angle = 2 * math.atan2(math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), q[3])
    if angle <= 1e-3:
        angle2 = angle * angle
        scale = 2 + angle2 / 12 + 7 * angle2 * angle2 / 2880
    else:
        scale = angle / math.sin(angle / 2)
    out[0] = scale * q[0]
    out[1] = scale * q[1]
    out[2] = scale * q[2]
    return True


def pose_to_thetau(pose):
    """Split a pose into its translation (3,) m and rotation vector θu (3,) rad."""
    T = _check.pose(pose, "pose")
    return T[:3, 3].copy(), thetau(T[:3, :3])


def look_at(eye, target, roll=0.0, up=(0.0, 1.0, 0.0)):
    """``cam2world`` of an OpenCV camera at ``eye`` whose optical axis passes through ``target``.

    Parameters
    ----------
    eye, target : array_like, shape (3,), m
    roll : float
        Rotation about the optical axis, rad (positive turns the image clockwise
        as seen by the camera).
    up : array_like, shape (3,)
        World direction the camera's ``y`` (image down) leans towards; the
        default suits the object frame, whose ``y`` is image down.
    """
    eye = _check.matrix(eye, (3,), "eye")
    z = _check.matrix(target, (3,), "target") - eye
    z /= np.linalg.norm(z)
    y_hint = np.asarray(up, dtype=np.float64)
    if abs(z @ y_hint) > 0.999:
        y_hint = np.array([1.0, 0.0, 0.0])
    x = np.cross(y_hint, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z]) @ Rotation.from_rotvec([0.0, 0.0, roll]).as_matrix()
    return make_pose(R, eye)


def invert(pose):
    """Inverse of a rigid transform ``A2B -> B2A`` (exact, no matrix inversion).

    Parameters
    ----------
    pose : array_like, shape (4, 4), float
        ``[R | t]`` (m).

    Returns
    -------
    ndarray, shape (4, 4), float64
        ``[R^T | -R^T t]`` (m).
    """
    return _invert(_check.matrix(pose, (4, 4), "pose"))


@numba.njit(cache=True)
def _invert(T):
    """:func:`invert` of a float64 (4, 4) pose, compiled (no checks)."""
    out = np.zeros((4, 4))
    for i in range(3):
        for j in range(3):
            out[i, j] = T[j, i]
        out[i, 3] = -(T[0, i] * T[0, 3] + T[1, i] * T[1, 3] + T[2, i] * T[2, 3])
    out[3, 3] = 1.0
    return out


def _v_matrix(w):
    """The left Jacobian of SO(3) at ``w`` (maps v to the translation of exp)."""
    theta = np.linalg.norm(w)
    W = skew(w)
    if theta < 1e-6:
        return np.eye(3) + 0.5 * W + W @ W / 6.0
    a = (1.0 - np.cos(theta)) / theta**2
    b = (theta - np.sin(theta)) / theta**3
    return np.eye(3) + a * W + b * W @ W


def exp(xi):
    """SE(3) exponential of a twist (Rodrigues' closed form).

    Parameters
    ----------
    xi : array_like, shape (6,), float
        ``(v, w)``: translational part (m), rotational part (rad).

    Returns
    -------
    pose : ndarray, shape (4, 4), float64
    """
    out = np.empty((4, 4))
    _exp_into(_check.matrix(xi, (6,), "xi"), out)
    return out


def exp_many(xi):
    """SE(3) exponentials of many twists (:func:`exp` of each row).

    Parameters
    ----------
    xi : array_like, shape (B, 6), float
        Rows ``(v, w)``: m, rad.

    Returns
    -------
    poses : ndarray, shape (B, 4, 4), float64
    """
    xi = np.asarray(xi, dtype=np.float64)
    if xi.ndim != 2 or xi.shape[1] != 6:
        raise ValueError(f"xi: expected shape (B, 6), got {xi.shape}")
    return _exp_rows(xi)


@numba.njit(cache=True)
def _exp_rows(xi):
    """:func:`exp_many` of float64 rows (B, 6), compiled (no checks)."""
    out = np.empty((xi.shape[0], 4, 4))
    for b in range(xi.shape[0]):
        _exp_into(xi[b], out[b])
    return out


@numba.njit(cache=True)
def _exp_into(xi, out):
    """Write ``exp(xi)`` of a float64 twist (6,) (m, rad) into ``out`` (4, 4).

    ``R = I + a W + b W²``, ``t = v + b W v + c W² v`` with ``W = [w]x``, ``θ = |w|``,
    ``a = sin θ / θ``, ``b = (1 - cos θ) / θ²``, ``c = (θ - sin θ) / θ³`` (their Taylor
    series below ``θ = 1e-6``, exact to double precision there).
    """
    wx, wy, wz = xi[3], xi[4], xi[5]
    th2 = wx * wx + wy * wy + wz * wz
    if th2 < 1e-12:
        a, b, c = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        sin, cos = math.sin(th), math.cos(th)
        a, b, c = sin / th, (1.0 - cos) / th2, (th - sin) / (th2 * th)
    W = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    for i in range(3):
        Wv = 0.0
        W2v = 0.0
        for j in range(3):
            W2 = W[i, 0] * W[0, j] + W[i, 1] * W[1, j] + W[i, 2] * W[2, j]
            out[i, j] = (1.0 if i == j else 0.0) + (a * W[i, j] + b * W2)
            Wv += W[i, j] * xi[j]
            W2v += W2 * xi[j]
        out[i, 3] = xi[i] + b * Wv + c * W2v
    out[3, 0] = out[3, 1] = out[3, 2] = 0.0
    out[3, 3] = 1.0


def log(pose):
    """SE(3) logarithm, the inverse of :func:`exp`; returns ``(v, w)`` shape (6,).

    The rotation angle is in ``[0, pi]``.
    """
    T = _check.pose(pose, "pose")
    w = thetau(T[:3, :3])
    v = np.linalg.solve(_v_matrix(w), T[:3, 3])
    return np.concatenate([v, w])


def interpolate(start, end, s, mode="se3"):
    """Geodesic interpolation between two poses.

    Parameters
    ----------
    start, end : array_like, shape (4, 4)
        Poses of the same direction (e.g. two ``cam2world``).
    s : float or array_like, shape (K,)
        Fractions in [0, 1] (0 gives ``start``, 1 gives ``end``).
    mode : {"se3", "decoupled"}
        ``"se3"``: the SE(3) geodesic ``start @ exp(s log(start^-1 end))`` (a
        screw motion, constant body twist). ``"decoupled"``: rotation along the
        SO(3) geodesic and the origin on the straight line between the two.

    Returns
    -------
    poses : ndarray, shape (4, 4) for a scalar ``s``, else (K, 4, 4)
    """
    A, B = _check.pose(start, "start"), _check.pose(end, "end")
    s_arr = np.atleast_1d(np.asarray(s, dtype=np.float64))
    if s_arr.ndim != 1:
        raise ValueError(f"s: expected a scalar or shape (K,), got {s_arr.shape}")
    if mode == "se3":
        xi = log(invert(A) @ B)
        out = np.stack([A @ exp(si * xi) for si in s_arr])
    elif mode == "decoupled":
        w = thetau(A[:3, :3].T @ B[:3, :3])
        out = np.stack([
            make_pose(A[:3, :3] @ Rotation.from_rotvec(si * w).as_matrix(),
                      (1.0 - si) * A[:3, 3] + si * B[:3, 3])
            for si in s_arr
        ])
    else:
        raise ValueError(f"mode: expected 'se3' or 'decoupled', got {mode!r}")
    return out[0] if np.ndim(s) == 0 else out

