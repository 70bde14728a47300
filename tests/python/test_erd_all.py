"""Every URDF of example-robot-data (installed by scripts/test.sh): the test picks a tool link
(the leaf with the most moving joints above it, at most 12, on a path without mimic coupling),
kvs loads the chain to it by that name alone, and RNEA and CRBA match Pinocchio's full model with
the locked joints held where kvs reports them (at rest): the chain's rows of RNEA and its block
of CRBA — or the file gives the specific error listed here. (Pinocchio's `buildReducedModel`
refuses some of these files, e.g. a link and a joint of one name; the full model does not.)"""

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import kvs
from test_pinocchio import ERD, TOL

MOVING = {"revolute", "continuous", "prismatic"}

# Files with no arm or leg to load, or a defect kvs reports: (error pattern, what loads instead).
EXPECTED = {
    "hector_description/robots/quadrotor_base.urdf": ("has 0 joints", None),
    "iris_description/robots/iris_simple.urdf": ("has 0 joints", None),
    "ur_description/urdf/ur3.urdf": ("root link", None),  # an empty <robot>
    # The gripper joint moves a massless link (a singular mass matrix): refused; the arm to the
    # wrist loads.
    "romeo_description/urdf/romeo_laas_small.urdf": ("no mass moves", {"tool": "l_wrist"}),
    # Transmissions of joints the reduced file dropped: strict refuses, "ignore" loads.

    "talos_data/robots/talos_left_arm.urdf": ("does not exist", {"transmissions": "ignore"}),
}

URDFS = sorted(p.relative_to(ERD).as_posix() for p in ERD.rglob("*.urdf"))


def pick_tool(path):
    """The leaf link with the most moving joints above it (<= 12), avoiding paths that carry a
    mimic joint or the leader of one; ties by name."""
    root = ET.parse(path).getroot()
    parent, leaders = {}, set()
    for j in root.findall("joint"):
        c, p = j.find("child"), j.find("parent")
        if c is None or p is None:
            continue
        parent[c.get("link")] = (p.get("link"), j.get("type"), j.get("name"), j.find("mimic") is not None)
        if j.find("mimic") is not None:
            leaders.add(j.find("mimic").get("joint"))
    inner = {p for (p, *_) in parent.values()}
    best = (-1, None)
    for link in sorted(l.get("name") for l in root.findall("link")):
        if link in inner:
            continue
        n, x, coupled = 0, link, False
        while x in parent:
            p, kind, name, mimic = parent[x]
            if kind in MOVING:
                n += 1
                coupled |= mimic or name in leaders
            x = p
        if n <= 12 and not coupled and n > best[0]:
            best = (n, link)
    return best


def full_reference_difference(m, path, states, seed=7):
    """Largest relative difference of kvs's RNEA and CRBA to Pinocchio's on the full model,
    the locked joints at kvs's reported values with zero velocity and acceleration."""
    # Gravity: kvs's standard gravity down the URDF root's z (kvs turns it into the frame of a
    # chosen base; Pinocchio's default magnitude is 9.81).
    full = pin.buildModelFromUrdf(str(path))
    full.gravity.linear = np.array([0.0, 0.0, -np.linalg.norm(m.gravity_vector)])
    data = full.createData()
    locked = dict(m.urdf_report["locked"])
    q0 = pin.neutral(full)

    def put(q, name, value):
        j = full.joints[full.getJointId(name)]
        if j.nq == 2:
            q[j.idx_q : j.idx_q + 2] = [np.cos(value), np.sin(value)]
        else:
            q[j.idx_q] = value

    for name, value in locked.items():
        put(q0, name, value)
    chain = [full.joints[full.getJointId(n)].idx_v for n in m.joint_names]
    for i, v in zip(chain, m.armature):
        full.armature[i] = v
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(states):
        q = rng.uniform(np.maximum(m.lower_limits, -2.5), np.minimum(m.upper_limits, 2.5))
        v, a = rng.uniform(-2, 2, m.dof), rng.uniform(-5, 5, m.dof)
        qf, vf, af = q0.copy(), np.zeros(full.nv), np.zeros(full.nv)
        for name, x in zip(m.joint_names, q):
            put(qf, name, x)
        vf[chain], af[chain] = v, a
        tau = pin.rnea(full, data, qf, vf, af)[chain]
        mm = pin.crba(full, data, qf)
        mm = (np.triu(mm) + np.triu(mm, 1).T)[np.ix_(chain, chain)]
        for ours, theirs in ((m.rnea(q, v, a, friction=False), tau), (m.mass_matrix(q), mm)):
            worst = max(worst, np.max(np.abs(ours - theirs)) / max(1.0, np.max(np.abs(theirs))))
    return worst


