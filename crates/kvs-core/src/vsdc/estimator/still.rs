//! A held workpiece: the swing model cannot stand still anywhere but straight below its pivot,
//! so a workpiece caught and held at an angle is, to it, a pendulum that must fall back — each
//! prediction accelerates it, each frame pulls it back, and the estimate carries a velocity of
//! centimetres per second while the workpiece does not move (measured with a noise-free 120 Hz
//! camera: 30–55 mm/s for seconds after a catch on a 1.8 m rope, the frames all inside the
//! gate and the maneuver test never tripped). Beside the swing runs the simplest model of a
//! still point — a constant position wandering as the pivot may (the model's pivot drift) —
//! and the two compete on every frame by where each says the workpiece is: the frame's
//! Mahalanobis² from the still point and from the swing's prediction, both under the swing's
//! innovation covariance (the log-likelihood ratio of two means under one covariance, summed
//! over the frames: a sequential probability ratio test; one covariance, so that a swing at
//! rest and the still point agree and neither gains on the other). When the still point leads
//! by [`PRUNE_NATS`] (odds of 1e5 against the swing), the swing starts again at rest where the
//! workpiece is held, as after a maneuver. Armed on an established track only, as the maneuver
//! test, and while the swing's estimated speed is significant (over twice its standard
//! deviation): a slow swing's turning point, where a biased swing and a still point both fit for
//! a second, is not a catch.
//!
//! The still point also tells a let-go. Held still, a workpiece says nothing of its rope's
//! angle (held at an angle and hanging at rest look alike), but the swing model, seeing no
//! acceleration, grows sure its rope hangs straight down — the angles' σ falls from the prior's
//! 0.4 rad to 0.005 within a second (seed 1001 of the `random` family) — and then takes a slow
//! let-go for noise for seconds. A still point that has held the workpiece for
//! [`super::super::VsdcConfig::hold_time`] and is then left by a frame ends the hold: the swing
//! starts again at that frame from what a fall from rest at the held point says of it (the
//! speed reached and the rope's angle, [`let_go`]; at rest with a new track's angle uncertainty
//! when the frame does not show a fall), and its first frames are refitted. A let-go the
//! swing's gate sees as well is left to the jump fit, which fits the frames on both sides and so
//! knows the speed already reached.

use nalgebra::{Matrix3, Vector3};

use super::super::bank::PRUNE_NATS;
use super::super::estimate::{BaseObservation, Event};
use super::super::pendulum::{rope_angles, PendDyn, PendInnovation, Seen};
use super::{Snapshot, TargetEstimator};

/// The still point's filter and its score against the swing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct Still {
    x: Vector3<f64>,
    /// Its variance per axis (isotropic).
    p: f64,
    /// Capture time of its last frame (`-∞`: not started).
    t: f64,
    /// Its log-likelihood ratio against the swing since it started (nats), floored at `-PRUNE_NATS`
    /// (the evidence against a still workpiece is bounded, so a catch after a long swing is
    /// seen as soon as one after a short one).
    lead: f64,
    /// Capture time of its first frame: since then the workpiece has stayed where it is.
    since: f64,
}

/// What a frame told the still point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Verdict {
    /// Nothing to act on.
    None,
    /// The still point leads the swing by [`PRUNE_NATS`]: caught and held.
    Caught,
    /// A workpiece held still for the hold time moved: let go from `held` (its variance per
    /// axis `held_var`).
    LetGo { held: Vector3<f64>, held_var: f64 },
}

impl Still {
    pub(super) fn empty() -> Self {
        Self {
            x: Vector3::zeros(),
            p: 0.0,
            t: f64::NEG_INFINITY,
            lead: 0.0,
            since: f64::NEG_INFINITY,
        }
    }

