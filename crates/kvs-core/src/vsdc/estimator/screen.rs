//! The checks a measurement passes before it is fused: on its own and against the clock at
//! its arrival, then against what was fused before it (its source's sequence, the filter's
//! capture time).

use super::super::estimate::{BaseObservation, Rejection};
use super::{valid_covariance, TargetEstimator};

impl TargetEstimator {
    /// Checks a measurement on its own and against the clock at its arrival.
    pub(super) fn screen_arrival(&self, obs: &BaseObservation) -> Result<(), Rejection> {
        let finite = obs.capture_time.is_finite()
            && obs.position.iter().all(|v| v.is_finite())
            && valid_covariance(&obs.position_cov)
            && obs.rotation.is_none_or(|r| r.iter().all(|v| v.is_finite()));
        if !finite {
            return Err(Rejection::NonFinite);
        }
        if obs
            .rotation
            .is_some_and(|r| crate::so3::orthonormalize(&r, 1e-6).is_none())
        {
            return Err(Rejection::BadRotation);
        }
        if obs.capture_time > self.now.t + self.cfg.future_tolerance {
            return Err(Rejection::Future);
        }
        if self.now.t - obs.capture_time > self.cfg.max_latency {
            return Err(Rejection::TooOld);
        }
        Ok(())
    }

    /// Checks a measurement against the last fused one: its source's last (same sequence number
    /// or capture time: a duplicate) and the filter's capture time (before it: out of order).
    /// Another source's frame at the same capture time (a synchronised camera) is fused, unless
    /// it is that frame bit for bit (a copy: fusing it would count one view twice).
    pub(super) fn screen_order(&self, obs: &BaseObservation) -> Result<(), Rejection> {
        if let Some(a) = &self.st.anchor {
            let last = self.st.sources.last(obs.source);
            if last.is_some_and(|l| l.seq == obs.seq || l.capture == obs.capture_time)
                || self
                    .st
                    .sources
                    .copied(obs.source, obs.capture_time, &obs.position)
            {
                return Err(Rejection::Duplicate);
            }
            // A lower sequence number with a newer capture time is a restarted source (its
            // numbering began again), not a stale message: the capture time decides.
            let replayed = last.is_some_and(|l| obs.seq < l.seq && obs.capture_time <= l.capture);
            if obs.capture_time < a.t || replayed {
                return Err(Rejection::OutOfOrder);
            }
        }
        Ok(())
    }
}
