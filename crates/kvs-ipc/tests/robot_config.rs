//! `[robot]` of the controller process: a URDF robot's chain chosen by tool and base links,
//! and the transmissions option, with errors that name the key.

use kvs_ipc::process::{load_model, RobotConfig};

fn urdf() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../kvs-core/models/m16ib.urdf")
}

#[test]
fn a_urdf_chain_starts_at_the_base_link_and_bad_options_name_the_key() {
    let cfg = RobotConfig {
        urdf: Some(urdf()),
        tool: Some("tool0".into()),
        base: Some("link_2".into()),
        transmissions: Some("ignore".into()),
        ..Default::default()
    };
    let m = load_model(&cfg).unwrap();
    assert_eq!(m.dof(), 4, "joints 3..6 below link_2");
    let bad = RobotConfig {
        transmissions: Some("sometimes".into()),
        ..cfg.clone()
    };
    let err = load_model(&bad).unwrap_err().to_string();
    assert!(
        err.contains("robot.transmissions") && err.contains("sometimes"),
        "{err}"
    );
    let bad = RobotConfig {
        base: Some("nowhere".into()),
        ..cfg
    };
    let err = load_model(&bad).unwrap_err().to_string();
    assert!(
        err.contains("robot.urdf") && err.contains("nowhere"),
        "{err}"
    );
}
