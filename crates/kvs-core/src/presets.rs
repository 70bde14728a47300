//! Robot models shipped with the crate. Each has a URDF twin under `models/` (written by
//! [`crate::urdf::to_urdf_string`] and checked against these functions in the tests).
//!
//! # FANUC M-16iB/20-like 6-DOF arm ([`m16ib`])
//!
//! Geometry is the public M-16iB/20 data sheet: J1 about the base z axis; the shoulder J2 at
//! z = 0.525 m with the offset a1 = 0.150 m; upper arm 0.770 m; elbow offset 0.100 m; forearm
//! 0.740 m to the wrist point; wrist point to flange 0.100 m; J4, J5, J6 meet at the wrist point.
//! At `q = 0` the upper arm is vertical, the forearm points along +x, and the wrist point sits at
//! (0.890, 0, 1.395) m. Axes: J1 +z, J2 +y, J3 −y (positive raises the forearm), J4 +x,
//! J5 −y, J6 +x. The tool frame is the flange with its z axis along the forearm (+x at `q = 0`).
//!
//! Velocity limits (rad/s, link side) 2.88, 2.88, 3.05, 6.11, 5.93, 9.08 and motor torque limits
//! 4, 4, 2, 2, 1, 1 N·m (motor side) are the paper's.
//!
//! Masses, inertias, gear ratios, rotor inertias and friction are not public. The values chosen:
//!
//! - **Masses** 60, 30, 25, 10, 4, 1 kg for links 1..6 (≈ 130 kg moving, the real arm is ≈ 220 kg
//!   with its base and J2 balancer; the balancer is not modelled, so the upper-arm masses are kept
//!   lighter). Each link is a solid box about its centre of mass sized like the casting.
//! - **Gear ratios** 120, 160, 120, 80, 80, 50: typical RV/harmonic reductions; with the velocity
//!   limits the motors turn at ≤ 4 400 rpm (J1..J3) and ≤ 4 700 rpm (J4..J6). J2 has the larger
//!   reduction because it carries the whole arm against gravity.
//! - **Rotor inertias** 2.0e-4 kg·m² (J1..J3, ≈ a 1 kW servo) and 5.0e-5 kg·m² (J4..J6).
//! - **Friction** (joint side) viscous 25, 25, 20, 4, 4, 2 N·m·s/rad and Coulomb 15, 15, 12, 5, 4,
//!   2 N·m: a few percent of the joint torque limits.
//!
//! With these, gravity needs at most 59 % (J2) and 49 % (J3) of the joint-side torque limits over
//! the swinging-target workspace in front of the robot (tool 0.9–1.3 m forward, ±0.45 m sideways,
//! 0.7–1.4 m high, pointing forward; checked by a test), so the torque limits bite only in dynamic
//! phases, as in the paper's Figs. 8 and 12.
//!
//! # 2-DOF planar direct-drive arm ([`planar2`])
//!
//! The paper's experimental robot: two direct-drive revolute joints about z moving in the
//! horizontal plane (gravity does no work), links 0.30 m and 0.25 m, link masses 3.0 and 1.5 kg,
//! rotor inertias 1e-2 and 2.5e-3 kg·m², motor torque limits 15 and 5 N·m, velocity limits 6 rad/s.
//! The rotor inertias are those of direct-drive motors of this torque class (large-diameter
//! rotors, ~1e-3–1e-2 kg·m²). They matter on the flexible-joint plant: with the motor-side
//! encoder, a rotor much lighter than the link puts the motor's mode above 150 Hz, and RDC's
//! velocity feedback, sized by the link inertia, then chatters at the Nyquist rate under the
//! one-sample actuation delay (`docs/results.md`, presets).

use nalgebra::{Matrix3, Vector3};

use crate::model::{Drive, Joint, JointLimits, Link, Model};
use crate::name::Name;
use crate::spatial::{rpy_to_matrix, SpatialInertia, Transform};

/// Inertia tensor (kg·m²) of a solid box of mass `m` and edges `a`, `b`, `c` (m) along x, y, z.
pub fn box_inertia(m: f64, a: f64, b: f64, c: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(
        m * (b * b + c * c) / 12.0,
        m * (a * a + c * c) / 12.0,
        m * (a * a + b * b) / 12.0,
    ))
}

