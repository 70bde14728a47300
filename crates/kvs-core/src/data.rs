//! The preallocated workspace the algorithms write into.

use nalgebra::{SMatrix, SVector};

use crate::model::Model;
use crate::spatial::{ArtInertia, Force, Motion, SpatialInertia, Transform};

/// Scratch and results for a [`Model<N>`]; build once with [`Data::new`], reuse every tick.
///
/// Fields written by an algorithm are documented on the algorithm. Nothing here allocates: all
/// storage is inline and sized by `N`.
#[derive(Clone, Debug)]
pub struct Data<const N: usize> {
    /// Pose of link `i` in link `i − 1` (the base for `i = 0`) at the last `q`.
    pub x_local: [Transform; N],
    /// Pose of link `i` in the base frame at the last `q`.
    pub x_world: [Transform; N],
    /// Link spatial velocities, link coordinates.
    pub v: [Motion; N],
    /// Link spatial accelerations, link coordinates (gravity included as a base acceleration in
    /// [`crate::dynamics::rnea`]).
    pub a: [Motion; N],
    /// Link forces (the force link `i − 1` exerts on link `i` through joint `i`), link coordinates.
    pub f: [Force; N],
    /// Joint torques (N·m) from [`crate::dynamics::rnea`] and friends.
    pub tau: SVector<f64, N>,
    /// Joint accelerations from [`crate::dynamics::aba`].
    pub ddq: SVector<f64, N>,
    /// Joint-space mass matrix from [`crate::dynamics::crba`] (both triangles filled).
    pub mass: SMatrix<f64, N, N>,
    /// Coriolis matrix from [`crate::dynamics::coriolis_matrix`].
    pub coriolis: SMatrix<f64, N, N>,
    pub(crate) ic: [SpatialInertia; N],
    pub(crate) ia: [ArtInertia; N],
    pub(crate) pa: [Force; N],
    pub(crate) uu: [Force; N],
    pub(crate) dd: [f64; N],
    pub(crate) u: [f64; N],
    pub(crate) c: [Motion; N],
    pub(crate) s_world: [Motion; N],
    pub(crate) acc: [Force; N],
}

impl<const N: usize> Default for Data<N> {
    fn default() -> Self {
        Self::new_empty()
    }
}

impl<const N: usize> Data<N> {
    /// A workspace for `model` (the model only fixes `N`; any model of the same size can use it).
    pub fn new(_model: &Model<N>) -> Self {
        Self::new_empty()
    }

    /// A workspace for any `N`-joint model.
    pub fn new_empty() -> Self {
        Self {
            x_local: [Transform::IDENTITY; N],
            x_world: [Transform::IDENTITY; N],
            v: [Motion::ZERO; N],
            a: [Motion::ZERO; N],
            f: [Force::ZERO; N],
            tau: SVector::zeros(),
            ddq: SVector::zeros(),
            mass: SMatrix::zeros(),
            coriolis: SMatrix::zeros(),
            ic: [SpatialInertia::ZERO; N],
            ia: [ArtInertia::ZERO; N],
            pa: [Force::ZERO; N],
            uu: [Force::ZERO; N],
            dd: [0.0; N],
            u: [0.0; N],
            c: [Motion::ZERO; N],
            s_world: [Motion::ZERO; N],
            acc: [Force::ZERO; N],
        }
    }
}
