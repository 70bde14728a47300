//! The scenario stepped tick by tick ([`Episode`]) and the reference servo (DSC + RDC) of the
//! Python environment's reference actions.

use kvs_sim::{
    ControlOutput, Episode, JointReference, PlantConfig, ReferenceServo, RunOutcome, Scenario,
};

fn planar_ideal(duration: f64) -> Scenario<2> {
    let mut sc = Scenario::planar2_conveyor().unwrap();
    sc.plant = PlantConfig::ideal();
    sc.duration = duration;
    sc
}

#[test]
fn an_episode_has_the_scenarios_ticks_and_refuses_a_command_after_its_end() {
    let sc = planar_ideal(0.05);
    let mut ep = Episode::new(&sc).unwrap();
    assert_eq!(ep.len(), sc.ticks());
    let first = ep.tick().unwrap();
    // Reading again before applying gives the same measurement (the encoders are read once).
    assert_eq!(ep.tick().unwrap(), first);
    let out = ControlOutput::<2>::default();
    let mut n = 0;
    while ep.tick().is_some() {
        ep.apply(&out).unwrap();
        n += 1;
    }
    assert_eq!(n, sc.ticks());
    assert!(ep.finished());
    assert!(ep.apply(&out).is_err());
    let log = ep.into_log("zero torque");
    assert_eq!(log.records.len(), sc.ticks());
    assert_eq!(log.outcome, RunOutcome::Completed);
    // Time advances by dt per tick.
    assert!((log.records[10].t - 10.0 * sc.dt).abs() < 1e-15);
}

#[test]
fn a_non_finite_torque_is_not_applied_and_marks_the_outcome() {
    let sc = planar_ideal(0.01);
    let mut ep = Episode::new(&sc).unwrap();
    let mut out = ControlOutput::<2>::default();
    out.tau[0] = f64::NAN;
    ep.tick().unwrap();
    ep.apply(&out).unwrap();
    assert!(matches!(ep.outcome(), RunOutcome::BadCommand { .. }));
    assert!(ep.plant().state().q.iter().all(|x| x.is_finite()));
}

#[test]
fn the_reference_servo_holds_a_position_set_point_and_follows_a_velocity() {
    // RDC's friction compensation is `f_c sign(q̇)`; the plant's Coulomb friction is smooth
    // (`f_c tanh(q̇/v_s)`), so at rest the compensation injects ±f_c on every sign change of the
    // velocity and a held set point hunts (±2e-2 rad on the wrist, measured). Holding still is
    // not what the paper's cascade does (it tracks a moving target); a set-point user turns the
    // compensation off and lets the PID's integral take the friction.
    let mut cfg = kvs_sim::paper::fig6_config();
    cfg.rdc.friction = false;
    let mut sc = Scenario::m16ib_swinging().unwrap();
    sc.plant = PlantConfig::ideal();
    sc.duration = 2.0;
    // Position: a set point 0.1 rad from the start on every joint: the reference reaches it
    // exactly, the joints within 1e-2 rad after 2 s (the wrist still settles against its
    // friction: 6.5e-3 rad at worst, measured), the arm joints within 1e-3.
    let mut ep = Episode::new(&sc).unwrap();
    let mut servo = ReferenceServo::new(&sc.model, &cfg).unwrap();
    let goal: [f64; 6] = core::array::from_fn(|j| sc.q0[j] + if j % 2 == 0 { 0.1 } else { -0.1 });
    let mut out = ControlOutput::<6>::default();
    while let Some(tick) = ep.tick() {
        servo
            .step(&tick, JointReference::Position(&goal), &mut out)
            .unwrap();
        ep.apply(&out).unwrap();
    }
    let q = ep.plant().state().q;
    for j in 0..6 {
        let tol = if j < 3 { 1e-3 } else { 1e-2 };
        assert!(
            (q[j] - goal[j]).abs() < tol,
            "joint {j}: {} vs {}",
            q[j],
            goal[j]
        );
        assert!((out.q_ref[j] - goal[j]).abs() < 1e-9);
    }
    // Velocity: 0.2 rad/s on J1 for 1 s moves it 0.2 rad (less the DSC's 15 ms lag).
    sc.duration = 1.0;
    let mut ep = Episode::new(&sc).unwrap();
    let mut servo = ReferenceServo::new(&sc.model, &cfg).unwrap();
    let v = [0.2, 0.0, 0.0, 0.0, 0.0, 0.0];
    while let Some(tick) = ep.tick() {
        servo
            .step(&tick, JointReference::Velocity(&v), &mut out)
            .unwrap();
        ep.apply(&out).unwrap();
    }
    let q = ep.plant().state().q;
    let moved = q[0] - sc.q0[0];
    assert!((moved - 0.2).abs() < 0.01, "moved {moved} rad");
    for j in 1..6 {
        assert!(
            (q[j] - sc.q0[j]).abs() < 2e-3,
            "joint {j} moved {}",
            q[j] - sc.q0[j]
        );
    }
}

#[test]
fn the_reference_servo_rejects_a_reference_of_the_wrong_length_or_not_finite() {
    let cfg = kvs_sim::paper::fig6_config();
    let sc = planar_ideal(0.01);
    let mut ep = Episode::new(&sc).unwrap();
    let mut servo = ReferenceServo::new(&sc.model, &cfg).unwrap();
    let tick = ep.tick().unwrap();
    let mut out = ControlOutput::<2>::default();
    assert!(servo
        .step(&tick, JointReference::Velocity(&[0.1]), &mut out)
        .is_err());
    assert!(servo
        .step(&tick, JointReference::Position(&[f64::NAN, 0.0]), &mut out)
        .is_err());
}
