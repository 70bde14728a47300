//! Before any recursive parser sees the text: its size and nesting depth (a non-recursive
//! scan), then roxmltree's pass over the joint types (with line numbers) and the
//! `<transmission>` elements.

use std::borrow::ToOwned;
use std::collections::{HashMap, HashSet};
use std::format;
use std::string::String;
use std::vec::Vec;

use super::{parse_error, Transmissions, UrdfError};

#[derive(Clone, Copy, Debug, Default)]
pub(super) struct TransmissionData {
    pub(super) gear_ratio: Option<f64>,
    pub(super) rotor_inertia: Option<f64>,
    pub(super) motor_torque_limit: Option<f64>,
}

/// Deepest element nesting a URDF may have: real files nest 4–6 deep (robot, link, visual,
/// geometry, mesh); the XML parsers below recurse per level, and a hostile file nested tens of
/// thousands deep would overflow the stack, which aborts the process (no `catch_unwind`).
pub const MAX_NESTING: usize = 64;

/// Largest URDF text accepted (bytes): the largest robot description we know of is ~2 MB.
pub const MAX_URDF_BYTES: usize = 64 << 20;

/// Most `<link>` elements a URDF may have: example-robot-data's largest (Tiago dual) has 130.
/// The parsers below build a tree per element: a 52 MB file of 480 000 fixed links took
/// 2.35 GB and 14 s before it reached this check.
pub const MAX_LINKS: usize = 10_000;

/// Checks the size and the element nesting depth without recursion, before any parser sees
/// the text. Tags are scanned byte by byte: comments, CDATA, processing instructions and
/// declarations are skipped, quoted attribute values may hold `>` or `/`, and a self-closing
/// tag does not nest. Malformed text that this scan cannot follow is left to the parser.
pub(super) fn check_shape(xml: &str) -> Result<(), UrdfError> {
    if xml.len() > MAX_URDF_BYTES {
        return Err(UrdfError::Parse {
            message: format!(
                "the file is {} bytes, more than the {MAX_URDF_BYTES} a URDF may have",
                xml.len()
            ),
        });
    }
    let b = xml.as_bytes();
    let find = |from: usize, pat: &[u8]| {
        b.get(from..)
            .and_then(|rest| rest.windows(pat.len()).position(|w| w == pat))
            .map(|p| from + p)
    };
    let (mut i, mut depth, mut links) = (0usize, 0usize, 0usize);
    while i < b.len() {
        match b[i] {
            b'<' if b[i..].starts_with(b"<!--") => match find(i + 4, b"-->") {
                Some(e) => i = e + 3,
                None => return Ok(()),
            },
            b'<' if b[i..].starts_with(b"<![CDATA[") => match find(i + 9, b"]]>") {
                Some(e) => i = e + 3,
                None => return Ok(()),
            },
            b'<' if b[i..].starts_with(b"<?") => match find(i + 2, b"?>") {
                Some(e) => i = e + 2,
                None => return Ok(()),
            },
            b'<' if b[i..].starts_with(b"<!") || b[i..].starts_with(b"</") => {
                if b[i + 1] == b'/' {
                    depth = depth.saturating_sub(1);
                }
                match find(i + 2, b">") {
                    Some(e) => i = e + 1,
                    None => return Ok(()),
                }
            }
            b'<' => {
                // An opening tag: to its `>` outside quotes.
                let (mut j, mut quote) = (i + 1, 0u8);
                while j < b.len() {
                    let c = b[j];
                    if quote != 0 {
                        if c == quote {
                            quote = 0;
                        }
                    } else if c == b'"' || c == b'\'' {
                        quote = c;
                    } else if c == b'>' {
                        break;
                    }
                    j += 1;
                }
                if j >= b.len() {
                    return Ok(());
                }
                let name = &b[i + 1..j];
                if name.starts_with(b"link")
                    && name
                        .get(4)
                        .is_none_or(|c| c.is_ascii_whitespace() || *c == b'/')
                {
                    links += 1;
                    if links > MAX_LINKS {
                        let line = 1 + b[..i].iter().filter(|&&c| c == b'\n').count();
                        return Err(UrdfError::Parse {
                            message: format!(
                                "more than {MAX_LINKS} links (the {}th at line {line}): not a \
                                 robot description",
                                MAX_LINKS + 1
                            ),
                        });
                    }
                }
                if b[j - 1] != b'/' {
                    depth += 1;
                    if depth > MAX_NESTING {
                        let line = 1 + b[..i].iter().filter(|&&c| c == b'\n').count();
                        return Err(UrdfError::Parse {
                            message: format!(
                                "elements nested more than {MAX_NESTING} deep at line {line}: \
                                 not a robot description"
                            ),
                        });
                    }
                }
                i = j + 1;
            }
            _ => i += 1,
        }
    }
    Ok(())
}