    /// Scores `obs` against the still point's position and the swing's predicted one
    /// `swing` under the swing's innovation covariance inverse `s_inv` (one covariance for
    /// both: the test is of where each says the workpiece is, so a swing at rest and the still
    /// point agree and neither gains), each Mahalanobis² capped at `gate`, then fuses `obs`;
    /// `q`: the still point's random walk (m²/s). True when the still point leads by
    /// [`PRUNE_NATS`] (`armed`: otherwise it only follows the frames).
    pub(super) fn score(
        &mut self,
        obs: &BaseObservation,
        swing: &Vector3<f64>,
        s_inv: &Matrix3<f64>,
        q: f64,
        gate: f64,
        armed: bool,
        hold_time: f64,
    ) -> Verdict {
        let r = &obs.position_cov;
        let dt = obs.capture_time - self.t;
        if !(dt >= 0.0 && dt.is_finite()) {
            self.start(obs);
            return Verdict::None;
        }
        let p = self.p + q * dt;
        let Some(own) = (Matrix3::identity() * p + r).try_inverse() else {
            self.start(obs);
            return Verdict::None;
        };
        let nu = obs.position - self.x;
        let d2_own = (nu.transpose() * own * nu)[0];
        if !d2_own.is_finite() || d2_own > gate {
            // Moved: not still. It starts again where the point is now.
            let verdict = if self.holds(hold_time) {
                Verdict::LetGo {
                    held: self.x,
                    held_var: self.p,
                }
            } else {
                Verdict::None
            };
            self.start(obs);
            return verdict;
        }
        self.x += own * nu * p;
        self.p = p - p * p * own.trace() / 3.0;
        self.t = obs.capture_time;
        if !armed {
            self.lead = 0.0;
            return Verdict::None;
        }
        let d2 = |e: Vector3<f64>| (e.transpose() * s_inv * e)[0].min(gate);
        let (still, swung) = (d2(nu), d2(obs.position - swing));
        if !(still.is_finite() && swung.is_finite()) {
            return Verdict::None;
        }
        self.lead = (self.lead + 0.5 * (swung - still)).max(-PRUNE_NATS);
        if self.lead > PRUNE_NATS {
            self.lead = 0.0;
            return Verdict::Caught;
        }
        Verdict::None
    }

    /// Whether the still point has held the workpiece for `hold_time` (0: never).
    pub(super) fn holds(&self, hold_time: f64) -> bool {
        hold_time > 0.0 && self.held_for() >= hold_time
    }

    /// How long (s) the workpiece has stayed at the still point.
    pub(super) fn held_for(&self) -> f64 {
        self.t - self.since
    }

    fn start(&mut self, obs: &BaseObservation) {
        self.x = obs.position;
        self.p = obs.position_cov.trace() / 3.0;
        self.t = obs.capture_time;
        self.lead = 0.0;
        self.since = obs.capture_time;
    }
}

impl TargetEstimator {
    /// Scores `obs` in the still point against the swing's prediction `s` (`swing`: `obs`'s
    /// innovation against it); restarts the swing at rest when the still point wins
    /// (`Some(Event::Initialized)`). `armed`: the track is established.
    pub(super) fn restart_if_still(
        &mut self,
        s: &Snapshot,
        obs: &BaseObservation,
        swing: Option<&PendInnovation>,
        armed: bool,
    ) -> Option<Event> {
        let (pd, swing) = (self.pdyn?, swing?);
        // The still point wanders as the swing's pivot may.
        let q = pd.qc[4];
        // And only while the swing says the workpiece moves (its speed over twice its standard
        // deviation): near a slow swing's turning point a biased swing and the still point are
        // both within the noise for a second, and the still point would win there; a held
        // workpiece the swing mistakes for a moving one is what the test is for.
        let v = PendDyn::kinematics(&s.pend.x)[1];
        let hv = PendDyn::h_velocity(&s.pend.x);
        let pv = (hv * s.pend.p * hv.transpose()).trace();
        let moving = v.norm_squared() > 4.0 * pv;
        // On a track a change started (a maneuver, a catch under way) the test runs from its
        // first frame: the swing restarted at rest where the workpiece was caught predicts a
        // fall that a held workpiece does not make, and the still point wins within frames.
        let young_after_change = self.st.after_change && !armed;
        let verdict = self.st.still.score(
            obs,
            &swing.predicted,
            &swing.s_inv,
            q,
            self.cfg.gate,
            (armed || self.st.after_change) && moving,
            self.cfg.hold_time,
        );
        let ev = match verdict {
            Verdict::None => None,
            // Caught: the swing starts again at rest where the workpiece is held, its velocity
            // as well known as the still point's frames tell it (their σ over the time they
            // have stayed still) — not the prior's, which the frames' noise would turn into a
            // drift while nothing moves.
            Verdict::Caught => {
                let held_for = self.st.still.held_for().max(1e-3);
                let sigma = crate::math::sqrt(obs.position_cov.trace() / 3.0);
                let seen = Seen::at_rest(
                    obs.position,
                    obs.position_var(),
                    pd.angle_std,
                    (sigma / held_for).min(self.cfg.init_vel_std),
                );
                self.initialize_seen(obs, Some(seen), false);
                Some(Event::Initialized)
            }
            // A let-go the swing's gate sees too is the jump fit's (`refit_after_jump`: a fit
            // of the frames on both sides knows the speed the workpiece has reached).
            Verdict::LetGo { .. } if swing.d2.is_nan() || swing.d2 > self.cfg.gate => None,
            // Let go while the swing still explains the frame: the swing starts where the
            // workpiece is now, with the speed and rope a fall from the held point gives
            // (`let_go`; else at rest, the rope's angle as unknown as a new track's), and its
            // first frames are refitted (their acceleration gives the rope's direction).
            Verdict::LetGo { held, held_var } => {
                let seen = let_go(&held, held_var, obs, pd.gravity(), pd.angle_std);
                self.initialize_seen(obs, seen, true);
                Some(Event::Initialized)
            }
        };
        // A catch told on a track a change started is that change's second look (the jump
        // fit or the maneuver test saw it first), not a change of its own.
        let second_look = young_after_change && matches!(verdict, Verdict::Caught);
        self.counters.maneuvers += u64::from(ev.is_some() && !second_look);
        ev
    }
}

