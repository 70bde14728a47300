//! The kinematic restart: a track's first frames fitted (the swing's phase from their
//! acceleration) and the filter started again from the fit, the frames its prior at rest could
//! not explain included.

use nalgebra::Vector3;

use super::super::estimate::{BaseObservation, Event, Rejection};
use super::super::pendulum::{Pend, PendDyn, Seen};
use super::state::{FIT_SAMPLES, JUMP_FIT, JUMP_OUTLIERS};
use super::{Snapshot, TargetEstimator};

impl TargetEstimator {
    /// A frame the gate rejects while the track waits for its kinematic restart: what the fit
    /// needs, not an outlier. A swing first seen near its turning point accelerates away from
    /// the prior at rest within a frame or two (a 40° swing at 0.8 Hz: 6 cm in 60 ms, Mahalanobis²
    /// 20–40 against the prior), so gating those frames out starved the fit, and the track was
    /// lost before it was ever fitted. The frame goes into the fit window (the fit refuses an
    /// outlier among its samples by its own χ²) and, once the fit's span is reached, the filter
    /// restarts from the fit; `None` when no fit is pending (the frame is then an outlier).
    pub(super) fn refit_past_gate(
        &mut self,
        mut s: Snapshot,
        obs: &BaseObservation,
    ) -> Option<Event> {
        let (pd, t0) = (self.pdyn?, self.st.refit_from?);
        // The fit needs consecutive frames: the last one it holds within `stale_after`.
        let last = self.st.fit[..self.st.fit_len].last()?.0;
        if obs.capture_time - last > self.cfg.stale_after {
            return None;
        }
        let wait = |me: &mut Self| {
            me.st.push_fit(obs);
            me.st
                .sources
                .record(obs.source, obs.seq, obs.capture_time, obs.position);
            Some(Event::Rejected(Rejection::Outlier))
        };
        if obs.capture_time - t0 < self.cfg.kinematic_span || self.st.fit_len < 3 {
            return wait(self);
        }
        let before = s.pend;
        s.pend = match self.kinematic_restart(&pd, obs, t0) {
            Refit::Wait => return wait(self),
            Refit::Refused => {
                self.st.refit_from = None;
                return None;
            }
            Refit::Interim(p) => {
                self.st.push_fit(obs);
                p
            }
            Refit::Fitted(p) => {
                self.st.refit_from = None;
                p
            }
        };
        self.keep_orientation_on_new_rope(&mut s, &before);
        self.st.outliers = 0;
        self.st.push_fused(obs);
        self.anchor_at(s, obs);
        Some(Event::Fused)
    }

    /// A frame the gate rejects on an established track (no kinematic restart pending): when it
    /// is the [`JUMP_OUTLIERS`]th in a row, the target changed what it does (let go, pushed,
    /// caught) — the filter starts again from a fit of those outliers and the two fused frames
    /// before them, as a new track from its first frames does. A workpiece let go from a 40°
    /// hold accelerates at 6 m/s² and leaves a 13 cm view in 0.2 s: the gate's restart after
    /// [`crate::vsdc::VsdcConfig::max_outliers`] frames, from the prior at rest, came after it had
    /// gone, and the estimate then held still while the workpiece swung. The fit refuses what a
    /// quadratic per axis cannot explain (its χ²); `None` then, and the frame is an outlier.
    pub(super) fn refit_after_jump(
        &mut self,
        mut s: Snapshot,
        obs: &BaseObservation,
    ) -> Option<Event> {
        let pd = self.pdyn?;
        // An established track only (as the maneuver test): a young one's outliers are its
        // acquisition's, which the kinematic restart and the gate's restart handle.
        let established = obs.capture_time - self.st.track_start >= self.cfg.hypothesis_window;
        if self.st.refit_from.is_some() || !established {
            return None;
        }
        // Consecutive frames only.
        let st = &mut self.st;
        if st.jump_len > 0 && obs.capture_time - st.jump[st.jump_len - 1].0 > self.cfg.stale_after {
            st.jump_len = 0;
            st.jump_outliers = 0;
        }
        st.push_outlier(obs);
        if st.jump_outliers < JUMP_OUTLIERS || st.jump_len < JUMP_FIT {
            return None;
        }
        // The window, less `obs` (the restart adds it), as the fit window.
        let n = st.jump_len - 1;
        let t0 = st.jump[0].0;
        let (fit, jump) = (&mut st.fit, &st.jump);
        fit[..n].copy_from_slice(&jump[..n]);
        st.fit_len = n;
        st.fit_interim = false;
        let before = s.pend;
        s.pend = match self.kinematic_restart(&pd, obs, t0) {
            Refit::Fitted(p) => p,
            Refit::Interim(p) => {
                // The rest of the acquisition as a new track's: more frames, a final fit.
                self.st.refit_from = Some(t0);
                self.st.push_fit(obs);
                p
            }
            Refit::Wait | Refit::Refused => {
                self.st.fit_len = 0;
                self.st.fit_interim = false;
                return None;
            }
        };
        self.keep_orientation_on_new_rope(&mut s, &before);
        let st = &mut self.st;
        st.outliers = 0;
        st.nis_len = 0;
        st.track_start = t0;
        st.after_change = true;
        st.jump_len = 0;
        st.jump_outliers = 0;
        st.push_fused(obs);
        self.start_rivals(&pd, obs, &before);
        self.counters.maneuvers += 1;
        self.counters.restarts += 1;
        self.anchor_at(s, obs);
        Some(Event::Initialized)
    }