/// Pre-scan with roxmltree: joint types (with line numbers) and the `<transmission>` data per
/// joint. With [`Transmissions::Strict`] a transmission must name joints that exist, a joint
/// may be driven by one transmission only, and a transmission of several joints must have one
/// actuator per joint (paired in order; the joint's own `<mechanicalReduction>` multiplies the
/// actuator's, and the coupling of a differential is not modelled: a warning). With
/// [`Transmissions::Ignore`] transmissions are not read.
pub(super) fn prescan(
    xml: &str,
    mode: Transmissions,
    warnings: &mut Vec<String>,
) -> Result<HashMap<String, TransmissionData>, UrdfError> {
    let doc = roxmltree::Document::parse(xml).map_err(parse_error)?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(UrdfError::Parse {
            message: format!(
                "root element is <{}>, expected <robot>",
                root.tag_name().name()
            ),
        });
    }
    let line = |n: roxmltree::Node<'_, '_>| doc.text_pos_at(n.range().start).row;
    let mut joints = HashSet::new();
    for node in root.children().filter(|n| n.is_element()) {
        if node.tag_name().name() == "joint" {
            let kind = node.attribute("type").unwrap_or("");
            if !matches!(kind, "revolute" | "continuous" | "prismatic" | "fixed") {
                return Err(UrdfError::UnsupportedJoint {
                    joint: node.attribute("name").unwrap_or("?").to_owned(),
                    kind: kind.to_owned(),
                    line: line(node),
                });
            }
            joints.insert(node.attribute("name").unwrap_or(""));
        }
    }
    let mut tx = HashMap::new();
    let transmissions: Vec<_> = root
        .children()
        .filter(|n| n.is_element() && n.tag_name().name() == "transmission")
        .collect();
    if mode == Transmissions::Ignore {
        if !transmissions.is_empty() {
            warnings.push(format!(
                "{} <transmission> element(s) ignored (transmissions = ignore): gear ratio 1, no rotor inertia",
                transmissions.len()
            ));
        }
        return Ok(tx);
    }
    for node in transmissions {
        let tname = node.attribute("name").unwrap_or("?");
        let at = line(node);
        let bad = |joint: &str, reason: String| UrdfError::Transmission {
            joint: joint.to_owned(),
            reason: format!("{reason} (transmission '{tname}', line {at})"),
        };
        let num = |n: roxmltree::Node<'_, '_>, joint: &str| -> Result<f64, UrdfError> {
            let t = n.text().unwrap_or("").trim();
            t.parse::<f64>().map_err(|_| {
                bad(
                    joint,
                    format!("<{}> is not a number: '{t}'", n.tag_name().name()),
                )
            })
        };
        let elements = |tag: &str| {
            node.children()
                .filter(|c| c.is_element() && c.tag_name().name() == tag)
                .collect::<Vec<_>>()
        };
        let (tj, ta) = (elements("joint"), elements("actuator"));
        let names: Vec<&str> = tj
            .iter()
            .map(|j| j.attribute("name").unwrap_or(""))
            .collect();
        let first = names.first().copied().unwrap_or("");
        if tj.is_empty() {
            // Another schema (PR2's wrist: <flexJoint>, <rollJoint>): nothing kvs can pair.
            warnings.push(format!(
                "transmission '{tname}' (line {at}) names no <joint>: not read"
            ));
            continue;
        }
        for n in &names {
            if !joints.contains(n) {
                return Err(bad(n, format!("joint '{n}' does not exist")));
            }
            if tx.contains_key(*n) {
                return Err(bad(
                    n,
                    format!("joint '{n}' is driven by a second transmission"),
                ));
            }
        }
        if tj.len() > 1 && ta.len() != tj.len() {
            return Err(bad(
                first,
                format!(
                    "{} joints and {} actuators: kvs pairs one actuator with each joint",
                    tj.len(),
                    ta.len()
                ),
            ));
        }
        if tj.len() > 1 {
            warnings.push(format!(
                "transmission '{tname}' couples joints {names:?}: each joint is given its own actuator, in order; the coupling is not modelled"
            ));
        }
        // The old format puts the reduction directly under <transmission>.
        let top = child(node, "mechanicalReduction")
            .map(|c| num(c, first))
            .transpose()?;
        for (k, (jn, jnode)) in names.iter().zip(&tj).enumerate() {
            let mut data = TransmissionData::default();
            let act = ta.get(k).copied();
            let red = |n: Option<roxmltree::Node<'_, '_>>| {
                n.and_then(|n| child(n, "mechanicalReduction"))
                    .map(|c| num(c, jn))
                    .transpose()
            };
            let (ar, jr) = (red(act)?, red(Some(*jnode))?);
            data.gear_ratio = match (ar.or(top), jr) {
                (Some(a), Some(j)) => Some(a * j),
                (a, j) => a.or(j),
            };
            if let Some(a) = act {
                data.rotor_inertia = child(a, "rotorInertia").map(|c| num(c, jn)).transpose()?;
                data.motor_torque_limit = child(a, "motorTorqueLimit")
                    .map(|c| num(c, jn))
                    .transpose()?;
            }
            tx.insert((*jn).to_owned(), data);
        }
    }
    Ok(tx)
}

