//! URDF loading: shipped presets, real-world features, every error path, and no panics on
//! mutated input.

use kvs_core::nalgebra::Vector3;
use kvs_core::presets::{m16ib, planar2};
use kvs_core::urdf::{
    model_from_urdf_file, model_from_urdf_str, to_urdf_string, Transmissions, UrdfError,
    UrdfOptions,
};
use kvs_core::{FrameId, Model};
use proptest::prelude::*;

const M16IB_NOTE: &str = "FANUC M-16iB/20-like 6-DOF arm shipped with kvs-core (generated from kvs_core::presets::m16ib;
regenerate by running the urdf test of kvs-core with KVS_WRITE_MODELS=1).

Geometry: public M-16iB/20 data (shoulder z 0.525 m, a1 0.150 m, upper arm 0.770 m, elbow offset
0.100 m, forearm 0.740 m, wrist point to flange 0.100 m, spherical wrist). Velocity limits are the
data-sheet values (rad/s, joint side); motor torque limits 4, 4, 2, 2, 1, 1 N m (motor side, the
paper's) are in <motorTorqueLimit>; <limit effort> is the joint-side equivalent (gear ratio x motor limit).

Not public, chosen to be plausible: masses 60/30/25/10/4/1 kg (boxes about the COM sized like the
castings; no J2 balancer), gear ratios 120/160/120/80/80/50 (motor speed <= 4700 rpm at the velocity
limits), rotor inertias 2e-4 (J1-J3) and 5e-5 kg m^2 (J4-J6), friction a few percent of the joint
torque limits. Gravity at the scenario poses needs at most ~60 % of the motor limits, so the limits
bite only in dynamic phases. See the kvs_core::presets docs for the full reasoning.";

const PLANAR2_NOTE: &str =
    "The paper's 2-DOF planar direct-drive arm (horizontal plane), shipped with kvs-core
(generated from kvs_core::presets::planar2). Links 0.30 m and 0.25 m, masses 3.0 and 1.5 kg, rotor
inertias 1e-2 and 2.5e-3 kg m^2, gear ratio 1 (direct drive), motor torque limits 15 and 5 N m.";

fn models_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models")
}

fn assert_same<const N: usize>(a: &Model<N>, b: &Model<N>) {
    let tol = 1e-12;
    for i in 0..N {
        let (la, lb) = (a.link(i), b.link(i));
        assert_eq!(la.name, lb.name);
        assert_eq!(la.joint.name, lb.joint.name);
        assert_eq!(la.joint.kind, lb.joint.kind);
        assert!((la.joint.origin.rot - lb.joint.origin.rot).amax() < tol);
        assert!((la.joint.origin.trans - lb.joint.origin.trans).amax() < tol);
        assert!((la.joint.axis - lb.joint.axis).amax() < tol);
        assert_eq!(la.joint.limits, lb.joint.limits);
        let (da, db) = (la.joint.drive, lb.joint.drive);
        assert!(
            (da.gear_ratio - db.gear_ratio).abs() < tol
                && (da.rotor_inertia - db.rotor_inertia).abs() < tol
        );
        assert!((da.viscous - db.viscous).abs() < tol && (da.coulomb - db.coulomb).abs() < tol);
        assert!((da.motor_torque_limit - db.motor_torque_limit).abs() < tol);
        assert!((la.inertia.mass - lb.inertia.mass).abs() < tol);
        assert!((la.inertia.h - lb.inertia.h).amax() < tol);
        assert!((la.inertia.i_o - lb.inertia.i_o).amax() < tol);
    }
    assert!(
        (a.tool().rot - b.tool().rot).amax() < tol
            && (a.tool().trans - b.tool().trans).amax() < tol
    );
}

