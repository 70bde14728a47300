//! What the estimator has learnt, in one value ([`State`]): restored whole by a rewind.

use nalgebra::Vector3;

use super::super::bank::{Bank, Rope};
use super::super::config::MAX_MANEUVER_WINDOW;
use super::super::estimate::BaseObservation;
use super::Snapshot;

/// Most sources (cameras) whose sequence is tracked at once; a new one beyond that replaces
/// the one fused longest ago.
const MAX_SOURCES: usize = 8;

/// A source's last fused measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct SourceSeq {
    id: u32,
    pub(in crate::vsdc) seq: u64,
    pub(in crate::vsdc) capture: f64,
    /// Its position (base frame), to tell another source's exact copy of it.
    position: Vector3<f64>,
}

/// Sequence numbers per source: one source's numbering says nothing about another's, so a
/// second camera (or a stray message with a high number) cannot make the first one's
/// measurements look old.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(in crate::vsdc) struct Sources {
    slots: [Option<SourceSeq>; MAX_SOURCES],
}

impl Sources {
    pub(in crate::vsdc) fn last(&self, id: u32) -> Option<SourceSeq> {
        self.slots.iter().flatten().find(|s| s.id == id).copied()
    }

    /// Whether another source's last fused measurement is this one, bit for bit (capture time
    /// and position): a copy, not a second camera's view — two cameras' frames of one instant
    /// never agree to the last bit.
    pub(in crate::vsdc) fn copied(&self, id: u32, capture: f64, position: &Vector3<f64>) -> bool {
        self.slots
            .iter()
            .flatten()
            .any(|s| s.id != id && s.capture == capture && s.position == *position)
    }

    pub(super) fn record(&mut self, id: u32, seq: u64, capture: f64, position: Vector3<f64>) {
        let entry = Some(SourceSeq {
            id,
            seq,
            capture,
            position,
        });
        let slot = self
            .slots
            .iter()
            .position(|s| s.is_some_and(|s| s.id == id))
            .or_else(|| self.slots.iter().position(Option::is_none))
            .unwrap_or_else(|| {
                // Full: replace the source fused longest ago.
                let mut oldest = 0;
                for (i, s) in self.slots.iter().enumerate() {
                    if let (Some(s), Some(o)) = (s, &self.slots[oldest]) {
                        if s.capture < o.capture {
                            oldest = i;
                        }
                    }
                }
                oldest
            });
        self.slots[slot] = entry;
    }
}

/// Everything the estimator has learnt from the measurements, in one value: the filter at the
/// last fused capture, the hypothesis bank, the refit and outlier state, the sources' sequences
/// and the counters. A rewind (a late measurement put in its place) restores it whole, so the
/// replay runs the code in-order fusion runs; the parameters ([`VsdcConfig`] and the dynamics
/// resolved from it) live beside it in [`TargetEstimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct State {
    /// The posterior at the last fused capture time.
    pub(in crate::vsdc) anchor: Option<Snapshot>,
    /// The last fused measurement of each source.
    pub(in crate::vsdc) sources: Sources,
    /// Consecutive position outliers.
    pub(in crate::vsdc) outliers: u32,
    /// Consecutive orientation outliers.
    pub(in crate::vsdc) rot_outliers: u32,
    /// The pendulum model's hypotheses while it is acquiring.
    pub(in crate::vsdc) bank: Bank,
    /// Capture time of the filter's last (re)start, while its kinematic restart is pending.
    pub(in crate::vsdc) refit_from: Option<f64>,
    /// The fused measurements since `refit_from` (the latest [`FIT_SAMPLES`], capture order):
    /// what the kinematic restart fits.
    pub(in crate::vsdc) fit: [(f64, Vector3<f64>); FIT_SAMPLES],
    pub(in crate::vsdc) fit_len: usize,
    /// The filter already restarted from an interim fit of this window (one whose tilt was still
    /// uncertain); the next restart is the final one.
    pub(in crate::vsdc) fit_interim: bool,
    /// Capture time of the filter's last (re)start.
    pub(in crate::vsdc) track_start: f64,
    /// The track was started by a change of an established track's motion (a maneuver, the
    /// gate's outliers, a catch): the still point's test is armed on it from its first frame.
    pub(in crate::vsdc) after_change: bool,
    /// The last position innovations' Mahalanobis² (capped at the gate), oldest first: the
    /// maneuver test's window.
    pub(in crate::vsdc) nis: [f64; MAX_MANEUVER_WINDOW as usize],
    pub(in crate::vsdc) nis_len: usize,
    /// The track's last fused measurements and the consecutive outliers since, capture order:
    /// what the jump fit fits ([`TargetEstimator::refit_after_jump`]).
    pub(in crate::vsdc) jump: [(f64, Vector3<f64>); JUMP_FIT],
    pub(in crate::vsdc) jump_len: usize,
    /// Of them, the outliers (the last `jump_outliers`).
    pub(in crate::vsdc) jump_outliers: usize,
    /// The still point the swing competes with.
    pub(in crate::vsdc) still: super::still::Still,
    /// The rivals of a jump fit, while they compete.
    pub(in crate::vsdc) rivals: [Option<super::rival::Rival>; super::rival::RIVALS],
    /// The track's frames for the small-swing check.
    pub(in crate::vsdc) harmonic: super::harmonic::Harmonic,
    /// The best-known rope of the tracks so far (`Bank::start`'s remembered hypothesis).
    pub(in crate::vsdc) rope: Option<Rope>,
}

