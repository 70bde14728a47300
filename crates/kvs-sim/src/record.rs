//! MCAP recording of a run, for Foxglove: one `/tf` tree (`foxglove.FrameTransforms`: the base,
//! each link, the tool centre point [`TCP_FRAME`] on the last link, the `target`), the arm's
//! links, the tool, the workpiece and the estimate as `foxglove.SceneUpdate` entities in frames
//! of that tree, and per-tick numeric channels as JSON (plot panels).
//!
//! All messages are JSON; the Foxglove channels carry Foxglove's published JSON schemas
//! (vendored in `schemas/foxglove`), the `kvs.*` channels their own.
//! Log time is simulation time in nanoseconds (plus [`RecordOptions::time_offset_ns`]).
//!
//! | topic | schema | rate |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | `tf_rate_hz` |
//! | `/scene` | `foxglove.SceneUpdate` | `tf_rate_hz` |
//! | `/kvs/errors` | `kvs.TrackingError` | every tick |
//! | `/kvs/joints` | `kvs.JointState` | every tick |
//! | `/kvs/target` | `kvs.Target` | every tick |
//! | `/kvs/vision` | `kvs.VisionEvent` | per delivered measurement |
//! | `/camera/image` | `foxglove.CompressedImage` (JPEG) | per rendered frame, if kept |
//! | `/camera/annotations` | `foxglove.ImageAnnotations` | per rendered frame, if kept |
//!
//! The rendered camera's frames ([`crate::rendered::RenderedCamera::log_frames`]) are logged at
//! their capture time in the `camera` frame (on the tool centre point, the camera's mount),
//! with the detected tag's outline (green; orange when the detection was ambiguous).

use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use kvs_core::kinematics::forward_kinematics;
use kvs_core::nalgebra::{Rotation3, SVector, UnitQuaternion, Vector3};
use kvs_core::{Data, Model, Transform};
use serde_json::{json, Value};

use crate::mcap_json::{numeric_schema, Channel, JsonMcap};
use crate::scenario::RunLog;
use crate::SimError;

/// Recording options.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordOptions {
    /// Rate of the `/tf` and `/scene` channels (Hz); numeric channels are written every tick.
    pub tf_rate_hz: f64,
    /// Added to every log time (ns), e.g. a wall-clock start.
    pub time_offset_ns: u64,
    /// Workpiece cube edge for the scene (m).
    pub workpiece_size: f64,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            tf_rate_hz: 100.0,
            time_offset_ns: 0,
            workpiece_size: 0.2,
        }
    }
}

fn stamp(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn vec3(v: &Vector3<f64>) -> Value {
    json!({ "x": v.x, "y": v.y, "z": v.z })
}

fn quat(r: &kvs_core::nalgebra::Matrix3<f64>) -> Value {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    json!({ "x": q.i, "y": q.j, "z": q.k, "w": q.w })
}

fn arr<const N: usize>(v: &SVector<f64, N>) -> Value {
    Value::from(v.iter().copied().collect::<Vec<f64>>())
}

/// Foxglove's published JSON schemas (foxglove/foxglove-sdk, `schemas/jsonschema`, MIT: see
/// `schemas/foxglove/LICENSE` and `SOURCE`), embedded as the channels' schemas.
/// `foxglove.FrameTransforms`'s JSON schema.
pub const FRAME_TRANSFORMS_SCHEMA: &str = include_str!("../schemas/foxglove/FrameTransforms.json");
/// `foxglove.SceneUpdate`'s JSON schema.
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("../schemas/foxglove/SceneUpdate.json");

/// The tool centre point's frame in `/tf` (a child of the last link at the model's tool
/// placement).
pub const TCP_FRAME: &str = "tcp";

fn cube(pose: &Transform, size: f64, rgba: [f64; 4]) -> Value {
    json!({
        "pose": { "position": vec3(&pose.trans), "orientation": quat(&pose.rot) },
        "size": { "x": size, "y": size, "z": size },
        "color": { "r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3] },
    })
}

/// A scene entity in `frame` (a `/tf` frame); `locked`: it moves with that frame.
fn entity(
    ns: u64,
    frame: &str,
    id: &str,
    locked: bool,
    [cubes, spheres, cylinders]: [Vec<Value>; 3],
) -> Value {
    json!({
        "timestamp": stamp(ns), "frame_id": frame, "id": id,
        "lifetime": { "sec": 0, "nsec": 0 }, "frame_locked": locked, "metadata": [],
        "arrows": [], "cubes": cubes, "spheres": spheres, "cylinders": cylinders, "lines": [],
        "triangles": [], "texts": [], "models": [],
    })
}

/// A cylinder of diameter `d` from the origin to `p` (Foxglove's cylinders stand on their z
/// axis, centred on their pose).
fn segment(p: &Vector3<f64>, d: f64, rgba: [f64; 4]) -> Option<Value> {
    let len = p.norm();
    if len < 1e-6 {
        return None;
    }
    let rot = Rotation3::rotation_between(&Vector3::z(), p)
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), core::f64::consts::PI));
    let mid = p * 0.5;
    Some(json!({
        "pose": { "position": vec3(&mid), "orientation": quat(rot.matrix()) },
        "size": { "x": d, "y": d, "z": len }, "bottom_scale": 1.0, "top_scale": 1.0,
        "color": { "r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3] },
    }))
}

