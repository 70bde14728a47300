//! Plant checks against independent facts: energy conservation, RK4's convergence order, the
//! stiff-spring limit of the flexible-joint model, static equilibrium, and the actuator options.

use kvs_core::dynamics::{kinetic_energy, potential_energy};
use kvs_core::nalgebra::SVector;
use kvs_core::presets::{m16ib, planar2};
use kvs_core::{Data, Drive, Model};
use kvs_sim::plant::{Encoder, FlexibleJoints, FrictionTruth, Plant, PlantConfig, PlantState};
use kvs_sim::SimError;

type V6 = SVector<f64, 6>;

const Q0: [f64; 6] = [0.2, 0.3, -0.2, 0.4, -0.6, 0.3];

fn frictionless(cfg: PlantConfig<6>) -> PlantConfig<6> {
    PlantConfig {
        friction: FrictionTruth::None,
        ..cfg
    }
}

fn energy(p: &Plant<6>, flex: Option<&FlexibleJoints<6>>, rotor: &[f64; 6]) -> f64 {
    let m = p.truth_model();
    let mut d = Data::new(m);
    let s = p.state();
    let mut e = kinetic_energy(m, &mut d, &s.q, &s.qd) + potential_energy(m, &mut d, &s.q);
    if let Some(f) = flex {
        for i in 0..6 {
            let dq = s.theta[i] - s.q[i];
            e += 0.5 * rotor[i] * s.thetad[i] * s.thetad[i] + 0.5 * f.stiffness[i] * dq * dq;
        }
    }
    e
}

#[test]
fn zero_torque_conserves_energy_rigid_and_flexible() {
    let model = m16ib();
    let rotor = core::array::from_fn(|i| model.joint(i).drive.armature());
    // Rigid: kinetic (rotor inertia included) + potential.
    let mut p = Plant::new(&model, frictionless(PlantConfig::ideal()), &Q0).unwrap();
    let e0 = energy(&p, None, &rotor);
    for _ in 0..1000 {
        p.step(&V6::zeros(), 1e-3).unwrap();
    }
    let e1 = energy(&p, None, &rotor);
    let swing = p.state().q - V6::from_column_slice(&Q0);
    assert!(
        swing.norm() > 0.5,
        "the arm should fall under gravity: {swing}"
    );
    assert!(
        (e1 - e0).abs() < 1e-6 * e0.abs().max(1.0),
        "rigid: {e0} -> {e1}"
    );
    // Flexible, undamped spring: links + motors + spring + gravity.
    let mut flex = FlexibleJoints::from_frequency(&model, &Q0, 12.0, 0.0);
    flex.damping = [0.0; 6];
    let cfg = PlantConfig {
        flexible: Some(flex),
        substeps: 4,
        ..frictionless(PlantConfig::ideal())
    };
    let mut p = Plant::new(&model, cfg, &Q0).unwrap();
    let e0 = energy(&p, Some(&flex), &rotor);
    for _ in 0..1000 {
        p.step(&V6::zeros(), 1e-3).unwrap();
    }
    let e1 = energy(&p, Some(&flex), &rotor);
    assert!(
        (e1 - e0).abs() < 1e-6 * e0.abs().max(1.0),
        "flexible: {e0} -> {e1}"
    );
    // The spring actually works: motors and links differ.
    let s = p.state();
    assert!((s.theta - s.q).norm() > 1e-4);
}

fn run(cfg: PlantConfig<6>, tau: &V6, ticks: usize) -> PlantState<6> {
    let mut p = Plant::new(&m16ib(), cfg, &Q0).unwrap();
    for _ in 0..ticks {
        p.step(tau, 1e-3).unwrap();
    }
    *p.state()
}

#[test]
fn rk4_converges_at_fourth_order() {
    let model = m16ib();
    let flex = FlexibleJoints::from_frequency(&model, &Q0, 15.0, 0.05);
    let base = PlantConfig {
        flexible: Some(flex),
        ..frictionless(PlantConfig::ideal())
    };
    let tau = V6::from_column_slice(&[50.0, 500.0, 200.0, 10.0, 5.0, 1.0]);
    let at = |sub: usize| {
        run(
            PlantConfig {
                substeps: sub,
                ..base
            },
            &tau,
            300,
        )
    };
    let reference = at(32);
    let err = |s: &PlantState<6>| (s.q - reference.q).norm();
    let (e1, e2, e4) = (err(&at(1)), err(&at(2)), err(&at(4)));
    println!("RK4 error after 0.3 s: 1 substep {e1:.3e}, 2 {e2:.3e}, 4 {e4:.3e} rad");
    assert!(
        e1 / e2 > 10.0 && e2 / e4 > 10.0,
        "order: {e1:e} {e2:e} {e4:e}"
    );
    // The default (one RK4 step per 1 ms) is accurate far below encoder resolution (5e-5 rad).
    assert!(e1 < 1e-6, "1-substep error {e1:e}");
}