fn check_shipped<const N: usize>(file: &str, preset: Model<N>, note: &str) {
    let path = models_dir().join(file);
    let text = to_urdf_string(&preset, "tool0", note);
    if std::env::var_os("KVS_WRITE_MODELS").is_some() {
        std::fs::write(&path, &text).unwrap();
    }
    let opts = UrdfOptions {
        tool_frame: Some("tool0"),
        ..Default::default()
    };
    let (loaded, report) = model_from_urdf_file::<N>(&path, &opts).unwrap();
    assert_same(&loaded, &preset);
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    assert!(matches!(loaded.frame_id("tool0"), Some(FrameId::Extra(_))));
}

#[test]
fn shipped_urdfs_match_the_presets() {
    check_shipped("m16ib.urdf", m16ib(), M16IB_NOTE);
    check_shipped("planar2.urdf", planar2(), PLANAR2_NOTE);
}

/// A URDF shaped like the ones in robot-description packages: meshes, materials, fixed joints,
/// a continuous joint, massless links without `<inertial>`, gazebo and transmission tags.
const REAL_WORLD: &str = r#"<?xml version="1.0"?>
<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="world"/>
  <joint name="world_joint" type="fixed"><parent link="world"/><child link="base_link"/><origin xyz="0 0 0.1"/></joint>
  <link name="base_link">
    <visual><geometry><mesh filename="package://arm/meshes/base.dae" scale="0.001 0.001 0.001"/></geometry><material name="grey"/></visual>
    <collision><geometry><cylinder radius="0.1" length="0.2"/></geometry></collision>
    <inertial><mass value="4"/><origin xyz="0 0 0.05"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="shoulder" type="continuous">
    <parent link="base_link"/><child link="upper"/><origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit effort="150" velocity="3.15"/><dynamics damping="0.5" friction="0.1"/>
  </joint>
  <link name="upper">
    <inertial><origin xyz="0 0 0.2" rpy="0.1 0.2 0.3"/><mass value="3"/><inertia ixx="0.05" ixy="0.001" ixz="0" iyy="0.05" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.1 0.1 0.4"/></geometry></visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="0 0 0.4" rpy="1.5707963267948966 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="80" velocity="3.2"/>
  </joint>
  <link name="fore">
    <inertial><origin xyz="0.15 0 0"/><mass value="1.5"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="fore"/><child link="slider"/><origin xyz="0.3 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.1" effort="100" velocity="0.5"/>
  </joint>
  <link name="slider"><inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="flange_joint" type="fixed"><parent link="slider"/><child link="flange"/><origin xyz="0.05 0 0"/></joint>
  <link name="flange"/>
  <joint name="camera_joint" type="fixed"><parent link="flange"/><child link="camera"/><origin xyz="0.02 0 0.05" rpy="0 1.57 0"/></joint>
  <link name="camera"><inertial><mass value="0.2"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <joint name="finger_joint" type="prismatic">
    <parent link="flange"/><child link="finger"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="slide"/>
  </joint>
  <link name="finger"><inertial><mass value="0.1"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type><joint name="shoulder"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m1"><mechanicalReduction>50</mechanicalReduction><rotorInertia>1e-4</rotorInertia></actuator></transmission>
  <gazebo reference="upper"><material>Gazebo/Grey</material></gazebo>
</robot>"#;

