"""What the servo loop computes from a robot's camera Jacobian each step, compiled.

``J`` (6, n) maps joint velocities to the camera's body twist (see
:mod:`vsreplay.servo.robots`); the loop evaluates it once a step and derives from it the
manipulability (the singularity rule) and the joint velocities of the screw.
"""

import math

import numba
import numpy as np


@numba.njit(cache=True)
def manipulability_of(J):
    """Yoshikawa's manipulability ``sqrt(det(J J^T))`` of a Jacobian.

    Parameters
    ----------
    J : ndarray, shape (6, n), float64
        Camera Jacobian (m/s and rad/s per unit joint velocity).

    Returns
    -------
    float
        0 at a singularity (a negative determinant from rounding counts as 0).
    """
    return math.sqrt(max(np.linalg.det(J @ J.T), 0.0))


@numba.njit(cache=True)
def damped_least_squares(J, v, damping):
    """Joint velocities of a camera screw by the damped pseudo-inverse of ``J``.

    ``dq = J^T (J J^T + damping^2 I)^-1 v`` (LU solve): ``damping = 0`` is the exact
    inverse where ``J`` has full rank, a positive one bounds ``dq`` near a singularity.

    Parameters
    ----------
    J : ndarray, shape (6, n), float64
        Camera Jacobian (m/s and rad/s per unit joint velocity).
    v : ndarray, shape (6,), float64
        Camera body twist, m/s and rad/s.
    damping : float
        In the Jacobian's units (>= 0).

    Returns
    -------
    dq : ndarray, shape (n,), float64
        rad/s or m/s.
    """
    return J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), v)


@numba.njit(cache=True)
def limit_margins(q, q_min, q_max):
    """Normalised distance of each joint to its nearest limit.

    Parameters
    ----------
    q, q_min, q_max : ndarray, shape (n,), float64
        Joint positions and their limits, rad or m.

    Returns
    -------
    margin : ndarray, shape (n,), float64
        ``min(q - q_min, q_max - q) / (q_max - q_min)``: 0.5 at mid-range, 0 on a limit,
        negative outside.
    """
    out = np.empty(len(q))
    for i in range(len(q)):
        out[i] = min(q[i] - q_min[i], q_max[i] - q[i]) / (q_max[i] - q_min[i])
    return out


#: :func:`joint_step` outcomes.
STEP_FREE, STEP_CLAMPED, STEP_HIT = 0, 1, 2


@numba.njit(cache=True)
def joint_step(q, dq, dq_max, q_min, q_max, dt, clamp):
    """One control period in joint space: the whole ``dq`` scaled down to the joint speed
    limits, integrated over ``dt``, and the joint limits applied.

    Parameters
    ----------
    q, dq : ndarray, shape (n,), float64
        Joint positions (rad or m) and velocities (rad/s or m/s).
    dq_max, q_min, q_max : ndarray, shape (n,), float64
        Speed and position limits.
    dt : float
        s.
    clamp : bool
        At a limit, clamp the joints to it (else leave them at ``q``).

    Returns
    -------
    q_next : ndarray, shape (n,), float64
        ``q + dq dt`` (clamped), or ``q`` when a limit is hit and not clamped.
    dq : ndarray, shape (n,), float64
        The joint velocities applied (``(q_next - q) / dt`` when clamped).
    outcome : int
        :data:`STEP_FREE`, :data:`STEP_CLAMPED` or :data:`STEP_HIT`.
    """
    n = len(q)
    ratio = 0.0
    for i in range(n):
        r = abs(dq[i]) / dq_max[i]
        if r > ratio or r != r:  # NaN propagates, as in NumPy's max
            ratio = r
        if ratio != ratio:
            break
    if ratio > 1.0:
        dq = dq / ratio
    q_next = q + dq * dt
    outside = False
    for i in range(n):
        outside = outside or q_next[i] < q_min[i] or q_next[i] > q_max[i]
    if not outside:
        return q_next, dq, STEP_FREE
    if not clamp:
        return q, dq, STEP_HIT
    q_next = np.minimum(np.maximum(q_next, q_min), q_max)
    return q_next, (q_next - q) / dt, STEP_CLAMPED
