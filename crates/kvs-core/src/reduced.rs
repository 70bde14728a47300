//! The paper's simplified model (section III.B): the first `M` joints of an `N`-joint arm with the
//! remaining joints frozen at given angles, and a measure of its torque error along a trajectory
//! (Fig. 11).
//!
//! Freezing merges the inertias of links `M..N` into link `M − 1` as one rigid body at the frozen
//! angles; the tail's own velocities and accelerations are ignored. That is exactly the
//! approximation the constrained optimal KVS makes when it estimates J1..J3 torques from a 3-DOF
//! model once per vision period.

use nalgebra::SVector;

use crate::data::Data;
use crate::dynamics::rnea;
use crate::model::{Frame, FrameParent, Model, ModelError, MAX_FRAMES};
use crate::spatial::{SpatialInertia, Transform};

/// Builds the `M`-joint model of `full` with joints `M..N` frozen at `q_tail` (`N − M` values).
///
/// The tool and every frame on a frozen link are re-attached to link `M − 1`; the frozen links
/// themselves stay reachable by name as extra frames while capacity ([`MAX_FRAMES`]) lasts.
pub fn freeze_tail<const N: usize, const M: usize>(
    full: &Model<N>,
    q_tail: &[f64],
) -> Result<Model<M>, ModelError> {
    let bad = ModelError::BadReduction {
        full: N,
        reduced: M,
        frozen: q_tail.len(),
    };
    if M == 0 || M > N || q_tail.len() != N - M {
        return Err(bad);
    }
    if q_tail.iter().any(|x| !x.is_finite()) {
        return Err(ModelError::NonFinite {
            joint: M,
            field: "frozen joint value",
        });
    }
    let mut links = [full.links()[0]; M];
    links.copy_from_slice(&full.links()[..M]);
    // Pose of each frozen link in link M-1's frame.
    let mut pose = [Transform::IDENTITY; N];
    let mut acc = Transform::IDENTITY;
    let mut merged = SpatialInertia::ZERO;
    for i in M..N {
        acc = acc.compose(&full.joint(i).transform(q_tail[i - M]));
        pose[i] = acc;
        merged = merged.add(&full.link(i).inertia.to_parent(&acc));
    }
    links[M - 1].inertia = links[M - 1].inertia.add(&merged);
    let mut reduced = Model::<M>::new(full.name(), links)?
        .with_base_name(full.base_name())
        .with_gravity(*full.gravity())?
        .with_tool(acc.compose(full.tool()))?;
    let remap = |f: &Frame| -> Frame {
        match f.parent {
            FrameParent::Link(i) if i >= M => Frame {
                name: f.name,
                parent: FrameParent::Link(M - 1),
                placement: pose[i].compose(&f.placement),
            },
            _ => *f,
        }
    };
    for f in full.frames() {
        reduced = reduced.with_frame(remap(f))?;
    }
    for i in M..N {
        if reduced.frames().len() == MAX_FRAMES {
            break;
        }
        reduced = reduced.with_frame(Frame {
            name: full.link(i).name,
            parent: FrameParent::Link(M - 1),
            placement: pose[i],
        })?;
    }
    Ok(reduced)
}

/// Per-joint statistics of `τ_simplified − τ_full` over a trajectory (N·m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorqueErrorStats<const M: usize> {
    /// Samples compared.
    pub samples: usize,
    /// RMS of the error per joint (N·m).
    pub rms_error: [f64; M],
    /// Largest absolute error per joint (N·m).
    pub max_abs_error: [f64; M],
    /// RMS of the full model's torque per joint (N·m), to scale the error.
    pub rms_torque: [f64; M],
}

impl<const M: usize> TorqueErrorStats<M> {
    /// RMS error relative to the RMS torque, per joint (0 where the torque is 0).
    pub fn relative_rms(&self) -> [f64; M] {
        core::array::from_fn(|i| {
            if self.rms_torque[i] > 0.0 {
                self.rms_error[i] / self.rms_torque[i]
            } else {
                0.0
            }
        })
    }
}

/// How the frozen angles are chosen along a trajectory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FreezePolicy<'a> {
    /// Refreeze at every sample's own tail angles (tail velocity and acceleration ignored).
    EachSample,
    /// Refreeze at the tail angles of every `k`-th sample (one vision period = 33 samples at
    /// 30 Hz / 1 kHz), holding them in between; `k ≥ 1`.
    EveryK(usize),
    /// One fixed set of tail angles for the whole trajectory.
    Fixed(&'a [f64]),
}

/// Compares the first `M` torques of the full model with those of the simplified model along a
/// trajectory of full states `(q, q̇, q̈)`. Friction and rotor inertia are included in both.
pub fn compare_simplified<'s, const N: usize, const M: usize, I>(
    full: &Model<N>,
    trajectory: I,
    policy: FreezePolicy<'_>,
) -> Result<TorqueErrorStats<M>, ModelError>
where
    I: IntoIterator<
        Item = (
            &'s SVector<f64, N>,
            &'s SVector<f64, N>,
            &'s SVector<f64, N>,
        ),
    >,
{
    let mut df = Data::<N>::new_empty();
    let mut dr = Data::<M>::new_empty();
    let mut sum_e2 = [0.0; M];
    let mut sum_t2 = [0.0; M];
    let mut max_e = [0.0f64; M];
    let mut n = 0usize;
    let mut tail = [0.0; N];
    let mut reduced: Option<Model<M>> = None;
    if let FreezePolicy::Fixed(t) = policy {
        reduced = Some(freeze_tail::<N, M>(full, t)?);
    }
    for (k, (q, qd, qdd)) in trajectory.into_iter().enumerate() {
        let refreeze = match policy {
            FreezePolicy::EachSample => true,
            FreezePolicy::EveryK(p) => k % p.max(1) == 0,
            FreezePolicy::Fixed(_) => false,
        };
        if refreeze {
            for i in M..N {
                tail[i - M] = q[i];
            }
            reduced = Some(freeze_tail::<N, M>(full, &tail[..N - M])?);
        }
        let Some(red) = reduced.as_ref() else {
            continue;
        };
        let tf = *rnea(full, &mut df, q, qd, qdd);
        let qh = SVector::<f64, M>::from_fn(|i, _| q[i]);
        let qdh = SVector::<f64, M>::from_fn(|i, _| qd[i]);
        let qddh = SVector::<f64, M>::from_fn(|i, _| qdd[i]);
        let tr = rnea(red, &mut dr, &qh, &qdh, &qddh);
        for i in 0..M {
            let e = tr[i] - tf[i];
            sum_e2[i] += e * e;
            sum_t2[i] += tf[i] * tf[i];
            max_e[i] = max_e[i].max(e.abs());
        }
        n += 1;
    }
    let nn = n.max(1) as f64;
    Ok(TorqueErrorStats {
        samples: n,
        rms_error: core::array::from_fn(|i| crate::math::sqrt(sum_e2[i] / nn)),
        max_abs_error: max_e,
        rms_torque: core::array::from_fn(|i| crate::math::sqrt(sum_t2[i] / nn)),
    })
}
