"""The arms beyond the M-16iB: the UR10 and Panda URDFs shipped under
crates/kvs-core/models/third_party are example-robot-data's, unchanged; ``law="auto"`` picks the
pose law for them and the tailored law for a spherical wrist; the pose law's command gives the
Panda's tool the commanded twist (against kvs's own Jacobian, itself checked against Pinocchio
in test_pinocchio.py)."""

import pathlib

import numpy as np
import pinocchio as pin
import pytest

import kvs

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "crates" / "kvs-core" / "models" / "third_party"
ERD = pathlib.Path(pin.__file__).resolve().parents[4] / "share" / "example-robot-data" / "robots"
PANDA_LOCKS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}


@pytest.mark.parametrize(
    "shipped,upstream",
    [("ur10.urdf", "ur_description/urdf/ur10_robot.urdf"), ("panda.urdf", "panda_description/urdf/panda.urdf")],
)
def test_shipped_urdfs_are_example_robot_datas(shipped, upstream):
    assert (SHIPPED / shipped).read_bytes() == (ERD / upstream).read_bytes()


def test_auto_picks_the_pose_law_without_a_spherical_wrist():
    assert kvs.JacobianKvs(kvs.Model.m16ib(), law="auto").law == "tailored"
    ur10 = kvs.Model.from_urdf(SHIPPED / "ur10.urdf", tool="tool0")
    assert kvs.JacobianKvs(ur10, law="auto").law == "pose"
    panda = kvs.Model.from_urdf(SHIPPED / "panda.urdf", tool="panda_hand_tcp", locked=PANDA_LOCKS)
    assert panda.dof == 7
    assert kvs.JacobianKvs(panda, law="auto").law == "pose"
    with pytest.raises(kvs.ConfigError):
        kvs.JacobianKvs(panda, law="sideways")


def test_the_pose_law_gives_the_panda_tool_the_commanded_twist():
    panda = kvs.Model.from_urdf(SHIPPED / "panda.urdf", tool="panda_hand_tcp", locked=PANDA_LOCKS)
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    kv = kvs.JacobianKvs(panda, kvs.KvsGains.linear(5.0), law="pose")
    target = panda.fk(q)
    qd, rep = kv.velocity(q, target)
    # On a still target the joints may move (the null-space posture), the tool does not.
    assert qd.shape == (7,) and np.max(np.abs(qd)) > 1e-3
    np.testing.assert_allclose(panda.jacobian(q) @ qd, np.zeros(6), atol=1e-12)
    v, w = np.array([0.05, -0.02, 0.01]), np.array([0.1, 0.0, -0.2])
    qd, _ = kv.velocity(q, target, velocity=v, angular_velocity=w)
    np.testing.assert_allclose(panda.jacobian(q) @ qd, np.concatenate([v, w]), atol=1e-9)