def test_the_list_is_example_robot_datas():
    assert len(URDFS) >= 60, f"{len(URDFS)} URDFs under {ERD}"


@pytest.mark.parametrize("rel", URDFS)
def test_every_example_robot_data_urdf_loads_its_chain_or_gives_the_expected_error(rel):
    path = ERD / rel
    n, tool = pick_tool(path) if rel != "ur_description/urdf/ur3.urdf" else (0, None)
    kwargs = {} if tool is None else {"tool": tool}
    if rel in EXPECTED:
        pattern, instead = EXPECTED[rel]
        with pytest.raises(kvs.UrdfError, match=pattern):
            kvs.Model.from_urdf(path, **kwargs)
        if instead is None:
            return
        kwargs.update(instead)
    m = kvs.Model.from_urdf(path, **kwargs)
    if kwargs.get("tool", tool) == tool:
        assert m.dof == n
    worst = full_reference_difference(m, path, 5)
    assert worst < TOL, f"{rel} to {tool}: relative error {worst:.2e}"
    assert_round_trips(m, rel)


def assert_round_trips(m, rel):
    """`Model.to_urdf` writes a file that loads back as the same model: joints, tool pose and
    RNEA at random states, to rounding (shortest round-trip floats; rotations as roll-pitch-yaw)."""
    back = kvs.Model.from_urdf_string(m.to_urdf("kvs_written_tool"), tool="kvs_written_tool")
    assert back.dof == m.dof and back.joint_names == m.joint_names, rel
    rng = np.random.default_rng(7)
    lo = np.maximum(m.lower_limits, -2.0)
    hi = np.minimum(m.upper_limits, 2.0)
    for _ in range(3):
        q = rng.uniform(lo, hi)
        qd, qdd = rng.uniform(-1, 1, m.dof), rng.uniform(-2, 2, m.dof)
        # Origins go through roll-pitch-yaw: 1e-12-level rounding near pitch ±90°.
        np.testing.assert_allclose(back.fk(q), m.fk(q), atol=1e-9, err_msg=rel)
        a, b = back.rnea(q, qd, qdd), m.rnea(q, qd, qdd)
        np.testing.assert_allclose(a, b, atol=1e-9 * max(1.0, np.max(np.abs(b))), err_msg=rel)


def test_the_writer_escapes_names_and_writes_each_link_once():
    m = kvs.Model.from_urdf_string(
        '<robot name="R&amp;D &quot;arm&quot;"><link name="base_link"/>'
        '<link name="a&lt;1&gt;"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
        '<joint name="j&amp;1" type="revolute"><parent link="base_link"/><child link="a&lt;1&gt;"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>'
    )
    text = m.to_urdf("tool0")
    assert text.count('<link name="base_link"') == 1
    back = kvs.Model.from_urdf_string(text, tool="tool0")
    assert back.joint_names == ["j&1"] and back.name == 'R&D "arm"'


BASES = [
    # (file, base, tool, joints): the chain starts at a link other than the root.
    ("talos_data/robots/talos_full_v2.urdf", "torso_2_link", "arm_left_7_link", 7),
    ("panda_description/urdf/panda.urdf", "panda_link2", "panda_hand", 5),
    ("solo_description/robots/solo12.urdf", "FL_SHOULDER", "FL_FOOT", 2),
]


@pytest.mark.parametrize("rel,base,tool,dof", BASES, ids=[b[1] for b in BASES])
def test_base_starts_the_chain_at_another_link(rel, base, tool, dof):
    path = ERD / rel
    m = kvs.Model.from_urdf(path, tool=tool, base=base)
    assert m.dof == dof
    # The joints above the base are held (at 0 here), so gravity is the root's, turned into
    # the base's frame; dynamics match Pinocchio's full model with those joints held.
    worst = full_reference_difference(m, path, 5)
    assert worst < TOL, f"{rel} from {base}: relative error {worst:.2e}"
    with pytest.raises(kvs.UrdfError, match="not below the base"):
        kvs.Model.from_urdf(path, tool=base, base=tool)
    with pytest.raises(kvs.UrdfError, match="not a link"):
        kvs.Model.from_urdf(path, tool=tool, base="no_such_link")
