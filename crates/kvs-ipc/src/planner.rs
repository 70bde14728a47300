//! The optimal law's solver on its own thread: the 1 kHz tick hands each plan request over and
//! picks replies up, and never waits for a solve (which can take longer than a tick).
//!
//! Two one-slot mailboxes (`crossbeam` `ArrayQueue`s of capacity 1): the tick `force_push`es a
//! request, replacing one the worker has not started (the newer request has the newer
//! prediction), and unparks the worker; the worker solves and pushes the reply, which the tick
//! polls at its start. Neither side blocks or allocates; a late reply is harmless, since a plan
//! takes effect at its own start time and the controller shifts or drops stale plans itself.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_queue::ArrayQueue;
use kvs_core::optimal::{OptimalConfig, PlanReply, PlanRequest, PlanSolver};

/// Counters of a [`PlanWorker`].
#[derive(Debug, Default)]
pub struct PlanStats {
    /// Requests solved (to tolerance).
    pub solved: AtomicU64,
    /// Requests that did not solve (error, or not to tolerance).
    pub failed: AtomicU64,
    /// Requests replaced by a newer one before the worker took them.
    pub superseded: AtomicU64,
    /// Largest solve time (ns).
    pub max_solve_ns: AtomicU64,
}

struct Shared {
    requests: ArrayQueue<PlanRequest>,
    replies: ArrayQueue<PlanReply>,
    stop: AtomicBool,
    stats: PlanStats,
}

/// The solver thread.
pub struct PlanWorker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl PlanWorker {
    /// Starts a worker planning `joints` (2 or 3) joints with the law's settings.
    pub fn start(cfg: &OptimalConfig, joints: usize) -> Result<Self, kvs_core::qp::QpError> {
        let mut solver = PlanSolver::new(cfg, joints)?;
        let shared = Arc::new(Shared {
            requests: ArrayQueue::new(1),
            replies: ArrayQueue::new(1),
            stop: AtomicBool::new(false),
            stats: PlanStats::default(),
        });
        let sh = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("kvs-planner".into())
            .spawn(move || {
                while !sh.stop.load(Ordering::Acquire) {
                    let Some(req) = sh.requests.pop() else {
                        // Woken by the tick's unpark; the timeout only bounds a missed wake-up.
                        std::thread::park_timeout(Duration::from_millis(5));
                        continue;
                    };
                    let t0 = Instant::now();
                    let reply = solver.solve(&req);
                    let ns = t0.elapsed().as_nanos() as u64;
                    sh.stats.max_solve_ns.fetch_max(ns, Ordering::Relaxed);
                    match reply {
                        Ok(r) if r.solved => {
                            sh.stats.solved.fetch_add(1, Ordering::Relaxed);
                            sh.replies.force_push(r);
                        }
                        _ => {
                            sh.stats.failed.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
            })
            .map_err(|_| kvs_core::qp::QpError::Solver)?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    /// Hands a request over (never blocks): a request the worker has not started is replaced.
    pub fn submit(&self, req: PlanRequest) {
        if self.shared.requests.force_push(req).is_some() {
            self.shared.stats.superseded.fetch_add(1, Ordering::Relaxed);
        }
        if let Some(t) = &self.thread {
            t.thread().unpark();
        }
    }

    /// The newest reply, if one arrived (never blocks).
    pub fn poll(&self) -> Option<PlanReply> {
        self.shared.replies.pop()
    }

    /// The counters.
    pub fn stats(&self) -> &PlanStats {
        &self.shared.stats
    }
}

impl Drop for PlanWorker {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kvs_core::nalgebra::Matrix3;
    use kvs_core::optimal::{plan_bounds, plan_matrix, plan_vector, MAX_HORIZON, MAX_PLANNED};

    fn request(id: u64, goal: f64) -> PlanRequest {
        let v = |x: f64| plan_vector(&[x, x, x]);
        PlanRequest {
            id,
            t0: 0.0,
            dt: 1e-3,
            n: 33,
            joints: 3,
            track_acceleration: true,
            relinearize: 0,
            model: kvs_core::optimal::PlanModel::None,
            friction: false,
            q0: v(0.0),
            qd0: v(0.0),
            qdd0: v(0.0),
            q_tgt: [v(goal); MAX_HORIZON],
            qd_tgt: [v(0.0); MAX_HORIZON],
            mass: plan_matrix(&(Matrix3::identity() * 10.0)),
            coriolis: plan_matrix(&Matrix3::zeros()),
            gravity: v(0.0),
            v_max: plan_bounds(&[2.0; 3], 0.0),
            tau_max: plan_bounds(&[100.0; 3], 0.0),
            q_lower: [f64::NEG_INFINITY; MAX_PLANNED],
            q_upper: [f64::INFINITY; MAX_PLANNED],
            view: kvs_core::optimal::NO_SOFT_ROWS,
            view_count: 0,
            approach: kvs_core::optimal::NO_SOFT_ROWS,
            approach_count: 0,
        }
    }

    fn wait(w: &PlanWorker) -> PlanReply {
        let t0 = Instant::now();
        loop {
            if let Some(r) = w.poll() {
                return r;
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "no reply");
            std::thread::sleep(Duration::from_micros(100));
        }
    }

    #[test]
    fn worker_solves_requests_and_never_blocks_the_caller() {
        let w = PlanWorker::start(&OptimalConfig::default(), 3).unwrap();
        // Handing over is a queue push and an unpark (no wait on the solve: by construction;
        // its time is not asserted here, since a loaded machine deschedules any thread).
        w.submit(request(7, 0.01));
        let r = wait(&w);
        assert_eq!(r.id, 7);
        assert!(r.solved);
        // The plan moves toward the goal within the limits.
        assert!(r.q[r.n][0] > 0.0 && r.q[r.n][0] <= 0.01 + 1e-6);
        assert!(r.peak_torque_ratio <= 1.0 + 1e-6);
        // Requests faster than the solves: the newest one wins, the replaced ones are counted.
        for id in 10..60 {
            w.submit(request(id, 0.02));
        }
        let mut last = wait(&w);
        let t1 = Instant::now();
        while last.id != 59 && t1.elapsed() < Duration::from_secs(10) {
            if let Some(r) = w.poll() {
                last = r;
            }
        }
        assert_eq!(last.id, 59);
        let s = w.stats();
        assert_eq!(s.failed.load(Ordering::Relaxed), 0);
        let solved = s.solved.load(Ordering::Relaxed);
        let superseded = s.superseded.load(Ordering::Relaxed);
        assert_eq!(
            solved + superseded,
            51,
            "{solved} solved, {superseded} superseded"
        );
        assert!(s.max_solve_ns.load(Ordering::Relaxed) > 0);
        // A request the planner cannot take counts as failed, and nothing comes back.
        let mut bad = request(99, 0.0);
        bad.joints = 2;
        w.submit(bad);
        let t2 = Instant::now();
        while s.failed.load(Ordering::Relaxed) == 0 {
            assert!(t2.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_micros(100));
        }
        assert!(w.poll().is_none());
    }
}