/// What a workpiece let go from rest at `held` (variance per axis `held_var`) and first seen
/// away from it at `obs` is doing there. Released from rest, a pendulum first falls along the
/// tangent of its arc: its acceleration is gravity's part across the rope, `g sin θ`, whose
/// direction `â` has the vertical part `−sin θ`, so the frame's displacement `ν` from the held
/// point gives the rope's direction (in the vertical plane of `â`, across it) and the speed
/// reached, `√(2 |ν| g sin θ)` along `â` (`|ν| = a τ² / 2`, `v = a τ`). `None` when `ν` does
/// not point down by more than the frame's σ (not a fall from rest): the swing then starts at
/// rest as a new track's.
/// The uncertainties follow from the frame's σ against `|ν|`: the direction to `σ/|ν|`, the
/// speed to `(σ/2|ν|)(1 + 1/sin θ)` relative (`|ν|` and `a` both), the angles no better than
/// the prior's `angle_std`.
fn let_go(
    held: &Vector3<f64>,
    held_var: f64,
    obs: &BaseObservation,
    gravity: f64,
    angle_std: f64,
) -> Option<Seen> {
    let nu = obs.position - held;
    let n = nu.norm();
    let dir = nu / n;
    let sin_th = -dir.z;
    let sigma = crate::math::sqrt(obs.position_cov.trace() / 3.0 + held_var);
    // Down by more than the frame's σ (a let-go is expected to fall; a frame that does not
    // show it falling is not taken for one).
    if !(n.is_finite() && n > 0.0 && sin_th * n > sigma) {
        return None;
    }
    let speed = crate::math::sqrt(2.0 * n * gravity * sin_th);
    let rope = (-Vector3::z() + dir * dir.z).normalize();
    let rel = sigma / n;
    let angle = (rel / crate::math::sqrt((1.0 - sin_th * sin_th).max(1e-6))).min(angle_std);
    Some(Seen {
        position: obs.position,
        position_var: obs.position_var(),
        velocity: dir * speed,
        velocity_std: speed * rel * (1.5 + 0.5 / sin_th),
        angles: rope_angles(&rope),
        angle_std: [angle; 2],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vsdc::pendulum::rope;

    /// A 0.41 m rope held at 0.7 rad about the base x axis, let go, seen 60 ms later: the
    /// pendulum integrated at 0.1 ms steps. The frame gives back the speed reached and the
    /// rope's angle; a frame that does not fall is not taken for a let-go.
    #[test]
    fn a_let_go_frame_gives_the_speed_reached_and_the_rope() {
        let (g, l, th0, tau): (f64, f64, f64, f64) = (9.80665, 0.41, 0.7, 0.06);
        let pivot = Vector3::new(1.0, 0.2, 2.0);
        let (mut th, mut w) = (th0, 0.0);
        for _ in 0..600 {
            // Semi-implicit Euler at 0.1 ms: ample for 60 ms.
            w -= g / l * crate::math::sin(th) * 1e-4;
            th += w * 1e-4;
        }
        let at = |th: f64| pivot + rope(th, 0.0)[0] * l;
        let obs = BaseObservation {
            source: 0,
            seq: 1,
            capture_time: tau,
            position: at(th),
            position_cov: Matrix3::from_diagonal_element(1e-8),
            rotation: None,
        };
        let seen = let_go(&at(th0), 1e-8, &obs, g, 0.4).expect("a fall");
        let v_true = l * w.abs();
        assert!(
            (seen.velocity.norm() - v_true).abs() < 0.03 * v_true,
            "{} against {v_true}",
            seen.velocity.norm()
        );
        // The direction: along the arc's tangent, toward the bottom.
        let tangent = rope(th, 0.0)[1] * w.signum();
        assert!(seen.velocity.normalize().dot(&tangent) > 0.999);
        // The rope: the angle it was held at, to within what 60 ms of swing moved it.
        assert!((seen.angles[0] - th0).abs() < 0.05, "{:?}", seen.angles);
        assert!(seen.angles[1].abs() < 1e-6);
        assert!(seen.velocity_std > 0.0 && seen.angle_std[0] <= 0.4);
        // Sideways or up, beyond the noise: not a fall from rest.
        let up = BaseObservation {
            position: at(th0) + Vector3::new(0.0, 0.02, 0.005),
            ..obs
        };
        assert!(let_go(&at(th0), 1e-8, &up, g, 0.4).is_none());
    }
}
