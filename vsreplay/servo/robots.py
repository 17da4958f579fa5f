"""Robots of the servo twin: kinematic manipulators loaded from URDF through Pinocchio.

A :class:`Robot` carries an eye-in-hand camera (``cam2flange``) and is placed in the
world, the target's frame (``base2world``). Its Jacobian maps joint velocities to the
camera's body twist ``v = (v_x, v_y, v_z, w_x, w_y, w_z)`` in the current camera frame,
the screw the control laws compute: ``cam2world(t + dt) = cam2world(t) @ se3.exp(v dt)``.
Integration in joint space (``q + dq dt``) is the caller's.
"""

import contextlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from vsreplay.errors import InputError
from vsreplay.geometry import _check, se3
from vsreplay.servo.catalogue import ROBOTS
from vsreplay.servo.kinematics import damped_least_squares, limit_margins, manipulability_of

URDF_DIR = Path(__file__).parent / "urdf"

# Default hand-eye of each named robot: optical axis along the flange z (the last joint's
# axis), camera centre 6 cm off that axis along the flange y and some cm in front of the
# flange (the gantry's flange frame is its wrist centre, so its camera sits further out).
_CAM2FLANGE = {
    "gantry": se3.make_pose(np.eye(3), [0.0, 0.06, 0.15]),
    "arm": se3.make_pose(np.eye(3), [0.0, 0.06, 0.05]),
}


def _world2base(euler_axes, euler_deg, target_in_base):
    """The world (target) frame in base coordinates: intrinsic Euler angles, origin (m)."""
    rotation = Rotation.from_euler(euler_axes, euler_deg, degrees=True).as_matrix()
    return se3.make_pose(rotation, target_in_base)


# Default placement of each named robot relative to the target (world) frame, chosen so
# that the three camera poses of Cervera et al.'s tasks are reachable inside the joint
# limits with margin (tests/test_robots.py reaches them). Written as the world in the base:
# gantry: the first task's camera looks along the base direction (0, cos 25, sin 25 deg)
#   (wrist q5 = 25 deg, between its -0.3 rad limit and its q5 = 90 deg singularity),
#   rolled by -50 deg about that axis; the target at (-0.100, 0.445, 0.410) m in the
#   base, which centres the carriages over the three tasks.
# arm: the world z points down and away from the robot, 25 deg from the vertical
#   (base (sin 25, 0, -cos 25)), rolled by 135 deg; the target 0.85 m in front of the
#   base and 0.30 m above its mounting plane.
_BASE2WORLD = {
    "gantry": se3.invert(_world2base("XZ", [25.0 - 90.0, -50.0], [-0.100, 0.445, 0.410])),
    "arm": se3.invert(_world2base("YZ", [180.0 - 25.0, 135.0], [0.85, 0.0, 0.30])),
}

_IK_SEED = 20030101          # the fixed seed of the inverse kinematics' random starts
_IK_TOL = 1e-10              # m and rad