#[test]
fn stiff_joints_approach_the_rigid_plant() {
    let model = m16ib();
    let rigid = run(frictionless(PlantConfig::ideal()), &V6::zeros(), 300);
    let mut prev = f64::INFINITY;
    for hz in [20.0, 80.0] {
        let cfg = PlantConfig {
            flexible: Some(FlexibleJoints::from_frequency(&model, &Q0, hz, 0.3)),
            substeps: 16,
            ..frictionless(PlantConfig::ideal())
        };
        let s = run(cfg, &V6::zeros(), 300);
        let d = (s.q - rigid.q).norm();
        println!("{hz} Hz joints: |q_flex - q_rigid| after 0.3 s free fall = {d:.3e} rad");
        assert!(d < prev);
        prev = d;
    }
    assert!(prev < 2e-3, "{prev}");
}

#[test]
fn flexible_plant_starts_in_equilibrium_under_gravity_hold() {
    let model = m16ib();
    // Paper plant without its inertia error and delay (a delayed first command would be zero).
    let cfg = PlantConfig {
        inertia_scale: [1.0; 6],
        actuation_delay: false,
        ..PlantConfig::paper(&model, &Q0)
    };
    let mut p = Plant::new(&model, cfg, &Q0).unwrap();
    let mut d = Data::new(&model);
    for _ in 0..500 {
        // Exact gravity of the links at the true q: the plant must not move.
        let g = *kvs_core::dynamics::gravity(&model, &mut d, &p.state().q);
        p.step(&g, 1e-3).unwrap();
    }
    let dq = p.state().q - V6::from_column_slice(&Q0);
    assert!(dq.norm() < 1e-6, "drift {dq}");
}

#[test]
fn saturation_delay_and_encoder() {
    let model = m16ib();
    let lim = model.link_torque_limits();
    let cfg = PlantConfig {
        saturate: true,
        actuation_delay: true,
        encoder: Encoder {
            counts_per_rev: Some(4096),
            ..Encoder::default()
        },
        ..PlantConfig::ideal()
    };
    let mut p = Plant::new(&model, cfg, &Q0).unwrap();
    let big = V6::from_fn(|i, _| 10.0 * lim[i]);
    p.step(&big, 1e-3).unwrap();
    assert_eq!(*p.applied_torque(), V6::zeros(), "delayed by one tick");
    p.step(&V6::zeros(), 1e-3).unwrap();
    for i in 0..6 {
        assert!(
            (p.applied_torque()[i] - lim[i]).abs() < 1e-12,
            "saturated at the limit"
        );
    }
    let m = p.measure(1e-3);
    let res = core::f64::consts::TAU / 4096.0;
    for i in 0..6 {
        let counts = m.q_motor[i] / res;
        assert!((counts - counts.round()).abs() < 1e-6);
        assert!(
            (m.q[i] - p.state().q[i]).abs() <= 0.5 * res / model.joint(i).drive.gear_ratio + 1e-12
        );
    }
}

#[test]
fn bad_input_is_reported_and_loses_nothing() {
    let model = m16ib();
    let mut p = Plant::new(&model, PlantConfig::ideal(), &Q0).unwrap();
    let mut nan = V6::zeros();
    nan[2] = f64::NAN;
    assert!(matches!(
        p.step(&nan, 1e-3),
        Err(SimError::NonFinite { .. })
    ));
    assert!(p.state().q.iter().all(|x| x.is_finite()));
    // Flexible joints need motor inertia.
    let dd: Model<2> = planar2()
        .with_drive(
            1,
            Drive {
                rotor_inertia: 0.0,
                ..planar2().joint(1).drive
            },
        )
        .unwrap();
    let cfg = PlantConfig {
        flexible: Some(FlexibleJoints {
            stiffness: [100.0; 2],
            damping: [1.0; 2],
        }),
        ..PlantConfig::ideal()
    };
    assert!(matches!(
        Plant::new(&dd, cfg, &[0.0; 2]),
        Err(SimError::Config {
            field: "flexible",
            index: Some(1),
            ..
        })
    ));
    let bad = PlantConfig {
        substeps: 0,
        ..PlantConfig::<6>::ideal()
    };
    assert!(Plant::new(&model, bad, &Q0).is_err());
    assert!(Plant::new(&model, PlantConfig::ideal(), &[f64::INFINITY; 6]).is_err());
}