/// The jump fit's frames: [`JUMP_OUTLIERS`] outliers and the two fused frames before them, the
/// fewest a quadratic per axis fits with a residual left to test.
pub(super) const JUMP_FIT: usize = JUMP_OUTLIERS + 2;

/// Consecutive outliers that start the jump fit: two, since the gate's false-alarm probability
/// squared (1e-3² at its 99.9 % quantile) is below the maneuver test's per-frame 1e-5, and one
/// alone is what the gate is for.
pub(super) const JUMP_OUTLIERS: usize = 2;

/// Most measurements a kinematic restart fits besides the current one.
pub(super) const FIT_SAMPLES: usize = 12;

impl State {
    /// Adds a measurement to the fit window, dropping the oldest when it is full.
    pub(super) fn push_fit(&mut self, obs: &BaseObservation) {
        if self.fit_len == FIT_SAMPLES {
            self.fit.copy_within(1.., 0);
            self.fit_len -= 1;
        }
        self.fit[self.fit_len] = (obs.capture_time, obs.position);
        self.fit_len += 1;
    }

    /// A fused measurement: it and the fused one before it are kept, the outliers between
    /// them forgotten.
    pub(super) fn push_fused(&mut self, obs: &BaseObservation) {
        let fused = self.jump_len - self.jump_outliers;
        self.jump_len = 0;
        if fused > 0 {
            self.jump[0] = self.jump[fused - 1];
            self.jump_len = 1;
        }
        self.jump_outliers = 0;
        self.jump[self.jump_len] = (obs.capture_time, obs.position);
        self.jump_len += 1;
    }

    /// A gated-out measurement: one more consecutive outlier, the window's oldest frame dropped
    /// when it is full.
    pub(super) fn push_outlier(&mut self, obs: &BaseObservation) {
        if self.jump_len == JUMP_FIT {
            self.jump.copy_within(1.., 0);
            self.jump_len -= 1;
        }
        self.jump[self.jump_len] = (obs.capture_time, obs.position);
        self.jump_len += 1;
        self.jump_outliers = (self.jump_outliers + 1).min(self.jump_len);
    }

    /// Adds an innovation's Mahalanobis² to the maneuver window of `window` frames; true when
    /// the window is full and its sum exceeds `threshold`.
    pub(super) fn maneuver(&mut self, d2: f64, window: usize, threshold: f64) -> bool {
        if window == 0 {
            return false;
        }
        if self.nis_len == window {
            self.nis.copy_within(1..window, 0);
            self.nis_len -= 1;
        }
        self.nis[self.nis_len] = d2;
        self.nis_len += 1;
        self.nis_len == window && self.nis[..window].iter().sum::<f64>() > threshold
    }

    pub(super) fn empty() -> Self {
        Self {
            anchor: None,
            sources: Sources::default(),
            outliers: 0,
            rot_outliers: 0,
            bank: Bank::closed(),
            refit_from: None,
            fit: [(0.0, Vector3::zeros()); FIT_SAMPLES],
            fit_len: 0,
            fit_interim: false,
            track_start: f64::NEG_INFINITY,
            after_change: false,
            nis: [0.0; MAX_MANEUVER_WINDOW as usize],
            nis_len: 0,
            jump: [(0.0, Vector3::zeros()); JUMP_FIT],
            jump_len: 0,
            jump_outliers: 0,
            rivals: [None; super::rival::RIVALS],
            still: super::still::Still::empty(),
            harmonic: super::harmonic::Harmonic::empty(),
            rope: None,
        }
    }
}