fn deg(x: f64) -> f64 {
    x.to_radians()
}

fn link(link_name: &str, joint: Joint, mass: f64, com: [f64; 3], size: [f64; 3]) -> Link {
    Link {
        name: Name::new(link_name),
        joint,
        inertia: SpatialInertia::from_com(
            mass,
            Vector3::new(com[0], com[1], com[2]),
            box_inertia(mass, size[0], size[1], size[2]),
        ),
    }
}

fn rev(
    name: &str,
    xyz: [f64; 3],
    axis: [f64; 3],
    lim_deg: (f64, f64),
    vel: f64,
    drive: Drive,
) -> Joint {
    Joint::revolute(
        name,
        Transform::from_xyz_rpy(xyz, [0.0; 3]),
        Vector3::new(axis[0], axis[1], axis[2]),
    )
    .with_limits(JointLimits {
        lower: deg(lim_deg.0),
        upper: deg(lim_deg.1),
        velocity: vel,
    })
    .with_drive(drive)
}

fn drive(gear: f64, rotor: f64, viscous: f64, coulomb: f64, motor_limit: f64) -> Drive {
    Drive {
        gear_ratio: gear,
        rotor_inertia: rotor,
        viscous,
        coulomb,
        motor_torque_limit: motor_limit,
    }
}

