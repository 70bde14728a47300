//! The URDF writer: a model as URDF text that the loader reads back as the same model. The XML
//! is written by quick-xml's `Writer` (names and values escaped by it: `R&D "arm"` is a valid
//! name), the numbers as Rust's shortest round-trip decimals.

use std::format;
use std::string::String;
use std::vec::Vec;

use nalgebra::Vector3;
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, BytesText, Event};
use quick_xml::Writer;

use crate::model::{FrameParent, JointKind, Model};
use crate::so3::matrix_to_rpy;
use crate::spatial::{SpatialInertia, Transform};

fn fmt3(v: &Vector3<f64>) -> String {
    format!("{:?} {:?} {:?}", v.x, v.y, v.z)
}

/// An XML document being written (into memory: writing cannot fail, so errors are dropped).
struct Xml(Writer<Vec<u8>>);

impl Xml {
    fn event(&mut self, e: Event<'_>) {
        let _ = self.0.write_event(e);
    }

    fn tag<'a>(name: &'a str, attrs: &[(&str, &str)]) -> BytesStart<'a> {
        let mut t = BytesStart::new(name);
        for a in attrs {
            t.push_attribute(*a);
        }
        t
    }

    /// `<name a="…"/>`.
    fn empty(&mut self, name: &str, attrs: &[(&str, &str)]) {
        self.event(Event::Empty(Self::tag(name, attrs)));
    }

    /// `<name a="…">`, closed by [`Self::end`].
    fn start(&mut self, name: &str, attrs: &[(&str, &str)]) {
        self.event(Event::Start(Self::tag(name, attrs)));
    }

    fn end(&mut self, name: &str) {
        self.event(Event::End(BytesEnd::new(name)));
    }

    /// `<name>text</name>`.
    fn text(&mut self, name: &str, text: &str) {
        self.start(name, &[]);
        self.event(Event::Text(BytesText::new(text)));
        self.end(name);
    }

    fn origin(&mut self, t: &Transform) {
        let rpy = matrix_to_rpy(&t.rot);
        let rpy = format!("{:?} {:?} {:?}", rpy[0], rpy[1], rpy[2]);
        self.empty("origin", &[("xyz", &fmt3(&t.trans)), ("rpy", &rpy)]);
    }

    fn inertial(&mut self, i: &SpatialInertia) {
        let ic = crate::spatial::symmetrize(&i.inertia_about_com());
        let v = |r: usize, c: usize| format!("{:?}", ic[(r, c)]);
        self.start("inertial", &[]);
        self.empty("origin", &[("xyz", &fmt3(&i.com())), ("rpy", "0 0 0")]);
        self.empty("mass", &[("value", &format!("{:?}", i.mass))]);
        self.empty(
            "inertia",
            &[
                ("ixx", &v(0, 0)),
                ("ixy", &v(0, 1)),
                ("ixz", &v(0, 2)),
                ("iyy", &v(1, 1)),
                ("iyz", &v(1, 2)),
                ("izz", &v(2, 2)),
            ],
        );
        self.end("inertial");
    }

    /// A fixed link `name` on `parent` at `t` (the tool and the extra frames).
    fn fixed(&mut self, name: &str, parent: &str, t: &Transform) {
        self.empty("link", &[("name", name)]);
        self.start(
            "joint",
            &[("name", &format!("{name}_fixed")), ("type", "fixed")],
        );
        self.empty("parent", &[("link", parent)]);
        self.empty("child", &[("link", name)]);
        self.origin(t);
        self.end("joint");
    }
}

