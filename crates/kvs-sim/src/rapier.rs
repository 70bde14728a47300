//! An independent engine to cross-check the kvs-sim plant: rapier3d's reduced-coordinate
//! multibody, built from the same URDF by `rapier3d-urdf`, driven by the same joint torques.
//!
//! Rapier has no joint-torque input for multibody joints, so a torque `τ` about joint axis `a`
//! (world) is applied as the couple `+τ a` on the child body and `−τ a` on the parent (the
//! parent's share cancels on every joint above). Rapier integrates in `f32` with its own
//! substepping; the URDF's `<transmission>` (rotor inertia) and `<dynamics>` (friction) are
//! ignored by the loader, so compare against a kvs model without them.
//!
//! Three things had to be set right for the engines to agree (see `tests/rapier.rs`): user
//! torques persist across steps unless reset with `reset_torques` (`reset_forces` leaves
//! them); the loader's inertia frames are wrong for tensors with a repeated eigenvalue, so the
//! mass properties are built here; and rapier damps every multibody DoF by 0.1 N·m·s/rad by
//! default, which is switched off.

use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

use crate::SimError;

/// A robot arm in a rapier physics world.
pub struct RapierArm {
    world: PhysicsWorld,
    joints: Vec<MultibodyJointHandle>,
    child: Vec<RigidBodyHandle>,
    parent: Vec<RigidBodyHandle>,
    axis_local: Vec<Vector>,
}

impl RapierArm {
    /// Loads `urdf` (revolute joints in chain order; fixed joints merged by the loader), fixed
    /// base, no colliders, gravity `g` (m/s², base frame), time step `dt` (s).
    pub fn from_urdf_str(urdf: &str, g: [f64; 3], dt: f64) -> Result<Self, SimError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SimError::Config {
                field: "rapier.dt",
                reason: "must be finite and > 0",
                index: None,
            });
        }
        let opts = UrdfLoaderOptions {
            create_colliders_from_collision_shapes: false,
            create_colliders_from_visual_shapes: false,
            apply_imported_mass_props: true,
            make_roots_fixed: true,
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..UrdfLoaderOptions::default()
        };
        let (mut robot, raw) = UrdfRobot::from_str(urdf, opts, std::path::Path::new("."))
            .map_err(|e| SimError::Io(format!("rapier3d-urdf: {e}")))?;
        // The loader's mass properties come from an `f32` eigen-decomposition of the inertia
        // tensor, whose principal frame is wrong for tensors with a repeated eigenvalue (the
        // M-16iB wrist links: link 6's inertia about its joint axis came out 0.00133 instead of
        // 0.00167 kg·m², the mean of the two eigenvalues, as if the frame were 45° off). Build
        // them here in `f64` (and with the `<inertial>` origin's rotation, which the loader
        // also ignores).
        for link in &mut robot.links {
            let inertial = &raw.links[link.urdf_link_index].inertial;
            link.body
                .set_additional_mass_properties(mass_properties(inertial), false);
        }
        let axes: Vec<(usize, [f64; 3])> = robot
            .joints
            .iter()
            .map(|j| {
                (
                    j.urdf_joint_index,
                    raw.joints[j.urdf_joint_index].axis.xyz.0,
                )
            })
            .collect();
        let kinds: Vec<bool> = robot
            .joints
            .iter()
            .map(|j| {
                matches!(
                    raw.joints[j.urdf_joint_index].joint_type,
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous
                )
            })
            .collect();
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(g[0] as f32, g[1] as f32, g[2] as f32);
        world.integration_parameters.dt = dt as f32;
        let handles = robot.insert_using_multibody_joints(
            &mut world.bodies,
            &mut world.colliders,
            &mut world.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        // Mass properties are only merged into the bodies at the first step; do it now, or the
        // first step would see massless links.
        let ids: Vec<RigidBodyHandle> = handles.links.iter().map(|l| l.body).collect();
        for h in ids {
            let PhysicsWorld {
                bodies, colliders, ..
            } = &mut world;
            if let Some(rb) = bodies.get_mut(h) {
                rb.recompute_mass_properties_from_colliders(colliders);
            }
        }
        // Rapier gives every multibody DoF a viscous damping of 0.1 N·m·s/rad by default (a
        // 16 ms time constant on the M-16iB's last joint); the cross-check is frictionless.
        if let Some(h) = handles.joints.iter().find_map(|j| j.joint) {
            if let Some((mb, _)) = world.multibody_joints.get_mut(h) {
                mb.damping_mut().fill(0.0);
            }
        }
        let mut arm = Self {
            world,
            joints: Vec::new(),
            child: Vec::new(),
            parent: Vec::new(),
            axis_local: Vec::new(),
        };
        for (k, jh) in handles.joints.iter().enumerate() {
            if !kinds[k] {
                continue;
            }
            let Some(h) = jh.joint else { continue };
            let a = axes[k].1;
            arm.joints.push(h);
            arm.child.push(jh.link2);
            arm.parent.push(jh.link1);
            arm.axis_local
                .push(Vector::new(a[0] as f32, a[1] as f32, a[2] as f32).normalize());
        }
        Ok(arm)
    }

    /// Number of actuated (revolute) joints found.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Joint angles (rad), in URDF joint order.
    pub fn joint_positions(&self) -> Vec<f64> {
        self.per_joint(|_, l| l.joint().coords()[3])
    }

    /// Joint velocities (rad/s), in URDF joint order.
    pub fn joint_velocities(&self) -> Vec<f64> {
        self.per_joint(|mb, l| mb.joint_velocity(l)[0])
    }

    fn per_joint(&self, f: impl Fn(&Multibody, &MultibodyLink) -> f32) -> Vec<f64> {
        self.joints
            .iter()
            .map(|h| {
                self.world
                    .multibody_joints
                    .get(*h)
                    .and_then(|(mb, id)| mb.link(id).map(|l| f(mb, l)))
                    .map_or(f64::NAN, f64::from)
            })
            .collect()
    }

    /// Gives each joint the drive terms rapier models natively, in joint order: reflected rotor
    /// inertia (rapier's `armature`, kg·m², [`kvs_core::Drive::armature`]) and viscous damping
    /// (N·m·s/rad). Coulomb friction is left out: rapier's dry friction is a hard constraint,
    /// kvs-sim's a smoothed `tanh`.
    pub fn set_drives(&mut self, armature: &[f64], viscous: &[f64]) -> Result<(), SimError> {
        let n = self.joints.len();
        let ok = |v: &[f64]| v.len() == n && v.iter().all(|x| x.is_finite() && *x >= 0.0);
        if !(ok(armature) && ok(viscous)) {
            return Err(SimError::Config {
                field: "rapier.drives",
                reason: "needs one finite, non-negative value per joint",
                index: None,
            });
        }
        for (i, h) in self.joints.iter().enumerate() {
            if let Some((mb, id)) = self.world.multibody_joints.get_mut(*h) {
                let Some(k) = mb.link(id).map(|l| l.assembly_id()) else {
                    continue;
                };
                mb.armature_mut()[k] = armature[i] as f32;
                mb.damping_mut()[k] = viscous[i] as f32;
            }
        }
        Ok(())
    }

    /// One step of `dt` under joint torques `tau` (N·m, one per joint).
    pub fn step(&mut self, tau: &[f64]) -> Result<(), SimError> {
        if tau.len() != self.joints.len() || tau.iter().any(|x| !x.is_finite()) {
            return Err(SimError::Config {
                field: "rapier.tau",
                reason: "needs one finite torque per joint",
                index: None,
            });
        }
        // User forces and torques persist across steps until reset, and `reset_forces` clears
        // the forces only: without `reset_torques` the couples piled up step after step (the
        // response grew as t³ instead of t², 33× too far after 100 steps).
        for h in self.child.iter().chain(self.parent.iter()) {
            if let Some(rb) = self.world.bodies.get_mut(*h) {
                rb.reset_forces(true);
                rb.reset_torques(true);
            }
        }
        for i in 0..self.joints.len() {
            let Some(rb) = self.world.bodies.get(self.child[i]) else {
                continue;
            };
            // The URDF axis is expressed in the joint frame, which is the child link frame.
            let a = *rb.rotation() * self.axis_local[i];
            let t = a * tau[i] as f32;
            if let Some(rb) = self.world.bodies.get_mut(self.child[i]) {
                rb.add_torque(t, true);
            }
            if let Some(rb) = self.world.bodies.get_mut(self.parent[i]) {
                rb.add_torque(-t, true);
            }
        }
        self.world.step();
        Ok(())
    }
}

