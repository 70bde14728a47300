//! The latency-compensating estimator on base-frame measurements; its history of the last fused
//! measurements (a late one from another camera fused in capture order) is in `history`.

mod harmonic;
mod history;
mod output;
mod refit;
mod rival;
mod rope;
mod screen;
mod state;
mod still;
mod twin;

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::axis::{fuse_axis, init_axis, Axis, AxisDyn, Md, Vd};
use super::config::VsdcConfig;
use super::estimate::{
    valid_covariance, BaseObservation, Counters, Event, Innovation, Rejection, Status,
};
use super::orientation::Orient;
use super::pendulum::{rope_frame, Mp, Pend, PendDyn, PendInnovation, Seen, Vp};
use crate::so3::{rotation_exp, rotation_log};
use crate::FieldError;
use history::History;
use state::State;

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Snapshot {
    pub(super) t: f64,
    pub(super) axes: [Axis; 3],
    pub(super) orient: Orient,
    pub(super) pend: Pend,
    /// The direct orientation filter beside the rope frame's (`twin`).
    pub(super) twin: twin::Twin,
}

/// The level of [`TargetEstimator::innovations_consistent`]'s χ² test: a consistent track's
/// window fails it on 5 % of its frames.
const CONSISTENCY_LEVEL: f64 = 0.05;

/// `Copy`, so a caller can snapshot it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetEstimator {
    pub(super) cfg: VsdcConfig,
    pub(super) dynm: AxisDyn,
    pub(super) odyn: Option<AxisDyn>,
    /// The chart dynamics of the direct orientation filter beside the rope frame's.
    pub(super) tdyn: Option<AxisDyn>,
    pub(super) pdyn: Option<PendDyn>,
    /// What the measurements taught it.
    pub(super) st: State,
    /// The estimate at the current time: [`State::anchor`] propagated.
    pub(super) now: Snapshot,
    pub(super) status: Status,
    /// The estimator's time when a measurement was last fused (its arrival, not its capture:
    /// `Coasting` says the frames stopped, whatever their latency).
    pub(super) fused_at: f64,
    /// The measurements that reached the gate lately and the state before each, for fusing a
    /// late one in its place.
    pub(super) history: History,
    pub(super) innovation: Innovation,
    pub(super) event: Event,
    /// Counts since construction (a rewind takes out what the replayed measurements counted
    /// and puts in what they count again).
    pub(super) counters: Counters,
    /// The maneuver test's threshold: the χ² quantile of `3 × maneuver_window` dof at
    /// `maneuver_false_alarm`.
    pub(super) maneuver_threshold: f64,
    /// The same window's 95 % quantile ([`Self::innovations_consistent`]).
    pub(super) consistency_threshold: f64,
}

