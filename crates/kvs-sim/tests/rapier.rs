//! Cross-check of the kvs-sim plant against rapier3d (reduced-coordinate multibody from the same
//! URDF by rapier3d-urdf, `f32`): rigid joints, no friction, no rotor inertia, 2 s.
//!
//! - Without gravity, the same torque sequence (RNEA of a smooth six-joint reference) on both:
//!   1.9e-4 rad apart after 2 s at rapier's 0.2 ms step (1.1e-3 rad at 1 ms).
//! - With gravity the open-loop replay is unstable (the arm starts upright): both engines fall
//!   over, together, within 2 s (kvs is 0.39 rad off the reference after 1 s, 34 rad after 2 s).
//!   Over the first second they stay within 5.7e-4 rad of each other.
//! - With the drives (reflected rotor inertia as rapier's armature, viscous friction as its
//!   per-DoF damping), the same torques, no gravity: 2.8e-5 rad after 2 s, while both engines
//!   move 1.6 rad away from the drive-less reference those torques were made for.
//! - With gravity and the same feedback law on each engine's own state (RNEA feedforward plus an
//!   inertia-weighted PD at 20 rad/s), the 2 s trajectories agree to 3.6e-5 rad, a tenth of
//!   kvs's own tracking error (3.2e-4 rad): a weaker check, since the feedback pulls both
//!   engines onto the reference, but one that covers gravity over the whole 2 s.
//!
//! Until these passed, rapier's joints moved 33× too far: `reset_forces` leaves user torques in
//! place, so the applied couples piled up step after step (the response grew as t³); after that
//! fix, the wrist still disagreed by 20–40 %, from the loader's inertia frames for tensors with
//! a repeated eigenvalue and from rapier's default multibody damping (see `kvs_sim::rapier`).

use kvs_core::dynamics::{crba, rnea_rigid};
use kvs_core::nalgebra::SVector;
use kvs_core::urdf::{model_from_urdf_str, UrdfOptions};
use kvs_core::{Data, Drive, Model};
use kvs_sim::plant::{FrictionTruth, Plant, PlantConfig};
use kvs_sim::rapier::RapierArm;

const URDF: &str = include_str!("../../kvs-core/models/m16ib.urdf");

/// The URDF model without what rapier3d-urdf ignores (rotor inertia, friction) or, with
/// `drives`, with the rotor inertia and viscous friction (Coulomb still off) that
/// [`RapierArm::set_drives`] gives rapier.
fn kvs_model_with(gravity: bool, drives: bool) -> Model<6> {
    let (mut m, _) = model_from_urdf_str::<6>(
        URDF,
        &UrdfOptions {
            tool_frame: Some("tool0"),
            ..UrdfOptions::default()
        },
    )
    .unwrap();
    for i in 0..6 {
        let d = m.joint(i).drive;
        m = m
            .with_drive(
                i,
                Drive {
                    rotor_inertia: if drives { d.rotor_inertia } else { 0.0 },
                    viscous: if drives { d.viscous } else { 0.0 },
                    coulomb: 0.0,
                    ..d
                },
            )
            .unwrap();
    }
    if !gravity {
        m = m.with_gravity(SVector::<f64, 3>::zeros()).unwrap();
    }
    m
}

