//! RDC checked against independent algorithms: computed torque equals `M q̈ + C q̇ + G + F` from
//! CRBA and the Coriolis matrix (both feedback variants), the limits and the headroom scaling,
//! and the disturbance observer against the articulated-body forward dynamics.

mod common;

use kvs_core::dsc::Dsc;
use kvs_core::dynamics::{coriolis_matrix, crba, friction, gravity};
use kvs_core::nalgebra::SVector;
use kvs_core::rdc::{Rdc, RdcConfig, RdcLaw};
use kvs_core::Data;

type V6 = SVector<f64, 6>;

use common::arm;

#[test]
fn rdc_is_computed_torque_from_crba_and_the_coriolis_matrix() {
    let (model, _) = arm();
    let mut rng = common::Rng(7);
    let mut data = Data::new(&model);
    let limits = [1e9; 6];
    for _ in 0..20 {
        let q: V6 = rng.svec(1.0);
        let qd: V6 = rng.svec(1.5);
        let refs = Dsc {
            q: q + rng.svec::<6>(0.02),
            qd: qd + rng.svec::<6>(0.1),
            qdd: rng.svec(3.0),
        };
        let m = *crba(&model, &mut data, &q);
        let c = *coriolis_matrix(&model, &mut data, &q, &qd);
        let g = *gravity(&model, &mut data, &q);
        let f = friction(&model, &qd);
        let invdy = m * refs.qdd + c * qd + g + f;
        // Robust term (6) with boundary layer.
        let (gain, width) = (50.0, 0.5);
        let cfg = RdcConfig {
            law: RdcLaw::Robust { gain, width },
            ..RdcConfig::default()
        };
        let mut tau = V6::zeros();
        Rdc::default().compute(
            &model, &mut data, &cfg, 1e-3, &q, &qd, &refs, &limits, &mut tau,
        );
        let sat = (qd - refs.qd).map(|s| (s / width).clamp(-1.0, 1.0));
        let expect = invdy - m * sat * gain;
        assert!(
            (tau - expect).norm() < 1e-8 * expect.norm().max(1.0),
            "{tau} vs {expect}"
        );
        // PID variant (first tick: the integral holds one step of the error).
        let (kp, kd, ki) = (400.0, 40.0, 100.0);
        let cfg = RdcConfig {
            law: RdcLaw::Pid {
                kp,
                kd,
                ki,
                integral_limit: 1.0,
            },
            ..RdcConfig::default()
        };
        Rdc::default().compute(
            &model, &mut data, &cfg, 1e-3, &q, &qd, &refs, &limits, &mut tau,
        );
        let e = refs.q - q;
        let v = (refs.qd - qd) * kd + e * kp + e * (1e-3 * ki);
        let expect = invdy + m * v;
        assert!((tau - expect).norm() < 1e-8 * expect.norm().max(1.0));
        // With the first three joints on a plan (their reference has its own position
        // feedback), the PID adds only its velocity term there.
        let mut rdc = Rdc::default();
        rdc.set_planned_joints(3);
        rdc.compute(
            &model, &mut data, &cfg, 1e-3, &q, &qd, &refs, &limits, &mut tau,
        );
        let mut v_planned = v;
        for j in 0..3 {
            v_planned[j] = (refs.qd[j] - qd[j]) * kd;
        }
        let expect = invdy + m * v_planned;
        assert!((tau - expect).norm() < 1e-8 * expect.norm().max(1.0));
        assert!(rdc.integral.iter().take(3).all(|x| *x == 0.0));
    }
}

#[test]
fn rdc_disturbance_observer_finds_and_cancels_an_unmodelled_torque() {
    // The model's own forward dynamics (ABA, friction included) with a constant torque the
    // model does not know, holding a fixed reference under the robust term: the observer's
    // estimate converges to that torque and the hold error goes to zero; without the observer
    // the robust term leaves an offset.
    use kvs_core::dynamics::aba;
    let (model, q0) = arm();
    let limits = model.link_torque_limits();
    let d = V6::new(20.0, -35.0, 15.0, 2.0, -3.0, 1.0);
    let run = |k: f64| {
        let mut data = Data::new(&model);
        let cfg = RdcConfig {
            disturbance_observer: k,
            ..RdcConfig::default()
        };
        let refs = Dsc {
            q: q0,
            qd: V6::zeros(),
            qdd: V6::zeros(),
        };
        let (mut q, mut qd) = (q0, V6::zeros());
        let mut rdc = Rdc::default();
        let mut tau = V6::zeros();
        let dt = 1e-3;
        for _ in 0..3000 {
            rdc.compute(
                &model, &mut data, &cfg, dt, &q, &qd, &refs, &limits, &mut tau,
            );
            // Semi-implicit Euler on the true dynamics (the model plus d).
            let qdd = *aba(&model, &mut data, &q, &qd, &(tau + d));
            qd += qdd * dt;
            q += qd * dt;
        }
        // A gap in the controller's clock (a stalled host): the estimate holds.
        rdc.set_clock(100.0);
        rdc.compute(
            &model, &mut data, &cfg, dt, &q, &qd, &refs, &limits, &mut tau,
        );
        let before = *rdc.disturbance();
        rdc.set_clock(100.5);
        rdc.compute(
            &model, &mut data, &cfg, dt, &q, &qd, &refs, &limits, &mut tau,
        );
        assert!(
            (rdc.disturbance() - before).amax() < 1e-9,
            "held across the gap"
        );
        (*rdc.disturbance(), (q - q0).amax(), qd.amax())
    };
    let (r, err, vel) = run(20.0);
    assert!((r - d).amax() < 1e-2 * d.amax(), "estimate {r} vs {d}");
    assert!(vel < 1e-3, "still moving: {vel}");
    let (r_off, err_off, _) = run(0.0);
    assert_eq!(r_off, V6::zeros());
    // The robust term holds velocity, not position: it drifts off without the observer.
    assert!(err_off > 10.0 * err, "{err_off} vs {err}");
}

