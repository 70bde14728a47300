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
//! starts again at rest there with a new track's angle uncertainty, and its first frames are
//! refitted. A let-go the swing's gate sees as well is left to the jump fit, which fits the
//! frames on both sides and so knows the speed already reached.

use nalgebra::{Matrix3, Vector3};

use super::super::bank::PRUNE_NATS;
use super::super::estimate::{BaseObservation, Event};
use super::super::pendulum::{PendDyn, PendInnovation};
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
    /// A workpiece held still for the hold time moved: let go.
    LetGo,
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
                Verdict::LetGo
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
        hold_time > 0.0 && self.t - self.since >= hold_time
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
        let verdict = self.st.still.score(
            obs,
            &swing.predicted,
            &swing.s_inv,
            q,
            self.cfg.gate,
            armed && moving,
            self.cfg.hold_time,
        );
        let ev = match verdict {
            Verdict::None => None,
            Verdict::Caught => {
                self.initialize(obs, false);
                Some(Event::Initialized)
            }
            // A let-go the swing's gate sees too is the jump fit's (`refit_after_jump`: a fit
            // of the frames on both sides knows the speed the workpiece has reached).
            Verdict::LetGo if swing.d2.is_nan() || swing.d2 > self.cfg.gate => None,
            // Let go while the swing still explains the frame: the swing starts at rest where
            // the workpiece is now, the rope's angle as unknown as a new track's (stillness
            // said nothing of it), and its first frames are refitted (their acceleration gives
            // the rope's direction).
            Verdict::LetGo => {
                self.initialize(obs, true);
                Some(Event::Initialized)
            }
        };
        self.counters.maneuvers += u64::from(ev.is_some());
        ev
    }
}
