"""Batched kinematics of vsreplay.servo.chain, each number checked against a reference.

References: Pinocchio through :class:`Robot` (poses and Jacobians, named robots and
hand-written URDFs), finite differences of the batched poses through ``se3.log`` (the
Jacobian, independently of Pinocchio), and the compiled single-trial functions of
vsreplay.servo.kinematics row by row (manipulability, damped least squares, limit
margins, the joint step).
"""

import re
import types

import numpy as np
import pinocchio as pin
import pytest

from vsreplay.errors import InputError
from vsreplay.geometry import se3
from vsreplay.servo import kinematics
from vsreplay.servo.chain import (
    PRISMATIC,
    REVOLUTE,
    SerialChain,
    cam2world_many,
    damped_least_squares_many,
    jacobian_many,
    joint_step_many,
    kinematics_many,
    limit_margins_many,
    manipulability_many,
)
from vsreplay.servo.robots import Robot, load_robot

TOL_M = 1e-12      # m: translations, and m/s per unit joint velocity
TOL_ROT = 1e-12    # rotation-matrix entries, and rad/s per unit joint velocity
TOL_REL = 1e-12    # relative, against the compiled single-trial functions
N_Q = 50


@pytest.fixture(scope="module", params=["gantry", "arm"])
def robot(request):
    return load_robot(request.param)


@pytest.fixture(scope="module")
def chain(robot):
    return SerialChain.from_robot(robot)


def _random_q(robot, rng, n, beyond=0.0):
    """``n`` joint positions uniform in the limits widened by ``beyond`` of their span."""
    span = robot.q_max - robot.q_min
    return rng.uniform(robot.q_min - beyond * span, robot.q_max + beyond * span,
                       size=(n, robot.dof))


def _pinocchio(robot, Q):
    """(cam2world (B, 4, 4), J (B, 6, n)) of each row by Pinocchio."""
    return (np.array([robot.cam2world(q) for q in Q]),
            np.array([robot.jacobian(q) for q in Q]))


def _assert_matches_pinocchio(robot, chain, Q):
    T, J = kinematics_many(chain, Q)
    T_ref, J_ref = _pinocchio(robot, Q)
    assert T.shape == (len(Q), 4, 4) and J.shape == (len(Q), 6, robot.dof)
    assert np.abs(T[:, :3, 3] - T_ref[:, :3, 3]).max() <= TOL_M
    assert np.abs(T[:, :3, :3] - T_ref[:, :3, :3]).max() <= TOL_ROT
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(Q), 4)))
    assert np.abs(J[:, :3] - J_ref[:, :3]).max() <= TOL_M
    assert np.abs(J[:, 3:] - J_ref[:, 3:]).max() <= TOL_ROT


# --- the chain read from the model -----------------------------------------------------


def test_chain_of_the_named_robots():
    gantry = SerialChain.from_robot(load_robot("gantry"))
    assert gantry.kinds.tolist() == [PRISMATIC] * 3 + [REVOLUTE] * 3
    np.testing.assert_array_equal(gantry.axes, [[1, 0, 0], [0, 1, 0], [0, 0, 1],
                                                [0, 0, 1], [1, 0, 0], [0, 1, 0]])
    arm = SerialChain.from_robot(load_robot("arm"))
    assert arm.kinds.tolist() == [REVOLUTE] * 6 and arm.cam_joint == 5
    # the camera 6 cm off the W2 axis, 7 cm (flange) + 5 cm (hand-eye) beyond W1's frame
    np.testing.assert_allclose(arm.cam2joint[:3, 3], [0.0, 0.06, 0.12], rtol=0, atol=1e-15)
    for c, r in ((gantry, load_robot("gantry")), (arm, load_robot("arm"))):
        assert c.joint_names == r.joint_names and c.dof == r.dof
        np.testing.assert_array_equal(c.q_min, r.q_min)
        np.testing.assert_array_equal(c.q_max, r.q_max)
        np.testing.assert_array_equal(c.dq_max, r.dq_max)
        assert not c.placements.flags.writeable and not c.q_min.flags.writeable


# --- poses and Jacobians against Pinocchio ---------------------------------------------


@pytest.mark.parametrize("beyond", [0.0, 0.2], ids=["inside", "beyond"])
def test_poses_and_jacobians_match_pinocchio(robot, chain, beyond):
    Q = _random_q(robot, np.random.default_rng(11), N_Q, beyond)
    _assert_matches_pinocchio(robot, chain, Q)
    T, J = kinematics_many(chain, Q)
    np.testing.assert_array_equal(cam2world_many(chain, Q), T)
    np.testing.assert_array_equal(jacobian_many(chain, Q), J)


