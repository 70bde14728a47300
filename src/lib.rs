//! # kvs
//!
//! Umbrella crate of the kvs project: kinematic visual servoing for vision-guided robot
//! manipulators. It re-exports the workspace crates and hosts the runnable examples, cross-crate
//! tests and benchmarks. Library users depend on the crates directly (`cargo add kvs-core`).

#![forbid(unsafe_code)]

/// Robot models, kinematics and rigid-body dynamics (`kvs-core`).
pub use kvs_core as core;

/// Simulator: plant, targets, camera, scenarios, metrics, recording (`kvs-sim`).
pub use kvs_sim as sim;

/// The value after `name` (e.g. `"--out"`) on the command line, for the examples' flags.
pub fn cli_value(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

/// The README's Rust snippets, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
