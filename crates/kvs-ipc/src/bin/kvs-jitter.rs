//! `kvs-jitter`: a cyclictest-like measurement of how late a periodic thread wakes on this
//! machine, with and without the controller's `[realtime]` options — the floor under any 1 kHz
//! loop it runs. Sleeps to absolute deadlines on the monotonic clock (`clock_nanosleep`,
//! `TIMER_ABSTIME`) and records each wake-up's lateness; prints the median, 99th, 99.9th
//! percentile and largest, a histogram and the deadlines missed by more than a period, as JSON.
//!
//! ```text
//! kvs-jitter --seconds 10                              # the normal scheduler
//! kvs-jitter --seconds 10 --priority 80 --lock-memory  # SCHED_FIFO, memory locked
//! ```
//!
//! Exit codes: 0 measured; 2 bad arguments or a refused real-time request.

use std::process::ExitCode;

use clap::Parser;
use rustix::thread::clock_nanosleep_absolute;
use rustix::time::{clock_gettime, ClockId, Timespec};

use kvs_ipc::realtime::{apply, OnRefusal, RealtimeSection, System};

#[derive(Parser)]
#[command(
    version,
    about = "Wake-up latency of a periodic thread (cyclictest-like)"
)]
struct Args {
    /// How long to measure (s).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// The period (µs).
    #[arg(long, default_value_t = 1000)]
    period_us: u64,
    /// SCHED_FIFO priority (1–99); the normal scheduler without it.
    #[arg(long)]
    priority: Option<u8>,
    /// Lock all memory (mlockall).
    #[arg(long)]
    lock_memory: bool,
    /// Pin to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
}

fn now_ns() -> u64 {
    let t = clock_gettime(ClockId::Monotonic);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

fn main() -> ExitCode {
    let a = Args::parse();
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 3600.0) || a.period_us == 0 {
        eprintln!("kvs-jitter: --seconds in (0, 3600] and --period-us > 0");
        return ExitCode::from(2);
    }
    let rt = RealtimeSection {
        priority: a.priority,
        lock_memory: a.lock_memory,
        prefault_stack_kib: 256,
        on_refusal: OnRefusal::Fail,
        budget: None,
    };
    if let Err(e) = rt.validate() {
        eprintln!("kvs-jitter: {e}");
        return ExitCode::from(2);
    }
    if let Some(cpu) = a.cpu {
        if let Err(e) = kvs_ipc::pin_to_cpu(cpu) {
            eprintln!("kvs-jitter: {e}");
            return ExitCode::from(2);
        }
    }
    let granted = match apply(&rt, &System) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("kvs-jitter: {e}");
            return ExitCode::from(2);
        }
    };
    let period = a.period_us * 1000;
    let n = ((a.seconds * 1e9) as u64 / period) as usize;
    // 1 µs bins up to 10 ms, allocated before the loop.
    let mut bins = vec![0u64; 10_001];
    let mut late_max = 0u64;
    let mut missed = 0u64;
    let mut next = now_ns() + period;
    for _ in 0..n {
        let ts = Timespec {
            tv_sec: (next / 1_000_000_000) as _,
            tv_nsec: (next % 1_000_000_000) as _,
        };
        // An interrupted sleep is retried to the same deadline.
        while clock_nanosleep_absolute(ClockId::Monotonic, &ts).is_err() {}
        let late = now_ns().saturating_sub(next);
        bins[((late / 1000) as usize).min(10_000)] += 1;
        late_max = late_max.max(late);
        if late > period {
            missed += 1;
        }
        next += period;
    }
    let q = |p: f64| {
        let need = ((n as f64) * p).ceil().max(1.0) as u64;
        let mut acc = 0;
        for (i, c) in bins.iter().enumerate() {
            acc += c;
            if acc >= need {
                return i as f64 + 0.5;
            }
        }
        bins.len() as f64
    };
    let edges = [10usize, 20, 50, 100, 200, 500, 1000];
    let mut hist = [0u64; 8];
    for (i, c) in bins.iter().enumerate() {
        hist[edges.iter().position(|&e| i < e).unwrap_or(edges.len())] += c;
    }
    let out = serde_json::json!({
        "wakeups": n,
        "period_us": a.period_us,
        "realtime": granted,
        "latency_us": {
            "median": q(0.5), "p99": q(0.99), "p999": q(0.999),
            "max": late_max as f64 * 1e-3,
        },
        "histogram_us": {
            "edges": edges, "counts": hist,
        },
        "missed_by_more_than_a_period": missed,
    });
    println!("{out:#}");
    ExitCode::SUCCESS
}
