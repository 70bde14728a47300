//! The tick's output contract: every field of `Output` is written on every tick whatever the
//! mode (what is logged does not depend on the caller's buffer), and a vision measurement is
//! never lost — fused, rejected with a reason, or kept for the next tick with good joint data.

mod support;

use kvs_core::prelude::*;
use kvs_core::vsdc::{Event, Status};
use support::{run, seen, setup, DT, V6};

/// Regression: a measurement arriving on a tick whose joint data was stale never reached VSDC
/// and was counted neither fused nor rejected.
#[test]
fn vision_on_a_stale_joint_tick_is_kept_for_the_next_good_tick() {
    let (mut ctl, model, mut q, tgt) = setup();
    let mut out = Output::default();
    let mut history = Vec::new();
    run(
        &mut ctl,
        &model,
        &mut q,
        &mut history,
        &tgt,
        0,
        700,
        &mut out,
    );
    let est = out.estimate.unwrap();
    assert_eq!(est.status, Status::Tracking);
    let fused = est.counters.fused;
    let rejected: u64 = est.counters.rejected.iter().sum();

    // Tick 700: the joint sample is 10 ms old (stale), and a measurement arrives.
    let k = 700;
    let t = k as f64 * DT;
    history.push(q);
    let stale = Input {
        t,
        q,
        qd: V6::zeros(),
        joint_stamp: t - 0.010,
        vision: seen(&model, &history[k - 33], &tgt, k).into(),
    };
    ctl.update(&stale, &mut out);
    assert_eq!(out.telemetry.mode, Mode::SafeStop);
    assert_eq!(out.telemetry.vision_event, Event::Deferred);
    let e = out.estimate.unwrap();
    assert_eq!(e.counters.fused, fused);
    assert_eq!(e.t, t, "the estimate is advanced to the tick's time");

    // Tick 701: good joint data, no new measurement: the kept one is fused now.
    let t = 0.701;
    history.push(q);
    let good = Input {
        t,
        q,
        qd: V6::zeros(),
        joint_stamp: t,
        vision: Vision::NONE,
    };
    ctl.update(&good, &mut out);
    let e = out.estimate.unwrap();
    assert_eq!(
        e.counters.fused,
        fused + 1,
        "{:?}",
        out.telemetry.vision_event
    );
    assert_eq!(out.telemetry.vision_event, Event::Fused);
    assert_eq!(e.counters.rejected.iter().sum::<u64>(), rejected);

    // Two stale ticks with a measurement each: both are kept, and on the next good tick they
    // and that tick's own measurement are all taken.
    for (k, seq) in [(702usize, 10_001u64), (703, 10_002)] {
        let t = k as f64 * DT;
        history.push(q);
        let mut v = seen(&model, &history[k - 33], &tgt, k);
        v.seq = seq;
        let inp = Input {
            t,
            q,
            qd: V6::zeros(),
            joint_stamp: t - 0.010,
            vision: v.into(),
        };
        ctl.update(&inp, &mut out);
        assert_eq!(out.telemetry.vision_event, Event::Deferred);
    }
    assert_eq!(out.telemetry.vision_superseded, 0);
    let k = 704;
    let t = k as f64 * DT;
    history.push(q);
    let mut v = seen(&model, &history[k - 33], &tgt, k);
    v.seq = 10_003;
    let inp = Input {
        t,
        q,
        qd: V6::zeros(),
        joint_stamp: t,
        vision: v.into(),
    };
    ctl.update(&inp, &mut out);
    let e = out.estimate.unwrap();
    let processed = e.counters.fused + e.counters.rejected.iter().sum::<u64>();
    assert_eq!(
        processed,
        fused + 1 + rejected + 3,
        "the kept measurements and the tick's own reach the estimator"
    );
}

/// A second camera triggered with the first (source 1): its own view of the same instant, a
/// tenth of a millimetre off (an exact copy would be refused as a duplicate).
fn second_camera(a: &CameraObservation) -> CameraObservation {
    CameraObservation {
        source: 1,
        position: a.position + kvs_core::nalgebra::Vector3::new(1e-4, -1e-4, 1e-4),
        ..*a
    }
}