@dataclass(frozen=True, eq=False)
class Robot:
    """A serial manipulator with an eye-in-hand camera, placed in the target's frame.

    Build it with :meth:`from_urdf` or :func:`load_robot`. The Pinocchio model and its
    data are made once, here; the per-step calls (:meth:`cam2world`, :meth:`jacobian`)
    reuse them.

    Attributes
    ----------
    name : str
    urdf_path : Path
    flange_frame : str
        The URDF frame the camera is mounted on.
    cam2flange : ndarray, shape (4, 4), float64
        Hand-eye transform (camera coordinates into flange coordinates), m.
    base2world : ndarray, shape (4, 4), float64
        The robot's base placed in the world (the target/object frame), m.
    q_min, q_max : ndarray, shape (dof,), float64
        Joint position limits from the URDF, rad (revolute) or m (prismatic).
    dq_max : ndarray, shape (dof,), float64
        Joint velocity limits from the URDF, rad/s or m/s.
    joint_names : tuple of str
    """

    name: str
    urdf_path: Path
    flange_frame: str
    cam2flange: np.ndarray
    base2world: np.ndarray
    q_min: np.ndarray = field(init=False, repr=False)
    q_max: np.ndarray = field(init=False, repr=False)
    dq_max: np.ndarray = field(init=False, repr=False)
    joint_names: tuple = field(init=False)
    _model: object = field(init=False, repr=False)
    _data: object = field(init=False, repr=False)
    _cam_id: int = field(init=False, repr=False)

    def __post_init__(self):
        path = Path(self.urdf_path)
        cam2flange = _check.pose(self.cam2flange, "cam2flange").copy()
        base2world = _check.pose(self.base2world, "base2world").copy()
        model = _parse_urdf(path)
        if not model.existFrame(self.flange_frame):
            known = ", ".join(f.name for f in model.frames if f.name != "universe")
            raise InputError(f"{path}: no frame named {self.flange_frame!r} "
                             f"(the URDF has: {known})")
        # The world is Pinocchio's universe: place the base by moving every joint and
        # frame hanging from the universe, then hang the camera from the flange.
        placement = pin.SE3(base2world)
        for j in range(1, model.njoints):
            if model.parents[j] == 0:
                model.jointPlacements[j] = placement * model.jointPlacements[j]
        for f in model.frames:
            if f.parentJoint == 0 and f.name != "universe":
                f.placement = placement * f.placement
        flange = model.frames[model.getFrameId(self.flange_frame)]
        cam_id = model.addFrame(pin.Frame(
            "vsreplay_camera", flange.parentJoint, model.getFrameId(self.flange_frame),
            flange.placement * pin.SE3(cam2flange), pin.FrameType.OP_FRAME))
        names = tuple(model.names[1:])
        q_min = np.array(model.lowerPositionLimit, dtype=np.float64)
        q_max = np.array(model.upperPositionLimit, dtype=np.float64)
        dq_max = np.array(model.velocityLimit, dtype=np.float64)
        for i, joint in enumerate(names):
            if not (np.isfinite(q_min[i]) and np.isfinite(q_max[i]) and q_max[i] > q_min[i]):
                raise InputError(f"{path}: joint {joint!r}: expected finite position limits "
                                 f"lower < upper, got [{q_min[i]}, {q_max[i]}]")
            if not (np.isfinite(dq_max[i]) and dq_max[i] > 0):
                raise InputError(f"{path}: joint {joint!r}: expected a velocity limit > 0, "
                                 f"got {dq_max[i]}")
        for key, value in (("urdf_path", path), ("cam2flange", cam2flange),
                           ("base2world", base2world), ("q_min", q_min), ("q_max", q_max),
                           ("dq_max", dq_max), ("joint_names", names), ("_model", model),
                           ("_data", model.createData()), ("_cam_id", cam_id)):
            object.__setattr__(self, key, value)
        for a in (cam2flange, base2world, q_min, q_max, dq_max):
            a.flags.writeable = False

    @classmethod
    def from_urdf(cls, path, flange_frame=None, cam2flange=None, base2world=None, name=None):
        """Load a robot from a URDF file.

        Parameters
        ----------
        path : str or Path
            The URDF file. Every joint must be revolute or prismatic with finite
            position limits and a velocity limit > 0.
        flange_frame : str, optional
            The frame the camera is mounted on; default the URDF's last link.
        cam2flange, base2world : array_like, shape (4, 4), optional
            Hand-eye transform and base placement in the world (m); default identity.
        name : str, optional
            Default: the file's stem.

        Raises
        ------
        InputError
            The file is missing, does not parse, or lacks ``flange_frame``; the message
            names the file.
        """
        path = Path(path)
        if flange_frame is None:
            bodies = [f.name for f in _parse_urdf(path).frames
                      if f.type == pin.FrameType.BODY]
            flange_frame = bodies[-1]
        return cls(name=path.stem if name is None else name, urdf_path=path,
                   flange_frame=flange_frame,
                   cam2flange=np.eye(4) if cam2flange is None else cam2flange,
                   base2world=np.eye(4) if base2world is None else base2world)

    @property
    def dof(self):
        """Number of joints (int)."""
        return len(self.joint_names)

    def _q(self, q):
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.dof,):
            raise ValueError(f"q: expected shape ({self.dof},), got {q.shape}")
        return q

    def cam2world(self, q):
        """Camera pose for the joint positions ``q``.

        Parameters
        ----------
        q : array_like, shape (dof,), float
            Joint positions, rad or m.

        Returns
        -------
        cam2world : ndarray, shape (4, 4), float64
            Camera coordinates into world (target) coordinates, m.
        """
        pin.framesForwardKinematics(self._model, self._data, self._q(q))
        return self._data.oMf[self._cam_id].homogeneous

    def jacobian(self, q):
        """Camera Jacobian: the camera's body twist ``v_cam = J @ dq``.

        Parameters
        ----------
        q : array_like, shape (dof,), float
            Joint positions, rad or m.

        Returns
        -------
        J : ndarray, shape (6, dof), float64
            Rows ``(v_x, v_y, v_z, w_x, w_y, w_z)`` in the current camera frame (m/s and
            rad/s per unit joint velocity), columns the joints.
        """
        return pin.computeFrameJacobian(self._model, self._data, self._q(q), self._cam_id,
                                        pin.LOCAL)

    def joint_velocities(self, q, v_cam, damping=1e-3):
        """Joint velocities producing the camera screw ``v_cam`` (damped pseudo-inverse).

        ``dq = J^T (J J^T + damping^2 I)^-1 v_cam``; ``damping = 0`` is the exact inverse
        where ``J`` has full rank, a positive one bounds ``dq`` near a singularity.

        Parameters
        ----------
        q : array_like, shape (dof,), float
            Joint positions, rad or m.
        v_cam : array_like, shape (6,), float
            Camera body twist, m/s and rad/s in the camera frame.
        damping : float
            Damping, in the Jacobian's units (>= 0).

        Returns
        -------
        dq : ndarray, shape (dof,), float64
            rad/s or m/s.
        """
        v = _check.matrix(v_cam, (6,), "v_cam")
        if not (np.isfinite(damping) and damping >= 0):
            raise ValueError(f"damping: expected a finite value >= 0, got {damping}")
        return damped_least_squares(self.jacobian(q), v, float(damping))

    def manipulability(self, q):
        """Yoshikawa's manipulability ``sqrt(det(J J^T))`` (float, 0 at a singularity).

        Parameters
        ----------
        q : array_like, shape (dof,), float
            Joint positions, rad or m.
        """
        return manipulability_of(self.jacobian(q))

    def limit_margin(self, q):
        """Normalised distance of each joint to its nearest limit.

        Parameters
        ----------
        q : array_like, shape (dof,), float
            Joint positions, rad or m.

        Returns
        -------
        margin : ndarray, shape (dof,), float64
            ``min(q - q_min, q_max - q) / (q_max - q_min)``: 0.5 at mid-range, 0 on a
            limit, negative outside.
        """
        return limit_margins(self._q(q), self.q_min, self.q_max)

    def inverse_kinematics(self, cam2world, q0=None, max_iter=100):
        """Joint positions putting the camera at ``cam2world``, inside the joint limits.

        Damped Newton on the SE(3) log error with :meth:`jacobian`, joints clipped to
        their limits after each step. Starts, in order: ``q0``, mid-range, then random
        starts from a fixed-seed generator (so the answer is deterministic).

        Parameters
        ----------
        cam2world : array_like, shape (4, 4)
            Wanted camera pose in the world, m.
        q0 : array_like, shape (dof,), optional
            First start, rad or m.
        max_iter : int
            Newton steps per start.

        Returns
        -------
        q : ndarray, shape (dof,), float64
            Within the limits, the camera at ``cam2world`` to 1e-10 m and 1e-10 rad.

        Raises
        ------
        InputError
            No start converged: the pose is out of reach inside the joint limits.
        """
        target = pin.SE3(_check.pose(cam2world, "cam2world"))
        starts = [] if q0 is None else [np.clip(self._q(q0), self.q_min, self.q_max)]
        starts.append(0.5 * (self.q_min + self.q_max))
        rng = np.random.default_rng(_IK_SEED)
        starts += list(rng.uniform(self.q_min, self.q_max, size=(10, self.dof)))
        best = np.inf
        for q in starts:
            q, err = self._newton(target, q.copy(), max_iter)
            if err[0] < _IK_TOL and err[1] < _IK_TOL:
                return q
            best = min(best, max(err))
        raise InputError(
            f"{self.name}: camera pose out of reach inside the joint limits (best residual "
            f"{best:.3g} m or rad after {len(starts)} starts); pose t = "
            f"{np.round(target.translation, 4).tolist()} m")

    def _newton(self, target, q, max_iter):
        model, data, fid = self._model, self._data, self._cam_id
        err = (np.inf, np.inf)
        for _ in range(max_iter):
            pin.framesForwardKinematics(model, data, q)
            e = pin.log6(data.oMf[fid].actInv(target)).vector
            err = (np.linalg.norm(e[:3]), np.linalg.norm(e[3:]))
            if err[0] < _IK_TOL and err[1] < _IK_TOL:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            lam2 = 1e-12 if max(err) < 1e-3 else 1e-4
            dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)
            step = np.max(np.abs(dq))
            if step > 0.5:
                dq *= 0.5 / step
            q = np.clip(q + dq, self.q_min, self.q_max)
        return q, err