/// The FANUC M-16iB/20-like 6-DOF arm (see the module docs for every number and why).
pub fn m16ib() -> Model<6> {
    let links = [
        link(
            "link_1",
            rev(
                "joint_1",
                [0.0, 0.0, 0.0],
                [0.0, 0.0, 1.0],
                (-170.0, 170.0),
                2.88,
                drive(120.0, 2.0e-4, 25.0, 15.0, 4.0),
            ),
            60.0,
            [0.05, 0.0, 0.30],
            [0.50, 0.45, 0.55],
        ),
        link(
            "link_2",
            rev(
                "joint_2",
                [0.150, 0.0, 0.525],
                [0.0, 1.0, 0.0],
                (-100.0, 160.0),
                2.88,
                drive(160.0, 2.0e-4, 25.0, 15.0, 4.0),
            ),
            30.0,
            [0.0, 0.0, 0.385],
            [0.18, 0.20, 0.90],
        ),
        link(
            "link_3",
            rev(
                "joint_3",
                [0.0, 0.0, 0.770],
                [0.0, -1.0, 0.0],
                (-170.0, 190.0),
                3.05,
                drive(120.0, 2.0e-4, 20.0, 12.0, 2.0),
            ),
            25.0,
            [0.08, 0.0, 0.08],
            [0.40, 0.25, 0.30],
        ),
        link(
            "link_4",
            rev(
                "joint_4",
                [0.340, 0.0, 0.100],
                [1.0, 0.0, 0.0],
                (-200.0, 200.0),
                6.11,
                drive(80.0, 5.0e-5, 4.0, 5.0, 2.0),
            ),
            10.0,
            [0.20, 0.0, 0.0],
            [0.40, 0.14, 0.14],
        ),
        link(
            "link_5",
            rev(
                "joint_5",
                [0.400, 0.0, 0.0],
                [0.0, -1.0, 0.0],
                (-140.0, 140.0),
                5.93,
                drive(80.0, 5.0e-5, 4.0, 4.0, 1.0),
            ),
            4.0,
            [0.03, 0.0, 0.0],
            [0.12, 0.10, 0.10],
        ),
        link(
            "link_6",
            rev(
                "joint_6",
                [0.100, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                (-270.0, 270.0),
                9.08,
                drive(50.0, 5.0e-5, 2.0, 2.0, 1.0),
            ),
            1.0,
            [0.02, 0.0, 0.0],
            [0.04, 0.10, 0.10],
        ),
    ];
    match Model::new("m16ib", links) {
        Ok(m) => {
            let tool = Transform::new(
                rpy_to_matrix([0.0, core::f64::consts::FRAC_PI_2, 0.0]),
                Vector3::zeros(),
            );
            m.with_base_name("base_link").with_tool(tool).unwrap_or(m)
        }
        // The literal above is valid; a failure here is a bug caught by the tests.
        Err(_) => unreachable_model(),
    }
}

#[cold]
fn unreachable_model<const N: usize>() -> Model<N> {
    panic!("kvs-core preset failed validation (bug)")
}

/// The paper's 2-DOF planar direct-drive arm (horizontal plane; see the module docs).
pub fn planar2() -> Model<2> {
    let dd = |rotor: f64, limit: f64| drive(1.0, rotor, 0.5, 0.2, limit);
    let links = [
        link(
            "link_1",
            rev(
                "joint_1",
                [0.0, 0.0, 0.0],
                [0.0, 0.0, 1.0],
                (-160.0, 160.0),
                6.0,
                dd(1.0e-2, 15.0),
            ),
            3.0,
            [0.15, 0.0, 0.0],
            [0.30, 0.05, 0.05],
        ),
        link(
            "link_2",
            rev(
                "joint_2",
                [0.30, 0.0, 0.0],
                [0.0, 0.0, 1.0],
                (-160.0, 160.0),
                6.0,
                dd(2.5e-3, 5.0),
            ),
            1.5,
            [0.125, 0.0, 0.0],
            [0.25, 0.04, 0.04],
        ),
    ];
    match Model::new("planar2", links) {
        Ok(m) => {
            let tool = Transform::from_translation(Vector3::new(0.25, 0.0, 0.0));
            m.with_base_name("base_link").with_tool(tool).unwrap_or(m)
        }
        Err(_) => unreachable_model(),
    }
}

/// The Universal Robots UR10 (6 joints, offset wrist: J4..J6 do not intersect), from the
/// `ur_description` URDF of example-robot-data shipped under `models/third_party/`: tool frame
/// `tool0` (the flange, z out of it), the URDF's limits (±2π on five joints, ±π on the elbow;
/// 330, 330, 150, 54, 54, 54 N·m; 2.16, 2.16, 3.15, 3.2, 3.2, 3.2 rad/s). No drive data (gear
/// ratio 1, no rotor inertia, no friction). Feature `urdf`.
#[cfg(feature = "urdf")]
pub fn ur10() -> Model<6> {
    let opts = crate::urdf::UrdfOptions {
        tool_frame: Some("tool0"),
        ..Default::default()
    };
    // The shipped file; `tests/urdf.rs` loads it on every build.
    crate::urdf::model_from_urdf_str(include_str!("../models/third_party/ur10.urdf"), &opts)
        .expect("the shipped UR10 URDF loads")
        .0
}

/// The Franka Emika Panda (7 joints), from the `panda_description` URDF of example-robot-data
/// shipped under `models/third_party/`: tool frame `panda_hand_tcp` (between the fingertips, z
/// the approach), the fingers locked half open (0.02 m each), Franka's limits (87 N·m on J1..J4,
/// 12 N·m on J5..J7; 2.175 and 2.61 rad/s). No drive data. Feature `urdf`.
#[cfg(feature = "urdf")]
pub fn panda() -> Model<7> {
    let opts = crate::urdf::UrdfOptions {
        tool_frame: Some("panda_hand_tcp"),
        locked_joints: &[("panda_finger_joint1", 0.02), ("panda_finger_joint2", 0.02)],
        ..Default::default()
    };
    crate::urdf::model_from_urdf_str(include_str!("../models/third_party/panda.urdf"), &opts)
        .expect("the shipped Panda URDF loads")
        .0
}

impl crate::dof::AnyModel {
    /// A shipped preset by name: `"m16ib"` (6 joints), `"planar2"` (2 joints), and with the
    /// `urdf` feature `"ur10"` (6) and `"panda"` (7).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "m16ib" => Some(m16ib().into()),
            "planar2" => Some(planar2().into()),
            #[cfg(feature = "urdf")]
            "ur10" => Some(ur10().into()),
            #[cfg(feature = "urdf")]
            "panda" => Some(panda().into()),
            _ => None,
        }
    }
}
