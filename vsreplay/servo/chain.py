"""Forward kinematics and camera Jacobians of a robot at many joint positions at once.

A :class:`SerialChain` is what these functions need of a
:class:`~vsreplay.servo.robots.Robot`, read once from its Pinocchio model: each joint's
fixed placement in its parent, its type and axis, the camera's placement in its joint
and the limits. :func:`kinematics_many` then gives the camera poses and Jacobians of
``B`` joint configurations in NumPy array operations (a loop over the ``n`` joints, none
over the trials), so that a batch runner steps ``B`` robot trials together; the
``*_many`` functions after it are the per-step functions of
:mod:`vsreplay.servo.kinematics` for ``B`` rows. Pinocchio stays the reference
(tests/test_chain.py checks every number against it).
"""

from dataclasses import dataclass, field

import numpy as np

from vsreplay.servo.kinematics import STEP_CLAMPED, STEP_FREE, STEP_HIT

#: :attr:`SerialChain.kinds` of a joint.
REVOLUTE, PRISMATIC = 0, 1

_EX, _EY, _EZ = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
# Pinocchio's one-axis joints by shortname: (kind, axis; None: the model's own axis)
_JOINT_KINDS = {
    "JointModelRX": (REVOLUTE, _EX), "JointModelRY": (REVOLUTE, _EY),
    "JointModelRZ": (REVOLUTE, _EZ), "JointModelRevoluteUnaligned": (REVOLUTE, None),
    "JointModelPX": (PRISMATIC, _EX), "JointModelPY": (PRISMATIC, _EY),
    "JointModelPZ": (PRISMATIC, _EZ), "JointModelPrismaticUnaligned": (PRISMATIC, None),
}


def _frozen(a):
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class SerialChain:
    """The kinematics of a serial robot with its camera, as arrays.

    Build it with :meth:`from_robot`. Joint ``j`` (0-based) is placed in joint ``j - 1``
    (joint 0 in the world): ``joint_j2world = joint_{j-1}2world @ placements[j] @
    motion_j(q_j)``, with ``motion_j`` a rotation by ``q_j`` about ``axes[j]`` (revolute)
    or a translation by ``q_j axes[j]`` (prismatic), as in Pinocchio.

    Attributes
    ----------
    joint_names : tuple of str
    placements : ndarray, shape (n, 4, 4), float64
        Each joint's frame at ``q_j = 0`` in its parent joint's frame (joint 0: in the
        world, the robot's base placement included), m.
    kinds : ndarray, shape (n,), int8
        :data:`REVOLUTE` or :data:`PRISMATIC`.
    axes : ndarray, shape (n, 3), float64
        Unit axis of each joint in its own frame.
    cam_joint : int
        Index of the joint the camera moves with (-1: the camera is fixed in the world);
        the joints after it do not move the camera.
    cam2joint : ndarray, shape (4, 4), float64
        The camera's frame in that joint's frame (in the world if ``cam_joint == -1``), m.
    q_min, q_max : ndarray, shape (n,), float64
        Joint position limits, rad (revolute) or m (prismatic).
    dq_max : ndarray, shape (n,), float64
        Joint velocity limits, rad/s or m/s.
    """

    joint_names: tuple
    placements: np.ndarray
    kinds: np.ndarray
    axes: np.ndarray
    cam_joint: int
    cam2joint: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    _generators: np.ndarray = field(init=False, repr=False)  # (n, 3, 6): [K | K^2]

    def __post_init__(self):
        K = np.zeros((self.dof, 3, 3))
        a = self.axes
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
        K -= np.swapaxes(K, 1, 2)
        object.__setattr__(self, "_generators", _frozen(np.concatenate([K, K @ K], axis=2)))

    @property
    def dof(self):
        """Number of joints (int)."""
        return len(self.joint_names)

    @classmethod
    def from_robot(cls, robot):
        """Read the chain of a :class:`~vsreplay.servo.robots.Robot` from its Pinocchio
        model (``robot._model``, camera frame ``robot._cam_id``) and limits.

        Raises
        ------
        ValueError
            A joint is neither revolute nor prismatic, or is not the child of the
            previous joint (the robot is not a serial chain); the message names it.
        """
        model = robot._model
        n = model.njoints - 1
        if n < 1:
            raise ValueError("expected a robot with at least one joint, found none")
        for j in range(1, n + 1):
            _check_serial(model, j)
        kinds, axes = zip(*(_kind_and_axis(model, j) for j in range(1, n + 1)), strict=True)
        limits = {key: _frozen(getattr(robot, key)) for key in ("q_min", "q_max", "dq_max")}
        for key, a in limits.items():
            if a.shape != (n,):
                raise ValueError(f"{key}: expected shape ({n},), got {a.shape}")
        kinds = np.array(kinds, dtype=np.int8)
        kinds.flags.writeable = False
        cam = model.frames[robot._cam_id]
        return cls(joint_names=tuple(model.names[1:]),
                   placements=_frozen([model.jointPlacements[j].homogeneous
                                       for j in range(1, n + 1)]),
                   kinds=kinds, axes=_frozen(axes), cam_joint=int(cam.parentJoint) - 1,
                   cam2joint=_frozen(cam.placement.homogeneous), **limits)


