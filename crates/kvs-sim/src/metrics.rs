//! Run metrics: convergence, steady-state error, torque and velocity margins, time out of view,
//! and the minimum clearance between a tool shape and the workpiece shape (parry3d).

use kvs_core::nalgebra::Vector3;
use kvs_core::Transform;
use parry3d::math::{Mat3, Pose, Rot3, Vec3};
use parry3d::shape::{Capsule, Cuboid, SharedShape};

use crate::scenario::RunLog;

/// Shapes for the clearance metric: the tool (gripper) in the tool frame and the workpiece in the
/// target's grasp frame.
#[derive(Clone)]
pub struct Clearance {
    /// Tool shape.
    pub tool: SharedShape,
    /// Placement of the tool shape in the tool frame.
    pub tool_offset: Transform,
    /// Workpiece shape.
    pub workpiece: SharedShape,
    /// Placement of the workpiece shape in the grasp frame.
    pub workpiece_offset: Transform,
}

impl core::fmt::Debug for Clearance {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Clearance")
            .field("tool_offset", &self.tool_offset)
            .field("workpiece_offset", &self.workpiece_offset)
            .finish_non_exhaustive()
    }
}

impl Clearance {
    /// A gripper as a capsule of radius 3 cm along tool z ending at the TCP, 12 cm long, and a
    /// 20 cm cube workpiece whose near face is 1 cm beyond the grasp point along grasp z: a
    /// perfect grasp leaves 1 cm.
    pub fn gripper_and_box() -> Self {
        Self {
            tool: SharedShape::new(Capsule::new(
                Vec3::new(0.0, 0.0, -0.15),
                Vec3::new(0.0, 0.0, -0.03),
                0.03,
            )),
            tool_offset: Transform::IDENTITY,
            workpiece: SharedShape::new(Cuboid::new(Vec3::new(0.1, 0.1, 0.1))),
            workpiece_offset: Transform::from_translation(Vector3::new(0.0, 0.0, 0.11)),
        }
    }

    /// A parallel gripper around a handle, where the approach direction matters (Fig. 7): two
    /// fingers opened wide for a moving part (capsules of radius 8 mm along tool z at
    /// x = ±5.5 cm, from 6 cm behind to 2 cm beyond the TCP) and a palm bar 7 cm behind the TCP;
    /// the handle is a 4 × 10 × 10 cm box centred on the grasp point. A perfect grasp leaves
    /// 1 cm to the palm and 2.7 cm to each finger; coming in off-axis, a finger hits the handle.
    pub fn parallel_gripper() -> Self {
        let finger = |x: f32| {
            (
                Pose::from_translation(Vec3::new(x, 0.0, 0.0)),
                SharedShape::new(Capsule::new(
                    Vec3::new(0.0, 0.0, -0.06),
                    Vec3::new(0.0, 0.0, 0.02),
                    0.008,
                )),
            )
        };
        let palm = (
            Pose::IDENTITY,
            SharedShape::new(Capsule::new(
                Vec3::new(-0.055, 0.0, -0.07),
                Vec3::new(0.055, 0.0, -0.07),
                0.01,
            )),
        );
        Self {
            tool: SharedShape::compound(vec![finger(-0.055), finger(0.055), palm]),
            tool_offset: Transform::IDENTITY,
            workpiece: SharedShape::new(Cuboid::new(Vec3::new(0.02, 0.05, 0.05))),
            workpiece_offset: Transform::IDENTITY,
        }
    }

    /// Distance between the shapes (m; 0 when they touch or overlap), `None` if parry cannot
    /// compute it for this pair.
    pub fn distance(&self, tool: &Transform, grasp: &Transform) -> Option<f64> {
        let a = to_pose(&tool.compose(&self.tool_offset));
        let b = to_pose(&grasp.compose(&self.workpiece_offset));
        parry3d::query::distance(&a, self.tool.as_ref(), &b, self.workpiece.as_ref())
            .ok()
            .map(|d| f64::from(d.distance))
    }
}

/// A kvs transform as a parry (f32) pose.
pub fn to_pose(x: &Transform) -> Pose {
    let r = &x.rot;
    let m = Mat3::from_cols_array(&[
        r[(0, 0)] as f32,
        r[(1, 0)] as f32,
        r[(2, 0)] as f32,
        r[(0, 1)] as f32,
        r[(1, 1)] as f32,
        r[(2, 1)] as f32,
        r[(0, 2)] as f32,
        r[(1, 2)] as f32,
        r[(2, 2)] as f32,
    ]);
    Pose::from_parts(
        Vec3::new(x.trans.x as f32, x.trans.y as f32, x.trans.z as f32),
        Rot3::from_mat3(&m).normalize(),
    )
}

/// What [`Metrics::compute`] measures.
#[derive(Clone, Debug)]
pub struct MetricsConfig {
    /// Position error below which the tool counts as converged (m).
    pub converge_threshold: f64,
    /// Steady state starts at this time (s); `None` = at convergence (or never, if it does not
    /// converge: then the last 20 % of the run).
    pub steady_from: Option<f64>,
    /// Clearance shapes; `None` skips the clearance metric.
    pub clearance: Option<Clearance>,
    /// The approach (for the clearance) lasts until the position error first falls below this
    /// (m): after it the tool is at the grasp, where contact is intended.
    pub approach_until: f64,
}