/// Two hardware-synchronised cameras: one tick carries both frames (equal capture times, two
/// sources), and both are fused every vision period; more than `MAX_VISION` kept over bad
/// ticks drop the oldest, counted.
#[test]
fn one_tick_carries_several_cameras_and_each_frame_is_fused() {
    let (mut ctl, model, mut q, tgt) = setup();
    let mut out = Output::default();
    let mut history = Vec::new();
    run(
        &mut ctl,
        &model,
        &mut q,
        &mut history,
        &tgt,
        0,
        700,
        &mut out,
    );
    let fused = out.estimate.unwrap().counters.fused;
    let mut periods = 0;
    for k in 700..1700 {
        let t = k as f64 * DT;
        history.push(q);
        let mut vision = Vision::NONE;
        if k % 33 == 0 {
            let a = seen(&model, &history[k - 33], &tgt, k);
            vision.push(a);
            vision.push(second_camera(&a));
            periods += 1;
        }
        let inp = Input {
            t,
            q,
            qd: out.qd_d,
            joint_stamp: t,
            vision,
        };
        ctl.update(&inp, &mut out);
        q += out.qd_d * DT;
    }
    let c = out.estimate.unwrap().counters;
    assert_eq!(c.fused, fused + 2 * periods, "{c:?}");
    assert_eq!(c.rejected[2], 0, "no duplicate: {c:?}");

    // Three stale ticks with two frames each: four are kept, two dropped and counted.
    for k in 1700..1703usize {
        let t = k as f64 * DT;
        history.push(q);
        let mut vision = Vision::NONE;
        let a = seen(&model, &history[k - 33], &tgt, k);
        vision.push(a);
        vision.push(second_camera(&a));
        let inp = Input {
            t,
            q,
            qd: V6::zeros(),
            joint_stamp: t - 0.010,
            vision,
        };
        ctl.update(&inp, &mut out);
    }
    assert_eq!(out.telemetry.vision_superseded, 2);
}

/// Regression: a SafeStop tick left `Output` fields from the previous tick, so a fresh buffer
/// reported the estimator `Uninitialized` while it was tracking.
#[test]
fn every_output_field_is_written_whatever_the_buffer() {
    // The controller is 280 kB with the `qp` feature; this test holds it and two clones, and
    // an unoptimised build's tick keeps its temporaries too: more than libtest's 2 MiB thread
    // stack. (A real controller lives boxed or in a static, as its docs say.)
    std::thread::Builder::new()
        .stack_size(16 << 20)
        .spawn(every_output_field_is_written)
        .unwrap()
        .join()
        .unwrap();
}

fn every_output_field_is_written() {
    let (mut ctl, model, mut q, tgt) = setup();
    let mut used = Output::default();
    let mut history = Vec::new();
    run(
        &mut ctl,
        &model,
        &mut q,
        &mut history,
        &tgt,
        0,
        700,
        &mut used,
    );
    assert_eq!(used.estimate.unwrap().status, Status::Tracking);
    let inputs = [
        // A good tick, a stale one, a NaN one, and a good (latched) one again.
        (0.700, 0.700, q),
        (0.701, 0.691, q),
        (0.702, 0.702, V6::repeat(f64::NAN)),
        (0.703, 0.703, q),
    ];
    for (t, stamp, qk) in inputs {
        let inp = Input {
            t,
            q: qk,
            qd: V6::zeros(),
            joint_stamp: stamp,
            vision: Vision::NONE,
        };
        let mut twin = ctl.clone();
        let mut fresh = Output::default();
        twin.update(&inp, &mut fresh);
        ctl.update(&inp, &mut used);
        assert_eq!(
            fresh, used,
            "tick at {t}: the output depends on the caller's buffer"
        );
        assert_eq!(fresh.telemetry.ticks, used.telemetry.ticks);
        assert_ne!(fresh.telemetry.estimator, Status::Uninitialized);
        assert!(fresh.tau.iter().all(|x| x.is_finite()));
    }
    assert_eq!(used.telemetry.mode, Mode::SafeStop);
}