/// The arm drawn from its kinematics, one entity per link in the link's own frame (locked to
/// it): a joint housing at the link origin and a cylinder to the next joint (the last link's
/// to the tool centre point), sized by the link's length.
fn arm_entities<const N: usize>(ns: u64, model: &Model<N>, names: &[String]) -> Vec<Value> {
    const ARM: [f64; 4] = [0.85, 0.55, 0.1, 1.0];
    const JOINT: [f64; 4] = [0.25, 0.25, 0.28, 1.0];
    (0..N)
        .map(|i| {
            let next = if i + 1 < N {
                model.joint(i + 1).origin.trans
            } else {
                model.tool().trans
            };
            let d = (0.25 * next.norm()).clamp(0.04, 0.16);
            let housing = cube(&Transform::IDENTITY, d * 1.2, JOINT);
            entity(
                ns,
                &names[i],
                &format!("arm/{}", names[i]),
                true,
                [
                    vec![],
                    vec![housing],
                    segment(&next, d, ARM).into_iter().collect(),
                ],
            )
        })
        .collect()
}

fn transform(ns: u64, parent: &str, child: &str, x: &Transform) -> Value {
    json!({
        "timestamp": stamp(ns), "parent_frame_id": parent, "child_frame_id": child,
        "translation": vec3(&x.trans), "rotation": quat(&x.rot),
    })
}

/// The arm's part of the `/tf` tree at joint positions `q`: each link on its parent (the
/// first on the base), the tool centre point [`TCP_FRAME`] on the last link and the `camera` on
/// it (`camera_mount`). `names`: the links' names ([`link_names`]).
pub fn arm_transforms<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    names: &[String],
    ns: u64,
    camera_mount: &Transform,
) -> Vec<Value> {
    forward_kinematics(model, data, q);
    let mut tfs = Vec::with_capacity(N + 3);
    for i in 0..N {
        let parent = if i == 0 {
            model.base_name()
        } else {
            names[i - 1].as_str()
        };
        tfs.push(transform(ns, parent, &names[i], &data.x_local[i]));
    }
    tfs.push(transform(ns, &names[N - 1], TCP_FRAME, model.tool()));
    tfs.push(transform(ns, TCP_FRAME, "camera", camera_mount));
    tfs
}

/// The links' names, the `/tf` frames of [`arm_transforms`].
pub fn link_names<const N: usize>(model: &Model<N>) -> Vec<String> {
    model
        .links()
        .iter()
        .map(|l| l.name.as_str().to_string())
        .collect()
}

/// The arm drawn in its link frames and the tool at the tool centre point: the entities of a
/// `/scene` message (`foxglove.SceneUpdate`), locked to the frames of [`arm_transforms`].
pub fn arm_scene<const N: usize>(ns: u64, model: &Model<N>, names: &[String]) -> Vec<Value> {
    let mut ents = arm_entities(ns, model, names);
    ents.push(tool_entity(ns));
    ents
}

fn tool_entity(ns: u64) -> Value {
    entity(
        ns,
        TCP_FRAME,
        "tool",
        true,
        [
            vec![],
            vec![cube(&Transform::IDENTITY, 0.03, [0.1, 0.5, 0.9, 1.0])],
            vec![],
        ],
    )
}

struct Channels {
    tf: Channel,
    scene: Channel,
    errors: Channel,
    joints: Channel,
    target: Channel,
    vision: Channel,
    image: Option<(Channel, Channel)>,
}

const COMPRESSED_IMAGE_SCHEMA: &str = include_str!("../schemas/foxglove/CompressedImage.json");
const IMAGE_ANNOTATIONS_SCHEMA: &str = include_str!("../schemas/foxglove/ImageAnnotations.json");

