//! Cross-check of the kvs-sim plant against rapier3d (reduced-coordinate multibody from the same
//! URDF by rapier3d-urdf): same torque sequence, rigid joints, no friction, 2 s.
//!
//! Status: NOT passing yet, so the comparisons are `#[ignore]`d (run them with
//! `cargo test -p kvs-sim --features rapier --test rapier -- --ignored --nocapture`).
//! Found so far: free fall under gravity agrees to ~1 % on J2/J3 (15 % on J5) after 0.1 s (masses, axes and
//! signs line up once the mass properties are merged before the first step), but a joint torque
//! applied as a body couple moves rapier's joints 10-100x further than kvs (and than the
//! hand-computed inertia about the axis). The suspect is how rapier's multibody consumes
//! `user_torque` on links; next step is a one-link pendulum with a known inertia.

use kvs_core::dynamics::rnea_rigid;
use kvs_core::nalgebra::SVector;
use kvs_core::urdf::{model_from_urdf_str, UrdfOptions};
use kvs_core::{Data, Drive, Model};
use kvs_sim::plant::{FrictionTruth, Plant, PlantConfig};
use kvs_sim::rapier::RapierArm;

const URDF: &str = include_str!("../../kvs-core/models/m16ib.urdf");

fn kvs_model(gravity: bool) -> Model<6> {
    let (mut m, _) = model_from_urdf_str::<6>(
        URDF,
        &UrdfOptions {
            tool_frame: Some("tool0"),
            ..UrdfOptions::default()
        },
    )
    .unwrap();
    // rapier3d-urdf ignores <transmission> and <dynamics>: no rotor inertia, no friction.
    for i in 0..6 {
        m = m
            .with_drive(
                i,
                Drive {
                    rotor_inertia: 0.0,
                    viscous: 0.0,
                    coulomb: 0.0,
                    ..m.joint(i).drive
                },
            )
            .unwrap();
    }
    if !gravity {
        m = m.with_gravity(SVector::<f64, 3>::zeros()).unwrap();
    }
    m
}

/// Max |q_kvs − q_rapier| over 2 s for torques that make the arm follow a smooth reference.
fn compare(gravity: bool, rapier_dt: f64) -> (f64, f64) {
    let model = kvs_model(gravity);
    let g = *model.gravity();
    let cfg = PlantConfig {
        friction: FrictionTruth::None,
        substeps: 4,
        ..PlantConfig::ideal()
    };
    let mut plant = Plant::new(&model, cfg, &[0.0; 6]).unwrap();
    let mut arm = RapierArm::from_urdf_str(URDF, [g.x, g.y, g.z], rapier_dt).unwrap();
    assert_eq!(arm.dof(), 6);
    let mut d = Data::new(&model);
    let amp = [0.4, 0.3, 0.3, 0.6, 0.5, 0.8];
    let w = [2.0, 2.5, 3.0, 3.5, 4.0, 4.5];
    let dt = 1e-3;
    let sub = (dt / rapier_dt).round() as usize;
    let (mut max_err, mut max_dev) = (0.0f64, 0.0f64);
    for k in 0..2000 {
        let t = k as f64 * dt;
        let qr = SVector::<f64, 6>::from_fn(|i, _| amp[i] * (1.0 - (w[i] * t).cos()));
        let qdr = SVector::<f64, 6>::from_fn(|i, _| amp[i] * w[i] * (w[i] * t).sin());
        let qddr = SVector::<f64, 6>::from_fn(|i, _| amp[i] * w[i] * w[i] * (w[i] * t).cos());
        let tau = *rnea_rigid(&model, &mut d, &qr, &qdr, &qddr);
        plant.step(&tau, dt).unwrap();
        let ts: Vec<f64> = tau.iter().copied().collect();
        for _ in 0..sub {
            arm.step(&ts).unwrap();
        }
        let qr_ = arm.joint_positions();
        let qk = plant.state().q;
        for i in 0..6 {
            max_err = max_err.max((qk[i] - qr_[i]).abs());
        }
        let qref_next = SVector::<f64, 6>::from_fn(|i, _| amp[i] * (1.0 - (w[i] * (t + dt)).cos()));
        max_dev = max_dev.max((qk - qref_next).amax());
    }
    (max_err, max_dev)
}

#[test]
#[ignore = "open: rapier's response to the applied joint couples is ~10-100x too large (see the issue 3 note)"]
fn kvs_plant_agrees_with_rapier_without_gravity() {
    for dt in [1e-3, 2e-4] {
        let (e, dev) = compare(false, dt);
        println!("no gravity, rapier dt {dt:e}: max |q_kvs - q_rapier| over 2 s = {e:.3e} rad (kvs drift from the reference {dev:.1e})");
        if dt < 5e-4 {
            assert!(e < 1e-3, "{e}");
        }
    }
}

#[test]
#[ignore = "open: as above; with gravity the open-loop torque replay is also unstable"]
fn kvs_plant_agrees_with_rapier_with_gravity() {
    let (e, dev) = compare(true, 2e-4);
    println!("gravity, rapier dt 2e-4: max |q_kvs - q_rapier| over 2 s = {e:.3e} rad (kvs drift from the reference {dev:.1e})");
    assert!(e < 1e-3, "{e}");
}