/// Mass properties of a URDF `<inertial>`: the inertia tensor (about the centre of mass, in the
/// `<inertial>` origin's frame) rotated into the link frame and decomposed in `f64`.
fn mass_properties(i: &urdf_rs::Inertial) -> MassProperties {
    use kvs_core::nalgebra::{Matrix3, Rotation3, UnitQuaternion};
    let t = &i.inertia;
    let local = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    let [r, p, y] = i.origin.rpy.0;
    let rot = Rotation3::from_euler_angles(r, p, y);
    let in_link = rot * local * rot.transpose();
    let eig = in_link.symmetric_eigen();
    let mut v = eig.eigenvectors;
    if v.determinant() < 0.0 {
        v.column_mut(2).neg_mut();
    }
    let q = UnitQuaternion::from_matrix(&v);
    let c = i.origin.xyz.0;
    let l = eig.eigenvalues.map(|x| x.max(0.0));
    MassProperties::with_principal_inertia_frame(
        Vector::new(c[0] as f32, c[1] as f32, c[2] as f32),
        i.mass.value as f32,
        AngVector::new(l[0] as f32, l[1] as f32, l[2] as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

impl RapierArm {
    /// Mass (kg) and principal inertia of each moving body, child of joint `i` (diagnostics).
    pub fn body_mass_properties(&self) -> Vec<(f64, [f64; 3])> {
        self.child
            .iter()
            .filter_map(|h| self.world.bodies.get(*h))
            .map(|rb| {
                let mp = rb.mass_properties().local_mprops;
                let i = mp.principal_inertia();
                (
                    f64::from(mp.mass()),
                    [f64::from(i.x), f64::from(i.y), f64::from(i.z)],
                )
            })
            .collect()
    }
}
