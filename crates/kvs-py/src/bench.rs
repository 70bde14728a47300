//! Rust-side timings for the binding-overhead benchmark (`benches/python/overhead.py`): the
//! same work timed inside the extension, so Python and Rust numbers come from one process and
//! one build.

use std::hint::black_box;
use std::time::Instant;

use kvs_core::dynamics::rnea;
use kvs_core::nalgebra::SVector;
use kvs_core::{presets, Data};
use pyo3::prelude::*;

use crate::errors::value_err;

/// The input stream of the `"controller"` timing (and of `benches/python/overhead.py`'s Python
/// loop, which builds the same): the M-16iB at rest at `Q0`, a camera measurement of a target
/// 0.3 m ahead every 33rd tick, captured 33 ms before it arrives; the Fig. 6 preset, engaged.
pub(crate) const Q0: [f64; 6] = [0.0, 0.3, -0.2, 0.0, -1.0, 0.0];

fn controller_ticks(calls: usize, batches: usize) -> PyResult<Vec<f64>> {
    use kvs_core::nalgebra::Vector3;
    use kvs_core::vsdc::{CameraMount, CameraObservation};
    use kvs_core::{Controller, FrameId, Input, Output, Transform};
    let m = presets::m16ib();
    let mount = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount: Transform::IDENTITY,
    };
    let mut ctl = Controller::new(&m, mount, &kvs_sim::paper::fig6_config())
        .map_err(|e| value_err(e.to_string()))?;
    ctl.engage();
    let mut out = Output::default();
    let q = SVector::<f64, 6>::from_column_slice(&Q0);
    let mut k = 0u64;
    let mut times = Vec::with_capacity(batches);
    for _ in 0..batches {
        let t0 = Instant::now();
        for _ in 0..calls {
            let t = k as f64 * 1e-3;
            let vision = (k.is_multiple_of(33) && k > 0).then(|| CameraObservation {
                source: 0,
                seq: k / 33,
                capture_time: t - 0.033,
                position: Vector3::new(0.0, 0.02, 0.3),
                position_cov: None,
                rotation: None,
            });
            let inp = Input {
                t,
                q,
                qd: SVector::zeros(),
                joint_stamp: t,
                vision: vision.into(),
            };
            ctl.update(black_box(&inp), &mut out);
            black_box(&out.tau);
            k += 1;
        }
        times.push(t0.elapsed().as_secs_f64() / calls as f64);
    }
    Ok(times)
}

/// Seconds per call of `what`, measured `batches` times over `calls` calls each (GIL released):
/// `"rnea"` (6-DOF RNEA on the M-16iB), `"scenario"` (the Fig. 6 scenario, `calls` s long,
/// without converting the log) or `"controller"` (one cascade tick, [`Q0`]'s input stream).
#[pyfunction]
pub(crate) fn rust_timing(
    py: Python<'_>,
    what: &str,
    calls: usize,
    batches: usize,
) -> PyResult<Vec<f64>> {
    if calls == 0 || batches == 0 {
        return Err(value_err("calls and batches must be > 0"));
    }
    match what {
        "rnea" => Ok(py.detach(|| {
            let m = presets::m16ib();
            let mut d = Data::new(&m);
            let q = SVector::<f64, 6>::from_column_slice(&[0.1, 0.2, -0.3, 0.4, 0.5, 0.6]);
            (0..batches)
                .map(|_| {
                    let t0 = Instant::now();
                    for _ in 0..calls {
                        black_box(rnea(&m, &mut d, black_box(&q), &q, &q));
                    }
                    t0.elapsed().as_secs_f64() / calls as f64
                })
                .collect()
        })),
        "scenario" => py.detach(|| {
            let mut out = Vec::with_capacity(batches);
            for _ in 0..batches {
                let t0 = Instant::now();
                let mut sc =
                    kvs_sim::Scenario::m16ib_swinging().map_err(|e| value_err(e.to_string()))?;
                sc.duration = calls as f64;
                let (log, _tel) =
                    kvs_sim::paper::run_cascade(&sc, &kvs_sim::paper::fig6_config(), "kvs")
                        .map_err(|e| value_err(e.to_string()))?;
                black_box(kvs_sim::Metrics::compute(
                    &log,
                    &kvs_sim::MetricsConfig::default(),
                ));
                out.push(t0.elapsed().as_secs_f64());
            }
            Ok(out)
        }),
        "controller" => py.detach(|| controller_ticks(calls, batches)),
        _ => Err(value_err("what: \"rnea\", \"scenario\" or \"controller\"")),
    }
}
