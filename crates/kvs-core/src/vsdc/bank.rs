//! Acquisition of the hanging-pendulum model by a bank of hypotheses on its frequency.
//!
//! The pendulum filter's rope length `ℓ` is seen only through second-order effects (the
//! vertical rise of the swing, `ℓθ²/2`), so a prior `ℓ` that is several σ from the real rope
//! is corrected over seconds, and meanwhile the filter is consistent with the wrong rope
//! (measured: 12–17 mm RMS for 1–3 s after a 2.8 m rope is started on the 1.1 m prior). A
//! pendulum's frequency ties the two: `ω² ≈ g/ℓ`. The bank starts one filter per frequency of a
//! geometric grid over the prior's range (`ω ± 2σ_ω`, inside `omega_range`), each with its own
//! `ℓ = g/ω²` and a relative length uncertainty, fuses every measurement in all of them and
//! scores each by the log-likelihood of its innovations (multiple-model adaptive estimation).
//! The estimator's pendulum state is the best-scoring hypothesis after every fused measurement.
//! Hypotheses more than [`PRUNE_NATS`] behind the best are dropped; the bank closes when one is
//! left or after [`VsdcConfig::hypothesis_window`], and the winner goes on alone.
//!
//! The bank runs at the vision rate only (the per-tick prediction is the winner's) and fuses
//! measurements in capture order; it is part of the estimator's state, so a late measurement is
//! fused in its place by the estimator's history in every hypothesis, as in order.

use super::config::{VsdcConfig, MAX_HYPOTHESES};
use super::estimate::BaseObservation;
use super::pendulum::{rope_angles, Mp, Pend, PendDyn, PendInnovation, Seen};
use crate::math::{exp, ln, sqrt};
use nalgebra::SMatrix;

/// A hypothesis this far behind the best in log-likelihood (nats) is dropped: its posterior
/// weight is below 1e-5 of the best's.
pub(super) const PRUNE_NATS: f64 = 11.5;

/// How far (nats) a hypothesis must lead the current best to replace it.
pub(super) const SWITCH_NATS: f64 = 2.0;

#[derive(Clone, Copy, Debug, PartialEq)]
struct Hypothesis {
    pend: Pend,
    /// Prior frequency (rad/s), for telemetry and ties.
    omega: f64,
    loglik: f64,
    alive: bool,
}

/// The bank: hypotheses at the capture time `t` of the last measurement they fused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Bank {
    hyps: [Hypothesis; MAX_HYPOTHESES],
    len: usize,
    t: f64,
    started: f64,
    open: bool,
    best: usize,
}

impl Bank {
    pub(super) fn closed() -> Self {
        Self {
            hyps: [Hypothesis {
                pend: Pend {
                    x: Default::default(),
                    p: Mp::zeros(),
                },
                omega: 0.0,
                loglik: 0.0,
                alive: false,
            }; MAX_HYPOTHESES],
            len: 0,
            t: f64::NEG_INFINITY,
            started: f64::NEG_INFINITY,
            open: false,
            best: 0,
        }
    }

    /// Hypotheses still alive (0 when closed).
    pub(super) fn alive(&self) -> usize {
        if !self.open {
            return 0;
        }
        self.hyps[..self.len].iter().filter(|h| h.alive).count()
    }

