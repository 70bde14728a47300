//! The look-at task: while the tool is far from the target (the approach, a re-acquisition),
//! the orientation the laws track is turned from the target's toward the one that points the
//! eye-in-hand camera's optical axis at the estimated target, so the camera keeps it in view
//! while the arm closes in; blended out as the error falls.
//!
//! With `w = smoothstep((d − near) / (far − near))` of the tool-to-target distance `d`, the
//! tracked orientation is `R = exp(w · log(R_look R_tgtᵀ)) R_tgt`, where
//! `R_look = R_a→b R_tool` turns the camera axis `a` onto the line of sight `b` by the smallest
//! rotation (the roll about the line of sight is the tool's own). The target's angular velocity
//! is fed forward scaled by `1 − w`. So: **beyond `far` the camera's pointing replaces the
//! tracked orientation entirely; inside `near` the law tracks the target's orientation as
//! without the task**; between, a blend. Position and linear velocity are not changed.
//!
//! The pose law makes the turn about the camera's optical centre (blended from the tool point
//! by `w`; [`crate::kvs::pose_law_about`]), so the turn points the camera without moving it.
//! About the tool point, an arm camera 0.18 m off the TCP moves sideways as the tool turns,
//! and the sight turns less than the camera (the Panda's narrow-lens approach kept the
//! workpiece at the image's edge and lost it on 8 of 24 seeds). The tailored law turns the
//! wrist about its centre, as before.

use nalgebra::Vector3;

use crate::kvs::TargetMotion;
use crate::so3::{rotation_exp, rotation_log};
use crate::spatial::Transform;
use crate::FieldError;

/// Settings of the look-at task.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct LookAtConfig {
    /// On (an eye-in-hand camera only; ignored with a fixed camera).
    pub enabled: bool,
    /// From this tool-to-target distance up the camera's pointing is the whole orientation
    /// task (m), > `near`.
    pub far: f64,
    /// Below this distance the task is off (m), ≥ 0.
    pub near: f64,
}

impl Default for LookAtConfig {
    /// Off; when on, blended between 3 cm (inside the linear zone of the default gains'
    /// 2 cm boundary layer and a little more) and 15 cm.
    fn default() -> Self {
        Self {
            enabled: false,
            far: 0.15,
            near: 0.03,
        }
    }
}

impl LookAtConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), FieldError> {
        FieldError::check(
            self.near.is_finite()
                && self.near >= 0.0
                && self.far.is_finite()
                && self.far > self.near,
            "look_at",
            "need 0 <= near < far, finite (m)",
        )
    }

    /// The task's weight at tool-to-target distance `d` (m): 0 below `near`, 1 above `far`.
    pub fn weight(&self, d: f64) -> f64 {
        if !self.enabled || !d.is_finite() {
            return 0.0;
        }
        let x = ((d - self.near) / (self.far - self.near)).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    }
}

/// The smallest rotation (a rotation vector, rad) taking the unit vector `a` onto the unit
/// vector `b`: axis `a × b`, angle `atan2(|a × b|, a · b)`; zero when they are parallel.
pub(crate) fn smallest_turn(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let c = a.cross(b);
    let s = c.norm();
    if s < 1e-12 {
        Vector3::zeros()
    } else {
        c / s * crate::math::atan2(s, a.dot(b))
    }
}

/// `target` with its orientation turned toward pointing the camera (pose `camera`, base frame;
/// optical axis its z) at the target by weight `w` ∈ [0, 1]; `tool` is the tool's pose.
pub fn look_at(
    target: &TargetMotion,
    camera: &Transform,
    tool: &Transform,
    w: f64,
) -> TargetMotion {
    if w <= 0.0 {
        return *target;
    }
    let a = camera.rot.column(2).into_owned();
    let sight = target.pose.trans - camera.trans;
    let n = sight.norm();
    if n < 1e-6 {
        return *target;
    }
    let r_look = rotation_exp(&smallest_turn(&a, &(sight / n))) * tool.rot;
    let r_tgt = target.pose.rot;
    let rot = rotation_exp(&(rotation_log(&(r_look * r_tgt.transpose())) * w)) * r_tgt;
    TargetMotion {
        pose: Transform {
            rot,
            trans: target.pose.trans,
        },
        angular_velocity: target.angular_velocity * (1.0 - w),
        ..*target
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::rpy_to_matrix;

    fn target_at(p: Vector3<f64>) -> TargetMotion {
        TargetMotion {
            pose: Transform {
                rot: rpy_to_matrix([0.3, -0.2, 0.5]),
                trans: p,
            },
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::new(0.1, 0.2, 0.3),
            acceleration: Vector3::zeros(),
        }
    }

    #[test]
    fn at_full_weight_the_camera_points_at_the_target_and_at_zero_nothing_changes() {
        let tool = Transform {
            rot: rpy_to_matrix([0.1, 0.4, -0.3]),
            trans: Vector3::new(1.0, 0.2, 1.1),
        };
        let mount = Transform {
            rot: rpy_to_matrix([0.0, 0.3, 0.0]),
            trans: Vector3::new(0.1, 0.0, -0.15),
        };
        let cam = tool.compose(&mount);
        let t = target_at(Vector3::new(1.6, -0.3, 0.9));
        assert_eq!(look_at(&t, &cam, &tool, 0.0), t);
        let l = look_at(&t, &cam, &tool, 1.0);
        assert_eq!(l.pose.trans, t.pose.trans);
        assert!(l.angular_velocity.norm() < 1e-15);
        // The tool turned to l.pose.rot (about its own origin) puts the camera's axis on the
        // target, to first order in the camera's offset (it moves with the turn).
        let turned = Transform {
            rot: l.pose.rot,
            trans: tool.trans,
        }
        .compose(&mount);
        let sight = (t.pose.trans - turned.trans).normalize();
        let before = (t.pose.trans - cam.trans).normalize();
        let err = |c: &Transform, s: &Vector3<f64>| c.rot.column(2).dot(s).clamp(-1.0, 1.0).acos();
        assert!(
            err(&turned, &sight) < 0.25 * err(&cam, &before),
            "{}",
            err(&turned, &sight)
        );
        // Half weight: half way (geodesically) between the target's and the look-at rotation.
        let h = look_at(&t, &cam, &tool, 0.5);
        let full = rotation_log(&(l.pose.rot * t.pose.rot.transpose())).norm();
        let half = rotation_log(&(h.pose.rot * t.pose.rot.transpose())).norm();
        assert!((half - 0.5 * full).abs() < 1e-9);
    }

    #[test]
    fn the_weight_is_a_smoothstep_between_near_and_far_and_zero_when_off() {
        let on = LookAtConfig {
            enabled: true,
            ..LookAtConfig::default()
        };
        assert_eq!(on.weight(0.01), 0.0);
        assert_eq!(on.weight(0.5), 1.0);
        assert!((on.weight(0.09) - 0.5).abs() < 1e-12);
        assert_eq!(LookAtConfig::default().weight(0.5), 0.0);
        assert_eq!(on.weight(f64::NAN), 0.0);
        assert!(LookAtConfig { near: 0.2, ..on }.validate().is_err());
    }
}