impl TargetEstimator {
    /// Builds an estimator; the configuration is validated.
    pub fn new(cfg: VsdcConfig) -> Result<Self, FieldError> {
        cfg.validate()?;
        let axis = Axis {
            x: Vd::zeros(),
            p: Md::zeros(),
        };
        Ok(Self {
            cfg,
            dynm: AxisDyn::new(&cfg.model),
            odyn: cfg
                .orientation
                .filter(|o| !(o.rope && PendDyn::new(&cfg.model).is_some()))
                .and_then(|o| o.swing)
                .map(|m| AxisDyn::new(&m)),
            tdyn: cfg
                .orientation
                .filter(|o| o.rope && o.choose && PendDyn::new(&cfg.model).is_some())
                .and_then(|o| o.swing)
                .map(|m| AxisDyn::new(&m)),
            pdyn: PendDyn::new(&cfg.model),
            st: State::empty(),
            now: Snapshot {
                t: f64::NEG_INFINITY,
                axes: [axis; 3],
                orient: Orient::identity(),
                pend: Pend {
                    x: Vp::zeros(),
                    p: Mp::zeros(),
                },
                twin: twin::Twin::idle(),
            },
            status: Status::Uninitialized,
            fused_at: f64::NEG_INFINITY,
            history: Default::default(),
            innovation: Innovation::default(),
            event: Event::None,
            counters: Counters::default(),
            maneuver_threshold: crate::math::chi2_upper_quantile(
                3.0 * cfg.maneuver_window.max(1) as f64,
                cfg.maneuver_false_alarm,
            ),
            consistency_threshold: crate::math::chi2_upper_quantile(
                3.0 * cfg.maneuver_window.max(1) as f64,
                CONSISTENCY_LEVEL,
            ),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &VsdcConfig {
        &self.cfg
    }

    /// Forgets every measurement (counters are kept).
    pub fn reset(&mut self) {
        self.st = State::empty();
        self.status = Status::Uninitialized;
        self.fused_at = f64::NEG_INFINITY;
        self.history = Default::default();
    }

    /// Advances the estimate to time `t` (s). Call once per control tick, before
    /// [`Self::update`] for a measurement that arrived this tick. A `t` earlier than the current
    /// time, or not finite, is ignored. Clears the tick's [`Estimate::event`](crate::vsdc::Estimate::event).
    pub fn predict(&mut self, t: f64) {
        self.event = Event::None;
        if !t.is_finite() {
            return;
        }
        if self.st.anchor.is_none() {
            self.now.t = t;
            return;
        }
        let dt = t - self.now.t;
        if dt > 0.0 {
            self.propagate_now(dt);
            self.now.t = t;
        }
        self.refresh_status();
    }

    fn propagate(&self, s: &mut Snapshot, dt: f64) {
        self.propagate_with(s, dt, true);
    }

    /// [`Self::propagate`], the direct orientation filter beside the rope frame's only when
    /// `twin` (it is scored at every frame, so the anchor always moves it; see `propagate_now`).
    fn propagate_with(&self, s: &mut Snapshot, dt: f64, twin: bool) {
        match &self.pdyn {
            Some(pd) => pd.predict_with(&mut s.pend, dt, self.cfg.max_substep, self.held()),
            None => {
                for ax in s.axes.iter_mut() {
                    self.dynm.predict(ax, dt, self.cfg.max_substep);
                }
            }
        }
        if let Some(o) = &self.cfg.orientation {
            match &self.odyn {
                Some(od) => {
                    for ax in s.orient.chart.iter_mut() {
                        od.predict(ax, dt, self.cfg.max_substep);
                    }
                    s.orient.sync();
                }
                None if self.rope_mode() => s.orient.predict(dt, o.twist_psd),
                None => s.orient.predict(dt, o.ang_accel_psd),
            }
        }
        if let (Some(td), true) = (&self.tdyn, twin) {
            s.twin.predict(td, dt, self.cfg.max_substep);
        }
        s.t += dt;
    }

    /// The still point holds the workpiece (`estimator::still`): the swing is predicted, and
    /// its acceleration reported, without gravity's pull.
    fn held(&self) -> bool {
        self.st.still.holds(self.cfg.hold_time)
    }

    /// The tick's prediction. The direct orientation filter moves only while the estimate has
    /// a share of it: otherwise nothing reads the current one, and every fused frame derives the
    /// current state again from the anchor, which moves it.
    fn propagate_now(&mut self, dt: f64) {
        let mut s = self.now;
        let twin = s.twin.in_use();
        self.propagate_with(&mut s, dt, twin);
        self.now = s;
    }

    fn refresh_status(&mut self) {
        if let Some(a) = &self.st.anchor {
            // Lost: the information is too old (from its capture); coasting: none has arrived
            // for a while (a 30 Hz camera 90 ms late is not coasting between its frames).
            let age = self.now.t - a.t;
            self.status = if age > self.cfg.restart_after {
                Status::Lost
            } else if self.now.t - self.fused_at > self.cfg.stale_after {
                Status::Coasting
            } else {
                Status::Tracking
            };
        }
    }

    /// Fuses a base-frame measurement taken at `obs.capture_time` and re-propagates to the
    /// current time (call [`Self::predict`] for the current tick first). Returns what happened,
    /// which is also in [`Estimate::event`](crate::vsdc::Estimate::event). A rotation within
    /// [`VsdcConfig::rotation_tolerance`] of one is re-orthonormalised first; one that is not is
    /// rejected ([`Rejection::BadRotation`]).
    pub fn update(&mut self, obs: &BaseObservation) -> Event {
        let mut obs = *obs;
        let ev = match obs.rotation.map(|r| {
            crate::so3::orthonormalize(&r, self.cfg.rotation_tolerance)
                .ok_or(Rejection::BadRotation)
        }) {
            Some(Err(r))
                if obs
                    .rotation
                    .is_some_and(|m| m.iter().all(|x| x.is_finite())) =>
            {
                self.counters.reject(r);
                Event::Rejected(r)
            }
            Some(Ok(r)) => {
                obs.rotation = Some(r);
                self.fuse_in_order(&obs)
            }
            _ => self.fuse_in_order(&obs),
        };
        self.event = ev;
        self.refresh_status();
        ev
    }

    /// A measurement captured after the last fused one is fused now; one captured before it is
    /// put in its place when the history reaches back to it (see [`History`]), else it is
    /// rejected as out of order.
    fn fuse_in_order(&mut self, obs: &BaseObservation) -> Event {
        if let Err(r) = self.screen_arrival(obs) {
            self.counters.reject(r);
            return Event::Rejected(r);
        }
        if self
            .history
            .last()
            .is_some_and(|l| history::precedes(obs, l))
        {
            if let Some(ev) = self.fuse_late(obs) {
                return ev;
            }
        }
        self.fuse_recorded(obs)
    }

    /// The current estimate again from the anchor (after a rewind and replay).
    fn repropagate_now(&mut self) {
        if let Some(a) = self.st.anchor {
            let t = self.now.t.max(a.t);
            let mut s = a;
            self.propagate(&mut s, t - a.t);
            s.t = t;
            self.now = s;
        }
    }

    pub(super) fn update_inner(&mut self, obs: &BaseObservation) -> Event {
        let ev = self.update_track(obs);
        // A restart of any kind (a fit, a rival, the still point) replaces the swing, which the
        // rope frame follows and the direct orientation filter does not: its evidence starts over.
        if ev == Event::Initialized {
            for s in self.st.anchor.iter_mut().chain([&mut self.now]) {
                s.twin.favour_rope();
            }
        }
        ev
    }

    fn update_track(&mut self, obs: &BaseObservation) -> Event {
        if let Err(r) = self.screen_order(obs) {
            return Event::Rejected(r);
        }
        // A long gap alone does not restart the filter: its prediction may still hold (a
        // pendulum coasts well through a second without frames). The measurement after the gap
        // is gated against the prediction, and only one that fails restarts it.
        let (restart, after_gap) = match &self.st.anchor {
            None => (true, false),
            Some(a) => (
                self.st.outliers >= self.cfg.max_outliers,
                obs.capture_time - a.t > self.cfg.restart_after,
            ),
        };
        if restart {
            // A first track is refitted from its first measurements, and so is one that
            // replaces a track younger than the bank's window (an acquisition that failed); a
            // restart of an older track after repeated outliers is not (the target changed what
            // it does — stopped, was moved — and the prior at rest is the better guess than a
            // fit across that change).
            let fresh = self.st.anchor.is_none()
                || obs.capture_time - self.st.track_start < self.cfg.hypothesis_window;
            self.initialize(obs, fresh);
            return Event::Initialized;
        }
        let Some(anchor) = self.st.anchor else {
            return Event::None;
        };
        let mut s = anchor;
        self.propagate(&mut s, obs.capture_time - anchor.t);
        s.t = obs.capture_time;
        // Innovations and gates.
        let mut nu = Vector3::zeros();
        let mut d2 = 0.0;
        // Pendulum: the full 3×3 innovation covariance and the Kalman gain (10×3).
        let mut pend_gated = false;
        let mut banked = None;
        // The track's innovation, once: the gate's, the rivals' and the still point's.
        let mut track = None;
        if let Some(pd) = &self.pdyn {
            track = PendInnovation::of(&s.pend, &obs.position, &obs.position_cov);
            (nu, d2) = match &track {
                Some(i) => (i.nu, i.d2),
                None => (obs.position - PendDyn::kinematics(&s.pend.x)[0], 0.0),
            };
            pend_gated = true;
            // While the bank is open, every hypothesis scores the measurement before the gate
            // judges it, and the gate judges it against the hypothesis the estimate follows
            // after that scoring: a frame the old leader cannot explain but another hypothesis
            // can moves the estimate to that one instead of being thrown away. The rivals of a
            // jump fit score it against the track's prediction before the bank moves it.
            let track_ll = track.and_then(|i| i.log_likelihood(self.cfg.gate));
            banked = self.st.bank.fuse(pd, &self.cfg, obs, self.held());
            if let Some((_, _, d2b)) = banked {
                d2 = d2b;
            }
            if let Some(ev) = self.score_rivals(&mut s, obs, track_ll) {
                return ev;
            }
        } else {
            for k in 0..3 {
                nu[k] = obs.position[k] - s.axes[k].x[0];
                d2 += nu[k] * nu[k] / (s.axes[k].p[(0, 0)] + obs.position_cov[(k, k)]);
            }
        }
        let (mut rnu, mut rd2, mut s_inv) = (Vector3::zeros(), 0.0, Matrix3::zeros());
        let mut rope_ll = f64::NEG_INFINITY;
        let orient_cfg = self.cfg.orientation;
        let use_rot = match (orient_cfg, obs.rotation) {
            (Some(o), Some(rm)) => {
                let r2 = o.meas_std * o.meas_std;
                if self.odyn.is_some() {
                    // Chart coordinates of the measurement, against the chart estimate.
                    let phi_m = rotation_log(&(rm * s.orient.r_ref.transpose()));
                    rnu = phi_m - s.orient.phi();
                    for k in 0..3 {
                        rd2 += rnu[k] * rnu[k] / (s.orient.chart[k].p[(0, 0)] + r2);
                    }
                } else {
                    // On the rope: the measured rotation in the rope frame of the prediction,
                    // its noise grown by the rope angles' uncertainty.
                    let (rm, r2) = match self.rope_mode() {
                        true => (
                            rope_frame(&s.pend.x).0.transpose() * rm,
                            r2 + s.pend.p[(0, 0)].max(s.pend.p[(2, 2)]),
                        ),
                        false => (rm, r2),
                    };
                    rnu = rotation_log(&(rm * s.orient.r.transpose()));
                    let sm =
                        s.orient.p.fixed_view::<3, 3>(0, 0).into_owned() + Matrix3::identity() * r2;
                    s_inv = sm.try_inverse().unwrap_or_else(Matrix3::zeros);
                    rd2 = (rnu.transpose() * s_inv * rnu)[0];
                    if self.rope_mode() {
                        let pa = nalgebra::Matrix2::new(
                            s.pend.p[(0, 0)],
                            s.pend.p[(0, 2)],
                            s.pend.p[(2, 0)],
                            s.pend.p[(2, 2)],
                        );
                        let pt = s.orient.p.fixed_view::<3, 3>(0, 0).into_owned();
                        let rope = rope_frame(&s.pend.x).0;
                        rope_ll = twin::rope_log_likelihood(
                            &rnu,
                            &pt,
                            &pa,
                            &rope,
                            o.meas_std * o.meas_std,
                            o.gate,
                        );
                    }
                }
                true
            }
            _ => false,
        };
        self.innovation = Innovation {
            capture_time: obs.capture_time,
            seq: obs.seq,
            position: nu,
            orientation: rnu,
            d2_position: d2,
            d2_orientation: rd2,
        };
        // The maneuver test, on every innovation the gate judged (an outlier counts as the gate).
        // Armed once the bank has closed: an acquiring filter's innovations are its prior's.
        // The pendulum model only: a χ² test needs consistent innovations, which the
        // oscillator's are not on its low-amplitude axes (`tests/vsdc_consistency.rs`). The
        // window fills from the track's first frame (`Self::innovations_consistent` reads it).
        let armed = matches!(self.cfg.model, crate::vsdc::MotionModel::Pendulum { .. })
            && obs.capture_time - self.st.track_start >= self.cfg.hypothesis_window;
        let capped = if d2.is_finite() {
            d2.min(self.cfg.gate)
        } else {
            self.cfg.gate
        };
        let tripped = self.st.maneuver(
            capped,
            self.cfg.maneuver_window as usize,
            self.maneuver_threshold,
        );
        if armed && tripped {
            self.counters.maneuvers += 1;
            // The prior at rest, as after the gate's restarts: a fit of the first frames after
            // a change is a fit of noise when the workpiece was caught.
            self.initialize(obs, false);
            return Event::Initialized;
        }
        if let Some(ev) = self.restart_if_still(&s, obs, track.as_ref(), armed) {
            return ev;
        }
        if d2 > self.cfg.gate || !d2.is_finite() {
            if after_gap {
                // Lost and not where it was predicted: start afresh from this measurement.
                self.initialize(obs, true);
                return Event::Initialized;
            }
            if let Some(ev) = self.refit_past_gate(s, obs) {
                return ev;
            }
            if let Some(ev) = self.refit_after_jump(s, obs) {
                return ev;
            }
            self.st.outliers += 1;
            return Event::Rejected(Rejection::Outlier);
        }
        self.st.outliers = 0;
        // The orientation is gated on its own: a bad orientation does not cost the position.
        let mut use_rot = use_rot;
        let mut restart_rot = false;
        if use_rot && orient_cfg.is_some_and(|o| rd2 > o.gate) {
            self.counters.orientation_outliers += 1;
            self.st.rot_outliers += 1;
            use_rot = false;
            restart_rot = self.st.rot_outliers >= self.cfg.max_outliers;
        } else if use_rot {
            self.st.rot_outliers = 0;
        }
        if restart_rot {
            if let (Some(o), Some(r)) = (orient_cfg, obs.rotation) {
                s.orient = Orient::start(&o, &self.in_rope_frame(&s.pend, &r));
                self.st.rot_outliers = 0;
            }
        }
        if let (true, Some(pd)) = (pend_gated, self.pdyn) {
            let r = obs.position_cov;
            // While the bank is open it fused the measurement in every hypothesis (above), the
            // current one included: its result is this filter's, not computed twice.
            let before = match banked {
                Some((current, best, _)) => {
                    s.pend = best;
                    current
                }
                None => {
                    pd.fuse(&mut s.pend, &obs.position, &r, self.cfg.update_iterations);
                    s.pend
                }
            };
            // The fit needs consecutive measurements: after a gap in them it starts over
            // from the first one after it.
            if self
                .st
                .refit_from
                .is_some_and(|_| obs.capture_time - anchor.t > self.cfg.stale_after)
            {
                self.st.refit_from = Some(obs.capture_time);
                self.st.fit_len = 0;
                self.st.fit_interim = false;
            }
            if let Some(t0) = self.st.refit_from {
                if obs.capture_time - t0 >= self.cfg.kinematic_span && self.st.fit_len >= 3 {
                    match self.kinematic_restart(&pd, obs, t0) {
                        refit::Refit::Fitted(p) => {
                            self.st.refit_from = None;
                            s.pend = p;
                        }
                        refit::Refit::Interim(p) => {
                            s.pend = p;
                            self.st.push_fit(obs);
                        }
                        refit::Refit::Wait => self.st.push_fit(obs),
                        refit::Refit::Refused => self.st.refit_from = None,
                    }
                } else {
                    self.st.push_fit(obs);
                }
            }
            self.keep_orientation_on_new_rope(&mut s, &before);
        } else {
            let n = self.dynm.dim;
            for k in 0..3 {
                fuse_axis(
                    &mut s.axes[k],
                    nu[k],
                    obs.position_cov[(k, k)],
                    n,
                    &self.dynm,
                );
            }
        }
        if let (true, Some(od), Some(o)) = (use_rot, &self.odyn, &orient_cfg) {
            let r2 = o.meas_std * o.meas_std;
            for k in 0..3 {
                fuse_axis(&mut s.orient.chart[k], rnu[k], r2, od.dim, od);
            }
            s.orient.sync();
            s.orient.recenter(od);
        } else if use_rot {
            let o = &mut s.orient;
            let ph: SMatrix<f64, 6, 3> = o.p.fixed_view::<6, 3>(0, 0).into_owned();
            let gain = ph * s_inv;
            let dx = gain * rnu;
            o.r = rotation_exp(&Vector3::new(dx[0], dx[1], dx[2])) * o.r;
            o.w += Vector3::new(dx[3], dx[4], dx[5]);
            let hp: SMatrix<f64, 3, 6> = o.p.fixed_view::<3, 6>(0, 0).into_owned();
            o.p -= gain * hp;
            o.p = (o.p + o.p.transpose()) * 0.5;
        }
        if let (Some(td), Some(o), Some(rm)) = (&self.tdyn, &orient_cfg, &obs.rotation) {
            let tau = self.cfg.hypothesis_window;
            // Weighed on an established track only: the bank's window over and the bank closed.
            let established = self.st.bank.alive() == 0
                && obs.capture_time - self.st.track_start >= self.cfg.hypothesis_window;
            let ll = if established { rope_ll } else { f64::NAN };
            let max = self.cfg.max_outliers;
            s.twin.observe(td, o, rm, obs.capture_time, ll, tau, max);
        }
        if pend_gated {
            self.remember_rope(&s, obs);
            self.check_swing(&s, obs);
        }
        self.st.push_fused(obs);
        self.anchor_at(s, obs);
        Event::Fused
    }

    /// `s`, the filter at `obs`'s capture time, becomes the anchor: `obs` is recorded as its
    /// source's last, the current estimate is `s` propagated to now, and `obs` counts as fused.
    pub(super) fn anchor_at(&mut self, s: Snapshot, obs: &BaseObservation) {
        self.st.anchor = Some(s);
        self.st
            .sources
            .record(obs.source, obs.seq, obs.capture_time, obs.position);
        let mut now = s;
        let now_t = self.now.t.max(obs.capture_time);
        self.propagate(&mut now, now_t - obs.capture_time);
        now.t = now_t;
        self.now = now;
        self.fused_at = now_t;
        self.counters.fused += 1;
    }

    /// After the pendulum state moved from `before` to another filter's (a bank switch, a
    /// kinematic restart), the workpiece's rotation in the new rope frame is set so that the
    /// estimate's orientation stays where it was.
    pub(super) fn keep_orientation_on_new_rope(&self, s: &mut Snapshot, before: &Pend) {
        if self.rope_mode() && s.pend.x != before.x {
            let (old_rope, new_rope) = (rope_frame(&before.x).0, rope_frame(&s.pend.x).0);
            s.orient.r = new_rope.transpose() * old_rope * s.orient.r;
        }
    }

    fn initialize(&mut self, obs: &BaseObservation, refit: bool) {
        self.initialize_seen(obs, None, refit);
    }

    /// [`Self::initialize`] with the pendulum started from `seen` (what is known of the
    /// workpiece at `obs`) instead of at rest there.
    pub(super) fn initialize_seen(
        &mut self,
        obs: &BaseObservation,
        seen: Option<Seen>,
        refit: bool,
    ) {
        let cfg = &self.cfg;
        let axes: [Axis; 3] = core::array::from_fn(|k| {
            init_axis(
                &cfg.model,
                obs.position[k],
                obs.position_cov[(k, k)],
                cfg.init_vel_std,
                cfg.init_accel_std,
            )
        });
        let pend = match &self.pdyn {
            Some(pd) => {
                let seen = seen.unwrap_or_else(|| {
                    Seen::at_rest(
                        obs.position,
                        obs.position_var(),
                        pd.angle_std,
                        cfg.init_vel_std,
                    )
                });
                self.st
                    .bank
                    .start(pd, cfg, &seen, obs.capture_time, self.st.rope.as_ref())
                    .unwrap_or_else(|| {
                        pd.start(&obs.position, &obs.position_var(), cfg.init_vel_std)
                    })
            }
            None => Pend {
                x: Vp::zeros(),
                p: Mp::zeros(),
            },
        };
        let orient = match (cfg.orientation, obs.rotation) {
            (Some(o), Some(r)) => Orient::start(&o, &self.in_rope_frame(&pend, &r)),
            _ => Orient::identity(),
        };
        let twin = match (self.tdyn, cfg.orientation, obs.rotation) {
            (Some(_), Some(o), Some(r)) => twin::Twin::start(&o, &r, obs.capture_time),
            _ => twin::Twin::idle(),
        };
        let s = Snapshot {
            t: obs.capture_time,
            axes,
            orient,
            pend,
            twin,
        };
        self.st.outliers = 0;
        self.st.rot_outliers = 0;
        self.st.refit_from = (refit && self.cfg.kinematic_span > 0.0).then_some(obs.capture_time);
        self.st.fit_len = 0;
        self.st.fit_interim = false;
        self.st.nis_len = 0;
        self.st.jump_len = 0;
        self.st.jump_outliers = 0;
        self.st.rivals = [None; rival::RIVALS];
        self.st.push_fused(obs);
        if refit {
            self.st.push_fit(obs);
        }
        // A restart of an established track, or of one a change started, follows a change.
        self.st.after_change = self.st.anchor.is_some()
            && (self.st.after_change
                || obs.capture_time - self.st.track_start >= self.cfg.hypothesis_window);
        self.st.track_start = obs.capture_time;
        self.innovation = Innovation {
            capture_time: obs.capture_time,
            seq: obs.seq,
            ..Innovation::default()
        };
        self.anchor_at(s, obs);
        self.counters.restarts += 1;
    }

    /// Whether the orientation is filtered in the pendulum's rope frame
    /// ([`super::OrientationConfig::rope`]).
    fn rope_mode(&self) -> bool {
        self.pdyn.is_some() && self.cfg.orientation.is_some_and(|o| o.rope)
    }

    /// A base-frame rotation in the rope frame of `pend` (itself without the rope mode).
    fn in_rope_frame(&self, pend: &Pend, r: &Matrix3<f64>) -> Matrix3<f64> {
        match self.rope_mode() {
            true => rope_frame(&pend.x).0.transpose() * r,
            false => *r,
        }
    }
}
