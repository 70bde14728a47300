//! The rivals of a jump fit: after a change of motion three explanations of the frames compete —
//! the workpiece let go onto another swing (the jump fit, [`TargetEstimator::refit_after_jump`]:
//! a new track from its frames), caught and held (at rest where it was last seen), or pushed
//! (the same rope — pivot, length, frequency — with its swing's angles and rates free again). A
//! fit across a catch is a fit of a deceleration that has stopped; the prior at rest across a
//! release never moves; a new track after a push relearns over seconds the slow rope it knew.
//! Each scores every frame by its innovation's Gaussian log-likelihood (capped at the gate, as
//! the bank's hypotheses are, so one outlier cannot decide); a rival replaces the track once it
//! leads by [`SWITCH_NATS`], and is dropped once [`PRUNE_NATS`] behind or after the bank's
//! window.

use super::super::bank::{Bank, PRUNE_NATS, SWITCH_NATS};
use super::super::estimate::{BaseObservation, Event};
use super::super::pendulum::{Pend, PendDyn, PendInnovation};
use super::{Snapshot, TargetEstimator};

/// The rival filter and its score against the track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct Rival {
    pend: Pend,
    /// Capture time of the last frame it fused.
    t: f64,
    started: f64,
    /// Its log-likelihood minus the track's over the frames since it started (nats).
    lead: f64,
    /// Started from the small-swing check's fit (`harmonic`), not by a jump.
    from_fit: bool,
}

impl Rival {
    /// How far it must lead to take over (nats): a jump's rivals, [`SWITCH_NATS`] (the frames
    /// already left the track's gate); the small-swing check's, which challenges a track whose
    /// frames all passed, the odds of the still point's test, [`PRUNE_NATS`] (1e5 to 1).
    fn margin(&self) -> f64 {
        if self.from_fit {
            PRUNE_NATS
        } else {
            SWITCH_NATS
        }
    }

    /// A rival from the small-swing check's fit: `pend` at `t`, the capture time of the last
    /// frame the fit holds.
    pub(super) fn from_fit(pend: Pend, t: f64) -> Self {
        Self {
            pend,
            t,
            started: t,
            lead: 0.0,
            from_fit: true,
        }
    }
}

/// How many rivals a jump starts.
pub(super) const RIVALS: usize = 2;

impl TargetEstimator {
    /// Starts the rivals at `obs`: hanging at rest where it was seen (the prior's frequency),
    /// and `old` — the track before the jump, at `obs`'s time — with its swing's angles and
    /// rates as uncertain as a new track's (the prior's arc and `init_vel_std`, in metres on
    /// its rope) and `obs` fused.
    pub(super) fn start_rivals(&mut self, pd: &PendDyn, obs: &BaseObservation, old: &Pend) {
        let rest = pd.start(&obs.position, &obs.position_var(), self.cfg.init_vel_std);
        let mut pushed = *old;
        let l = pushed.x[7].max(1e-3);
        let angle = pd.angle_std * (pd.length / l).min(1.0);
        let rate = self.cfg.init_vel_std / l;
        for (k, v) in [(0, angle), (1, rate), (2, angle), (3, rate)] {
            pushed.p[(k, k)] += v * v;
        }
        pd.fuse(
            &mut pushed,
            &obs.position,
            &obs.position_cov,
            self.cfg.update_iterations,
        );
        let start = |pend| {
            Some(Rival {
                pend,
                t: obs.capture_time,
                started: obs.capture_time,
                lead: 0.0,
                from_fit: false,
            })
        };
        self.st.rivals = [start(rest), start(pushed)];
    }

    /// Scores `obs` in each rival against the track's prediction `s` (its log-likelihood
    /// `track_ll`) and fuses it there; when one leads clearly it becomes the track and `obs` is
    /// fused as its frame (`Some(Event::Initialized)`).
    pub(super) fn score_rivals(
        &mut self,
        s: &mut Snapshot,
        obs: &BaseObservation,
        track_ll: Option<f64>,
    ) -> Option<Event> {
        let pd = self.pdyn?;
        for slot in 0..RIVALS {
            let Some(mut rv) = self.st.rivals[slot] else {
                continue;
            };
            if obs.capture_time < rv.t {
                continue;
            }
            pd.predict(&mut rv.pend, obs.capture_time - rv.t, self.cfg.max_substep);
            let r = obs.position_cov;
            let ll = PendInnovation::of(&rv.pend, &obs.position, &r)
                .and_then(|i| i.log_likelihood(self.cfg.gate));
            let (Some(ll), Some(track_ll)) = (ll, track_ll) else {
                self.st.rivals[slot] = None;
                continue;
            };
            rv.lead += ll - track_ll;
            pd.fuse(&mut rv.pend, &obs.position, &r, self.cfg.update_iterations);
            rv.t = obs.capture_time;
            let expired = obs.capture_time - rv.started >= self.cfg.hypothesis_window;
            self.st.rivals[slot] = (rv.lead > -PRUNE_NATS && !expired).then_some(rv);
        }
        // The leader takes over once it leads the track and every other rival clearly.
        let leads = self
            .st
            .rivals
            .map(|r| r.map_or(f64::NEG_INFINITY, |r| r.lead));
        let best = (0..RIVALS).max_by(|&a, &b| leads[a].total_cmp(&leads[b]))?;
        let runner_up = (0..RIVALS)
            .filter(|&j| j != best)
            .map(|j| leads[j])
            .fold(0.0f64, f64::max);
        let rv = self.st.rivals[best].filter(|r| r.lead > runner_up + r.margin())?;
        // The leader becomes the track and the track a rival in its place, the leads rebased on
        // the new track: the competition goes on until the window closes (a catch's last
        // frames of deceleration can favour the swing that a still workpiece then disowns).
        let mut displaced = s.pend;
        pd.fuse(
            &mut displaced,
            &obs.position,
            &obs.position_cov,
            self.cfg.update_iterations,
        );
        let before = s.pend;
        s.pend = rv.pend;
        s.t = obs.capture_time;
        self.keep_orientation_on_new_rope(s, &before);
        let st = &mut self.st;
        for (j, slot) in st.rivals.iter_mut().enumerate() {
            *slot = match j == best {
                true => Some(Rival {
                    pend: displaced,
                    t: obs.capture_time,
                    started: rv.started,
                    lead: -rv.lead,
                    from_fit: false,
                }),
                false => slot.map(|r| Rival {
                    lead: r.lead - rv.lead,
                    ..r
                }),
            };
        }
        st.bank = Bank::closed();
        st.refit_from = None;
        st.fit_len = 0;
        st.fit_interim = false;
        st.outliers = 0;
        st.nis_len = 0;
        st.push_fused(obs);
        self.counters.restarts += 1;
        self.counters.swing_fits += u64::from(rv.from_fit);
        self.anchor_at(*s, obs);
        Some(Event::Initialized)
    }
}
