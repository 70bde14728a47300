//! Model construction: validation errors name the joint and field; accessors and conversions.

use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::presets::m16ib;
use kvs_core::spatial::{SpatialInertia, Transform};
use kvs_core::{
    Drive, Frame, FrameId, FrameParent, Joint, JointLimits, Link, Model, ModelError, Name,
};

fn one_link(joint: Joint, inertia: SpatialInertia) -> Result<Model<1>, ModelError> {
    Model::new(
        "t",
        [Link {
            name: Name::new("l"),
            joint,
            inertia,
        }],
    )
}

fn good_joint() -> Joint {
    Joint::revolute("j", Transform::IDENTITY, Vector3::new(0.0, 0.0, 2.0))
}

fn good_inertia() -> SpatialInertia {
    SpatialInertia::from_com(1.0, Vector3::new(0.1, 0.0, 0.0), Matrix3::identity() * 0.01)
}

#[test]
fn validation_rejects_bad_numbers_with_the_field_named() {
    let m = one_link(good_joint(), good_inertia()).unwrap();
    assert!(
        (m.joint(0).axis.norm() - 1.0).abs() < 1e-15,
        "axis normalised"
    );
    let mut j = good_joint();
    j.origin.trans.x = f64::NAN;
    assert_eq!(
        one_link(j, good_inertia()),
        Err(ModelError::NonFinite {
            joint: 0,
            field: "origin"
        })
    );
    let j = Joint::revolute("j", Transform::IDENTITY, Vector3::zeros());
    assert_eq!(
        one_link(j, good_inertia()),
        Err(ModelError::ZeroAxis { joint: 0 })
    );
    let mut j = good_joint();
    j.origin.rot[(0, 0)] = 2.0;
    assert_eq!(
        one_link(j, good_inertia()),
        Err(ModelError::NotARotation { joint: 0 })
    );
    let j = good_joint().with_limits(JointLimits {
        lower: 1.0,
        upper: -1.0,
        velocity: 1.0,
    });
    assert!(matches!(
        one_link(j, good_inertia()),
        Err(ModelError::OutOfRange { joint: 0, .. })
    ));
    let j = good_joint().with_drive(Drive {
        gear_ratio: 0.0,
        ..Drive::default()
    });
    assert_eq!(
        one_link(j, good_inertia()),
        Err(ModelError::OutOfRange {
            joint: 0,
            field: "gear_ratio"
        })
    );
    let j = good_joint().with_drive(Drive {
        coulomb: -1.0,
        ..Drive::default()
    });
    assert!(one_link(j, good_inertia()).is_err());
    let bad = SpatialInertia::from_com(
        1.0,
        Vector3::zeros(),
        Matrix3::from_diagonal(&Vector3::new(0.1, -0.1, 0.1)),
    );
    assert!(matches!(
        one_link(good_joint(), bad),
        Err(ModelError::InertiaNotPositive { link: 0, .. })
    ));
    let neg = SpatialInertia {
        mass: -1.0,
        ..good_inertia()
    };
    assert_eq!(
        one_link(good_joint(), neg),
        Err(ModelError::NegativeMass { link: 0 })
    );
    // Messages name the joint.
    assert!(ModelError::ZeroAxis { joint: 3 }
        .to_string()
        .contains("joint 3"));
}

#[test]
fn frames_tool_and_motor_side_conversions() {
    let m = m16ib();
    assert_eq!(m.frame_id("link_3"), Some(FrameId::Link(2)));
    assert_eq!(m.frame_id("tool"), Some(FrameId::Tool));
    assert_eq!(m.joint_index("joint_5"), Some(4));
    let m2 = m
        .with_frame(Frame {
            name: Name::new("camera"),
            parent: FrameParent::Link(5),
            placement: Transform::from_translation(Vector3::new(0.0, 0.05, 0.0)),
        })
        .unwrap();
    assert_eq!(m2.frame_id("camera"), Some(FrameId::Extra(0)));
    assert!(m
        .with_frame(Frame {
            name: Name::new("x"),
            parent: FrameParent::Link(6),
            placement: Transform::IDENTITY,
        })
        .is_err());
    let limits = m.link_torque_limits();
    assert_eq!(limits[0], 4.0 * 120.0);
    assert_eq!(m.motor_torque_limits(), [4.0, 4.0, 2.0, 2.0, 1.0, 1.0]);
    assert_eq!(m.velocity_limits(), [2.88, 2.88, 3.05, 6.11, 5.93, 9.08]);
    let d = m.joint(1).drive;
    assert_eq!(d.to_motor(1.0), 160.0);
    assert_eq!(d.to_motor_torque(160.0), 1.0);
    assert!(m.within_position_limits(&[0.0; 6]));
    assert!(!m.within_position_limits(&[4.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!((m.total_mass() - 130.0).abs() < 1e-12);
    assert!(m
        .with_gravity(Vector3::new(0.0, f64::INFINITY, 0.0))
        .is_err());
}