    /// Starts a bank at time `t` from what was `seen` of the point; returns the starting
    /// pendulum state (the hypothesis nearest the prior frequency). `None` when the bank is off
    /// in `cfg`.
    ///
    /// With a remembered `rope` (the pivot, length, frequency and damping of the last track
    /// that knew them), one hypothesis more hangs the point from that rope: a push or a release
    /// changes the swing, not the rope, and a new track from the prior relearns a long rope's
    /// pivot and frequency over many seconds.
    pub(super) fn start(
        &mut self,
        pd: &PendDyn,
        cfg: &VsdcConfig,
        seen: &Seen,
        t: f64,
        rope: Option<&Rope>,
    ) -> Option<Pend> {
        let remembered = rope.and_then(|r| r.hang(pd, seen, t));
        let n = (cfg.hypotheses as usize).min(MAX_HYPOTHESES - usize::from(remembered.is_some()));
        self.open = false;
        if n < 2 {
            return None;
        }
        let tau = 2.0 * core::f64::consts::PI;
        let [lo, hi] = cfg.hypothesis_band.map_or(
            [pd.omega - 2.0 * pd.omega_std, pd.omega + 2.0 * pd.omega_std],
            |b| [tau * b[0], tau * b[1]],
        );
        let lo = lo.max(sqrt(pd.k_range[0]));
        let hi = hi.min(sqrt(pd.k_range[1]));
        if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
            return None;
        }
        let step = ln(hi / lo) / (n - 1) as f64;
        let ratio = exp(step);
        // Each hypothesis covers its grid cell: σ_ω of the spacing to the next.
        let rel_omega = (ratio - 1.0).max(0.02);
        // The prior's relative length uncertainty, at each hypothesis's own length.
        let rel_length = pd.length_std / pd.length;
        let mut nearest = 0;
        for j in 0..n {
            let omega = lo * exp(step * j as f64);
            let length = pd.gravity() / (omega * omega);
            let pend = pd.start_at(seen, omega, omega * rel_omega, length, length * rel_length);
            self.hyps[j] = Hypothesis {
                pend,
                omega,
                loglik: 0.0,
                alive: true,
            };
            if (omega - pd.omega).abs() < (self.hyps[nearest].omega - pd.omega).abs() {
                nearest = j;
            }
        }
        if let Some(pend) = remembered {
            self.hyps[n] = Hypothesis {
                pend,
                omega: sqrt(pend.x[8]),
                loglik: 0.0,
                alive: true,
            };
        }
        self.len = n + usize::from(remembered.is_some());
        self.t = t;
        self.started = t;
        self.best = nearest;
        self.open = true;
        Some(self.hyps[nearest].pend)
    }

    /// Moves every live hypothesis to time `t` (its mean and covariance); used when the bank is
    /// restarted from a fit at an earlier time than the last measurement.
    pub(super) fn advance(&mut self, pd: &PendDyn, cfg: &VsdcConfig, t: f64) {
        if !self.open || t <= self.t {
            return;
        }
        for h in self.hyps[..self.len].iter_mut().filter(|h| h.alive) {
            pd.predict(&mut h.pend, t - self.t, cfg.max_substep);
        }
        self.t = t;
    }

    /// The best hypothesis's state.
    pub(super) fn best(&self) -> Option<Pend> {
        self.open.then(|| self.hyps[self.best].pend)
    }

    /// Fuses `obs` in every live hypothesis (gated per hypothesis at `gate`), rescoring and
    /// pruning them; returns the state of the hypothesis the estimate followed before, of the
    /// one it follows now, and that one's Mahalanobis² of `obs` before fusing it (what the
    /// estimator's gate judges), or `None` when the bank is closed or the measurement is older
    /// than the bank. Every hypothesis scores every measurement, the ones the followed
    /// hypothesis cannot explain included: a wrong leader cannot shut the evidence against it
    /// out.
    ///
    /// `held`: the workpiece is held (`estimator::still`), and every hypothesis is predicted as
    /// the estimator's own filter is, without gravity's pull.
    pub(super) fn fuse(
        &mut self,
        pd: &PendDyn,
        cfg: &VsdcConfig,
        obs: &BaseObservation,
        held: bool,
    ) -> Option<(Pend, Pend, f64)> {
        if !self.open || obs.capture_time < self.t {
            return None;
        }
        let dt = obs.capture_time - self.t;
        let r = obs.position_cov;
        let mut d2s = [f64::INFINITY; MAX_HYPOTHESES];
        for (h, d2_out) in self.hyps[..self.len]
            .iter_mut()
            .zip(d2s.iter_mut())
            .filter(|(h, _)| h.alive)
        {
            pd.predict_with(&mut h.pend, dt, cfg.max_substep, held);
            let inn = PendInnovation::of(&h.pend, &obs.position, &r);
            let Some((d2, ll)) = inn.and_then(|i| Some((i.d2, i.log_likelihood(cfg.gate)?))) else {
                h.alive = false;
                continue;
            };
            *d2_out = d2;
            h.loglik += ll;
            if d2 > cfg.gate {
                continue;
            }
            pd.fuse(&mut h.pend, &obs.position, &r, cfg.update_iterations);
        }
        self.t = obs.capture_time;
        let best = (0..self.len)
            .filter(|&j| self.hyps[j].alive)
            .max_by(|&a, &b| self.hyps[a].loglik.total_cmp(&self.hyps[b].loglik));
        let Some(best) = best else {
            self.open = false;
            return None;
        };
        // The estimate follows a new best only once it leads clearly: a switch moves the
        // estimate to another filter's, and flapping between two close ones would kick the
        // controller at every switch.
        let current = self.hyps[self.best];
        if !current.alive || self.hyps[best].loglik > current.loglik + SWITCH_NATS {
            self.best = best;
        }
        let best = self.best;
        let top = self.hyps[best].loglik;
        for h in self.hyps[..self.len].iter_mut() {
            if h.loglik < top - PRUNE_NATS {
                h.alive = false;
            }
        }
        if self.alive() <= 1 || obs.capture_time - self.started >= cfg.hypothesis_window {
            self.open = false;
        }
        Some((current.pend, self.hyps[best].pend, d2s[best]))
    }
}