/// The frame as JPEG (quality 85) in base64, what `foxglove.CompressedImage`'s `data` holds.
fn jpeg_base64(f: &crate::rendered::Frame) -> Result<String, SimError> {
    use base64::Engine as _;
    let mut out = Vec::with_capacity(f.pixels.len() / 4);
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 85)
        .encode(&f.pixels, f.width, f.height, image::ColorType::L8)
        .map_err(|e| SimError::Io(format!("jpeg: {e}")))?;
    Ok(base64::engine::general_purpose::STANDARD.encode(out))
}

/// The detected tag's outline as a `foxglove.ImageAnnotations` message.
fn annotations(ns: u64, fr: &crate::rendered::LoggedFrame) -> Value {
    let points: Vec<Value> = fr
        .corners
        .iter()
        .map(|c| {
            let color = if fr.ambiguous {
                json!({ "r": 1.0, "g": 0.55, "b": 0.0, "a": 1.0 })
            } else {
                json!({ "r": 0.1, "g": 0.9, "b": 0.2, "a": 1.0 })
            };
            json!({
                "timestamp": stamp(ns), "type": 2,
                "points": c.iter().map(|p| json!({ "x": p[0], "y": p[1] })).collect::<Vec<_>>(),
                "outline_color": color, "outline_colors": [],
                "fill_color": { "r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0 }, "thickness": 2.0,
            })
        })
        .collect();
    json!({ "circles": [], "points": points, "texts": [] })
}

/// Writes `log` as an MCAP file at `path` (zstd-compressed chunks).
pub fn write_mcap<const N: usize>(
    path: impl AsRef<Path>,
    log: &RunLog<N>,
    opts: &RecordOptions,
) -> Result<(), SimError> {
    let path = path.as_ref();
    let named = |e: std::io::Error| SimError::Io(format!("{}: {e}", path.display()));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(named)?;
    }
    let file = std::fs::File::create(path).map_err(named)?;
    write_mcap_to(BufWriter::new(file), log, opts)
}

