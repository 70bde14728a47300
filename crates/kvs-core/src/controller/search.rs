//! The search: while the controller is engaged without a valid estimate — the target lost
//! (Hold), or not seen yet (Idle) — an eye-in-hand camera is turned toward a watch point
//! instead of staring wherever the hold left it.
//!
//! The watch point is where the target was last estimated on a fused measurement (a swinging
//! or a conveyed workpiece passes there again: a pendulum's arc goes through every point of it
//! twice a period), or, before any, the configured [`SearchConfig::watch_point`] (where a user
//! expects the workpiece to appear: the hook's rest point, the conveyor's entry). The tool
//! stays where the hold stopped it; its orientation turns, by the smallest rotation, until the
//! camera's optical axis points at the watch point, at a bounded rate, resolved through the
//! damped least-squares inverse of the tool Jacobian (any arm; a redundant arm's null-space
//! posture and limit task as in the pose law). The hold's own blend (twice `stop_time`, from
//! the running laws' last references) runs first, then the search is blended in over
//! [`SearchConfig::ramp`]. [`super::ActiveLaw::Search`] reports it. When the estimate is valid
//! again the mode machine re-acquires as after any hold, from a hold at the searched pose.
//!
//! Without an eye-in-hand camera, or without a watch point, the hold is as before.

use nalgebra::{SMatrix, SVector, Vector3};

use crate::data::Data;
use crate::imaging::damped_pinv_null;
use crate::kinematics::{frame_pose, jacobian};
use crate::kvs::{null_space_task, PoseConfig};
use crate::model::{FrameId, Model};
use crate::spatial::Transform;
use crate::vsdc::{Estimate, Event};
use crate::FieldError;

/// Settings of the search.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct SearchConfig {
    /// On (an eye-in-hand camera only). Off by default: it moves the arm while nothing is seen.
    pub enabled: bool,
    /// Where to look before the target has ever been seen (base frame, m); `None`: hold.
    pub watch_point: Option<[f64; 3]>,
    /// Rate of the turn toward the watch point (1/s), > 0.
    pub gain: f64,
    /// The largest angular speed of the tool while searching (rad/s), > 0.
    pub max_rate: f64,
    /// The largest speed of the tool while it holds its position (m/s), > 0.
    pub max_speed: f64,
    /// The search is blended in over this long after the hold's own blend (s), ≥ 0.
    pub ramp: f64,
}

impl Default for SearchConfig {
    /// Off; when on, a turn at 2 1/s capped at 0.6 rad/s (the camera sweeps its own 35° half
    /// angle in about a second), the tool held within 0.2 m/s, blended in over 0.3 s (the
    /// re-acquisition ramp).
    fn default() -> Self {
        Self {
            enabled: false,
            watch_point: None,
            gain: 2.0,
            max_rate: 0.6,
            max_speed: 0.2,
            ramp: 0.3,
        }
    }
}

impl SearchConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), FieldError> {
        let pos = |x: f64| x.is_finite() && x > 0.0;
        FieldError::check(
            pos(self.gain) && pos(self.max_rate) && pos(self.max_speed),
            "search",
            "gain, max_rate and max_speed must be finite and > 0",
        )?;
        FieldError::check(
            self.ramp.is_finite() && self.ramp >= 0.0,
            "search.ramp",
            "must be finite and >= 0 (s)",
        )?;
        FieldError::check(
            self.watch_point
                .is_none_or(|p| p.iter().all(|c| c.is_finite())),
            "search.watch_point",
            "must be finite (m)",
        )
    }
}

/// The search's state in the controller.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Search {
    /// The target's position at the last fused measurement of a valid estimate (base, m).
    seen: Option<Vector3<f64>>,
    /// When the current hold without an estimate started (s), and the tool's position then.
    since: Option<f64>,
    anchor: Option<Vector3<f64>>,
    /// The search's share of last tick's command (0: the hold alone).
    weight: f64,
}

impl Search {
    /// Forgets everything (a controller reset).
    pub(super) fn clear(&mut self) {
        *self = Self::default();
    }

    /// Remembers where a fused measurement put the target.
    pub(super) fn observe(&mut self, est: &Estimate) {
        if est.is_valid() && matches!(est.event, Event::Fused | Event::Initialized) {
            self.seen = Some(est.pose().trans);
        }
    }

    /// Whether the search drove any part of last tick's command.
    pub(super) fn searched(&self) -> bool {
        self.weight > 0.0
    }

    /// Ends a search (the estimate is valid again, or the controller disengaged).
    pub(super) fn stop(&mut self) {
        self.since = None;
        self.anchor = None;
        self.weight = 0.0;
    }

    /// The search's command and its weight (the caller blends it over the hold's) on a tick at
    /// `t` while engaged without an estimate; `settle`: how long the hold's own blend lasts
    /// (s). `data` holds the forward kinematics at `q`. `None`: nothing to search for (no
    /// watch point), or a degenerate Jacobian.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn command<const N: usize>(
        &mut self,
        cfg: &SearchConfig,
        model: &Model<N>,
        data: &Data<N>,
        camera: (FrameId, Transform),
        t: f64,
        settle: f64,
        q: &SVector<f64, N>,
    ) -> Option<(SVector<f64, N>, f64)> {
        self.weight = 0.0;
        if !cfg.enabled {
            return None;
        }
        let watch = self
            .seen
            .or_else(|| cfg.watch_point.map(|p| Vector3::new(p[0], p[1], p[2])))?;
        let since = *self.since.get_or_insert(t);
        let tool = frame_pose(model, data, FrameId::Tool);
        let anchor = *self.anchor.get_or_insert(tool.trans);
        let cam = frame_pose(model, data, camera.0).compose(&camera.1);
        let a = cam.rot.column(2).into_owned();
        let sight = watch - cam.trans;
        let d = sight.norm();
        if d < 1e-6 {
            return None;
        }
        // The smallest rotation taking the optical axis onto the line of sight.
        let turn = super::look_at::smallest_turn(&a, &(sight / d));
        let cap = |v: Vector3<f64>, max: f64| {
            let n = v.norm();
            if n > max {
                v * (max / n)
            } else {
                v
            }
        };
        let w = cap(turn * cfg.gain, cfg.max_rate);
        let v = cap((anchor - tool.trans) * cfg.gain, cfg.max_speed);
        let xd = SVector::<f64, 6>::new(v.x, v.y, v.z, w.x, w.y, w.z);
        let j: SMatrix<f64, 6, N> = jacobian(model, data, FrameId::Tool);
        let pose = PoseConfig::default();
        let (pinv, _, null) = damped_pinv_null(&j, &pose.damping);
        let mut qd = pinv * xd;
        if N > 6 {
            qd += null * null_space_task(model, &pose, q);
        }
        if !qd.iter().all(|x| x.is_finite()) {
            return None;
        }
        let x = if cfg.ramp > 0.0 {
            ((t - since - settle) / cfg.ramp).clamp(0.0, 1.0)
        } else if t - since >= settle {
            1.0
        } else {
            0.0
        };
        self.weight = x * x * (3.0 - 2.0 * x);
        Some((qd, self.weight))
    }
}