@contextlib.contextmanager
def _captured_stderr():
    """Capture what C++ code writes to file descriptor 2; yields a function giving the
    captured lines once the block is left."""
    saved = os.dup(2)
    lines = []
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield lambda: lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read(1 << 16).decode("utf-8", "replace").splitlines())


def _parse_urdf(path):
    """Pinocchio model of a URDF file, or InputError naming the file."""
    if not path.is_file():
        raise InputError(f"{path}: no such URDF file")
    from vsreplay import limits
    from vsreplay.fileio import read_bounded

    data = read_bounded(path, "URDF file", limits.MAX_URDF_BYTES)
    try:  # malformed XML: report it here rather than through urdfdom's console output
        root = ElementTree.fromstring(data)
    except ElementTree.ParseError as exc:
        raise InputError(f"{path}: not a valid URDF file (XML: {exc})") from None
    # bounded before Pinocchio parses it: urdfdom recurses along the chain (a 10,000-link
    # chain overflows its stack) and takes minutes on a huge file
    n_links, n_joints = len(root.findall("link")), len(root.findall("joint"))
    if max(n_links, n_joints) > limits.MAX_URDF_LINKS:
        raise InputError(f"{path}: {n_links} links and {n_joints} joints; the limit is "
                         f"{limits.MAX_URDF_LINKS} of each")
    with _captured_stderr() as said:  # urdfdom prints its complaints on fd 2
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError):
            model = None
    if model is None:
        first = next((ln.strip() for ln in said() if ln.strip().startswith("Error:")),
                     "Error: urdfdom rejected it")
        why = first.removeprefix("Error:").strip()
        raise InputError(f"{path}: not a valid URDF file ({why})") from None
    if model.nq == 0:
        raise InputError(f"{path}: expected a URDF with movable joints, found none")
    if model.nq != model.nv:
        bad = [model.names[j] for j in range(1, model.njoints)
               if model.joints[j].nq != model.joints[j].nv]
        raise InputError(f"{path}: expected revolute or prismatic joints, found "
                         f"continuous or multi-axis joints {bad}")
    return model


def load_robot(name_or_path, base2world=None, cam2flange=None):
    """A named robot (see :data:`ROBOTS`) or a user's URDF file.

    Parameters
    ----------
    name_or_path : str or Path
        ``"gantry"``, ``"arm"``, or a path to a ``.urdf`` file.
    base2world, cam2flange : array_like, shape (4, 4), optional
        Override the robot's default placement in the world and hand-eye (m). A user's
        URDF defaults to identity for both, and to its last link for the flange.

    Raises
    ------
    InputError
        An unknown name (the message lists the known ones), or a bad URDF file.
    """
    key = str(name_or_path)
    if key in ROBOTS:
        return Robot.from_urdf(
            URDF_DIR / f"{key}.urdf", flange_frame="flange", name=key,
            cam2flange=_CAM2FLANGE[key] if cam2flange is None else cam2flange,
            base2world=_BASE2WORLD[key] if base2world is None else base2world)
    if key.endswith(".urdf") or Path(key).is_file():
        return Robot.from_urdf(key, cam2flange=cam2flange, base2world=base2world)
    raise InputError(f"robot: unknown name {key!r}; expected one of "
                     f"{', '.join(ROBOTS)} or a path to a .urdf file")
