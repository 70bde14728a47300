//! kvs-core RNEA/CRBA/ABA timed with the same batch timer as `benches/pinocchio/rnea_bench.cpp`
//! (2000 calls per batch, 500 batches; median, p99 and worst batch), for a side-by-side ratio.
//! Run through `scripts/bench_pinocchio.sh`, or `cargo run --release --example batch_timing`.

use std::hint::black_box;
use std::time::Instant;

use kvs::core::dynamics::{aba, crba, rnea};
use kvs::core::nalgebra::SVector;
use kvs::core::presets::m16ib;
use kvs::core::Data;

fn time_it(name: &str, mut f: impl FnMut()) {
    let (batch, batches) = (2000, 500);
    let mut per_call: Vec<f64> = (0..batches)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..batch {
                f();
            }
            t0.elapsed().as_nanos() as f64 / batch as f64
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    println!(
        "kvs       {name:<6} median {:8.1} ns  p99 {:8.1} ns  worst batch {:8.1} ns",
        per_call[batches / 2],
        per_call[batches * 99 / 100],
        per_call[batches - 1]
    );
}

fn main() {
    let model = m16ib();
    let mut d = Data::new(&model);
    let q = SVector::<f64, 6>::from_column_slice(&[0.1, 0.3, -0.2, 0.4, 0.5, -0.6]);
    let qd = SVector::<f64, 6>::from_column_slice(&[0.3, -0.2, 0.5, 1.0, -0.7, 0.4]);
    let qdd = SVector::<f64, 6>::from_column_slice(&[-0.7, 0.2, 1.1, -2.0, 0.5, 0.9]);
    time_it("rnea", || {
        black_box(rnea(
            &model,
            &mut d,
            black_box(&q),
            black_box(&qd),
            black_box(&qdd),
        ));
    });
    time_it("crba", || {
        black_box(crba(&model, &mut d, black_box(&q)));
    });
    let tau = *rnea(&model, &mut d, &q, &qd, &qdd);
    time_it("aba", || {
        black_box(aba(
            &model,
            &mut d,
            black_box(&q),
            black_box(&qd),
            black_box(&tau),
        ));
    });
}
