//! The law stage of a tick: the look-at task's aim, the law's command in Approach and Track,
//! the hold and the search otherwise, the engagement blend.

use nalgebra::Vector3;

use super::look_at::look_at;
use super::modes::{self, ActiveLaw, Mode};
use super::{Controller, Input, V};
use crate::kinematics::frame_pose;
use crate::kvs::{LawReport, TargetMotion};
use crate::spatial::Transform;

/// What the law stage produced.
pub(super) struct Command<const N: usize> {
    pub(super) qd: V<N>,
    pub(super) report: LawReport,
    pub(super) law: ActiveLaw,
}

impl<const N: usize> Controller<N> {
    /// The look-at task in Approach (and re-acquisition; Track is within `track_enter`, inside
    /// `near`): turns `target`'s orientation to point the eye-in-hand camera, and returns the
    /// point the pose law turns the tool about, blended from the tool point to the camera with
    /// the task's weight ([`crate::kvs::pose_law_about`]). `None`: no camera, or the task is
    /// off here.
    pub(super) fn aim(&self, target: &mut TargetMotion, tool: &Transform) -> Option<Vector3<f64>> {
        let (frame, mount) = self.camera?;
        let w = self
            .cfg
            .look_at
            .weight((target.pose.trans - tool.trans).norm());
        if !(w > 0.0 && self.mode == Mode::Approach) {
            return None;
        }
        let cam = frame_pose(&self.model, &self.data, frame).compose(&mount);
        *target = look_at(target, &cam, tool, w);
        Some(tool.trans + (cam.trans - tool.trans) * w)
    }

    /// The KVS law in Approach and Track, the hold law otherwise, blended in after engagement;
    /// a non-finite command (a degenerate estimate) is replaced by a hold.
    pub(super) fn command(
        &mut self,
        inp: &Input<N>,
        target: &TargetMotion,
        pivot: Option<&Vector3<f64>>,
        plan_drives: bool,
    ) -> Command<N> {
        let m = self.cfg.modes;
        let mut qd = V::<N>::zeros();
        let mut report = LawReport::default();
        let law = if matches!(self.mode, Mode::Approach | Mode::Track) {
            // While a plan drives J1..J3 (or they rest for it), the wrist's feedforward is taken
            // against their references (last tick's), not the tailored J1..J3 command.
            let plan_rates = plan_drives.then_some(self.dsc.qd);
            report = self.law.command(
                &self.model,
                &self.data,
                &self.cfg.gains,
                target,
                &inp.q,
                plan_rates.as_ref(),
                pivot,
                &mut qd,
            );
            self.law.active()
        } else {
            ActiveLaw::Hold
        };
        let hold = (self.q_hold - inp.q) * m.hold_gain;
        let mut law = law;
        if law == ActiveLaw::Hold {
            qd = match self.hold_entry {
                Some((t0, from)) => modes::hold_blend(&m, inp.t - t0, &from, &hold),
                None => hold,
            };
            if let (true, Some(camera)) = (self.searching(), self.camera) {
                let settle = 2.0 * m.stop_time;
                let (model, data) = (&self.model, &self.data);
                let search = &self.cfg.search;
                if let Some((qs, w)) = self
                    .search
                    .command(search, model, data, camera, inp.t, settle, &inp.q)
                {
                    if w > 0.0 {
                        qd = qd * (1.0 - w) + qs * w;
                        law = ActiveLaw::Search;
                    }
                }
            } else {
                self.search.stop();
            }
        } else {
            self.search.stop();
            qd = modes::engage_blend(self.ramp, inp.t - self.engaged_at, &qd, &hold);
        }
        if !qd.iter().all(|x| x.is_finite()) {
            // A degenerate estimate must not reach the motors: hold instead.
            self.enter_hold(Mode::Hold);
            qd = (self.q_hold - inp.q) * m.hold_gain;
        }
        Command { qd, report, law }
    }

    /// Engaged without an estimate: the search may run ([`super::SearchConfig`]).
    pub(super) fn searching(&self) -> bool {
        self.engaged && matches!(self.mode, Mode::Idle | Mode::Hold)
    }
}