def test_jacobian_is_the_derivative_of_the_poses(robot, chain):
    """Column j = se3.log(T(q)^-1 T(q + h e_j)) / h, to 1e-6 (m/s, rad/s), h = 1e-7."""
    h = 1e-7
    Q = _random_q(robot, np.random.default_rng(12), 5)
    J = jacobian_many(chain, Q)
    for b, q in enumerate(Q):
        T0 = cam2world_many(chain, q[None])[0]
        T1 = cam2world_many(chain, q + h * np.eye(robot.dof))
        fd = np.array([se3.log(se3.invert(T0) @ T) / h for T in T1]).T
        assert np.abs(fd - J[b]).max() <= 1e-6


def test_empty_batch_and_bad_shapes(chain):
    T, J = kinematics_many(chain, np.zeros((0, chain.dof)))
    assert T.shape == (0, 4, 4) and J.shape == (0, 6, chain.dof)
    with pytest.raises(ValueError, match=rf"Q: expected shape \(B, {chain.dof}\)"):
        cam2world_many(chain, np.zeros(chain.dof))


# --- hand-written URDFs ----------------------------------------------------------------

_LIMIT = '<limit lower="-1.5" upper="1.5" velocity="1" effort="1"/>'


def _joint(name, kind, parent, child, xyz="0 0 0.2", rpy="0 0 0", axis="0 0 1"):
    limit = _LIMIT if kind in ("revolute", "prismatic") else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/>'
            f'<axis xyz="{axis}"/>{limit}</joint>')


def _urdf(tmp_path, joints, name="t"):
    links = sorted(set(re.findall(r'link="([^"]+)"', "".join(joints))))
    text = (f'<?xml version="1.0"?><robot name="{name}">'
            + "".join(f'<link name="{link}"/>' for link in links) + "".join(joints)
            + "</robot>")
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return path


_UNALIGNED = [
    _joint("tilt", "revolute", "base", "l1", xyz="0.1 -0.2 0.3", rpy="0.3 -0.2 0.1",
           axis="1 1 0"),
    _joint("slide", "prismatic", "l1", "l2", xyz="0 0.1 0.2", axis="0.6 0 0.8"),
    _joint("yaw", "revolute", "l2", "l3", rpy="0 0.4 0", axis="0 0 -1"),
    _joint("lift", "prismatic", "l3", "l4", axis="0 0 1"),
    _joint("roll", "revolute", "l4", "l5", xyz="0.05 0 0.1", axis="1 0 0"),
    _joint("tool", "fixed", "l5", "tip", xyz="0 0 0.07", rpy="0.5 0 0"),
]