/// Writes `log` as MCAP to any seekable writer.
pub fn write_mcap_to<W: Write + Seek, const N: usize>(
    w: W,
    log: &RunLog<N>,
    opts: &RecordOptions,
) -> Result<(), SimError> {
    if !(opts.tf_rate_hz.is_finite() && opts.tf_rate_hz > 0.0) {
        return Err(SimError::Config {
            field: "record.tf_rate_hz",
            reason: "must be finite and > 0",
            index: None,
        });
    }
    let io = |e: crate::mcap_json::McapError| SimError::Io(e.0);
    let mut wr = JsonMcap::new(w).map_err(io)?;
    let ch = Channels {
        tf: wr
            .channel("/tf", "foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA)
            .map_err(io)?,
        scene: wr
            .channel("/scene", "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA)
            .map_err(io)?,
        errors: wr
            .channel(
                "/kvs/errors",
                "kvs.TrackingError",
                &numeric_schema(
                    "kvs.TrackingError",
                    &[
                        ("t", "number"),
                        ("position", "vec3"),
                        ("position_norm", "number"),
                        ("orientation_deg", "number"),
                        ("in_view", "boolean"),
                        ("mode", "string"),
                    ],
                ),
            )
            .map_err(io)?,
        joints: wr
            .channel(
                "/kvs/joints",
                "kvs.JointState",
                &numeric_schema(
                    "kvs.JointState",
                    &[
                        ("q", "array"),
                        ("qd", "array"),
                        ("q_meas", "array"),
                        ("q_ref", "array"),
                        ("qd_ref", "array"),
                        ("tau_cmd", "array"),
                        ("tau_applied", "array"),
                        ("tau_limit", "array"),
                        ("tau_ratio", "array"),
                        ("deflection", "array"),
                    ],
                ),
            )
            .map_err(io)?,
        target: wr
            .channel(
                "/kvs/target",
                "kvs.Target",
                &numeric_schema(
                    "kvs.Target",
                    &[
                        ("position", "vec3"),
                        ("velocity", "vec3"),
                        ("estimate", "vec3"),
                        ("estimate_error", "number"),
                        ("tool", "vec3"),
                    ],
                ),
            )
            .map_err(io)?,
        vision: wr
            .channel(
                "/kvs/vision",
                "kvs.VisionEvent",
                &numeric_schema(
                    "kvs.VisionEvent",
                    &[
                        ("seq", "integer"),
                        ("capture_time", "number"),
                        ("latency", "number"),
                    ],
                ),
            )
            .map_err(io)?,
        image: if log.frames.is_empty() {
            None
        } else {
            Some((
                wr.channel(
                    "/camera/image",
                    "foxglove.CompressedImage",
                    COMPRESSED_IMAGE_SCHEMA,
                )
                .map_err(io)?,
                wr.channel(
                    "/camera/annotations",
                    "foxglove.ImageAnnotations",
                    IMAGE_ANNOTATIONS_SCHEMA,
                )
                .map_err(io)?,
            ))
        },
    };
    let put =
        |wr: &mut JsonMcap<W>, ch: Channel, ns: u64, v: &Value| wr.write(ch, ns, ns, v).map_err(io);
    let model = &log.model;
    let mut data = Data::new(model);
    let tf_every = ((1.0 / opts.tf_rate_hz) / log.dt).round().max(1.0) as usize;
    let limits = SVector::<f64, N>::from_column_slice(&log.torque_limits);
    let names = link_names(model);
    for (k, r) in log.records.iter().enumerate() {
        let ns = opts.time_offset_ns + (r.t * 1e9).round() as u64;
        if k % tf_every == 0 {
            let mut tfs = arm_transforms(model, &mut data, &r.q, &names, ns, &log.camera_mount);
            tfs.push(transform(ns, model.base_name(), "target", &r.target.pose));
            put(&mut wr, ch.tf, ns, &json!({ "transforms": tfs }))?;
            let wp = r
                .target
                .pose
                .compose(&Transform::from_translation(Vector3::new(
                    0.0,
                    0.0,
                    0.5 * opts.workpiece_size + 0.01,
                )));
            let base = model.base_name();
            let mut ents = arm_scene(ns, model, &names);
            ents.push(entity(
                ns,
                base,
                "workpiece",
                false,
                [
                    vec![cube(&wp, opts.workpiece_size, [0.9, 0.6, 0.1, 0.8])],
                    vec![],
                    vec![],
                ],
            ));
            if let Some(e) = &r.estimate {
                ents.push(entity(
                    ns,
                    base,
                    "estimate",
                    false,
                    [
                        vec![],
                        vec![cube(&e.pose, 0.02, [0.9, 0.1, 0.1, 0.9])],
                        vec![],
                    ],
                ));
            }
            put(
                &mut wr,
                ch.scene,
                ns,
                &json!({ "deletions": [], "entities": ents }),
            )?;
        }
        put(
            &mut wr,
            ch.errors,
            ns,
            &json!({
                "t": r.t, "position": vec3(&r.pos_error), "position_norm": r.pos_error.norm(),
                "orientation_deg": r.rot_error.to_degrees(), "in_view": r.in_view, "mode": r.mode,
            }),
        )?;
        let ratio = r.tau_cmd.component_div(&limits);
        put(
            &mut wr,
            ch.joints,
            ns,
            &json!({
                "q": arr(&r.q), "qd": arr(&r.qd), "q_meas": arr(&r.q_meas), "q_ref": arr(&r.q_ref),
                "qd_ref": arr(&r.qd_ref), "tau_cmd": arr(&r.tau_cmd), "tau_applied": arr(&r.tau_applied),
                "tau_limit": arr(&limits), "tau_ratio": arr(&ratio), "deflection": arr(&(r.theta - r.q)),
            }),
        )?;
        let mut tgt = json!({
            "position": vec3(&r.target.pose.trans), "velocity": vec3(&r.target.lin_vel),
            "tool": vec3(&r.tool.trans),
        });
        // Estimate fields only when the controller has one (absent, not null).
        if let (Some(e), Some(obj)) = (r.estimate, tgt.as_object_mut()) {
            obj.insert("estimate".into(), vec3(&e.pose.trans));
            obj.insert(
                "estimate_error".into(),
                Value::from((e.pose.trans - r.target.pose.trans).norm()),
            );
        }
        put(&mut wr, ch.target, ns, &tgt)?;
        if let (Some(s), Some(capture_time)) = (r.vision_seq, r.vision_capture_time) {
            put(
                &mut wr,
                ch.vision,
                ns,
                &json!({ "seq": s, "capture_time": capture_time, "latency": r.t - capture_time }),
            )?;
        }
    }
    if let Some((img, ann)) = ch.image {
        for fr in &log.frames {
            let ns = opts.time_offset_ns + (fr.capture_time * 1e9).round() as u64;
            let msg = json!({
                "timestamp": stamp(ns), "frame_id": "camera",
                "data": jpeg_base64(&fr.frame)?, "format": "jpeg",
            });
            put(&mut wr, img, ns, &msg)?;
            put(&mut wr, ann, ns, &annotations(ns, fr))?;
        }
    }
    wr.finish().map_err(io)?;
    Ok(())
}
