//! Per-joint-count state of the Python classes: a typed value for each `N` behind one enum,
//! built from the model's [`kvs_core::dof::AnyModel`] (the project's one run-time dispatch).

/// A typed value per supported joint count.
macro_rules! state_per_dof {
    ($vis:vis enum $name:ident<$ty:ident>) => {
        #[allow(clippy::large_enum_variant)]
        $vis enum $name {
            D1(Box<$ty<1>>),
            D2(Box<$ty<2>>),
            D3(Box<$ty<3>>),
            D4(Box<$ty<4>>),
            D5(Box<$ty<5>>),
            D6(Box<$ty<6>>),
            D7(Box<$ty<7>>),
            D8(Box<$ty<8>>),
            D9(Box<$ty<9>>),
            D10(Box<$ty<10>>),
            D11(Box<$ty<11>>),
            D12(Box<$ty<12>>),
        }
    };
}

/// Runs `$body` with `$x` bound to the typed value of `$e` (an `&`/`&mut` of a `state_per_dof!`
/// enum named `$name`).
macro_rules! with_state {
    ($name:ident, $e:expr, $x:ident => $body:expr) => {
        match $e {
            $name::D1($x) => $body,
            $name::D2($x) => $body,
            $name::D3($x) => $body,
            $name::D4($x) => $body,
            $name::D5($x) => $body,
            $name::D6($x) => $body,
            $name::D7($x) => $body,
            $name::D8($x) => $body,
            $name::D9($x) => $body,
            $name::D10($x) => $body,
            $name::D11($x) => $body,
            $name::D12($x) => $body,
        }
    };
}

/// Builds a `state_per_dof!` enum value from the model of the same joint count.
macro_rules! state_from_model {
    ($name:ident, $model:expr, $m:ident => $body:expr) => {
        match $model {
            $crate::model::AnyModel::D1($m) => $name::D1(Box::new($body)),
            $crate::model::AnyModel::D2($m) => $name::D2(Box::new($body)),
            $crate::model::AnyModel::D3($m) => $name::D3(Box::new($body)),
            $crate::model::AnyModel::D4($m) => $name::D4(Box::new($body)),
            $crate::model::AnyModel::D5($m) => $name::D5(Box::new($body)),
            $crate::model::AnyModel::D6($m) => $name::D6(Box::new($body)),
            $crate::model::AnyModel::D7($m) => $name::D7(Box::new($body)),
            $crate::model::AnyModel::D8($m) => $name::D8(Box::new($body)),
            $crate::model::AnyModel::D9($m) => $name::D9(Box::new($body)),
            $crate::model::AnyModel::D10($m) => $name::D10(Box::new($body)),
            $crate::model::AnyModel::D11($m) => $name::D11(Box::new($body)),
            $crate::model::AnyModel::D12($m) => $name::D12(Box::new($body)),
        }
    };
}
