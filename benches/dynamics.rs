//! Per-call cost of the kvs-core algorithms on the 6-DOF M-16iB preset.
//!
//! `cargo bench --bench dynamics` prints criterion's estimates; compare RNEA with Pinocchio's C++
//! RNEA on the same machine with `scripts/bench_pinocchio.sh` (see the README).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use kvs::core::dynamics::{aba, coriolis_matrix, crba, gravity, rnea};
use kvs::core::kinematics::{forward_kinematics, jacobian, jacobian_dot_times_qdot};
use kvs::core::nalgebra::SVector;
use kvs::core::presets::m16ib;
use kvs::core::wrist::ArmWrist;
use kvs::core::{Data, FrameId, Model};

fn bench(c: &mut Criterion) {
    let model = m16ib();
    let aw = ArmWrist::new(&model).unwrap();
    let mut d = Data::new(&model);
    let q = SVector::<f64, 6>::from_column_slice(&[0.1, 0.3, -0.2, 0.4, 0.5, -0.6]);
    let qd = SVector::<f64, 6>::from_column_slice(&[0.3, -0.2, 0.5, 1.0, -0.7, 0.4]);
    let qdd = SVector::<f64, 6>::from_column_slice(&[-0.7, 0.2, 1.1, -2.0, 0.5, 0.9]);
    println!(
        "size_of: Model<6> = {} B, Data<6> = {} B, ArmWrist = {} B",
        std::mem::size_of::<Model<6>>(),
        std::mem::size_of::<Data<6>>(),
        std::mem::size_of::<ArmWrist>()
    );
    let mut g = c.benchmark_group("m16ib");
    g.bench_function("forward_kinematics", |b| {
        b.iter(|| forward_kinematics(&model, &mut d, black_box(&q)))
    });
    forward_kinematics(&model, &mut d, &q);
    g.bench_function("jacobian_tool", |b| {
        b.iter(|| jacobian(&model, black_box(&d), FrameId::Tool))
    });
    g.bench_function("jacobian_dot_qdot", |b| {
        b.iter(|| {
            jacobian_dot_times_qdot(&model, &mut d, black_box(&q), black_box(&qd), FrameId::Tool)
        })
    });
    g.bench_function("rnea", |b| {
        b.iter(|| {
            *rnea(
                &model,
                &mut d,
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
            )
        })
    });
    g.bench_function("gravity", |b| {
        b.iter(|| *gravity(&model, &mut d, black_box(&q)))
    });
    g.bench_function("crba", |b| b.iter(|| *crba(&model, &mut d, black_box(&q))));
    g.bench_function("coriolis_matrix", |b| {
        b.iter(|| *coriolis_matrix(&model, &mut d, black_box(&q), black_box(&qd)))
    });
    let tau = *rnea(&model, &mut d, &q, &qd, &qdd);
    g.bench_function("aba", |b| {
        b.iter(|| {
            *aba(
                &model,
                &mut d,
                black_box(&q),
                black_box(&qd),
                black_box(&tau),
            )
        })
    });
    g.bench_function("wrist_jacobian", |b| {
        b.iter(|| aw.wrist_jacobian(&model, black_box(&[0.1, 0.3, -0.2])))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