/// Max |q_kvs − q_rapier| and kvs's largest deviation from the reference over `ticks` ms of a
/// smooth six-joint reference. `feedback: None` drives both engines with the same torques, the
/// reference's RNEA; `Some((kp, kd))` gives each engine the same law on its own state,
/// `τ = RNEA(q_r, q̇_r, q̈_r) + M(q_r) (kp (q_r − q) + kd (q̇_r − q̇))`.
fn compare(
    gravity: bool,
    drives: bool,
    rapier_dt: f64,
    ticks: usize,
    feedback: Option<(f64, f64)>,
) -> (f64, f64) {
    let model = kvs_model_with(gravity, drives);
    let g = *model.gravity();
    let cfg = PlantConfig {
        friction: if drives {
            FrictionTruth::AsModel
        } else {
            FrictionTruth::None
        },
        substeps: 4,
        ..PlantConfig::ideal()
    };
    let mut plant = Plant::new(&model, cfg, &[0.0; 6]).unwrap();
    let mut arm = RapierArm::from_urdf_str(URDF, [g.x, g.y, g.z], rapier_dt).unwrap();
    assert_eq!(arm.dof(), 6);
    if drives {
        let viscous: Vec<f64> = (0..6).map(|i| model.joint(i).drive.viscous).collect();
        arm.set_drives(model.armature(), &viscous).unwrap();
    }
    let mut d = Data::new(&model);
    let amp = [0.4, 0.3, 0.3, 0.6, 0.5, 0.8];
    let w = [2.0, 2.5, 3.0, 3.5, 4.0, 4.5];
    let dt = 1e-3;
    let sub = (dt / rapier_dt).round() as usize;
    let (mut max_err, mut max_dev) = (0.0f64, 0.0f64);
    for k in 0..ticks {
        let t = k as f64 * dt;
        let qr = SVector::<f64, 6>::from_fn(|i, _| amp[i] * (1.0 - (w[i] * t).cos()));
        let qdr = SVector::<f64, 6>::from_fn(|i, _| amp[i] * w[i] * (w[i] * t).sin());
        let qddr = SVector::<f64, 6>::from_fn(|i, _| amp[i] * w[i] * w[i] * (w[i] * t).cos());
        let ff = *rnea_rigid(&model, &mut d, &qr, &qdr, &qddr);
        let m = *crba(&model, &mut d, &qr);
        let law = |q: &SVector<f64, 6>, qd: &SVector<f64, 6>| match feedback {
            None => ff,
            Some((kp, kd)) => ff + m * ((qr - q) * kp + (qdr - qd) * kd),
        };
        let s = plant.state();
        let tau_k = law(&s.q, &s.qd);
        let qa = SVector::<f64, 6>::from_iterator(arm.joint_positions());
        let va = SVector::<f64, 6>::from_iterator(arm.joint_velocities());
        let tau_r: Vec<f64> = law(&qa, &va).iter().copied().collect();
        plant.step(&tau_k, dt).unwrap();
        for _ in 0..sub {
            arm.step(&tau_r).unwrap();
        }
        let qa = arm.joint_positions();
        let qk = plant.state().q;
        for i in 0..6 {
            max_err = max_err.max((qk[i] - qa[i]).abs());
        }
        let qref_next = SVector::<f64, 6>::from_fn(|i, _| amp[i] * (1.0 - (w[i] * (t + dt)).cos()));
        max_dev = max_dev.max((qk - qref_next).amax());
    }
    (max_err, max_dev)
}

#[test]
fn kvs_plant_agrees_with_rapier_without_gravity() {
    for dt in [1e-3, 2e-4] {
        let (e, dev) = compare(false, false, dt, 2000, None);
        println!("no gravity, rapier dt {dt:e}: max |q_kvs - q_rapier| over 2 s = {e:.3e} rad (kvs drift from the reference {dev:.1e})");
        if dt < 5e-4 {
            assert!(e < 1e-3, "{e}");
        } else {
            assert!(e < 3e-3, "{e}");
        }
    }
}

#[test]
fn kvs_plant_agrees_with_rapier_with_gravity() {
    // The same torque sequence: over the first second, before the open-loop replay falls over.
    let (e, dev) = compare(true, false, 2e-4, 1000, None);
    println!("gravity, same torques, 1 s: max |q_kvs - q_rapier| = {e:.3e} rad (kvs drift from the reference {dev:.1e})");
    assert!(e < 1e-3, "{e}");
    assert!(dev > 0.1, "the replay is open loop: {dev}");
    // The same feedback law on each engine's own state, 2 s.
    let (e, dev) = compare(true, false, 2e-4, 2000, Some((400.0, 40.0)));
    println!("gravity, same law, 2 s: max |q_kvs - q_rapier| = {e:.3e} rad (kvs tracking error {dev:.1e})");
    assert!(e < 1e-3, "{e}");
}

/// With the drives: the reflected rotor inertia (rapier's armature) and viscous friction (its
/// per-DoF damping) on both engines, the same torques, no gravity.
#[test]
fn kvs_plant_agrees_with_rapier_with_rotor_inertia_and_viscous_friction() {
    let (e, dev) = compare(false, true, 2e-4, 2000, None);
    println!("drives, no gravity, 2 s: max |q_kvs - q_rapier| = {e:.3e} rad (kvs drift from the reference {dev:.1e})");
    assert!(e < 1e-3, "{e}");
    // The drives shape the motion both engines reproduce: the torques are the drive-less
    // reference's, and the rotor inertia and friction take the arm far off it.
    assert!(dev > 0.1, "{dev}");
}
