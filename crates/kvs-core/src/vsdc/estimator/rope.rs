//! The rope remembered past a track's end (`VsdcConfig::rope_memory`): a push, a catch or a
//! release changes the swing, not the rope, and a restarted track's bank hangs one hypothesis
//! from the pivot, length and frequency the last good track knew (`bank::Rope`).

use super::super::bank::Rope;
use super::super::estimate::BaseObservation;
use super::{Snapshot, TargetEstimator};

impl TargetEstimator {
    /// Remembers the rope of an established track (the bank closed, no fit pending) when its
    /// pivot is known better than the remembered one's, grown by its drift since: the rope a
    /// restart's bank hangs one hypothesis from. A held workpiece's track never knew its rope
    /// (its pivot is the prior's, tens of centimetres uncertain) and keeps the swing's.
    pub(super) fn remember_rope(&mut self, s: &Snapshot, obs: &BaseObservation) {
        let Some(pd) = self.pdyn.filter(|_| self.cfg.rope_memory) else {
            return;
        };
        let established = obs.capture_time - self.st.track_start >= self.cfg.hypothesis_window;
        if !established || self.st.bank.alive() > 0 || self.st.refit_from.is_some() {
            return;
        }
        let rope = Rope::of(&s.pend, obs.capture_time);
        let t = obs.capture_time;
        if self
            .st
            .rope
            .is_none_or(|r| rope.pivot_var(&pd, t) <= r.pivot_var(&pd, t))
        {
            self.st.rope = Some(rope);
        }
    }
}
