//! What a model cannot hold is never lost silently: names past the name capacity, frames past
//! the frame capacity; and what kvs ignores (a `<texture/>` without a file, an off-chain mimic of
//! a joint that does not exist) does not refuse the file.
#![cfg(feature = "urdf")]

use kvs_core::model::MAX_FRAMES;
use kvs_core::name::NAME_CAPACITY;
use kvs_core::urdf::{model_from_urdf_str, UrdfError, UrdfOptions};

const INERTIAL: &str = r#"<inertial><mass value="1"/><origin xyz="0 0 0.1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>"#;

/// A 2-joint arm `base → l1 → l2`, plus `extra` XML inside `<robot>`.
fn arm(l2: &str, extra: &str) -> String {
    format!(
        r#"<robot name="r"><link name="base"/>
        <link name="l1">{INERTIAL}</link><link name="{l2}">{INERTIAL}</link>
        <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
        <joint name="j2" type="revolute"><parent link="l1"/><child link="{l2}"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
        {extra}</robot>"#
    )
}

#[test]
fn a_long_name_is_kept_as_its_prefix_and_found_by_the_full_name() {
    let long = format!("wrist_{}", "x".repeat(60));
    let xml = arm(&long, "");
    let opts = UrdfOptions {
        tool_frame: Some(&long),
        ..Default::default()
    };
    let (m, report) = model_from_urdf_str::<2>(&xml, &opts).unwrap();
    assert!(m.frame_id(&long).is_some());
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains(&long) && w.contains(&NAME_CAPACITY.to_string())),
        "{:?}",
        report.warnings
    );
}

#[test]
fn two_names_that_share_the_kept_prefix_are_an_error_naming_both() {
    let stem = "y".repeat(NAME_CAPACITY);
    let (a, b) = (format!("{stem}_left"), format!("{stem}_right"));
    let extra = format!(
        r#"<link name="{a}"/><link name="{b}"/>
        <joint name="fa" type="fixed"><parent link="l2"/><child link="{a}"/></joint>
        <joint name="fb" type="fixed"><parent link="l2"/><child link="{b}"/></joint>"#
    );
    let err = model_from_urdf_str::<2>(&arm("l2", &extra), &UrdfOptions::default()).unwrap_err();
    assert!(
        matches!(err, UrdfError::NameCapacity { what: "link", .. }),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains(&a) && msg.contains(&b) && msg.contains("NAME_CAPACITY"),
        "{msg}"
    );
}

#[test]
fn frames_past_the_capacity_are_reported_and_the_chains_are_kept_first() {
    // MAX_FRAMES + 5 links fixed on the base (a locked arm's, say), and one on the last link.
    let mut extra = String::new();
    for k in 0..MAX_FRAMES + 5 {
        extra += &format!(
            r#"<link name="b{k}"/><joint name="fb{k}" type="fixed"><parent link="base"/><child link="b{k}"/></joint>"#
        );
    }
    extra += r#"<link name="camera"/><joint name="fc" type="fixed"><parent link="l2"/><child link="camera"/><origin xyz="0 0 0.1"/></joint>"#;
    let (m, report) =
        model_from_urdf_str::<2>(&arm("l2", &extra), &UrdfOptions::default()).unwrap();
    assert_eq!(m.frames().len(), MAX_FRAMES);
    assert!(m.frame_id("camera").is_some(), "the chain's frame is kept");
    // The base link is a frame too: 1 + 37 on the base and the camera, 32 kept.
    assert_eq!(report.dropped_frames.len(), 7);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("MAX_FRAMES") && w.contains("b36")),
        "{:?}",
        report.warnings
    );
}

#[test]
fn a_texture_without_a_file_and_an_off_chain_mimic_of_nothing_do_not_refuse_the_file() {
    let extra = r#"<material name="grey"><color rgba="0.5 0.5 0.5 1"/><texture /></material>
        <link name="f"><visual><geometry><box size="0.1 0.1 0.1"/></geometry><material name="grey"><texture/></material></visual>"#
        .to_owned()
        + INERTIAL
        + r#"</link>
        <joint name="fj" type="prismatic"><parent link="l1"/><child link="f"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="10" velocity="0.1"/><mimic joint="no_such_joint"/></joint>"#;
    let opts = UrdfOptions {
        tool_frame: Some("l2"),
        ..Default::default()
    };
    let (m, report) = model_from_urdf_str::<2>(&arm("l2", &extra), &opts).unwrap();
    assert_eq!(m.links().len(), 2);
    assert!(
        report.locked.iter().any(|(n, v)| n == "fj" && *v == 0.0),
        "{:?}",
        report.locked
    );
    assert!(
        report.warnings.iter().any(|w| w.contains("no_such_joint")),
        "{:?}",
        report.warnings
    );
}

#[test]
fn base_starts_the_chain_at_a_link_with_gravity_in_its_frame() {
    // l1 sits on j1 (held at 0.5 rad) after a 90° tilt about x: the root's gravity (−z),
    // seen in l1's frame, is turned back by both.
    let xml = arm("l2", "").replace(
        r#"<parent link="base"/><child link="l1"/>"#,
        r#"<parent link="base"/><child link="l1"/><origin rpy="1.5707963267948966 0 0"/>"#,
    );
    let locks = [("j1", 0.5)];
    let opts = UrdfOptions {
        base: Some("l1"),
        tool_frame: Some("l2"),
        locked_joints: &locks,
        ..Default::default()
    };
    let (m, _) = model_from_urdf_str::<1>(&xml, &opts).unwrap();
    assert_eq!(m.joint(0).name.as_str(), "j2");
    assert_eq!(m.base_name(), "l1");
    let g0 = kvs_core::nalgebra::Vector3::new(0.0, 0.0, -m.gravity().norm());
    let r = kvs_core::spatial::rpy_to_matrix([core::f64::consts::FRAC_PI_2, 0.0, 0.0])
        * kvs_core::nalgebra::Rotation3::from_axis_angle(
            &kvs_core::nalgebra::Vector3::z_axis(),
            0.5,
        )
        .into_inner();
    assert!(
        (m.gravity() - r.transpose() * g0).norm() < 1e-12,
        "{}",
        m.gravity()
    );
    let err = model_from_urdf_str::<1>(
        &xml,
        &UrdfOptions {
            base: Some("l2"),
            tool_frame: Some("l1"),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("not below the base"), "{err}");
}

#[test]
fn parser_messages_say_where_and_an_empty_robot_says_so() {
    let xml = arm("l2", "").replacen(
        r#"<axis xyz="0 0 1"/>"#,
        "<axis xyz=\"0 0 1\"/>\n<axis xyz=\"0 1 0\"/>",
        1,
    );
    let err = model_from_urdf_str::<2>(&xml, &UrdfOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("duplicate field")
            && msg.contains("<joint 'j1'> has a second <axis> at line 4"),
        "{msg}"
    );
    let err = model_from_urdf_str::<1>(r#"<robot name="empty"></robot>"#, &UrdfOptions::default())
        .unwrap_err();
    assert!(err.to_string().contains("no links"), "{err}");
}

#[test]
fn plausibility_errors_name_the_element_and_its_line() {
    let xml = arm("l2", "").replacen(r#"<mass value="1"/>"#, r#"<mass value="1e9"/>"#, 1);
    let err = model_from_urdf_str::<2>(&xml, &UrdfOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("link 'l1' (line 2)") && msg.contains("mass"),
        "{msg}"
    );
}
