//! A held workpiece let go: the onset of motion from rest, detected and fitted.
//!
//! Held, the workpiece is to the swing model a pendulum hanging at rest below its pivot, as
//! certain of standing still as its frames are many. Let go from an angle it accelerates at
//! `g sin θ` at once (6 m/s² from 40°); the filter at rest takes each frame's displacement for
//! noise, its velocity stays near zero while the workpiece's grows (measured: 1.1 m/s behind
//! 160 ms after a release from 40° on a 0.3 m rope, every frame inside the gate), and the jump
//! fit's quadratic through frames from before and after the release fits neither. The model of
//! a release is exact and small: at rest at `x₀` until `t_s`, then `x₀ + ½ a (t − t_s)²` — the
//! acceleration of a point let go from rest is constant for the first tenth of a second, and
//! `g − a` is the rope's direction, so one fit gives the swing's phase, velocity and rope angle
//! ([`Seen::moving`]); the bank then tells the length, as for a new track.
//!
//! The test is a generalized likelihood ratio (Willsky and Jones' for a jump of unknown time):
//! over the last frames, the weighted least-squares fit of a constant against that of the
//! onset model, the onset time searched on a grid between the frames; the statistic is χ² with
//! three degrees of freedom for a held workpiece, and the test fires at the χ² quantile of the
//! maneuver test's false-alarm probability ([`crate::vsdc::VsdcConfig::maneuver_false_alarm`]).
//! Frames enter while the track holds still (speed and distance from the bottom of its swing
//! both under twice their standard deviation) and stay while they are the window's newest: the
//! onset must have at least two held frames before it and two after.

use nalgebra::{Matrix2, Vector2, Vector3};

use super::super::estimate::{BaseObservation, Event};
use super::super::pendulum::{PendDyn, Seen};
use super::{Snapshot, TargetEstimator};
use crate::math::{exp, sq, sqrt};

/// Frames the onset test looks at: at 30 Hz a quarter of a second, what a release from rest
/// takes to leave an eye-in-hand camera's view.
pub(super) const ONSET_FRAMES: usize = 16;

/// Candidate onset times per interval between two frames.
const ONSET_STEPS: usize = 4;

/// The onset test's threshold: the χ² quantile of three degrees of freedom at the false-alarm
/// probability `alpha` shared out over the candidate onset times (Bonferroni: the largest of
/// the candidates' statistics crosses it with probability at most `alpha` per frame).
pub(super) fn threshold(alpha: f64) -> f64 {
    crate::math::chi2_upper_quantile(3.0, alpha / CANDIDATES as f64)
}

/// The frames of the onset test, oldest first: capture time, position, its variance per axis
/// and whether the track held still when it came.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct Onset {
    frames: [(f64, Vector3<f64>, Vector3<f64>, bool); ONSET_FRAMES],
    len: usize,
}

/// The onset fit at the newest frame.
#[derive(Clone, Copy)]
struct Fit {
    /// Generalized likelihood ratio statistic (χ²: the constant's minus the onset model's).
    glr: f64,
    /// The onset model's residual χ² and its degrees of freedom.
    chi2: f64,
    dof: f64,
    /// Position, velocity, acceleration at the newest frame, and their variances per axis.
    kin: [Vector3<f64>; 3],
    var: [Vector3<f64>; 3],
}

/// Most candidate onset times.
const CANDIDATES: usize = (ONSET_FRAMES - 3) * ONSET_STEPS;

impl Onset {
    pub(super) fn empty() -> Self {
        Self {
            frames: [(0.0, Vector3::zeros(), Vector3::zeros(), false); ONSET_FRAMES],
            len: 0,
        }
    }

    pub(super) fn clear(&mut self) {
        self.len = 0;
    }

    /// Adds a frame; the oldest frames go while they were not held (no onset can follow them)
    /// or the window is full. Frames must come in capture order (the estimator's are).
    fn push(&mut self, obs: &BaseObservation, held: bool) {
        if self.len == ONSET_FRAMES {
            self.frames.copy_within(1.., 0);
            self.len -= 1;
        }
        self.frames[self.len] = (obs.capture_time, obs.position, obs.position_var(), held);
        self.len += 1;
        let lead = self.frames[..self.len].iter().take_while(|f| !f.3).count();
        self.frames.copy_within(lead..self.len, 0);
        self.len -= lead;
    }