def _check_serial(model, j):
    """ValueError unless Pinocchio joint ``j`` (1-based) hangs from joint ``j - 1``."""
    def named(i):
        return "the world" if i == 0 else f"joint {model.names[i]!r}"

    parent = model.parents[j]
    if parent != j - 1:
        raise ValueError(f"joint {model.names[j]!r}: hangs from {named(parent)}, not from "
                         f"{named(j - 1)}: expected a serial chain (each joint the child "
                         f"of the one before)")


def _kind_and_axis(model, j):
    """(kind, unit axis (3,)) of Pinocchio joint ``j`` (1-based), or ValueError."""
    joint = model.joints[j]
    shortname = joint.shortname()
    if shortname not in _JOINT_KINDS:
        raise ValueError(f"joint {model.names[j]!r}: expected a revolute or prismatic "
                         f"joint, got Pinocchio's {shortname}")
    kind, axis = _JOINT_KINDS[shortname]
    axis = np.array(joint.extract().axis if axis is None else axis, dtype=np.float64)
    norm = np.linalg.norm(axis)
    if not (np.isfinite(norm) and norm > 0):
        raise ValueError(f"joint {model.names[j]!r}: expected a non-zero axis, got {axis}")
    return kind, axis / norm


def _rows(a, n, name):
    """``a`` as float64 rows (B, n), or ValueError."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != n:
        raise ValueError(f"{name}: expected shape (B, {n}), got {a.shape}")
    return a


def _times(R, M):
    """``R @ M`` of rotations (B, 3, 3) and a fixed matrix (3, k) or vector (3,): one
    matrix product for the whole batch; shape (B, 3, k) or (B, 3)."""
    return (R.reshape(-1, 3) @ M).reshape(R.shape[:2] + M.shape[1:])


def _poses(chain, Q):
    """World frames of joints 0..cam_joint (lists of R (B, 3, 3) and p (B, 3), m) and the
    camera's (R_c, p_c).

    Every product is by a fixed matrix (one GEMM for the whole batch, not B small ones):
    a joint's rotation by ``q`` about ``a`` is ``I + sin q K + (1 - cos q) K^2`` with
    ``K = [a]x`` (``SerialChain._generators``), so
    ``R @ rot(q) = R + sin q (R K) + (1 - cos q) (R K^2)``.
    """
    R = np.broadcast_to(np.eye(3), (len(Q), 3, 3)).copy()
    p = np.zeros((len(Q), 3))
    rotations, origins = [], []
    for j in range(chain.cam_joint + 1):
        M = chain.placements[j]
        R, p = _times(R, M[:3, :3]), p + _times(R, M[:3, 3])
        q = Q[:, j, None]
        if chain.kinds[j] == PRISMATIC:
            p = p + q * _times(R, chain.axes[j])
        else:
            RK = _times(R, chain._generators[j])  # (B, 3, 6): R K and R K^2
            R = (R + np.sin(q)[:, :, None] * RK[:, :, :3]
                 + (1.0 - np.cos(q))[:, :, None] * RK[:, :, 3:])
        rotations.append(R)
        origins.append(p)
    C = chain.cam2joint
    return rotations, origins, _times(R, C[:3, :3]), p + _times(R, C[:3, 3])


def _pose_matrices(R, p):
    """4x4 poses (B, 4, 4) of rotations (B, 3, 3) and translations (B, 3)."""
    T = np.zeros((len(R), 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, p, 1.0
    return T


def _cross(a, b):
    """Row-wise cross products of (B, 3) arrays."""
    a1, a2 = a[:, [1, 2, 0]], a[:, [2, 0, 1]]
    return a1 * b[:, [2, 0, 1]] - a2 * b[:, [1, 2, 0]]


def _jacobian_columns(chain, rotations, origins, Rc, pc):
    """Camera body twist per unit velocity of each joint: (B, 6, n), the joints after
    ``cam_joint`` zero. Joint j turning about (or sliding along) the world axis ``R_j a_j``
    through ``p_j``: in the camera frame ``w = R_c^T R_j a_j``, and ``v = r x w`` with
    ``r = R_c^T (p_j - p_c)`` (revolute) or ``v = w`` (prismatic)."""
    J = np.zeros((len(Rc), 6, chain.dof))
    for j, (R, p) in enumerate(zip(rotations, origins, strict=True)):
        w = _transposed_times(Rc, _times(R, chain.axes[j]))
        if chain.kinds[j] == PRISMATIC:
            J[:, :3, j] = w
            continue
        J[:, :3, j] = _cross(_transposed_times(Rc, p - pc), w)
        J[:, 3:, j] = w
    return J


def _transposed_times(R, v):
    """``R^T v`` of rotations (B, 3, 3) and vectors (B, 3), row by row."""
    return R[:, 0] * v[:, :1] + R[:, 1] * v[:, 1:2] + R[:, 2] * v[:, 2:]


def kinematics_many(chain, Q):
    """Camera poses and camera Jacobians of ``B`` joint configurations, in one pass.

    Parameters
    ----------
    chain : SerialChain
    Q : array_like, shape (B, n), float
        Joint positions, rad or m (not checked against the limits).

    Returns
    -------
    cam2world : ndarray, shape (B, 4, 4), float64
        Camera coordinates into world coordinates, m: ``Robot.cam2world`` of each row.
    J : ndarray, shape (B, 6, n), float64
        ``Robot.jacobian`` of each row: rows ``(v_x, v_y, v_z, w_x, w_y, w_z)`` of the
        camera's body twist in the current camera frame (m/s and rad/s per unit joint
        velocity, Pinocchio's LOCAL), columns the joints.
    """
    rotations, origins, Rc, pc = _poses(chain, _rows(Q, chain.dof, "Q"))
    return _pose_matrices(Rc, pc), _jacobian_columns(chain, rotations, origins, Rc, pc)


def cam2world_many(chain, Q):
    """Camera poses of ``B`` joint configurations.

    Parameters
    ----------
    chain : SerialChain
    Q : array_like, shape (B, n), float
        Joint positions, rad or m.

    Returns
    -------
    cam2world : ndarray, shape (B, 4, 4), float64
        Camera coordinates into world coordinates, m.
    """
    return _pose_matrices(*_poses(chain, _rows(Q, chain.dof, "Q"))[2:])


def jacobian_many(chain, Q):
    """Camera Jacobians of ``B`` joint configurations (see :func:`kinematics_many`).

    Parameters
    ----------
    chain : SerialChain
    Q : array_like, shape (B, n), float
        Joint positions, rad or m.

    Returns
    -------
    J : ndarray, shape (B, 6, n), float64
        Camera body twist in the camera frame per unit joint velocity (m/s, rad/s).
    """
    return kinematics_many(chain, Q)[1]


def _jacobians(J):
    J = np.asarray(J, dtype=np.float64)
    if J.ndim != 3 or J.shape[1] != 6:
        raise ValueError(f"J: expected shape (B, 6, n), got {J.shape}")
    return J


def manipulability_many(J):
    """Yoshikawa's manipulability ``sqrt(det(J J^T))`` of each Jacobian.

    Parameters
    ----------
    J : array_like, shape (B, 6, n), float
        Camera Jacobians (m/s and rad/s per unit joint velocity).

    Returns
    -------
    ndarray, shape (B,), float64
        0 at a singularity (a negative determinant from rounding counts as 0).
    """
    J = _jacobians(J)
    return np.sqrt(np.maximum(np.linalg.det(J @ np.swapaxes(J, 1, 2)), 0.0))


def damped_least_squares_many(J, V, damping):
    """Joint velocities of ``B`` camera screws by the damped pseudo-inverse.

    ``dq = J^T (J J^T + damping^2 I)^-1 v`` per row (LU solve), as
    :func:`vsreplay.servo.kinematics.damped_least_squares`.

    Parameters
    ----------
    J : array_like, shape (B, 6, n), float
        Camera Jacobians (m/s and rad/s per unit joint velocity).
    V : array_like, shape (B, 6), float
        Camera body twists, m/s and rad/s.
    damping : float or array_like, shape (B,)
        In the Jacobian's units (>= 0).

    Returns
    -------
    dQ : ndarray, shape (B, n), float64
        rad/s or m/s.
    """
    J = _jacobians(J)
    V = _rows(V, 6, "V")
    if len(V) != len(J):
        raise ValueError(f"V: expected {len(J)} rows (one per Jacobian), got {len(V)}")
    d2 = np.broadcast_to(np.asarray(damping, dtype=np.float64) ** 2, (len(J),))
    A = J @ np.swapaxes(J, 1, 2) + d2[:, None, None] * np.eye(6)
    return (np.swapaxes(J, 1, 2) @ np.linalg.solve(A, V[:, :, None]))[:, :, 0]


def limit_margins_many(Q, q_min, q_max):
    """Normalised distance of each joint of each row to its nearest limit.

    Parameters
    ----------
    Q : array_like, shape (B, n), float
        Joint positions, rad or m.
    q_min, q_max : array_like, shape (n,), float
        Limits, rad or m.

    Returns
    -------
    margin : ndarray, shape (B, n), float64
        ``min(q - q_min, q_max - q) / (q_max - q_min)``: 0.5 at mid-range, 0 on a limit,
        negative outside.
    """
    q_min, q_max = np.asarray(q_min, dtype=np.float64), np.asarray(q_max, dtype=np.float64)
    Q = _rows(Q, len(q_min), "Q")
    return np.minimum(Q - q_min, q_max - Q) / (q_max - q_min)


def joint_step_many(Q, dQ, dq_max, q_min, q_max, dt, clamp):
    """One control period in joint space for ``B`` rows:
    :func:`vsreplay.servo.kinematics.joint_step` of each row, the same floats.

    Parameters
    ----------
    Q, dQ : array_like, shape (B, n), float
        Joint positions (rad or m) and velocities (rad/s or m/s).
    dq_max, q_min, q_max : array_like, shape (n,), float
        Speed and position limits.
    dt : float
        s.
    clamp : bool or array_like of bool, shape (B,)
        At a limit, clamp the row's joints to it (else leave them at ``q``).

    Returns
    -------
    Q_next : ndarray, shape (B, n), float64
        Per row ``q + dq dt`` (clamped), or ``q`` when a limit is hit and not clamped.
    dQ_applied : ndarray, shape (B, n), float64
        The joint velocities applied: ``dq`` scaled down by its largest ratio to
        ``dq_max`` when that exceeds 1, ``(q_next - q) / dt`` when clamped.
    outcome : ndarray, shape (B,), int64
        :data:`~vsreplay.servo.kinematics.STEP_FREE`, ``STEP_CLAMPED`` or ``STEP_HIT``.
    """
    dq_max, q_min, q_max = (np.asarray(a, dtype=np.float64) for a in (dq_max, q_min, q_max))
    Q, dQ = _rows(Q, len(dq_max), "Q"), _rows(dQ, len(dq_max), "dQ")
    if Q.shape != dQ.shape:
        raise ValueError(f"dQ: expected the shape of Q {Q.shape}, got {dQ.shape}")
    clamp = np.broadcast_to(np.asarray(clamp, dtype=bool), (len(Q),))
    with np.errstate(all="ignore"):  # inf / inf and a zero dt: IEEE results, as compiled
        ratio = np.max(np.abs(dQ) / dq_max, axis=1, initial=0.0)  # NaN propagates
        dQ = dQ / np.where(ratio > 1.0, ratio, 1.0)[:, None]
        Q_next = Q + dQ * dt
        outside = np.any((Q_next < q_min) | (Q_next > q_max), axis=1)
        clamped = np.minimum(np.maximum(Q_next, q_min), q_max)
        dQ_clamped = (clamped - Q) / dt
    is_clamped, is_hit = (outside & clamp)[:, None], (outside & ~clamp)[:, None]
    Q_next = np.where(is_clamped, clamped, np.where(is_hit, Q, Q_next))
    dQ = np.where(is_clamped, dQ_clamped, dQ)
    outcome = np.where(outside, np.where(clamp, STEP_CLAMPED, STEP_HIT), STEP_FREE)
    return Q_next, dQ, outcome.astype(np.int64)
