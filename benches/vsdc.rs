//! Per-call cost of VSDC on the swinging-target configuration: the per-tick prediction, a
//! measurement update (rewind to the capture time 33 ms back, fuse, re-propagate to now), the
//! eye-in-hand step with a measurement (joint-history interpolation + FK + update), and the
//! 34-sample blind-reckoning prediction over one vision period. Each is compared with the 1 ms
//! tick budget (target: far below 1 %, i.e. ≪ 10 µs).
//!
//! ```text
//! cargo bench --bench vsdc
//! ```

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use kvs::core::nalgebra::{Matrix3, SVector, Vector3};
use kvs::core::presets::m16ib;
use kvs::core::vsdc::{
    BaseObservation, CameraMount, CameraObservation, MotionModel, TargetEstimator, TargetSample,
    Vsdc, VsdcConfig,
};
use kvs::core::{Data, FrameId, Transform};

/// An estimator that has tracked a swinging point for 3 s (so its state is realistic).
fn warmed(model: MotionModel) -> (TargetEstimator, f64, u64) {
    warmed_for(model, 3000)
}

/// An estimator after `ticks` ms of a swinging point.
fn warmed_for(model: MotionModel, ticks: usize) -> (TargetEstimator, f64, u64) {
    let mut est = TargetEstimator::new(VsdcConfig {
        model,
        ..VsdcConfig::oscillator()
    })
    .unwrap();
    let mut seq = 0;
    let mut t = 0.0;
    for k in 0..ticks {
        t = k as f64 * 1e-3;
        est.predict(t);
        if k % 33 == 0 && k >= 33 {
            let tc = t - 0.033;
            est.update(&obs(seq, tc));
            seq += 1;
        }
    }
    (est, t, seq)
}

fn obs(seq: u64, tc: f64) -> BaseObservation {
    BaseObservation {
        source: 0,
        seq,
        capture_time: tc,
        position: Vector3::new(1.2, 0.3 * (3.1 * tc).sin(), 1.3 + 0.02 * (6.2 * tc).cos()),
        position_cov: Matrix3::from_diagonal_element(1e-6),
        rotation: Some(kvs::core::imaging::rotation_exp(&Vector3::new(
            0.3 * (3.1 * tc).sin(),
            0.0,
            0.05 * tc,
        ))),
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("vsdc");
    for (name, model) in [
        ("pendulum", MotionModel::HANGING_PENDULUM),
        ("oscillator", MotionModel::SWING_OSCILLATOR),
        (
            "singer",
            MotionModel::Singer {
                accel_std: 3.0,
                tau: 0.3,
            },
        ),
        ("cv", MotionModel::ConstantVelocity { accel_psd: 2.0 }),
    ] {
        let (est, t, seq) = warmed(model);
        g.bench_function(format!("{name}/predict_1ms"), |b| {
            b.iter_batched_ref(
                || est,
                |e| e.predict(black_box(t + 1e-3)),
                BatchSize::SmallInput,
            )
        });
        // A measurement 33 ms late, fused 1 ms after the estimator's state.
        let update = |b: &mut criterion::Bencher<'_>, est: TargetEstimator, t: f64, seq: u64| {
            b.iter_batched_ref(
                || {
                    let mut e = est;
                    e.predict(t + 1e-3);
                    e
                },
                |e| e.update(black_box(&obs(seq, t + 1e-3 - 0.033))),
                BatchSize::SmallInput,
            )
        };
        g.bench_function(format!("{name}/update_33ms_late"), |b| {
            update(b, est, t, seq)
        });
        if name == "pendulum" {
            // While it acquires: the bank's hypotheses all fuse the measurement.
            let (est, t, seq) = warmed_for(model, 300);
            let n = est.estimate().hypotheses;
            assert!(n >= 2, "the bank is open at 0.3 s ({n} hypotheses)");
            g.bench_function(
                format!("{name}/update_33ms_late_acquiring_{n}_hypotheses"),
                |b| update(b, est, t, seq),
            );
        }
        let mut plan = [TargetSample::default(); 34];
        g.bench_function(format!("{name}/predict_trajectory_34"), |b| {
            b.iter(|| est.predict_trajectory(black_box(1e-3), &mut plan))
        });
    }
    // Eye-in-hand step with a measurement: history lookup + FK at the capture time + update.
    let model = m16ib();
    let mut data = Data::new(&model);
    let mut vsdc: Vsdc<6> = Vsdc::new(
        VsdcConfig::oscillator(),
        CameraMount::EyeInHand {
            frame: FrameId::Tool,
            mount: Transform::IDENTITY,
        },
    )
    .unwrap();
    let q = |t: f64| SVector::<f64, 6>::from_fn(|i, _| 0.1 * (i as f64 + 1.0) * t.sin());
    let mut t = 0.0;
    for k in 0..3000 {
        t = k as f64 * 1e-3;
        let o = (k % 33 == 0 && k >= 33).then(|| CameraObservation {
            source: 0,
            seq: k,
            capture_time: t - 0.033,
            position: Vector3::new(0.0, 0.01, 0.6),
            rotation: Some(Matrix3::identity()),
            position_cov: None,
        });
        vsdc.step(&model, &mut data, t, &q(t), o.as_ref());
    }
    let o = CameraObservation {
        source: 0,
        seq: 10_000,
        capture_time: t + 1e-3 - 0.033,
        position: Vector3::new(0.0, 0.01, 0.6),
        rotation: Some(Matrix3::identity()),
        position_cov: None,
    };
    let qn = q(t + 1e-3);
    g.bench_function("eye_in_hand/step_without_measurement", |b| {
        b.iter_batched_ref(
            || vsdc,
            |v| v.step(&model, &mut data, t + 1e-3, &qn, None),
            BatchSize::SmallInput,
        )
    });
    let mut data2 = Data::new(&model);
    g.bench_function("eye_in_hand/step_with_measurement", |b| {
        b.iter_batched_ref(
            || vsdc,
            |v| v.step(&model, &mut data2, t + 1e-3, &qn, Some(&o)),
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