/// Writes `model` as URDF, with `comment` as a header comment. The tool frame becomes a fixed
/// link named `tool_name`, extra frames become fixed links, drives become `<transmission>`s.
/// Loading the result with `tool_frame = Some(tool_name)` gives back the same model. An extra
/// frame named like the base, a link or the tool (a loaded model keeps its root and merged tool
/// links as frames) is the link itself and is not written again.
pub fn to_urdf_string<const N: usize>(model: &Model<N>, tool_name: &str, comment: &str) -> String {
    let mut x = Xml(Writer::new_with_indent(Vec::new(), b' ', 2));
    x.event(Event::Decl(BytesDecl::new("1.0", None, None)));
    if !comment.is_empty() {
        // A comment may not hold "--".
        let body = format!("\n{}\n", comment.replace("--", "- -"));
        x.event(Event::Comment(BytesText::from_escaped(body)));
    }
    x.start("robot", &[("name", model.name())]);
    x.empty("link", &[("name", model.base_name())]);
    for (i, l) in model.links().iter().enumerate() {
        let has_inertia = l.inertia.mass > 0.0 || l.inertia.i_o.iter().any(|v| *v != 0.0);
        if has_inertia {
            x.start("link", &[("name", l.name.as_str())]);
            x.inertial(&l.inertia);
            x.end("link");
        } else {
            x.empty("link", &[("name", l.name.as_str())]);
        }
        let j = &l.joint;
        let parent = if i == 0 {
            model.base_name()
        } else {
            model.links()[i - 1].name.as_str()
        };
        let bounded = j.limits.lower.is_finite() || j.limits.upper.is_finite();
        let kind = match (j.kind, bounded) {
            (JointKind::Prismatic, _) => "prismatic",
            (JointKind::Revolute, true) => "revolute",
            (JointKind::Revolute, false) => "continuous",
        };
        x.start("joint", &[("name", j.name.as_str()), ("type", kind)]);
        x.empty("parent", &[("link", parent)]);
        x.empty("child", &[("link", l.name.as_str())]);
        x.origin(&j.origin);
        x.empty("axis", &[("xyz", &fmt3(&j.axis))]);
        let finite_or_zero = |v: f64| format!("{:?}", if v.is_finite() { v } else { 0.0 });
        let (lower, upper) = (
            format!("{:?}", j.limits.lower),
            format!("{:?}", j.limits.upper),
        );
        let effort = finite_or_zero(j.drive.link_torque_limit());
        let velocity = finite_or_zero(j.limits.velocity);
        let mut limit: Vec<(&str, &str)> = Vec::new();
        if j.limits.lower.is_finite() {
            limit.extend([("lower", lower.as_str()), ("upper", upper.as_str())]);
        }
        limit.extend([("effort", effort.as_str()), ("velocity", velocity.as_str())]);
        x.empty("limit", &limit);
        let (damping, friction) = (
            format!("{:?}", j.drive.viscous),
            format!("{:?}", j.drive.coulomb),
        );
        x.empty(
            "dynamics",
            &[("damping", &damping), ("friction", &friction)],
        );
        x.end("joint");
    }
    if N > 0 {
        x.fixed(tool_name, model.links()[N - 1].name.as_str(), model.tool());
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
        x.fixed(f.name.as_str(), parent, &f.placement);
    }
    for l in model.links() {
        let d = &l.joint.drive;
        let joint = l.joint.name.as_str();
        x.start("transmission", &[("name", &format!("{joint}_trans"))]);
        x.text("type", "transmission_interface/SimpleTransmission");
        x.empty("joint", &[("name", joint)]);
        x.start("actuator", &[("name", &format!("{joint}_motor"))]);
        x.text("mechanicalReduction", &format!("{:?}", d.gear_ratio));
        x.text("rotorInertia", &format!("{:?}", d.rotor_inertia));
        if d.motor_torque_limit.is_finite() {
            x.text("motorTorqueLimit", &format!("{:?}", d.motor_torque_limit));
        }
        x.end("actuator");
        x.end("transmission");
    }
    x.end("robot");
    let mut text = String::from_utf8(x.0.into_inner()).unwrap_or_else(|e| {
        // Every piece written is a Rust string: the bytes are UTF-8.
        String::from_utf8_lossy(e.as_bytes()).into_owned()
    });
    text.push('\n');
    text
}