/// The first child element of `n` called `tag`.
fn child<'a, 'i>(n: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

/// The text urdf-rs parses: `xml` without the `<texture>` elements that name no `filename`
/// (ROS exporters write `<texture />`; kvs ignores materials, and urdf-rs, which requires the
/// attribute, would refuse the whole file). Text roxmltree cannot parse is returned as it is
/// (urdf-rs then reports the error).
pub(super) fn without_ignored(xml: &str) -> std::borrow::Cow<'_, str> {
    let Ok(doc) = roxmltree::Document::parse(xml) else {
        return std::borrow::Cow::Borrowed(xml);
    };
    let drop: Vec<core::ops::Range<usize>> = doc
        .descendants()
        .filter(|n| n.has_tag_name("texture") && n.attribute("filename").is_none())
        .map(|n| n.range())
        .collect();
    if drop.is_empty() {
        return std::borrow::Cow::Borrowed(xml);
    }
    let mut out = String::with_capacity(xml.len());
    let mut at = 0;
    for r in drop {
        out.push_str(&xml[at..r.start]);
        at = r.end;
    }
    out.push_str(&xml[at..]);
    std::borrow::Cow::Owned(out)
}

/// urdf-rs's messages name a field but not where it is (`duplicate field `axis``): the element
/// and line of the first place `xml` has that field twice, added to the message when found.
pub(super) fn locate(xml: &str, e: UrdfError) -> UrdfError {
    let UrdfError::Parse { message } = &e else {
        return e;
    };
    let Some(field) = message
        .split("duplicate field `")
        .nth(1)
        .and_then(|rest| rest.split('`').next())
    else {
        return e;
    };
    let Ok(doc) = roxmltree::Document::parse(xml) else {
        return e;
    };
    let found = doc.descendants().filter(|n| n.is_element()).find(|n| {
        n.children()
            .filter(|c| c.has_tag_name(field))
            .nth(1)
            .is_some()
    });
    match found {
        Some(n) => {
            let second = n.children().filter(|c| c.has_tag_name(field)).nth(1);
            let line = second.map_or(0, |c| doc.text_pos_at(c.range().start).row);
            let name = n
                .attribute("name")
                .map(|x| format!(" '{x}'"))
                .unwrap_or_default();
            UrdfError::Parse {
                message: format!(
                    "{message} (<{}{name}> has a second <{field}> at line {line})",
                    n.tag_name().name()
                ),
            }
        }
        None => e,
    }
}

/// The line of the `<link>` or `<joint>` an error names (`link 'x'`, `joint 'y'`), added to the
/// error: plausibility, finiteness, inertia and model errors come from urdf-rs's structures,
/// which keep no positions.
pub(super) fn with_line(xml: &str, mut e: UrdfError) -> UrdfError {
    let (what, target): (String, &mut String) = match &mut e {
        UrdfError::Implausible { element, .. }
        | UrdfError::NonFinite { element, .. }
        | UrdfError::Model { element, .. } => (element.clone(), element),
        UrdfError::BadInertia { link, reason } => (format!("link '{link}'"), reason),
        _ => return e,
    };
    let Some((tag, rest)) = what.split_once(" '") else {
        return e;
    };
    let Some(name) = rest.strip_suffix('\'') else {
        return e;
    };
    if !matches!(tag, "link" | "joint") {
        return e;
    }
    let Ok(doc) = roxmltree::Document::parse(xml) else {
        return e;
    };
    let found = doc.descendants().find(|n| {
        n.has_tag_name(tag)
            && n.attribute("name") == Some(name)
            && n.parent().is_some_and(|p| p.has_tag_name("robot"))
    });
    if let Some(n) = found {
        let line = doc.text_pos_at(n.range().start).row;
        target.push_str(&format!(" (line {line})"));
    }
    e
}