/// A track's rope, remembered past the track's end: the pivot, length, `k = ω²` and damping
/// `b` (the pendulum's states 4–9) with their covariance, at the capture time `t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Rope {
    x: nalgebra::SVector<f64, 6>,
    p: SMatrix<f64, 6, 6>,
    t: f64,
}

impl Rope {
    /// The rope of `pend` at `t`.
    pub(super) fn of(pend: &Pend, t: f64) -> Self {
        Self {
            x: pend.x.fixed_rows::<6>(4).into_owned(),
            p: pend.p.fixed_view::<6, 6>(4, 4).into_owned(),
            t,
        }
    }

    /// Variance of the pivot's horizontal position at `t` (m²): the remembered one grown by
    /// the pivot's drift since.
    pub(super) fn pivot_var(&self, pd: &PendDyn, t: f64) -> f64 {
        self.p[(0, 0)] + self.p[(1, 1)] + (pd.qc[4] + pd.qc[5]) * (t - self.t).max(0.0)
    }

    /// A filter of the point `seen` at `t` hung from this rope: the angles from the pivot to
    /// the point, the rates from the seen velocity, the rope's states and covariance as
    /// remembered, grown by their drift since; `None` for a point at the pivot.
    fn hang(&self, pd: &PendDyn, seen: &Seen, t: f64) -> Option<Pend> {
        let pivot = nalgebra::Vector3::new(self.x[0], self.x[1], self.x[2]);
        let d = seen.position - pivot;
        let r = d.norm();
        if r.is_nan() || r <= 1e-3 {
            return None;
        }
        let [tx, ty] = rope_angles(&(d / r));
        let l = self.x[3];
        let angle_std = sqrt(self.pivot_var(pd, t) + seen.position_var.x + seen.position_var.y) / l;
        let hung = Seen {
            angles: [tx, ty],
            angle_std: [angle_std; 2],
            ..*seen
        };
        let k = self.x[4].max(pd.k_range[0]);
        let omega = sqrt(k);
        let mut pend = pd.start_at(
            &hung,
            omega,
            sqrt(self.p[(4, 4)]) / (2.0 * omega),
            l,
            sqrt(self.p[(3, 3)]),
        );
        pend.x[9] = self.x[5];
        let dt = (t - self.t).max(0.0);
        pend.p[(9, 9)] = self.p[(5, 5)] + pd.qc[9] * dt;
        pend.p[(8, 8)] += pd.qc[8] * dt;
        pend.p[(7, 7)] += pd.qc[7] * dt;
        pd.clamp(&mut pend.x);
        Some(pend)
    }
}
