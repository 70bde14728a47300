//! Joint counts known only at run time (a URDF, a preset name, a configuration file): one
//! [`AnyModel`] and one dispatch, [`with_dof!`](crate::with_dof), from the run-time count to the
//! compile-time `N` every algorithm is written for. The Python bindings and the controller
//! process both go through it.

use crate::model::Model;

/// Largest joint count a run-time-sized model may have.
pub const MAX_DOF: usize = 12;

/// A model of 1 to [`MAX_DOF`] joints. `Model` is `Copy` and sized by its joint count; the
/// variants' size differences are the point.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum AnyModel {
    /// One joint.
    D1(Model<1>),
    /// Two joints.
    D2(Model<2>),
    /// Three joints.
    D3(Model<3>),
    /// Four joints.
    D4(Model<4>),
    /// Five joints.
    D5(Model<5>),
    /// Six joints.
    D6(Model<6>),
    /// Seven joints.
    D7(Model<7>),
    /// Eight joints (an arm on a torso).
    D8(Model<8>),
    /// Nine joints (an arm on a torso).
    D9(Model<9>),
    /// Ten joints (an arm on a torso).
    D10(Model<10>),
    /// Eleven joints (an arm on a torso).
    D11(Model<11>),
    /// Twelve joints (an arm on a torso).
    D12(Model<12>),
}

/// Runs `$body` with `$m` bound to the typed `Model<N>` inside `$any` (an `AnyModel`, `&` or
/// `&mut` of one); `$body` is generic code compiled once per joint count.
///
/// ```
/// use kvs_core::dof::AnyModel;
/// let any = AnyModel::preset("planar2").unwrap();
/// let n = kvs_core::with_dof!(&any, m => m.links().len());
/// assert_eq!(n, 2);
/// ```
#[macro_export]
macro_rules! with_dof {
    ($any:expr, $m:ident => $body:expr) => {
        match $any {
            $crate::dof::AnyModel::D1($m) => $body,
            $crate::dof::AnyModel::D2($m) => $body,
            $crate::dof::AnyModel::D3($m) => $body,
            $crate::dof::AnyModel::D4($m) => $body,
            $crate::dof::AnyModel::D5($m) => $body,
            $crate::dof::AnyModel::D6($m) => $body,
            $crate::dof::AnyModel::D7($m) => $body,
            $crate::dof::AnyModel::D8($m) => $body,
            $crate::dof::AnyModel::D9($m) => $body,
            $crate::dof::AnyModel::D10($m) => $body,
            $crate::dof::AnyModel::D11($m) => $body,
            $crate::dof::AnyModel::D12($m) => $body,
        }
    };
}

/// Why a run-time joint count has no model type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DofError {
    /// The joint count asked for.
    pub dof: usize,
}

impl core::fmt::Display for DofError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "the model has {} joints; kvs handles 1 to {MAX_DOF}",
            self.dof
        )
    }
}

impl core::error::Error for DofError {}

macro_rules! from_models {
    ($($n:literal => $v:ident),*) => {
        $(impl From<Model<$n>> for AnyModel {
            fn from(m: Model<$n>) -> Self {
                Self::$v(m)
            }
        })*
    };
}
from_models!(
    1 => D1, 2 => D2, 3 => D3, 4 => D4, 5 => D5, 6 => D6, 7 => D7, 8 => D8, 9 => D9, 10 => D10,
    11 => D11, 12 => D12
);

impl AnyModel {
    /// The joint count.
    pub fn dof(&self) -> usize {
        with_dof!(self, m => m.links().len())
    }

    /// Builds the model of `dof` joints that `load` makes (`load` is generic code; it runs once,
    /// for the matching `N`).
    pub fn build<E>(dof: usize, load: impl LoadModel<E>) -> Result<Result<Self, E>, DofError> {
        Ok(match dof {
            1 => load.load::<1>().map(Self::D1),
            2 => load.load::<2>().map(Self::D2),
            3 => load.load::<3>().map(Self::D3),
            4 => load.load::<4>().map(Self::D4),
            5 => load.load::<5>().map(Self::D5),
            6 => load.load::<6>().map(Self::D6),
            7 => load.load::<7>().map(Self::D7),
            8 => load.load::<8>().map(Self::D8),
            9 => load.load::<9>().map(Self::D9),
            10 => load.load::<10>().map(Self::D10),
            11 => load.load::<11>().map(Self::D11),
            12 => load.load::<12>().map(Self::D12),
            _ => return Err(DofError { dof }),
        })
    }
}

/// A loader generic in the joint count, for [`AnyModel::build`] (a closure cannot be generic).
pub trait LoadModel<E> {
    /// The `N`-joint model.
    fn load<const N: usize>(self) -> Result<Model<N>, E>;
}