impl Default for MetricsConfig {
    /// 5 mm convergence, steady state from convergence, [`Clearance::gripper_and_box`] until
    /// the error first falls below 2 cm.
    fn default() -> Self {
        Self {
            converge_threshold: 5e-3,
            steady_from: None,
            clearance: Some(Clearance::gripper_and_box()),
            approach_until: 0.02,
        }
    }
}

/// Summary of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics<const N: usize> {
    /// First time after which the position error stays below the threshold to the end (s).
    pub converge_time: Option<f64>,
    /// Start of the steady-state window used below (s).
    pub steady_from: f64,
    /// RMS position error over the steady-state window (m).
    pub rms_position: f64,
    /// RMS orientation error over the steady-state window (rad).
    pub rms_orientation: f64,
    /// Largest position error over the steady-state window (m).
    pub max_position: f64,
    /// Position error at the last tick (m).
    pub final_position: f64,
    /// Peak |τ_cmd| / τ_max per joint.
    pub peak_torque_ratio: [f64; N],
    /// Peak |τ_applied| / τ_max per joint.
    pub peak_applied_ratio: [f64; N],
    /// Ticks with |τ_cmd| > τ_max, per joint.
    pub torque_violations: [usize; N],
    /// Largest excess of |τ_cmd| over τ_max, N·m link side (0 if none).
    pub max_torque_excess: [f64; N],
    /// Ticks with |q̇| > q̇_max, per joint.
    pub velocity_violations: [usize; N],
    /// Largest excess of |q̇| over q̇_max (rad/s).
    pub max_velocity_excess: [f64; N],
    /// Time with the target outside the camera's view (s).
    pub time_out_of_view: f64,
    /// Minimum tool–workpiece clearance during the approach (until the error first falls below
    /// [`MetricsConfig::approach_until`]) (m), and when.
    pub min_clearance: Option<(f64, f64)>,
}

impl<const N: usize> Metrics<N> {
    /// Computes the metrics of `log`.
    pub fn compute(log: &RunLog<N>, cfg: &MetricsConfig) -> Self {
        let r = &log.records;
        let n = r.len();
        let thr = cfg.converge_threshold;
        let mut last_bad = None;
        for (k, rec) in r.iter().enumerate() {
            let e = rec.pos_error.norm();
            // A NaN error counts as not converged.
            if e.is_nan() || e >= thr {
                last_bad = Some(k);
            }
        }
        let converge_time = match last_bad {
            None if n > 0 => Some(r[0].t),
            Some(k) if k + 1 < n => Some(r[k + 1].t),
            _ => None,
        };
        let t_end = r.last().map_or(0.0, |x| x.t);
        let steady_from = cfg
            .steady_from
            .or(converge_time)
            .unwrap_or(t_end - 0.2 * t_end);
        let (mut sp, mut so, mut cnt, mut maxp) = (0.0, 0.0, 0usize, 0.0f64);
        let mut peak = [0.0f64; N];
        let mut peak_a = [0.0f64; N];
        let mut tv = [0usize; N];
        let mut tx = [0.0f64; N];
        let mut vv = [0usize; N];
        let mut vx = [0.0f64; N];
        let mut out_of_view = 0usize;
        for rec in r {
            if rec.t >= steady_from {
                let e = rec.pos_error.norm();
                sp += e * e;
                so += rec.rot_error * rec.rot_error;
                maxp = maxp.max(e);
                cnt += 1;
            }
            for i in 0..N {
                let lim = log.torque_limits[i];
                let c = rec.tau_cmd[i].abs();
                peak[i] = peak[i].max(c / lim);
                peak_a[i] = peak_a[i].max(rec.tau_applied[i].abs() / lim);
                if c > lim {
                    tv[i] += 1;
                    tx[i] = tx[i].max(c - lim);
                }
                let vlim = log.velocity_limits[i];
                let v = rec.qd[i].abs();
                if v > vlim {
                    vv[i] += 1;
                    vx[i] = vx[i].max(v - vlim);
                }
            }
            if !rec.in_view {
                out_of_view += 1;
            }
        }
        let cnt_f = cnt.max(1) as f64;
        let approach_end = r
            .iter()
            .find(|x| x.pos_error.norm() < cfg.approach_until)
            .map_or(f64::INFINITY, |x| x.t);
        let min_clearance = cfg.clearance.as_ref().and_then(|c| {
            let mut best: Option<(f64, f64)> = None;
            for rec in r.iter().filter(|x| x.t <= approach_end) {
                if let Some(d) = c.distance(&rec.tool, &rec.target.pose) {
                    if best.is_none_or(|b| d < b.0) {
                        best = Some((d, rec.t));
                    }
                }
            }
            best
        });
        Self {
            converge_time,
            steady_from,
            rms_position: (sp / cnt_f).sqrt(),
            rms_orientation: (so / cnt_f).sqrt(),
            max_position: maxp,
            final_position: r.last().map_or(f64::NAN, |x| x.pos_error.norm()),
            peak_torque_ratio: peak,
            peak_applied_ratio: peak_a,
            torque_violations: tv,
            max_torque_excess: tx,
            velocity_violations: vv,
            max_velocity_excess: vx,
            time_out_of_view: out_of_view as f64 * log.dt,
            min_clearance,
        }
    }
}