    /// The pendulum filter started again from the measurements since its (re)start (the fit
    /// window) and `obs`, fitted by [`Seen::fit`]: the swing's phase from the
    /// measured acceleration instead of a prior at rest. The bank restarts from the same fit.
    /// Returns the state at `obs`'s capture time, or `None` when the fit is refused.
    pub(super) fn kinematic_restart(
        &mut self,
        pd: &PendDyn,
        obs: &BaseObservation,
        t0: f64,
    ) -> Refit {
        let mut samples = [(0.0, Vector3::zeros()); FIT_SAMPLES + 1];
        let n = self.st.fit_len;
        samples[..n].copy_from_slice(&self.st.fit[..n]);
        samples[n] = (obs.capture_time, obs.position);
        let n = n + 1;
        let Some((tm, mut seen)) = Seen::fit(
            &samples[..n],
            &obs.position_var(),
            pd.gravity(),
            self.cfg.gate,
        ) else {
            return Refit::Refused;
        };
        // A tilt still too uncertain to tell (a noisy camera's few frames): the filter starts
        // from this fit now (the swing's phase and velocity cannot wait: a target leaving the
        // view gives no more frames), and once more, finally, when more frames have told the
        // tilt — while the window has room and the span stays short enough for the fit's
        // constant acceleration.
        let interim = seen.angle_std[0] > TILT_STD_TARGET
            && n < FIT_SAMPLES
            && obs.capture_time - t0 < MAX_SPAN_FACTOR * self.cfg.kinematic_span;
        if interim && self.st.fit_interim {
            return Refit::Wait;
        }
        // The fit's angle is the rope's only to the workpiece's offset along it.
        for a in seen.angle_std.iter_mut() {
            *a = a.max(KINEMATIC_ANGLE_FLOOR);
        }
        let cfg = self.cfg;
        let rope = self.st.rope;
        let pend = match self.st.bank.start(pd, &cfg, &seen, tm, rope.as_ref()) {
            Some(_) => {
                self.st.bank.advance(pd, &cfg, obs.capture_time);
                self.st.bank.best()
            }
            None => {
                let mut p = pd.start_at(&seen, pd.omega, pd.omega_std, pd.length, pd.length_std);
                pd.predict(&mut p, obs.capture_time - tm, cfg.max_substep);
                Some(p)
            }
        };
        match pend {
            Some(mut p) => {
                pd.clamp(&mut p.x);
                if interim {
                    self.st.fit_interim = true;
                    Refit::Interim(p)
                } else {
                    Refit::Fitted(p)
                }
            }
            None => Refit::Refused,
        }
    }
}

/// What a kinematic restart's attempt gave. Returned by value and consumed at once (the core
/// does not allocate, so the filter's state is not boxed).
#[allow(clippy::large_enum_variant)]
pub(super) enum Refit {
    /// The filter restarted from the fit, finally.
    Fitted(Pend),
    /// The filter restarted from a fit whose tilt is still uncertain; the window goes on for
    /// the final one.
    Interim(Pend),
    /// The fit wants more frames (after an interim restart).
    Wait,
    /// The fit refused its samples (an outlier among them, a degenerate spread).
    Refused,
}

/// The tilt's standard deviation a fit waits for (rad), while it can. A tuned value, not a
/// derived one: picked from 0.05, 0.1 and 0.2 on the suite's seeds 1001–1048 (0.2 changes
/// nothing, 0.05 is within a run of 0.1), then checked on 2001–2048 (`docs/estimator.md`).
const TILT_STD_TARGET: f64 = 0.1;

/// The longest a fit waits for it, in `kinematic_span`s (0.33 s, a radian of a 0.5 Hz swing's
/// phase, over which the fit's constant acceleration still fits: its χ² refuses it otherwise).
/// Not varied.
const MAX_SPAN_FACTOR: f64 = 2.0;

/// Smallest angle uncertainty of a kinematic restart (rad): the direction of `a − g` is the
/// rope's only up to the workpiece's own geometry.
const KINEMATIC_ANGLE_FLOOR: f64 = 0.05;
