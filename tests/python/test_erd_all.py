"""Every URDF of example-robot-data (installed by scripts/test.sh): the test picks a tool link
(the leaf with the most moving joints above it, at most 12, on a path without mimic coupling),
kvs loads the chain to it by that name alone, and RNEA and CRBA match Pinocchio's model reduced
with the locks kvs reports — or the file gives the specific error listed here."""

import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import kvs
from test_pinocchio import ERD, TOL, reduced_reference, worst_dynamics_difference

MOVING = {"revolute", "continuous", "prismatic"}

# Files with no arm or leg to load, or a defect kvs reports: (error pattern, what loads instead).
EXPECTED = {
    "hector_description/robots/quadrotor_base.urdf": ("has 0 joints", None),
    "iris_description/robots/iris_simple.urdf": ("has 0 joints", None),
    "ur_description/urdf/ur3.urdf": ("root link", None),  # an empty <robot>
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
    assert m.dof == n
    worst, _ = worst_dynamics_difference(m, reduced_reference(path, m), 5)
    assert worst < TOL, f"{rel} to {tool}: relative error {worst:.2e}"