def test_unaligned_and_prismatic_joints_match_pinocchio(tmp_path):
    base2world = se3.pose_from_thetau([0.3, -0.1, 0.5], [0.2, -0.4, 0.9])
    cam2flange = se3.pose_from_thetau([0.0, 0.06, 0.05], [0.1, 0.2, -0.3])
    robot = Robot.from_urdf(_urdf(tmp_path, _UNALIGNED), base2world=base2world,
                            cam2flange=cam2flange)
    chain = SerialChain.from_robot(robot)
    names = [robot._model.joints[j].shortname() for j in range(1, 6)]
    assert names == ["JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned",
                     "JointModelRevoluteUnaligned", "JointModelPZ", "JointModelRX"]
    assert chain.kinds.tolist() == [REVOLUTE, PRISMATIC, REVOLUTE, PRISMATIC, REVOLUTE]
    np.testing.assert_allclose(chain.axes[0], [0.5**0.5, 0.5**0.5, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(chain.axes[2], [0.0, 0.0, -1.0])
    Q = _random_q(robot, np.random.default_rng(13), N_Q, 0.2)
    _assert_matches_pinocchio(robot, chain, Q)


@pytest.mark.parametrize(("flange", "cam_joint"), [("l2", 1), ("base", -1)])
def test_camera_on_an_earlier_link_matches_pinocchio(tmp_path, flange, cam_joint):
    """The joints after the camera's do not move it: zero columns, as in Pinocchio."""
    robot = Robot.from_urdf(_urdf(tmp_path, _UNALIGNED), flange_frame=flange,
                            base2world=se3.pose_from_thetau([0.3, 0, 0], [0, 0.2, 0]),
                            cam2flange=se3.pose_from_thetau([0.0, 0.06, 0.05], [0.1, 0, 0]))
    chain = SerialChain.from_robot(robot)
    assert chain.cam_joint == cam_joint
    Q = _random_q(robot, np.random.default_rng(14), 10)
    _assert_matches_pinocchio(robot, chain, Q)
    np.testing.assert_array_equal(jacobian_many(chain, Q)[:, :, cam_joint + 1:], 0.0)


@pytest.mark.parametrize("branch", ["l1", "base"])
def test_a_tree_is_refused_naming_the_joint(tmp_path, branch):
    """A second child of the first moving link, or a second chain from the base."""
    joints = [*_UNALIGNED[:3], _joint("side", "revolute", branch, "side_link")]
    robot = Robot.from_urdf(_urdf(tmp_path, joints), flange_frame="l3")  # Pinocchio: a tree
    model = robot._model
    # the first joint in Pinocchio's (depth-first) order not hanging from the one before
    j = next(j for j in range(1, model.njoints) if model.parents[j] != j - 1)
    parent = model.parents[j]
    parent = "the world" if parent == 0 else f"joint '{model.names[parent]}'"
    with pytest.raises(ValueError, match=rf"joint '{model.names[j]}': hangs from {parent}, "
                                         rf"not from joint '{model.names[j - 1]}': "
                                         r"expected a serial chain"):
        SerialChain.from_robot(robot)


@pytest.mark.parametrize("kind", ["continuous", "floating", "planar"])
def test_robots_py_refuses_other_urdf_joint_types_first(tmp_path, kind):
    """Robot.from_urdf refuses these (InputError naming the joint) before any chain."""
    joints = [_UNALIGNED[0], _joint("odd", kind, "l1", "l2")]
    with pytest.raises(InputError, match="odd"):
        Robot.from_urdf(_urdf(tmp_path, joints))


@pytest.mark.parametrize("joint_model", [
    pin.JointModelRUBZ(),                       # continuous (URDF "continuous")
    pin.JointModelRevoluteUnboundedUnaligned(),
    pin.JointModelHZ(0.01),                     # helical: one dof, nq == nv
    pin.JointModelSphericalZYX(),               # three dofs, nq == nv
    pin.JointModelTranslation(),
    pin.JointModelFreeFlyer(),
], ids=lambda m: m.shortname())
def test_chain_refuses_other_pinocchio_joints_naming_them(joint_model):
    """What a URDF cannot bring through Robot but a Pinocchio model can hold."""
    model = pin.Model()
    first = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "first")
    odd = model.addJoint(first, joint_model, pin.SE3.Identity(), "odd")
    cam = model.addFrame(pin.Frame("cam", odd, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    stub = types.SimpleNamespace(_model=model, _cam_id=cam, q_min=-np.ones(model.nq),
                                 q_max=np.ones(model.nq), dq_max=np.ones(model.nq))
    with pytest.raises(ValueError, match=rf"joint 'odd': expected a revolute or prismatic "
                                         rf"joint, got Pinocchio's {joint_model.shortname()}"):
        SerialChain.from_robot(stub)


# --- per-step functions against the compiled single-trial ones -------------------------


def _assert_close_rel(a, b):
    assert np.all(np.abs(a - b) <= TOL_REL * np.maximum(np.abs(b), 1e-300))


def test_manipulability_and_damped_least_squares_match_kinematics(robot, chain):
    rng = np.random.default_rng(15)
    J = jacobian_many(chain, _random_q(robot, rng, N_Q))
    V = rng.normal(scale=[0.1, 0.1, 0.1, 0.3, 0.3, 0.3], size=(N_Q, 6))
    m = manipulability_many(J)
    m_ref = np.array([kinematics.manipulability_of(j) for j in J])
    assert m.shape == (N_Q,) and np.all(m_ref > 0)
    _assert_close_rel(m, m_ref)
    damping = rng.uniform(0.0, 0.05, N_Q)
    for d in (0.0, 1e-3, damping):
        dQ = damped_least_squares_many(J, V, d)
        per_row = np.broadcast_to(d, (N_Q,))
        ref = np.array([kinematics.damped_least_squares(J[b], V[b], float(per_row[b]))
                        for b in range(N_Q)])
        assert dQ.shape == (N_Q, robot.dof)
        # per row relative to the row's largest joint velocity (its solve's scale)
        scale = np.abs(ref).max(axis=1, keepdims=True)
        assert np.all(np.abs(dQ - ref) <= TOL_REL * scale)


def test_manipulability_at_a_singularity_is_zero():
    J = np.zeros((2, 6, 6))
    J[1, :, :5] = np.random.default_rng(16).normal(size=(6, 5))  # rank 5
    m = manipulability_many(J)
    assert m[0] == 0.0 and m[1] == kinematics.manipulability_of(J[1]) and m[1] < 1e-12


def test_limit_margins_match_kinematics(robot):
    Q = _random_q(robot, np.random.default_rng(17), N_Q, 0.2)
    Q[0] = robot.q_min
    Q[1, 0] = np.nan
    margins = limit_margins_many(Q, robot.q_min, robot.q_max)
    ref = np.array([kinematics.limit_margins(q, robot.q_min, robot.q_max) for q in Q])
    assert np.isnan(margins[1, 0]) and np.isnan(ref[1, 0])
    ok = ~np.isnan(ref)
    _assert_close_rel(margins[ok], ref[ok])
    np.testing.assert_array_equal(margins[0], 0.0)
    assert (margins < 0).any() and (margins > 0).any()


def _step_rows(robot, rng):
    """Joint positions and velocities whose step is free, scaled, clamped, hit or NaN."""
    n, mid = robot.dof, 0.5 * (robot.q_min + robot.q_max)
    Q = np.tile(mid, (12, 1))
    dQ = np.tile(0.3 * robot.dq_max, (12, 1)) * rng.uniform(-1, 1, size=(12, n))
    dQ[1] *= 10.0                                  # too fast: scaled, still free
    Q[2, 0], dQ[2, 0] = robot.q_max[0] - 1e-4, robot.dq_max[0]         # over the upper limit
    Q[3, -1], dQ[3, -1] = robot.q_min[-1] + 1e-4, -5 * robot.dq_max[-1]  # scaled, still out
    Q[4, 1] = robot.q_max[1] + 0.1                 # already outside
    Q[5, 2] = robot.q_min[2]                       # on a limit, moving along it
    dQ[5, 2] = 0.0
    dQ[6, 0] = np.nan                              # NaN velocity: ratio NaN, not scaled
    Q[7, 1] = np.nan                               # NaN position: never outside
    dQ[8] = 0.0                                    # at rest
    dQ[9, 0] = np.inf                              # inf velocity: ratio inf
    Q[10, 0], dQ[10, 0] = robot.q_max[0] - 1e-4, robot.dq_max[0]  # out and a NaN elsewhere
    dQ[10, 1] = np.nan
    Q[11] = robot.q_min - 1e-3                     # all outside below
    return Q, dQ


@pytest.mark.parametrize("clamp", [True, False])
def test_joint_step_matches_kinematics_row_by_row(robot, clamp):
    Q, dQ = _step_rows(robot, np.random.default_rng(18))
    dt = 0.04
    Q_next, dQ_applied, outcome = joint_step_many(Q, dQ, robot.dq_max, robot.q_min,
                                                  robot.q_max, dt, clamp)
    assert outcome.shape == (len(Q),) and outcome.dtype == np.int64
    for b in range(len(Q)):
        q_ref, dq_ref, out_ref = kinematics.joint_step(Q[b], dQ[b], robot.dq_max,
                                                       robot.q_min, robot.q_max, dt, clamp)
        assert outcome[b] == out_ref, b
        np.testing.assert_array_equal(Q_next[b], q_ref, err_msg=f"row {b}")
        np.testing.assert_array_equal(dQ_applied[b], dq_ref, err_msg=f"row {b}")
    hit = kinematics.STEP_CLAMPED if clamp else kinematics.STEP_HIT
    assert set(outcome.tolist()) == {kinematics.STEP_FREE, hit}
    assert outcome[[0, 1, 5, 6, 7, 8, 9]].tolist() == [kinematics.STEP_FREE] * 7
    assert outcome[[2, 3, 4, 10, 11]].tolist() == [hit] * 5
    # the too-fast row moves at its fastest joint's limit
    assert np.max(np.abs(dQ_applied[1]) / robot.dq_max) == pytest.approx(1.0, rel=1e-15)


def test_joint_step_clamp_per_row(robot):
    Q, dQ = _step_rows(robot, np.random.default_rng(19))
    clamp = np.arange(len(Q)) % 2 == 0
    Q_next, dQ_applied, outcome = joint_step_many(Q, dQ, robot.dq_max, robot.q_min,
                                                  robot.q_max, 0.04, clamp)
    for b in range(len(Q)):
        ref = kinematics.joint_step(Q[b], dQ[b], robot.dq_max, robot.q_min, robot.q_max,
                                    0.04, bool(clamp[b]))
        assert outcome[b] == ref[2]
        np.testing.assert_array_equal(Q_next[b], ref[0])
        np.testing.assert_array_equal(dQ_applied[b], ref[1])
    assert set(outcome.tolist()) == {kinematics.STEP_FREE, kinematics.STEP_CLAMPED,
                                     kinematics.STEP_HIT}
