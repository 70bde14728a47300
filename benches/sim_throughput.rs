//! Closed-loop simulation throughput: the 10 s M-16iB swinging-target scenario with the
//! high-fidelity plant (flexible joints, friction mismatch, saturation, delay, encoder) and the
//! joint-PD placeholder controller, timed on one thread. Prints median and worst wall time over
//! repeated runs and the real-time factor (target ≥ 200×). Also times the rigid plant and the
//! substep counts side by side.
//!
//! ```text
//! cargo bench --bench sim_throughput
//! ```

use std::time::Instant;

use kvs::sim::{JointPd, Scenario};

fn time_runs(label: &str, sc: &Scenario<6>, reps: usize) {
    let mut times = Vec::with_capacity(reps);
    for _ in 0..reps {
        let mut pd = JointPd::new(&sc.model, &sc.q0, 4.0, 1.0);
        let t0 = Instant::now();
        let log = sc.run(&mut pd).expect("run");
        times.push(t0.elapsed().as_secs_f64());
        std::hint::black_box(&log);
    }
    times.sort_by(f64::total_cmp);
    let med = times[reps / 2];
    let worst = times[reps - 1];
    println!(
        "{label:<44} median {:8.2} ms  worst {:8.2} ms  real-time factor median {:6.0}x  worst {:6.0}x",
        med * 1e3,
        worst * 1e3,
        sc.duration / med,
        sc.duration / worst
    );
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick" || a == "--test");
    let reps = if quick { 3 } else { 15 };
    let mut sc = Scenario::m16ib_swinging().expect("scenario");
    sc.duration = 10.0;
    println!("10 s M-16iB swinging-target run, 1 kHz control, {reps} runs each");
    time_runs(
        &format!(
            "paper plant (default: flexible, {} RK4 substep)",
            sc.plant.substeps
        ),
        &sc,
        reps,
    );
    for sub in [2usize, 4] {
        let mut s = sc.clone();
        s.plant.substeps = sub;
        time_runs(
            &format!("paper plant (flexible, {sub} RK4 substeps)"),
            &s,
            reps,
        );
    }
    let mut rigid = sc.clone();
    rigid.plant.flexible = None;
    time_runs(
        &format!("rigid plant ({} RK4 substep)", rigid.plant.substeps),
        &rigid,
        reps,
    );
}
