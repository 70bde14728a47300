"""kvs-core against Pinocchio (the `pin` package): FK, Jacobians, J̇q̇, RNEA, G, nle, CRBA, the
Coriolis matrix and ABA, to 1e-9 on the shipped presets and on third-party URDFs from
example-robot-data (UR5, Franka Panda with locked fingers, Unitree Z1 with locked gripper)."""

import json
import pathlib
import subprocess

import numpy as np
import pinocchio as pin
import pytest

import kvs

ROOT = pathlib.Path(__file__).resolve().parents[2]
MODELS = ROOT / "crates" / "kvs-core" / "models"
ERD = pathlib.Path(pin.__file__).resolve().parents[4] / "share" / "example-robot-data" / "robots"
TOL = 1e-9

CASES = [
    ("m16ib", MODELS / "m16ib.urdf", 6, "tool0", {}),
    ("planar2", MODELS / "planar2.urdf", 2, "tool0", {}),
    ("ur5", ERD / "ur_description" / "urdf" / "ur5_robot.urdf", 6, "tool0", {}),
    (
        "panda",
        ERD / "panda_description" / "urdf" / "panda.urdf",
        7,
        "panda_hand_tcp",
        {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
    ),
    ("z1", ERD / "z1_description" / "urdf" / "z1.urdf", 6, None, {"jointGripper": -0.3}),
]


@pytest.fixture(scope="module")
def exe(crosscheck_exe):
    return crosscheck_exe


def kvs_results(exe, path, dof, tool, locks, states):
    args = [str(exe), str(path), str(dof)]
    if tool:
        args += ["--tool", tool]
    for name, value in locks.items():
        args += ["--lock", f"{name}={value!r}"]
    text = "\n".join(" ".join(repr(float(x)) for x in row) for row in states) + "\n"
    out = subprocess.run(args, input=text, capture_output=True, text=True, check=True)
    return [json.loads(line) for line in out.stdout.splitlines()]


def pin_model(path, locks, transmissions):
    full = pin.buildModelFromUrdf(str(path))
    if locks:
        q_ref = pin.neutral(full)
        ids = []
        for name, value in locks.items():
            jid = full.getJointId(name)
            ids.append(jid)
            q_ref[full.joints[jid].idx_q] = value
        model = pin.buildReducedModel(full, ids, q_ref)
    else:
        model = full
    return model


@pytest.mark.parametrize("name,path,dof,tool,locks", CASES, ids=[c[0] for c in CASES])
def test_against_pinocchio(exe, name, path, dof, tool, locks):
    assert path.exists(), f"{path} missing (pip install example-robot-data pin)"
    rng = np.random.default_rng(1234)
    model = pin_model(path, locks, None)
    assert model.nq == dof and model.nv == dof
    n = 25
    states = np.hstack([rng.uniform(-2.5, 2.5, (n, dof)), rng.uniform(-2, 2, (n, dof)), rng.uniform(-5, 5, (n, dof))])
    results = kvs_results(exe, path, dof, tool, locks, states)
    assert len(results) == n
    # Same joint order; gravity and rotor inertia (armature) taken from the kvs model.
    names = [model.names[i] for i in range(1, model.njoints)]
    assert names == results[0]["joints"]
    model.gravity.linear = np.array(results[0]["gravity_vector"])
    model.armature = np.array(results[0]["armature"])
    data = model.createData()
    if tool is not None:
        fid = model.getFrameId(tool)
    else:
        # No tool given: kvs uses the last moving link's frame.
        fid = model.getFrameId(model.names[model.njoints - 1], pin.JOINT)
    worst = 0.0
    for row, res in zip(states, results):
        q, v, a = row[:dof], row[dof : 2 * dof], row[2 * dof :]

        def check(label, ours, theirs):
            nonlocal worst
            ours = np.asarray(ours, dtype=float).reshape(np.shape(theirs))
            err = np.max(np.abs(ours - theirs)) / max(1.0, np.max(np.abs(theirs)))
            worst = max(worst, err)
            assert err < TOL, f"{name} {label}: relative error {err:.3e}"

        check("rnea", res["rnea"], pin.rnea(model, data, q, v, a))
        check("gravity", res["gravity"], pin.computeGeneralizedGravity(model, data, q))
        check("nle", res["nle"], pin.nonLinearEffects(model, data, q, v))
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        check("crba", res["crba"], m)
        check("coriolis matrix", res["coriolis"], pin.computeCoriolisMatrix(model, data, q, v))
        tau = pin.rnea(model, data, q, v, a)
        check("aba", res["aba"], pin.aba(model, data, q, v, tau))
        pin.forwardKinematics(model, data, q, v, np.zeros(dof))
        pin.updateFramePlacements(model, data)
        oMf = data.oMf[fid]
        check("tool pose", res["tool"], np.hstack([oMf.rotation, oMf.translation[:, None]]))
        j = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        check("jacobian", res["jacobian"], j)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        check("jdot_qdot", res["jdot_qdot"], acc.vector)
        # Every named link frame kvs keeps exists in Pinocchio at the same pose.
        for fname, pose in res["frames"].items():
            if model.existFrame(fname, pin.BODY):
                f = data.oMf[model.getFrameId(fname, pin.BODY)]
                check(f"frame {fname}", pose, np.hstack([f.rotation, f.translation[:, None]]))
    print(f"{name}: worst relative difference to Pinocchio {worst:.2e} over {n} states")


TREES = [
    ("panda_hand", ERD / "panda_description" / "urdf" / "panda.urdf", "panda_hand", 7),
    ("baxter_left_arm", ERD / "baxter_description" / "urdf" / "baxter.urdf", "left_hand_link", 7),
    ("solo12_front_left_leg", ERD / "solo_description" / "robots" / "solo12.urdf", "FL_FOOT", 3),
    ("anymal_left_front_leg", ERD / "anymal_b_simple_description" / "robots" / "anymal.urdf", "LF_FOOT", 3),
    ("talos_left_arm_with_torso", ERD / "talos_data" / "robots" / "talos_full_v2.urdf", "arm_left_7_link", 9),
    ("tiago_arm_with_torso_lift", ERD / "tiago_description" / "robots" / "tiago.urdf", "arm_7_link", 8),
    ("pr2_left_arm_with_torso_lift", ERD / "pr2_description" / "urdf" / "pr2.urdf", "l_gripper_palm_link", 8),
]


def to_pin_q(model, q):
    """kvs's joint angles as Pinocchio's configuration (a continuous joint is (cos, sin))."""
    out = []
    for i, value in enumerate(q):
        if model.joints[i + 1].nq == 2:
            out += [np.cos(value), np.sin(value)]
        else:
            out.append(value)
    return np.array(out)


def reduced_reference(path, m):
    """Pinocchio's model of `path` reduced with the locks kvs reports for `m`, with kvs's
    gravity and armature: the reference for a chain kvs loaded out of a tree."""
    locked = dict(m.urdf_report["locked"])
    full = pin.buildModelFromUrdf(str(path))
    q_ref = pin.neutral(full)
    ids = []
    for jname, value in locked.items():
        jid = full.getJointId(jname)
        ids.append(jid)
        jm = full.joints[jid]
        if jm.nq == 2:  # continuous: (cos, sin)
            q_ref[jm.idx_q : jm.idx_q + 2] = [np.cos(value), np.sin(value)]
        else:
            q_ref[jm.idx_q] = value
    reduced = pin.buildReducedModel(full, ids, q_ref) if ids else full
    assert [reduced.names[i] for i in range(1, reduced.njoints)] == m.joint_names
    reduced.gravity.linear = np.asarray(m.gravity_vector)
    reduced.armature = np.asarray(m.armature)
    return reduced


def worst_dynamics_difference(m, reduced, states, seed=7):
    """Largest relative RNEA and CRBA difference between kvs and Pinocchio at random states, and
    the last state (kvs coordinates)."""
    data = reduced.createData()
    rng = np.random.default_rng(seed)
    worst, dof = 0.0, m.dof
    for _ in range(states):
        q = rng.uniform(np.maximum(m.lower_limits, -2.5), np.minimum(m.upper_limits, 2.5))
        v, a = rng.uniform(-2, 2, dof), rng.uniform(-5, 5, dof)
        qp = to_pin_q(reduced, q)
        tau = pin.rnea(reduced, data, qp, v, a)
        mm = pin.crba(reduced, data, qp)
        mm = np.triu(mm) + np.triu(mm, 1).T
        for ours, theirs in ((m.rnea(q, v, a, friction=False), tau), (m.mass_matrix(q), mm)):
            worst = max(worst, np.max(np.abs(ours - theirs)) / max(1.0, np.max(np.abs(theirs))))
    return worst, q


@pytest.mark.parametrize("name,path,tool,dof", TREES, ids=[t[0] for t in TREES])
def test_tree_robots_load_their_chain_by_tool_name(name, path, tool, dof):
    # Only the tool is named: the chain to it is controlled, every other moving joint locked
    # (at 0 clamped into its limits, mimic joints following their leader), as the report says.
    # Pinocchio's model reduced with the same locks is the reference for RNEA and CRBA.
    assert path.exists(), f"{path} missing (pip install example-robot-data pin)"
    m = kvs.Model.from_urdf(path, tool=tool)
    assert m.dof == dof
    reduced = reduced_reference(path, m)
    worst, q = worst_dynamics_difference(m, reduced, 20)
    assert worst < TOL, f"{name}: relative error {worst:.3e}"
    # The tool frame is where Pinocchio puts the link.
    data = reduced.createData()
    pin.forwardKinematics(reduced, data, to_pin_q(reduced, q))
    pin.updateFramePlacements(reduced, data)
    f = data.oMf[reduced.getFrameId(tool)]
    pose = m.fk(q)
    np.testing.assert_allclose(pose[:3, :3], f.rotation, atol=1e-9)
    np.testing.assert_allclose(pose[:3, 3], f.translation, atol=1e-9)
    print(f"{name}: {dof} joints, {len(m.urdf_report['locked'])} locked, worst relative difference {worst:.1e}")