#[test]
fn loads_real_world_urdf_features() {
    let opts = UrdfOptions {
        tool_frame: Some("flange"),
        locked_joints: &[("finger_joint", 0.01)],

        ..Default::default()
    };
    let (m, report) = model_from_urdf_str::<3>(REAL_WORLD, &opts).unwrap();
    assert_eq!(m.joint(0).name, *"shoulder");
    assert!(
        m.joint(0).limits.lower.is_infinite(),
        "continuous joint has no position limits"
    );
    assert_eq!(m.joint(2).kind, kvs_core::JointKind::Prismatic);
    assert_eq!(m.joint(0).drive.gear_ratio, 50.0);
    assert!((m.armature()[0] - 50.0 * 50.0 * 1e-4).abs() < 1e-12);
    assert!(
        (m.joint(0).drive.motor_torque_limit - 3.0).abs() < 1e-12,
        "effort / gear ratio"
    );
    assert_eq!(m.joint(0).drive.viscous, 0.5);
    // Camera and finger are merged into the slider body: 0.5 + 0.2 + 0.1 kg.
    assert!((m.link(2).inertia.mass - 0.8).abs() < 1e-12);
    assert!(report.merged_links.iter().any(|l| l == "camera"));
    assert!(m.frame_id("camera").is_some() && m.frame_id("world").is_some());
    assert!((m.tool().trans - Vector3::new(0.05, 0.0, 0.0)).norm() < 1e-12);
    // The base offset of the fixed world joint is in joint 0's origin.
    assert!((m.joint(0).origin.trans - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
}

fn err<const N: usize>(xml: &str, opts: &UrdfOptions<'_>) -> UrdfError {
    match model_from_urdf_str::<N>(xml, opts) {
        Ok(_) => panic!("expected an error"),
        Err(e) => {
            // Every error renders a message naming something.
            assert!(!e.to_string().is_empty());
            e
        }
    }
}

#[test]
fn errors_say_what_and_where() {
    let lock = UrdfOptions {
        locked_joints: &[("finger_joint", 0.0)],
        ..Default::default()
    };
    // Unlocked, the mimic finger is a fourth joint of the chain.
    assert!(model_from_urdf_str::<4>(REAL_WORLD, &UrdfOptions::default()).is_ok());
    // A second moving branch on 'upper'.
    let branched = REAL_WORLD.replace(
        "<gazebo",
        "<joint name=\"side\" type=\"revolute\"><parent link=\"upper\"/><child link=\"side_link\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint><link name=\"side_link\"/><gazebo",
    );
    match err::<4>(&branched, &UrdfOptions::default()) {
        UrdfError::NonSerial { link, joints } => {
            assert_eq!(link, "upper");
            assert!(joints.contains(&"side".to_string()) && joints.contains(&"elbow".to_string()));
        }
        e => panic!("{e:?}"),
    }
    match err::<6>(REAL_WORLD, &lock) {
        UrdfError::DofMismatch { expected: 6, found } => {
            assert_eq!(found, ["shoulder", "elbow", "slide"])
        }
        e => panic!("{e:?}"),
    }
    let nan = REAL_WORLD.replace("<mass value=\"3\"/>", "<mass value=\"nan\"/>");
    assert!(
        matches!(err::<3>(&nan, &lock), UrdfError::NonFinite { element, .. } if element.starts_with("link 'upper' (line "))
    );
    let inf = REAL_WORLD.replace("xyz=\"0 0 0.4\"", "xyz=\"0 inf 0.4\"");
    assert!(
        matches!(err::<3>(&inf, &lock), UrdfError::NonFinite { element, .. } if element.starts_with("joint 'elbow' (line "))
    );
    let bad_inertia =
        REAL_WORLD.replace("ixx=\"0.05\" ixy=\"0.001\"", "ixx=\"-0.05\" ixy=\"0.001\"");
    assert!(
        matches!(err::<3>(&bad_inertia, &lock), UrdfError::BadInertia { link, .. } if link == "upper")
    );
    let neg_mass = REAL_WORLD.replace("<mass value=\"1.5\"/>", "<mass value=\"-1.5\"/>");
    assert!(
        matches!(err::<3>(&neg_mass, &lock), UrdfError::BadInertia { link, .. } if link == "fore")
    );
    let floating = REAL_WORLD.replace(
        "name=\"elbow\" type=\"revolute\"",
        "name=\"elbow\" type=\"floating\"",
    );
    match err::<3>(&floating, &lock) {
        UrdfError::UnsupportedJoint { joint, kind, line } => {
            assert_eq!((joint.as_str(), kind.as_str()), ("elbow", "floating"));
            assert_eq!(line, 19);
        }
        e => panic!("{e:?}"),
    }
    let unknown = REAL_WORLD.replace("<child link=\"fore\"/>", "<child link=\"nowhere\"/>");
    assert!(
        matches!(err::<3>(&unknown, &lock), UrdfError::UnknownLink { link, .. } if link == "nowhere")
    );
    let dup = REAL_WORLD.replace("<link name=\"slider\">", "<link name=\"fore\">");
    assert!(matches!(
        err::<3>(&dup, &lock),
        UrdfError::Duplicate { what: "link", .. }
    ));
    assert!(matches!(
        err::<3>("<robot name=\"x\"><link name=\"a\">", &lock),
        UrdfError::Parse { .. }
    ));
    assert!(matches!(
        err::<3>("<notarobot/>", &lock),
        UrdfError::Parse { .. }
    ));
    let two_roots = "<robot name=\"x\"><link name=\"a\"/><link name=\"b\"/></robot>";
    assert!(matches!(
        err::<0>(two_roots, &lock),
        UrdfError::Option { .. } | UrdfError::Root { .. }
    ));
    assert!(
        matches!(err::<0>(two_roots, &UrdfOptions::default()), UrdfError::Root { roots } if roots.len() == 2)
    );
    let zero_axis = REAL_WORLD.replace(
        "<axis xyz=\"0 1 0\"/>\n    <limit lower=\"-2.5\"",
        "<axis xyz=\"0 0 0\"/>\n    <limit lower=\"-2.5\"",
    );
    assert!(
        matches!(err::<3>(&zero_axis, &lock), UrdfError::Model { element, .. } if element.starts_with("joint 'elbow' (line "))
    );
    let bad_gear = REAL_WORLD.replace("<mechanicalReduction>50", "<mechanicalReduction>0");
    assert!(
        matches!(err::<3>(&bad_gear, &lock), UrdfError::Transmission { joint, .. } if joint == "shoulder")
    );
    // A tool on an inner link: the chain to it is one joint, the rest are locked.
    let opts = UrdfOptions {
        tool_frame: Some("upper"),
        locked_joints: &[("finger_joint", 0.0)],

        ..Default::default()
    };
    assert!(matches!(
        err::<3>(REAL_WORLD, &opts),
        UrdfError::DofMismatch { found, .. } if found == ["shoulder"]
    ));
    let (one, report) = model_from_urdf_str::<1>(REAL_WORLD, &opts).unwrap();
    assert_eq!(one.joint(0).name.as_str(), "shoulder");
    assert_eq!(
        report.locked,
        vec![("elbow".to_owned(), 0.0), ("slide".to_owned(), 0.0)]
    );
    // A tool that is not a link.
    let opts = UrdfOptions {
        tool_frame: Some("nonexistent"),
        locked_joints: &[("finger_joint", 0.0)],

        ..Default::default()
    };
    assert!(matches!(
        err::<3>(REAL_WORLD, &opts),
        UrdfError::Option { .. }
    ));
    assert!(matches!(
        model_from_urdf_file::<3>("/nonexistent/robot.urdf", &UrdfOptions::default()),
        Err(UrdfError::Io { .. })
    ));
}

fn mutate(base: &str, ops: &[(u8, usize, u8)]) -> String {
    let mut bytes = base.as_bytes().to_vec();
    const TOKENS: [&str; 8] = ["nan", "inf", "-1e308", "0", "\"", "<", "/>", "fixed"];
    for &(op, pos, val) in ops {
        if bytes.is_empty() {
            break;
        }
        let p = pos % bytes.len();
        match op % 4 {
            0 => {
                bytes.remove(p);
            }
            1 => bytes.insert(p, val),
            2 => bytes[p] = val,
            _ => {
                let t = TOKENS[val as usize % TOKENS.len()].as_bytes();
                let end = (p + t.len()).min(bytes.len());
                bytes.splice(p..end, t.iter().copied());
            }
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Fuzz cases per run: 5,000 in CI; `KVS_URDF_FUZZ_CASES=1000000 cargo test --release -p
/// kvs-core --features urdf --test urdf mutated` for the long run.
fn fuzz_cases() -> u32 {
    std::env::var("KVS_URDF_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5_000)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: fuzz_cases(), ..ProptestConfig::default() })]

    /// Regression guard: no input, however mangled, makes the loader panic or abort, and
    /// whatever loads has finite RNEA, CRBA and ABA.
    #[test]
    fn mutated_urdfs_never_panic(ops in proptest::collection::vec((any::<u8>(), any::<usize>(), any::<u8>()), 1..8)) {
        let lock = UrdfOptions { locked_joints: &[("finger_joint", 0.0)], tool_frame: Some("flange"), ..Default::default() };
        let text = mutate(REAL_WORLD, &ops);
        let _ = model_from_urdf_str::<3>(&text, &lock);
        let m16 = std::fs::read_to_string(models_dir().join("m16ib.urdf")).unwrap();
        let text = mutate(&m16, &ops);
        if let Ok((m, _)) = model_from_urdf_str::<6>(&text, &UrdfOptions::default()) {
            // Whatever loads is a valid model: the dynamics run and stay finite for finite input.
            let mut d = kvs_core::Data::new(&m);
            let q = kvs_core::nalgebra::SVector::<f64, 6>::from_element(0.1);
            let t = *kvs_core::dynamics::rnea(&m, &mut d, &q, &q, &q);
            prop_assert!(t.iter().all(|x| x.is_finite()));
            let mm = *kvs_core::dynamics::crba(&m, &mut d, &q);
            prop_assert!(mm.iter().all(|x| x.is_finite()));
            let a = *kvs_core::dynamics::aba(&m, &mut d, &q, &q, &q);
            prop_assert!(a.iter().all(|x| x.is_finite()), "ABA {a:?}");
        }
    }
}

/// Nesting tens of thousands deep used to overflow the stack inside the XML parsers — an abort
/// no `catch_unwind` contains. The depth is now checked without recursion before any parser
/// runs: a clear error, the process alive. Comments, CDATA, processing instructions, quoted `>`
/// and self-closing tags do not count as nesting, so real files still load.
#[test]
fn deep_nesting_is_an_error_not_a_crash() {
    for (open, close) in [("<a>", "</a>"), ("<link name=\"x>y\">", "</link>")] {
        let deep = format!(
            "<robot name=\"r\">{}{}</robot>",
            open.repeat(20_000),
            close.repeat(20_000)
        );
        let e = err::<3>(&deep, &UrdfOptions::default());
        let msg = e.to_string();
        assert!(
            matches!(e, UrdfError::Parse { .. }) && msg.contains("nested more than 64"),
            "{msg}"
        );
    }
    // Just within the bound, and with the constructs the scan skips: the parser's own verdict.
    let ok_depth = format!(
        "<robot name=\"r\"><!-- <a><a><a> --><![CDATA[<b><b>]]><?pi <c> ?>{}{}</robot>",
        "<a attr='>/'><b/>".repeat(60),
        "</a>".repeat(60)
    );
    let e = err::<3>(&ok_depth, &UrdfOptions::default());
    assert!(!e.to_string().contains("nested more than"), "{e}");
    // A real file still loads.
    let lock = UrdfOptions {
        locked_joints: &[("finger_joint", 0.0)],
        ..Default::default()
    };
    assert!(model_from_urdf_str::<3>(REAL_WORLD, &lock).is_ok());
}

/// Locking a *fixed* joint used to rotate its child about urdf-rs's default x axis by the lock
/// value (FK off by the lever arm): a fixed joint has nothing to turn, so the lock is ignored,
/// said in the report, and the model equals the one without the lock.
#[test]
fn locking_a_fixed_joint_changes_nothing() {
    use kvs_core::kinematics::{forward_kinematics, frame_pose};
    use kvs_core::{Data, FrameId};
    let base = UrdfOptions {
        locked_joints: &[("finger_joint", 0.0)],
        ..Default::default()
    };
    let (plain, _) = model_from_urdf_str::<3>(REAL_WORLD, &base).unwrap();
    let fixed = REAL_WORLD
        .split("<joint name=\"")
        .skip(1)
        .find(|j| j.contains("type=\"fixed\""))
        .and_then(|j| j.split('"').next())
        .expect("REAL_WORLD has a fixed joint")
        .to_owned();
    let locks = [("finger_joint", 0.0), (fixed.as_str(), 0.94)];
    let opts = UrdfOptions {
        locked_joints: &locks,
        ..Default::default()
    };
    let (locked, report) = model_from_urdf_str::<3>(REAL_WORLD, &opts).unwrap();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains(&fixed) && w.contains("ignored")),
        "{:?}",
        report.warnings
    );
    let q = kvs_core::nalgebra::Vector3::new(0.3, -0.7, 1.1);
    let (mut d1, mut d2) = (Data::new(&plain), Data::new(&locked));
    forward_kinematics(&plain, &mut d1, &q);
    forward_kinematics(&locked, &mut d2, &q);
    let mut ids = vec![FrameId::Tool];
    ids.extend((0..3).map(FrameId::Link));
    ids.extend((0..plain.frames().len()).map(FrameId::Extra));
    for f in ids {
        let (a, b) = (frame_pose(&plain, &d1, f), frame_pose(&locked, &d2, f));
        assert!((a.trans - b.trans).norm() < 1e-12, "{f:?}");
        assert!((a.rot - b.rot).norm() < 1e-12, "{f:?}");
    }
}

/// Values no robot has are errors naming the element instead of NaN dynamics; a negative
/// `mechanicalReduction` (a reversed motor, as on Talos' and Tiago's wrists) loads, with the
/// joint in the report and the same dynamics as the positive one; a chain without mass is an
/// error instead of a zero mass matrix that `forward_dynamics` divides by.
#[test]
fn implausible_values_reversed_motors_and_massless_chains() {
    let lock = UrdfOptions {
        locked_joints: &[("finger_joint", 0.0)],
        ..Default::default()
    };
    for (from, to, field) in [
        (
            "<mechanicalReduction>50",
            "<mechanicalReduction>1e300",
            "|mechanicalReduction|",
        ),
        ("<rotorInertia>1e-4", "<rotorInertia>1e200", "rotorInertia"),
        (
            r#"<origin xyz="0 0 0.4" rpy"#,
            r#"<origin xyz="0 0 1e200" rpy"#,
            "origin xyz",
        ),
        (r#"<mass value="3"/>"#, r#"<mass value="1e308"/>"#, "mass"),
        (r#"ixx="0.05""#, r#"ixx="1e300""#, "inertia"),
    ] {
        let xml = REAL_WORLD.replacen(from, to, 1);
        assert_ne!(xml, REAL_WORLD, "{from}");
        let e = err::<3>(&xml, &lock);
        assert!(
            matches!(&e, UrdfError::Implausible { field: f, .. } if *f == field),
            "{from}: {e}"
        );
    }
    let (m, _) = model_from_urdf_str::<3>(REAL_WORLD, &lock).unwrap();
    let reversed = REAL_WORLD.replace("<mechanicalReduction>50", "<mechanicalReduction>-50");
    let (r, report) = model_from_urdf_str::<3>(&reversed, &lock).unwrap();
    assert_eq!(report.reversed_motors, vec!["shoulder".to_owned()]);
    assert_eq!(r.joint(0).drive.gear_ratio, 50.0);
    assert_eq!(r.joint(0).drive.armature(), m.joint(0).drive.armature());
    // Massless: every inertial removed.
    let mut massless = String::new();
    let mut rest = REAL_WORLD;
    while let Some(i) = rest.find("<inertial>") {
        massless.push_str(&rest[..i]);
        let j = rest[i..].find("</inertial>").unwrap() + i + "</inertial>".len();
        rest = &rest[j..];
    }
    massless.push_str(rest);
    let e = err::<3>(&massless, &lock);
    assert!(
        matches!(&e, UrdfError::SingularMass { joint } if joint == "elbow" || joint == "shoulder"),
        "{e}"
    );
}

/// Transmissions: a two-joint transmission pairs its actuators with its joints in order (each
/// joint's gear and rotor inertia its own, where they used to be folded onto the last joint);
/// an unknown joint or a second transmission for a joint is an error naming the transmission
/// and its line; an actuator before its joint is read; `Transmissions::Ignore` skips them all.
#[test]
fn transmissions_are_paired_checked_or_ignored() {
    let lock = UrdfOptions {
        locked_joints: &[("finger_joint", 0.0)],
        ..Default::default()
    };
    let two = REAL_WORLD.replace(
        "<gazebo",
        r#"<transmission name="wrist"><type>transmission_interface/DifferentialTransmission</type>
    <actuator name="ma"><mechanicalReduction>50</mechanicalReduction><rotorInertia>1e-3</rotorInertia></actuator>
    <actuator name="mb"><mechanicalReduction>80</mechanicalReduction><rotorInertia>2e-3</rotorInertia></actuator>
    <joint name="elbow"><mechanicalReduction>1</mechanicalReduction></joint>
    <joint name="slide"><mechanicalReduction>2</mechanicalReduction></joint></transmission>
  <gazebo"#,
    );
    let (m, report) = model_from_urdf_str::<3>(&two, &lock).unwrap();
    let (e, s) = (m.joint(1).drive, m.joint(2).drive);
    assert_eq!((e.gear_ratio, e.rotor_inertia), (50.0, 1e-3));
    assert_eq!((s.gear_ratio, s.rotor_inertia), (160.0, 2e-3));
    assert!((e.armature() - 2.5).abs() < 1e-12 && (s.armature() - 51.2).abs() < 1e-9);
    assert!(report
        .warnings
        .iter()
        .any(|w| w.contains("wrist") && w.contains("coupling")));
    let unknown = REAL_WORLD.replace(
        r#"<joint name="shoulder"><hardwareInterface>"#,
        r#"<joint name="shoulderr"><hardwareInterface>"#,
    );
    assert_ne!(unknown, REAL_WORLD);
    let e = err::<3>(&unknown, &lock).to_string();
    assert!(
        e.contains("shoulderr") && e.contains("does not exist") && e.contains("line"),
        "{e}"
    );
    let twice = REAL_WORLD.replace(
        "<gazebo",
        r#"<transmission name="t2"><joint name="shoulder"/><actuator name="m2"><mechanicalReduction>3</mechanicalReduction></actuator></transmission>
  <gazebo"#,
    );
    let e = err::<3>(&twice, &lock).to_string();
    assert!(e.contains("second transmission") && e.contains("t2"), "{e}");
    let ignore = UrdfOptions {
        transmissions: Transmissions::Ignore,
        ..lock
    };
    let (m, report) = model_from_urdf_str::<3>(&twice, &ignore).unwrap();
    assert_eq!(m.joint(0).drive.gear_ratio, 1.0);
    assert!(report.warnings.iter().any(|w| w.contains("ignored")));
}

/// A cycle of joints (which a single root does not rule out: the cycle's links all have
/// parents) hung the tool-frame walk for good, and loaded a wrong model without a tool; a
/// device or a FIFO as the path read until memory ran out or blocked. Each is now an error at
/// once.
#[test]
fn a_joint_cycle_a_device_and_a_fifo_are_refused_at_once() {
    let link = |n: &str| {
        format!("<link name=\"{n}\"><inertial><mass value=\"1\"/><inertia ixx=\"0.01\" iyy=\"0.01\" izz=\"0.01\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>")
    };
    let joint = |n: &str, p: &str, c: &str| {
        format!("<joint name=\"{n}\" type=\"revolute\"><parent link=\"{p}\"/><child link=\"{c}\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"10\" velocity=\"1\"/></joint>")
    };
    let xml = format!(
        "<robot name=\"loop\">{}{}{}{}{}{}{}</robot>",
        link("base"),
        link("a"),
        link("b"),
        link("tool"),
        joint("j0", "base", "a"),
        joint("j1", "b", "tool"),
        joint("j2", "tool", "b"),
    );
    let t0 = std::time::Instant::now();
    for opts in [
        UrdfOptions::default(),
        UrdfOptions {
            tool_frame: Some("tool"),
            ..UrdfOptions::default()
        },
    ] {
        match err::<1>(&xml, &opts) {
            UrdfError::Cycle { links } => {
                assert!(links.contains(&"b".to_string()) && links.contains(&"tool".to_string()));
                assert!(UrdfError::Cycle { links }.to_string().contains("cycle"));
            }
            e => panic!("{e:?}"),
        }
    }
    assert!(t0.elapsed() < std::time::Duration::from_secs(1));
    #[cfg(unix)]
    {
        for path in ["/dev/zero", "/dev/null"] {
            match kvs_core::urdf::model_from_urdf_file::<6>(path, &UrdfOptions::default()) {
                Err(UrdfError::Io { message, .. }) => assert!(message.contains("regular file")),
                other => panic!("{path}: {other:?}"),
            }
        }
        let fifo = std::env::temp_dir().join(format!("kvs-urdf-fifo-{}", std::process::id()));
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            let t0 = std::time::Instant::now();
            let r = kvs_core::urdf::model_from_urdf_file::<6>(&fifo, &UrdfOptions::default());
            assert!(matches!(r, Err(UrdfError::Io { .. })), "{r:?}");
            assert!(t0.elapsed() < std::time::Duration::from_secs(1));
            let _ = std::fs::remove_file(&fifo);
        }
    }
}

/// A point mass off its link's origin has an inertia about its centre of mass of zero plus
/// rounding (`-5e-20` kg·m² printed by a generator): loaded, as Pinocchio loads it; a tensor
/// that is really not positive semi-definite is still refused with its link named.
#[test]
fn a_point_mass_with_rounding_loads_and_a_negative_tensor_does_not() {
    let arm = |ixx: &str, mass: &str| {
        format!(
            r#"<robot name="p"><link name="base"/>
            <link name="l1"><inertial><origin xyz="0.3 0 0"/><mass value="{mass}"/>
            <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
            <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
            <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
            </robot>"#
        )
    };
    let opts = UrdfOptions::default();
    let (m, _) = model_from_urdf_str::<1>(&arm("-5e-20", "0.5"), &opts).unwrap();
    assert!((m.links()[0].inertia.mass - 0.5).abs() < 1e-15);
    let e = err::<1>(&arm("-0.01", "1.0"), &opts);
    assert!(e.to_string().contains("l1"), "{e}");
}

/// A file of 480 000 fixed links (52 MB, under the size limit) is refused by the link count
/// before any tree-building parser sees it, naming the limit (the scan is linear; this whole
/// test, building the text included, runs in about 0.6 s).
#[test]
fn a_file_of_480k_links_is_refused_quickly() {
    let mut xml = String::from("<robot name=\"huge\"><link name=\"l0\"/>\n");
    for k in 1..480_000 {
        xml.push_str(&format!(
            "<link name=\"l{k}\"/><joint name=\"j{k}\" type=\"fixed\"><parent link=\"l{}\"/><child link=\"l{k}\"/></joint>\n",
            k - 1
        ));
    }
    xml.push_str("</robot>\n");
    assert!(xml.len() > 50 << 20);
    let e = err::<1>(&xml, &UrdfOptions::default());
    assert!(e.to_string().contains("more than 10000 links"), "{e}");
}