    /// The best onset fit over the candidate onset times (after at least two held frames,
    /// before at least two frames), or `None`. The per-axis normal equations of every candidate
    /// come from sums over the frames after it of `w tᵐ` (m ≤ 4) and `w tᵐ y` (m ≤ 2), `t`
    /// relative to the newest frame: one pass builds them, each candidate is then O(1).
    fn fit(&self) -> Option<Fit> {
        let f = &self.frames[..self.len];
        let n = f.len();
        let t_n = f.last()?.0;
        if n < 4 {
            return None;
        }
        let origin = f[0].1;
        // Suffix sums per axis: tail[j][k] = Σ_{i ≥ j} of [w, wt, wt², wt³, wt⁴, wy, wty, wt²y].
        let mut tail = [[[0.0; 8]; 3]; ONSET_FRAMES + 1];
        let (mut sw, mut swy, mut swyy) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        for i in (0..n).rev() {
            let (t, p, var, _) = f[i];
            let t = t - t_n;
            for k in 0..3 {
                let (w, y) = (1.0 / var[k], p[k] - origin[k]);
                let mut row = tail[i + 1][k];
                let mut tm = w;
                for m in 0..5 {
                    row[m] += tm;
                    if m < 3 {
                        row[5 + m] += tm * y;
                    }
                    tm *= t;
                }
                tail[i][k] = row;
                sw[k] += w;
                swy[k] += w * y;
                swyy[k] += w * y * y;
            }
        }
        let mut fits = [None; CANDIDATES];
        let mut m = 0;
        // The onset lies in the interval before frame j: frames 0..j held, j..n after it.
        for j in 2..n - 1 {
            if !f[j - 1].3 {
                break;
            }
            let (ta, tb) = (f[j - 1].0 - t_n, f[j].0 - t_n);
            let step = (tb - ta) / ONSET_STEPS as f64;
            for i in 0..ONSET_STEPS {
                let ts = ta + step * i as f64;
                fits[m] = fit_at(&tail[j], [sw, swy, swyy], ts, step, origin, f.len());
                m += 1;
            }
        }
        average(&fits[..m])
    }
}

/// The candidates' fits averaged over the onset time, each weighted by its likelihood
/// (`exp(glr / 2)`, a flat prior over the grid): a release seen in two or three frames leaves
/// the onset time and the acceleration trading off along the same displacements, and the
/// best candidate's covariance, conditional on its onset time, understates that (measured: a
/// rope angle 0.3 rad off with a standard deviation of 0.05). The statistic is the best
/// candidate's.
fn average(fits: &[Option<Fit>]) -> Option<Fit> {
    let best = fits
        .iter()
        .flatten()
        .max_by(|a, b| a.glr.total_cmp(&b.glr))?;
    let (mut sum, mut kin) = (0.0, [Vector3::zeros(); 3]);
    for c in fits.iter().flatten() {
        let w = exp(0.5 * (c.glr - best.glr));
        sum += w;
        for (k, v) in kin.iter_mut().zip(&c.kin) {
            *k += v * w;
        }
    }
    for k in kin.iter_mut() {
        *k /= sum;
    }
    let mut var = [Vector3::zeros(); 3];
    for c in fits.iter().flatten() {
        let w = exp(0.5 * (c.glr - best.glr)) / sum;
        for i in 0..3 {
            let d = c.kin[i] - kin[i];
            var[i] += (c.var[i] + d.component_mul(&d)) * w;
        }
    }
    Some(Fit { kin, var, ..*best })
}

