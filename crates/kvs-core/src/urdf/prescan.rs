//! Before any recursive parser sees the text: its size and nesting depth (a non-recursive
//! scan), then roxmltree's pass over the joint types (with line numbers) and the
//! `<transmission>` elements.

use std::borrow::ToOwned;
use std::collections::HashMap;
use std::format;
use std::string::String;

use super::{parse_error, UrdfError};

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
    let (mut i, mut depth) = (0usize, 0usize);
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

/// Pre-scan with roxmltree: joint types with line numbers, and transmissions.
pub(super) fn prescan(xml: &str) -> Result<HashMap<String, TransmissionData>, UrdfError> {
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
    let mut tx = HashMap::new();
    for node in root.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "joint" => {
                let kind = node.attribute("type").unwrap_or("");
                if !matches!(kind, "revolute" | "continuous" | "prismatic" | "fixed") {
                    return Err(UrdfError::UnsupportedJoint {
                        joint: node.attribute("name").unwrap_or("?").to_owned(),
                        kind: kind.to_owned(),
                        line: doc.text_pos_at(node.range().start).row,
                    });
                }
            }
            "transmission" => {
                let mut data = TransmissionData::default();
                let mut joint: Option<String> = None;
                let num =
                    |n: roxmltree::Node<'_, '_>, jn: &Option<String>| -> Result<f64, UrdfError> {
                        let t = n.text().unwrap_or("").trim();
                        t.parse::<f64>().map_err(|_| UrdfError::Transmission {
                            joint: jn.clone().unwrap_or_default(),
                            reason: format!("<{}> is not a number: '{t}'", n.tag_name().name()),
                        })
                    };
                for c in node.descendants().filter(|n| n.is_element()) {
                    match c.tag_name().name() {
                        "joint" => joint = c.attribute("name").map(str::to_owned),
                        "mechanicalReduction" => data.gear_ratio = Some(num(c, &joint)?),
                        "rotorInertia" => data.rotor_inertia = Some(num(c, &joint)?),
                        "motorTorqueLimit" => data.motor_torque_limit = Some(num(c, &joint)?),
                        _ => {}
                    }
                }
                if let Some(j) = joint {
                    tx.insert(j, data);
                }
            }
            _ => {}
        }
    }
    Ok(tx)
}