#[test]
fn rdc_clips_to_the_limits_and_reports_it() {
    let (model, q) = arm();
    let mut data = Data::new(&model);
    let limits = model.link_torque_limits();
    let refs = Dsc {
        q,
        qd: V6::zeros(),
        qdd: V6::repeat(500.0),
    };
    let mut tau = V6::zeros();
    let rep = Rdc::default().compute(
        &model,
        &mut data,
        &RdcConfig::default(),
        1e-3,
        &q,
        &V6::zeros(),
        &refs,
        &limits,
        &mut tau,
    );
    assert!(rep.joints_clipped > 0 && rep.peak_ratio > 1.0);
    for i in 0..6 {
        assert!(tau[i].abs() <= limits[i] * (1.0 + 1e-12));
        assert!((rep.requested[i] - rep.clipped[i] - tau[i]).abs() < 1e-9);
        assert!(rep.margin[i] >= -1e-12 && rep.margin[i] <= 1.0);
    }
}

/// Feedback scaled into the headroom, per joint: with room to spare it is `compute` exactly;
/// with a feedback that would exceed the limits, each joint's command is its full command if
/// that fits and otherwise exactly at its limit on the feedback's side (`τ_ff + s_j (τ_full −
/// τ_ff)`, `s_j` the largest that fits): the joints with room keep their whole feedback; a
/// feedforward beyond the limit is never pushed further.
#[test]
fn rdc_feedback_headroom_scales_the_feedback_to_fit() {
    use kvs_core::dynamics::rnea;
    let (model, q) = arm();
    let mut data = Data::new(&model);
    let limits = model.link_torque_limits();
    let qd = V6::new(0.2, -0.1, 0.3, 0.0, 0.1, -0.2);
    let ff = V6::new(0.5, -0.4, 0.8, 1.0, -2.0, 3.0);
    let cfg = RdcConfig {
        feedback_headroom: true,
        ..RdcConfig::default()
    };
    // Small tracking error: nothing to scale.
    let refs = Dsc {
        q,
        qd: qd + V6::repeat(0.01),
        qdd: ff,
    };
    let (mut a, mut b) = (V6::zeros(), V6::zeros());
    Rdc::default().compute(
        &model, &mut data, &cfg, 1e-3, &q, &qd, &refs, &limits, &mut a,
    );
    let rep = Rdc::default().compute_with_feedforward(
        &model, &mut data, &cfg, 1e-3, &q, &qd, &refs, &ff, &limits, &mut b,
    );
    assert_eq!(rep.feedback_scale, 1.0);
    assert!((a - b).norm() < 1e-9 * a.norm().max(1.0));
    // A feedforward near the limits and a large velocity error (the robust term saturates).
    let tau_ff_probe = *rnea(&model, &mut data, &q, &qd, &ff);
    let ff_big = ff * 1.0;
    let refs = Dsc {
        q,
        qd: qd + V6::repeat(5.0),
        qdd: ff_big * 10.0,
    };
    let ff_acc = ff_big * 10.0;
    let tau_ff = *rnea(&model, &mut data, &q, &qd, &ff_acc);
    assert!(
        (0..6).all(|j| tau_ff[j].abs() < limits[j]),
        "{tau_ff} {tau_ff_probe}"
    );
    let mut full = V6::zeros();
    Rdc::default().compute(
        &model,
        &mut data,
        &RdcConfig {
            torque_fraction: 1.0,
            ..cfg
        },
        1e-3,
        &q,
        &qd,
        &refs,
        &[1e9; 6],
        &mut full,
    );
    assert!(
        (0..6).any(|j| full[j].abs() > limits[j]),
        "the test needs an excess: {full}"
    );
    let mut tau = V6::zeros();
    let rep = Rdc::default().compute_with_feedforward(
        &model, &mut data, &cfg, 1e-3, &q, &qd, &refs, &ff_acc, &limits, &mut tau,
    );
    let s = rep.feedback_scale;
    assert!(s > 0.0 && s < 1.0, "{s}");
    assert_eq!(rep.joints_clipped, 0);
    let (mut kept, mut at_limit) = (0, 0);
    for j in 0..6 {
        if full[j].abs() <= limits[j] {
            assert!(
                (tau[j] - full[j]).abs() < 1e-9 * full[j].abs().max(1.0),
                "joint {j}"
            );
            kept += 1;
        } else {
            assert!(
                (tau[j] - limits[j] * full[j].signum()).abs() < 1e-9 * limits[j],
                "joint {j}"
            );
            at_limit += 1;
        }
    }
    assert!(
        kept > 0 && at_limit > 0,
        "the test needs both kinds: {full}"
    );
    // A feedforward beyond a limit: the feedback may not push it further.
    let over = ff_acc * 40.0;
    let refs = Dsc {
        q,
        qd: qd + V6::repeat(5.0),
        qdd: over,
    };
    let tau_over = *rnea(&model, &mut data, &q, &qd, &over);
    let rep = Rdc::default().compute_with_feedforward(
        &model, &mut data, &cfg, 1e-3, &q, &qd, &refs, &over, &limits, &mut tau,
    );
    for j in 0..6 {
        if tau_over[j].abs() > limits[j] {
            assert!(
                rep.requested[j].abs() <= tau_over[j].abs() + 1e-9,
                "joint {j}"
            );
        }
    }
}
