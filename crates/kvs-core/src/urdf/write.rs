//! The URDF writer: a model as URDF text that the loader reads back as the same model.

use std::format;
use std::string::String;

use nalgebra::Vector3;

use crate::model::{FrameParent, JointKind, Model};
use crate::so3::matrix_to_rpy;
use crate::spatial::{SpatialInertia, Transform};

/// `text` with XML's five special characters as entities, for attribute values (names may hold
/// any of them: `R&D "arm"`). Five fixed replacements: no XML library is needed to write them.
fn esc(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

fn fmt3(v: &Vector3<f64>) -> String {
    format!("{:?} {:?} {:?}", v.x, v.y, v.z)
}

fn origin_xml(t: &Transform) -> String {
    let rpy = matrix_to_rpy(&t.rot);
    format!(
        "<origin xyz=\"{}\" rpy=\"{:?} {:?} {:?}\"/>",
        fmt3(&t.trans),
        rpy[0],
        rpy[1],
        rpy[2]
    )
}

fn inertial_xml(i: &SpatialInertia) -> String {
    let c = i.com();
    let ic = crate::spatial::symmetrize(&i.inertia_about_com());
    format!(
        "    <inertial>\n      <origin xyz=\"{}\" rpy=\"0 0 0\"/>\n      <mass value=\"{:?}\"/>\n      <inertia ixx=\"{:?}\" ixy=\"{:?}\" ixz=\"{:?}\" iyy=\"{:?}\" iyz=\"{:?}\" izz=\"{:?}\"/>\n    </inertial>\n",
        fmt3(&c),
        i.mass,
        ic[(0, 0)],
        ic[(0, 1)],
        ic[(0, 2)],
        ic[(1, 1)],
        ic[(1, 2)],
        ic[(2, 2)]
    )
}

/// Writes `model` as URDF, with `comment` as a header comment. The tool frame becomes a fixed
/// link named `tool_name`, extra frames become fixed links, drives become `<transmission>`s.
/// Loading the result with `tool_frame = Some(tool_name)` gives back the same model. Names are
/// XML-escaped; an extra frame named like the base, a link or the tool (a loaded model keeps
/// its root and merged tool links as frames) is the link itself and is not written again.
pub fn to_urdf_string<const N: usize>(model: &Model<N>, tool_name: &str, comment: &str) -> String {
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n");
    if !comment.is_empty() {
        s.push_str(&format!("<!--\n{}\n-->\n", comment.replace("--", "- -")));
    }
    s.push_str(&format!("<robot name=\"{}\">\n", esc(model.name())));
    s.push_str(&format!("  <link name=\"{}\"/>\n", esc(model.base_name())));
    for (i, l) in model.links().iter().enumerate() {
        s.push_str(&format!("  <link name=\"{}\">\n", esc(l.name.as_str())));
        if l.inertia.mass > 0.0 || l.inertia.i_o.iter().any(|x| *x != 0.0) {
            s.push_str(&inertial_xml(&l.inertia));
        }
        s.push_str("  </link>\n");
        let j = &l.joint;
        let parent = if i == 0 {
            model.base_name()
        } else {
            model.links()[i - 1].name.as_str()
        };
        let kind = match (
            j.kind,
            j.limits.lower.is_finite() || j.limits.upper.is_finite(),
        ) {
            (JointKind::Prismatic, _) => "prismatic",
            (JointKind::Revolute, true) => "revolute",
            (JointKind::Revolute, false) => "continuous",
        };
        s.push_str(&format!(
            "  <joint name=\"{}\" type=\"{kind}\">\n",
            esc(j.name.as_str())
        ));
        s.push_str(&format!(
            "    <parent link=\"{}\"/>\n    <child link=\"{}\"/>\n",
            esc(parent),
            esc(l.name.as_str())
        ));
        s.push_str(&format!("    {}\n", origin_xml(&j.origin)));
        s.push_str(&format!("    <axis xyz=\"{}\"/>\n", fmt3(&j.axis)));
        let mut lim = String::new();
        if j.limits.lower.is_finite() {
            lim.push_str(&format!(
                " lower=\"{:?}\" upper=\"{:?}\"",
                j.limits.lower, j.limits.upper
            ));
        }
        let effort = j.drive.link_torque_limit();
        lim.push_str(&format!(
            " effort=\"{:?}\"",
            if effort.is_finite() { effort } else { 0.0 }
        ));
        lim.push_str(&format!(
            " velocity=\"{:?}\"",
            if j.limits.velocity.is_finite() {
                j.limits.velocity
            } else {
                0.0
            }
        ));
        s.push_str(&format!("    <limit{lim}/>\n"));
        s.push_str(&format!(
            "    <dynamics damping=\"{:?}\" friction=\"{:?}\"/>\n",
            j.drive.viscous, j.drive.coulomb
        ));
        s.push_str("  </joint>\n");
    }
    let mut fixed = |name: &str, parent: &str, t: &Transform| {
        let (name, parent) = (esc(name), esc(parent));
        s.push_str(&format!("  <link name=\"{name}\"/>\n"));
        s.push_str(&format!(
            "  <joint name=\"{name}_fixed\" type=\"fixed\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{name}\"/>\n    {}\n  </joint>\n",
            origin_xml(t)
        ));
    };
    if N > 0 {
        fixed(tool_name, model.links()[N - 1].name.as_str(), model.tool());
    }
    let written = |name: &str| {
        name == model.base_name()
            || name == tool_name
            || model.links().iter().any(|l| l.name.as_str() == name)
    };
    for f in model.frames().iter().filter(|f| !written(f.name.as_str())) {
        let parent = match f.parent {
            FrameParent::Base => model.base_name(),
            FrameParent::Link(i) => model.links()[i].name.as_str(),
        };
        fixed(f.name.as_str(), parent, &f.placement);
    }
    for l in model.links() {
        let d = &l.joint.drive;
        s.push_str(&format!(
            "  <transmission name=\"{0}_trans\">\n    <type>transmission_interface/SimpleTransmission</type>\n    <joint name=\"{0}\"/>\n    <actuator name=\"{0}_motor\">\n      <mechanicalReduction>{1:?}</mechanicalReduction>\n      <rotorInertia>{2:?}</rotorInertia>\n",
            esc(l.joint.name.as_str()), d.gear_ratio, d.rotor_inertia
        ));
        if d.motor_torque_limit.is_finite() {
            s.push_str(&format!(
                "      <motorTorqueLimit>{:?}</motorTorqueLimit>\n",
                d.motor_torque_limit
            ));
        }
        s.push_str("    </actuator>\n  </transmission>\n");
    }
    s.push_str("</robot>\n");
    s
}