/// The onset model fitted with the onset at `ts` (relative to the newest frame): per axis, the
/// weighted least squares of `x₀ + ½ a τ²`, `τ = max(0, t − ts)`, from the sums `tail` over
/// the frames after `ts` and `[Σw, Σwy, Σwy²]` over all `frames` of them (`y` relative to
/// `origin`); the state at the newest frame. `step`: the onset grid's spacing, whose
/// uncertainty the velocity's standard deviation includes (`|a| step / √12`).
fn fit_at(
    tail: &[[f64; 8]; 3],
    [sw, swy, swyy]: [[f64; 3]; 3],
    ts: f64,
    step: f64,
    origin: Vector3<f64>,
    frames: usize,
) -> Option<Fit> {
    let (mut glr, mut chi2) = (0.0, 0.0);
    let (mut x0, mut a) = (Vector3::zeros(), Vector3::zeros());
    let (mut pos_var, mut acc_var) = (Vector3::zeros(), Vector3::zeros());
    let (t1, t2, t3, t4) = (ts, ts * ts, ts * ts * ts, ts * ts * ts * ts);
    let u_n = 0.5 * t2;
    for k in 0..3 {
        let r = &tail[k];
        // Σ w u, Σ w u², Σ w u y with u = (t − ts)²/2 over the frames after the onset.
        let swu = 0.5 * (r[2] - 2.0 * t1 * r[1] + t2 * r[0]);
        let swuu = 0.25 * (r[4] - 4.0 * t1 * r[3] + 6.0 * t2 * r[2] - 4.0 * t3 * r[1] + t4 * r[0]);
        let swuy = 0.5 * (r[7] - 2.0 * t1 * r[6] + t2 * r[5]);
        let c = Matrix2::new(sw[k], swu, swu, swuu).try_inverse()?;
        let b = Vector2::new(swy[k], swuy);
        let sol = c * b;
        let alt = swyy[k] - sol.dot(&b);
        let null = swyy[k] - swy[k] * swy[k] / sw[k];
        glr += null - alt;
        chi2 += alt.max(0.0);
        x0[k] = sol[0] + origin[k];
        a[k] = sol[1];
        pos_var[k] = c[(0, 0)] + 2.0 * u_n * c[(0, 1)] + u_n * u_n * c[(1, 1)];
        acc_var[k] = c[(1, 1)];
    }
    let tau = (-ts).max(0.0);
    let kin = [x0 + a * u_n, a * tau, a];
    let grid = a.component_mul(&a) * (step * step / 12.0);
    let ok = glr.is_finite() && kin.iter().all(|v| v.iter().all(|x| x.is_finite()));
    ok.then_some(Fit {
        glr,
        chi2,
        dof: (3 * (frames - 2)) as f64,
        kin,
        var: [pos_var, acc_var * (tau * tau) + grid, acc_var],
    })
}

impl TargetEstimator {
    /// The onset test on `obs` against the track's prediction `s`: when the frames say the
    /// held workpiece was let go, the track restarts from the onset fit
    /// (`Some(Event::Initialized)`). Armed once a track's kinematic restart is done (its
    /// first frames fitted: a new track's prior at rest is not a workpiece known to be held),
    /// whether or not its bank is still open — a workpiece held from the start is let go
    /// whenever its holder chooses.
    pub(super) fn restart_if_released(
        &mut self,
        s: &Snapshot,
        obs: &BaseObservation,
    ) -> Option<Event> {
        let pd = self.pdyn?;
        if self.st.refit_from.is_some() {
            self.st.onset.clear();
            return None;
        }
        self.st.onset.push(obs, holds_still(s));
        let fit = self.st.onset.fit()?;
        // A release, and one the onset model explains (its χ² within the gate per degree of
        // freedom, as the kinematic fit's).
        if fit.glr <= self.onset_threshold || fit.chi2 > self.cfg.gate.max(1.0) * fit.dof {
            return None;
        }
        // From rest a hanging point accelerates at g sin θ < g: a faster start (beyond 3σ) is
        // not a release — the track only looked still (restarted at rest on a moving target).
        if fit.kin[2].norm() > pd.gravity() + 3.0 * sqrt(fit.var[2].max()) {
            return None;
        }
        let mut seen = Seen::moving(
            fit.kin,
            fit.var[0],
            sqrt(fit.var[1].max()),
            sqrt(fit.var[2].max()),
            pd.gravity(),
        )?;
        seen.floor_angle_std();
        let t0 = self.st.onset.frames[0].0;
        let before = s.pend;
        let mut s = *s;
        s.pend = self.start_from_seen(&pd, &seen, obs.capture_time, obs.capture_time)?;
        self.st.refit_from = None;
        Some(self.restart_on_change(s, obs, &before, t0))
    }
}

/// Whether the track holds still: its speed and its distance from the bottom of its swing
/// (`ℓ |θ|`) both under twice their standard deviations.
fn holds_still(s: &Snapshot) -> bool {
    let x = &s.pend.x;
    let v = PendDyn::kinematics(x)[1];
    let hv = PendDyn::h_velocity(x);
    let pv = (hv * s.pend.p * hv.transpose()).trace();
    let h = PendDyn::h(x);
    let pp = (h * s.pend.p * h.transpose()).trace();
    let swing = sq(x[7]) * (sq(x[0]) + sq(x[2]));
    v.norm_squared() <= 4.0 * pv && swing <= 4.0 * pp
}
